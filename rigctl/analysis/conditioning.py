"""Signal conditioning and differentiation: channel alignment, clipping, contiguous blocks and
the velocity from the displacement (thesis section 3.3, step 1 of the recipe in
``rigctl.analysis.fv``).

Velocity (step 1)
-----------------
A Savitzky–Golay differentiator (local least-squares polynomial of order 2, its slope at the
centre) on each *contiguous* block of samples. A block ends at a sequence-counter jump, a time
step off the nominal DAQ period, or a NaN displacement: differentiation never bridges a gap, the
samples at the edges of a block are fitted with a one-sided polynomial (``mode="interp"``), and a
block shorter than one window has no velocity (NaN).

The window is sized from the DAQ rate for a stated bandwidth: the smallest odd window whose
derivative response falls to 1/√2 of the ideal ``j·2πf`` at ``bandwidth_hz`` or below. The default
50 Hz sits well below the 400 Hz low-pass of the LVDT channel (so the sensor noise the filter
passes is not amplified: the differentiator's gain falls off above its bandwidth instead of
rising with f) and above the 40 Hz servo bandwidth of the actuator, so a reversal is resolved
in about 10 ms. At 2 kHz this is a 41-sample (20 ms) window. Reference for the filter and its
cut-off: R. W. Schafer, "What is a Savitzky-Golay filter?", IEEE Signal Processing Magazine
28(4), 2011 (cut-off ≈ (N+1)/(3.2M-4.6) of Nyquist for order N, half-width M).

Channel alignment and clipping (before step 1)
----------------------------------------------
The channels pass different analogue low-passes before the DAQ (thesis 3.2: 400 Hz for
displacement and force, 256 Hz for the pressures). At low frequency a filter is a pure delay,
its group delay at DC; for a Butterworth of order n and cut-off ω_c it is Σ_k Re(-1/p_k) over
its poles p_k (0.56 ms at 400 Hz and 0.88 ms at 256 Hz for order 2). The difference looks like
force where there is none: the spring force of a stroke rises at tens of N per ms, so 0.3 ms of
skew between the load cell and the strut pressure reads as ~10 N of friction. Each channel whose
filter is known (the run's ``calibration`` record or the rig file, resolved by
``rigctl.analysis.constants``) is therefore advanced by its own group delay (linear
interpolation between samples, inside one contiguous block; the last samples of a block, which
would need samples after it, become NaN). A reading at the end of a sensor's range (from the
same sources) is clipped, not measured: it is set to NaN and counted in the findings.

"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy.ndimage import convolve1d

from rigctl.analysis.findings import Finding
from rigctl.errors import AnalysisError


def savgol_coeffs(
    window: int, polyorder: int, deriv: int = 0, delta: float = 1.0, use: str = "conv"
) -> np.ndarray:
    """Savitzky–Golay filter coefficients (Savitzky and Golay 1964): the weights that give the
    ``deriv``-th derivative at the window's centre of the least-squares polynomial of degree
    ``polyorder`` through ``window`` samples ``delta`` apart (odd ``window``; ``use="conv"``
    in convolution order, ``"dot"`` in sample order).

    The same least-squares problem as ``scipy.signal.savgol_coeffs``, solved the same way (the
    minimum-norm ``lstsq`` of the Vandermonde system): the same coefficients to the bit for
    every window the analysis uses (tests/analysis/test_savgol.py), without importing
    scipy.signal, which brings scipy.stats with it (0.46 s of every ``rigctl analyze``).
    """
    if window < 1 or window % 2 == 0:
        raise ValueError(f"window must be a positive odd number, not {window}")
    if deriv > polyorder:
        return np.zeros(window)
    half = window // 2
    x = np.arange(-half, window - half, dtype=float)
    if use == "conv":
        x = x[::-1]
    design = x ** np.arange(polyorder + 1).reshape(-1, 1)
    y = np.zeros(polyorder + 1)
    y[deriv] = math.factorial(deriv) / delta**deriv
    return np.linalg.lstsq(design, y, rcond=None)[0]


#: default velocity bandwidth [Hz]: below the 400 Hz LVDT low-pass, above the 40 Hz servo
#: (thesis 3.2)
DEFAULT_VELOCITY_BANDWIDTH_HZ = 50.0
#: order of the local polynomial; 2 keeps the slope unbiased through constant acceleration
SAVGOL_POLYORDER = 2
#: a step between samples more than this fraction off the nominal period ends a block
PERIOD_TOLERANCE = 0.25


@dataclass(frozen=True)
class Differentiator:
    """A Savitzky–Golay differentiator sized for a DAQ rate and a bandwidth."""

    rate_hz: float
    window: int
    polyorder: int
    bandwidth_hz: float  # -3 dB point of |H(f)| / (2πf), computed from the coefficients

    @property
    def window_s(self) -> float:
        return self.window / self.rate_hz

    def noise_gain(self) -> float:
        """Std of the velocity [m/s] per 1 m std of white displacement noise."""
        h = savgol_coeffs(self.window, self.polyorder, deriv=1, delta=1.0 / self.rate_hz)
        return float(np.sqrt(np.sum(h * h)))


#: frequencies of the bandwidth search evaluated at once
_BANDWIDTH_SLICE = 100


def _bandwidth(window: int, polyorder: int, rate_hz: float, f_max: float | None = None) -> float:
    """-3 dB frequency [Hz] of a SG derivative relative to the ideal differentiator (searched
    below ``f_max``, default Nyquist)."""
    dt = 1.0 / rate_hz
    h = savgol_coeffs(window, polyorder, deriv=1, delta=dt, use="dot")
    half = window // 2
    k = np.arange(-half, half + 1)
    top = rate_hz / 2.0 if f_max is None else min(f_max, rate_hz / 2.0)
    f = np.linspace(top / 2000.0, top, 2000)
    # the grid in slices from the bottom, up to the first one that crosses: the same values
    # as the whole grid at once, and the crossing is usually in the first tenth
    for a in range(0, f.size, _BANDWIDTH_SLICE):
        fs = f[a : a + _BANDWIDTH_SLICE]
        response = np.abs(np.exp(1j * 2 * np.pi * np.outer(fs, k) * dt) @ h) / (2 * np.pi * fs)
        below = np.nonzero(response < 1.0 / math.sqrt(2.0))[0]
        if below.size:
            return float(fs[below[0]])
    return top


@functools.lru_cache(maxsize=32)
def design_differentiator(
    rate_hz: float,
    bandwidth_hz: float = DEFAULT_VELOCITY_BANDWIDTH_HZ,
    polyorder: int = SAVGOL_POLYORDER,
) -> Differentiator:
    """The smallest odd SG window at ``rate_hz`` [Hz] whose bandwidth is <= ``bandwidth_hz`` [Hz].

    Valid for 0 < bandwidth_hz < rate_hz / 4.
    """
    if not (rate_hz > 0 and 0 < bandwidth_hz < rate_hz / 4):
        raise AnalysisError(
            "velocity bandwidth must be positive and below a quarter of the DAQ rate",
            field="bandwidth_hz",
            value=bandwidth_hz,
            allowed=f"0 < bandwidth_hz < {rate_hz / 4:g} Hz",
        )
    # the bandwidth falls monotonically as the window grows: bisect on the half-width, between
    # the shortest window and twice Schafer's estimate for the smoothing filter (which has the
    # lower cut-off of the two at equal length)
    f_max = 8.0 * bandwidth_hz
    lo = polyorder // 2 + 1
    hi = max(lo + 1, int(2 * ((polyorder + 1) / (bandwidth_hz / (rate_hz / 2)) + 4.6) / 3.2))
    while _bandwidth(2 * hi + 1, polyorder, rate_hz, f_max) > bandwidth_hz:
        hi *= 2
    if _bandwidth(2 * lo + 1, polyorder, rate_hz, f_max) <= bandwidth_hz:
        hi = lo
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if _bandwidth(2 * mid + 1, polyorder, rate_hz, f_max) <= bandwidth_hz:
            hi = mid
        else:
            lo = mid
    window = 2 * hi + 1
    return Differentiator(rate_hz, window, polyorder, _bandwidth(window, polyorder, rate_hz))


def butterworth_group_delay_s(cutoff_hz: float, order: int) -> float:
    """Group delay at DC [s] of an analogue Butterworth low-pass: Σ Re(-1/p_k) over its poles.

    Valid for order >= 1 and cutoff_hz > 0 (order 2: √2/ω_c).
    """
    k = np.arange(order)
    poles = 2 * np.pi * cutoff_hz * np.exp(1j * np.pi * (2 * k + order + 1) / (2 * order))
    return float(np.sum((-1.0 / poles).real))


#: channels that may be aligned / checked for clipping (sample field names)
SENSOR_CHANNELS = (
    "displacement",
    "force",
    "p_strut",
    "p_acc1_oil",
    "p_acc1_gas",
    "p_acc2_oil",
    "p_acc2_gas",
)
#: a reading within this fraction of the span from a range end counts as clipped
CLIP_FRACTION = 1e-4


#: how a clipped channel's range ends are written: channel prefix -> (SI per unit, unit)
_RANGE_UNITS = {"p_": (1e6, "MPa"), "displacement": (1e-3, "mm"), "force": (1e3, "kN")}
#: what readings of the strut pressure at the low end of its range are when that end is 0 gauge
#: (atmospheric, as the transducers read gauge): the strut side's oil pulled down to it, cavitating
_CAVITATION = (
    "the strut side's pressure at or below 0 MPa gauge (atmospheric): the oil there cavitates"
)


def _in_units(name: str, value: float) -> str:
    for prefix, (scale, unit) in _RANGE_UNITS.items():
        if name.startswith(prefix):
            return f"{value / scale:g} {unit}"
    return f"{value:g}"


def clipped_finding(
    name: str, k: int, span: tuple[float, float], first_s: float, low: int | None = None
) -> Finding:
    """The warning on ``k`` readings of channel ``name`` at the ends of its range ``span``
    [SI], ``low`` of them at the low end (None: not counted apart), the first at ``first_s``
    (the whole run's and a run read in blocks say it alike). It names the end (or both) in the
    channel's unit, and for the strut pressure at a low end of 0 gauge, cavitation."""
    lo, hi = span
    rng = f"range {_in_units(name, lo)} to {_in_units(name, hi)}"
    if low is None:
        where = f"at the ends of the sensor's range ({rng})"
    elif low == k:
        where = f"at the low end of the sensor's range ({_in_units(name, lo)}; {rng})"
    elif low == 0:
        where = f"at the high end of the sensor's range ({_in_units(name, hi)}; {rng})"
    else:
        where = (
            f"at the ends of the sensor's range: {low} at the low end ({_in_units(name, lo)}), "
            f"{k - low} at the high end ({_in_units(name, hi)}; {rng})"
        )
    cavitation = name == "p_strut" and lo == 0.0 and bool(low)
    return Finding(
        "warning",
        "channel",
        f"{name}: {k} readings {where} (clipped, first at t = {first_s:.3f} s): left out"
        + (f"; {_CAVITATION}" if cavitation else ""),
        first_s,
    )


def condition_channels(
    samples: pd.DataFrame,
    rate_hz: float,
    *,
    filters: Mapping[str, tuple[float, int]],
    ranges: Mapping[str, tuple[float, float]],
) -> tuple[pd.DataFrame, list[Finding]]:
    """Clipped readings to NaN and each channel advanced by its filter delay (docstring above).

    ``filters``: channel -> (Butterworth cut-off [Hz], order) of every channel to align;
    ``ranges``: channel -> (low, high) sensor range [SI] of every channel to check for clipping.
    Both come from ``rigctl.analysis.constants`` (the run's calibration record or the rig file);
    a channel in neither is left as recorded (the caller states why).
    """
    findings: list[Finding] = []
    t = samples["daq_time_ns"].to_numpy()
    seq = samples["seq"].to_numpy()
    ids = block_ids(t, seq, np.ones(len(samples), dtype=bool), rate_hz)
    new: dict[str, np.ndarray] = {}
    delays: list[str] = []
    for name in SENSOR_CHANNELS:
        if name not in samples.columns:
            continue
        recorded = samples[name]
        y = recorded.to_numpy(dtype=float)
        if name in ranges:
            lo, hi = ranges[name]
            margin = CLIP_FRACTION * (hi - lo)
            at_low = np.isfinite(y) & (y <= lo + margin)
            clipped = at_low | (np.isfinite(y) & (y >= hi - margin))
            k = int(clipped.sum())
            if k:
                y = np.where(clipped, np.nan, y)
                new[f"{name}_clipped"] = clipped
                first = float(samples["time_s"].to_numpy()[np.argmax(clipped)])
                low = int(at_low.sum())
                findings.append(clipped_finding(name, k, (lo, hi), first, low))
        if name in filters:
            fc, order = filters[name]
            delay = butterworth_group_delay_s(fc, int(order))
            y = _advance(y, ids, delay * rate_hz)
            delays.append(f"{name} {delay * 1e3:.2f} ms")
        if recorded.dtype != np.float64 or not np.may_share_memory(y, recorded.to_numpy()):
            new[name] = y  # a channel neither clipped nor advanced stays the recorded column
    if delays:
        findings.append(
            Finding(
                "info",
                "channel",
                "channels advanced by their filter's group delay: " + ", ".join(delays),
            )
        )
    return samples.assign(**new), findings


def _advance(y: np.ndarray, ids: np.ndarray, shift: float) -> np.ndarray:
    """y(t + shift samples) by linear interpolation within each block; NaN where the needed
    sample lies beyond the block's end."""
    n = y.size
    k = math.floor(shift)
    f = shift - k
    out = np.full(n, np.nan)
    if n <= k + 1:
        return out
    m = n - k - 1
    out[:m] = (1.0 - f) * y[k : k + m] + f * y[k + 1 : k + 1 + m]
    # a block boundary within the next k + 1 samples: the value would come from another block
    out[:m][ids[k + 1 : k + 1 + m] != ids[:m]] = np.nan
    return out


# --- contiguity ------------------------------------------------------------------------------


def block_ids(
    time_ns: np.ndarray, seq: np.ndarray, valid: np.ndarray, rate_hz: float
) -> np.ndarray:
    """Contiguous-block number of every sample, -1 where ``valid`` is False.

    A block breaks at a sequence jump (mod 2**32), a time step more than 25 % off the nominal
    period, and around invalid samples.
    """
    n = time_ns.size
    ids = np.full(n, -1, dtype=np.int64)
    if n == 0:
        return ids
    period_ns = 1e9 / rate_hz
    # uint32 differences wrap exactly as the counter does (mod 2**32)
    seq_u: np.ndarray = np.asarray(seq, dtype=np.uint32)
    time_i: np.ndarray = np.asarray(time_ns, dtype=np.int64)
    dseq = np.diff(seq_u) != 1
    dt = np.diff(time_i)
    tol = PERIOD_TOLERANCE * period_ns
    dtime = (dt < period_ns - tol) | (dt > period_ns + tol)
    brk = np.empty(n, dtype=bool)
    brk[0] = True
    brk[1:] = dseq | dtime | ~valid[1:] | ~valid[:-1]
    counter = np.cumsum(brk) - 1
    ids[valid] = counter[valid]
    return ids


def _block_slices(ids: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) of each block (ids >= 0) in sample order."""
    valid = ids >= 0
    if not valid.any():
        return []
    idx = np.nonzero(valid)[0]
    change = np.nonzero(np.diff(ids[idx]) != 0)[0]
    starts = np.concatenate(([idx[0]], idx[change + 1]))
    stops = np.concatenate((idx[change] + 1, [idx[-1] + 1]))
    return list(zip(starts.tolist(), stops.tolist(), strict=True))


def smooth_derivative(
    x: np.ndarray,
    ids: np.ndarray,
    diff: Differentiator,
    deriv: int = 1,
    slices: list[tuple[int, int]] | None = None,
) -> np.ndarray:
    """SG-smoothed value (deriv=0) or derivative (deriv=1) of ``x`` per block; NaN elsewhere.

    The same as ``scipy.signal.savgol_filter(..., mode="interp")`` on each block of at least one
    window, all blocks at once: the samples at least half a window inside a block are one
    convolution (each uses samples of its own block only, so the blocks may lie side by side),
    the first and last half window of every block the one-sided polynomial fit of its first and
    last window, a fixed linear map of those samples (``_edge_maps``). The edge values agree
    with scipy's per-block fit to rounding (about 1e-15 of the signal's range per sample).
    """
    out = np.full(x.size, np.nan)
    window = diff.window
    if slices is None:
        slices = _block_slices(ids)  # or the caller's, of the same ids
    slices = [(a, b) for a, b in slices if b - a >= window]
    if not slices:
        return out
    xf = np.asarray(x, dtype=np.float64)
    dt = 1.0 / diff.rate_hz
    starts = np.array([a for a, _ in slices], dtype=np.int64)
    stops = np.array([b for _, b in slices], dtype=np.int64)
    coeffs = savgol_coeffs(window, diff.polyorder, deriv=deriv, delta=dt)
    covered = int(np.sum(stops - starts))
    if covered >= x.size // 2:
        # most of the run: one convolution over all of it, the samples outside blocks dropped
        y = convolve1d(xf, coeffs, mode="constant")
        inside = np.zeros(x.size + 1, dtype=np.int64)
        np.add.at(inside, starts, 1)
        np.add.at(inside, stops, -1)
        keep = np.cumsum(inside[:-1]) > 0
        out[keep] = y[keep]
    else:
        # a small part (the slow pass' candidate stretches): only the blocks, side by side
        idx = _ranges(starts, stops)
        out[idx] = convolve1d(xf[idx], coeffs, mode="constant")
    half = window // 2
    h = np.arange(half)
    head, tail = _edge_values(xf, starts, stops, diff, deriv)
    out[starts[:, None] + h[None, :]] = head
    out[(stops - half)[:, None] + h[None, :]] = tail
    return out


def _edge_values(
    xf: np.ndarray, starts: np.ndarray, stops: np.ndarray, diff: Differentiator, deriv: int
) -> tuple[np.ndarray, np.ndarray]:
    """``smooth_derivative``'s values at the first and at the last half window of each block
    [start, stop) (one row per block): the one-sided fits of ``_edge_maps``."""
    window = diff.window
    lo_map, hi_map = _edge_maps(window, diff.polyorder, deriv)
    k = np.arange(window)
    head = xf[starts[:, None] + k[None, :]]
    tail = xf[(stops - window)[:, None] + k[None, :]]
    scale = (1.0 / diff.rate_hz) ** deriv
    out = []
    for w, emap in ((head, lo_map), (tail, hi_map)):
        ref = w[:, :1]
        vals = (w - ref) @ emap.T
        if deriv == 0:
            vals = vals + ref
        out.append(vals / scale)
    return out[0], out[1]


def _ranges(starts: np.ndarray, stops: np.ndarray) -> np.ndarray:
    """The indices of the ranges [start, stop), concatenated."""
    lengths = stops - starts
    offsets = np.repeat(starts - np.concatenate(([0], np.cumsum(lengths)[:-1])), lengths)
    return np.arange(int(lengths.sum()), dtype=np.int64) + offsets


@functools.lru_cache(maxsize=16)
def _edge_maps(window: int, polyorder: int, deriv: int) -> tuple[np.ndarray, np.ndarray]:
    """(first, last) half-window maps of ``savgol_filter``'s ``mode="interp"`` edge fit: row i
    gives the ``deriv``-th derivative (per sample step) at the i-th edge position of the
    least-squares polynomial of order ``polyorder`` through one window of samples, as weights
    of those samples. The fit is scipy's: the Vandermonde columns scaled to unit norm."""
    k = np.arange(window, dtype=float)
    powers = np.arange(polyorder, -1, -1)
    vander = k[:, None] ** powers[None, :]
    col = np.sqrt(np.sum(vander * vander, axis=0))
    coef_map = np.linalg.pinv(vander / col) / col[:, None]  # coefficients = coef_map @ samples
    half = window // 2

    def derivative_at(pos: np.ndarray) -> np.ndarray:
        fall = np.ones(powers.size)
        for j in range(deriv):
            fall = fall * np.maximum(powers - j, 0)
        expo = np.maximum(powers - deriv, 0)
        return fall[None, :] * pos[:, None] ** expo[None, :]

    lo = derivative_at(np.arange(half, dtype=float)) @ coef_map
    hi = derivative_at(np.arange(window - half, window, dtype=float)) @ coef_map
    return lo, hi


@dataclass
class Kinematics:
    """Velocity and its provenance."""

    velocity: np.ndarray  # [m/s], NaN where not computable
    block: np.ndarray  # contiguous block id, -1 invalid
    differentiator: Differentiator
    noise_std_m_s: float  # estimated velocity noise [m/s]
    displacement_noise_m: float  # estimated displacement noise [m]


def kinematics(samples: pd.DataFrame, rate_hz: float, bandwidth_hz: float) -> Kinematics:
    """Velocity from displacement (module docstring, "Velocity")."""
    x = samples["displacement"].to_numpy(dtype=float)
    t = samples["daq_time_ns"].to_numpy()
    seq = samples["seq"].to_numpy()
    diff = design_differentiator(rate_hz, bandwidth_hz)
    ids = block_ids(t, seq, np.isfinite(x), rate_hz)
    slices = _block_slices(ids)
    v = smooth_derivative(x, ids, diff, 1, slices)
    noise_x = _displacement_noise(x, ids, diff, slices)
    return Kinematics(v, ids, diff, noise_x * diff.noise_gain(), noise_x)


def _displacement_noise(
    x: np.ndarray,
    ids: np.ndarray,
    diff: Differentiator,
    slices: list[tuple[int, int]] | None = None,
) -> float:
    """Robust std [m] of the displacement about its local quadratic fit (MAD × 1.4826).

    The residual of a smooth motion about the SG fit is tiny except at reversals; the median
    ignores those. A short polynomial window sees the sensor noise above its low-pass corner
    only partly, so this is a lower bound, scaled up by NOISE_TOL_FACTOR where it is used.
    """
    if slices is None:
        slices = _block_slices(ids)
    # the smoothed value exists on every sample of a block of at least one window
    whole = [(a, b) for a, b in slices if b - a >= diff.window]
    covered = sum(b - a for a, b in whole)
    if covered <= _NOISE_WHOLE:
        smooth = smooth_derivative(x, ids, diff, 0, slices)
        resid = (x - smooth)[np.isfinite(smooth)]
    else:
        # the median of a subsample is as good and much faster: every k-th residual, and
        # only those computed (the same values as from the whole smoothed run)
        resid = _subsampled_residuals(np.asarray(x, dtype=np.float64), whole, covered, diff)
    if resid.size == 0:
        return 0.0
    return float(1.4826 * np.median(np.abs(resid - np.median(resid))))


#: up to this many residuals the noise is their MAD; above, that of every k-th of them, k
#: chosen so that about ``_NOISE_SUBSAMPLE`` are left
_NOISE_WHOLE = 400_000
_NOISE_SUBSAMPLE = 200_000


def _subsampled_residuals(
    x: np.ndarray, whole: list[tuple[int, int]], covered: int, diff: Differentiator
) -> np.ndarray:
    """``(x - smooth)[finite][:: covered // _NOISE_SUBSAMPLE]`` (smooth = ``smooth_derivative``
    of order 0, finite on the ``whole`` blocks, ``covered`` samples), from the chosen samples
    only: inside a block the convolution at each (``_pointwise``, scipy's arithmetic), near
    its ends the edge fits, as ``smooth_derivative`` computes them."""
    from rigctl.analysis._pointwise import convolve_at

    step = covered // _NOISE_SUBSAMPLE
    starts = np.array([a for a, _ in whole], dtype=np.int64)
    stops = np.array([b for _, b in whole], dtype=np.int64)
    lengths = stops - starts
    ends = np.cumsum(lengths)
    j = np.arange(0, covered, step, dtype=np.int64)  # index among the finite residuals
    blk = np.searchsorted(ends, j, side="right")
    offset = j - (ends[blk] - lengths[blk])
    pos = starts[blk] + offset
    half = diff.window // 2
    head, tail = _edge_values(x, starts, stops, diff, 0)
    smooth = np.empty(pos.size)
    in_head = offset < half
    in_tail = offset >= lengths[blk] - half
    inner = ~(in_head | in_tail)
    smooth[in_head] = head[blk[in_head], offset[in_head]]
    smooth[in_tail] = tail[blk[in_tail], offset[in_tail] - (lengths[blk[in_tail]] - half)]
    coeffs = savgol_coeffs(diff.window, diff.polyorder, deriv=0, delta=1.0 / diff.rate_hz)
    smooth[inner] = convolve_at(x, coeffs, pos[inner])
    return x[pos] - smooth


def temperature_channel(
    conditions: pd.DataFrame | None,
) -> tuple[np.ndarray, np.ndarray] | tuple[None, None]:
    """(times [s], temperatures [K]) of the run's slow test conditions (``/rig/conditions``:
    ``t_s``, ``temperature_K``) where the temperature is a number; (None, None) without one.
    A reading is the mean over its window (``window_s`` from ``t_s``): its time is the
    window's middle."""
    if conditions is None or "temperature_K" not in getattr(conditions, "columns", ()):
        return None, None
    tk = pd.to_numeric(conditions["temperature_K"], errors="coerce").to_numpy(dtype=float)
    ts = conditions["t_s"].to_numpy(dtype=float)
    if "window_s" in conditions.columns:
        half = 0.5 * pd.to_numeric(conditions["window_s"], errors="coerce").to_numpy(dtype=float)
        ts = ts + np.where(np.isfinite(half), half, 0.0)
    ok = np.isfinite(tk)
    if not ok.any():
        return None, None
    return ts[ok], tk[ok]


def mean_between(ts: np.ndarray, vals: np.ndarray, a: float, b: float) -> float:
    """The mean of ``vals`` at the times ``a <= ts < b``; where none falls inside (a slow
    channel), its value interpolated at the middle of the span."""
    sel = (ts >= a) & (ts < b)
    if sel.any():
        return float(vals[sel].mean())
    return float(np.interp(0.5 * (a + b), ts, vals))

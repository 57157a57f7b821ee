"""Sinusoidal (crank / scotch-yoke dyno) tests: peak-velocity F–V points, loops, energy per cycle.

Cycles. A cycle runs from one rebound end (a displacement minimum) to the next: the velocity
(``conditioning.kinematics``) goes from below ``-V_HYSTERESIS_M_S`` to above ``+V_HYSTERESIS_M_S``,
and the cycle boundaries are where the velocity changes sign (``cycle_bounds``). In every cycle
the displacement is fitted by least squares with a sine of the cycle's own frequency (``ω`` near
``2π / T`` and refined with the fit)::

    x(t) ≈ c + a cos ω(t - t_mid) + b sin ω(t - t_mid),   amplitude X = √(a² + b²)

and the cycle is *sinusoidal* when the RMS residual of that fit is at most
``MAX_RESIDUAL_FRACTION`` of ``X``; any other cycle is excluded and counted (a trapezoidal stroke
of a constant-velocity test leaves about 8 % of X: a triangle wave's harmonics). A run with
segment markers is looked at only inside its ``sine`` segments, whose records say which cycles
are settling cycles (``sine_settling_cycles``); a run without markers (an imported file) is
searched whole, consecutive sinusoidal cycles of one frequency, amplitude, CVV current and valve
state (within ``TRAIN_TOLERANCE``) form one test point, and the first ``settling_cycles``
(``SineSettings``, stated in the findings) of each point are settling.

Peak velocity. The fitted sine gives the instants of peak compression and rebound velocity
(the centre crossings) and the peak velocities ``±ωX``. The force there is the value at that
instant of a quadratic fitted to the force over ``±PEAK_WINDOW_DEG`` of phase around it (at least
``PEAK_WINDOW_MIN_SAMPLES`` sample periods either side), which averages the noise without the bias
a plain mean over the window would have; the linear interpolation at the instant when the window
still holds fewer than three samples. Load-cell spikes are taken out first: a sample further
than ``fv.OUTLIER_SIGMAS`` robust σ from the median of the ``SPIKE_MEDIAN_SAMPLES`` around it
(σ the larger of those samples' spread about it and the noise: a Hampel filter) is a spike; it
and its neighbours are replaced by the straight line between the clean samples around them,
and counted (one spike of 3 kN in a ±10° window moved a peak force by up to 300 N).

Gas (spring) force. A hydro-pneumatic strut pushes with its gas spring's force besides its
damping and friction, and the F–V point is the force less it. The gas force at a centre crossing
is *not* the force at rest there: a gas whose temperature lags (the energy equation of thesis
ch. 4: nitrogen heats in compression and gives the heat to its wall with the time constant τ)
is hotter or cooler at the crossing than in the rest, by an amount that differs between
compression and rebound and drifts from cycle to cycle (on an independent bench with τ = 4 s,
83 N above the rest's in the compression crossing of a first measured cycle). So where the run
records the accumulator pressure, the gas force is measured at each peak: the connected
accumulator(s)' oil-side pressure (``fv.downstream_pressure``, the rule of the constant-velocity
F–V: the mean of both when both are open, the gas side where an oil side is missing) times the
piston area, and the peak force is the same quadratic fitted to ``F − p_acc·A`` over the peak's
window (``gas_force_method`` "accumulator pressure"; what the constant-velocity F–V's load-cell
force is). With both accumulators open the pressure the flow works against lies between their
two oil sides, off their mean by at most half their difference (``fv.downstream_pressure``);
that difference's peak value (``downstream_split_{direction}_N`` per cycle) is the same at every
like peak, so its mean over the point's cycles (``downstream_split_bound_N``) enters the
point's ± in quadrature as an error common to them, and a point "ok" only without it says so.
Where no accumulator pressure is recorded (a crank dyno that logs the load cell only), the
crank-dyno convention stands ("gas force compensation", Dixon §9): the mean force of
the last rest before the point (velocity within ``V_REST_M_S`` for at least ``REST_MIN_S``)
whose position is within ``REST_POSITION_TOLERANCE`` of the sine's centre and whose valve state
is the point's is subtracted (``gas_force_method`` "rest force (crank-dyno)"). The gas force
that leaves in is not known, but the run bounds it: at a centre crossing the gas force lies
between its values at the stroke's ends (it rises monotonically through a compression stroke
and falls through a rebound one, whatever its temperature), and there the velocity and the
damping are zero, so the mean offset from the rest's force is at most the larger of (the mean
force at the top end − the rest's) and (the rest's − the mean force at the bottom end)
(``gas_force_left_bound_N``, the end forces per cycle in ``sine_cycles.csv``, each the
quadratic over ``±PEAK_WINDOW_DEG`` around the fitted end: the friction's flip there moves it
by about half its step, and a damping that differs between compression and rebound by what
that asymmetry makes in the window, a few per cent of the bound on a bench's data). That bound
enters the point's ± in quadrature, and a row whose bound exceeds the F–V points' limit is not
"ok" and says why: on a gas spring the bound is the spring force's swing, hundreds of N, which
is what the convention cannot exclude; on a gas damper with a nearly constant gas force it is
small and the point earns its "ok". Without a rest either, the force is reported as measured
(``gas_force_method`` "none (total force)"). The rest's force is ``fv.robust_mean`` of its
samples (spikes rejected), with its standard error from the effective sample count of the
low-passed readings (``static_force_N``, ``static_force_se_N``, reported wherever a rest was
found); where it is subtracted its error is common to every cycle of the point, so it is added
in quadrature to the point's standard error: without it three cycles claimed ±0.1–0.3 N for a
force that the rest fixed only to ±0.3 N.

Energy. The energy dissipated in a cycle is the loop area ``∮ F dx`` [J] of the measured force
(trapezoidal sum over the cycle's samples; a constant force integrates to zero over a closed
loop, and the gas force is not subtracted: its thermal hysteresis is energy the strut
dissipates too).

Points. Per point and direction: mean peak velocity and force over the settled, sinusoidal
cycles, the force's standard deviation and its standard error (the cycles' scatter, at least
what each cycle's own quadratic leaves from its residuals, ``_peak_fit``: two cycles that agree
by chance are not a measurement of the noise; with the rest's error and the gas-force bound
where the crank-dyno convention is used), the cycle count, how the gas force was taken out
(``gas_force_method``, ``gas_force_source``, the mean gas force subtracted ``gas_force_N``), a
``status`` ("ok" from ``MIN_CYCLES_FOR_STATUS`` cycles with a standard error within the F–V
points' limit and the gas force removed), the
mean energy per cycle and, with a temperature channel (``/rig/conditions``), the mean
temperature and the slope of peak force against cycle temperature with its standard error
(the F–V drift with temperature, from at least ``MIN_CYCLES_FOR_DRIFT`` cycles spanning at
least ``MIN_DRIFT_SPAN_K``).

Reference: J. C. Dixon, *The Shock Absorber Handbook*, 2nd ed., Wiley 2007, §9 (testing: sine
excitation, peak-velocity plots, work loops and gas-force compensation).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from rigctl.analysis.conditioning import mean_between, temperature_channel
from rigctl.analysis.findings import Finding, iter_rows
from rigctl.analysis.fv import (
    MAX_ABS_SE_N,
    MAX_REL_SE,
    OUTLIER_SIGMAS,
    ChannelView,
    accumulator_label,
    downstream_pressure,
    robust_mean,
)

#: velocity hysteresis of the cycle detection [m/s]: far above the velocity noise of the bench
#: (~3 mm/s at 50 Hz bandwidth), far below any crank-dyno peak velocity (>= 25 mm/s)
V_HYSTERESIS_M_S = 0.01
#: a cycle is sinusoidal when its RMS fit residual is at most this fraction of its amplitude
MAX_RESIDUAL_FRACTION = 0.02
#: shortest amplitude looked at [m]: 20 LVDT noise levels (10 µm)
MIN_AMPLITUDE_M = 2e-4
#: half-width of the phase window around a peak-velocity instant [deg] (at least
#: ``PEAK_WINDOW_MIN_SAMPLES`` sample periods, so that the quadratic has three points)
PEAK_WINDOW_DEG = 10.0
PEAK_WINDOW_MIN_SAMPLES = 1.6
#: a force sample further than ``fv.OUTLIER_SIGMAS`` robust σ (their spread, at least the
#: noise) from the median of the ``SPIKE_MEDIAN_SAMPLES`` around it is a spike (EMI on the load
#: cell; one or two samples once the lag alignment has interpolated it); it and the samples
#: either side are replaced by the straight line between the clean samples around them
SPIKE_MEDIAN_SAMPLES = 7
_HAMPEL_BLOCK = 1 << 16
#: the largest lag-1 autocorrelation of a peak fit's residuals credited (``_peak_fit``): beyond
#: it the window holds too few independent readings to say more
MAX_RESIDUAL_RHO = 0.9
#: the fitted ω is searched within this fraction of 2π / (cycle length), on this many samples
OMEGA_SEARCH = 0.1
SEARCH_SAMPLES = 500
#: rest: |v| below this for at least REST_MIN_S [m/s], [s]
V_REST_M_S = 0.002
REST_MIN_S = 0.2
#: a rest counts as at the sine's centre within max(this × amplitude, REST_POSITION_MIN_M)
REST_POSITION_TOLERANCE = 0.05
REST_POSITION_MIN_M = 5e-4
#: cycles of one train agree within this fraction in frequency and amplitude
TRAIN_TOLERANCE = 0.03
#: a cycle continues a train when it starts within this many periods (plus samples) of the
#: end of the train's last cycle and lasts one period within TRAIN_LENGTH_TOLERANCE (a
#: distorted cycle is still a cycle of the train)
TRAIN_GAP_PERIODS = 0.02
TRAIN_GAP_SAMPLES = 3
TRAIN_LENGTH_TOLERANCE = 0.25
#: CVV currents closer than this are the same condition [A]
CURRENT_TOLERANCE_A = 0.01
MIN_CYCLES_FOR_DRIFT = 3
#: fewest used cycles behind an "ok" peak-velocity point (one gives no scatter for its SE)
MIN_CYCLES_FOR_STATUS = 2
MIN_DRIFT_SPAN_K = 0.5
#: a peak's gas force is measured when the accumulator pressure is finite in at least this
#: fraction of the samples its force used (as a constant-velocity region's downstream pressure)
MIN_GAS_FRACTION = 0.9
#: ``gas_force_method`` of a row: the gas force measured at each peak, the rest's force
#: subtracted (crank-dyno convention), or nothing subtracted
METHOD_PRESSURE = "accumulator pressure"
METHOD_REST = "rest force (crank-dyno)"
METHOD_NONE = "none (total force)"


@dataclass
class SineSettings:
    """Settings of the sine analysis that are choices, not physics (stated in the findings)."""

    #: settling cycles of each point when the run has no segment markers saying so
    settling_cycles: int = 1
    max_residual_fraction: float = MAX_RESIDUAL_FRACTION


@dataclass
class SineResult:
    """Per-cycle and per-point tables (SI: s, m, m/s, N, J, K, A)."""

    cycles: pd.DataFrame
    points: pd.DataFrame
    loops: pd.DataFrame
    static: pd.DataFrame
    findings: list[Finding] = field(default_factory=list)

    def tables(self) -> dict[str, pd.DataFrame]:
        return {
            "sine_fv": self.points,
            "sine_cycles": self.cycles,
            "sine_loops": self.loops,
            "sine_static": self.static,
        }


# --- cycles ------------------------------------------------------------------------------------


def cycle_bounds(v: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) sample of each candidate cycle, rebound end to rebound end.

    At each turn from rebound to compression (velocity from below ``-V_HYSTERESIS_M_S`` to above
    ``+V_HYSTERESIS_M_S``, or to the end of the data) the previous cycle ends at the first
    sample with v >= 0 and the next begins at the last sample with v <= 0: the same instant in a
    continuous sine, the two ends of the rest when the motion stops in between.
    """
    state = np.zeros(v.size, dtype=np.int8)
    state[v > V_HYSTERESIS_M_S] = 1
    state[v < -V_HYSTERESIS_M_S] = -1
    idx = np.flatnonzero(state)
    if idx.size < 2:
        return []
    s = state[idx]
    up = np.flatnonzero((s[:-1] == -1) & (s[1:] == 1))  # last below, first above
    pairs = [(int(idx[k]), int(idx[k + 1])) for k in up]
    if s[-1] == -1:  # the data ends in rebound or at rest after it: that ends a cycle too
        pairs.append((int(idx[-1]), v.size - 1))
    turns = []
    for lo, hi in pairs:
        vv = v[lo : hi + 1]
        first = lo + int(np.argmax(vv >= 0.0))
        last = hi - int(np.argmax(vv[::-1] <= 0.0))
        turns.append((first, last))
    return [(a[1], b[0]) for a, b in itertools.pairwise(turns)]


@dataclass
class _Fit:
    centre: float
    amplitude: float
    phase: float  # x = c + X cos(ω(t - t_mid) - phase)
    omega: float
    t_mid: float
    residual: float  # RMS [m]


def _fit_at(t: np.ndarray, x: np.ndarray, omega: float, t_mid: float) -> tuple[np.ndarray, float]:
    """Coefficients (c, a, b) and RMS residual of the linear fit at a given ω.

    Solved through its 3 × 3 normal equations (a handful of dot products: the ω search calls
    this some 30 times per cycle); ``x`` is taken about its mean for conditioning.
    """
    ph = omega * (t - t_mid)
    c, s = np.cos(ph), np.sin(ph)
    x_mean = float(x.mean())
    y = x - x_mean
    n = float(y.size)
    sc, ss = float(c.sum()), float(s.sum())
    normal = np.array(
        [[n, sc, ss], [sc, float(c @ c), float(c @ s)], [ss, float(c @ s), float(s @ s)]]
    )
    rhs = np.array([0.0, float(y @ c), float(y @ s)])
    try:
        coef = np.linalg.solve(normal, rhs)
    except np.linalg.LinAlgError:
        return np.array([x_mean, 0.0, 0.0]), math.inf
    sse = max(float(y @ y) - float(coef @ rhs), 0.0)
    coef[0] += x_mean
    return coef, math.sqrt(sse / n)


def _fit_window(t: np.ndarray, x: np.ndarray, omega0: float) -> _Fit:
    """The sine fit over the samples given, ω searched near ``omega0``."""
    from scipy.optimize import minimize_scalar

    t_mid = 0.5 * (t[0] + t[-1])
    # the ω search on at most SEARCH_SAMPLES of the cycle (plenty to place a residual
    # minimum); the final fit on every sample
    k = max(1, t.size // SEARCH_SAMPLES)
    ts, xs = t[::k], x[::k]
    best = minimize_scalar(
        lambda w: _fit_at(ts, xs, w, t_mid)[1],
        bounds=(omega0 * (1.0 - OMEGA_SEARCH), omega0 * (1.0 + OMEGA_SEARCH)),
        method="bounded",
        options={"xatol": omega0 * 1e-6},
    )
    omega = float(best.x)
    coef, resid = _fit_at(t, x, omega, t_mid)
    c, a, b = (float(v) for v in coef)
    return _Fit(c, math.hypot(a, b), math.atan2(b, a), omega, t_mid, resid)


def fit_cycle(t: np.ndarray, x: np.ndarray, i0: int, i1: int) -> tuple[_Fit, int, int] | None:
    """Least-squares sine of the cycle cut at samples ``[i0, i1]`` of ``t``, ``x`` (module
    docstring), and the cycle's samples after the ends were moved to the fitted minima.

    ω starts at 2π over the cut's length and is refined (bounded scalar minimisation of the
    residual within ±``OMEGA_SEARCH``): the cut's ends are found to a sample, which at 30 samples
    a cycle would leave ω a few per cent off. A velocity filter smears a stop, so the cut may
    also hold a few samples of rest: the ends are moved to the fitted minima and the sine is
    fitted once more over exactly one fitted period.
    """
    tt, xx = t[i0 : i1 + 1], x[i0 : i1 + 1]
    ok = np.isfinite(xx)
    if ok.sum() < 8 or tt[-1] <= tt[0]:
        return None
    first = _fit_window(tt[ok], xx[ok], 2.0 * math.pi / (tt[-1] - tt[0]))
    if first.amplitude <= 0.0:
        return None
    period = 2.0 * math.pi / first.omega
    t_min = first.t_mid + (first.phase + math.pi) / first.omega  # a fitted minimum
    t_min -= round((t_min - tt[0]) / period) * period  # the one nearest the cut's start
    half_step = 0.5 * (tt[1] - tt[0])
    j0 = max(int(np.searchsorted(t, t_min - half_step)), 0)
    j1 = min(int(np.searchsorted(t, t_min + period + half_step)) - 1, t.size - 1)
    tt, xx = t[j0 : j1 + 1], x[j0 : j1 + 1]
    ok = np.isfinite(xx)
    if ok.sum() < 8:
        return None
    return _fit_window(tt[ok], xx[ok], first.omega), j0, j1


def _peak_force(t: np.ndarray, f: np.ndarray, t_peak: float, omega: float) -> tuple[float, int]:
    """Force at ``t_peak`` (module docstring) and the samples it used."""
    value, n, _ = _peak_fit(t, f, t_peak, omega)
    return value, n


def _peak_fit(
    t: np.ndarray, f: np.ndarray, t_peak: float, omega: float
) -> tuple[float, int, float]:
    """``_peak_force`` and the standard error of its value from the quadratic's residuals
    (NaN from fewer than four samples), widened for their lag-1 autocorrelation ρ by
    √((1 + ρ)/(1 − ρ)): the readings are low-passed, so neighbours are not independent."""
    half = math.radians(PEAK_WINDOW_DEG) / omega
    sel = (np.abs(t - t_peak) <= half) & np.isfinite(f)
    n = int(sel.sum())
    if n >= 3:
        design = np.vander(t[sel] - t_peak, 3)
        y = f[sel]
        coef, *_ = np.linalg.lstsq(design, y, rcond=None)
        se = math.nan
        if n > 3:
            r = y - design @ coef
            rr = float(r @ r)
            rho = min(max(float(r[1:] @ r[:-1]) / rr, 0.0), MAX_RESIDUAL_RHO) if rr > 0 else 0.0
            var = rr / (n - 3) * (1.0 + rho) / (1.0 - rho)
            se = math.sqrt(var * float(np.linalg.inv(design.T @ design)[2, 2]))
        return float(coef[2]), n, se
    ok = np.isfinite(f)
    if ok.sum() < 2 or not (t[ok][0] <= t_peak <= t[ok][-1]):
        return math.nan, 0, math.nan
    return float(np.interp(t_peak, t[ok], f[ok])), 2, math.nan


def _force_near(t: np.ndarray, f: np.ndarray, t0: float, omega: float) -> float:
    """``_peak_force`` at ``t0`` on the whole run's samples (a stroke end's window reaches
    into the cycle before or after)."""
    half = math.radians(PEAK_WINDOW_DEG) / omega
    a = max(int(np.searchsorted(t, t0 - half)) - 2, 0)
    b = min(int(np.searchsorted(t, t0 + half)) + 2, t.size)
    return _peak_force(t[a:b], f[a:b], t0, omega)[0] if b - a >= 2 else math.nan


def _despiked(f: np.ndarray) -> tuple[np.ndarray, int]:
    """``f`` with its spikes replaced (module docstring) and their count."""
    ok = np.isfinite(f)
    if ok.sum() < SPIKE_MEDIAN_SAMPLES:
        return f, 0
    y = f[ok]
    # a Hampel filter: the median of the samples around each and their spread about it
    # (1.4826·MAD), so a steep or sharply turning force is not taken for a spike; never below
    # the noise, from the second differences (6σ² for white noise)
    noise = 1.4826 * float(np.median(np.abs(np.diff(y, 2)))) / math.sqrt(6.0)
    half = SPIKE_MEDIAN_SAMPLES // 2
    padded = np.pad(y, half, mode="edge")
    spike = np.zeros(y.size, dtype=bool)
    for a in range(0, y.size, _HAMPEL_BLOCK):  # in blocks: the windows are a copy 7 times the size
        b = min(a + _HAMPEL_BLOCK, y.size)
        windows = np.lib.stride_tricks.sliding_window_view(padded[a : b + 2 * half], 2 * half + 1)
        centre = np.median(windows, axis=1)
        spread = 1.4826 * np.median(np.abs(windows - centre[:, None]), axis=1)
        spike[a:b] = np.abs(y[a:b] - centre) > OUTLIER_SIGMAS * np.maximum(spread, noise)
    if not spike.any():
        return f, 0
    count = int(spike.sum())
    # with their neighbours (the lag alignment's interpolation spreads a spike to them), drawn
    # straight between the clean samples either side: on a steep force a median is biased
    wide = spike.copy()
    wide[1:] |= spike[:-1]
    wide[:-1] |= spike[1:]
    k = np.arange(y.size)
    clean = np.where(wide, np.interp(k, k[~wide], y[~wide]), y)
    out = f.copy()
    out[ok] = clean
    return out, count


def _rests(t: np.ndarray, x: np.ndarray, v: np.ndarray) -> list[tuple[int, int]]:
    """(start, end) sample ranges at rest for at least ``REST_MIN_S``."""
    still = np.isfinite(v) & (np.abs(v) < V_REST_M_S) & np.isfinite(x)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], still.astype(np.int8), [0]])))
    out = []
    for s, e in zip(edges[::2], edges[1::2], strict=True):
        if e - s >= 2 and t[e - 1] - t[s] >= REST_MIN_S:
            out.append((int(s), int(e)))
    return out


def analyze_sine(
    samples: pd.DataFrame,
    segments: pd.DataFrame,
    velocity: np.ndarray,
    conditions: pd.DataFrame | None = None,
    settings: SineSettings | None = None,
    controlled_until_s: float = math.inf,
    piston_area_m2: float | None = None,
) -> SineResult | None:
    """The sine analysis of a run (module docstring); None when the run has no sine motion.

    ``samples`` as the pipeline conditions them (``time_s``, ``displacement``, ``force``,
    ``cvv_current``, ``valve1``/``valve2`` as open states, the accumulator pressures
    ``p_acc1_oil`` … where recorded); ``velocity`` [m/s] per sample;
    ``controlled_until_s``: where control of the bench ended (an abort, the safe state:
    ``regions.end_of_control``): a cycle that does not end before it is no measurement;
    ``piston_area_m2``: the area the gas pressure acts on (None: the gas force is not measured,
    every point takes the crank-dyno convention).
    """
    cfg = settings or SineSettings()
    findings: list[Finding] = []
    t = samples["time_s"].to_numpy(dtype=float)
    x = samples["displacement"].to_numpy(dtype=float)
    f = (
        samples["force"].to_numpy(dtype=float)
        if "force" in samples.columns
        else np.full(t.size, np.nan)
    )
    cur = samples["cvv_current"].to_numpy(dtype=float)
    v1 = samples["valve1"].to_numpy().astype(bool)
    v2 = samples["valve2"].to_numpy().astype(bool)
    v = np.asarray(velocity, dtype=float)
    channels = ChannelView.of(samples)

    seg = segments if segments is not None else pd.DataFrame()
    has_markers = len(seg) > 0 and "t_start_s" in seg.columns
    sine_segs = (
        seg[seg["kind"].astype(str) == "sine"].reset_index(drop=True)
        if has_markers and "kind" in seg.columns
        else pd.DataFrame()
    )
    if has_markers and len(sine_segs) == 0:
        return None
    f, spikes = _despiked(f)  # (a Hampel filter of the whole run: only where sines may be)

    # a record written by another tool may lack the sine fields: the cycle's own length is then
    # its period, and the settings' settling cycles count (both said in the findings)
    seg_freqs = _record_field(sine_segs, "sine_frequency_Hz")
    seg_settling = _record_field(sine_segs, "sine_settling_cycles")
    rows: list[dict[str, Any]] = []
    after_control = 0
    for i0, i1 in cycle_bounds(v):
        if t[i1] >= controlled_until_s:
            after_control += 1
            continue
        seg_index, cycle_no, settling = -1, -1, -1
        if len(sine_segs):
            # the whole cycle inside the segment, give or take a quarter period of servo lag
            length = float(t[i1] - t[i0])
            freqs = np.where(np.isfinite(seg_freqs), seg_freqs, 1.0 / length if length > 0 else 0)
            inside = (sine_segs["t_start_s"].to_numpy(dtype=float) - 0.25 / freqs <= t[i0]) & (
                t[i1] <= sine_segs["t_end_s"].to_numpy(dtype=float) + 0.25 / freqs
            )
            if not inside.any():
                continue
            j = int(np.argmax(inside))
            freq = float(freqs[j])
            seg_index = int(sine_segs["index"].iat[j])
            cycle_no = math.floor((t[i0] - float(sine_segs["t_start_s"].iat[j])) * freq + 0.5)
            settling = (
                int(seg_settling[j]) if math.isfinite(seg_settling[j]) else cfg.settling_cycles
            )
        found = fit_cycle(t, x, i0, i1)
        if found is None or found[0].amplitude < MIN_AMPLITUDE_M:
            continue
        fit, i0, i1 = found
        frac = fit.residual / fit.amplitude
        row: dict[str, Any] = {
            "t_start_s": t[i0],
            "t_end_s": t[i1],
            "segment": seg_index,
            "cycle": cycle_no,
            "frequency_Hz": fit.omega / (2.0 * math.pi),
            "amplitude_m": fit.amplitude,
            "centre_m": fit.centre,
            "residual_fraction": frac,
            "sinusoidal": frac <= cfg.max_residual_fraction,
            "cvv_current_A": float(np.nanmean(cur[i0:i1]))
            if np.isfinite(cur[i0:i1]).any()
            else math.nan,
            "valve1": bool(v1[i0]),
            "valve2": bool(v2[i0]),
            "uniform_state": bool((v1[i0:i1] == v1[i0]).all() and (v2[i0:i1] == v2[i0]).all()),
            "settling": cycle_no >= 0 and cycle_no < settling,
        }
        # peak compression velocity where ω(t - t_mid) - phase = -π/2 (x rising through c)
        tt, ff = t[i0 : i1 + 1], f[i0 : i1 + 1]
        period = 2.0 * math.pi / fit.omega
        # the gas spring force: the connected accumulator(s)' oil pressure × area, chosen as
        # the constant-velocity F–V chooses its downstream pressure
        gas = downstream_pressure(channels, i0, i1 + 1) if piston_area_m2 is not None else None
        gg = piston_area_m2 * gas.values if gas is not None and piston_area_m2 else None
        # both accumulators open: the most by which their mean misses the pressure the flow
        # works against (``fv.downstream_pressure``), as a force
        gap = (
            piston_area_m2 * gas.half_gap
            if gas is not None and gas.half_gap is not None and piston_area_m2
            else None
        )
        # the friction at each peak, load cell − p_strut·A (what a load-cell zero drift moves
        # alike in both directions: ``_zero_drift``)
        ps = channels.p_strut[i0 : i1 + 1]
        friction = ff - piston_area_m2 * ps if piston_area_m2 and np.isfinite(ps).any() else None
        row["gas_force_source"] = gas.source if gas is not None else "no piston area"
        for direction, target in (("compression", -0.5 * math.pi), ("rebound", 0.5 * math.pi)):
            tp = fit.t_mid + (target + fit.phase) / fit.omega
            tp = tt[0] + (tp - tt[0]) % period
            force, n_used, force_se = _peak_fit(tt, ff, tp, fit.omega)
            sign = 1.0 if direction == "compression" else -1.0
            row[f"t_peak_{direction}_s"] = tp
            row[f"velocity_{direction}_m_s"] = sign * fit.omega * fit.amplitude
            row[f"force_{direction}_N"] = force
            row[f"force_samples_{direction}"] = n_used
            # the gas force at the same instant, and the force less it (one quadratic over
            # the samples where both are finite: the same window, the same smoothing)
            g_peak, less, less_se = math.nan, math.nan, math.nan
            if gg is not None:
                g_peak, n_gas = _peak_force(tt, gg, tp, fit.omega)
                if n_used and n_gas >= MIN_GAS_FRACTION * n_used:
                    less, _, less_se = _peak_fit(tt, ff - gg, tp, fit.omega)
                else:
                    g_peak = math.nan
            row[f"force_{direction}_se_N"] = force_se
            row[f"gas_force_{direction}_N"] = g_peak
            row[f"force_{direction}_less_gas_N"] = less
            row[f"force_{direction}_less_gas_se_N"] = less_se
            row[f"downstream_split_{direction}_N"] = (
                abs(_peak_force(tt, gap, tp, fit.omega)[0]) if gap is not None else 0.0
            )
            row[f"friction_{direction}_N"] = (
                _peak_force(tt, friction, tp, fit.omega)[0] if friction is not None else math.nan
            )
        # the force at the stroke's ends (velocity zero: no damping), the bound on the gas
        # force the crank-dyno convention may leave in (module docstring)
        t_bottom = fit.t_mid + (fit.phase + math.pi) / fit.omega
        t_bottom = tt[0] + (t_bottom - tt[0] + 0.25 * period) % period - 0.25 * period
        ends = [_force_near(t, f, tb, fit.omega) for tb in (t_bottom, t_bottom + period)]
        row["force_bottom_N"] = float(np.mean(ends)) if np.isfinite(ends).all() else math.nan
        row["force_top_N"] = _force_near(t, f, t_bottom + 0.5 * period, fit.omega)
        dx = np.diff(x[i0 : i1 + 1])
        fm = 0.5 * (ff[1:] + ff[:-1])
        ok = np.isfinite(dx) & np.isfinite(fm)
        row["energy_J"] = float(np.sum(fm[ok] * dx[ok])) if ok.all() else math.nan
        rows.append(row)

    if after_control:
        findings.append(
            Finding(
                "warning",
                "sine",
                f"{after_control} cycle(s) ending after control of the bench ended (at "
                f"{controlled_until_s:.3f} s) are no measurements and were left out",
            )
        )
    cycles = pd.DataFrame(rows)
    if not len(cycles) or not cycles["sinusoidal"].any():
        if len(sine_segs):
            findings.append(
                Finding(
                    "warning",
                    "sine",
                    f"{len(sine_segs)} sine segment(s) but no cycle sinusoidal within "
                    f"{100 * cfg.max_residual_fraction:g} % of its amplitude "
                    f"({len(cycles)} cycles looked at): no peak-velocity F–V points",
                )
            )
            return SineResult(cycles, pd.DataFrame(), pd.DataFrame(), pd.DataFrame(), findings)
        return None

    # test points: sine segments, or trains of like cycles found in the data
    if has_markers:
        cycles["point"] = cycles["segment"]
        unsaid = [
            what
            for what, values in (
                ("their frequency (sine_frequency_Hz): cycles are counted at the period each "
                 "cycle lasted", seg_freqs),
                (f"their settling cycles (sine_settling_cycles): the first "
                 f"{cfg.settling_cycles} cycle(s) of each count as settling", seg_settling),
            )
            if not np.isfinite(values).all()
        ]  # fmt: skip
        if unsaid:
            findings.append(
                Finding(
                    "warning",
                    "sine",
                    "the records of the sine segments do not give " + "; nor ".join(unsaid),
                )
            )
    else:
        point = np.full(len(cycles), -1, dtype=np.int64)
        ref: Any = None  # the train's last sinusoidal cycle
        step = float(np.median(np.diff(t)))
        last_end, current = -math.inf, -1
        for k, b in enumerate(iter_rows(cycles)):
            # the next cycle of a train starts where the last ended and lasts about as long
            joins = (
                ref is not None
                and abs(b.t_start_s - last_end)
                <= TRAIN_GAP_PERIODS / ref.frequency_Hz + TRAIN_GAP_SAMPLES * step
                and abs((b.t_end_s - b.t_start_s) * ref.frequency_Hz - 1.0) < TRAIN_LENGTH_TOLERANCE
            )
            if b.sinusoidal:
                if not (joins and _alike(ref, b)):
                    current += 1
                ref = b
                point[k] = current
            elif joins:  # a distorted cycle inside a train: counted there, not used
                point[k] = current
            else:
                ref = None
            last_end = b.t_end_s
        cycles["point"] = point
        cycles = cycles[cycles["point"] >= 0].reset_index(drop=True)
        cycles["cycle"] = cycles.groupby("point").cumcount()
        cycles["settling"] = cycles["cycle"] < cfg.settling_cycles
        findings.append(
            Finding(
                "info",
                "sine",
                "no segment markers: sine cycles found in the data; the first "
                f"{cfg.settling_cycles} cycle(s) of each point count as settling",
            )
        )
    cycles["used"] = cycles["sinusoidal"] & cycles["uniform_state"] & ~cycles["settling"]

    temp_t, temp_k = temperature_channel(conditions)
    if temp_t is not None and temp_k is not None:
        cycles["temperature_K"] = [
            mean_between(temp_t, temp_k, a, b)
            for a, b in zip(cycles["t_start_s"], cycles["t_end_s"], strict=True)
        ]

    static = _static_forces(t, x, v, f, v1, v2, cycles)
    points = _points(cycles, static, temp_t is not None)
    drift = _zero_drift(cycles)
    if drift is not None:
        points, said = drift.judge(points, cycles)
        findings.append(said)
    loops = _loops(t, x, v, f, cycles, static)
    bad = ~cycles["settling"] & ~(cycles["sinusoidal"] & cycles["uniform_state"])
    n_bad = int(bad.sum())
    findings.append(
        Finding(
            "info" if n_bad == 0 else "warning",
            "sine",
            f"sine cycles: {int(cycles['used'].sum())} used, "
            f"{int(cycles['settling'].sum())} settling (not averaged), "
            f"{n_bad} excluded as not sinusoidal (RMS fit residual above "
            f"{100 * cfg.max_residual_fraction:g} % of the amplitude) or with a valve change",
        )
    )
    if spikes:
        findings.append(
            Finding(
                "info",
                "sine",
                f"{spikes} force sample(s) further than {OUTLIER_SIGMAS:g} robust σ from the "
                f"median of the {SPIKE_MEDIAN_SAMPLES} around them (spikes) were replaced, with "
                "their neighbours, by the line between the clean samples either side, for the "
                "peak forces, the loops and the energies",
            )
        )
    if len(points):
        findings.append(_gas_force_finding(points))
    return SineResult(cycles, points, loops, static, findings)


def _gas_force_finding(points: pd.DataFrame) -> Finding:
    """How the gas spring force was taken out of the peak forces, row by row."""
    method = points["gas_force_method"]
    n_p, n_r = int((method == METHOD_PRESSURE).sum()), int((method == METHOD_REST).sum())
    n_none = len(points) - n_p - n_r
    parts = []
    if n_p:
        sources = sorted(set(points.loc[method == METHOD_PRESSURE, "gas_force_source"]))
        parts.append(
            f"measured at each peak ({', '.join(sources)}, as the constant-velocity F–V takes "
            f"it) for {n_p}"
        )
    if n_r:
        rest = points[method == METHOD_REST]
        bound = rest["gas_force_left_bound_N"].to_numpy(dtype=float)
        worst = f"{np.nanmax(bound):.3g} N" if np.isfinite(bound).any() else "unknown"
        parts.append(
            f"the rest's force at the sine centre (crank-dyno convention: no accumulator "
            f"pressure recorded) for {n_r}, whose gas force at the centre crossings need not be "
            "the rest's (a gas whose temperature lags): the gas force it may leave in, up to "
            f"the spring force's range over the cycle (at most {worst}), is in their ± "
            "(gas_force_left_bound_N)"
        )
    if n_none:
        parts.append(f"nothing (no accumulator pressure, no rest at the centre) for {n_none}")
    return Finding(
        "info" if n_p == len(points) else "warning",
        "sine",
        f"gas (spring) force taken out of the peak forces of the {len(points)} sine F–V row(s) "
        "(gas_force_method): " + "; ".join(parts),
    )


def _record_field(segments: pd.DataFrame, name: str) -> np.ndarray:
    """A numeric field of the segment records, NaN where a record lacks it or is not a number."""
    if name not in segments.columns:
        return np.full(len(segments), math.nan)
    return pd.to_numeric(segments[name], errors="coerce").to_numpy(dtype=float)


def _alike(a: Any, b: Any) -> bool:
    """Two sinusoidal cycles of one test point: frequency, amplitude, valves and current."""
    return bool(
        abs(b.frequency_Hz - a.frequency_Hz) <= TRAIN_TOLERANCE * a.frequency_Hz
        and abs(b.amplitude_m - a.amplitude_m) <= TRAIN_TOLERANCE * a.amplitude_m
        and (b.valve1, b.valve2) == (a.valve1, a.valve2)
        and (
            (math.isnan(a.cvv_current_A) and math.isnan(b.cvv_current_A))
            or abs(b.cvv_current_A - a.cvv_current_A) <= CURRENT_TOLERANCE_A
        )
    )


def _static_forces(
    t: np.ndarray,
    x: np.ndarray,
    v: np.ndarray,
    f: np.ndarray,
    v1: np.ndarray,
    v2: np.ndarray,
    cycles: pd.DataFrame,
) -> pd.DataFrame:
    """Per point: the static force of the last rest at its centre before it (module doc)."""
    rests = _rests(t, x, v)
    rows = []
    for key, grp in cycles.groupby("point", sort=True):
        point: Any = key
        t0 = float(grp["t_start_s"].min())
        centre = float(grp["centre_m"].median())
        amp = float(grp["amplitude_m"].median())
        tol = max(REST_POSITION_TOLERANCE * amp, REST_POSITION_MIN_M)
        state = (bool(grp["valve1"].iloc[0]), bool(grp["valve2"].iloc[0]))
        best = None
        for s, e in rests:
            if t[s] >= t0:
                break
            xs = float(np.nanmean(x[s:e]))
            if abs(xs - centre) <= tol and (bool(v1[s]), bool(v2[s])) == state:
                fs = f[s:e][np.isfinite(f[s:e])]
                if fs.size:
                    best = (s, e, xs, fs)
        row: dict[str, Any] = {"point": point, "centre_m": centre, "found": best is not None}
        if best is not None:
            s, e, xs, fs = best
            mean = robust_mean(fs)
            row |= {
                "t_start_s": t[s],
                "t_end_s": t[e - 1],
                "position_m": xs,
                "force_N": mean.value,
                "force_std_N": float(fs.std(ddof=1)) if fs.size > 1 else math.nan,
                "samples": int(fs.size),
                "force_se_N": mean.se,
                "effective_samples": mean.n_eff,
                "samples_rejected": mean.n_rejected,
            }
        else:
            row |= {"force_N": math.nan, "samples": 0}
        rows.append(row)
    return pd.DataFrame(rows)


def _points(cycles: pd.DataFrame, static: pd.DataFrame, with_temperature: bool) -> pd.DataFrame:
    by_point: dict[int, Any] = {int(r.point): r for r in iter_rows(static)}
    rows = []
    for key, grp in cycles.groupby("point", sort=True):
        point: Any = key
        used = grp[grp["used"]]
        st = by_point.get(int(point))
        rest = st is not None and bool(st.found)
        f0, f0_se = (
            (float(st.force_N), float(st.force_se_N))
            if st is not None and rest
            else (math.nan, math.nan)
        )
        for direction in ("compression", "rebound"):
            total = used[f"force_{direction}_N"].to_numpy(dtype=float)
            less = used[f"force_{direction}_less_gas_N"].to_numpy(dtype=float)
            ok = np.isfinite(total)
            # the gas force measured at every used peak: subtracted there; else the rest's
            # force (the crank-dyno convention), with the bound on what it leaves in
            fit_se = used[f"force_{direction}_se_N"].to_numpy(dtype=float)[ok]
            if ok.any() and np.isfinite(less[ok]).all():
                method = METHOD_PRESSURE
                forces = less[ok]
                fit_se = used[f"force_{direction}_less_gas_se_N"].to_numpy(dtype=float)[ok]
                gas = used[f"gas_force_{direction}_N"].to_numpy(dtype=float)[ok]
                # both accumulators open: the split's bound is the same at every like peak,
                # common to the cycles (it does not average out with them)
                split = used[f"downstream_split_{direction}_N"].to_numpy(dtype=float)[ok]
                split_bound = float(np.nanmean(split)) if np.isfinite(split).any() else 0.0
                gas_mean, common_se, bound = float(gas.mean()), split_bound, math.nan
                sources = sorted(set(used["gas_force_source"].astype(str)))
                source = "+".join(sources) + " × piston area"
            elif rest:
                method = METHOD_REST
                forces = total[ok] - f0
                gas_mean = f0
                bound = _gas_left_bound(used[ok], f0)
                # the rest's error and the gas force left in are common to every cycle of the
                # point: they add to the standard error of the mean of the cycles, they do not
                # average out with them
                common_se = math.hypot(f0_se, bound) if math.isfinite(bound) else f0_se
                source = "rest at the sine's centre"
            else:
                method, forces, gas_mean, common_se, bound = (
                    METHOD_NONE, total[ok], math.nan, 0.0, math.nan
                )  # fmt: skip
                source = "none"
            n = int(forces.size)
            vel = used[f"velocity_{direction}_m_s"].to_numpy(dtype=float)[ok]
            std = float(forces.std(ddof=1)) if n > 1 else math.nan
            row: dict[str, Any] = {
                "point": int(point),
                "segment": int(grp["segment"].iloc[0]),
                "direction": direction,
                "cvv_current_A": float(grp["cvv_current_A"].mean()),
                "accumulators": accumulator_label(
                    bool(grp["valve1"].iloc[0]), bool(grp["valve2"].iloc[0])
                ),
                "frequency_Hz": float(used["frequency_Hz"].mean()) if n else math.nan,
                "amplitude_m": float(used["amplitude_m"].mean()) if n else math.nan,
                "velocity_m_s": float(vel.mean()) if n else math.nan,
                "velocity_std_m_s": float(vel.std(ddof=1)) if n > 1 else math.nan,
                "force_N": float(forces.mean()) if n else math.nan,
                "force_std_N": std,
                "force_sem_N": math.hypot(_cycles_se(std, fit_se), common_se)
                if n > 1
                else math.nan,
                "cycles": n,
                "cycles_excluded": int(
                    (~grp["settling"] & ~(grp["sinusoidal"] & grp["uniform_state"])).sum()
                ),
                "cycles_settling": int(grp["settling"].sum()),
                "static_force_N": f0,
                "static_removed": method == METHOD_REST,
                "energy_per_cycle_J": float(used["energy_J"].mean()) if n else math.nan,
                "energy_std_J": float(used["energy_J"].std(ddof=1)) if n > 1 else math.nan,
            }
            if with_temperature:
                temps = used["temperature_K"].to_numpy(dtype=float)[ok]
                row["temperature_K"] = float(np.mean(temps)) if n else math.nan
                row |= _drift(temps, forces)
            row["static_force_se_N"] = f0_se
            row["gas_force_method"] = method
            row["gas_force_source"] = source
            row["gas_force_N"] = gas_mean
            row["gas_force_left_bound_N"] = bound
            split_bound = common_se if method == METHOD_PRESSURE else 0.0
            row["downstream_split_bound_N"] = split_bound
            row["status"] = _point_status(n, row["force_N"], row["force_sem_N"], method, bound)
            alone = math.sqrt(max(row["force_sem_N"] ** 2 - split_bound**2, 0.0))
            if (
                split_bound > 0
                and row["status"] != "ok"
                and _point_status(n, row["force_N"], alone, method, bound) == "ok"
            ):
                row["status"] = (
                    "uncertain: both accumulators open, the pressure the flow works against "
                    "lies between their oil sides (weighted by the SV10 passages' conductances, "
                    f"not recorded): ± {split_bound:.3g} N at the peaks"
                )
            rows.append(row)
    return pd.DataFrame(rows)


#: a load-cell zero drift is found when the slope of the peaks' friction sum on time differs from
#: zero by more than this many of its standard errors (a line through a few hundred cycles: 4 σ
#: keeps a chance find below 1 in 10 000)
ZERO_DRIFT_SIGMAS = 4.0
#: ... and moves a peak by more than this [N] over the run (below it the points' own ± cover it)
ZERO_DRIFT_MIN_N = 1.0
#: fewest used cycles behind a drift
ZERO_DRIFT_MIN_CYCLES = 6


@dataclass(frozen=True)
class ZeroDrift:
    """A load-cell zero that moves over the run (``_zero_drift``): the slope of its peaks'
    friction on time [N/s] with its standard error, from ``n`` cycles, and the time [s] from
    which the change is counted: the run's first sample (a zero set before the run; the line
    through the cycles says nothing of when it was right, and the run's start is the earliest
    it can have been)."""

    slope_N_s: float
    se_N_s: float
    n: int
    t0_s: float

    def judge(self, points: pd.DataFrame, cycles: pd.DataFrame) -> tuple[pd.DataFrame, Finding]:
        """The points with the drift since the run's start at each point's mean time
        (``zero_drift_N``); an "ok" point it moves by more than its ± is "uncertain"."""
        used = cycles[cycles["used"]]
        t_mid = used.groupby("point")["t_start_s"].mean()
        moved = self.slope_N_s * (points["point"].map(t_mid).to_numpy(dtype=float) - self.t0_s)
        out = points.assign(zero_drift_N=moved)
        sem = out["force_sem_N"].to_numpy(dtype=float)
        hit = (out["status"] == "ok").to_numpy() & ~(np.abs(moved) <= sem)
        words = [
            f"uncertain: the load cell's zero drifts ({self.slope_N_s * 60:+.3g} N/min), "
            f"{m:+.3g} N at this point since the run's start, beyond its ± {e:.2g} N"
            for m, e in zip(moved, sem, strict=True)
        ]
        out["status"] = np.where(hit, words, out["status"])
        finding = Finding(
            "warning",
            "sine",
            f"the load cell's zero drifts by {self.slope_N_s * 60:+.3g} ± {self.se_N_s * 60:.2g} "
            f"N/min over the sine cycles: the friction at the peaks (load cell − p_strut·A) "
            f"moves alike in compression and rebound over {self.n} cycles, which a friction "
            "that changes with speed or temperature does not (it grows or falls in magnitude "
            "in both). Every peak force carries the drift since it was right: "
            f"{int(hit.sum())} point(s) it moves by more than their ± are not 'ok' "
            "(sine_fv.csv zero_drift_N: since the run's start). Zero the load cell, or "
            "measure the drift at rests between the points",
        )
        return out, finding


def _zero_drift(cycles: pd.DataFrame) -> ZeroDrift | None:
    """The load cell's zero drift from the used cycles' friction at the two peaks: their sum
    (compression + rebound, signed) is the friction's asymmetry plus twice the zero; a friction
    that changes with speed or temperature changes both magnitudes alike and leaves the sum,
    a zero drift moves it by twice the drift. The least-squares slope of half the sum on the
    cycle's time, its standard error from the residuals (at least ``ZERO_DRIFT_MIN_CYCLES``
    cycles); found when beyond ``ZERO_DRIFT_SIGMAS`` of it and ``ZERO_DRIFT_MIN_N`` over the
    cycles' span, else None."""
    if "friction_compression_N" not in cycles.columns:
        return None
    used = cycles[cycles["used"]]
    half = 0.5 * (
        used["friction_compression_N"].to_numpy(dtype=float)
        + used["friction_rebound_N"].to_numpy(dtype=float)
    )
    t = used["t_start_s"].to_numpy(dtype=float)
    ok = np.isfinite(half) & np.isfinite(t)
    if ok.sum() < ZERO_DRIFT_MIN_CYCLES or np.ptp(t[ok]) <= 0:
        return None
    t, half = t[ok], half[ok]
    tc = t - t.mean()
    slope = float(np.sum(tc * (half - half.mean())) / np.sum(tc * tc))
    resid = half - half.mean() - slope * tc
    se = math.sqrt(float(np.sum(resid**2)) / (t.size - 2) / float(np.sum(tc * tc)))
    span = abs(slope) * float(np.ptp(t))
    if not (abs(slope) > ZERO_DRIFT_SIGMAS * se and span > ZERO_DRIFT_MIN_N):
        return None
    return ZeroDrift(slope, se, int(t.size), 0.0)


def _cycles_se(std: float, fit_se: np.ndarray) -> float:
    """Standard error of the mean of ``fit_se.size`` cycles' peak forces: their scatter
    (std/√n), at least what each cycle's own fit leaves (√Σse²/n): two or three cycles that
    happen to agree say little about the noise in each."""
    n = fit_se.size
    own = math.sqrt(float(np.sum(fit_se**2))) / n if np.isfinite(fit_se).all() else 0.0
    return max(std / math.sqrt(n), own)


def _gas_left_bound(used: pd.DataFrame, f0: float) -> float:
    """The most gas force the crank-dyno convention may leave in a point's peak forces [N]:
    the gas force at a centre crossing lies between its values at the stroke's ends, so the
    mean offset from the rest's force is at most the larger of (mean top-end force − rest)
    and (rest − mean bottom-end force) (module docstring); NaN without both ends."""
    top = used["force_top_N"].to_numpy(dtype=float)
    bottom = used["force_bottom_N"].to_numpy(dtype=float)
    if not (top.size and np.isfinite(top).all() and np.isfinite(bottom).all()):
        return math.nan
    return max(float(top.mean()) - f0, f0 - float(bottom.mean()), 0.0)


def _point_status(n: int, force: float, sem: float, method: str, bound: float) -> str:
    """ "ok" for a peak-velocity point from at least ``MIN_CYCLES_FOR_STATUS`` used cycles whose
    standard error (with the rest's and the gas-force bound where the crank-dyno convention
    is used) is within ``max(fv.MAX_REL_SE·|F|, fv.MAX_ABS_SE_N)`` (as a constant-velocity
    point's), with the gas force subtracted; else what it lacks."""
    if n < MIN_CYCLES_FOR_STATUS:
        return (
            f"too few cycles ({n} used < {MIN_CYCLES_FOR_STATUS}): no scatter between cycles "
            "to give its standard error"
        )
    limit = max(MAX_REL_SE * abs(force), MAX_ABS_SE_N)
    if method == METHOD_REST and not (math.isfinite(bound) and bound <= limit):
        said = (
            f"up to {bound:.3g} N (the spring force's range over the cycle)"
            if math.isfinite(bound)
            else "an unknown amount (the stroke's ends not measured)"
        )
        return (
            "uncertain: no accumulator pressure recorded, the rest's force subtracted "
            "(crank-dyno convention): the gas force at the centre crossings may differ from "
            f"the rest's by {said}, above {limit:.3g} N (in the ± {sem:.3g} N)"
        )
    if not (math.isfinite(sem) and sem <= limit):
        return f"uncertain: standard error {sem:.3g} N above {limit:.3g} N"
    if method == METHOD_NONE:
        return (
            "total force: no accumulator pressure recorded and no rest at the sine's centre "
            "measured the static force"
        )
    return "ok"


def _drift(temps: np.ndarray, forces: np.ndarray) -> dict[str, float]:
    """Slope of peak force against temperature [N/K] and its standard error."""
    ok = np.isfinite(temps) & np.isfinite(forces)
    tk, fk = temps[ok], forces[ok]
    if tk.size < MIN_CYCLES_FOR_DRIFT or np.ptp(tk) < MIN_DRIFT_SPAN_K:
        return {"force_temperature_slope_N_K": math.nan, "force_temperature_slope_se_N_K": math.nan}
    # the least-squares line and its slope's standard error from the residuals (n − 2 dof),
    # from three cycles on
    tc = tk - tk.mean()
    sxx = float(tc @ tc)
    slope = float(tc @ (fk - fk.mean())) / sxx
    resid = fk - fk.mean() - slope * tc
    se = math.sqrt(float(resid @ resid) / (tk.size - 2) / sxx) if tk.size > 2 else math.nan
    return {"force_temperature_slope_N_K": slope, "force_temperature_slope_se_N_K": se}


def _loops(
    t: np.ndarray,
    x: np.ndarray,
    v: np.ndarray,
    f: np.ndarray,
    cycles: pd.DataFrame,
    static: pd.DataFrame,
) -> pd.DataFrame:
    """F–D and F–V loops: the middle used cycle of each point, static force removed."""
    by_point: dict[int, Any] = {int(r.point): r for r in iter_rows(static)}
    parts = []
    for key, grp in cycles.groupby("point", sort=True):
        point: Any = key
        used = grp[grp["used"]]
        if not len(used):
            continue
        c: Any = used.iloc[len(used) // 2]
        sel = (t >= c.t_start_s) & (t <= c.t_end_s)
        st = by_point.get(int(point))
        f0 = float(st.force_N) if st is not None and bool(st.found) else 0.0
        parts.append(
            pd.DataFrame(
                {
                    "point": int(point),
                    "cycle": int(c.cycle),
                    "frequency_Hz": float(c.frequency_Hz),
                    "cvv_current_A": float(c.cvv_current_A),
                    "time_s": t[sel],
                    "displacement_m": x[sel],
                    "velocity_m_s": v[sel],
                    "force_N": f[sel] - f0,
                }
            )
        )
    return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame()


def without_sine_regions(regions: pd.DataFrame, sine: SineResult) -> pd.DataFrame:
    """Constant-velocity regions minus those inside sine cycles (a sine's velocity is nearly
    constant around its peak, but that is the peak-velocity point, not a stroke)."""
    if not len(regions) or not len(sine.cycles):
        return regions
    mid = 0.5 * (
        regions["t_start_s"].to_numpy(dtype=float) + regions["t_end_s"].to_numpy(dtype=float)
    )
    starts = sine.cycles["t_start_s"].to_numpy(dtype=float)
    ends = sine.cycles["t_end_s"].to_numpy(dtype=float)
    inside = ((mid[:, None] >= starts[None, :]) & (mid[:, None] <= ends[None, :])).any(axis=1)
    return regions[~inside].reset_index(drop=True)

"""Constant-velocity regions: found in the data and matched to the recorded segments (thesis
section 3.3, step 2 of the recipe in ``rigctl.analysis.fv``).

Only measurements are measured
------------------------------
A region may only lie where the bench ran under control and the plan asked for a constant
velocity (``measurement_mask``):

* nothing after the end of control: the first ``abort``, ``limit`` or ``safe state`` (event or
  command), an event of severity ``error``, a ``fault`` event after the first segment started (a
  fault's onset; faults announced before the first segment are conditions of the whole run and
  stay findings), or the first sample flagged ``limit``/``fault``;
* with segment markers, only inside the commanded constant-velocity phase of a ``stroke``
  segment: from its start plus the acceleration time ``|v|/a`` to the end of its cruise
  ``(d - a·t_a²)/|v|`` later (trajectory profile of ``rigctl.rig.trajectory``; the whole
  segment when the marker lacks ``accel_m_s2`` or ``stroke_m``). ``move``, ``hold`` and ``dwell``
  segments position the strut; they are never F–V points (``moves_table`` lists them apart);
* nothing across a gap (a region never spans two contiguous blocks).

Without segment markers the same rules apply to what the data shows (the events and flags for
the end of control, velocity plateaus for the strokes), and a finding says the regions were found
from the data alone.

Conditions (CVV current, valves)
--------------------------------
A region has one CVV current and one valve state. With segment markers the current is the
*commanded* one (the segment's ``cvv_current_A``, changed at the position of an ``actions``
entry), the valves are the recorded SV10 commands. Without them the current is the measured
one, and a level detector splits it (``current_levels``): the mean over the ``LEVEL_WINDOW_S``
after a sample against the mean over the same time before it; a change of more than half of
``CURRENT_STEP_A``, or of ``LEVEL_NOISE_FACTOR`` times the noise of that difference when it is
larger, is a new level, placed at the largest difference. Over 25 ms at 2 kHz the difference
of two means has 0.3 mA of noise for 1 mA rms of shunt noise, and PWM ripple above a few tens
of Hz mostly averages out; but a noisier current channel (12 mA rms at 1 kHz: 3.4 mA on the
difference, plus what is left of an aliased PWM ripple) would cross 5 mA every few tenths of a
second and chop every stroke into pieces. So the noise of the difference is measured from the
run itself, robustly (1.4826 × the median absolute deviation of the difference over the whole
run: the level changes are a few windows in thousands, which the median ignores), and the
threshold scales with it (``current_level_noise``); a finding states the channel's noise (from
its sample-to-sample differences), that of the difference, and the smallest current change
resolved (a sample-to-sample step test would break at every quantisation step).

Settling after a CVV current change
-----------------------------------
A region is the valve at one current, so it starts only once the valve has settled after a
change and ends before it leaves its old current (``cvv_settling``). The changes are the level
changes of the *measured* current (``current_levels``), whether a command (a segment's current,
an ``actions`` entry) or nothing recorded made them; the commanded ones split the regions as
well (see "Conditions"), and a change the measured current shows breaks a region even where no
command does (its rows then carry the commanded current and fail the tracking check of
``rigctl.analysis.fv``). About each change the current is judged by its mean over
``SETTLE_MEAN_S`` against the medians of the levels before and after, within a band of the
larger of half ``CURRENT_STEP_A`` (a region's current is known to that, as a smaller change
makes no new region) and ``LEVEL_NOISE_FACTOR`` times that mean's noise, measured from the run
(robustly, about each level's median): the current has left its old level after the last
sample whose mean over the next ``SETTLE_MEAN_S`` is still within the band, and has settled at
the first sample from which its mean over the last ``SETTLE_MEAN_S`` stays within the band of
the new level for ``SETTLE_HOLD_S``. A coil's L/R lag of τ = 8-15 ms settles to 5 mA of a
0.7 A step in τ·ln(0.7/0.005) ≈ 5 τ, 40-75 ms. The measured current is the coil's; the spool
lags it (``cvv_time_constant_s``, τ_v of ``rigctl.model.strut``, which ``rigctl identify``
measures). When the run's model record, the rig file or ``--params`` states τ_v, the test is
made on the measured current passed through that first-order lag; when none does (only the
thesis prototype's 0 s, which is no valve's measurement), on the measured current alone, and
the finding says that the spool's lag is not in the settling. A change commanded on a bench
whose current is not measured has no known settling: the first region after it is not "ok"
and says why (``CvvSettling.unknown``).

Regions in the data
-------------------
A sample is *steady* when, over a centred window of one differentiator length, the velocity varies
by less than ``max(rel_tol·|v|, abs_tol)`` and ``|v|`` exceeds the still-stand threshold;
``abs_tol`` is raised to a multiple of the velocity noise estimated from the displacement residual,
so noisy data cannot produce false plateaux. Contiguous runs of steady, allowed samples with one
condition form a region; each region is trimmed by ``trim_s`` at both ends (the reversal transient,
the 256 Hz pressure filter and the SV10 delay after a switch are outside the average) and kept when
at least ``min_duration_s``, and at least one window of the differentiator that measured its
velocity, remains (a shorter region's velocity rests on samples outside it). The regions are then
cross-checked with the recorded segment markers: a region outside any segment, a region whose
velocity differs from its segment's nominal velocity, and a constant-velocity segment with no region
are reported as ``Finding``s, never dropped silently. Strokes of a few mm/s (the friction procedure)
are below the main pass' noise floor; a second pass with a tenth of the bandwidth finds them
(``find_regions_two_pass``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import pandas as pd

from rigctl.analysis._ripple import RippleLine, find_ripple, period_average
from rigctl.analysis._robust import median_step
from rigctl.analysis._windows import level_differences, window_means
from rigctl.analysis.conditioning import (
    Differentiator,
    Kinematics,
    _ranges,
    design_differentiator,
    savgol_coeffs,
    smooth_derivative,
)
from rigctl.analysis.findings import Finding
from rigctl.recording.schema import FLAG_FAULT, FLAG_LIMIT

#: relative velocity tolerance of a plateau (the thesis' regions are constant to a few %)
DEFAULT_REL_TOL = 0.03
#: smallest absolute velocity tolerance [m/s]
DEFAULT_ABS_TOL_M_S = 0.5e-3
#: the absolute tolerance is at least this many velocity-noise standard deviations (the spread
#: over a window is max - min, about ±3 sigma of a correlated noise)
NOISE_TOL_FACTOR = 8.0
#: below this speed [m/s] the actuator is taken to be standing still (no region)
DEFAULT_STILL_M_S = 1.0e-3
#: what is cut from each end of a region [s], beyond the half window the steadiness test already
#: loses: the settling of the 256 Hz pressure filter (a few ms) and of the hydraulics
DEFAULT_TRIM_S = 0.005
#: what is cut after a valve switch [s]: the SV10-24 delay, eq. 4.18 (42 ms at no pressure drop,
#: about 85 ms at 10 MPa)
DEFAULT_SWITCH_SETTLE_S = 0.1
#: shortest usable region after trimming [s]
DEFAULT_MIN_DURATION_S = 0.02
#: a CVV current change larger than this [A] starts a new region
CURRENT_STEP_A = 0.01
#: the level detector compares the mean current over this time [s] after a sample with the mean
#: over the same time before it
LEVEL_WINDOW_S = 0.025
#: a level change is at least this many times the measured noise of the level detector's
#: difference of means: a correlated noise (one window long) over an hour at 10 kHz has about
#: 10^5 independent values, whose largest is 4.5 σ; a sinusoidal residue of PWM ripple has a
#: robust σ of about its amplitude
LEVEL_NOISE_FACTOR = 6.0
#: segment kinds that are measurements (the others position the strut)
MEASURING_KINDS = ("stroke",)
#: region velocity vs segment nominal: reported when off by more than this fraction ...
NOMINAL_REL_TOL = 0.05
#: ... and more than this [m/s] (the servo's error and the velocity noise of a slow stroke) ...
NOMINAL_ABS_TOL_M_S = 2e-3
#: ... but never more than this fraction of the nominal speed: a 1 mm/s stroke measured at
#: 3 mm/s (the slip phases of a stick-slip motion) does not agree with its plan
NOMINAL_MAX_REL_TOL = 0.5
#: a segment with more regions than this that disagree with its nominal speed gets one finding
#: for them all (a stick-slip motion cuts a slow stroke into a slip per period: hundreds)
MAX_DISAGREEMENTS_LISTED = 3


@dataclass(frozen=True)
class RegionSettings:
    rel_tol: float = DEFAULT_REL_TOL
    abs_tol_m_s: float = DEFAULT_ABS_TOL_M_S
    still_m_s: float = DEFAULT_STILL_M_S
    trim_s: float = DEFAULT_TRIM_S
    switch_settle_s: float = DEFAULT_SWITCH_SETTLE_S
    min_duration_s: float = DEFAULT_MIN_DURATION_S


def condition_ids(
    samples: pd.DataFrame,
    commanded_current: np.ndarray | None = None,
    rate_hz: float | None = None,
    measured_breaks: np.ndarray | None = None,
) -> np.ndarray:
    """A number that changes whenever the CVV current or a valve state changes.

    The current is ``commanded_current`` [A] per sample when given (exact values: any change
    counts), else the measured ``cvv_current`` split by ``current_levels`` (``rate_hz`` needed,
    else the median sample step). ``measured_breaks`` (sample indices: the level changes of
    the measured current, ``CvvSettling.breaks``) break it too: a current that changed without
    a command (a driver, a timed change no segment records) is another condition.
    """
    v1 = samples["valve1"].to_numpy()
    v2 = samples["valve2"].to_numpy()
    n = v1.size
    brk = np.zeros(n, dtype=bool)
    if n < 2:
        return np.cumsum(brk)
    brk[1:] = (v1[1:] != v1[:-1]) | (v2[1:] != v2[:-1])
    if commanded_current is not None:
        cur = np.where(np.isfinite(commanded_current), commanded_current, -1.0)
        brk[1:] |= np.abs(np.diff(cur)) > 1e-9
    else:
        if rate_hz is None:
            step = median_step(samples["daq_time_ns"].to_numpy())
            rate_hz = 1e9 / step if step > 0 else 1.0
        levels = current_levels(samples["cvv_current"].to_numpy(dtype=float), rate_hz)
        brk[1:] |= levels[1:] != levels[:-1]
    if measured_breaks is not None and measured_breaks.size:
        k = measured_breaks[(measured_breaks > 0) & (measured_breaks < n)]
        brk[k] = True
    return np.cumsum(brk)


@dataclass(frozen=True)
class CurrentLevelNoise:
    """The measured noise of a CVV current channel and the level detector's threshold."""

    #: robust rms of the channel's sample-to-sample noise [A] (MAD of its differences / √2)
    sample_noise_A: float
    #: robust std of the level detector's difference of means [A] (its MAD × 1.4826)
    difference_noise_A: float
    #: a difference of means beyond this [A] starts a new level
    threshold_A: float
    #: samples per mean (``LEVEL_WINDOW_S`` at the rate)
    window: int

    @property
    def noise_limited(self) -> bool:
        """Whether the noise, not ``CURRENT_STEP_A``, sets the threshold."""
        return self.threshold_A > CURRENT_STEP_A / 2

    def describe(self) -> str:
        return (
            f"the measured CVV current has {self.sample_noise_A * 1e3:.1f} mA rms of noise and "
            f"ripple from sample to sample, {self.difference_noise_A * 1e3:.2f} mA on the "
            f"difference of two {self.window}-sample means; a new current level needs a change "
            f"of more than {self.threshold_A * 1e3:.1f} mA ("
            + (
                f"{LEVEL_NOISE_FACTOR:g} × that noise"
                if self.noise_limited
                else f"half of the {CURRENT_STEP_A * 1e3:g} mA step"
            )
            + ")"
        )


def _level_differences(current: np.ndarray, rate_hz: float) -> tuple[np.ndarray, np.ndarray, int]:
    """(d, enough, h): the mean over ``h`` samples after each sample minus the mean over ``h``
    before it (NaN readings left out), and whether both means hold at least ``h // 2``
    (``_windows.level_differences``)."""
    h = max(2, round(LEVEL_WINDOW_S * rate_hz))
    d, enough = level_differences(current, h)
    return d, enough, h


def _robust_std(values: np.ndarray) -> float:
    values = values[np.isfinite(values)]
    if values.size == 0:
        return 0.0
    return float(1.4826 * np.median(np.abs(values - np.median(values))))


def current_level_noise(
    current: np.ndarray,
    rate_hz: float,
    step_a: float = CURRENT_STEP_A,
    differences: tuple[np.ndarray, np.ndarray, int] | None = None,
) -> CurrentLevelNoise:
    """The noise of a measured CVV current and the level threshold it sets (module docstring,
    "Conditions"): ``max(step_a / 2, LEVEL_NOISE_FACTOR · σ_d)``, σ_d the robust std of the
    level detector's difference of means over the whole run (``differences``: those of
    ``_level_differences``, when already at hand)."""
    current = np.asarray(current, dtype=float)
    if differences is not None:
        d, enough, h = differences
    elif current.size >= 2:
        d, enough, h = _level_differences(current, rate_hz)
    else:
        d, enough, h = np.zeros(0), np.zeros(0, dtype=bool), max(2, round(LEVEL_WINDOW_S * rate_hz))
    sigma_d = _robust_std(d[enough]) if d.size else 0.0
    sigma_1 = _robust_std(np.diff(current)) / math.sqrt(2.0) if current.size >= 2 else 0.0
    return CurrentLevelNoise(sigma_1, sigma_d, max(step_a / 2, LEVEL_NOISE_FACTOR * sigma_d), h)


def current_levels(
    current: np.ndarray,
    rate_hz: float,
    step_a: float = CURRENT_STEP_A,
    noise: CurrentLevelNoise | None = None,
) -> np.ndarray:
    """Level number of every sample of a measured CVV current (module docstring, "Conditions").

    A new level starts where the mean over ``LEVEL_WINDOW_S`` after a sample differs from the
    mean over the same time before it by more than the threshold of ``noise`` (measured by
    ``current_level_noise`` when not given), at the sample of the largest difference within
    each such stretch. NaN readings are left out of the means.
    """
    n = current.size
    if n < 2:
        return np.zeros(n, dtype=np.int64)
    d, enough, h = _level_differences(current, rate_hz)
    if noise is None:
        noise = current_level_noise(current, rate_hz, step_a, (d, enough, h))
    threshold = noise.threshold_A
    over = enough & (np.abs(np.where(np.isfinite(d), d, 0.0)) > threshold)
    brk = np.zeros(n, dtype=bool)
    if over.any():
        change = np.diff(np.concatenate(([0], over.astype(np.int8), [0])))
        starts = np.nonzero(change == 1)[0]
        stops = np.nonzero(change == -1)[0]
        ad = np.abs(np.where(np.isfinite(d), d, 0.0))
        for a, b in zip(starts.tolist(), stops.tolist(), strict=True):
            brk[a + int(np.argmax(ad[a:b]))] = True
    brk[0] = False
    return np.cumsum(brk)


#: the settling test after a CVV current change judges the mean current over this time [s]
#: (backward from each sample): long enough to average the shunt's noise and PWM ripple of a
#: few kHz, short against the coil's L/R lag (8-15 ms) and a stroke
SETTLE_MEAN_S = 0.005
#: ... which must stay within the tolerance of the new level for this long [s] before the
#: current counts as settled (a lag approaches its level monotonically; an overshoot or a ripple
#: that touches the band once must not end the settling early)
SETTLE_HOLD_S = 0.01


@dataclass(frozen=True)
class CvvSettling:
    """Where the CVV is still settling after a current change (module docstring, "Settling
    after a CVV current change"), and what the regions must say where that is not known."""

    #: True per sample from the current's departure from its old level to its settling at the
    #: new one: no region uses these samples
    unsettled: np.ndarray
    #: sample indices of the level changes of the measured current (region breaks)
    breaks: np.ndarray
    #: (sample index, why): changes whose settling is not known; the first region after each
    #: carries the text and is not "ok"
    unknown: tuple[tuple[int, str], ...] = ()
    #: settling times [s] of the changes, from the current's departure
    settle_s: tuple[float, ...] = ()
    #: the tolerance about the new level [A] and the measured noise of the mean it judges [A]
    tolerance_A: float = math.nan
    mean_noise_A: float = math.nan
    #: the spool lag applied to the measured current [s] and its source (None: not stated)
    spool_tau_s: float | None = None
    spool_source: str = ""
    #: the sample index of the level change each of ``settle_s`` belongs to
    changes: tuple[int, ...] = ()

    def within(self, lo: int, hi: int) -> CvvSettling:
        """Only the changes (and unknown settlings) at samples ``lo`` to ``hi`` (exclusive):
        what a block of a run read in blocks reports as its own."""
        keep = [i for i, k in enumerate(self.changes) if lo <= k < hi]
        return replace(
            self,
            settle_s=tuple(self.settle_s[i] for i in keep),
            changes=tuple(self.changes[i] for i in keep),
            unknown=tuple((k, text) for k, text in self.unknown if lo <= k < hi),
        )

    def merged(self, other: CvvSettling) -> CvvSettling:
        """The changes of both (another block's), for one finding."""
        return replace(
            self,
            settle_s=self.settle_s + other.settle_s,
            changes=self.changes + other.changes,
            unknown=self.unknown + other.unknown,
            tolerance_A=max(self.tolerance_A, other.tolerance_A),
            mean_noise_A=max(self.mean_noise_A, other.mean_noise_A),
        )

    def subset(self, where: np.ndarray) -> CvvSettling:
        """The same for the samples ``where`` (ascending indices)."""
        pos = np.searchsorted(where, self.breaks)
        inside = (pos < where.size) & (where[np.minimum(pos, where.size - 1)] == self.breaks)
        unknown = tuple(
            (int(np.searchsorted(where, k)), text)
            for k, text in self.unknown
            if np.searchsorted(where, k) < where.size
        )
        return replace(self, unsettled=self.unsettled[where], breaks=pos[inside], unknown=unknown)

    def findings(self) -> list[Finding]:
        out: list[Finding] = []
        if self.settle_s:
            ms = np.asarray(self.settle_s) * 1e3
            spool = (
                f"; the spool's lag τ_v = {self.spool_tau_s * 1e3:.3g} ms ({self.spool_source}) "
                "is applied to the measured current before the test"
                if self.spool_tau_s is not None and self.spool_tau_s > 0
                else f"; the spool follows the coil current at once ({self.spool_source})"
                if self.spool_tau_s is not None
                else "; the spool's own lag behind the coil current (cvv_time_constant_s) is "
                "stated neither by the run's model record nor by a rig file, so it is not in "
                "the settling (rigctl identify measures it, group cvv_response; give it in the "
                "rig file's [model] table)"
            )
            band = (
                f"{LEVEL_NOISE_FACTOR:g} × that mean's measured noise of "
                f"{self.mean_noise_A * 1e3:.2f} mA"
                if self.tolerance_A > CURRENT_STEP_A / 2
                else f"half the {CURRENT_STEP_A * 1e3:g} mA level step; that mean's measured "
                f"noise is below a {LEVEL_NOISE_FACTOR:g}th of it"
            )
            out.append(
                Finding(
                    "info",
                    "regions",
                    f"CVV settling: after each of {len(ms)} CVV current change(s) a region "
                    "starts only once the measured current has settled, its "
                    f"{SETTLE_MEAN_S * 1e3:g} ms mean within ±{self.tolerance_A * 1e3:.1f} mA of "
                    f"its new level for {SETTLE_HOLD_S * 1e3:g} ms ({band}), and a region "
                    "ends before it leaves its old level; the settling took "
                    f"{ms.min():.0f}-{ms.max():.0f} ms (median {np.median(ms):.0f} ms) from "
                    "the current's departure" + spool,
                )
            )
        if self.unknown:
            out.append(
                Finding(
                    "warning",
                    "regions",
                    f"{len(self.unknown)} commanded CVV current change(s) whose settling is not "
                    f"known (e.g. {self.unknown[0][1]}): the first region after each is not "
                    "ok",
                )
            )
        return out


def _spool(current: np.ndarray, rate_hz: float, tau_s: float) -> np.ndarray:
    """The spool's current: a first-order lag ``tau_s`` behind the measured coil current,
    ``i_s[k] = i[k] + (i_s[k-1] - i[k])·e^(-dt/τ)`` (``rigctl.identify._cvv_step``); a missing
    reading holds the last one."""
    from scipy.signal import lfilter

    held = pd.Series(current).ffill().bfill().to_numpy(dtype=float)
    if tau_s <= 0 or held.size == 0:
        return held
    alpha = math.exp(-1.0 / (rate_hz * tau_s))
    out, _ = lfilter([1.0 - alpha], [1.0, -alpha], held, zi=[alpha * held[0]])
    return np.asarray(out, dtype=float)


def cvv_settling(
    current: np.ndarray,
    commanded: np.ndarray | None,
    rate_hz: float,
    time_s: np.ndarray,
    spool_tau_s: float | None = None,
    spool_source: str = "",
) -> CvvSettling:
    """Where the CVV settles after each current change (module docstring, "Settling after a
    CVV current change").

    ``current``: the measured coil current [A] per sample (NaN where not measured);
    ``commanded``: the commanded current per sample (NaN outside segments) or None;
    ``spool_tau_s``: the spool's lag behind the coil current [s] when a source states it
    (``spool_source``), else None.
    """
    current = np.asarray(current, dtype=float)
    n = current.size
    unsettled = np.zeros(n, dtype=bool)
    finite = np.isfinite(current)
    measured = n >= 2 and int(finite.sum()) >= n // 2
    unknown: list[tuple[int, str]] = []
    if not measured:
        if commanded is not None and n >= 2:
            held = pd.Series(commanded).ffill().to_numpy(dtype=float)
            change = np.nonzero(np.abs(np.diff(held)) > 1e-9)[0] + 1
            for k in change.tolist():
                unknown.append(
                    (
                        k,
                        f"the CVV current was commanded from {held[k - 1]:.2f} to "
                        f"{held[k]:.2f} A at t = {time_s[k]:.3f} s and is not measured, so "
                        "when the valve settled is not known",
                    )
                )
        return CvvSettling(unsettled, np.zeros(0, dtype=np.int64), tuple(unknown))
    levels = current_levels(current, rate_hz)
    breaks = np.nonzero(np.diff(levels) != 0)[0] + 1
    w = max(1, round(SETTLE_MEAN_S * rate_hz))
    hold = max(1, round(SETTLE_HOLD_S * rate_hz))
    bounds = np.concatenate(([0], breaks, [n]))
    back, fwd = window_means(current, w)
    # the noise of the judged mean, measured about each level's median (the transitions are a
    # few windows in thousands, which the median absolute deviation ignores)
    medians = np.array(
        [
            float(np.nanmedian(current[a:b])) if finite[a:b].any() else math.nan
            for a, b in zip(bounds[:-1].tolist(), bounds[1:].tolist(), strict=True)
        ]
    )
    dev = back - np.repeat(medians, np.diff(bounds))
    sigma = _robust_std(dev)
    tol = max(CURRENT_STEP_A / 2, LEVEL_NOISE_FACTOR * sigma)
    judged = back
    if spool_tau_s is not None and spool_tau_s > 0:
        judged, _ = window_means(_spool(current, rate_hz, spool_tau_s), w)
    settle: list[float] = []
    changed: list[int] = []
    for j, c in enumerate(breaks.tolist()):
        p, q = int(bounds[j]), int(bounds[j + 2])
        old, new = medians[j], medians[j + 1]
        if not (math.isfinite(old) and math.isfinite(new)):
            continue
        # the current leaves its old level after the last forward mean still within the band
        near_old = np.abs(fwd[p:c] - old) <= tol
        e = p + int(np.nonzero(near_old)[0][-1]) + 1 if near_old.any() else p
        # it has settled where its (spool's) mean stays within the band for ``hold`` samples
        within = np.abs(judged[c:q] - new) <= tol
        counts = np.concatenate(([0], np.cumsum(within, dtype=np.int64)))
        full = np.nonzero(counts[hold:] - counts[:-hold] == hold)[0]
        s = c + int(full[0]) if full.size else q
        unsettled[e:s] = True
        settle.append((s - e) / rate_hz)
        changed.append(c)
    return CvvSettling(
        unsettled,
        breaks.astype(np.int64),
        tuple(unknown),
        tuple(settle),
        tol,
        sigma,
        spool_tau_s,
        spool_source,
        tuple(changed),
    )


@dataclass
class Measurable:
    """Which samples may carry a measurement (module docstring, "Only measurements")."""

    allowed: np.ndarray  # bool per sample
    commanded_current: np.ndarray | None  # [A] per sample (NaN outside segments), or None
    controlled_until_s: float  # time_s where control ended (inf: to the end of the run)
    end_reason: str  # what ended control ("" when it ran to the end)
    from_markers: bool  # True: segment markers chose the strokes; False: the data alone
    findings: list[Finding] = field(default_factory=list)
    #: where the CVV settles after a current change (``cvv_settling``); None: not looked at
    settling: CvvSettling | None = None


def end_of_control(
    events: pd.DataFrame | None,
    commands: pd.DataFrame | None,
    samples: pd.DataFrame,
    segments: pd.DataFrame | None = None,
) -> tuple[float, str]:
    """(time_s, reason) of the first moment the bench was no longer under control; (inf, "")."""
    t = samples["time_s"].to_numpy(dtype=float)
    t0_ns = int(samples["daq_time_ns"].iat[0]) if len(samples) else 0
    first_segment = (
        float(np.nanmin(segments["t_start_s"].to_numpy(dtype=float)))
        if segments is not None and len(segments) and "t_start_s" in segments.columns
        else -math.inf
    )
    best, reason = math.inf, ""

    def when(r: Any) -> float:
        ns = getattr(r, "daq_time_ns", None)
        if ns is not None and not (isinstance(ns, float) and math.isnan(ns)):
            return (int(ns) - t0_ns) * 1e-9 + (float(t[0]) if t.size else 0.0)
        return float(getattr(r, "t_s", math.nan))

    for table, source in ((events, "event"), (commands, "command")):
        if table is None or len(table) == 0 or "kind" not in table.columns:
            continue
        for r in table.itertuples(index=False):
            kind = str(getattr(r, "kind", ""))
            message = str(getattr(r, "message", "") or "")
            severity = str(getattr(r, "severity", "") or "")
            ts = when(r)
            if not math.isfinite(ts):
                continue
            cut = ""
            if kind in ("abort", "limit", "safe_state"):
                cut = kind.replace("_", " ")
            elif source == "event" and kind == "state" and message.startswith("safe state"):
                cut = "safe state"
            elif source == "event" and kind == "fault" and ts > first_segment:
                cut = "fault"
            elif source == "event" and severity == "error":
                cut = f"{kind} (error)"
            if cut and ts < best:
                detail = message or str(getattr(r, "reason", "") or "")
                best, reason = ts, f"{cut} at t = {ts:.3f} s" + (f": {detail}" if detail else "")
    if "flags" in samples.columns and len(samples):
        flagged = (samples["flags"].to_numpy().astype(np.int64) & (FLAG_LIMIT | FLAG_FAULT)) != 0
        if flagged.any():
            k = int(np.argmax(flagged))
            if float(t[k]) < best:
                best, reason = float(t[k]), f"sample flagged limit/fault at t = {t[k]:.3f} s"
    return best, reason


def measurement_mask(
    samples: pd.DataFrame,
    segments: pd.DataFrame | None,
    events: pd.DataFrame | None = None,
    commands: pd.DataFrame | None = None,
    spool_tau_s: float | None = None,
    spool_source: str = "",
) -> Measurable:
    """The samples a region may use, the commanded CVV current and where the CVV is still
    settling after a current change (module docstring); ``spool_tau_s`` is the spool's lag
    behind the coil current [s] when ``spool_source`` states it (None: not stated)."""
    n = len(samples)
    t = samples["time_s"].to_numpy(dtype=float)
    findings: list[Finding] = []
    until, reason = end_of_control(events, commands, samples, segments)
    allowed = t < until
    seg = segments if segments is not None else pd.DataFrame()
    has_seg = len(seg) > 0 and "t_start_s" in seg.columns
    stroke = _stroke_mask(seg, t) if has_seg else np.zeros(len(t), dtype=bool)
    # a run that ends normally safe-states after its last segment: only a cut that loses
    # measurements (or, without markers, more than a second of data) is worth a warning
    cut_loses = (
        bool((stroke & ~allowed).any())
        if has_seg
        else int((~allowed).sum()) > 0
        and (not reason.startswith("safe state") or float(t[-1] - until) > 1.0)
    )
    if math.isfinite(until) and cut_loses:
        lost = int((~allowed).sum())
        findings.append(
            Finding(
                "warning",
                "regions",
                f"control ended ({reason}): the {lost} samples after it are not measurements "
                "and give no region",
                until,
            )
        )
    if not has_seg:
        findings.append(
            Finding(
                "warning",
                "regions",
                "the run has no segment markers: regions were found from the data alone "
                "(velocity plateaus, CVV current levels); strokes and positioning moves cannot "
                "be told apart",
            )
        )
        settling = _settling(samples, None, spool_tau_s, spool_source)
        findings += settling.findings()
        return Measurable(allowed, None, until, reason, False, findings, settling)
    x = samples["displacement"].to_numpy(dtype=float)
    has_current = "cvv_current_A" in seg.columns
    commanded = np.full(n, np.nan) if has_current else None
    skipped: dict[str, int] = {}
    for r in seg.sort_values("t_start_s").itertuples(index=False):
        t_start = float(getattr(r, "t_start_s", math.nan))
        t_end = float(getattr(r, "t_end_s", math.nan))
        if not math.isfinite(t_start):
            continue
        if not math.isfinite(t_end):
            t_end = math.inf
        a = int(np.searchsorted(t, t_start))
        b = int(np.searchsorted(t, t_end))
        if commanded is not None:
            cur = _float(getattr(r, "cvv_current_A", math.nan))
            commanded[a:b] = cur
            for act in _actions(getattr(r, "actions", None)):
                pos = _float(act.get("at_position_m", math.nan))
                new = _float(act.get("cvv_current_A", math.nan))
                sign = math.copysign(1.0, _float(getattr(r, "nominal_velocity_m_s", 0.0)) or 1.0)
                if math.isfinite(pos) and math.isfinite(new) and b > a:
                    past = np.nonzero(sign * (x[a:b] - pos) >= 0)[0]
                    if past.size:
                        commanded[a + int(past[0]) : b] = new
        kind = str(getattr(r, "kind", "") or "")
        if not is_measuring(kind, _float(getattr(r, "nominal_velocity_m_s", math.nan))):
            skipped[kind or "still"] = skipped.get(kind or "still", 0) + 1
    if skipped:
        what = ", ".join(f"{k} {kind}" for kind, k in sorted(skipped.items()))
        findings.append(
            Finding(
                "info",
                "regions",
                f"segments that position the strut are not measured ({what}): no F–V point "
                "comes from them",
            )
        )
    settling = _settling(samples, commanded, spool_tau_s, spool_source)
    findings += settling.findings()
    return Measurable(allowed & stroke, commanded, until, reason, True, findings, settling)


def _settling(
    samples: pd.DataFrame,
    commanded: np.ndarray | None,
    spool_tau_s: float | None,
    spool_source: str,
) -> CvvSettling:
    n = len(samples)
    current = (
        samples["cvv_current"].to_numpy(dtype=float)
        if "cvv_current" in samples.columns
        else np.full(n, np.nan)
    )
    step = median_step(samples["daq_time_ns"].to_numpy()) if n > 1 else 0.0
    rate_hz = 1e9 / step if step > 0 else 1.0
    t = samples["time_s"].to_numpy(dtype=float)
    return cvv_settling(current, commanded, rate_hz, t, spool_tau_s, spool_source)


def is_measuring(kind: str, nominal_velocity_m_s: float) -> bool:
    """Whether a segment is a measurement: a ``stroke`` (or, unnamed, any motion) at a speed."""
    moving = math.isfinite(nominal_velocity_m_s) and nominal_velocity_m_s != 0.0
    return moving and (kind in MEASURING_KINDS or kind == "")


def _stroke_mask(seg: pd.DataFrame, t: np.ndarray) -> np.ndarray:
    """Samples in the commanded constant-velocity phase of a measuring segment."""
    stroke = np.zeros(t.size, dtype=bool)
    for r in seg.itertuples(index=False):
        t_start = _float(getattr(r, "t_start_s", math.nan))
        t_end = _float(getattr(r, "t_end_s", math.nan))
        v = _float(getattr(r, "nominal_velocity_m_s", math.nan))
        if not math.isfinite(t_start) or not is_measuring(str(getattr(r, "kind", "") or ""), v):
            continue
        lo, hi = _cruise(r, t_start, t_end if math.isfinite(t_end) else math.inf, abs(v))
        stroke[int(np.searchsorted(t, lo)) : int(np.searchsorted(t, hi))] = True
    return stroke


def _cruise(r: Any, t_start: float, t_end: float, speed: float) -> tuple[float, float]:
    """Commanded constant-velocity phase [s] of a stroke segment (trapezoidal profile)."""
    accel = _float(getattr(r, "accel_m_s2", math.nan))
    dist = _float(getattr(r, "stroke_m", math.nan))
    if not (math.isfinite(accel) and accel > 0 and math.isfinite(dist) and dist > 0):
        return t_start, t_end
    t_acc = speed / accel
    if accel * t_acc * t_acc >= dist:  # a triangle: never at constant velocity
        return t_start, t_start
    t_cruise = (dist - accel * t_acc * t_acc) / speed
    return t_start + t_acc, min(t_start + t_acc + t_cruise, t_end)


def _float(value: Any) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


def _actions(value: Any) -> list[dict[str, Any]]:
    if isinstance(value, list | tuple):
        return [a for a in value if isinstance(a, dict)]
    return []


def differentiator_gain(d: Differentiator, freq_hz: float) -> float:
    """|H(f)| / (2πf) of the differentiator ``d`` at ``freq_hz``: its gain against the ideal."""
    h = savgol_coeffs(d.window, d.polyorder, deriv=1, delta=1.0 / d.rate_hz, use="dot")
    k = np.arange(-(d.window // 2), d.window // 2 + 1)
    w = 2 * math.pi * freq_hz
    return float(abs(np.exp(1j * w * k / d.rate_hz) @ h) / w)


def velocity_ripple(kin: Kinematics) -> RippleLine | None:
    """The periodic ripple of the main velocity (``rigctl.analysis._ripple``), or None."""
    d = kin.differentiator
    return find_ripple(kin.velocity, kin.block, d.rate_hz, lambda f: differentiator_gain(d, f))


def find_regions(
    samples: pd.DataFrame,
    kin: Kinematics,
    settings: RegionSettings | None = None,
    cond: np.ndarray | None = None,
    measurable: Measurable | None = None,
    ripple: RippleLine | None = None,
) -> pd.DataFrame:
    """Constant-velocity regions found from the data (module docstring, "Regions in the data").

    ``measurable`` (``measurement_mask``) limits them to the samples that may carry a
    measurement and gives the commanded current; without it every sample may. With a
    ``ripple`` (``velocity_ripple``) the steadiness is judged on the velocity averaged over its
    period (``rigctl.analysis._ripple``).
    Returns one row per region: ``start``, ``stop`` (sample indices, stop exclusive),
    ``t_start_s``, ``t_end_s``, ``velocity_m_s`` (mean), ``velocity_std_m_s``, ``direction``
    ("compression" | "rebound"), ``n_samples``, ``cvv_current_command_A`` (NaN when the run
    records no commanded current), ``cvv_settling`` (why the CVV's settling before the region
    is not known, for the first region after such a change; "" otherwise). The samples where
    ``measurable.settling`` says the CVV is still settling after a current change are in no
    region.
    """
    s = settings or RegionSettings()
    v = kin.velocity
    n = v.size
    win = kin.differentiator.window
    rate = kin.differentiator.rate_hz
    abs_tol = max(s.abs_tol_m_s, NOISE_TOL_FACTOR * kin.noise_std_m_s)
    # the spread (max - min) over one window against max(rel_tol·|v|, abs_tol), compiled
    from rigctl.analysis._steady import steady_samples

    v_test = v if ripple is None else period_average(v, kin.block, rate, ripple.frequency_hz)
    steady, moving, sign = steady_samples(v_test, win, s.rel_tol, abs_tol, s.still_m_s)
    commanded = measurable.commanded_current if measurable is not None else None
    settling = measurable.settling if measurable is not None else None
    if cond is None:
        cond = condition_ids(
            samples, commanded, rate, settling.breaks if settling is not None else None
        )
    steady = _fill_short_holes(steady, moving, win, kin.block, cond, sign)
    if measurable is not None:
        steady &= measurable.allowed
    if settling is not None:
        # the CVV still settling after a current change: not the valve at its current
        steady &= ~settling.unsettled
    # one region never spans a gap, a direction change or a change of CVV current / valves
    key = steady.astype(np.int8)
    brk = np.ones(n, dtype=bool)
    if n > 1:
        brk[1:] = (
            (key[1:] != key[:-1])
            | (kin.block[1:] != kin.block[:-1])
            | (cond[1:] != cond[:-1])
            | (sign[1:] != sign[:-1])
        )
    starts = np.nonzero(brk & steady)[0]
    trim = round(s.trim_s * rate)
    settle = round(s.switch_settle_s * rate)
    v1 = samples["valve1"].to_numpy()
    v2 = samples["valve2"].to_numpy()
    switch_idx = np.nonzero((v1[1:] != v1[:-1]) | (v2[1:] != v2[:-1]))[0] + 1
    # at least one window of the differentiator that measured the velocity: a shorter region's
    # velocity (and its steadiness) rests mostly on samples outside it (the slow pass' window
    # is ten times the main one's: a 30 ms creep after a stroke's end is no slow stroke)
    min_len = max(round(s.min_duration_s * rate), kin.differentiator.window, 2)
    rows = []
    t = samples["time_s"].to_numpy(dtype=float)
    if starts.size:
        # stop of each run: next break after the start
        brk_idx = np.nonzero(brk)[0]
        pos = np.searchsorted(brk_idx, starts, side="right")
        stops = np.where(pos < brk_idx.size, brk_idx[np.minimum(pos, brk_idx.size - 1)], n)
        # a condition change also needs the SV10 delay / current settling: the trim covers it
        first = starts + trim
        last = stops - trim
        # the valve really switches one SV10 delay after its command (all runs at once)
        k = np.searchsorted(switch_idx, first, side="right") - 1
        prev = switch_idx[np.maximum(k, 0)] if switch_idx.size else np.zeros_like(first)
        late = (k >= 0) & (first - prev < settle)
        first = np.where(late, prev + settle, first)
        long_enough = last - first >= min_len
        for a2, b2 in zip(first[long_enough].tolist(), last[long_enough].tolist(), strict=True):
            seg = v[a2:b2]
            mean = float(np.mean(seg))
            if abs(mean) < abs_tol:  # noise on a hold, not a motion
                continue
            rows.append(
                {
                    "start": a2,
                    "stop": b2,
                    "t_start_s": float(t[a2]),
                    "t_end_s": float(t[b2 - 1]),
                    "velocity_m_s": mean,
                    "velocity_std_m_s": float(np.std(seg)),
                    "direction": "compression" if mean > 0 else "rebound",
                    "n_samples": b2 - a2,
                    "cvv_current_command_A": float(commanded[a2])
                    if commanded is not None
                    else math.nan,
                    "cvv_settling": "",
                }
            )
    if settling is not None and settling.unknown and rows:
        # the first region after a change whose settling is not known says so
        first_at = np.array([r["start"] for r in rows])
        for at, text in settling.unknown:
            j = int(np.searchsorted(first_at, at))
            if j < len(rows):
                rows[j]["cvv_settling"] = text
    return pd.DataFrame(
        rows,
        columns=[
            "start",
            "stop",
            "t_start_s",
            "t_end_s",
            "velocity_m_s",
            "velocity_std_m_s",
            "direction",
            "n_samples",
            "cvv_current_command_A",
            "cvv_settling",
        ],
    )


def _fill_short_holes(
    steady: np.ndarray,
    moving: np.ndarray,
    length: int,
    block: np.ndarray,
    cond: np.ndarray,
    sign: np.ndarray,
) -> np.ndarray:
    """Mark as steady the non-steady holes shorter than ``length`` samples inside one motion.

    A real change between two plateaus cannot hide in such a hole: every window that contains a
    velocity step larger than the tolerance fails the spread test, so the step leaves a hole of at
    least one window. Shorter holes are noise peaks. The hole must lie in one block, at one
    condition, in one direction, with the actuator moving throughout.
    """
    n = steady.size
    if n < 3:
        return steady
    change = np.nonzero(np.diff(steady.astype(np.int8)) != 0)[0] + 1
    starts = np.concatenate(([0], change))
    stops = np.concatenate((change, [n]))
    hole = ~steady[starts] & (starts > 0) & (stops < n) & (stops - starts < length)
    a, b = starts[hole], stops[hole]
    if a.size == 0:
        return steady
    lo, hi = a - 1, b
    # a hole with a sample standing still is no noise peak; the holes are short, so their
    # samples alone are looked at (every hole has at least one)
    still = ~moving[_ranges(a, b)]
    lengths = b - a
    still_in = np.logical_or.reduceat(still, np.cumsum(lengths) - lengths)
    ok = (block[lo] == block[hi]) & (cond[lo] == cond[hi]) & (sign[lo] == sign[hi]) & ~still_in
    out = steady.copy()
    out[_ranges(a[ok], b[ok])] = True
    return out


#: the slow pass differentiates with this fraction of the main bandwidth
SLOW_PASS_BANDWIDTH_FRACTION = 0.1
#: the slow pass only supplies regions slower than this many main-pass tolerances
SLOW_PASS_SPEED_FACTOR = 4.0


def find_regions_two_pass(
    samples: pd.DataFrame,
    kin: Kinematics,
    settings: RegionSettings | None = None,
    measurable: Measurable | None = None,
    ripple: RippleLine | None = None,
) -> tuple[pd.DataFrame, Kinematics | None]:
    """Regions from the main differentiator plus the slow strokes it cannot resolve.

    The main pass (``bandwidth_hz``, about 50 Hz) keeps reversals sharp but its velocity noise
    (about 0.5 mm/s on the thesis bench) hides strokes of a few mm/s, which the friction
    procedure uses. A second pass with a tenth of the bandwidth (a ten times longer window, about
    thirty times less noise) finds those; it contributes only regions slower than
    ``SLOW_PASS_SPEED_FACTOR`` main-pass tolerances that overlap no main-pass region. Returns the
    merged regions (with ``pass`` = "main" | "slow") and the slow pass' kinematics. A
    ``ripple`` (``velocity_ripple``) is averaged out of the main pass' steadiness test; the slow
    pass' bandwidth is far below any ripple.
    """
    s = settings or RegionSettings()
    cond = condition_ids(
        samples,
        measurable.commanded_current if measurable else None,
        kin.differentiator.rate_hz,
        measurable.settling.breaks if measurable and measurable.settling else None,
    )
    main = find_regions(samples, kin, s, cond, measurable, ripple)
    main["pass"] = "main"
    d = kin.differentiator
    bw = d.bandwidth_hz * SLOW_PASS_BANDWIDTH_FRACTION
    if bw <= 0 or len(samples) < 10 * d.window:
        return main, None
    slow_diff = design_differentiator(d.rate_hz, bw)
    x = samples["displacement"].to_numpy(dtype=float)
    limit = SLOW_PASS_SPEED_FACTOR * max(s.abs_tol_m_s, NOISE_TOL_FACTOR * kin.noise_std_m_s)
    # only where the main pass found nothing and the motion is slow: a fraction of a long run
    candidate = (kin.block >= 0) & np.isfinite(kin.velocity) & (np.abs(kin.velocity) < limit)
    if len(main):
        marks = np.zeros(x.size + 1, dtype=np.int64)
        np.add.at(marks, main["start"].to_numpy(), 1)
        np.add.at(marks, main["stop"].to_numpy(), -1)
        candidate &= np.cumsum(marks[:-1]) == 0
    brk = np.ones(x.size, dtype=bool)
    brk[1:] = (kin.block[1:] != kin.block[:-1]) | (candidate[1:] != candidate[:-1])
    block = np.where(candidate, np.cumsum(brk), -1)
    v = smooth_derivative(x, block, slow_diff, 1)
    slow_kin = Kinematics(
        v,
        block,
        slow_diff,
        kin.displacement_noise_m * slow_diff.noise_gain(),
        kin.displacement_noise_m,
    )
    slow = _find_regions_within(samples, slow_kin, s, cond, measurable)
    slow = slow[np.abs(slow["velocity_m_s"]) < limit]
    if len(slow) and len(main):
        starts, stops = main["start"].to_numpy(), main["stop"].to_numpy()
        pos = np.searchsorted(starts, slow["stop"].to_numpy())
        prev_stop = np.where(pos > 0, stops[np.maximum(pos - 1, 0)], -1)
        slow = slow[prev_stop <= slow["start"].to_numpy()]
    if len(slow) == 0:
        return main, slow_kin
    slow = slow.assign(**{"pass": "slow"})
    merged = pd.concat([main, slow], ignore_index=True) if len(main) else slow
    return merged.sort_values("start").reset_index(drop=True), slow_kin


def _find_regions_within(
    samples: pd.DataFrame,
    kin: Kinematics,
    settings: RegionSettings,
    cond: np.ndarray,
    measurable: Measurable | None,
) -> pd.DataFrame:
    """``find_regions`` where ``kin`` has a velocity only in a small part of the run (the slow
    pass): the same regions, found on that part alone.

    Every region lies inside a block with a velocity, and every test that decides one looks
    at most a window (steadiness, short holes) or a valve-switch settling time beyond it; the
    blocks, each with ``pad`` = the longer of the two (and a margin) of samples either side,
    are laid side by side and searched, and the regions' sample indices mapped back. A sample
    of a pad has no velocity, as in the whole run, so nothing of one block reaches another.
    """
    n = kin.velocity.size
    rate = kin.differentiator.rate_hz
    has_v = np.isfinite(kin.velocity)
    pad = max(kin.differentiator.window, round(settings.switch_settle_s * rate)) + 2
    if not has_v.any() or 4 * int(has_v.sum()) > n:
        return find_regions(samples, kin, settings, cond, measurable)
    # the samples within pad of a sample with a velocity, as index ranges
    near = np.zeros(n + 1, dtype=np.int64)
    idx = np.nonzero(has_v)[0]
    np.add.at(near, np.maximum(idx - pad, 0), 1)
    np.add.at(near, np.minimum(idx + pad + 1, n), -1)
    keep = np.cumsum(near[:-1]) > 0
    where = np.nonzero(keep)[0]
    part = pd.DataFrame(
        {name: samples[name].to_numpy()[where] for name in ("valve1", "valve2", "time_s")}
    )
    sub_kin = Kinematics(
        kin.velocity[where],
        kin.block[where],
        kin.differentiator,
        kin.noise_std_m_s,
        kin.displacement_noise_m,
    )
    sub_meas = None
    if measurable is not None:
        commanded = measurable.commanded_current
        sub_meas = Measurable(
            measurable.allowed[where],
            commanded[where] if commanded is not None else None,
            measurable.controlled_until_s,
            measurable.end_reason,
            measurable.from_markers,
            settling=measurable.settling.subset(where) if measurable.settling else None,
        )
    found = find_regions(part, sub_kin, settings, cond[where], sub_meas)
    if len(found):
        found["start"] = where[found["start"].to_numpy()]
        found["stop"] = where[found["stop"].to_numpy() - 1] + 1
    return found


def _steadiness_inputs(
    samples: pd.DataFrame,
    kin: Kinematics,
    settings: RegionSettings | None,
    ripple: RippleLine | None,
) -> tuple[RegionSettings, np.ndarray, np.ndarray, float]:
    """What the steadiness test judges, as ``find_regions`` has it: (the settings, the sample
    times, the velocity (averaged over a ripple's period where there is one), the absolute
    tolerance ``max(abs_tol_m_s, NOISE_TOL_FACTOR · velocity noise)``)."""
    s = settings or RegionSettings()
    rate = kin.differentiator.rate_hz
    t = samples["time_s"].to_numpy(dtype=float)
    v = kin.velocity
    v_test = v if ripple is None else period_average(v, kin.block, rate, ripple.frequency_hz)
    return s, t, v_test, max(s.abs_tol_m_s, NOISE_TOL_FACTOR * kin.noise_std_m_s)


def region_explainer(
    samples: pd.DataFrame,
    kin: Kinematics,
    settings: RegionSettings | None = None,
    measurable: Measurable | None = None,
    ripple: RippleLine | None = None,
) -> Callable[[Any], str]:
    """A function of a segment row that says why its constant-velocity phase gave no region:
    whether it was measurable, the gaps in it, and its velocity's spread over one steadiness
    window (the median over the phase, on the velocity the test judged) against the tolerance
    ``max(rel_tol·|v|, abs_tol)``, with the longest steady stretch against what a region needs
    and the option that smooths the velocity when the spread is the reason."""
    from scipy.ndimage import maximum_filter1d, minimum_filter1d

    s, t, v_test, abs_tol = _steadiness_inputs(samples, kin, settings, ripple)
    d = kin.differentiator
    rate = d.rate_hz
    need = s.min_duration_s + 2 * s.trim_s + d.window / rate

    def explain(r: Any) -> str:
        t_start = _float(getattr(r, "t_start_s", math.nan))
        t_end = _float(getattr(r, "t_end_s", math.nan))
        nominal = _float(getattr(r, "nominal_velocity_m_s", math.nan))
        if not (math.isfinite(t_start) and math.isfinite(nominal)):
            return ""
        lo, hi = _cruise(r, t_start, t_end if math.isfinite(t_end) else math.inf, abs(nominal))
        a, b = int(np.searchsorted(t, lo)), int(np.searchsorted(t, hi))
        if b - a < 2:
            return "its commanded constant-velocity phase holds no sample"
        allowed = measurable.allowed[a:b] if measurable is not None else np.ones(b - a, bool)
        if not allowed.any():
            return (
                "its constant-velocity phase lies where no measurement is (after the end of "
                "control)"
            )
        settling = measurable.settling if measurable is not None else None
        if settling is not None and settling.unsettled[a:b].any():
            free = allowed & ~settling.unsettled[a:b]
            change = np.diff(np.concatenate(([0], free.astype(np.int8), [0])))
            runs = np.nonzero(change == -1)[0] - np.nonzero(change == 1)[0]
            longest = float(runs.max()) / rate if runs.size else 0.0
            if longest < need:
                return (
                    "the CVV was still settling after a current change over "
                    f"{int(settling.unsettled[a:b].sum()) / rate * 1e3:.0f} ms of its "
                    f"{(b - a) / rate * 1e3:.0f} ms constant-velocity phase (the measured "
                    f"current not yet within ±{settling.tolerance_A * 1e3:.1f} mA of its new "
                    f"level); the longest settled stretch is {longest * 1e3:.0f} ms, a region "
                    f"needs {need * 1e3:.0f} ms"
                )
        phase_s = (b - a) / rate
        if phase_s < need:
            # too short to hold a region, whatever the data: say by how much, and what helps
            return (
                f"its commanded constant-velocity phase lasts {phase_s * 1e3:.0f} ms, shorter "
                f"than the {need * 1e3:.0f} ms a region needs ({s.min_duration_s * 1e3:.0f} ms "
                f"of steady velocity, {s.trim_s * 1e3:.0f} ms trimmed at each end and the "
                f"{d.window / rate * 1e3:.0f} ms velocity window): a longer stroke or a lower "
                "speed gives a point; a wider --velocity-bandwidth-hz shortens the window"
            )
        seg = v_test[a:b]
        fin = np.isfinite(seg)
        if fin.sum() < d.window:
            gaps = int(np.count_nonzero(np.diff(kin.block[a:b]) != 0))
            return (
                "its velocity is missing over most of its constant-velocity phase ("
                + (f"{gaps} gap(s) in it" if gaps else "no velocity where the readings are invalid")
                + ")"
            )
        filled = np.where(fin, seg, np.nanmedian(seg))
        spread = maximum_filter1d(filled, d.window) - minimum_filter1d(filled, d.window)
        tol = max(s.rel_tol * abs(nominal), abs_tol)
        steady = (spread < tol) & fin & allowed
        change = np.diff(np.concatenate(([0], steady.astype(np.int8), [0])))
        runs = np.nonzero(change == -1)[0] - np.nonzero(change == 1)[0]
        longest = float(runs.max()) / rate if runs.size else 0.0
        gaps = int(np.count_nonzero(np.diff(kin.block[a:b]) != 0))
        typical = float(np.median(spread[fin]))
        words = (
            f"over its constant-velocity phase ({(b - a) / rate:.2f} s) the velocity varies by "
            f"{typical * 1e3:.2f} mm/s within a {d.window / rate * 1e3:.0f} ms "
            f"window (median) against a tolerance of {tol * 1e3:.2f} mm/s (the larger of "
            f"{s.rel_tol * 100:g} % of {abs(nominal) * 1e3:g} mm/s and the noise floor "
            f"{abs_tol * 1e3:.2f} mm/s); its longest steady stretch is {longest * 1e3:.0f} ms, "
            f"a region needs {need * 1e3:.0f} ms"
        )
        if gaps:
            words += f"; {gaps} gap(s) cut it"
        if typical >= tol:
            words += (
                "; a lower --velocity-bandwidth-hz (the velocity's bandwidth is "
                f"{d.bandwidth_hz:.0f} Hz) smooths the fluctuation above it"
            )
        return words

    return explain


#: a steady stretch of a stroke segment counts as a plateau outside its commanded
#: constant-velocity phase when more than this fraction of it lies outside that phase (the
#: servo's lag carries the commanded plateau a few ms past the phase's end: that is its tail)
OUTSIDE_PHASE_FRACTION = 0.5
#: ... and it is a plateau of the stroke when it moves the segment's way at at least this
#: fraction of its nominal speed: the strut creeping back at a few mm/s while the servo holds
#: after a stroke of hundreds (sample runs: 2-4 mm/s for 60-200 ms after 200-600 mm/s
#: strokes) is settling, not a step of the plan (an independent bench's staircase starts at
#: 1/8 of its top speed)
PLATEAU_MIN_FRACTION = 0.05


def plateaus_outside_phase(
    samples: pd.DataFrame,
    kin: Kinematics,
    segments: pd.DataFrame,
    settings: RegionSettings | None = None,
    measurable: Measurable | None = None,
    ripple: RippleLine | None = None,
) -> list[Finding]:
    """Constant-velocity plateaus that a stroke segment's data show outside the phase its
    nominal speed, stroke and acceleration command (``_cruise``: one trapezoid), which no
    region is looked for in: a staircase of speeds in one segment, a stroke run at another
    speed than recorded. One warning for all such segments: how many plateaus, at which
    speeds and for how long, and why they are not measured.

    A plateau is a stretch whose velocity spread over one differentiator window stays within
    ``max(rel_tol·|v|, noise floor)`` of the region test (at its own speed, not the nominal)
    while moving, at least as long as a region needs, inside the segment and the measurable
    samples, with more than ``OUTSIDE_PHASE_FRACTION`` of it outside the commanded phase, in
    the segment's direction at ``PLATEAU_MIN_FRACTION`` of its nominal speed at least.

    Why they are not made into F–V points: a region belongs to its segment, whose nominal
    speed, CVV current, group and repeat label its point; the headline, the repeat checks and
    compare key on them, so points of three speeds under one segment's labels would be taken
    for one condition's repeats. Recording one segment per plateau measures them."""
    from scipy.ndimage import maximum_filter1d, minimum_filter1d

    if not len(segments) or "t_start_s" not in segments.columns:
        return []
    s, t, v_test, abs_tol = _steadiness_inputs(samples, kin, settings, ripple)
    d = kin.differentiator
    rate = d.rate_hz
    need = round((s.min_duration_s + 2 * s.trim_s) * rate) + d.window
    controlled = (
        t < measurable.controlled_until_s if measurable is not None else np.ones(t.size, bool)
    )
    found: list[tuple[int, Any, list[tuple[float, float]]]] = []
    # numbered as ``match_segments`` numbers them: in time order
    ordered = segments.sort_values("t_start_s").reset_index(drop=True)
    for j, r in enumerate(ordered.itertuples(index=False)):
        t_start = _float(getattr(r, "t_start_s", math.nan))
        t_end = _float(getattr(r, "t_end_s", math.nan))
        nominal = _float(getattr(r, "nominal_velocity_m_s", math.nan))
        if not (
            math.isfinite(t_start) and is_measuring(str(getattr(r, "kind", "") or ""), nominal)
        ):
            continue
        t_end = t_end if math.isfinite(t_end) else math.inf
        lo, hi = _cruise(r, t_start, t_end, abs(nominal))
        a, b = int(np.searchsorted(t, t_start)), int(np.searchsorted(t, t_end))
        if b - a < need:
            continue
        seg = v_test[a:b]
        fin = np.isfinite(seg)
        filled = np.where(fin, seg, 0.0)
        spread = maximum_filter1d(filled, d.window) - minimum_filter1d(filled, d.window)
        tol = np.maximum(s.rel_tol * np.abs(filled), abs_tol)
        steady = (spread < tol) & fin & (np.abs(filled) > s.still_m_s) & controlled[a:b]
        steady &= kin.block[a:b] == kin.block[a]  # no plateau across a gap
        change = np.diff(np.concatenate(([0], steady.astype(np.int8), [0])))
        starts, stops = np.nonzero(change == 1)[0], np.nonzero(change == -1)[0]
        inside = (t[a:b] >= lo) & (t[a:b] < hi)
        plateaus = []
        for p0, p1 in zip(starts.tolist(), stops.tolist(), strict=True):
            if p1 - p0 < need or inside[p0:p1].mean() >= OUTSIDE_PHASE_FRACTION:
                continue
            mean = float(np.mean(seg[p0:p1]))
            if mean * nominal < PLATEAU_MIN_FRACTION * nominal * nominal:
                continue  # against the stroke's direction, or a creep
            plateaus.append((mean, (p1 - p0) / rate))
        if plateaus:
            found.append((j, r, plateaus))
    if not found:
        return []
    listed = []
    for j, r, plateaus in found[:MAX_DISAGREEMENTS_LISTED]:
        nominal = _float(getattr(r, "nominal_velocity_m_s", math.nan))
        label = str(getattr(r, "label", "") or "")
        at = ", ".join(f"{m * 1e3:+.1f} mm/s for {dt * 1e3:.0f} ms" for m, dt in plateaus)
        listed.append(
            f"segment {j}{f' ({label})' if label else ''}, nominal {nominal * 1e3:+.1f} mm/s: {at}"
        )
    more = len(found) - len(listed)
    n_plateaus = sum(len(p) for _, _, p in found)
    return [
        Finding(
            "warning",
            "regions",
            f"{len(found)} stroke segment(s) hold {n_plateaus} constant-velocity plateau(s) "
            "outside the constant-velocity phase their nominal speed, stroke and acceleration "
            "command (one trapezoid): "
            + "; ".join(listed)
            + (f"; and {more} more segment(s)" if more else "")
            + ". They give no F–V point: a region is looked for in the commanded phase only, "
            "and a point is labelled with its segment's nominal speed, current, group and "
            "repeat, so plateaus at other speeds would pass for that segment's repeats; record "
            "one segment per plateau to measure them",
            _float(getattr(found[0][1], "t_start_s", math.nan)),
        )
    ]


def nominal_tolerance(nominal_m_s: float) -> float:
    """How far [m/s] a region's velocity may be from its segment's nominal one and agree."""
    return min(
        max(NOMINAL_REL_TOL * abs(nominal_m_s), NOMINAL_ABS_TOL_M_S),
        NOMINAL_MAX_REL_TOL * abs(nominal_m_s),
    )


def _disagreement_findings(
    segment: int,
    nominal: float,
    rows: list[int],
    r_start: np.ndarray,
    r_vel: np.ndarray,
    regions: pd.DataFrame,
) -> list[Finding]:
    """A warning per region of ``segment`` off its nominal speed, or one for them all when
    they are many (``MAX_DISAGREEMENTS_LISTED``): short regions well above a slow stroke's
    speed are the slip phases of a stick-slip motion."""
    tol = nominal_tolerance(nominal)
    if len(rows) <= MAX_DISAGREEMENTS_LISTED:
        return [
            Finding(
                "warning",
                "regions",
                f"segment {segment}: measured {r_vel[i] * 1e3:+.1f} mm/s, nominal "
                f"{nominal * 1e3:+.1f} mm/s (off by more than {tol * 1e3:.1f} mm/s)",
                float(r_start[i]),
            )
            for i in rows
        ]
    v = r_vel[rows] * 1e3
    duration = (
        regions["t_end_s"].to_numpy(dtype=float)[rows]
        - regions["t_start_s"].to_numpy(dtype=float)[rows]
    )
    faster = bool(np.all(np.abs(v) > abs(nominal) * 1e3))
    why = (
        ": the piston sticks and slips (stick-slip), each region is one slip, faster than "
        "the stroke; their F–V points are slips, not the stroke's constant velocity"
        if faster
        else ": the stroke's velocity is not held (a servo that hunts, or the plan was not run)"
    )
    return [
        Finding(
            "warning",
            "regions",
            f"segment {segment} ({nominal * 1e3:+.1f} mm/s): {len(rows)} regions of "
            f"{np.median(duration) * 1e3:.0f} ms (median) measured at {v.min():+.1f} to "
            f"{v.max():+.1f} mm/s, off the nominal speed by more than {tol * 1e3:.1f} mm/s" + why,
            float(r_start[rows[0]]),
        )
    ]


def match_segments(
    regions: pd.DataFrame,
    segments: pd.DataFrame,
    explain: Callable[[Any], str] | None = None,
) -> tuple[pd.DataFrame, list[Finding]]:
    """Attach each region to the recorded segment containing it; report disagreements.

    Adds ``segment`` (index, -1 when none), ``kind``, ``label``, ``nominal_velocity_m_s``,
    ``accel_m_s2`` (commanded, NaN when not recorded), ``group``, ``repeat`` and ``agrees``
    (bool) to a copy of ``regions``. ``explain`` (``region_explainer``) says why a segment
    had no region; without it the finding names the possible causes.
    """
    out = regions.copy()
    findings: list[Finding] = []
    n = len(out)
    seg_idx = np.full(n, -1, dtype=np.int64)
    kinds = np.array([""] * n, dtype=object)
    labels = np.array([""] * n, dtype=object)
    nominal = np.full(n, np.nan)
    group = np.array([""] * n, dtype=object)
    repeat = np.full(n, -1, dtype=np.int64)
    agrees = np.ones(n, dtype=bool)
    if segments is None or len(segments) == 0:
        if n:
            findings.append(
                Finding(
                    "info",
                    "regions",
                    "no segment markers: the regions are not checked against a plan",
                )
            )
        out["segment"], out["kind"], out["label"] = seg_idx, kinds, labels
        out["nominal_velocity_m_s"], out["group"], out["repeat"] = nominal, group, repeat
        out["agrees"] = agrees
        out["accel_m_s2"] = np.full(n, np.nan)
        return out, findings
    seg = segments.sort_values("t_start_s").reset_index(drop=True)
    s_start = seg["t_start_s"].to_numpy(dtype=float)
    # a segment without an end is the one the run ended inside (an abort, a file cut short):
    # it holds what was recorded after its start (the measurement mask has left out what came
    # after the end of control)
    s_end = seg["t_end_s"].to_numpy(dtype=float)
    s_end = np.where(np.isnan(s_end), np.inf, s_end)
    s_nom = _column(seg, "nominal_velocity_m_s", np.nan).astype(float)
    s_acc = _column(seg, "accel_m_s2", np.nan).astype(float)
    accel = np.full(n, np.nan)
    # the segment columns as lists, read once (not one pandas lookup per region and field)
    listed = {
        name: seg[name].tolist()
        for name in ("index", "kind", "label", "group", "repeat")
        if name in seg.columns
    }

    def _value(_df: pd.DataFrame, name: str, j: int, default: Any) -> Any:
        if name not in listed:
            return default
        value = listed[name][j]
        if value is None or (isinstance(value, float) and math.isnan(value)):
            return default
        return value

    r_start = out["t_start_s"].to_numpy(dtype=float) if n else np.zeros(0)
    r_vel = out["velocity_m_s"].to_numpy(dtype=float) if n else np.zeros(0)
    mid = 0.5 * (out["t_start_s"].to_numpy(dtype=float) + out["t_end_s"].to_numpy(dtype=float))
    pos = np.searchsorted(s_start, mid, side="right") - 1
    off: dict[int, list[int]] = {}  # segment row -> its regions off the nominal speed
    for i in range(n):
        j = int(pos[i])
        if j < 0 or not (mid[i] <= s_end[j]):
            agrees[i] = False
            findings.append(
                Finding(
                    "warning",
                    "regions",
                    f"constant-velocity region at {out['t_start_s'].iat[i]:.3f}-"
                    f"{out['t_end_s'].iat[i]:.3f} s "
                    f"({out['velocity_m_s'].iat[i] * 1e3:+.1f} mm/s) lies outside every "
                    "recorded segment",
                    float(out["t_start_s"].iat[i]),
                )
            )
            continue
        seg_idx[i] = int(_value(seg, "index", j, j))
        kinds[i] = str(_value(seg, "kind", j, ""))
        labels[i] = str(_value(seg, "label", j, ""))
        group[i] = str(_value(seg, "group", j, ""))
        repeat[i] = int(_value(seg, "repeat", j, -1))
        nominal[i] = s_nom[j]
        accel[i] = s_acc[j]
        vm = float(r_vel[i])
        if np.isfinite(s_nom[j]) and s_nom[j] != 0.0:
            tol = nominal_tolerance(float(s_nom[j]))
            if abs(vm - s_nom[j]) > tol:
                agrees[i] = False
                off.setdefault(j, []).append(i)
        elif np.isfinite(s_nom[j]) and s_nom[j] == 0.0:
            agrees[i] = False
            findings.append(
                Finding(
                    "warning",
                    "regions",
                    f"segment {seg_idx[i]} is nominally still but moves at {vm * 1e3:+.1f} mm/s",
                    float(r_start[i]),
                )
            )
    for j, rows in off.items():
        findings += _disagreement_findings(
            int(_value(seg, "index", j, j)), float(s_nom[j]), rows, r_start, r_vel, out
        )
    findings.sort(key=lambda f: -math.inf if f.t_s is None else f.t_s)
    # constant-velocity segments without a region
    found = set(seg_idx[seg_idx >= 0].tolist())
    for j in range(len(seg)):
        idx = int(_value(seg, "index", j, j))
        if is_measuring(str(_value(seg, "kind", j, "")), float(s_nom[j])) and idx not in found:
            why = explain(seg.iloc[j]) if explain is not None else ""
            findings.append(
                Finding(
                    "warning",
                    "regions",
                    f"segment {idx} ({s_nom[j] * 1e3:+.1f} mm/s, {_value(seg, 'label', j, '')}) "
                    "has no constant-velocity region in the data "
                    + (f"({why})" if why else "(too short, disturbed, or cut by a gap)"),
                    float(s_start[j]),
                )
            )
    out["segment"], out["kind"], out["label"] = seg_idx, kinds, labels
    out["nominal_velocity_m_s"], out["group"], out["repeat"] = nominal, group, repeat
    out["agrees"] = agrees
    out["accel_m_s2"] = accel
    return out, findings


def _column(df: pd.DataFrame, name: str, default: float) -> np.ndarray:
    if name in df.columns:
        return pd.to_numeric(df[name], errors="coerce").to_numpy(dtype=float)
    return np.full(len(df), default)


def _value(df: pd.DataFrame, name: str, j: int, default: Any) -> Any:
    if name not in df.columns:
        return default
    value = df[name].iat[j]
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return default
    return value

"""Force–velocity points: one per constant-velocity region.

This module is pure numpy/pandas (import-linter forbids matplotlib here). It follows the thesis'
recipe for one force–velocity point (section 3.3, steps 1-5):

1. differentiate the displacement numerically to obtain the velocity;
2. find the regions of constant velocity;
3. average the pressure readings over each region;
4. F = (P_2 - P_1) · A_piston (eq. 3.2), here P_2 = strut pressure and P_1 = the oil-side
   pressure of the connected accumulator(s), i.e. the pressure drop across the valve block;
5. one point per region, for every velocity.


Step 1 is ``rigctl.analysis.conditioning``, step 2 ``rigctl.analysis.regions``; this module does
steps 3-5.

Robust averages with their uncertainty (step 3)
-----------------------------------------------
Every average over a region is ``robust_mean``: the samples are compared with a robust line
through them (the slope from the medians of the two halves, the level from the median of what
is left), the scale is the MAD of the residuals (σ = 1.4826·MAD), and a sample further than
``OUTLIER_SIGMAS`` σ from the line is rejected and counted (a load-cell spike, a pressure
glitch). The value is the mean of the rest. Its standard error is the std of the kept samples
about their least-squares line over √n_eff, with the effective sample size of an AR(1) process,
``n_eff = n·(1 - ρ₁)/(1 + ρ₁)`` (ρ₁ the lag-1 autocorrelation of those residuals, ≥ 0): the
analogue low-passes make neighbouring samples alike, and the plain √n would claim several times
too small an error (H. von Storch, F. W. Zwiers, *Statistical Analysis in Climate Research*,
1999, section 6.6.8). A point is "ok" only when it rests on at least ``MIN_EFFECTIVE_SAMPLES``
effective samples and its standard error is within ``max(MAX_REL_SE·|F|, MAX_ABS_SE_N)``; else
its ``status`` says which.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from rigctl.analysis.findings import Finding, iter_rows
from rigctl.analysis.regions import CURRENT_STEP_A

#: a sample further than this many robust standard deviations from the region's robust line is
#: an outlier (5σ: a Gaussian sample crosses it once in 1.7 million)
OUTLIER_SIGMAS = 5.0
#: the medians of ``robust_mean`` use about this many samples of a longer region
_ROBUST_SUBSAMPLE = 2000
#: fewest effective samples behind an "ok" average
MIN_EFFECTIVE_SAMPLES = 10.0
#: largest standard error of an "ok" force, relative ...
MAX_REL_SE = 0.01
#: ... or absolute [N], whichever is larger
MAX_ABS_SE_N = 5.0
#: measured and commanded CVV current differ (tracking error) by more than this [A] ...
TRACKING_TOL_A = 0.01
#: ... and this fraction of the commanded current
TRACKING_REL_TOL = 0.02
#: a measured current off its command by one amount at every commanded level is an offset
#: (of the current sensor's zero, or of the driver), not a tracking error: the levels' mean
#: differences agree with their weighted mean within OFFSET_AGREE_SIGMAS combined standard
#: errors ...
OFFSET_AGREE_SIGMAS = 3.0
#: ... or within this [A] (a fifth of ``TRACKING_TOL_A``: a region's mean current repeats to
#: a fraction of a mA, and a gain error shows as a difference that grows with the current,
#: 14 mA between 0.4 and 1.1 A at 2 %)
OFFSET_AGREE_A = 2e-3
#: fewest commanded levels that show the difference to be one amount
OFFSET_MIN_LEVELS = 2
#: a commanded current below this [A] is the zero level: the driver's output is off there, so
#: what the sensor reads is its zero (``current_offset``)
ZERO_LEVEL_A = 1e-3
#: a region's measured CVV current changed within it when the means of its first and its last
#: quarter differ by more than the level step that starts a new region (``CURRENT_STEP_A``) ...
CHANGE_FRACTION = 0.25
#: ... and by more than this many standard errors of that difference
CHANGE_NOISE_FACTOR = 6.0


@dataclass(frozen=True)
class RobustMean:
    """A robust average over one region (module docstring, step 3)."""

    value: float
    se: float  # standard error, autocorrelation accounted for
    n: int  # finite samples considered
    n_used: int  # samples kept
    n_rejected: int  # outliers rejected
    n_eff: float  # effective number of independent samples
    std: float = math.nan  # of the kept samples about their mean
    std_line: float = math.nan  # of the kept samples about their least-squares line
    slope: float = math.nan  # of that line, per sample

    @classmethod
    def empty(cls, n: int = 0) -> RobustMean:
        return cls(math.nan, math.nan, n, 0, 0, 0.0)

    @classmethod
    def from_row(cls, row: np.ndarray) -> RobustMean:
        """From one row of ``robust_means`` (``_robust.FIELDS``)."""
        value, se, n, n_used, n_rejected, n_eff, std, std_line, slope = row.tolist()
        return cls(value, se, int(n), int(n_used), int(n_rejected), n_eff, std, std_line, slope)

    def widened(self, bound: float) -> RobustMean:
        """The same average with a systematic ``bound`` [its unit] added to its standard error
        in quadrature (a bound the data cannot resolve, as ``sine`` adds its gas-force bound)."""
        return dataclasses.replace(self, se=math.hypot(self.se, bound))

    def scaled(self, factor: float) -> RobustMean:
        """The same average of ``factor·y``."""
        a = abs(factor)
        return RobustMean(
            self.value * factor,
            self.se * a,
            self.n,
            self.n_used,
            self.n_rejected,
            self.n_eff,
            self.std * a,
            self.std_line * a,
            self.slope * factor,
        )


def robust_mean(y: np.ndarray) -> RobustMean:
    """Outlier-rejected mean of ``y`` with its standard error (module docstring, step 3).

    NaN samples are left out; fewer than 3 finite samples give NaN.
    """
    finite = np.isfinite(y)
    k_all = np.nonzero(finite)[0].astype(float)
    yy = y[finite]
    n = yy.size
    if n < 3:
        return RobustMean.empty(n)
    h = n // 2
    # k_all ascends: its medians are its middle elements
    kc = k_all - _sorted_median(k_all)
    # the robust line and scale from at most ~2000 evenly spread samples (as good, much faster)
    step = max(1, n // _ROBUST_SUBSAMPLE)
    m1 = _median(yy[:h:step])
    m2 = _median(yy[n - h :: step])
    dk = _sorted_median(k_all[n - h :]) - _sorted_median(k_all[:h])
    slope = (m2 - m1) / dk if dk > 0 else 0.0
    level = _median(yy[::step] - slope * kc[::step])
    r = yy - level - slope * kc
    sigma = 1.4826 * _median(np.abs(r[::step]))
    # more than half the samples exactly on the line (a quantised reading): the plain std
    scale = sigma if sigma > 0 else float(np.std(r))
    keep = np.abs(r) <= OUTLIER_SIGMAS * scale if scale > 0 else np.ones(n, dtype=bool)
    kept = yy[keep]
    m = kept.size
    if m < 3:
        return RobustMean(float(np.mean(kept)) if m else math.nan, math.nan, n, m, n - m, float(m))
    value = float(np.mean(kept))
    kk = kc[keep]
    kk = kk - kk.mean()
    skk = _dot(kk, kk)
    b = _dot(kk, kept - value) / skk if skk > 0 else 0.0
    e = kept - value - b * kk
    denom = _dot(e, e)
    var = denom / max(m - 2, 1)
    rho = _dot(e[1:], e[:-1]) / denom if denom > 0 else 0.0
    rho = min(max(rho, 0.0), 0.99)
    n_eff = max(1.0, min(float(m), m * (1.0 - rho) / (1.0 + rho)))
    std = math.sqrt(max(_dot(kept - value, kept - value) / m, 0.0))
    return RobustMean(
        value, math.sqrt(var / n_eff), n, m, n - m, n_eff, std, math.sqrt(denom / m), b
    )


def robust_means(y: np.ndarray, starts: np.ndarray, stops: np.ndarray) -> list[RobustMean]:
    """``robust_mean(y[a:b])`` for every range [a, b) of ``starts``/``stops``, in one compiled
    pass (``rigctl.analysis._robust``: the same values; the means to the bit, the standard
    errors and stds to rounding)."""
    from rigctl.analysis._robust import robust_means as kernel

    if len(starts) == 0:
        return []
    rows = kernel(y, starts, stops, _ROBUST_SUBSAMPLE, OUTLIER_SIGMAS)
    return [RobustMean.from_row(row) for row in rows]


def _median(a: np.ndarray) -> float:
    """``np.median`` of a 1-D float array, without its generic machinery (the same order
    statistics from ``np.partition``, the same mean of the middle two; NaN when one is NaN)."""
    n = a.size
    if n == 0:
        return float(np.median(a))
    h = n // 2
    # the last position too, as np.median does: a NaN sorts last
    part = np.partition(a, (h, n - 1) if n % 2 else (h - 1, h, n - 1))
    if np.isnan(part[-1]):
        return math.nan
    return float(part[h]) if n % 2 else float((part[h - 1] + part[h]) / 2)


def _sorted_median(a: np.ndarray) -> float:
    """``np.median`` of an ascending 1-D array without NaN (its middle element or two)."""
    h = a.size // 2
    return float(a[h]) if a.size % 2 else float((a[h - 1] + a[h]) / 2)


def _dot(a: np.ndarray, b: np.ndarray) -> float:
    """Σ a·b without BLAS (whose threads, for long vectors on a busy machine, cost more than
    the sum)."""
    return float(np.einsum("i,i->", a, b))


#: most decimals a count is printed with to show that it lies below its limit (9.96 against
#: 10 needs two; closer than that the count is printed to 6 significant digits)
_BELOW_LIMIT_MAX_DECIMALS = 3


def below_limit_words(value: float, limit: float, decimals: int = 0) -> str:
    """``value`` printed with at least ``decimals`` decimals and as many more as it takes for the
    printed number to be below ``limit`` (the reason a count fails its limit must show on the
    page: an effective sample count of 9.6 rounds to "10", and "10 effective < 10" reads as a
    contradiction). ``value`` at or above ``limit`` is printed with ``decimals``."""
    for d in range(decimals, max(decimals, _BELOW_LIMIT_MAX_DECIMALS) + 1):
        words = f"{value:.{d}f}"
        if not value < limit or float(words) < limit:
            return words
    return f"{value:.6g}"


def point_status(force: RobustMean) -> str:
    """ "ok", or why a force average is not good enough (module docstring, step 3)."""
    if not math.isfinite(force.value):
        return "no value"
    if force.n_eff < MIN_EFFECTIVE_SAMPLES:
        n_eff = below_limit_words(force.n_eff, MIN_EFFECTIVE_SAMPLES)
        return f"too few samples ({n_eff} effective < {MIN_EFFECTIVE_SAMPLES:g})"
    limit = max(MAX_REL_SE * abs(force.value), MAX_ABS_SE_N)
    if not force.se <= limit:
        return f"uncertain (standard error {force.se:.3g} N > {limit:.3g} N)"
    return "ok"


def accumulator_label(valve1: bool, valve2: bool) -> str:
    """Accumulator selection, as procedure files name it: "1" (0.16 l), "2" (0.04 l), "both",
    "none" (locked: oil only)."""
    return {(True, False): "1", (False, True): "2", (True, True): "both"}.get(
        (bool(valve1), bool(valve2)), "none"
    )


@dataclass
class ChannelView:
    """The sample channels the F–V extraction needs, as arrays, with per-channel presence."""

    force: np.ndarray
    p_strut: np.ndarray
    p_acc1_oil: np.ndarray
    p_acc2_oil: np.ndarray
    p_acc1_gas: np.ndarray
    p_acc2_gas: np.ndarray
    displacement: np.ndarray
    current: np.ndarray
    valve1: np.ndarray
    valve2: np.ndarray

    @classmethod
    def of(cls, samples: pd.DataFrame) -> ChannelView:
        def col(name: str) -> np.ndarray:
            if name not in samples.columns:
                return np.full(len(samples), np.nan)
            return samples[name].to_numpy(dtype=float)

        return cls(
            force=col("force"),
            p_strut=col("p_strut"),
            p_acc1_oil=col("p_acc1_oil"),
            p_acc2_oil=col("p_acc2_oil"),
            p_acc1_gas=col("p_acc1_gas"),
            p_acc2_gas=col("p_acc2_gas"),
            displacement=col("displacement"),
            current=col("cvv_current"),
            valve1=samples["valve1"].to_numpy().astype(bool),
            valve2=samples["valve2"].to_numpy().astype(bool),
        )


@dataclass
class DownstreamPressure:
    """Oil pressure on the accumulator side of the valve block over one region."""

    values: np.ndarray  # [Pa], NaN where unknown
    source: str  # which channels were used
    notes: list[str] = field(default_factory=list)
    #: both accumulators open: half the difference of their two pressures [Pa] per sample (the
    #: most by which the pressure the flow works against can differ from their mean); else None
    half_gap: np.ndarray | None = None

    @property
    def split_bound_Pa(self) -> float:
        """``half_gap``'s magnitude over the region [Pa] (its mean: a region's flow, and so its
        passages' loss, is steady); 0 with one accumulator."""
        if self.half_gap is None or not np.isfinite(self.half_gap).any():
            return 0.0
        return abs(float(np.nanmean(self.half_gap)))


def downstream_pressure(ch: ChannelView, a: int, b: int) -> DownstreamPressure:
    """p_1 of eq. 3.2 over samples a:b: the connected accumulator(s)' oil-side pressure.

    Both accumulators open: their mean (they are joined downstream of the valve block; the flow
    split of eq. 4.15-4.17 makes them differ only by the SV10 passages' loss). With one
    accumulator the force rests on its oil-side pressure, so its passage's loss counts as
    damping; the same convention with two makes the pressure the flow works against their mean
    weighted by the two passages' conductances, which the run does not record. The weights lie
    between 0 and 1, so that pressure lies between the two readings, and the plain mean is off
    it by at most half their mean difference over the region: ``split_bound_Pa`` (0 with one
    accumulator; at the thesis' 0.1 m/s about 0.1 kPa, at 0.6 m/s through unequal passages
    about 50 kPa, 2 % of the force). A missing oil-side channel falls back to the same
    accumulator's gas-side pressure: the floating piston's friction is negligible (thesis 4.2.1,
    fig. 4.12), and the fallback is reported.
    """
    v1, v2 = bool(ch.valve1[a]), bool(ch.valve2[a])
    parts: list[np.ndarray] = []
    names: list[str] = []
    notes: list[str] = []
    for on, oil, gas, name in (
        (v1, ch.p_acc1_oil, ch.p_acc1_gas, "acc1"),
        (v2, ch.p_acc2_oil, ch.p_acc2_gas, "acc2"),
    ):
        if not on:
            continue
        o = oil[a:b]
        if np.isfinite(o).mean() >= 0.9:
            parts.append(o)
            names.append(f"p_{name}_oil")
        elif np.isfinite(gas[a:b]).mean() >= 0.9:
            parts.append(gas[a:b])
            names.append(f"p_{name}_gas")
            notes.append(f"p_{name}_oil missing: used p_{name}_gas (floating piston, fig. 4.12)")
        else:
            notes.append(f"p_{name}_oil and p_{name}_gas missing")
            parts.append(np.full(b - a, np.nan))
            names.append(f"p_{name}_oil")
    if not parts:
        return DownstreamPressure(np.full(b - a, np.nan), "none (both valves closed)", notes)
    values = np.mean(np.vstack(parts), axis=0)
    half_gap = 0.5 * (parts[0] - parts[1]) if len(parts) == 2 else None
    return DownstreamPressure(values, "+".join(names), notes, half_gap)


FV_COLUMNS = [
    "region",
    "segment",
    "kind",
    "label",
    "group",
    "repeat",
    "direction",
    "cvv_current_A",
    "cvv_current_source",
    "cvv_current_measured_A",
    "valve1",
    "valve2",
    "accumulators",
    "velocity_m_s",
    "velocity_std_m_s",
    "valve_velocity_m_s",
    "p_strut_rate_Pa_s",
    "nominal_velocity_m_s",
    "t_start_s",
    "t_end_s",
    "n_samples",
    "displacement_mean_m",
    "force_pressure_N",
    "force_pressure_std_N",
    "force_pressure_se_N",
    "force_loadcell_N",
    "force_loadcell_std_N",
    "force_loadcell_se_N",
    "force_N",
    "force_se_N",
    "force_source",
    "n_used",
    "n_rejected",
    "n_effective",
    "friction_N",
    "friction_se_N",
    "p_strut_mean_Pa",
    "p_downstream_mean_Pa",
    "p_strut_fluctuation_Pa",
    "agrees_with_segment",
    "status",
    "notes",
    "setpoint_velocity_m_s",
    "p_acc1_oil_rate_Pa_s",
    "p_acc2_oil_rate_Pa_s",
    "downstream_split_bound_N",
]


@dataclass(frozen=True)
class CurrentOffset:
    """One difference, measured less commanded CVV current, at every commanded level
    (``current_offset``)."""

    offset_A: float  # the levels' weighted mean difference
    se_A: float  # its standard error
    levels_A: tuple[float, ...]  # the commanded levels it was read at
    n_regions: int
    zero_level: bool  # a 0 A level is among them: the sensor's zero (the valve at its command)

    def words(self) -> str:
        levels = ", ".join(f"{x:g}" for x in self.levels_A)
        return (
            f"{1e3 * self.offset_A:+.1f} ± {1e3 * self.se_A:.2g} mA at every commanded level "
            f"({len(self.levels_A)} levels: {levels} A; {self.n_regions} regions)"
        )


def _tolerance(command: np.ndarray) -> np.ndarray:
    """The tracking tolerance of each commanded current [A]."""
    return np.maximum(TRACKING_TOL_A, TRACKING_REL_TOL * np.abs(command))


def _commanded(fv: pd.DataFrame) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The F–V rows listed at a commanded current with a measured one (mask), their commanded
    and their measured currents."""
    command = fv["cvv_current_A"].to_numpy(dtype=float)
    measured = fv["cvv_current_measured_A"].to_numpy(dtype=float)
    use = (
        (fv["cvv_current_source"] == "commanded").to_numpy()
        & np.isfinite(command)
        & np.isfinite(measured)
    )
    return use, command, measured


def current_offset(fv: pd.DataFrame) -> CurrentOffset | None:
    """The CVV current's offset when the measured current is off its command by one amount at
    every commanded level; None when no region is off its command, with fewer than
    ``OFFSET_MIN_LEVELS`` levels, or when the levels' differences disagree (a tracking or gain
    error, a valve that had not settled).

    Per commanded level (rounded to 1 mA) the mean of its regions' differences d = measured −
    commanded and its standard error (their spread over √k; none from one region); the offset
    is their weighted mean (weights 1/SE², equal where a level has no SE), and the levels agree
    when each is within ``OFFSET_AGREE_SIGMAS`` combined SEs of it or ``OFFSET_AGREE_A``. A
    driver that tracks its command badly, or a sensor with a gain error, makes d grow with the
    current; a sensor's zero offset, or a driver's, makes it one amount. At a 0 A command the
    driver's output is off, so a 0 A level that reads the offset too shows the sensor's zero
    (``zero_level``); without one the run cannot tell a sensor's zero (the valve at its command)
    from a driver's offset (the valve at the measured current)."""
    if not len(fv):
        return None
    use, command, measured = _commanded(fv)
    d = measured - command
    if not (use & (np.abs(d) > _tolerance(command))).any():
        return None
    key = np.round(command[use], 3)
    du = d[use]
    levels = np.unique(key)
    if levels.size < OFFSET_MIN_LEVELS:
        return None
    means, ses = [], []
    for level in levels:
        at = du[key == level]
        means.append(float(np.mean(at)))
        ses.append(float(np.std(at, ddof=1) / math.sqrt(at.size)) if at.size > 1 else math.nan)
    m, se = np.asarray(means), np.asarray(ses)
    known = np.isfinite(se) & (se > 0)
    if known.all():
        w = 1.0 / se**2
        offset, offset_se = float(np.sum(w * m) / np.sum(w)), float(1.0 / math.sqrt(np.sum(w)))
    else:
        offset = float(np.mean(m))
        offset_se = float(np.std(du, ddof=1) / math.sqrt(du.size)) if du.size > 1 else math.nan
    spread = OFFSET_AGREE_SIGMAS * np.hypot(np.where(known, se, 0.0), np.nan_to_num(offset_se))
    if not np.all(np.abs(m - offset) <= np.maximum(spread, OFFSET_AGREE_A)):
        return None
    return CurrentOffset(
        offset_A=offset,
        se_A=offset_se,
        levels_A=tuple(float(x) for x in levels),
        n_regions=int(du.size),
        zero_level=bool(np.any(np.abs(levels) < ZERO_LEVEL_A)),
    )


#: the status of a point whose measured CVV current is off its command (``fv_points``)
OFF_COMMAND_STATUS = "current off its command"


def forgive_current_offset(fv: pd.DataFrame) -> pd.DataFrame:
    """``fv`` with the points that are off their command only by the current sensor's zero
    offset back at their status without it (``current_offset`` with a 0 A level: a sensor's
    zero does not change the valve's current): a point whose measured current less the
    offset is within the tracking tolerance of its command is "ok" again (or "see notes" for
    a load-cell force, "clipped" for a clipped one, as ``fv_points`` rules), and its note says
    the offset. Without a 0 A level nothing changes (the offset may be the driver's)."""
    off = current_offset(fv)
    if off is None or not off.zero_level:
        return fv
    use, command, measured = _commanded(fv)
    status = fv["status"].astype(str).to_numpy()
    back = (
        use
        & (status == OFF_COMMAND_STATUS)
        & (np.abs(measured - off.offset_A - command) <= _tolerance(command))
    )
    if not back.any():
        return fv
    out = fv.copy()
    notes = out["notes"].astype(str).to_numpy()
    source = out["force_source"].astype(str).to_numpy()
    said = (
        f" (the current sensor's zero offset, {1e3 * off.offset_A:+.1f} mA: the valve at its "
        "command)"
    )
    for i in np.flatnonzero(back):
        note = f"measured CVV current {measured[i]:.3f} A, commanded {command[i]:.3f} A"
        notes[i] = notes[i].replace(note, note + said)
        if source[i] != "pressure":
            status[i] = "see notes"
        elif "clipped at the sensor range" in notes[i]:
            status[i] = "clipped"
        else:
            status[i] = "ok"
    out["notes"], out["status"] = notes, status
    return out


def tracking_findings(fv: pd.DataFrame) -> list[Finding]:
    """The run-wide finding on the regions whose measured CVV current is off its command:
    one offset at every level (``current_offset``: the sensor's zero with a 0 A level, else a
    sensor's or a driver's zero that the run cannot tell apart), else a tracking error with
    the worst region."""
    if not len(fv):
        return []
    use, command, measured = _commanded(fv)
    off_rows = use & (np.abs(measured - command) > _tolerance(command))
    if not off_rows.any():
        return []
    k = np.flatnonzero(off_rows)
    # the first of the largest differences, as max() over the regions in order
    worst = int(k[np.argmax(np.abs(measured[k] - command[k]))])
    t0 = float(fv["t_start_s"].iat[worst])
    off = current_offset(fv)
    if off is None:
        message = (
            f"CVV current tracking error in {k.size} region(s): measured differs "
            f"from commanded by more than max({TRACKING_TOL_A * 1e3:g} mA, "
            f"{TRACKING_REL_TOL:.0%}); worst {measured[worst]:.3f} A for "
            f"{command[worst]:.3f} A at t = {t0:.3f} s"
        )
    elif off.zero_level:
        message = (
            f"CVV current sensor zero offset: the measured current reads {off.words()}, the "
            "0 A level included (the driver's output is off there): a zero offset of the "
            "current sensor, not a tracking error. The points keep their commanded current "
            "(a sensor's zero does not change the valve's current), their measured current "
            "less the offset checked against the tracking tolerance "
            f"(max({TRACKING_TOL_A * 1e3:g} mA, {TRACKING_REL_TOL:.0%}))"
        )
    else:
        message = (
            f"CVV current off its command by the same {off.words()}, {k.size} of them beyond "
            f"the tracking tolerance (max({TRACKING_TOL_A * 1e3:g} mA, "
            f"{TRACKING_REL_TOL:.0%})): a zero offset of the current sensor or of the CVV "
            "driver, not a tracking error. Without a 0 A level the run cannot tell them apart "
            "(a sensor's zero leaves the valve at its command, a driver's offset does not), so "
            f"the points stay '{OFF_COMMAND_STATUS}'; a region at 0 A (the driver off) would "
            "show which"
        )
    return [Finding("warning", "fv", message, t0)]


def fv_points(
    samples: pd.DataFrame,
    regions: pd.DataFrame,
    piston_area_m2: float,
    friction_model: Callable[[np.ndarray], np.ndarray] | None = None,
    oil_compliance_m3_Pa: float | None = None,
    judge_offset: bool = True,
) -> tuple[pd.DataFrame, list[Finding]]:
    """One force–velocity point per region (module docstring, steps 3-5).

    Every average is a ``robust_mean``: ``force_se_N`` (and ``force_pressure_se_N``,
    ``force_loadcell_se_N``, ``friction_se_N``) its standard error, ``n_used`` the samples
    behind the force, ``n_rejected`` the outliers left out, ``n_effective`` the effective sample
    size; ``status`` is "ok" or why not (``point_status``; a point with a note is not "ok").

    ``cvv_current_A`` is the commanded current when the run records one
    (``cvv_current_source`` = "commanded"), else the measured one ("measured");
    ``cvv_current_measured_A`` is always the measured mean. A region whose measured current
    differs from the commanded by more than ``max(TRACKING_TOL_A, TRACKING_REL_TOL·I)`` is a
    tracking-error finding, and its point is not "ok" ("current off its command"): its force
    is the valve's at the current it had, not at the one it is listed and grouped at.

    When the measured current is off its command by one amount at every commanded level, a
    0 A level among them, that is the current sensor's zero offset, and the points it alone
    moved off their command keep their status (``forgive_current_offset``; ``judge_offset``
    False leaves that to the caller, who sees the whole run's regions); the finding says
    which (``tracking_findings``).

    ``valve_velocity_m_s`` is the flow through the valve block divided by the piston area: the
    piston's displacement rate less what the oil between piston and valve block takes up as it
    is compressed, ``v - (V_oil/β)·(dp_strut/dt)/A_piston`` (eq. 4.7; ``oil_compliance_m3_Pa`` =
    V_oil/β [m³/Pa], given by the caller from a declared source; 0 when compressibility is off;
    None when unknown: no correction, and a finding says so). The valve's characteristic ΔP(q)
    is a function of that flow; on a stiff spring (the 0.04 l accumulator) the pressure rises by
    tens of MPa/s during a stroke and the two velocities differ by several per cent.
    ``p_strut_rate_Pa_s`` is the least-squares slope of the strut pressure over the region.

    ``force_pressure_N`` = mean of (p_strut - p_downstream) · A_piston (eq. 3.2).
    ``force_loadcell_N`` = mean of (F_loadcell - p_downstream · A_piston) - F_friction(v): the
    load cell measures the whole strut force (eq. 4.20 plus friction), the downstream pressure
    times the piston area is the gas spring's share, and ``friction_model(v)`` [N] (the reference
    model's friction look-up, fig. 4.11, at the region's velocity) is removed. It does not use
    the strut pressure, so it stands when that channel is missing; it is as good as the friction
    look-up (the measured friction of ``characteristics.friction_tables`` checks it). Without a
    friction model the friction stays in (noted). ``force_N`` is the pressure value when
    available, else the load-cell value.
    ``p_strut_fluctuation_Pa`` is the std of the pressure drop (of the strut pressure when the
    downstream pressure is unknown) about its linear trend over the region: the flutter
    indicator of fig. 4.9.
    ``downstream_split_bound_N`` is, with both accumulators open, the most by which the mean of
    their two pressures may miss the one the flow works against, times the area
    (``downstream_pressure``'s ``split_bound_Pa``; 0 with one): it is added to ``force_se_N``
    (and the two forces' ``_se_N``) in quadrature, and a point that is "ok" only without it is
    "uncertain" and says why.
    """
    ch = ChannelView.of(samples)
    setpoint = (
        samples["setpoint"].to_numpy(dtype=float)
        if "setpoint" in samples.columns
        else np.full(len(samples), np.nan)
    )
    findings: list[Finding] = []
    rows = []
    missing_reported: set[str] = set()
    if oil_compliance_m3_Pa is None and len(regions):
        findings.append(
            Finding(
                "info",
                "fv",
                "oil compliance not given: valve-flow velocity = piston velocity (no "
                "compressibility correction, eq. 4.7)",
            )
        )
    compliance = oil_compliance_m3_Pa if oil_compliance_m3_Pa is not None else 0.0
    # a region touching a clipped pressure reading has no valid pressure force
    clip_cols = [
        f"{name}_clipped"
        for name in ("p_strut", "p_acc1_oil", "p_acc2_oil", "p_acc1_gas", "p_acc2_gas")
        if f"{name}_clipped" in samples.columns
    ]
    samples_clip = {c: samples[c].to_numpy(dtype=bool) for c in clip_cols}
    friction_all = (
        np.asarray(friction_model(regions["velocity_m_s"].to_numpy(dtype=float)), dtype=float)
        if friction_model is not None and len(regions)
        else None
    )
    rejected_total = 0
    # the downstream pressure of every region first, then each channel's robust averages over
    # all regions in one pass (``robust_means``) over the regions' samples laid side by side
    # (regions may overlap); the loop below picks what each region needs
    from rigctl.analysis._robust import nanmeans

    spans: list[tuple[int, int]] = (
        list(zip(regions["start"].tolist(), regions["stop"].tolist(), strict=True))
        if len(regions)
        else []
    )
    spans = [(int(a), int(b)) for a, b in spans]
    downs = [downstream_pressure(ch, a, b) for a, b in spans]
    length = np.array([b - a for a, b in spans], dtype=np.int64)
    ends = np.cumsum(length)
    starts, stops = ends - length, ends

    def side_by_side(y: np.ndarray) -> np.ndarray:
        return np.concatenate([y[a:b] for a, b in spans]) if spans else np.zeros(0)

    down_cat = np.concatenate([d.values for d in downs]) if downs else np.zeros(0)
    ps_cat, f_cat = side_by_side(ch.p_strut), side_by_side(ch.force)
    stat_dp = robust_means(ps_cat - down_cat, starts, stops)
    stat_lc = robust_means(f_cat - down_cat * piston_area_m2, starts, stops)
    stat_fr = robust_means(f_cat - ps_cat * piston_area_m2, starts, stops)
    stat_ps = robust_means(ps_cat, starts, stops)
    stat_cur = robust_means(side_by_side(ch.current), starts, stops)
    x_mean = nanmeans(side_by_side(ch.displacement), starts, stops)
    ps_mean = nanmeans(ps_cat, starts, stops)
    down_mean = nanmeans(down_cat, starts, stops)
    for i, r in enumerate(iter_rows(regions)):
        a, b = int(r.start), int(r.stop)
        notes: list[str] = []
        down = downs[i]
        notes += down.notes
        for note in down.notes:
            if note not in missing_reported:
                missing_reported.add(note)
                findings.append(Finding("warning", "channel", note, float(r.t_start_s)))
        ps = ch.p_strut[a:b]
        f = ch.force[a:b]
        dp = ps - down.values
        ok_p = np.isfinite(dp)
        clipped = [c for c in clip_cols if samples_clip[c][a:b].any()]
        if clipped:
            notes.append(
                "clipped at the sensor range: " + ", ".join(c[: -len("_clipped")] for c in clipped)
            )
        dp_stat = stat_dp[i] if ok_p.mean() >= 0.9 else RobustMean.empty()
        if ok_p.mean() >= 0.9 and not clipped:
            fp = dp_stat.scaled(piston_area_m2)
        else:
            fp = RobustMean.empty(int(ok_p.sum()))
            if down.source.startswith("none"):
                notes.append("both valves closed: no flow through the valve block")
            elif not np.isfinite(ps).any():
                notes.append("p_strut missing")
        fr = float(friction_all[i]) if friction_all is not None else None
        lc = f - down.values * piston_area_m2
        ok_l = np.isfinite(lc)
        fl = stat_lc[i] if ok_l.mean() >= 0.9 else RobustMean.empty(int(ok_l.sum()))
        fl_value = fl.value
        if math.isfinite(fl_value):
            if fr is not None and math.isfinite(fr):
                fl_value -= fr
            else:
                notes.append("load-cell force includes friction (no friction estimate)")
        # both accumulators open: the pressure the flow works against is known only to lie
        # between the two readings (``downstream_pressure``); that bound is in the ±
        split_N = down.split_bound_Pa * piston_area_m2
        alone = fp if math.isfinite(fp.value) else fl
        if split_N > 0:
            fp, fl = fp.widened(split_N), fl.widened(split_N)
        if math.isfinite(fp.value):
            force, force_stat, source = fp.value, fp, "pressure"
        elif math.isfinite(fl_value):
            force, force_stat, source = fl_value, fl, "loadcell"
        else:
            force, force_stat, source = math.nan, RobustMean.empty(), "none"
        friction = f - ps * piston_area_m2
        ok_f = np.isfinite(friction)
        fric = stat_fr[i] if ok_f.mean() >= 0.9 else RobustMean.empty()
        # pressure drop when the downstream side is known (the spring's rise cancels), else p_strut
        ps_stat = stat_ps[i] if np.isfinite(ps).mean() >= 0.9 else RobustMean.empty()
        fluct = dp_stat.std_line if ok_p.mean() >= 0.9 else ps_stat.std_line
        rate = ps_stat.slope * piston_rate_hz(r)
        v_setpoint = _line_fit(setpoint[a:b])[0] * piston_rate_hz(r)
        acc_rates = [
            _line_fit(p[a:b])[0] * piston_rate_hz(r) for p in (ch.p_acc1_oil, ch.p_acc2_oil)
        ]
        v_valve = float(r.velocity_m_s)
        if math.isfinite(rate):
            v_valve -= compliance * rate / piston_area_m2
        cur = stat_cur[i]
        command = float(getattr(r, "cvv_current_command_A", math.nan))
        off_command = False
        if math.isfinite(command):
            current, current_source = command, "commanded"
            if math.isfinite(cur.value) and abs(cur.value - command) > max(
                TRACKING_TOL_A, TRACKING_REL_TOL * abs(command)
            ):
                notes.append(f"measured CVV current {cur.value:.3f} A, commanded {command:.3f} A")
                off_command = True
        else:
            current, current_source = cur.value, "measured"
        changed = current_change(ch.current[a:b])
        if changed is not None:
            notes.append(
                f"the measured CVV current changed within the region ({changed[0]:.2f} → "
                f"{changed[1]:.2f} A)"
            )
        settling = str(getattr(r, "cvv_settling", "") or "")
        if settling:
            notes.append(settling)
        status = point_status(force_stat)
        if status != "ok" and split_N > 0 and point_status(alone) == "ok":
            apart_kPa = 2e-3 * down.split_bound_Pa
            status = (
                f"uncertain: both accumulators open, their oil sides {apart_kPa:.3g} kPa"
                " apart; the pressure the flow works against lies between them (weighted by"
                f" the SV10 passages' conductances, not recorded): ± {split_N:.3g} N"
            )
        if changed is not None:
            # a mix of two valve settings: the force belongs to neither current (and a status
            # of "uncertain" would blame the scatter, not the current)
            status = "current changed in the region"
        elif status == "ok" and settling:
            status = "CVV settling not known"
        elif status == "ok" and off_command:
            # the force is the valve's at the current it had, not at the one it is listed at
            # (and grouped by, in the headline): a valve still settling, a driver off its command
            status = OFF_COMMAND_STATUS
        elif status == "ok" and notes and source != "pressure":
            status = "see notes"
        elif status == "ok" and clipped:
            status = "clipped"
        rejected_total += force_stat.n_rejected
        rows.append(
            {
                "region": i,
                "segment": int(getattr(r, "segment", -1)),
                "kind": str(getattr(r, "kind", "")),
                "label": str(getattr(r, "label", "")),
                "group": str(getattr(r, "group", "")),
                "repeat": int(getattr(r, "repeat", -1)),
                "direction": str(r.direction),
                "cvv_current_A": current,
                "cvv_current_source": current_source,
                "cvv_current_measured_A": cur.value,
                "valve1": bool(ch.valve1[a]),
                "valve2": bool(ch.valve2[a]),
                "accumulators": accumulator_label(ch.valve1[a], ch.valve2[a]),
                "velocity_m_s": float(r.velocity_m_s),
                "velocity_std_m_s": float(r.velocity_std_m_s),
                "valve_velocity_m_s": v_valve,
                "p_strut_rate_Pa_s": rate,
                "setpoint_velocity_m_s": v_setpoint,
                "p_acc1_oil_rate_Pa_s": acc_rates[0],
                "p_acc2_oil_rate_Pa_s": acc_rates[1],
                "nominal_velocity_m_s": float(getattr(r, "nominal_velocity_m_s", math.nan)),
                "t_start_s": float(r.t_start_s),
                "t_end_s": float(r.t_end_s),
                "n_samples": int(r.n_samples),
                "displacement_mean_m": float(x_mean[i]),
                "force_pressure_N": fp.value,
                "force_pressure_std_N": fp.std,
                "force_pressure_se_N": fp.se,
                "force_loadcell_N": fl_value,
                "force_loadcell_std_N": fl.std,
                "force_loadcell_se_N": fl.se,
                "force_N": force,
                "force_se_N": force_stat.se,
                "force_source": source,
                "n_used": force_stat.n_used,
                "n_rejected": force_stat.n_rejected,
                "n_effective": force_stat.n_eff,
                "friction_N": fric.value,
                "friction_se_N": fric.se,
                "p_strut_mean_Pa": float(ps_mean[i]),
                "p_downstream_mean_Pa": float(down_mean[i]),
                "p_strut_fluctuation_Pa": fluct,
                "downstream_split_bound_N": split_N,
                "agrees_with_segment": bool(getattr(r, "agrees", True)),
                "status": status,
                "notes": "; ".join(notes),
            }
        )
    out = pd.DataFrame(rows, columns=FV_COLUMNS)
    if judge_offset:
        out = forgive_current_offset(out)
    findings += tracking_findings(out)
    if rejected_total:
        findings.append(
            Finding(
                "info",
                "fv",
                f"{rejected_total} force samples rejected as outliers (further than "
                f"{OUTLIER_SIGMAS:g} robust σ from their region's line)",
            )
        )
    return out, findings


def current_change(current: np.ndarray) -> tuple[float, float] | None:
    """(first, last) mean measured CVV current [A] of a region whose current changed within
    it, else None.

    The means are over the first and the last ``CHANGE_FRACTION`` of the region's samples. The
    current changed when they differ by more than the level step ``CURRENT_STEP_A`` (what
    starts a new region, ``rigctl.analysis.regions``) and by more than
    ``CHANGE_NOISE_FACTOR`` standard errors of that difference, from the scatter of the
    samples about the line through the region (``CHANGE_FRACTION`` of a region's samples are
    neighbours, so the plain standard error of a mean holds only for white noise; the
    factor's margin covers the correlation of a filtered current monitor).
    """
    y = current[np.isfinite(current)]
    k = int(CHANGE_FRACTION * y.size)
    if k < 2:
        return None
    first, last = float(np.mean(y[:k])), float(np.mean(y[-k:]))
    if not abs(last - first) > CURRENT_STEP_A:
        return None  # within one level step: no change, whatever the noise (the fit not needed)
    x = np.arange(y.size, dtype=float)
    slope, level = np.polyfit(x, y, 1)
    scatter = float(np.std(y - (slope * x + level)))
    se = scatter * math.sqrt(2.0 / k)
    if abs(last - first) > max(CURRENT_STEP_A, CHANGE_NOISE_FACTOR * se):
        return first, last
    return None


class RangeStats:
    """Sums of one channel over many sample ranges [a, b) in one pass (``np.add.reduceat``), for
    their mean, std and least-squares line.

    Values are taken about a reference (the channel's median) so that the sums of squares keep
    their precision. The ranges must be sorted and must not overlap (regions never do). A range
    with a NaN gets NaN statistics; ``count`` says how many of its samples are finite.
    """

    def __init__(
        self,
        y: np.ndarray,
        a: np.ndarray,
        b: np.ndarray,
        with_std: bool = True,
        with_slope: bool = False,
    ) -> None:
        n = y.size
        sub = y[:: max(1, n // 20_000)]
        sub = sub[np.isfinite(sub)]
        self.ref = float(np.median(sub)) if sub.size else 0.0
        self.a, self.b = a, b
        self.length = (b - a).astype(float)
        idx = np.empty(2 * a.size, dtype=np.int64)
        idx[0::2], idx[1::2] = a, b

        def sums(values: np.ndarray) -> np.ndarray:
            ext = np.concatenate((values, np.zeros(1, dtype=values.dtype)))
            return np.add.reduceat(ext, idx)[0::2].astype(float)

        yc = y - self.ref
        self.count = sums(np.isfinite(y).astype(np.int32)) if a.size else np.zeros(0)
        self.s1 = sums(yc) if a.size else np.zeros(0)
        self.s2 = sums(yc * yc) if a.size and (with_std or with_slope) else None
        self.sk = sums(np.arange(n, dtype=float) * yc) if a.size and with_slope else None

    def mean_std(self) -> tuple[np.ndarray, np.ndarray]:
        """Mean and (population) std of each range."""
        n = self.length
        m1 = self.s1 / n
        if self.s2 is None:
            return self.ref + m1, np.full(n.size, np.nan)
        var = self.s2 / n - m1 * m1
        return self.ref + m1, np.sqrt(np.maximum(var, 0.0))

    def line(self) -> tuple[np.ndarray, np.ndarray]:
        """(slope per sample, std about the line) of each range."""
        assert self.sk is not None and self.s2 is not None
        n = self.length
        m1 = self.s1 / n
        kbar = 0.5 * (self.a + self.b - 1)
        skk = n * (n * n - 1) / 12.0
        sky = self.sk - kbar * self.s1
        with np.errstate(invalid="ignore", divide="ignore"):
            slope = np.where(n >= 3, sky / skk, np.nan)
            var = self.s2 / n - m1 * m1 - slope * slope * skk / n
        return slope, np.where(n >= 3, np.sqrt(np.maximum(var, 0.0)), np.nan)


def piston_rate_hz(region: Any) -> float:
    """Sample rate [Hz] of a region row (from its sample count and times)."""
    span = float(region.t_end_s) - float(region.t_start_s)
    return (int(region.n_samples) - 1) / span if span > 0 else math.nan


def _line_fit(y: np.ndarray) -> tuple[float, float]:
    """(slope per sample, std about the line) of ``y`` over its sample index; NaN if too few.

    All finite: closed forms for an even index (Σ(k - k̄)² = n(n² - 1)/12), one pass over y.
    """
    n = y.size
    finite = np.isfinite(y)
    if finite.all():
        if n < 3:
            return math.nan, math.nan
        k = np.arange(n, dtype=float) - 0.5 * (n - 1)
        ym = float(y.mean())
        skk = n * (n * n - 1) / 12.0
        slope = _dot(k, y) / skk
        var = float(np.mean((y - ym) ** 2)) - slope * slope * skk / n
        return slope, math.sqrt(max(var, 0.0))
    if finite.sum() < 3:
        return math.nan, math.nan
    k = np.arange(n, dtype=float)[finite]
    yy = y[finite]
    kc = k - k.mean()
    slope = _dot(kc, yy - yy.mean()) / _dot(kc, kc)
    return slope, float(np.std(yy - yy.mean() - slope * kc))


# --- the pressure transducers' agreement at rest -----------------------------------------------

#: a rest: the piston slower than this [m/s] (the velocity channel's noise is far below it) ...
REST_SPEED_M_S = 1e-3
#: ... for at least this long [s] once the flow through the valve block has settled ...
REST_MIN_S = 0.1
#: ... which it has this long [s] after the piston stops (the oil column's time constant is a
#: few ms)
REST_SETTLE_S = 0.05


def rest_windows(
    t: np.ndarray, rest: np.ndarray, rate_hz: float, split_s: np.ndarray, rows: range
) -> list[tuple[int, int]]:
    """The (start, stop) rows of each stretch where ``rest`` holds for ``REST_MIN_S`` after
    ``REST_SETTLE_S``, split at the times ``split_s``, whose start lies in ``rows``; the
    settling time is left out of it."""
    if not len(t):
        return []
    cut = np.zeros(len(t), dtype=bool)
    cut[np.clip(np.searchsorted(t, split_s), 0, len(t) - 1)] = True
    edges = np.diff(np.r_[0, rest.astype(np.int8), 0])
    starts, stops = np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0]
    settle, least = round(REST_SETTLE_S * rate_hz), round(REST_MIN_S * rate_hz)
    # the long enough only (splitting shortens, never lengthens): a noisy velocity crosses
    # the threshold in thousands of short stretches an hour
    long = stops - starts >= settle + least
    starts, stops = starts[long], stops[long]
    out = []
    for a0, b0 in zip(starts.tolist(), stops.tolist(), strict=True):
        inner = np.nonzero(cut[a0 + 1 : b0])[0]
        bounds = [a0, *(a0 + 1 + inner).tolist(), b0]
        for a, b in itertools.pairwise(bounds):
            a += settle
            if b - a < least or not (rows.start <= a - settle < rows.stop):
                continue
            out.append((a, b))
    return out


#: fewest rests the transducers' agreement is judged by
MIN_RESTS = 3
#: an offset is reported (and what rests on the transducer it names is not "ok") when the force
#: it moves the F–V points by, offset · A_piston, exceeds this [N] (the absolute part of the
#: "ok" bar of a point's standard error, ``MAX_ABS_SE_N``) and three of its standard errors
REST_OFFSET_N = MAX_ABS_SE_N
#: a row that loses its "ok" to an offset is given its value without the offset beside it when
#: the offset's force is known to this [N] (a fifth of an "ok" point's absolute bar: the
#: correction then adds little to the row's own uncertainty); it is said, never applied
REST_CORRECTED_SE_N = MAX_ABS_SE_N / 5
#: the words of a status an offset at rest gives (after the channel's name): an offset moves a
#: level, not a slope, so the spring rates do not inherit it from their bins (``headline``)
REST_OFFSET_STATUS = "offset at rest"
#: ... and a sensitivity error's (it moves slopes too)
REST_GAIN_STATUS = "sensitivity off at rest"


@dataclass(frozen=True)
class RestReading:
    """The pressures at one rest (``rest_drops``): the median of each transducer that reads the
    strut's one oil pressure there (p_strut and each connected accumulator's oil and gas sides:
    no oil flows through the valve block, and the floating piston's friction is negligible,
    thesis 4.2.1, fig. 4.12), and the F–V points' downstream pressure (``downstream_pressure``)."""

    pressures: dict[str, float]  # channel -> [Pa]
    drop_Pa: float  # the median of p_strut − the downstream pressure (the F–V points' drop)
    downstream_Pa: float  # the median of the downstream pressure


def rest_drops(
    samples: pd.DataFrame, velocity: np.ndarray, rate_hz: float, split_s: np.ndarray, rows: range
) -> list[RestReading]:
    """The pressures (``RestReading``) at each rest (``REST_SPEED_M_S`` for ``REST_MIN_S``
    after ``REST_SETTLE_S``, the valves unchanged, an accumulator connected) that starts in
    ``rows``: their medians. At rest no oil flows through the valve block, so every transducer
    of the strut's oil reads the same pressure: what they differ by is the transducers' (a zero
    offset, or a sensitivity error when it grows with the pressure). Rests are split at the
    times ``split_s`` (the segment starts: the analysis in blocks cuts there too, so both find
    the same rests)."""
    if not len(samples) or "p_strut" not in samples.columns:
        return []
    ch = ChannelView.of(samples)
    t = samples["time_s"].to_numpy(dtype=float)
    rest = (np.abs(velocity) < REST_SPEED_M_S) & np.isfinite(ch.p_strut)
    out = []
    for a, b in rest_windows(t, rest, rate_hz, split_s, rows):
        if (ch.valve1[a:b] != ch.valve1[a]).any() or (ch.valve2[a:b] != ch.valve2[a]).any():
            continue
        if not (ch.valve1[a] or ch.valve2[a]):
            continue
        down = downstream_pressure(ch, a, b).values
        drop = ch.p_strut[a:b] - down
        if not np.isfinite(drop).mean() >= 0.9:
            continue
        pressures = {"p_strut": float(np.nanmedian(ch.p_strut[a:b]))}
        for on, k, oil, gas in ((ch.valve1[a], 1, ch.p_acc1_oil, ch.p_acc1_gas),
                                (ch.valve2[a], 2, ch.p_acc2_oil, ch.p_acc2_gas)):  # fmt: skip
            for side, y in (("oil", oil), ("gas", gas)):
                if on and np.isfinite(y[a:b]).mean() >= 0.9:
                    pressures[f"p_acc{k}_{side}"] = float(np.nanmedian(y[a:b]))
        out.append(RestReading(pressures, float(np.nanmedian(drop)), float(np.nanmedian(down))))
    return out


def _median_se(values: np.ndarray) -> tuple[float, float]:
    """(median, its standard error 1.2533·1.4826·MAD/√k) of the rests' values."""
    centre = float(np.median(values))
    spread = 1.4826 * float(np.median(np.abs(values - centre)))
    return centre, 1.2533 * spread / math.sqrt(values.size)


def _accumulators_of(label: str) -> tuple[int, ...]:
    """The accumulators a selection label ("1", "2", "both", "none") connects."""
    return {"1": (1,), "2": (2,), "both": (1, 2)}.get(str(label), ())


@dataclass(frozen=True)
class RestOffset:
    """What the rests say is off (``rest_offset_check``): the transducer, when the rests tell
    it, and what that moves. A ``findings.Fault``: its ``reasons`` name the rows it moves.

    ``channels``: the transducer(s) it may be, one when the rests tell it (the one that
    disagrees with the others, which agree with each other), p_strut and the downstream oil
    side(s) when they cannot. ``offset_Pa``: what ``channels[0]`` reads above the others (when
    it is told), else p_strut above the downstream pressure. ``gain``: a sensitivity error of it
    (a fraction of the pressure) when the rests' disagreement grows with their pressure, else
    None (a zero offset)."""

    channels: tuple[str, ...]
    offset_Pa: float
    se_Pa: float
    n_rests: int
    gain: float | None
    piston_area_m2: float

    @property
    def told(self) -> bool:
        return len(self.channels) == 1

    @property
    def label(self) -> str:
        return " or ".join(self.channels)

    def _strut(self) -> bool:
        return "p_strut" in self.channels

    def _oil(self) -> tuple[int, ...]:
        """The accumulators whose oil side it may be."""
        return tuple(k for k in (1, 2) if f"p_acc{k}_oil" in self.channels)

    def fv_force_N(self, accumulators: str) -> float:
        """What it adds to an F–V force of this selection, (p_strut − p_downstream)·A [N]."""
        if not self.told:
            return self.offset_Pa * self.piston_area_m2  # the drop's, whichever side it is
        if self._strut():
            return self.offset_Pa * self.piston_area_m2
        accs = _accumulators_of(accumulators)
        share = sum(k in self._oil() for k in accs) / len(accs) if accs else 0.0
        # the downstream pressure is the mean of the connected accumulators' oil sides
        return -self.offset_Pa * self.piston_area_m2 * share

    def spring_force_N(self, accumulators: str) -> float:
        """What it adds to a spring force of this selection, p_acc,oil·A [N] (0: none)."""
        accs = _accumulators_of(accumulators)
        if not accs or not self._oil():
            return 0.0
        if not self.told:
            return -self.offset_Pa * self.piston_area_m2  # if it is the accumulator side's
        share = sum(k in self._oil() for k in accs) / len(accs)
        return self.offset_Pa * self.piston_area_m2 * share

    def _words(self, moved_N: float, value: float, se: float, whose: str = "") -> str:
        """A row's status: the transducer, what it moves this row by (``whose``: the side it
        is, for a row that only one side moves, when the rests cannot tell it) and, for an
        offset known well enough (``REST_CORRECTED_SE_N``) that moves the row whichever side it
        is, the row's value without it (said, not applied)."""
        if self.gain is not None:
            return f"{self.label} {REST_GAIN_STATUS} ({self.gain:+.2%} of its pressure)"
        said = (
            f"{self.label} {REST_OFFSET_STATUS} ({self.offset_Pa / 1e3:+.3g} kPa: {moved_N:+.1f} N"
        )
        if whose:
            return said + f" if it is {whose}'s)"
        u = self.se_Pa * self.piston_area_m2
        if u <= REST_CORRECTED_SE_N and math.isfinite(value):
            pm = f" ± {math.hypot(se, u):.2g}" if math.isfinite(se) else ""
            said += f"; {value - moved_N:.2f}{pm} N without it"
        return said + ")"

    def reasons(self, table: str, frame: pd.DataFrame) -> dict[str, pd.Series]:
        """The rows it moves (``findings.Fault``): the F–V points of the pressure drop and the
        blow-off points of every selection whose drop it is in (all, when it is p_strut's or
        cannot be told), the friction rows and the friction summary (load cell − p_strut·A)
        when it is or may be p_strut's, the spring bins (p_acc,oil·A) of the selections with
        an accumulator whose oil side it is or may be."""
        if not len(frame):
            return {}
        a = self.piston_area_m2
        if table in ("fv", "blowoff"):
            force = "force_N" if table == "fv" else "blowoff_force_N"
            words = []
            for r in iter_rows(frame):
                moved = self.fv_force_N(str(r.accumulators))
                if not (table == "blowoff" or r.force_source == "pressure") or moved == 0.0:
                    words.append("")
                    continue
                # a knee's uncertainty is its interval (the columns beside it): no ± here
                se = float(r.force_se_N) if table == "fv" else math.nan
                words.append(self._words(moved, float(getattr(r, force)), se))
            return {"status": pd.Series(words, index=frame.index)}
        if table == "spring":
            words = []
            for r in iter_rows(frame):
                moved = self.spring_force_N(str(r.accumulators))
                value, se = float(r.spring_force_N), float(r.spring_force_se_N)
                whose = "" if self.told else "the accumulator side"
                words.append(self._words(moved, value, se, whose) if moved != 0.0 else "")
            return {"status": pd.Series(words, index=frame.index)}
        if not self._strut():
            return {}
        # friction = load cell − p_strut·A carries −(p_strut's offset)·A
        moved = -self.offset_Pa * a
        whose = "" if self.told else "p_strut"
        if table == "friction":
            said = [
                self._words(moved, float(r.friction_N), float(r.friction_se_N), whose)
                for r in iter_rows(frame)
            ]
            return {"status": pd.Series(said, index=frame.index)}
        if table != "friction_summary":
            return {}
        out: dict[str, pd.Series] = {}
        for column, v_col, u_col in (("static_status", "static_N", "static_se_N"),
                                     ("dynamic_status", "dynamic_N", "dynamic_se_N")):  # fmt: skip
            pairs = zip(frame[v_col], frame[u_col], strict=True)
            words = [self._words(moved, float(v), float(u), whose) for v, u in pairs]
            out[column] = pd.Series(words, index=frame.index)
        out["status"] = pd.Series(self._words(moved, math.nan, 0.0, whose), index=frame.index)
        return out


def _pair(readings: Sequence[RestReading], i: str, j: str) -> tuple[float, float, int] | None:
    """(median, its standard error, rests) of p_i − p_j over the rests that read both, None
    with fewer than ``MIN_RESTS``."""
    d = np.array([r.pressures[i] - r.pressures[j] for r in readings
                  if i in r.pressures and j in r.pressures])  # fmt: skip
    if d.size < MIN_RESTS:
        return None
    return (*_median_se(d), d.size)


def _odd_one(readings: Sequence[RestReading], area: float) -> tuple[str | None, str]:
    """The transducer that disagrees at rest with every other one it was read with (at least
    two), where those others agree with each other (``REST_OFFSET_N`` and three standard
    errors, as the drop's check): (its name, ""), or (None, why the rests cannot tell it)."""
    names = sorted({c for r in readings for c in r.pressures})
    pairs = {}
    for i, j in itertools.combinations(names, 2):
        p = _pair(readings, i, j)
        if p is not None:
            pairs[(i, j)] = abs(p[0]) * area > REST_OFFSET_N and abs(p[0]) > 3 * p[1]
    odd = []
    for c in names:
        mine = [off for (i, j), off in pairs.items() if c in (i, j)]
        rest = [off for (i, j), off in pairs.items() if c not in (i, j)]
        if len(mine) >= 2 and all(mine) and rest and not any(rest):
            odd.append(c)
    if len(odd) == 1:
        return odd[0], ""
    if len(names) < 3 or len(pairs) < 3:
        missing = [f"p_acc{k}_gas" for k in (1, 2) if f"p_acc{k}_oil" in names
                   and f"p_acc{k}_gas" not in names]  # fmt: skip
        lacks = f" ({', '.join(missing)} not read)" if missing else ""
        return None, f"no third transducer reads the pressure at rest{lacks}"
    return None, "the transducers disagree in more than one pair"


def rest_offset_check(
    drops: Sequence[RestReading], piston_area_m2: float
) -> tuple[RestOffset | None, list[Finding]]:
    """What the rests (``rest_drops``) say of the pressure transducers: the fault (a
    ``findings.Fault`` whose rows ``findings.demote`` takes the "ok" from) and a warning, or
    (None, []) when they agree.

    The check is the F–V points' own: the median of the rests' pressure drops p_strut − p_1,
    ± 1.2533·1.4826·MAD/√k, moves every force from the pressure drop by drop · A_piston; above
    ``REST_OFFSET_N`` and three standard errors it is said. Which transducer is off the
    others tell: at rest p_strut, the connected accumulators' oil sides and their gas sides
    read one pressure, so with three or more of them the one that disagrees with all others,
    which agree among themselves, is the one off (``_odd_one``); its offset is the median of
    its reading less the mean of the others'. With two only (no gas-side transducer) it
    cannot be told, and what rests on either side is not "ok". What each table carries of it:
    the F–V points and blow-off points the drop (or the downstream side's share of it, half
    with both accumulators open), friction (load cell − p_strut·A) −A·offset when it is
    p_strut's, the spring bins (p_acc,oil·A) +A·offset when it is an oil side's; the spring
    rates, slopes, are not moved by an offset.

    What kind of error it is the rests' pressures tell, when they span at least
    ``GAIN_SPAN`` of their median: the least-squares line of the disagreement on the pressure;
    a slope beyond three of its standard errors and ``GAIN_TOL`` is a sensitivity (gain) error
    of one transducer against the others, whose force error grows with the pressure (and which
    moves slopes too: the spring rates lose their "ok"), not an offset."""
    values = np.asarray([r.drop_Pa for r in drops], dtype=float)
    if values.size < MIN_RESTS:
        return None, []
    drop, drop_se = _median_se(values)
    a = piston_area_m2
    if not (abs(drop) * a > REST_OFFSET_N and abs(drop) > 3 * drop_se):
        return None, []
    odd, why = _odd_one(drops, a)
    if odd is not None:
        # the odd one's reading less the mean of the others' at each rest that reads it
        points = [
            (r.pressures[odd] - level, level)
            for r in drops
            if odd in r.pressures
            for level in [float(np.mean([p for c, p in r.pressures.items() if c != odd]))]
        ]
        offset, se = _median_se(np.array([d for d, _ in points]))
        channels: tuple[str, ...] = (odd,)
    else:
        points = [(r.drop_Pa, r.downstream_Pa) for r in drops]
        offset, se = drop, drop_se
        oil = sorted({c for r in drops for c in r.pressures if c.endswith("_oil")})
        channels = ("p_strut", *oil)
    gain = _rest_gain(points)
    fault = RestOffset(channels, offset, se, values.size, gain, a)
    return fault, [Finding("warning", "fv", _rest_words(fault, points, why))]


def _rest_words(fault: RestOffset, points: Sequence[tuple[float, float]], why: str) -> str:
    """The warning of ``rest_offset_check``: what reads off, what kind of error, which tables
    lose their "ok" and by how much."""
    a = fault.piston_area_m2
    ch = fault.channels[0]
    told = f"(± {fault.se_Pa / 1e3:.2g}) "
    counted = f"the median of {fault.n_rests} rests, where no oil flows through the valve block"
    if fault.told:
        others = "p_strut" if ch != "p_strut" else "the connected accumulator's oil side"
        said = (
            f"at rest {ch} reads {fault.offset_Pa / 1e3:+.3g} kPa {told}against {others} and "
            f"the other transducers of the strut's oil, which agree with each other ({counted}): "
        )
    else:
        said = (
            f"at rest p_strut reads {fault.offset_Pa / 1e3:+.3g} kPa {told}against the "
            f"connected accumulator's oil-side pressure ({counted}): "
        )
    level = float(np.median([p for _, p in points]))
    if fault.gain is not None:
        whose = ch if fault.told else "one transducer against the other"
        kind = (
            f"it grows with the pressure, {fault.gain:+.2%} of it "
            f"(± {_rest_gain_se(points):.2g}), so it is a sensitivity error of {whose}, not a "
            f"zero offset; at the rests' {level / 1e6:.3g} MPa"
        )
        fix = "check the transducers' sensitivities"
    else:
        kind = f"a zero offset of {ch}" if fault.told else "a zero offset between the transducers"
        fix = f"zero {ch}" if fault.told else "zero the transducers"
    drop_N = fault.offset_Pa * a if (not fault.told or ch == "p_strut") else -fault.offset_Pa * a
    carries = f"every force from the pressure drop carries {drop_N:+.3g} N of it"
    if fault.told and ch != "p_strut":
        carries += " (half of it with both accumulators open)"
    if not fault.told:
        tables = (
            f"which transducer is off the run cannot tell ({why}): friction (load cell − "
            f"p_strut·A) carries {-fault.offset_Pa * a:+.3g} N if it is p_strut, the spring "
            f"forces {-fault.offset_Pa * a:+.3g} N if it is the accumulator side; the F–V "
            "points of the pressure drop, the blow-off points, the friction rows, the static "
            "and dynamic friction and the spring bins are not ok"
        )
    elif ch == "p_strut":
        tables = (
            f"friction (load cell − p_strut·A) {-fault.offset_Pa * a:+.3g} N: the F–V points "
            "of the pressure drop, the blow-off points, the friction rows and the static and "
            "dynamic friction are not ok; the spring forces do not rest on p_strut"
        )
    else:
        tables = (
            f"every spring force {fault.offset_Pa * a:+.3g} N: the F–V points, blow-off "
            "points and spring bins of the selections it is connected in are not ok; friction "
            "rests on p_strut and is not moved"
        )
        if fault.gain is None:
            tables += ", nor are the spring rates (an offset moves no slope)"
    said += f"{kind}; {carries}, {tables}"
    if fault.gain is None and fault.se_Pa * a <= REST_CORRECTED_SE_N:
        said += (
            " (each row's status gives its value without it)"
            if fault.told
            else " (the F–V and blow-off points' status gives their value without it)"
        )
    return said + f": {fix}"


#: the rests' pressures tell an offset from a gain error when they span at least this fraction
#: of their median (the gas pressure at the stroke's ends and with each selection)
GAIN_SPAN = 0.1
#: ... and the drop's slope on the pressure is beyond this (a transducer's stated linearity)
GAIN_TOL = 0.002


def _rest_fit(drops: Sequence[tuple[float, float]]) -> tuple[float, float] | None:
    """(slope, its standard error) of the rests' drops on their pressures, None when the
    pressures span too little (``GAIN_SPAN``) or the rests are too few for a residual."""
    d = np.array([x for x, _ in drops], dtype=float)
    p = np.array([y for _, y in drops], dtype=float)
    if d.size < MIN_RESTS or not np.isfinite(p).all():
        return None
    if not np.ptp(p) >= GAIN_SPAN * abs(float(np.median(p))):
        return None
    pc = p - p.mean()
    slope = float(pc @ (d - d.mean())) / float(pc @ pc)
    resid = d - d.mean() - slope * pc
    se = math.sqrt(float(resid @ resid) / (d.size - 2) / float(pc @ pc)) if d.size > 2 else math.inf
    return slope, se


def _rest_gain(drops: Sequence[tuple[float, float]]) -> float | None:
    """The gain error the rests show (``rest_offset_check``), None when they show none."""
    fit = _rest_fit(drops)
    if fit is None:
        return None
    slope, se = fit
    return slope if abs(slope) > max(3 * se, GAIN_TOL) else None


def _rest_gain_se(drops: Sequence[tuple[float, float]]) -> float:
    fit = _rest_fit(drops)
    return fit[1] if fit is not None else math.nan


# --- the repeats of a condition: do they agree within their standard errors? ------------------

#: the repeats of the run's conditions disagree when the χ² of their forces about their
#: conditions' means is beyond chance at this level ...
REPEAT_P = 1e-3
#: ... and they scatter by more than this fraction of their force rms (half the largest
#: relative standard error of an "ok" point: a smaller scatter changes no "ok")
REPEAT_REL = MAX_REL_SE / 2
#: fewest conditions measured more than once behind the check
MIN_REPEATED = 2


def repeat_condition(strokes: pd.DataFrame) -> list[pd.Series]:
    """The keys that make strokes repeats of one condition (``repeat_scatter``, and the
    friction repeats of ``friction_drift``): the CVV current to 0.01 A, the accumulator
    selection and the speed to 0.1 mm/s, the nominal one where the segment records it, else
    the measured one."""
    speed = strokes["nominal_velocity_m_s"].where(
        np.isfinite(strokes["nominal_velocity_m_s"].astype(float)), strokes["velocity_m_s"]
    )
    return [strokes["cvv_current_A"].round(2), strokes["accumulators"], speed.round(4)]


def repeat_scatter(fv: pd.DataFrame) -> list[Finding]:
    """Whether the conditions measured more than once (the "ok" points of one direction, CVV
    current, accumulator selection and nominal speed) agree within their standard errors, and
    how their force moved with time.

    A repeat is a stroke: the points of one segment (a stroke whose region was split) are
    first one, their inverse-variance mean with the larger of its propagated standard error and
    their scatter's; points without a segment are each their own. χ² = Σ (F_i − F̄_c)²/se_i²
    over the repeats, F̄_c the inverse-variance mean of condition c,
    on Σ(k_c − 1) degrees of freedom. Beyond chance (``REPEAT_P``) and by more than
    ``REPEAT_REL`` rms, the force changed between repeats by more than a point's standard error
    says (oil warming, wear, a drifting sensor): a
    warning gives their rms scatter, the relative change per minute (the least-squares slope
    of F_i/F̄_c − 1 on the time from the condition's mean time, ± its standard error from the
    residuals), and that the ± of a condition measured once holds none of it. Within, an info
    says the repeats agree."""
    if not len(fv) or "status" not in fv.columns:
        return []
    ok = fv[(fv["status"].astype(str) == "ok") & np.isfinite(fv["force_N"].astype(float))]
    ok = ok[ok["force_se_N"].astype(float) > 0]
    if not len(ok):
        return []
    ok = _per_stroke(ok)
    key = [ok["direction"], *repeat_condition(ok)]
    chi2, dof, conditions = 0.0, 0, 0
    rel: list[float] = []
    dt: list[float] = []
    for _, g in ok.groupby(key):
        if len(g) < 2:
            continue
        f = g["force_N"].to_numpy(dtype=float)
        w = 1.0 / g["force_se_N"].to_numpy(dtype=float) ** 2
        mean = float(np.sum(w * f) / np.sum(w))
        chi2 += float(np.sum(w * (f - mean) ** 2))
        dof += len(g) - 1
        conditions += 1
        t = 0.5 * (g["t_start_s"].to_numpy(dtype=float) + g["t_end_s"].to_numpy(dtype=float))
        rel += (f / mean - 1.0).tolist()
        dt += (t - t.mean()).tolist()
    if conditions < MIN_REPEATED:
        return []
    from scipy.special import chdtrc

    ratio = chi2 / dof
    p = float(chdtrc(dof, chi2))
    counted = f"{conditions} conditions measured more than once ({dof + conditions} strokes)"
    r, x = np.asarray(rel), np.asarray(dt)
    rms = math.sqrt(float(np.sum(r**2)) / dof)
    if not p < REPEAT_P:
        return [
            Finding(
                "info",
                "fv",
                f"the repeats agree within their standard errors: {counted}, χ²/dof "
                f"= {ratio:.2g} (p = {p:.2g})",
            )
        ]
    sxx = float(x @ x)
    trend = ""
    if sxx > 0 and r.size > 2:
        slope = float(x @ r) / sxx
        resid = r - slope * x
        # the residuals' degrees of freedom: the points less the conditions' means and the slope
        free = r.size - conditions - 1
        se = math.sqrt(float(resid @ resid) / free / sxx) if free > 0 else math.inf
        trend = (
            f"; with time their force changed by {slope * 60:+.2%} per minute (± {se * 60:.2%})"
            if abs(slope) > 3 * se
            else f"; no trend with time ({slope * 60:+.2%} ± {se * 60:.2%} per minute)"
        )
    if not rms > REPEAT_REL:
        return [
            Finding(
                "info",
                "fv",
                "the repeats scatter by more than their standard errors say, but by little: "
                f"{counted}, {rms:.2%} rms about their means (χ²/dof = {ratio:.2g}, "
                f"p = {p:.2g}), within {REPEAT_REL:.1%}{trend}",
            )
        ]
    return [
        Finding(
            "warning",
            "fv",
            f"the repeats disagree beyond their standard errors: {counted} scatter "
            f"{rms:.2%} rms about their means, χ²/dof = {ratio:.3g}{trend}. The force changed "
            "between repeats (oil warming, wear, a drifting sensor): the headline's ± of a "
            "repeated condition holds that scatter, the ± of a condition measured once does not",
        )
    ]


#: what ``repeat_scatter`` reads of a stroke besides its force
_STROKE_KEYS = (
    "direction",
    "cvv_current_A",
    "accumulators",
    "nominal_velocity_m_s",
    "velocity_m_s",
)


def _per_stroke(ok: pd.DataFrame) -> pd.DataFrame:
    """One row per stroke (``repeat_scatter``): the points of a segment combined (in one
    grouped pass: an hour's run has thousands of regions)."""
    n = len(ok)
    segment = ok["segment"].to_numpy(dtype=float) if "segment" in ok.columns else np.full(n, -1.0)
    own = ~(segment >= 0)
    f = ok["force_N"].to_numpy(dtype=float)
    w = 1.0 / ok["force_se_N"].to_numpy(dtype=float) ** 2
    frame = pd.DataFrame(
        {
            "g": np.where(own, -1.0 - np.arange(n), segment),
            "f": f,
            "w": w,
            "wf": w * f,
            "t0": ok["t_start_s"].to_numpy(dtype=float),
            "t1": ok["t_end_s"].to_numpy(dtype=float),
            **{c: ok[c].to_numpy() for c in _STROKE_KEYS},
        }
    )
    agg = frame.groupby("g", sort=False).agg(
        w=("w", "sum"),
        wf=("wf", "sum"),
        k=("f", "size"),
        sd=("f", "std"),
        t_start_s=("t0", "min"),
        t_end_s=("t1", "max"),
        **{c: (c, "first") for c in _STROKE_KEYS},
    )
    propagated = np.sqrt(1.0 / agg["w"].to_numpy())
    scatter = agg["sd"].to_numpy(dtype=float) / np.sqrt(agg["k"].to_numpy(dtype=float))
    return agg.assign(
        force_N=agg["wf"] / agg["w"], force_se_N=np.fmax(propagated, scatter)
    ).reset_index(drop=True)


# --- the measured velocity against the setpoint's ---------------------------------------------

#: the measured velocities are said to be off the setpoint's when their median ratio differs
#: from 1 by more than this (and three of its standard errors): a servo follows a constant
#: velocity (its lag shifts the position, not the slope), but a short region at speed still
#: holds the tail of its settling after the acceleration (on the simulated bench +1.4 % at
#: 400 mm/s over 50 ms, +0.3 % at 50 mm/s over 1.2 s; the median over a run +0.9 %); a
#: displacement transducer's sensitivity off moves every velocity, and the F–V curve's speed
#: axis, by its whole error
VELOCITY_SCALE_TOL = 0.02
#: regions whose setpoint moves slower than this [m/s] are left out of the ratio (its noise
#: and the servo's creep weigh there)
VELOCITY_SCALE_MIN_M_S = 5e-3


def velocity_scale(fv: pd.DataFrame) -> list[Finding]:
    """The constant-velocity regions' measured velocity against their setpoint's (the slope of
    the ``setpoint`` channel over the region): the median of the ratios,
    ± 1.2533·1.4826·MAD/√n. Off 1 by more than ``VELOCITY_SCALE_TOL`` and three standard
    errors, a warning: either the servo does not run
    at its setpoint, or the displacement transducer's sensitivity is off (then every velocity,
    and the F–V curve's speed axis, is off by that ratio). Otherwise an info that says which
    held: within three standard errors of 1 (agree); off 1 beyond them but within the tolerance
    (agree within it only: the settling tail the tolerance allows for, or a scale difference
    between the displacement transducer and the setpoint of that size; how many σ it is off);
    or off by more than the tolerance but within three standard errors (too scattered to
    tell). Nothing without a setpoint channel or with fewer than 3 regions."""
    if not len(fv) or "setpoint_velocity_m_s" not in fv.columns:
        return []
    v = fv["velocity_m_s"].to_numpy(dtype=float)
    sp = fv["setpoint_velocity_m_s"].to_numpy(dtype=float)
    use = np.isfinite(v) & np.isfinite(sp) & (np.abs(sp) >= VELOCITY_SCALE_MIN_M_S)
    if use.sum() < 3:
        return []
    ratio = v[use] / sp[use]
    median = float(np.median(ratio))
    se = 1.2533 * 1.4826 * float(np.median(np.abs(ratio - median))) / math.sqrt(ratio.size)
    told = (
        f"the measured velocity against the setpoint's over {ratio.size} constant-velocity "
        f"regions: {median:.4f} ± {se:.2g} of it"
    )
    off = median - 1.0
    beyond_tol, beyond_se = abs(off) > VELOCITY_SCALE_TOL, abs(off) > 3 * se
    tol = f"the {VELOCITY_SCALE_TOL:.0%} tolerance"
    beyond = f"{abs(off) / se:.0f} σ beyond its ±" if se > 0 else "beyond its ± of 0"
    if not beyond_se and not beyond_tol:
        return [
            Finding(
                "info",
                "fv",
                f"{told}: the displacement and the setpoint agree, within its ± and {tol}",
            )
        ]
    if not beyond_tol:
        return [
            Finding(
                "info",
                "fv",
                f"{told}: the displacement and the setpoint agree within {tol} (what a "
                f"region's settling after its acceleration may add) but are {off:+.1%} apart, "
                f"{beyond}: a scale difference between the displacement transducer "
                "and the setpoint, or the servo's settling, of that size",
            )
        ]
    if not beyond_se:
        return [
            Finding(
                "info",
                "fv",
                f"{told} ({off:+.1%}): off by more than {tol} but within 3 of its ±: the "
                "regions scatter too much to tell whether the displacement and the setpoint "
                "agree",
            )
        ]
    return [
        Finding(
            "warning",
            "fv",
            f"{told} ({off:+.1%}): either the servo does not run at its setpoint, or the "
            "displacement transducer's sensitivity is off, and then every velocity, the F–V "
            "curve's speed axis and the headline's reference speeds are off by that ratio: "
            "check the displacement calibration",
        )
    ]


# --- both accumulators open: do both oil sides move? ------------------------------------------

#: with both SV10 open the two accumulators' oil sides are joined downstream of the valve block
#: and move together (up to the passages' loss); one whose pressure moves at most this fraction
#: of the other's rate (median over the regions) is not connected
ACC_CLOSED_RATIO = 0.2
#: regions whose larger oil-side rate is below this [Pa/s] are left out (a slow stroke whose gas
#: hardly moves says nothing of it)
ACC_RATE_MIN_PA_S = 20e3
#: the status of a point or spring bin of "both" when one accumulator reads closed
ACC_CLOSED_STATUS = "an accumulator reads closed"


def attach_temperature(fv: pd.DataFrame, conditions: pd.DataFrame | None) -> pd.DataFrame:
    """``fv`` with ``temperature_K``, the oil temperature over each point's region (the mean
    of the run's ``/rig/conditions`` readings from ``t_start_s`` to ``t_end_s``; the reading
    interpolated at its middle where the channel is slower than the region), when the run has
    a temperature channel: damping force falls as the oil warms, so points of runs or repeats
    at different temperatures are not the same condition. Unchanged without one."""
    from rigctl.analysis.conditioning import mean_between, temperature_channel

    ts, tk = temperature_channel(conditions)
    if ts is None or tk is None or not len(fv):
        return fv
    starts = fv["t_start_s"].to_numpy(dtype=float)
    ends = fv["t_end_s"].to_numpy(dtype=float)
    temps = [mean_between(ts, tk, a, b) for a, b in zip(starts, ends, strict=True)]
    return fv.assign(temperature_K=temps)


@dataclass(frozen=True)
class ClosedAccumulator:
    """An accumulator that reads closed while both valves are recorded open
    (``accumulator_check``). A ``findings.Fault``: every row of the selection "both" is not
    of both accumulators, whatever it measures (the F–V points' and blow-off points' downstream
    pressure and the spring force are the mean of a moving and a frozen oil side; friction is
    measured right, but of a strut on one accumulator, not on the selection its row names)."""

    accumulator: int
    ratio: float

    def reasons(self, table: str, frame: pd.DataFrame) -> dict[str, pd.Series]:
        """The rows of "both" in the F–V, blow-off, friction and spring tables."""
        if table not in ("fv", "blowoff", "friction", "spring") or not len(frame):
            return {}
        both = frame["accumulators"].astype(str) == "both"
        return {"status": pd.Series(ACC_CLOSED_STATUS, index=frame.index).where(both, "")}


def accumulator_check(fv: pd.DataFrame) -> tuple[ClosedAccumulator | None, list[Finding]]:
    """The regions with both valves open: the median ratio of each accumulator's oil-side
    pressure rate to the other's. At most ``ACC_CLOSED_RATIO`` (over 3 or more regions), that
    accumulator is not connected whatever its valve record says (a valve stuck closed, a coil
    wired to the other, a wrong record): a warning, and the fault (``ClosedAccumulator``) that
    takes the "ok" from every row of "both" (``ACC_CLOSED_STATUS``, ``findings.demote``)."""
    if not len(fv) or "p_acc2_oil_rate_Pa_s" not in fv.columns:
        return None, []
    both = (fv["valve1"].astype(bool) & fv["valve2"].astype(bool)).to_numpy()
    r1 = fv["p_acc1_oil_rate_Pa_s"].to_numpy(dtype=float)
    r2 = fv["p_acc2_oil_rate_Pa_s"].to_numpy(dtype=float)
    with np.errstate(invalid="ignore"):
        use = both & np.isfinite(r1) & np.isfinite(r2)
        use &= np.maximum(np.abs(r1), np.abs(r2)) >= ACC_RATE_MIN_PA_S
    if use.sum() < 3:
        return None, []
    for k, (mine, other) in enumerate(((r1, r2), (r2, r1)), start=1):
        ratio = float(np.median(np.abs(mine[use]) / np.abs(other[use])))
        if ratio <= ACC_CLOSED_RATIO:
            return ClosedAccumulator(k, ratio), [
                Finding(
                    "warning",
                    "fv",
                    f"accumulator {k} reads as closed while the valves are recorded open: over "
                    f"{int(use.sum())} constant-velocity regions with both valves open its "
                    f"oil-side pressure moves {ratio:.0%} as fast as accumulator {3 - k}'s "
                    "(joined, they move together): a valve stuck closed, a coil wired to the "
                    "other valve, or a wrong valve record. The results labelled 'both' are not "
                    "of both accumulators: their F–V and blow-off points (whose downstream "
                    "pressure is the mean of the two oil sides), spring bins and rates (the "
                    "same mean) and friction rows are not ok "
                    f"('{ACC_CLOSED_STATUS}')",
                )
            ]
    return None, []


#: a point's pressure drop counts for the direction check when it exceeds this many of its
#: standard errors ...
DIRECTION_SE = 5.0
#: ... and this force [N] (a transducer's zero offset of a few kPa makes a few N at rest)
DIRECTION_MIN_N = 10.0
#: the displacement reads reversed when at least this fraction of those points have a pressure
#: drop of the opposite sign to their velocity (oil leaves the strut for the accumulators when
#: it shortens: p_strut > p_acc in compression, whatever the valves) ...
DIRECTION_REVERSED_SHARE = 0.9
#: ... out of at least this many
DIRECTION_MIN_POINTS = 3
#: the status of every row when the displacement reads reversed
REVERSED_STATUS = "the displacement reads reversed (pressure drop against velocity)"


@dataclass(frozen=True)
class ReversedDisplacement:
    """F–V points whose pressure drop has the opposite sign of their velocity
    (``direction_check``). A ``findings.Fault``: every direction the analysis names is the
    other one, so every row of every table is not "ok"."""

    against: int
    points: int

    def reasons(self, table: str, frame: pd.DataFrame) -> dict[str, pd.Series]:
        """Every row; the friction summary's three statuses."""
        if not len(frame):
            return {}
        said = pd.Series(REVERSED_STATUS, index=frame.index)
        if table == "friction_summary":
            return {c: said for c in ("static_status", "dynamic_status", "status")}
        return {"status": said}


def direction_check(fv: pd.DataFrame) -> tuple[ReversedDisplacement | None, list[Finding]]:
    """The sign of the pressure drop against the velocity over the F–V points: a strut that
    shortens pushes oil through the valve block into the accumulators, so p_strut − p_acc is
    positive in compression and negative in rebound (eq. 3.2). Where at least
    ``DIRECTION_REVERSED_SHARE`` of the points whose drop is well determined
    (``DIRECTION_SE`` standard errors and ``DIRECTION_MIN_N``) have it of the opposite sign,
    the displacement counts the other way round from the run's records (or the strut and
    accumulator pressure channels are swapped): a warning, and the fault that takes the "ok"
    from every table (``ReversedDisplacement``)."""
    if not len(fv) or "force_pressure_N" not in fv.columns:
        return None, []
    force = fv["force_pressure_N"].to_numpy(dtype=float)
    se = fv["force_pressure_se_N"].to_numpy(dtype=float)
    v = fv["velocity_m_s"].to_numpy(dtype=float)
    with np.errstate(invalid="ignore"):
        use = np.isfinite(force) & np.isfinite(se) & np.isfinite(v) & (v != 0)
        use &= np.abs(force) > np.maximum(DIRECTION_SE * se, DIRECTION_MIN_N)
    n = int(use.sum())
    against = int(np.sum(np.sign(force[use]) != np.sign(v[use])))
    if n < DIRECTION_MIN_POINTS or against < DIRECTION_REVERSED_SHARE * n:
        return None, []
    return ReversedDisplacement(against, n), [
        Finding(
            "warning",
            "fv",
            f"{against} of {n} F–V points have a pressure drop across the valve block of the "
            "opposite sign to their velocity: a strut that shortens pushes oil into the "
            "accumulators (p_strut above p_acc in compression), so the displacement counts the "
            "other way round from rigctl's positive in compression (a logger counting extension "
            "positive, and the run's conventions record does not say so), or the strut and "
            "accumulator pressure channels are swapped. Every direction named is then the other "
            "one: no result is ok. Import the run with a map that negates the displacement "
            '(rigctl import --map, scale = -1), or record its convention ("displacement": '
            '"positive in extension")',
        )
    ]


#: a periodic line this close to 50 or 60 Hz [Hz] is named as the mains frequency
MAINS_TOLERANCE_HZ = 0.5
#: the pressure channels looked at for a periodic line, with their names in the finding
LINE_CHANNELS = ("p_strut", "p_acc1_oil", "p_acc2_oil")


def pressure_lines(
    samples: pd.DataFrame, block: np.ndarray, rate_hz: float, piston_area_m2: float
) -> list[Finding]:
    """A periodic line in a pressure channel (``_ripple.find_ripple``: the median spectrum of
    the run's contiguous pieces, a bin standing ``RIPPLE_LINE_RATIO`` above its neighbours),
    named with its frequency and amplitude, and as mains hum at 50 or 60 Hz: it is in every
    force from the pressures, averaged over each region, so the F–V points' ± grow with it
    (their residuals are correlated: fewer effective samples), and it is said rather than left
    for the reader to find in the points lost."""
    from rigctl.analysis._ripple import find_ripple

    out: list[Finding] = []
    for name in LINE_CHANNELS:
        if name not in samples.columns:
            continue
        y = samples[name].to_numpy(dtype=float)
        if not np.isfinite(y).any():
            continue
        line = find_ripple(y, block, rate_hz)
        if line is None:
            continue
        f, amp = line.frequency_hz, line.velocity_amplitude_m_s  # here in Pa
        mains = next((m for m in (50.0, 60.0) if abs(f - m) <= MAINS_TOLERANCE_HZ), None)
        out.append(
            Finding(
                "warning",
                "channel",
                f"{name} carries a periodic line at {f:.2f} Hz, {amp * 1e-3:.3g} kPa amplitude "
                f"({amp * piston_area_m2:.3g} N at the piston; the median spectrum of "
                f"{line.pieces} pieces of the run, {line.ratio:.0f}× its neighbours)"
                + (
                    f": the {mains:g} Hz mains, hum on the transducer's supply or signal"
                    if mains
                    else ""
                )
                + ". It is in every force from the pressures, averaged over each region: the "
                "F–V points' ± hold it (their residuals are correlated, fewer effective samples), "
                "and a region a few of its periods long keeps more of it",
            )
        )
    return out

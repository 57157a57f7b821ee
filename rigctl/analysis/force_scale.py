"""The load cell against the strut pressure times the piston area: do the two force scales agree?

Every force of the analysis rests on a constant and a calibration: an F–V point is
(p_strut − p_acc)·A_piston (eq. 3.2), friction is load cell − p_strut·A_piston (thesis 4.2), the
spring force p_acc·A_piston. A piston area copied from another strut's rig file, or the pressure
transducers' sensitivities entered a few per cent off, move every one of them by the same ratio,
and nothing in a single force says so: the points stay repeatable, their standard errors small.

The bench measures the strut force twice, though. Over a constant-velocity region the load cell
reads the hydraulic force plus a friction that is constant at constant velocity (eq. 4.20):
``F = A·p_strut + F_f(v)``. Within the region p_strut still moves, by the gas spring (the
accumulator is compressed as the piston travels) and by the valves, while ``F_f`` does not. The
slope of the load cell against p_strut·A_piston over the region's samples is therefore 1 when
the area and both sensors are right, whatever the friction is; ``A_true/A`` when the area is
wrong; ``g_load/g_p`` when a sensor's gain is. This module measures that slope in every region
and combines them.

Per region (``region_slopes``): the least-squares slope of the load cell on p_strut·A; samples
further than ``fv.OUTLIER_SIGMAS`` robust σ from the line are left out (spikes); its standard
error with the AR(1) effective sample size of the residuals, as ``fv.robust_mean``'s. A region
counts when its slope is determined to ``MAX_REGION_SE`` and its pressure moves well beyond its
noise (``MIN_SPAN_TO_NOISE``: noise in the regressor biases a least-squares slope towards 0 by
the ratio of the variances).

Over the run (``force_scale_check``): the inverse-variance weighted mean of the regions' slopes;
its standard error from the weights, scaled up by √(χ²/dof) when the regions scatter more than
their own errors say (a friction that is not constant over a region, a filter lag that varies
with the pressure rate). Two bars, each only for a slope off 1 by more than three standard
errors:

* off by more than ``FORCE_SCALE_TOL``, the forces from the pressures are not on the load cell's
  scale: a warning says by how much and what could cause it, and the F–V points from the
  pressure drop, the blow-off points, the spring forces and the friction that were "ok" are not;
* friction, the small difference of the two large forces, is moved by the slope's difference
  times its region's hydraulic force: a friction value moved by more than ``FRICTION_SCALE_N``
  is not "ok" (a load cell 0.5 % off makes 25 N of a 5 kN region's friction), with a warning.

Within both, an info says the two scales agree, and to what.

Assumed (and said in the message): the seal friction does not grow with the pressure within a
region. The thesis' friction (4.2, fig. 4.11) is a function of velocity; a seal whose friction
does rise with pressure reads here as a load cell that reads high.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from rigctl.analysis.findings import Finding, iter_rows
from rigctl.analysis.findings import demote as demote_faults
from rigctl.analysis.fv import MAX_REL_SE, OUTLIER_SIGMAS, _median

#: the status of what rests on a load cell whose sign is the reverse of rigctl's
REVERSED_STATUS = "the load cell's sign is reversed (force scale)"
#: the forces from the pressures (F–V points, spring forces) are not "ok" when the two scales
#: differ by more than this fraction (and three standard errors): a scale error as large as the
#: largest relative standard error an "ok" F–V point may have (``fv.MAX_REL_SE``)
FORCE_SCALE_TOL = MAX_REL_SE
#: friction is the small difference of the two large forces: a friction value is not "ok" when
#: the scale difference times its region's hydraulic force exceeds this [N] (the largest
#: standard error of an "ok" friction, ``characteristics.MAX_FRICTION_SE_N``: 0.1 % of 5 kN)
FRICTION_SCALE_N = 5.0
#: fewest samples of a region whose slope is measured
MIN_REGION_SAMPLES = 50
#: a region's slope counts when its standard error is at most this (a region whose pressure
#: hardly moves says little of the slope)
MAX_REGION_SE = 0.05
#: ... and the standard deviation of p_strut·A over it is at least this many times its noise
#: (what a parabola in time leaves: an upper bound): noise in the regressor biases the slope
#: towards 0 by noise variance over total variance, then below 1 %
MIN_SPAN_TO_NOISE = 10.0
#: a region's slope is measured on at most this many of its samples, evenly spread (its
#: standard error from them, the residuals' autocorrelation at their spacing)
REGION_SUBSAMPLE = 1000
#: fewest regions behind a verdict
MIN_SLOPE_REGIONS = 3
#: the status of what the check takes the "ok" from
STATUS = "force scales disagree (load cell vs p_strut·A)"


@dataclass(frozen=True)
class RegionSlope:
    """The load cell's slope on p_strut·A over one region (module docstring)."""

    region: int
    slope: float  # NaN when the region does not determine it
    se: float
    n_used: int
    hydraulic_N: float  # the mean of p_strut·A over the region


def region_slopes(
    samples: pd.DataFrame, regions: pd.DataFrame, piston_area_m2: float, first_region: int = 0
) -> list[RegionSlope]:
    """The slope of every region of ``regions`` (``start``/``stop`` rows of ``samples``), NaN
    where the region does not determine it (module docstring), and its mean hydraulic force;
    ``first_region``: the number of the first region (a block's regions continue the run's
    count)."""
    if not len(regions) or "force" not in samples.columns or "p_strut" not in samples.columns:
        return []
    force = samples["force"].to_numpy(dtype=float)
    hydraulic = samples["p_strut"].to_numpy(dtype=float) * piston_area_m2
    out = []
    for i, r in enumerate(iter_rows(regions)):
        a, b = int(r.start), int(r.stop)
        est = _slope(hydraulic[a:b], force[a:b]) or (math.nan, math.nan, 0)
        part = hydraulic[a:b]
        mean = float(np.mean(part[np.isfinite(part)])) if np.isfinite(part).any() else math.nan
        out.append(RegionSlope(first_region + i, *est, mean))
    return out


def _slope(x: np.ndarray, y: np.ndarray) -> tuple[float, float, int] | None:
    """(slope, standard error, samples it rests on: the region's finite samples less the
    outliers' share) of y on x, or None when x does not determine it."""
    finite = np.isfinite(x) & np.isfinite(y)
    x, y = x[finite], y[finite]
    if x.size < MIN_REGION_SAMPLES:
        return None
    used = x.size
    # at most REGION_SUBSAMPLE evenly spread samples: the slope is determined far beyond the
    # check's need by them, and an hour's thousands of regions stay a fraction of a second
    step = max(1, x.size // REGION_SUBSAMPLE)
    x, y = x[::step], y[::step]
    # the noise of x, at most what a parabola in time leaves of it (the gas spring's ramp and
    # bend are the parabola; what the valves add beyond it counts as noise: an upper bound)
    # (the least-squares parabola in an orthogonal basis of the even grid: 1, k, k² less its
    # mean; no general solver for each of an hour's regions)
    k = np.linspace(-1.0, 1.0, x.size)
    k2 = k * k
    k2 -= k2.mean()
    xc = x - x.mean()
    left = xc - (float(k @ xc) / float(k @ k)) * k
    left -= (float(k2 @ left) / float(k2 @ k2)) * k2
    noise = math.sqrt(float(left @ left) / x.size)
    sxx = float(xc @ xc)
    if not sxx > 0 or math.sqrt(sxx / x.size) < MIN_SPAN_TO_NOISE * noise:
        return None
    keep = np.ones(x.size, dtype=bool)
    for _ in range(2):  # fit, leave out the spikes, fit again
        xk, yk = x[keep], y[keep]
        xc, yc = xk - xk.mean(), yk - yk.mean()
        sxx = float(xc @ xc)
        if not sxx > 0 or xk.size < MIN_REGION_SAMPLES:
            return None
        slope = float(xc @ yc) / sxx
        resid = y - yk.mean() - slope * (x - xk.mean())
        centre = _median(resid)
        sigma = 1.4826 * _median(np.abs(resid - centre))
        if not sigma > 0:
            break
        keep = np.abs(resid - centre) <= OUTLIER_SIGMAS * sigma
        if keep.all():
            break
    e = yc - slope * xc
    denom = float(e @ e)
    m = e.size
    rho = float(e[1:] @ e[:-1]) / denom if denom > 0 else 0.0
    rho = min(max(rho, 0.0), 0.99)
    inflation = (1.0 + rho) / (1.0 - rho)
    se = math.sqrt(denom / max(m - 2, 1) / sxx * inflation)
    if not se <= MAX_REGION_SE:
        return None
    return slope, se, round(used * m / x.size)


@dataclass(frozen=True)
class ForceScale:
    """The run's load-cell-to-p_strut·A slope (module docstring), and each region's hydraulic
    force (by region number) for the error it makes of that region's friction."""

    slope: float
    se: float
    n_regions: int
    n_samples: int
    hydraulic_N: dict[int, float]

    @property
    def significant(self) -> bool:
        return abs(self.slope - 1.0) > 3.0 * self.se

    @property
    def forces_off(self) -> bool:
        """The forces from the pressures are off their "ok" bar (``FORCE_SCALE_TOL``)."""
        return self.significant and abs(self.slope - 1.0) > FORCE_SCALE_TOL

    @property
    def reversed(self) -> bool:
        """The load cell falls as p_strut·A rises: its sign is the reverse of rigctl's (a
        logger counting tension positive whose record does not say so), not a scale error."""
        return self.slope < 0.0 and abs(self.slope) > 3.0 * self.se

    def friction_error_N(self, hydraulic_N: float) -> float:
        """What the scale difference makes of a friction at this hydraulic force [N]; 0 when
        the difference is not significant."""
        return abs(self.slope - 1.0) * abs(hydraulic_N) if self.significant else 0.0

    def reasons(self, table: str, frame: pd.DataFrame) -> dict[str, pd.Series]:
        """The rows of ``frame`` that rest on the force scale, with their reason, when it is off
        (``findings.Fault``): "fv" (its points from the pressure drop), "blowoff" and "spring"
        (every row), when the forces are off their bar (``forces_off``); "friction" (a row
        whose friction the scale difference moves by more than ``FRICTION_SCALE_N``, at its
        region's hydraulic force) and "friction_summary" (its ``static_status``,
        ``dynamic_status`` and ``status``, at the median hydraulic force of the regions)."""
        if not self.significant or not len(frame):
            return {}
        if self.reversed:
            # the pressures are right; what rests on the load cell is of the wrong sign
            flipped = pd.Series(REVERSED_STATUS, index=frame.index)
            if table == "fv":
                return {"status": flipped.where(frame["force_source"] == "loadcell", "")}
            if table == "friction":
                return {"status": flipped}
            if table == "friction_summary":
                return {c: flipped for c in ("static_status", "dynamic_status", "status")}
            return {}
        off = self.slope - 1.0
        if table in ("fv", "blowoff", "spring"):
            if not self.forces_off:
                return {}
            every = pd.Series(STATUS, index=frame.index)
            if table != "fv":
                return {"status": every}
            return {"status": every.where(frame["force_source"] == "pressure", "")}
        if table == "friction":
            error = np.array(
                [
                    self.friction_error_N(self.hydraulic_N.get(int(k), math.nan))
                    for k in frame["region"]
                ]
            )
            said = [f"{STATUS}: {off:+.2%} of p_strut·A, {e:.0f} N here" for e in error]
            moved = ~(error <= FRICTION_SCALE_N)
            return {"status": pd.Series(said, index=frame.index).where(moved, "")}
        if table != "friction_summary":
            return {}
        typical = self.friction_error_N(_typical(self))
        if not typical > FRICTION_SCALE_N:
            return {}
        summary = pd.Series(f"{STATUS}: {off:+.2%} of p_strut·A, ~{typical:.0f} N", frame.index)
        return {column: summary for column in ("static_status", "dynamic_status", "status")}


def force_scale(slopes: Sequence[RegionSlope]) -> ForceScale | None:
    """The weighted mean of the regions' slopes, None with fewer than ``MIN_SLOPE_REGIONS``."""
    known = [r for r in slopes if math.isfinite(r.slope)]
    if len(known) < MIN_SLOPE_REGIONS:
        return None
    s = np.array([r.slope for r in known])
    w = 1.0 / np.array([r.se for r in known]) ** 2
    mean = float(np.sum(w * s) / np.sum(w))
    chi2 = float(np.sum(w * (s - mean) ** 2)) / (s.size - 1)
    se = math.sqrt(1.0 / float(np.sum(w)) * max(chi2, 1.0))
    hydraulic = {r.region: r.hydraulic_N for r in slopes}
    return ForceScale(mean, se, s.size, sum(r.n_used for r in known), hydraulic)


def force_scale_check(
    slopes: Sequence[RegionSlope], piston_area_m2: float, area_source: str
) -> tuple[ForceScale | None, list[Finding]]:
    """The run's force scale (None when fewer than ``MIN_SLOPE_REGIONS`` regions determine it)
    and what the reader must know: that the two scales agree, or by how much they do not and
    what that does to the results (module docstring). ``area_source``: where the piston area
    came from, for the message; ``demote`` then takes the "ok" from what rests on the scale."""
    scale = force_scale(slopes)
    if scale is None:
        known = sum(math.isfinite(r.slope) for r in slopes)
        return None, [
            Finding(
                "info",
                "force scale",
                f"the load cell against p_strut·A_piston is not checked: {known} of "
                f"{len(slopes)} constant-velocity regions determine its slope (the pressure "
                f"moves too little over the others), fewer than {MIN_SLOPE_REGIONS}",
            )
        ] if slopes else []
    told = (
        f"the load cell against p_strut·A_piston over {scale.n_regions} constant-velocity "
        f"regions ({scale.n_samples} samples): slope {scale.slope:.4f} ± {scale.se:.2g}"
    )
    area = f"{piston_area_m2 * 1e6:.1f} mm², {area_source}"
    if scale.reversed:
        return scale, [
            Finding(
                "warning",
                "force scale",
                f"{told}: the load cell falls as the strut pressure times the piston area "
                f"({area}) rises, so it counts the force the other way round from rigctl "
                "(positive when the strut pushes back in compression): a logger counting "
                "tension positive, and the run's conventions record does not say so. The F–V "
                "points from the pressure drop stand; the friction, the breakaways and the "
                "load-cell forces are of the wrong sign and not ok. Import the run with a map "
                "that negates the force (rigctl import --map, scale = -1), or record its "
                'convention ("force": "positive in tension")',
            )
        ]
    typical = _typical(scale)
    friction_off = scale.friction_error_N(typical) > FRICTION_SCALE_N
    if not scale.forces_off and not friction_off:
        return scale, [
            Finding(
                "info",
                "force scale",
                f"{told}: the piston area ({area}) and the sensors give one force scale",
            )
        ]
    if not scale.forces_off:
        return scale, [
            Finding(
                "warning",
                "force scale",
                f"{told}: the load cell reads {scale.slope - 1:+.2%} against the strut "
                f"pressure times the piston area ({area}). The forces from the pressures are "
                f"within their bar ({FORCE_SCALE_TOL:.0%}), but friction, the small difference "
                f"of the two, is off by ~{scale.friction_error_N(typical):.0f} N at the typical "
                f"{typical:.0f} N of hydraulic force: friction values off by more than "
                f"{FRICTION_SCALE_N:g} N are not ok. Check the load cell's and the pressure "
                "transducers' sensitivities",
            )
        ]
    area_true = scale.slope * piston_area_m2
    return scale, [
        Finding(
            "warning",
            "force scale",
            f"{told}, not 1: the load cell reads {scale.slope - 1:+.1%} against the strut "
            f"pressure times the piston area ({area}). Either the area is wrong (the load "
            f"cell's says {area_true * 1e6:.1f} mm², a diameter of "
            f"{math.sqrt(4 * area_true / math.pi) * 1e3:.2f} mm) or a sensitivity of the "
            "pressure transducers or the load cell is (or the seal friction grows with the "
            "pressure). Which one the run cannot tell, and every force from the pressures may "
            "be off by that ratio: the F–V points of the pressure drop, the blow-off points, "
            "the friction and the spring forces are not ok. Check the piston diameter and the "
            "sensors' calibration",
        )
    ]


def _typical(scale: ForceScale) -> float:
    """The median |p_strut·A| of the regions [N]: the hydraulic force of a typical friction."""
    values = np.abs(np.array(list(scale.hydraulic_N.values()), dtype=float))
    return float(np.median(values[np.isfinite(values)])) if np.isfinite(values).any() else 0.0


def demote(scale: ForceScale | None, table: str, frame: pd.DataFrame) -> pd.DataFrame:
    """``frame`` with its "ok" rows that rest on the force scale marked when the scale is off
    (``ForceScale.reasons``, through ``findings.demote``)."""
    return demote_faults([scale], table, frame)

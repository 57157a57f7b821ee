"""Characteristics derived from the force–velocity points and the samples: blow-off points and
flutter (thesis 4.1.5.2, fig. 4.8, 4.9), friction (4.2, fig. 4.11), spring curves (4.4,
fig. 4.17a, 4.18) and force–displacement loops with their dissipated energy (fig. 4.17b-d).

Pure numpy/pandas; every function takes tables produced by ``rigctl.analysis.fv`` and
returns a table plus the ``Finding``s the reader must see.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import pandas as pd
from scipy.ndimage import median_filter
from scipy.optimize import brentq, minimize_scalar

from rigctl.analysis.findings import Finding, iter_rows
from rigctl.analysis.friction_drift import friction_repeats
from rigctl.analysis.fv import (
    MAX_ABS_SE_N,
    MAX_REL_SE,
    MIN_EFFECTIVE_SAMPLES,
    OUTLIER_SIGMAS,
    ChannelView,
    _line_fit,
    accumulator_label,
    below_limit_words,
    downstream_pressure,
    robust_mean,
    robust_means,
)
from rigctl.errors import AnalysisError

# --- blow-off ----------------------------------------------------------------------------------

#: fewest distinct velocities on each side of the knee (two fix a branch, the third checks its
#: shape: with two, the knee is where two guessed curves cross)
MIN_POINTS_PER_BRANCH = 3
#: velocities within this fraction of each other are one test velocity (repeats)
DISTINCT_VELOCITY_REL = 0.02
#: a knee is "ok" only when its 95 % interval is within this fraction of the knee force, and
#: the interval of its velocity within this fraction of the knee velocity (a blow-off point is
#: a force and a velocity: a force well determined where the curve is flat says little of
#: where the valve opens)
KNEE_CI_FRACTION = 0.05
#: the two-regime fit must beat one smooth curve (a cubic through the origin) at this level ...
KNEE_SIGNIFICANCE = 0.01
#: ... the slope above the knee be at most this fraction of the slope below (a valve that opens
#: takes a large part of the slope away) ...
KNEE_SLOPE_RATIO = 0.7
#: ... and one smooth curve miss the points by at least this relative RMS (steady F–V points
#: are repeatable to ~0.1 %; a real blow-off bends the curve by tens of per cent)
KNEE_MIN_BEND = 0.01
#: a blow-off point is a knee: the slope falls within one gap between test speeds. The secant
#: slope of the F–V points across the gap after the knee's must be at most this fraction of the
#: one across the gap before it. A preloaded valve drops the slope there to 0.01-0.34 of it (the
#: truth bench 0.16-0.21, the thesis model 0.02-0.28, a sharp knee between speeds 0.2 and 0.3
#: m/s 0.34); a valve that opens progressively over a wide pressure range (an independent
#: bench: 5 % to 95 % open over 1.9-4.5 kN) spreads the fall over several gaps, 0.72 in the
#: knee's. Half: the slope halves within one gap or the curve bends gradually
KNEE_GAP_DROP = 0.5
#: a damper's steady force rises with speed; one that falls between two test speeds by more
#: than FALL_SIGMAS combined standard errors of their mean forces ... (4: the fall is looked
#: for in every gap of a sweep, ~20 of them, so 3 would be reached by chance in one sweep
#: in 30)
FALL_SIGMAS = 4.0
#: ... and by more than this fraction of the higher force (the same 1 % that a bend must make
#: to count, ``KNEE_MIN_BEND``: F–V points repeat to ~0.1 %, and a force that drifts with the
#: oil's temperature from stroke to stroke moves neighbouring speeds by less; a valve that
#: reseats below its opening pressure drops the force by the difference, tens of per cent) is
#: not one curve with a knee (``fit_blowoff``). A fall from the slowest test speed is not
#: counted: below it the curve is not measured, and a load-cell force's friction can still
#: be decaying there (Stribeck), which says nothing of a valve
FALL_REL = KNEE_MIN_BEND
#: fewest distinct velocities, up to the highest force before a fall, that show the closed
#: branch as one smooth curve (a cubic through the origin, three parameters, and one check)
FALL_BOUND_MIN_SPEEDS = 4
#: a gradual bend is described by the range vb ± GRADUAL_HALF_WIDTHS·γ of the Bacon–Watts fit
#: (``_bent_hyperbola``): its slope there is 5 % and 95 % of the way from the one below to the
#: one above ((1 ∓ 2/√5)/2)
GRADUAL_HALF_WIDTHS = 2.0
#: transition half-widths γ tried, as fractions of the fastest test speed (0 = the sharp knee)
_WIDTH_GRID = np.concatenate(([0.0], np.geomspace(1e-3, 1.0, 60)))
#: points within this fraction of the blow-off force count as "near" it for the flutter indicator
FLUTTER_BAND = 0.15
#: break-point candidates per fit (then refined by a bounded scalar search)
_KNEE_GRID = 200
#: relative standard deviation of a knee force from the F–V force accuracy, stated as 2 %
#: (``tests/analysis/test_accuracy.py`` holds the F–V points to it) and taken as uniform: 2 %/√3.
#: The same number as identify's ``FV_FORCE_SYSTEMATIC``; the points' own standard errors
#: (0.1 N on 3 kN) say nothing of it
KNEE_FORCE_SYSTEMATIC = 0.02 / math.sqrt(3.0)
#: 95 % coverage factor of the systematic and shape terms (normal, as identify's intervals)
KNEE_COVERAGE = 1.96


@dataclass(frozen=True)
class KneeFit:
    """The two-regime fit of one branch of the characteristic (see :func:`fit_blowoff`)."""

    force_N: float  # magnitude of the knee force, NaN when not resolved
    velocity_m_s: float  # magnitude of the velocity at the knee
    force_ci_N: tuple[float, float]  # 95 % interval of the knee force (fit, shape, F–V accuracy)
    velocity_ci_m_s: tuple[float, float]
    force_fit_ci_N: tuple[float, float]  # the fit's profile-likelihood interval alone (scatter)
    velocity_fit_ci_m_s: tuple[float, float]
    n_points: int
    n_below: int  # distinct velocities below / above the knee
    n_above: int
    sse: float
    sse_single: float  # of the one-regime curve
    p_value: float  # of the F-test two regimes vs one
    status: str  # "ok" or why not
    #: secant slope across the gap after the knee's over the one before (``KNEE_GAP_DROP``)
    gap_slope_ratio: float = math.nan
    bend: GradualBend | None = None  # where a curve without a knee bends (status "gradual")
    #: where the force falls with speed (status "not single-valued"): the highest force before
    #: the fall, a lower bound of the opening force when the data determine it (``_fall``)
    fall: ForceFall | None = None

    @property
    def ok(self) -> bool:
        return self.status == "ok"


def _knee_design(v: np.ndarray, vb: float, upper_quadratic: bool) -> np.ndarray:
    lo = np.minimum(v, vb)
    hi = np.maximum(v - vb, 0.0)
    cols = [lo, lo * lo, hi]
    if upper_quadratic:
        cols.append(hi * hi)
    return np.column_stack(cols)


def _knee_sse(v: np.ndarray, f: np.ndarray, vb: float, upper_quadratic: bool) -> float:
    x = _knee_design(v, vb, upper_quadratic)
    coef, *_ = np.linalg.lstsq(x, f, rcond=None)
    r = f - x @ coef
    return float(r @ r)


def _knee_sse_grid(v: np.ndarray, f: np.ndarray, grid: np.ndarray, uq: bool) -> np.ndarray:
    """``_knee_sse`` at every break point of ``grid`` in one batched solve of the normal
    equations (a few parameters, well-conditioned after scaling by the column norms)."""
    lo = np.minimum(v[None, :], grid[:, None])
    hi = np.maximum(v[None, :] - grid[:, None], 0.0)
    cols = [lo, lo * lo, hi] + ([hi * hi] if uq else [])
    x = np.stack(cols, axis=2)  # (G, n, p)
    norm = np.sqrt(np.sum(x * x, axis=1, keepdims=True))
    norm = np.where(norm > 0, norm, 1.0)
    xs = x / norm
    xtx = np.einsum("gnp,gnq->gpq", xs, xs)
    xty = np.einsum("gnp,n->gp", xs, f)
    p = xtx.shape[-1]
    xtx = xtx + 1e-12 * np.eye(p)[None, :, :]
    coef = np.linalg.solve(xtx, xty[..., None])[..., 0]
    r = f[None, :] - np.einsum("gnp,gp->gn", xs, coef)
    return np.einsum("gn,gn->g", r, r)


def _knee_force(v: np.ndarray, f: np.ndarray, vb: float, upper_quadratic: bool) -> float:
    coef, *_ = np.linalg.lstsq(_knee_design(v, vb, upper_quadratic), f, rcond=None)
    return float(coef[0] * vb + coef[1] * vb * vb)


def _distinct(v: np.ndarray) -> np.ndarray:
    """Representative values of ``v`` (sorted) with repeats within DISTINCT_VELOCITY_REL merged."""
    out: list[float] = []
    for x in np.sort(v):
        if not out or x > out[-1] * (1.0 + DISTINCT_VELOCITY_REL):
            out.append(float(x))
    return np.asarray(out)


@dataclass(frozen=True)
class _Knee:
    vb: float
    fb: float
    sse: float
    upper_quadratic: bool
    grid: np.ndarray
    sses: np.ndarray
    slope_ratio: float  # slope above / slope below the knee
    slope_below: float  # dF/dv of the closed regime at the knee [N·s/m]


def _fit_knee(v: np.ndarray, f: np.ndarray, grid_n: int = _KNEE_GRID) -> _Knee | None:
    """The least-squares two-regime fit (see ``fit_blowoff``); None with too few velocities."""
    distinct = _distinct(v)
    n = v.size
    if distinct.size < 4 or n - 4 < 1:
        return None
    lo = float(distinct[1])

    def profile(uq: bool) -> tuple[float, float, np.ndarray, np.ndarray]:
        # a parabola above the knee needs three velocities there
        hi = float(distinct[-3 if uq else -2])
        grid = np.linspace(lo, hi, grid_n)
        sses = _knee_sse_grid(v, f, grid, uq)
        k = int(np.argmin(sses))
        a, b = grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]
        res = minimize_scalar(lambda g: _knee_sse(v, f, g, uq), bounds=(a, b), method="bounded")
        vb = float(res.x) if res.success and res.fun <= sses[k] else float(grid[k])
        return vb, min(_knee_sse(v, f, vb, uq), float(sses[k])), grid, sses

    def bic(sse: float, p: int) -> float:
        return n * math.log(max(sse, 1e-300) / n) + p * math.log(n)

    uq = False
    vb, sse, grid, sses = profile(False)
    if distinct.size >= 5 and n - 5 >= 1 and float(distinct[-3]) > lo:
        q = profile(True)
        if bic(q[1], 5) < bic(sse, 4):
            uq = True
            vb, sse, grid, sses = q
    coef, *_ = np.linalg.lstsq(_knee_design(v, vb, uq), f, rcond=None)
    fb = float(coef[0] * vb + coef[1] * vb * vb)
    below_slope = float(coef[0] + 2 * coef[1] * vb)
    ratio = float(coef[2]) / below_slope if below_slope > 0 else math.inf
    return _Knee(vb, fb, sse, uq, grid, sses, ratio, below_slope)


def _knee_shape_error(v: np.ndarray, f: np.ndarray, knee: _Knee) -> tuple[float, float]:
    """How far the knee (force [N], velocity [m/s]) moves when the distinct velocity next to it
    on either side is left out (the larger move of the two refits). The knee is where two fitted
    curves cross between two test speeds: what the points nearest the knee contribute is how
    much of it rests on the branches' assumed shapes across the gap. A side is left one short
    only when it keeps more than ``MIN_POINTS_PER_BRANCH`` velocities: with three left, a
    parabola through them extrapolates freely and the move would measure the refit's freedom
    (500 N on 1 %-noisy points whose knee the full fit puts 0.2 % from the truth), not the
    shape."""
    distinct = _distinct(v)
    df = dv = 0.0
    for side in (distinct[distinct < knee.vb], distinct[distinct > knee.vb]):
        if side.size <= MIN_POINTS_PER_BRANCH + 1:
            continue
        nearest = float(side[-1] if side[0] < knee.vb else side[0])
        keep = np.abs(v - nearest) > DISTINCT_VELOCITY_REL * nearest
        refit = _fit_knee(v[keep], f[keep])
        if refit is None or not (math.isfinite(refit.fb) and math.isfinite(refit.vb)):
            continue
        df = max(df, abs(refit.fb - knee.fb))
        dv = max(dv, abs(refit.vb - knee.vb))
    return df, dv


@dataclass(frozen=True)
class ForceFall:
    """The first fall of the force with speed in one direction's F–V points (``_fall``):
    magnitudes, the mean force of the points at each of the two test speeds with its standard
    error (scatter only) and their counts; ``bound_*`` the lower bound of the valve's opening
    force, NaN where the data do not determine it (``bound_why`` says why)."""

    velocity_m_s: tuple[float, float]  # the test speeds before and after the fall
    force_N: tuple[float, float]
    force_se_N: tuple[float, float]
    n_points: tuple[int, int]
    bound_N: float  # the highest force the closed valve carried, NaN if not determined
    bound_se_N: float  # its standard uncertainty: scatter and the F–V force accuracy
    bound_velocity_m_s: float
    bound_n_points: int
    bound_why: str  # how the bound is known, or why there is none
    #: the points up to the highest force already bend: the fall is above a knee (``_fall``)
    above_bend: bool = False


def _speed_means(
    v: np.ndarray, f: np.ndarray, se: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per distinct test speed (``_distinct``): the speed, the mean force of its points, the
    standard error of that mean (sqrt(Σ se²)/k of the points' own standard errors; NaN without
    them) and the count k."""
    d = _distinct(v)
    fm, sm, nm = [], [], []
    for x in d:
        at = np.abs(v - x) <= DISTINCT_VELOCITY_REL * x
        fm.append(float(np.mean(f[at])))
        sm.append(float(np.sqrt(np.sum(se[at] ** 2)) / at.sum()) if se is not None else math.nan)
        nm.append(int(at.sum()))
    return d, np.asarray(fm), np.asarray(sm), np.asarray(nm)


def _fall(v: np.ndarray, f: np.ndarray, se: np.ndarray | None) -> ForceFall | None:
    """The first fall of the force between two neighbouring test speeds beyond their errors
    (``FALL_SIGMAS`` combined standard errors and ``FALL_REL`` of the higher force), from the
    second-slowest test speed on; None where the force never falls.

    A steady damper force is a single-valued, rising function of the flow, so a fall means the
    points lie on two branches: a blow-off valve that opens at a higher pressure than it
    reseats (hysteresis: the strokes that opened it run on the open branch, those that did not
    on the closed one), or strokes that reached the knee from either side. A knee fitted
    through both branches lands where the open branch extrapolates to, the reseat point, below
    forces the closed valve was measured at. What the data do determine: the valve carried the
    highest force before the fall closed, so the opening force is at least that, provided the
    points up to it lie on one smooth curve through the origin (a cubic misses them by less
    than ``KNEE_MIN_BEND`` relative RMS: the closed branch, no opening below it), from
    ``FALL_BOUND_MIN_SPEEDS`` distinct speeds. The bound's standard uncertainty adds the F–V
    force accuracy (``KNEE_FORCE_SYSTEMATIC``) to the mean's scatter in quadrature."""
    d, fm, sm, nm = _speed_means(v, f, se)
    for i in range(1, d.size - 1):
        fall = fm[i] - fm[i + 1]
        sigma = math.hypot(sm[i], sm[i + 1]) if se is not None else 0.0
        if not (fall > FALL_SIGMAS * sigma and fall > FALL_REL * fm[i]):
            continue
        top = int(np.argmax(fm[: i + 1]))
        below = v <= d[top] * (1.0 + DISTINCT_VELOCITY_REL)
        bound = bound_se = math.nan
        above_bend = False
        if top + 1 < FALL_BOUND_MIN_SPEEDS:
            why = (
                f"the opening force is not bounded: {top + 1} test speeds up to the highest "
                f"force, {FALL_BOUND_MIN_SPEEDS} needed to show the closed branch"
            )
        else:
            vb, fb = v[below], f[below]
            x1 = np.column_stack((vb, vb * vb, vb**3))
            c1, *_ = np.linalg.lstsq(x1, fb, rcond=None)
            rms = math.sqrt(float(np.mean((fb - x1 @ c1) ** 2))) / float(np.mean(fb))
            if rms < KNEE_MIN_BEND:
                bound = float(fm[top])
                bound_se = math.hypot(float(sm[top]), KNEE_FORCE_SYSTEMATIC * bound)
                why = (
                    f"the opening force is at least {bound:.5g} ± {bound_se:.2g} N, the "
                    f"highest force the closed valve carried ({int(nm[top])} point(s) at "
                    f"{d[top]:.4g} m/s; the {top + 1} test speeds up to it lie on one smooth "
                    "curve)"
                )
            else:
                above_bend = True
                why = (
                    "the points up to the highest force already bend (a smooth curve misses "
                    f"them by {rms:.1%}): the valve opened below it"
                )
        return ForceFall(
            velocity_m_s=(float(d[i]), float(d[i + 1])),
            force_N=(float(fm[i]), float(fm[i + 1])),
            force_se_N=(float(sm[i]), float(sm[i + 1])),
            n_points=(int(nm[i]), int(nm[i + 1])),
            bound_N=bound,
            bound_se_N=bound_se,
            bound_velocity_m_s=float(d[top]) if math.isfinite(bound) else math.nan,
            bound_n_points=int(nm[top]) if math.isfinite(bound) else 0,
            bound_why=why,
            above_bend=above_bend,
        )
    return None


def fall_words(fall: ForceFall) -> str:
    """The status of a branch whose force falls with speed (``_fall``): at the knee (the
    closed branch up to the fall) no blow-off point; above a knee, what the fall is."""
    (v0, v1), (f0, f1), (s0, s1) = fall.velocity_m_s, fall.force_N, fall.force_se_N
    pm0, pm1 = (f" ± {s:.2g}" if math.isfinite(s) else "" for s in (s0, s1))
    seen = (
        f"the force falls with speed, from {f0:.5g}{pm0} N at {v0:.4g} m/s to {f1:.5g}{pm1} N "
        f"at {v1:.4g} m/s ({f0 - f1:.3g} N, {(f0 - f1) / f0:.1%})"
    )
    if fall.above_bend:
        return (
            f"not single-valued above the knee: {seen}; {fall.bound_why} (a valve that "
            "reseats below its opening pressure, an open branch that falls with flow, or "
            "strokes that reached it from either side)"
        )
    return (
        f"not single-valued: {seen}: a valve that opens at a higher pressure than it reseats "
        "(hysteresis), or strokes that reached the knee from either side; no single blow-off "
        f"point; {fall.bound_why}"
    )


def _gap_drop(v: np.ndarray, f: np.ndarray, vb: float) -> float:
    """The secant slope of the F–V points across the gap after the one holding ``vb`` over the
    secant slope across the gap before it (repeats at one test speed averaged): how far the
    slope falls within the knee's gap. NaN where a side has no gap."""
    d = _distinct(v)
    fm = np.array([float(np.mean(f[np.abs(v - x) <= DISTINCT_VELOCITY_REL * x])) for x in d])
    sec = np.diff(fm) / np.diff(d)
    i = int(np.searchsorted(d, vb))  # d[i-1] < vb <= d[i]: the knee's gap is sec[i-1]
    if i - 2 < 0 or i >= sec.size or not sec[i - 2] > 0:
        return math.nan
    return float(sec[i] / sec[i - 2])


@dataclass(frozen=True)
class GradualBend:
    """Where a curve without a knee bends (``_bent_hyperbola``); ``*_pm`` are 95 % half-widths."""

    centre_m_s: float
    half_width_m_s: float  # γ
    half_width_pm_m_s: float
    velocity_m_s: tuple[float, float]  # the range vb ∓ 2γ (its low end at least 0)
    velocity_pm_m_s: tuple[float, float]
    force_N: tuple[float, float]  # the fitted curve at the range's ends
    force_pm_N: tuple[float, float]


def _hyperbola_columns(v: np.ndarray, vb: np.ndarray, g: np.ndarray) -> np.ndarray:
    """The bent hyperbola's columns (lo, lo², hi) at velocities ``v`` for break points ``vb``
    and half-widths ``g`` (broadcast together; the columns on a last axis of 3): the sharp
    knee's min(v, v_b) and max(v - v_b, 0) with |v - v_b| replaced by sqrt((v - v_b)² + γ²)
    (``_bent_hyperbola``)."""
    s = np.sqrt((v - vb) ** 2 + g**2)
    hi = 0.5 * (v + s - np.sqrt(vb * vb + g * g))
    lo = v - hi
    return np.stack((lo, lo * lo, hi), axis=-1)


def _hyperbola_design(v: np.ndarray, vb: np.ndarray, g: np.ndarray) -> np.ndarray:
    """Columns (G, n, 3) of the bent hyperbola through the origin at the points' velocities
    ``v`` (n) for break points ``vb`` and half-widths ``g`` (both shape (G,))."""
    return _hyperbola_columns(v[None, :], vb[:, None], g[:, None])


def _bent_hyperbola(v: np.ndarray, f: np.ndarray) -> GradualBend | None:
    """Bacon & Watts' bent hyperbola (*Biometrika* 58, 1971, 525-534), through the origin with
    the closed branch a parabola as in ``fit_blowoff``::

        F = a_1·lo + a_2·lo² + c_1·hi,   hi = (v + s(v) - s(0))/2,   lo = v - hi,
        s(v) = sqrt((v - v_b)² + γ²)

    which is the two-regime curve for γ = 0 and bends over a width set by γ otherwise: the
    slope is halfway from the closed branch's to c_1 at v_b, 5 % and 95 % of the way at
    v_b ∓ 2γ. (v_b, γ) minimise the residual sum of squares S on a grid (linear least squares
    for the rest); their joint 95 % set is {S <= S_min·(1 + 2·F_{2,n-5}(0.95)/(n - 5))} (Bates &
    Watts 1988, ch. 6), over which the range's ends and their forces vary; the forces' ± adds
    the F–V force accuracy (``KNEE_FORCE_SYSTEMATIC``) in quadrature. None with fewer than six
    points (no residual degree of freedom)."""
    from scipy.special import fdtri

    n = v.size
    d = _distinct(v)
    if n < 6 or d.size < 4:
        return None
    vbs = np.linspace(float(d[1]), float(d[-2]), 120)
    gs = _WIDTH_GRID * float(d[-1])
    vb_all = np.repeat(vbs, gs.size)
    g_all = np.tile(gs, vbs.size)
    x = _hyperbola_design(v, vb_all, g_all)
    norm = np.sqrt(np.sum(x * x, axis=1, keepdims=True))
    xs = x / np.where(norm > 0, norm, 1.0)
    xtx = np.einsum("gnp,gnq->gpq", xs, xs) + 1e-12 * np.eye(3)[None, :, :]
    coef = np.linalg.solve(xtx, np.einsum("gnp,n->gp", xs, f)[..., None])[..., 0]
    fitted = np.einsum("gnp,gp->gn", xs, coef)
    sse = np.einsum("gn,gn->g", f[None, :] - fitted, f[None, :] - fitted)
    k = int(np.argmin(sse))
    dof = n - 5
    inside = sse <= sse[k] * (1.0 + 2.0 * float(fdtri(2, dof, 0.95)) / dof)
    lo_v = np.maximum(vb_all - GRADUAL_HALF_WIDTHS * g_all, 0.0)
    hi_v = vb_all + GRADUAL_HALF_WIDTHS * g_all

    def at(j: np.ndarray, vv: np.ndarray) -> np.ndarray:
        # the fitted curves of grid points j, each at its own velocity vv
        cols = _hyperbola_columns(vv, vb_all[j], g_all[j]) / norm[j, 0, :]
        return np.asarray(np.sum(cols * coef[j], axis=1))

    idx = np.flatnonzero(inside)
    f_lo, f_hi = at(idx, lo_v[idx]), at(idx, hi_v[idx])
    best = int(np.searchsorted(idx, k))
    sys_f = KNEE_COVERAGE * KNEE_FORCE_SYSTEMATIC

    def pm(values: np.ndarray, centre: float) -> float:
        return float(np.max(np.abs(values - centre)))

    fb_lo, fb_hi = float(f_lo[best]), float(f_hi[best])
    return GradualBend(
        centre_m_s=float(vb_all[k]),
        half_width_m_s=float(g_all[k]),
        half_width_pm_m_s=pm(g_all[idx], float(g_all[k])),
        velocity_m_s=(float(lo_v[k]), float(hi_v[k])),
        velocity_pm_m_s=(pm(lo_v[idx], float(lo_v[k])), pm(hi_v[idx], float(hi_v[k]))),
        force_N=(fb_lo, fb_hi),
        force_pm_N=(
            math.hypot(pm(f_lo, fb_lo), sys_f * fb_lo),
            math.hypot(pm(f_hi, fb_hi), sys_f * fb_hi),
        ),
    )


def gradual_words(bend: GradualBend, fastest_m_s: float, drop: float) -> str:
    """The status of a curve that bends gradually, with the bend's range and its ±."""
    (v0, v1), (dv0, dv1) = bend.velocity_m_s, bend.velocity_pm_m_s
    (f0, f1), (df0, df1) = bend.force_N, bend.force_pm_N
    beyond = (
        f" (beyond the fastest test speed, {fastest_m_s:.3g} m/s: extrapolated)"
        if v1 > fastest_m_s
        else ""
    )
    return (
        "gradual: no single blow-off point, the valve opens progressively: the curve bends "
        f"over {v0:.3g} ± {dv0:.2g} to {v1:.3g} ± {dv1:.2g} m/s{beyond}, "
        f"{f0:.4g} ± {df0:.2g} to {f1:.4g} ± {df1:.2g} N (bent-hyperbola half-width "
        f"{bend.half_width_m_s:.3g} ± {bend.half_width_pm_m_s:.2g} m/s about "
        f"{bend.centre_m_s:.3g} m/s); across the gap after the best break the slope is still "
        f"{drop:.2f} of the one before it (a knee drops it to {KNEE_GAP_DROP:g} or less)"
    )


def fit_blowoff(
    speed: np.ndarray, force: np.ndarray, force_se: np.ndarray | None = None
) -> KneeFit:
    """Blow-off point of one direction's F–V points (magnitudes ``speed`` [m/s], ``force`` [N],
    the points' standard errors ``force_se`` [N]; None where they are not known, and then a
    fall of the force, below, is judged by ``FALL_REL`` alone).

    Shape-agnostic: two regimes joined at a free break point ``v_b`` (the valve opening), the
    closed regime a general curve through the origin, the open one a line or, when three or more
    velocities lie above the knee and the Bayesian information criterion prefers it, a
    parabola, continuous with it::

        F(v) = a_1·min(v, v_b) + a_2·min(v, v_b)² + c_1·max(v - v_b, 0) [+ c_2·max(v - v_b, 0)²]

    (laminar, orifice and mixed passages all fit the closed regime; nothing assumes the valve's
    square-root law). For a given ``v_b`` the model is linear (least squares); ``v_b`` minimises
    the residual sum of squares S over a grid between the second and the second-last distinct
    velocity, refined by a bounded scalar search. The knee force is F(v_b).

    The fit's own 95 % interval is the profile-likelihood set
    {v_b : S(v_b) <= S_min·(1 + F_{1,n-p}(0.95)/(n - p))} (p the number of parameters with v_b)
    mapped to F(v_b) (Bates & Watts, *Nonlinear Regression Analysis*, 1988, ch. 6)
    (``force_fit_ci_N``, ``velocity_fit_ci_m_s``). It covers only the scatter of the points about
    the two curves, and steady F–V points scatter by 0.1 N on kN: on its own it put a knee found
    between test speeds 20 mm/s apart to ±9 µm/s and ±0.14 N, while the true knee was 4 N and
    1 mm/s away. Two things it leaves out are added, each side in quadrature, at 95 %
    (``KNEE_COVERAGE``):

    * shape: the knee is where two fitted curves cross in the gap between the last speed below
      and the first above it, so it rests on the branches' assumed shapes across that gap.
      The larger move of the knee's force and velocity when the distinct velocity next to the
      knee is left out (below, then above; ``_knee_shape_error``) measures how much;
    * the F–V force accuracy, 2 % uniform (``KNEE_FORCE_SYSTEMATIC`` = 2 %/√3, ×1.96 of it;
      identify's blow-off group uses the same number), which the points' SEs do not see. A
      force error that is not a pure scale (a curve that bends into the knee, a friction or
      offset residue) moves the knee along the closed branch, so its velocity interval gets the
      force term over the closed branch's slope at the knee, ``ΔF/(dF/dv)``: force and velocity
      of a knee are not independent.

    ``force_ci_N``/``velocity_ci_m_s`` are these total intervals. The fit's interval alone is what
    a comparison of runs on one bench needs (the accuracy term is common to them).

    A blow-off point is only meaningful where the curve has a knee: a change of slope over a
    short range of velocity compared with the knee's. A valve that opens progressively over a
    wide pressure range makes a digressive curve that the two-regime fit, the F-test and the
    slope ratio all accept, with a tight interval about a break that moves with the test
    speeds. So the fall of the slope must happen within the knee's gap between test speeds:
    the secant slope across the next gap at most ``KNEE_GAP_DROP`` of the one across the gap
    before (``_gap_drop``); otherwise the status is "gradual" and says over which velocity and
    force range the curve bends, from Bacon & Watts' bent hyperbola (``_bent_hyperbola``, its
    transition half-width γ), with their ±, and no blow-off force is given.

    A force that falls with speed between two test speeds beyond their errors (``_fall``) is
    no single-valued knee: the status is "not single-valued", says where the force fell and
    by how much, and gives the highest closed-valve force as a lower bound of the opening
    force when the data determine it (``fall``); no blow-off force is given.

    ``status`` is "ok" only when the knee is resolved: a bend that matters (the slope above the
    knee at most ``KNEE_SLOPE_RATIO`` of the slope below, and one smooth curve missing the
    points by at least ``KNEE_MIN_BEND`` relative RMS) and is significant (F-test against a
    cubic through the origin at ``KNEE_SIGNIFICANCE``), checked first (without a bend, more
    test speeds would not show one), then at least ``MIN_POINTS_PER_BRANCH`` distinct
    velocities on each side, a residual degree of freedom, a sharp knee (``KNEE_GAP_DROP``),
    and total intervals within
    ``KNEE_CI_FRACTION`` of the knee force and of the knee velocity, the fit's own not reaching
    the end of the searched range.
    Valid for the steady F–V points of one CVV current and one direction.
    """
    # the F distribution's survival function and quantile, as scipy.stats.f computes them
    # (f.sf and f.ppf call these), without importing scipy.stats (0.3 s of every analysis)
    from scipy.special import fdtrc, fdtri

    ok = np.isfinite(speed) & np.isfinite(force) & (force > 0) & (speed > 0)
    if force_se is not None:
        ok &= np.isfinite(force_se)
    v, f = speed[ok], force[ok]
    se = force_se[ok] if force_se is not None else None
    n = int(v.size)
    nan2 = (math.nan, math.nan)

    def result(status: str, **kw: Any) -> KneeFit:
        base: dict[str, Any] = dict(
            force_N=math.nan,
            velocity_m_s=math.nan,
            force_ci_N=nan2,
            velocity_ci_m_s=nan2,
            force_fit_ci_N=nan2,
            velocity_fit_ci_m_s=nan2,
            n_points=n,
            n_below=0,
            n_above=0,
            sse=math.nan,
            sse_single=math.nan,
            p_value=math.nan,
            status=status,
        )
        base.update(kw)
        return KneeFit(**base)

    distinct = _distinct(v)
    if distinct.size < 2 * MIN_POINTS_PER_BRANCH:
        return result(
            f"not resolved: {distinct.size} distinct velocities, a knee needs "
            f"{2 * MIN_POINTS_PER_BRANCH}"
        )
    knee = _fit_knee(v, f)
    if knee is None:
        return result(f"not resolved: {n} points leave no degree of freedom for 4 parameters")
    # one smooth curve through the origin: the alternative to a knee
    x1 = np.column_stack((v, v * v, v**3))
    c1, *_ = np.linalg.lstsq(x1, f, rcond=None)
    sse_single = float(np.sum((f - x1 @ c1) ** 2))
    p = 5 if knee.upper_quadratic else 4
    dof = n - p
    sse = knee.sse
    if sse > 0 and sse_single > sse:
        fstat = ((sse_single - sse) / (p - 3)) / (sse / dof)
        p_value = float(fdtrc(p - 3, dof, fstat))
    else:
        p_value = 0.0 if sse <= 0 < sse_single else 1.0
    below = int(np.sum(distinct < knee.vb))
    above = int(np.sum(distinct > knee.vb))
    common: dict[str, Any] = dict(
        n_below=below, n_above=above, sse=sse, sse_single=sse_single, p_value=p_value
    )
    # a force that falls with speed lies on two branches: no single knee to fit
    fall = _fall(v, f, se)
    if fall is not None and fall.above_bend:
        # the curve bent before the force fell: the knee is the rising part's, never "ok"
        rising = v <= fall.velocity_m_s[0] * (1.0 + DISTINCT_VELOCITY_REL)
        part = fit_blowoff(v[rising], f[rising], se[rising] if se is not None else None)
        why = "" if part.ok else f"{part.status}; "
        return replace(
            part,
            n_points=n,
            status=f"{why}{fall_words(fall)}; the knee is fitted on the "
            f"{_distinct(v[rising]).size} test speeds up to {fall.velocity_m_s[0]:.4g} m/s",
            fall=fall,
        )
    if fall is not None:
        return result(fall_words(fall), fall=fall, **common)
    # is there a bend at all? Only then can more test speeds on one side resolve it
    bend = math.sqrt(sse_single / n) / float(np.mean(f))
    if not (
        p_value < KNEE_SIGNIFICANCE
        and knee.slope_ratio <= KNEE_SLOPE_RATIO
        and bend >= KNEE_MIN_BEND
    ):
        return result(
            "not reached or not resolved: no clear change of slope "
            f"(slope ratio {knee.slope_ratio:.2f}, p = {p_value:.2g})",
            **common,
        )
    if below < MIN_POINTS_PER_BRANCH or above < MIN_POINTS_PER_BRANCH:
        return result(
            f"not resolved: the curve bends (slope ratio {knee.slope_ratio:.2f}) near "
            f"{knee.vb:.3g} m/s, but {below} distinct velocities lie below and {above} above "
            f"it, {MIN_POINTS_PER_BRANCH} needed on each side",
            **common,
        )
    # a knee or a gradual bend: does the slope fall within the knee's gap between test speeds?
    drop = _gap_drop(v, f, knee.vb)
    common["gap_slope_ratio"] = drop
    if math.isfinite(drop) and drop > KNEE_GAP_DROP:
        gradual = _bent_hyperbola(v, f)
        if gradual is not None:
            return result(gradual_words(gradual, float(distinct[-1]), drop), bend=gradual, **common)
        return result(
            f"gradual: no single blow-off point: across the gap after the best break the slope "
            f"is still {drop:.2f} of the one before it (a knee drops it to {KNEE_GAP_DROP:g} or "
            "less)",
            **common,
        )
    # profile-likelihood interval of v_b: the grid points inside, its edges by bisection
    uq, grid, sses = knee.upper_quadratic, knee.grid, knee.sses
    limit = sse * (1.0 + float(fdtri(1, dof, 0.95)) / dof)
    inside = sses <= limit
    inside_v = np.append(grid[inside], knee.vb)
    edges = []
    for edge, step in ((float(inside_v.min()), -1), (float(inside_v.max()), 1)):
        j = int(np.searchsorted(grid, edge)) + step
        if 0 <= j < grid.size and sses[j] > limit:
            a, b = (edge, float(grid[j])) if step > 0 else (float(grid[j]), edge)
            edge = float(brentq(lambda g: _knee_sse(v, f, g, uq) - limit, a, b))
        edges.append(edge)
    fine_v = np.concatenate((inside_v, edges))
    forces = np.array([_knee_force(v, f, g, uq) for g in fine_v])
    fit_f = (float(forces.min()), float(forces.max()))
    fit_v = (float(fine_v.min()), float(fine_v.max()))
    # the scatter's interval widened, each side in quadrature, by the F–V force systematic and
    # the shape term; the force's share moves the knee along the closed branch (docstring)
    shape_f, shape_v = _knee_shape_error(v, f, knee)
    sys_f = KNEE_COVERAGE * KNEE_FORCE_SYSTEMATIC * knee.fb
    sys_v = sys_f / knee.slope_below if knee.slope_below > 0 else math.inf
    f_lo = knee.fb - math.hypot(knee.fb - fit_f[0], shape_f, sys_f)
    f_hi = knee.fb + math.hypot(fit_f[1] - knee.fb, shape_f, sys_f)
    v_ci = (
        knee.vb - math.hypot(knee.vb - fit_v[0], shape_v, sys_v),
        knee.vb + math.hypot(fit_v[1] - knee.vb, shape_v, sys_v),
    )
    status = "ok"
    half = 0.5 * (f_hi - f_lo)
    # the profile's least value at an end of the searched velocities: the best knee lies there
    # or beyond, where the branches' points no longer determine it (points so exact that no
    # other grid velocity is inside the interval left only the refined knee there)
    at_end = int(np.argmin(sses)) in (0, sses.size - 1)
    if bool(inside[0]) or bool(inside[-1]) or at_end:
        status = "not resolved: the interval reaches the end of the tested velocities"
    elif not (knee.fb > 0 and half <= KNEE_CI_FRACTION * knee.fb):
        status = (
            f"uncertain: 95 % interval ±{half:.3g} N is more than {KNEE_CI_FRACTION:.0%} "
            "of the knee force"
        )
    elif not (knee.vb > 0 and 0.5 * (v_ci[1] - v_ci[0]) <= KNEE_CI_FRACTION * knee.vb):
        status = (
            f"uncertain: 95 % interval of the knee velocity ±{0.5 * (v_ci[1] - v_ci[0]):.3g} "
            f"m/s is more than {KNEE_CI_FRACTION:.0%} of it"
        )
    return result(
        status,
        force_N=knee.fb,
        velocity_m_s=knee.vb,
        force_ci_N=(f_lo, f_hi),
        velocity_ci_m_s=v_ci,
        force_fit_ci_N=fit_f,
        velocity_fit_ci_m_s=fit_v,
        **common,
    )


BLOWOFF_COLUMNS = [
    "direction",
    "cvv_current_A",
    "accumulators",
    "n_points",
    "n_below",
    "n_above",
    "blowoff_force_N",
    "blowoff_force_ci_low_N",
    "blowoff_force_ci_high_N",
    "blowoff_velocity_m_s",
    "blowoff_velocity_ci_low_m_s",
    "blowoff_velocity_ci_high_m_s",
    "blowoff_force_fit_ci_low_N",
    "blowoff_force_fit_ci_high_N",
    "fit_sse_ratio",
    "fit_p_value",
    "gap_slope_ratio",
    "bend_velocity_low_m_s",
    "bend_velocity_high_m_s",
    "bend_force_low_N",
    "bend_force_high_N",
    "opening_force_at_least_N",
    "opening_force_at_least_se_N",
    "opening_force_at_least_velocity_m_s",
    "opening_force_at_least_n_points",
    "flutter_N",
    "flutter_baseline_N",
    "flutter_ratio",
    "status",
]


#: the bend columns of a row that has no gradual bend
_NO_BEND = GradualBend(
    math.nan,
    math.nan,
    math.nan,
    (math.nan, math.nan),
    (math.nan, math.nan),
    (math.nan, math.nan),
    (math.nan, math.nan),
)


def valve_velocity(fv: pd.DataFrame) -> np.ndarray:
    """The valve-flow velocity of each F–V point (the piston velocity where it is unknown)."""
    v = fv["velocity_m_s"].to_numpy(dtype=float)
    if "valve_velocity_m_s" not in fv.columns:
        return v
    vv = fv["valve_velocity_m_s"].to_numpy(dtype=float)
    return np.where(np.isfinite(vv), vv, v)


def _no_ok_point(direction: str, current: float, accs: Any, points: pd.DataFrame) -> dict[str, Any]:
    """The blow-off row of a condition none of whose F–V points is "ok": no fit, its status
    counting the points' statuses by their kind (the words before a reason in brackets), the
    most common one's first reason as an example."""
    status = points["status"].astype(str)
    kind = status.str.split(" (", n=1, regex=False).str[0].str.split(":", n=1).str[0]
    counts = kind.value_counts()
    said = ", ".join(f"{n} '{k}'" for k, n in counts.items())
    example = status[kind == counts.index[0]].iloc[0]
    if example != counts.index[0]:
        said += f"; e.g. {example}"
    row: dict[str, Any] = {c: math.nan for c in BLOWOFF_COLUMNS}
    row.update(
        direction=direction,
        cvv_current_A=current,
        accumulators=accs,
        n_points=0,
        n_below=0,
        n_above=0,
        status=f"no ok F–V point of {len(points)} ({said}): no fit",
    )
    return row


def blowoff_table(fv: pd.DataFrame, piston_area_m2: float) -> tuple[pd.DataFrame, list[Finding]]:
    """Blow-off point and flutter indicator per direction, CVV current and accumulator selection.

    Forces and velocities are signed (rebound negative); the fit (``fit_blowoff``) is on the
    valve-flow velocity (``fv.fv_points``), as the valve's characteristic is a function of its
    flow, and uses only the F–V points whose ``status`` is "ok". The
    flutter indicator (fig. 4.9) is the largest pressure-drop fluctuation, as a force
    (std × A_piston), among the points within ±15 % of the blow-off force, and its ratio to the
    median fluctuation of the other points. ``blowoff_force_ci_*`` is the knee's whole 95 %
    interval, ``blowoff_force_fit_ci_*`` the fit's scatter alone (``fit_blowoff``).
    """
    rows: list[dict[str, Any]] = []
    findings: list[Finding] = []
    pts = fv[np.isfinite(fv["force_N"])] if len(fv) else fv
    if len(pts) == 0:
        return pd.DataFrame(columns=BLOWOFF_COLUMNS), findings
    cur = pts["cvv_current_A"].round(2)
    groups: Any = pts.groupby([pts["direction"], cur, "accumulators"])
    for (direction, current, accs), every in groups:
        # only points that earned their "ok" (enough samples, small uncertainty) enter a fit;
        # a condition without one still gets its row, whose status says why
        grp = every[every["status"] == "ok"] if "status" in every.columns else every
        if not len(grp):
            rows.append(_no_ok_point(str(direction), float(current), accs, every))
            continue
        sign = 1.0 if direction == "compression" else -1.0
        speed = sign * valve_velocity(grp)
        force = sign * grp["force_N"].to_numpy()
        # a table without standard errors (written by hand) judges a fall by its size alone
        se = grp["force_se_N"].to_numpy(dtype=float) if "force_se_N" in grp.columns else None
        fit = fit_blowoff(speed, force, se)
        fall = fit.fall
        bend = fit.bend or _NO_BEND
        fluct = grp["p_strut_fluctuation_Pa"].to_numpy() * piston_area_m2
        row: dict[str, Any] = {
            "direction": direction,
            "cvv_current_A": float(current),
            "accumulators": accs,
            "n_points": len(grp),
            "n_below": fit.n_below,
            "n_above": fit.n_above,
            "blowoff_force_N": sign * fit.force_N,
            "blowoff_force_ci_low_N": sign * (fit.force_ci_N[0] if sign > 0 else fit.force_ci_N[1]),
            "blowoff_force_ci_high_N": sign
            * (fit.force_ci_N[1] if sign > 0 else fit.force_ci_N[0]),
            "blowoff_velocity_m_s": sign * fit.velocity_m_s,
            "blowoff_velocity_ci_low_m_s": sign
            * (fit.velocity_ci_m_s[0] if sign > 0 else fit.velocity_ci_m_s[1]),
            "blowoff_velocity_ci_high_m_s": sign
            * (fit.velocity_ci_m_s[1] if sign > 0 else fit.velocity_ci_m_s[0]),
            "blowoff_force_fit_ci_low_N": sign
            * (fit.force_fit_ci_N[0] if sign > 0 else fit.force_fit_ci_N[1]),
            "blowoff_force_fit_ci_high_N": sign
            * (fit.force_fit_ci_N[1] if sign > 0 else fit.force_fit_ci_N[0]),
            "fit_sse_ratio": fit.sse / fit.sse_single if fit.sse_single > 0 else math.nan,
            "fit_p_value": fit.p_value,
            "gap_slope_ratio": fit.gap_slope_ratio,
            # a gradual bend's range (status "gradual"), ordered as the other intervals
            "bend_velocity_low_m_s": sign * bend.velocity_m_s[0 if sign > 0 else 1],
            "bend_velocity_high_m_s": sign * bend.velocity_m_s[1 if sign > 0 else 0],
            "bend_force_low_N": sign * bend.force_N[0 if sign > 0 else 1],
            "bend_force_high_N": sign * bend.force_N[1 if sign > 0 else 0],
            # a branch whose force falls with speed: the opening force is at least this
            "opening_force_at_least_N": sign * fall.bound_N if fall else math.nan,
            "opening_force_at_least_se_N": fall.bound_se_N if fall else math.nan,
            "opening_force_at_least_velocity_m_s": sign * fall.bound_velocity_m_s
            if fall
            else math.nan,
            "opening_force_at_least_n_points": fall.bound_n_points if fall else 0,
            "flutter_N": math.nan,
            "flutter_baseline_N": math.nan,
            "flutter_ratio": math.nan,
            "status": fit.status,
        }
        if fall is not None:
            findings.append(
                Finding(
                    "warning",
                    "blowoff",
                    f"blow-off, {direction} {float(current):.2f} A, accumulators {accs}: "
                    f"{fit.status}",
                )
            )
        if math.isfinite(fit.force_N):
            near = np.abs(force - fit.force_N) <= FLUTTER_BAND * fit.force_N
            if near.any() and np.isfinite(fluct[near]).any():
                row["flutter_N"] = float(np.nanmax(fluct[near]))
                if (~near).any() and np.isfinite(fluct[~near]).any():
                    base = float(np.nanmedian(fluct[~near]))
                    row["flutter_baseline_N"] = base
                    row["flutter_ratio"] = row["flutter_N"] / base if base > 0 else math.nan
        rows.append(row)
    return pd.DataFrame(rows, columns=BLOWOFF_COLUMNS), findings


# --- friction ----------------------------------------------------------------------------------

#: dynamic friction is looked for between these speeds [m/s]: above the first few mm/s of the
#: stick-slip peak (fig. 4.11), below the speeds where the filter-delay residue of
#: "load cell - p_strut·A" grows
DYNAMIC_FRICTION_MIN_M_S = 0.04
DYNAMIC_FRICTION_MAX_M_S = 0.5
#: the speed groups whose median friction lies within this [N] of the lowest are the plateau
#: (the Stribeck decay is over, the viscous rise has not begun)
FRICTION_PLATEAU_N = 2.0
#: region speeds within this fraction of each other are one speed group
SPEED_GROUP_REL = 0.05
#: the breakaway is looked for from one differentiator window before the onset of motion ...
BREAKAWAY_PRE_S = 0.02
#: ... to the start of the constant-velocity region or the first sample faster than this [m/s]
#: (the stick-slip peak sits within the first few mm/s, fig. 4.11; beyond, the seals slide) ...
BREAKAWAY_MAX_SPEED_M_S = 0.05
#: ... and the onset at most this long before the region [s]
BREAKAWAY_MAX_S = 2.0
#: ... over a trace this long after the onset [s]
BREAKAWAY_POST_S = 0.05
#: an onset counts only when its acceleration is at most this [m/s²]: then the first 10 mm/s,
#: where the stick-slip peak lies (fig. 4.11), last 10 ms or more, several time constants of
#: the 400 Hz load-cell and 256 Hz pressure low-passes
BREAKAWAY_MAX_ACCEL_M_S2 = 1.0
#: the acceleration is the segment's commanded one; without it, the speed this long after the
#: onset over this time [s] (a lower bound once the stroke cruises)
BREAKAWAY_ACCEL_S = 0.02
#: a trace's samples further than OUTLIER_SIGMAS robust σ from its running median over this many
#: samples are spikes (left out); the breakaway of a gentle onset lasts far longer
BREAKAWAY_MEDIAN_SAMPLES = 9
#: the onset of motion is the last sample at or below this speed [m/s] before the region,
#: whatever the region's own speed (at most half of it): the same point of every breakaway
#: (a threshold that grew with the cruise speed put the onset of a 100 mm/s stroke 8 ms later
#: into its breakaway at 0.5 m/s² than that of a 10 mm/s one). 0.5 mm/s: above the velocity
#: noise at rest of a 5 µm LVDT through the differentiator, within the first ms of a 0.5 m/s²
#: start
BREAKAWAY_STILL_M_S = 0.5e-3
#: each breakaway's peak is the largest value of its trace's centred running mean over this
#: time [s]: it averages the white noise of a few samples (whose maximum alone lies a standard
#: deviation or two above the trace) and the overshoot of the load cell's low-pass on a sharp
#: breakaway (a 2nd-order Butterworth at 350-400 Hz overshoots a step by 4 % for about 2 ms),
#: and is short against the peak, which lasts 10 ms or more at BREAKAWAY_MAX_ACCEL_M_S2 or less
#: (on the independent bench's breakaways, 4 mm/s Stribeck velocity at 0.5 m/s², 350 Hz load
#: cell, the peak of the 1.5 ms mean is within 1.5 % of the friction law's; of the raw trace 3-4
#: % above it)
BREAKAWAY_MEAN_S = 1.5e-3
#: the standard uncertainty of that peak measurement's bias, relative to the peak: what is
#: left of the low-pass' overshoot and of the noise's maximum. On the independent bench
#: (breakaways from 10-100 mm/s strokes, noise-free and with 0-25 µm encoder steps) the
#: median peak lay 1.2 % below to 1.9 % above the law's, 0.9 % above without noise: 1 %, in
#: the static standard error with the scatter (which alone falls as 1/√n, the bias does not)
BREAKAWAY_BIAS_REL = 0.01
#: fewest regions behind an "ok" dynamic friction (and traces for a median that stops a spike)
MIN_FRICTION_COUNT = 3
#: fewest resolved breakaways behind an "ok" static friction (a friction procedure starts two
#: gentle strokes each way from rest)
MIN_BREAKAWAYS = 2
#: largest standard error [N] of an "ok" friction value
MAX_FRICTION_SE_N = 5.0
#: the dynamic level is the intercept of the plateau regions' friction against their pressure
#: rate (``pressure_rate_fit``) when there are at least this many regions (two parameters and a
#: residual to judge them by) ...
MIN_RATE_FIT_REGIONS = 3
#: ... and their largest |A·dp_strut/dt| is at least this many times their smallest (else the
#: slope on the rate is not determined)
MIN_RATE_SPREAD = 1.5
#: a seal's friction may also grow with the strut pressure (the pressure presses the lips onto
#: the rod: F = F0 + k·p_strut), and across regions of different speed the pressure and the
#: pressure rate rise together. k is fitted from the regions at one speed and different
#: pressures (two CVV currents or accumulator selections) between ``DYNAMIC_FRICTION_MIN_M_S``
#: and ``DYNAMIC_FRICTION_MAX_M_S`` (``pressure_friction_fit``), when there are at least this
#: many regions with a known pressure (two speeds at two pressures each)
MIN_PRESSURE_FIT_REGIONS = 4
#: a pressure dependence is found when its slope differs from zero by more than the two-sided
#: Student-t quantile at this level times its standard error, as a skew is
PRESSURE_SIGNIFICANCE = 0.05
#: how ``dynamic_method`` begins when the fit removed the pressure-rate error, and what it says
#: when it did not
RATE_REMOVED = "intercept at zero pressure rate"
RATE_NOT_REMOVED = "the pressure-rate error is not removed"
#: a region's friction is "ok" only if what a load-cell/pressure timing skew moves it by (the
#: measured skew, or the largest one the run leaves possible) is at most this many of its
#: standard errors: its root-mean-square error is then within √2 of the SE it states
SKEW_BIAS_SE = 1.0
#: the slope of ``pressure_rate_fit`` is a skew the run measures when it differs from zero by
#: more than the two-sided Student-t quantile at this level (dof k − 2) times its standard
#: error; within it, that quantile bounds the skew the run leaves possible
SKEW_SIGNIFICANCE = 0.05
#: when the channels' filter delays are not compensated (the run records no filters) and the
#: regions' pressure rates do not determine the skew, the pressures may lag the load cell by up
#: to this [s]: the group delay at DC of a 2nd-order Butterworth at 50 Hz, √2/(2π·50 Hz) =
#: 4.5 ms, rounded up; 50 Hz is about the lowest corner an analogue pressure filter can have
#: on a bench that tests to 20 Hz (it passes 20 Hz within 1.3 %). Slower than the thesis
#: bench's 256 Hz (0.88 ms) and than a 1st-order 50 Hz filter (3.2 ms), which a bench does
#: fit; a stated assumption, which the status names
UNALIGNED_LAG_BOUND_S = 5e-3
FRICTION_COLUMNS = [
    "direction",
    "velocity_m_s",
    "friction_N",
    "friction_std_N",
    "friction_se_N",
    "n_used",
    "n_rejected",
    "cvv_current_A",
    "accumulators",
    "region",
    "t_start_s",
    "status",
    "pressure_rate_N_s",
    "rate_error_N",
    "friction_zero_rate_N",
    "friction_zero_rate_se_N",
    "p_strut_mean_Pa",
]
FRICTION_SUMMARY_COLUMNS = [
    "direction",
    "static_N",
    "static_se_N",
    "static_n_breakaways",
    "static_velocity_m_s",
    "static_status",
    "dynamic_N",
    "dynamic_se_N",
    "dynamic_n_regions",
    "dynamic_min_speed_m_s",
    "dynamic_max_speed_m_s",
    "dynamic_status",
    "status",
    "dynamic_method",
    "dynamic_pressure_Pa",
    "pressure_slope_N_Pa",
    "pressure_slope_se_N_Pa",
]


def friction_tables(
    samples: pd.DataFrame,
    regions: pd.DataFrame,
    piston_area_m2: float,
    velocity: np.ndarray | None = None,
    controlled: np.ndarray | None = None,
    *,
    delays_compensated: bool,
    fitted: frozenset[str] | None = None,
) -> tuple[pd.DataFrame, pd.DataFrame, list[Finding]]:
    """Friction per constant-velocity region and its static/dynamic values per direction
    (``fitted``: as ``friction_summary`` takes it).

    Friction = load cell - p_strut · A_piston (thesis 4.2): the load cell carries the whole strut
    force, the strut pressure times the piston area its hydraulic part (eq. 4.20), the rest is
    seal friction (and the inertia of the rod, zero at constant velocity). Signed: positive in
    compression. Per region: ``fv.robust_mean`` (outliers rejected by its MAD rule and counted,
    standard error with the effective sample size), "ok" with ``MIN_EFFECTIVE_SAMPLES`` effective
    samples and a standard error within ``MAX_FRICTION_SE_N``.

    Static friction is the breakaway peak (fig. 4.11's stick-slip peak): for each region, the
    onset of its motion is the last sample before it at standstill (``BREAKAWAY_STILL_M_S``)
    or of the other sign of ``velocity`` [m/s] (the samples around it must be finite and
    ``controlled``); each onset's peak is measured on its own friction trace, the same way
    whatever the stroke's speed (``breakaway_peaks``); the static value is their median, its
    standard error that of the median of those peaks (``_median_se``: the scatter between the
    breakaways, ``MIN_BREAKAWAYS`` needed). Dynamic
    friction is the level at low constant velocity, from the region values on the plateau
    (``_friction_plateau``: the speed groups between ``DYNAMIC_FRICTION_MIN_M_S`` and
    ``DYNAMIC_FRICTION_MAX_M_S`` within ``FRICTION_PLATEAU_N`` of the lowest): their intercept
    at zero pressure rate (``friction_summary``: the regions' friction carries an error that
    grows with it), or where the rates do not determine it their median, with the same kind
    of standard error (at least that of the region averages). A value is "ok" when it
    rests on ``MIN_FRICTION_COUNT`` or more breakaways / regions and its standard error is
    within ``MAX_FRICTION_SE_N``. The rows are then judged by the same pressure-rate fit as
    the dynamic level (``friction_skew``, one rule for both): each carries its value at zero
    pressure rate where the fit is determined, and is not "ok" where the skew the fit finds
    (or, with ``delays_compensated`` false, the run records no channel filters, the largest
    skew still possible) moves it by more than ``SKEW_BIAS_SE`` of its standard error. Last,
    the rows and the summary are judged by the strokes repeated at another time
    (``friction_drift.friction_repeats``): where those disagree (a load-cell zero drift, a
    friction that changes with the oil's temperature), the rows and the summary are not "ok".
    """
    table, summary, findings, _ = friction_and_breakaways(
        samples,
        regions,
        piston_area_m2,
        velocity,
        controlled,
        delays_compensated=delays_compensated,
        fitted=fitted,
    )
    return table, summary, findings


def friction_and_breakaways(
    samples: pd.DataFrame,
    regions: pd.DataFrame,
    piston_area_m2: float,
    velocity: np.ndarray | None = None,
    controlled: np.ndarray | None = None,
    *,
    delays_compensated: bool,
    fitted: frozenset[str] | None = None,
) -> tuple[pd.DataFrame, pd.DataFrame, list[Finding], pd.DataFrame]:
    """``friction_tables`` and the breakaways behind its static values (``breakaway_peaks``:
    one row per onset)."""
    table = friction_rows(samples, regions, piston_area_m2)
    fr_all = friction_trace(samples, piston_area_m2)
    traces = (
        breakaway_traces(
            fr_all,
            regions,
            velocity,
            controlled,
            pressure_force=pressure_force(samples, piston_area_m2),
        )
        if velocity is not None and len(regions)
        else None
    )
    peaks = breakaway_table(traces)
    summary, findings = friction_summary(
        table,
        peaks,
        velocity is not None,
        bool(len(regions)),
        missing=missing_friction_channels(samples),
        fitted=fitted,
    )
    table, skew = friction_skew(table, delays_compensated=delays_compensated)
    summary, lag = static_lag(summary, peaks, table, delays_compensated=delays_compensated)
    table, summary, repeats = friction_repeats(table, summary, regions)
    return table, summary, findings + skew + lag + repeats, peaks


#: the sensors friction is formed from (load cell − p_strut·A), by channel
FRICTION_CHANNELS = {"force": "load cell", "p_strut": "strut pressure sensor"}


def missing_friction_channels(samples: pd.DataFrame) -> tuple[str, ...]:
    """The channels of ``FRICTION_CHANNELS`` the samples do not have (no column, or not one
    finite value): without either, no friction can be formed."""
    return tuple(
        name
        for name in FRICTION_CHANNELS
        if name not in samples.columns or not np.isfinite(samples[name].to_numpy(dtype=float)).any()
    )


def pressure_force(samples: pd.DataFrame, piston_area_m2: float) -> np.ndarray:
    """p_strut · A_piston at every sample [N] (NaN where p_strut is not recorded)."""
    return np.asarray(ChannelView.of(samples).p_strut * piston_area_m2, dtype=float)


def friction_trace(samples: pd.DataFrame, piston_area_m2: float) -> np.ndarray:
    """Friction at every sample [N]: load cell - p_strut · A_piston (``friction_tables``)."""
    ch = ChannelView.of(samples)
    return ch.force - ch.p_strut * piston_area_m2


def _region_current(measured: np.ndarray, region: Any) -> float:
    """The CVV current of a friction row [A]: the mean measured current over the region, else
    (a run that records none) the current its segment commands, else NaN."""
    finite = measured[np.isfinite(measured)]
    if finite.size:
        return float(finite.mean())
    return float(getattr(region, "cvv_current_command_A", math.nan))


def friction_rows(
    samples: pd.DataFrame,
    regions: pd.DataFrame,
    piston_area_m2: float,
    *,
    first_region: int = 0,
) -> pd.DataFrame:
    """The friction table's row of each region (``friction_tables``); ``first_region``: the
    number of the first of ``regions`` (a block's regions continue the run's count). Its
    status judges the region's samples only; what a timing skew of the load cell and the
    pressure does to it is judged over all the rows of a direction (``friction_skew``)."""
    ch = ChannelView.of(samples)
    t_all = samples["time_s"].to_numpy(dtype=float)
    clip = (
        samples["p_strut_clipped"].to_numpy(dtype=bool)
        if "p_strut_clipped" in samples.columns
        else np.zeros(len(samples), dtype=bool)
    )
    fr_all = ch.force - ch.p_strut * piston_area_m2
    rows = []
    starts = regions["start"].to_numpy(dtype=np.int64) if len(regions) else np.zeros(0, int)
    stops = regions["stop"].to_numpy(dtype=np.int64) if len(regions) else np.zeros(0, int)
    ests = robust_means(fr_all, starts, stops)
    rates = _line_slopes(t_all, ch.p_strut * piston_area_m2, starts, stops)
    p_strut = ch.p_strut
    for i, r in enumerate(iter_rows(regions)):
        a, b = int(r.start), int(r.stop)
        seg = fr_all[a:b]
        if b - a < 3 or clip[a:b].any() or np.isfinite(seg).mean() < 0.9:
            continue
        est = ests[i]
        kept = seg[np.isfinite(seg)]
        rows.append(
            {
                "direction": str(r.direction),
                "velocity_m_s": float(r.velocity_m_s),
                "friction_N": est.value,
                "friction_std_N": float(np.std(kept)) if est.n_rejected == 0 else _kept_std(seg),
                "friction_se_N": est.se,
                "n_used": est.n_used,
                "n_rejected": est.n_rejected,
                "cvv_current_A": _region_current(ch.current[a:b], r),
                "accumulators": _accs(ch, a),
                "region": first_region + i,
                "t_start_s": float(r.t_start_s),
                "status": "ok"
                if est.n_eff >= MIN_EFFECTIVE_SAMPLES and est.se <= MAX_FRICTION_SE_N
                else "too few samples"
                if est.n_eff < MIN_EFFECTIVE_SAMPLES
                else "uncertain",
                "pressure_rate_N_s": float(rates[i]),
                "rate_error_N": math.nan,
                "friction_zero_rate_N": math.nan,
                "friction_zero_rate_se_N": math.nan,
                "p_strut_mean_Pa": _finite_mean(p_strut[a:b]),
            }
        )
    return pd.DataFrame(rows, columns=FRICTION_COLUMNS)


def _finite_mean(y: np.ndarray) -> float:
    """The mean of the finite values of ``y``, NaN when there are none."""
    v = y[np.isfinite(y)]
    return float(v.mean()) if v.size else math.nan


def friction_summary(
    table: pd.DataFrame,
    peaks: pd.DataFrame,
    with_velocity: bool,
    any_regions: bool,
    *,
    missing: tuple[str, ...] = (),
    fitted: frozenset[str] | None = None,
) -> tuple[pd.DataFrame, list[Finding]]:
    """Static and dynamic friction per direction (``friction_tables``) from the regions' rows
    (``friction_rows``) and the breakaways (``breakaway_table``); ``missing``: the channels of
    ``FRICTION_CHANNELS`` the run lacks (``missing_friction_channels``), which the statuses
    then name instead of the regions; ``fitted``: the channels the run says have a sensor
    (``Constants.present``; None when it does not say), to tell a sensor not fitted from one
    whose every reading is invalid.

    The dynamic level: the load cell and p_strut come through different filters, and what
    their delay compensation leaves is a small relative time shift δ, with it an error
    δ·A·dp_strut/dt of each region's friction that grows with the region's pressure rate (on
    the simulated bench δ ≈ 30 µs: +3 N at 100 kN/s on accumulator 2, the sign of the rate).
    So the plateau's regions (judged less that error, ``_rate_plateau``: it would otherwise
    leave out the regions of a large rate) are regressed on their pressure rate
    (``pressure_rate_fit``) and the dynamic level is the intercept at zero rate, its standard
    error the regression's (at least the regions' own carried through the fit); where the
    rates do not determine the slope (fewer than ``MIN_RATE_FIT_REGIONS`` regions, less than
    ``MIN_RATE_SPREAD`` of spread) it is the median of the plateau as before, and
    ``dynamic_method`` says the pressure-rate error is not removed, and why.

    A seal friction that grows with the strut pressure also rises with the rate across a
    sweep: the explanation the run supports (``explain_friction``) decides. A pressure
    dependence found: the level at ``dynamic_pressure_Pa`` (the band's median pressure) of
    the values less k·(p − p_ref), with k and its standard error (``pressure_slope_N_Pa``,
    ``pressure_slope_se_N_Pa``); the two confounded: the intercept at zero rate all the same,
    which is the friction there under either explanation, stated at the pressure the regions'
    own reaches at zero rate (``dynamic_pressure_Pa``: with one pressure-rate relation across
    the regions, F0 + k·p at zero rate is F0 + k·p₀), and ``dynamic_method`` says why."""
    findings: list[Finding] = []
    lacking = " and ".join(
        f"no {FRICTION_CHANNELS[c]} fitted ({c}: not among the run's fitted sensors)"
        if fitted is not None and c not in fitted
        else f"no {FRICTION_CHANNELS[c]} reading ({c}: no valid sample in the run)"
        for c in missing
        if c in FRICTION_CHANNELS
    )
    if lacking:
        lacking += ": friction is the load cell less p_strut·A_piston"
    if any_regions and not len(table):
        findings.append(
            Finding(
                "warning",
                "friction",
                f"no friction values: {lacking}"
                if lacking
                else "no friction values: the load cell or the strut pressure is missing",
            )
        )
    summary = []
    explained = explain_friction(table)
    for direction in ("compression", "rebound"):
        d = table[table["direction"] == direction]
        all_p = peaks[peaks["direction"] == direction]
        p = all_p[all_p["resolved"].astype(bool)]
        row: dict[str, Any] = {"direction": direction}
        bias = p["noise_bias_N"] if "noise_bias_N" in p.columns else None
        static, static_se, n_static = static_friction(
            p["peak_N"].to_numpy(dtype=float),
            bias.to_numpy(dtype=float) if bias is not None else None,
        )
        row.update(
            static_N=static,
            static_se_N=static_se,
            static_n_breakaways=n_static,
            static_velocity_m_s=float(np.nanmedian(p["velocity_m_s"])) if len(p) else math.nan,
            static_status=lacking
            if lacking
            else _friction_status(static, static_se, n_static, "breakaway", MIN_BREAKAWAYS)
            if with_velocity and (len(p) or not len(all_p))
            else "no velocity: breakaway not looked for"
            if not with_velocity
            else f"not resolved: the onsets of motion examined are those before the "
            f"{direction} constant-velocity regions found, and all {len(all_p)} of them start "
            f"faster than {BREAKAWAY_MAX_ACCEL_M_S2:g} m/s² (the sensors' low-passes flatten "
            "the peak); a stroke with no region is not examined (the regions' findings name "
            "them); strokes from rest at a gentle acceleration are needed",
        )
        speed = np.abs(d["velocity_m_s"].to_numpy(dtype=float))
        values = d["friction_N"].to_numpy(dtype=float)
        ex = explained[direction]
        fast, band, fit, pfit = ex.fast, ex.band, ex.rate_fit, ex.pressure_fit
        pressure_cols = {
            "dynamic_pressure_Pa": math.nan,
            "pressure_slope_N_Pa": math.nan,
            "pressure_slope_se_N_Pa": math.nan,
        }
        if ex.kind == "pressure":
            assert isinstance(pfit, PressureFrictionFit)
            band = pfit.band
            dyn, dyn_se, n_dyn = pfit.value, pfit.se, pfit.n
            method = pfit.words()
            pressure_cols = {
                "dynamic_pressure_Pa": pfit.p_ref_Pa,
                "pressure_slope_N_Pa": pfit.k_N_Pa,
                "pressure_slope_se_N_Pa": pfit.k_se_N_Pa,
            }
        elif isinstance(fit, PressureRateFit) and ex.kind != "falling":
            dyn, dyn_se, n_dyn = fit.value, fit.se, fit.n
            method = fit.words()
            if ex.kind == "confounded":
                # the intercept is the friction at zero rate either way: at the pressure the
                # regions' own pressure reaches there, which the level is stated at
                p0 = _pressure_at_zero_rate(d, band)
                pressure_cols["dynamic_pressure_Pa"] = p0
                method += (
                    f"; the level at zero rate, where the regions' strut pressure is "
                    f"{p0 / 1e6:.3g} MPa, whichever explains the slope: " + _confounded_words(ex)
                )
        else:
            region_se = d["friction_se_N"].to_numpy(dtype=float)[band]
            dyn, dyn_se, n_dyn = _median_se(values[band])
            if n_dyn:
                floor = float(np.sqrt(np.nanmean(region_se**2) / n_dyn))
                dyn_se = max(dyn_se, floor) if math.isfinite(dyn_se) else floor
            method = (
                f"median of {n_dyn} region(s) on the plateau; {RATE_NOT_REMOVED}: {fit}"
                if n_dyn
                else ""
            )
            if ex.kind == "falling" and n_dyn:
                assert isinstance(fit, PressureRateFit)
                method = (
                    f"median of {n_dyn} region(s) on the plateau; its slope on the pressure "
                    f"rate ({fit.slope * 1e6:.0f} ± {fit.slope_se * 1e6:.0f} µs as a timing "
                    f"skew) is not removed: {ex.why}; at zero rate {fit.value:.2f} ± "
                    f"{fit.se:.2f} N"
                )
        v_lo = float(speed[band].min()) if band.any() else math.nan
        dyn_status = _friction_status(dyn, dyn_se, n_dyn, "region")
        if ex.kind == "falling" and dyn_status == "ok":
            assert isinstance(fit, PressureRateFit)
            dyn_status = _falling_status(d, band, fit, dyn_se)
        row.update(
            dynamic_N=dyn,
            dynamic_se_N=dyn_se,
            dynamic_n_regions=n_dyn,
            dynamic_min_speed_m_s=v_lo if band.any() else DYNAMIC_FRICTION_MIN_M_S,
            dynamic_max_speed_m_s=float(speed[band].max()) if n_dyn else math.nan,
            dynamic_status=lacking
            if lacking
            else dyn_status
            if fast.any()
            else f"no region between {DYNAMIC_FRICTION_MIN_M_S:g} and "
            f"{DYNAMIC_FRICTION_MAX_M_S:g} m/s",
            dynamic_method=method or f"no value: {lacking or 'no region on the plateau'}",
            **pressure_cols,
        )
        if lacking:
            row["status"] = lacking
        elif len(d) == 0 and len(p) == 0:
            row["status"] = "no constant-velocity region in this direction"
        elif row["static_status"] == "ok" and row["dynamic_status"] == "ok":
            row["status"] = "ok"
        else:
            row["status"] = "; ".join(
                f"{what}: {row[f'{what}_status']}"
                for what in ("static", "dynamic")
                if row[f"{what}_status"] != "ok"
            )
        summary.append(row)
    return pd.DataFrame(summary, columns=FRICTION_SUMMARY_COLUMNS), findings


def _falling_status(d: pd.DataFrame, band: np.ndarray, fit: PressureRateFit, se: float) -> str:
    """The dynamic level's status where the plateau's friction magnitude falls as its pressure
    rate grows ("falling" in ``explain_friction``): "ok" when the two readings of it, the
    fastest regions' level (a friction still falling with speed has its level at or below it)
    and the level at zero pressure rate (a load cell lagging the pressures), are within the
    median's standard error, or ``FALLING_SIGMAS`` of their own, of each other (a slope the
    noise makes moves the intercept within its own error); else "uncertain" with both."""
    v = np.abs(d["velocity_m_s"].to_numpy(dtype=float))[band]
    f = d["friction_N"].to_numpy(dtype=float)[band]
    region_se = d["friction_se_N"].to_numpy(dtype=float)[band]
    top = v >= (1.0 - SPEED_GROUP_REL) * v.max()
    fastest = float(np.mean(f[top]))
    fastest_se = math.sqrt(float(np.sum(region_se[top] ** 2))) / int(top.sum())
    apart = abs(fit.value - fastest)
    if apart <= se or apart <= FALLING_SIGMAS * math.hypot(fit.se, fastest_se):
        return "ok"
    return (
        f"uncertain: the friction's magnitude falls with speed over the plateau, {fastest:.1f} N "
        f"at {float(np.mean(v[top])):.2f} m/s and {fit.value:.1f} N at zero pressure rate: what "
        "is left of the stick-slip peak (its level at or below the fastest regions') or a load "
        "cell lagging the pressures (its level at zero rate); the run cannot tell them apart "
        "(regions at one speed on two accumulator selections would)"
    )


def _pressure_at_zero_rate(d: pd.DataFrame, band: np.ndarray) -> float:
    """The regions' mean strut pressure [Pa] extrapolated to zero pressure rate: the
    intercept of their pressures on their rates over ``band`` (NaN where not determined)."""
    p = d["p_strut_mean_Pa"].to_numpy(dtype=float)[band]
    r = d["pressure_rate_N_s"].to_numpy(dtype=float)[band]
    ok = np.isfinite(p) & np.isfinite(r)
    if ok.sum() < 2 or np.ptp(r[ok]) <= 0:
        return math.nan
    return float(np.polyfit(r[ok], p[ok], 1)[1])


def _confounded_words(ex: FrictionExplanation) -> str:
    """Why a "confounded" direction's slope on the pressure rate is not removed."""
    fit = ex.rate_fit
    assert isinstance(fit, PressureRateFit)
    return (
        f"its friction rises with the pressure rate ({fit.slope * 1e6:.0f} ± "
        f"{fit.slope_se * 1e6:.0f} µs as a load-cell/pressure timing skew) and the regions' "
        "strut pressure rises with it: a timing skew, or a friction that grows with the "
        f"pressure, and the run cannot tell them apart ({ex.why}; regions at one speed and "
        "two CVV currents or accumulator selections would)"
    )


def friction_skew(
    table: pd.DataFrame, *, delays_compensated: bool
) -> tuple[pd.DataFrame, list[Finding]]:
    """The friction rows (``friction_rows``) judged by the fit the dynamic level rests on: one
    rule for the rows and the summary (``friction_summary``).

    Friction is load cell − p_strut·A; a relative time shift δ of the two channels (what their
    delay compensation leaves, or their whole filter delays where the run records no filters)
    moves a region's value by δ·A·dp_strut/dt, its ``pressure_rate_N_s``. The summary fits δ
    as the slope of the plateau's levels on that rate (``plateau_rate_fit``); per direction:

    * where the fit is determined, every row of the direction gets ``rate_error_N`` = δ·rate
      and ``friction_zero_rate_N`` = friction − δ·rate, its standard error
      √(se² + (SE(δ)·rate)²): the region's level at zero pressure rate, the summary's
      intercept in its terms (rows off the plateau, slower or faster, extrapolate the line,
      which the SE(δ)·rate term carries);
    * the skew is "found" when δ differs from zero by more than t(1 − ``SKEW_SIGNIFICANCE``/2,
      k − 2)·SE(δ) (``PressureRateFit.skew_found``): then an "ok" row whose |δ·rate| exceeds
      ``SKEW_BIAS_SE`` of its standard error is not "ok", and the status gives the skew in µs,
      what it moves the row by and the row at zero pressure rate;
    * with the channels' filter delays compensated and no skew found, the rows stand as they
      are (the compensation is trusted where the run does not contradict it);
    * with the delays not compensated (``delays_compensated`` false: no filters recorded) the
      skew is unknown, and a row is "ok" only if the largest skew still possible moves it by
      no more than ``SKEW_BIAS_SE`` of its standard error: |δ| + t·SE(δ) where the fit is
      determined (and finds none), else ``UNALIGNED_LAG_BOUND_S`` (an assumed bound, which
      the status names).

    Which skew, if any, is the one ``explain_friction`` supports: where the friction grows
    with the strut pressure, that of the pressure-rate fit of the values less the pressure
    dependence (and a finding gives the dependence); where a skew and a pressure dependence are
    confounded, none is removed, and the rows a skew would move by more than ``SKEW_BIAS_SE``
    of their standard error are not "ok" (their value depends on which it is). On one
    accumulator selection a friction that rises with speed rises with the pressure rate too:
    the fit cannot tell it from a skew, and removes it with the skew (the summary's level is
    then the friction without it); the finding says so.

    Returns the table (a copy) and a finding per direction where rows lost their "ok"."""
    out = table.copy()
    findings: list[Finding] = []
    if not len(out):
        return out, findings
    status = out["status"].astype(object).to_numpy().copy()
    moved_all = out["rate_error_N"].to_numpy(dtype=float).copy()
    zero_all = out["friction_zero_rate_N"].to_numpy(dtype=float).copy()
    zero_se_all = out["friction_zero_rate_se_N"].to_numpy(dtype=float).copy()
    direction_of = out["direction"].astype(str).to_numpy()
    level = f"{1.0 - SKEW_SIGNIFICANCE:.0%}"
    explained = explain_friction(out)
    for direction in ("compression", "rebound"):
        idx = np.flatnonzero(direction_of == direction)
        if not idx.size:
            continue
        d = out.iloc[idx]
        ex = explained[direction]
        fit, pfit = ex.rate_fit, ex.pressure_fit
        rates = d["pressure_rate_N_s"].to_numpy(dtype=float)
        values = d["friction_N"].to_numpy(dtype=float)
        se = d["friction_se_N"].to_numpy(dtype=float)
        # the skew the rows are judged by: of the fit on both where the friction depends on
        # the pressure, of the pressure-rate fit where a skew alone explains the slope, none
        # where the two are confounded
        skew: tuple[float, float, float, bool, str] | None = None
        if ex.kind == "pressure":
            assert isinstance(pfit, PressureFrictionFit)
            if isinstance(pfit.rate_fit, PressureRateFit):
                skew = (
                    pfit.rate_fit.slope,
                    pfit.rate_fit.slope_se,
                    pfit.rate_fit.skew_limit(),
                    pfit.rate_fit.skew_found()
                    and not _falls_with_speed(d, pfit.band, pfit.rate_fit),
                    f"the pressure-rate fit of the {direction} plateau less its pressure "
                    "dependence",
                )
            findings.append(_pressure_finding(direction, pfit, fit))
        elif ex.kind != "confounded" and isinstance(fit, PressureRateFit):
            # "falling": the slope may be the friction's own, so no skew is found from it (the
            # rows stand where the delays are compensated; else the skew still possible bounds
            # them, as for any run without compensation)
            falling = ex.kind == "falling"
            skew = (
                fit.slope,
                fit.slope_se,
                fit.skew_limit(),
                fit.skew_found() and not falling,
                f"the pressure-rate fit of the {direction} plateau",
            )
            if falling and fit.skew_found():
                findings.append(
                    Finding(
                        "info",
                        "friction",
                        f"{direction}: the friction's magnitude falls as the pressure rate "
                        f"grows ({fit.slope * 1e6:.0f} ± {fit.slope_se * 1e6:.0f} µs as a "
                        f"load-cell/pressure timing skew), not taken for a skew: {ex.why}; "
                        + (
                            "the channels' filter delays are compensated, and the rows stand "
                            "as measured"
                            if delays_compensated
                            else "the rows a skew that large would move are not 'ok'"
                        ),
                    )
                )
        found = skew is not None and skew[3]
        if skew is not None:
            moved = skew[0] * rates
            moved_all[idx] = moved
            zero_all[idx] = values - moved
            zero_se_all[idx] = np.sqrt(se**2 + (skew[1] * rates) ** 2)
        if ex.kind == "confounded":
            assert isinstance(fit, PressureRateFit)
            would = np.abs(fit.slope * rates)
            words = _confounded_words(ex)
            lost = 0
            for j, i in enumerate(idx):
                if status[i] != "ok" or would[j] <= SKEW_BIAS_SE * se[j]:
                    continue
                lost += 1
                status[i] = (
                    f"uncertain: a timing skew would move this value by {would[j]:.3g} N "
                    f"({would[j] / se[j]:.1f} SE), a friction that grows with the pressure not "
                    "at all; " + words
                )
            findings.append(
                Finding(
                    "warning",
                    "friction",
                    f"{direction}: {words}. {lost} of the {idx.size} {direction} region rows, "
                    "whose value depends on which it is by more than their standard error, are "
                    "not 'ok'; nothing is removed from them",
                )
            )
            continue
        if found:
            assert skew is not None
            bound = np.abs(moved)
        elif delays_compensated:
            continue
        elif skew is not None:
            possible_s = abs(skew[0]) + skew[2]
            bound = possible_s * np.abs(rates)
        else:
            bound = UNALIGNED_LAG_BOUND_S * np.abs(rates)
        lost = 0
        for j, i in enumerate(idx):
            if status[i] != "ok" or bound[j] <= SKEW_BIAS_SE * se[j]:
                continue
            lost += 1
            if not math.isfinite(bound[j]):
                status[i] = (
                    "uncertain: its pressure rate is not known, so what a load-cell/pressure "
                    "timing skew moves it by is not either"
                )
            elif found:
                assert skew is not None
                status[i] = (
                    f"uncertain: a load-cell/pressure timing skew of {skew[0] * 1e6:.0f} ± "
                    f"{skew[1] * 1e6:.0f} µs ({skew[4]}) moves this value by {moved[j]:+.3g} N "
                    f"({moved[j] / se[j]:+.1f} SE); at zero pressure rate {zero_all[i]:.4g} ± "
                    f"{zero_se_all[i]:.2g} N"
                )
            elif skew is not None:
                status[i] = (
                    f"uncertain: filter delays not compensated; {skew[4]} leaves a "
                    f"load-cell/pressure timing skew of up to {possible_s * 1e6:.0f} µs possible "
                    f"({level}), which may move this value by up to {bound[j]:.2g} N, over its "
                    f"standard error {se[j]:.2g} N"
                )
            else:
                status[i] = (
                    "uncertain: filter delays not compensated, and the pressure-rate fit does "
                    f"not determine the skew ({fit}); a lag of the pressure of up to "
                    f"{UNALIGNED_LAG_BOUND_S * 1e3:g} ms (assumed: a 2nd-order 50 Hz filter) "
                    f"would move this value by up to {bound[j]:.2g} N, over its standard "
                    f"error {se[j]:.2g} N"
                )
        if found:
            assert skew is not None
            findings.append(
                Finding(
                    "warning",
                    "friction",
                    f"{direction}: {skew[4]} finds a load-cell/pressure timing skew of "
                    f"{skew[0] * 1e6:.0f} ± {skew[1] * 1e6:.0f} µs"
                    + (
                        " (the channels' filter delays compensated)"
                        if delays_compensated
                        else " (the channels' filter delays not compensated: no filters recorded)"
                    )
                    + (f"; {ex.why}" if ex.why else "")
                    + f"; it moves {lost} of the {idx.size} {direction} region rows by more "
                    f"than {SKEW_BIAS_SE:g}× their standard error, which are not 'ok'. "
                    "friction_zero_rate_N gives every row at zero pressure rate"
                    + (
                        ""
                        if ex.kind == "pressure"
                        else " (a friction that rises with speed rises with the rate too on one "
                        "accumulator selection, and is removed with the skew)"
                    ),
                )
            )
        elif lost:
            findings.append(
                Finding(
                    "warning",
                    "friction",
                    f"{direction}: {lost} of the {idx.size} region rows are not 'ok': the "
                    "channels' filter delays are not compensated (no filters recorded), and "
                    "the skew still possible between the load cell and the pressure moves them "
                    "by more than their standard error",
                )
            )
    out["status"] = status
    out["rate_error_N"] = moved_all
    out["friction_zero_rate_N"] = zero_all
    out["friction_zero_rate_se_N"] = zero_se_all
    return out, findings


def _pressure_finding(
    direction: str, pfit: PressureFrictionFit, rate_fit: PressureRateFit | str
) -> Finding:
    """The finding of a friction that grows with the strut pressure (``explain_friction``)."""
    alone = (
        f"; the pressure-rate fit alone would read it as a load-cell/pressure timing skew of "
        f"{rate_fit.slope * 1e6:.0f} ± {rate_fit.slope_se * 1e6:.0f} µs"
        if isinstance(rate_fit, PressureRateFit) and rate_fit.skew_found()
        else ""
    )
    return Finding(
        "info",
        "friction",
        f"{direction}: the seal friction grows with the strut pressure, "
        f"{pfit.k_N_Pa * 1e6:.3g} ± {pfit.k_se_N_Pa * 1e6:.2g} N/MPa over p_strut "
        f"{pfit.p_min_Pa / 1e6:.3g}-{pfit.p_max_Pa / 1e6:.3g} MPa (from {pfit.n_k} regions in "
        f"{pfit.groups} speed groups at different pressures: CVV currents or accumulator "
        f"selections){alone}; "
        + (
            f"less the pressure dependence the skew is {pfit.rate_fit.slope * 1e6:.0f} ± "
            f"{pfit.rate_fit.slope_se * 1e6:.0f} µs"
            + ("" if pfit.rate_fit.skew_found() else " (not significant)")
            if isinstance(pfit.rate_fit, PressureRateFit)
            else f"the skew is not fitted ({pfit.rate_fit})"
        )
        + f". The dynamic friction is stated at {pfit.p_ref_Pa / 1e6:.3g} MPa "
        "(friction_summary dynamic_pressure_Pa, pressure_slope_N_Pa); each region's row "
        "is its friction at its own pressure",
    )


def static_lag(
    summary: pd.DataFrame,
    peaks: pd.DataFrame,
    table: pd.DataFrame,
    *,
    delays_compensated: bool,
) -> tuple[pd.DataFrame, list[Finding]]:
    """The static friction of ``summary`` judged for a lag of the pressure behind the load cell
    where the channels' filter delays are not compensated (no filters recorded), as
    ``friction_skew`` judges the rows: a breakaway peak is load cell − p_strut·A at the moment
    the stroke starts, when the damper's pressure drop builds, so a lag δ of the pressure moves
    it by δ·A·dp_strut/dt there (``pressure_rate_N_s`` of each peak, ``breakaway_table``; on an
    independent bench 1.5-3.5 kN/s, 5-11 N behind an unrecorded 50 Hz filter). The lag still
    possible is the one the direction's pressure-rate fit leaves (|δ| + t·SE(δ)) where it is
    determined, else ``UNALIGNED_LAG_BOUND_S`` (assumed); a static value it may move by more
    than ``SKEW_BIAS_SE`` of its standard error is not "ok", and says so. With the delays
    compensated the peaks stand as they are. Returns the summary (a copy) and a finding per
    direction whose static value lost its "ok"."""
    out = summary.copy()
    findings: list[Finding] = []
    if delays_compensated or not len(out) or not len(peaks):
        return out, findings
    resolved = peaks[peaks["resolved"].astype(bool)]
    for i, row in out.iterrows():
        direction = str(row["direction"])
        if row.get("static_status") != "ok":
            continue
        rates = resolved.loc[resolved["direction"] == direction, "pressure_rate_N_s"]
        rates = np.abs(rates.to_numpy(dtype=float))
        rates = rates[np.isfinite(rates)]
        se = float(row["static_se_N"])
        d = table[table["direction"] == direction] if len(table) else table
        _, _, fit = plateau_rate_fit(d) if len(d) else (None, None, "no region")
        if isinstance(fit, PressureRateFit):
            lag, words = abs(fit.slope) + fit.skew_limit(), "the pressure-rate fit leaves"
        else:
            lag, words = UNALIGNED_LAG_BOUND_S, "assumed (a 2nd-order 50 Hz filter):"
        if not rates.size:
            status = (
                "uncertain: filter delays not compensated, and the pressure rate at the "
                "breakaways is not known, so what a lag of the pressure moves them by is not either"
            )
        else:
            moved = lag * float(np.median(rates))
            if moved <= SKEW_BIAS_SE * se:
                continue
            status = (
                f"uncertain: filter delays not compensated; a lag of the pressure of up to "
                f"{lag * 1e3:.2g} ms ({words.rstrip(':')}) may move the breakaway peaks by up to "
                f"{moved:.2g} N (A·dp/dt at the peaks, median {np.median(rates) / 1e3:.3g} "
                f"kN/s), over their standard error {se:.2g} N"
            )
        out.at[i, "static_status"] = status
        parts = [f"static: {status}"]
        if row.get("dynamic_status") != "ok":
            parts.append(f"dynamic: {row.get('dynamic_status')}")
        out.at[i, "status"] = "; ".join(parts)
        findings.append(
            Finding(
                "warning",
                "friction",
                f"{direction}: the static friction (breakaway peaks) is not 'ok': {status}",
            )
        )
    return out, findings


def plateau_rate_fit(d: pd.DataFrame) -> tuple[np.ndarray, np.ndarray, PressureRateFit | str]:
    """The dynamic level's regions of one direction's friction rows ``d`` and their
    ``pressure_rate_fit`` (``friction_summary``): (the rows between ``DYNAMIC_FRICTION_MIN_M_S``
    and ``DYNAMIC_FRICTION_MAX_M_S``, the plateau among them (``_rate_plateau``), the fit over
    the plateau with the regions' standard errors, or why there is none)."""
    speed = np.abs(d["velocity_m_s"].to_numpy(dtype=float))
    values = d["friction_N"].to_numpy(dtype=float)
    fast = (speed >= DYNAMIC_FRICTION_MIN_M_S * (1.0 - SPEED_GROUP_REL)) & (
        speed <= DYNAMIC_FRICTION_MAX_M_S * (1.0 + SPEED_GROUP_REL)
    )
    rates = (
        d["pressure_rate_N_s"].to_numpy(dtype=float)
        if "pressure_rate_N_s" in d.columns
        else np.full(len(d), math.nan)
    )
    band = _rate_plateau(speed, values, rates, fast)
    region_se = d["friction_se_N"].to_numpy(dtype=float)[band]
    return fast, band, pressure_rate_fit(values[band], rates[band], region_se)


@dataclass(frozen=True)
class PressureRateFit:
    """The friction levels of k regions against their pressure rate, ``pressure_rate_fit``."""

    value: float  # the intercept: the level at zero pressure rate [N]
    se: float  # its standard error [N], dof = n − 2
    slope: float  # δ [s]: the level's change per N/s of A·dp_strut/dt, the timing skew
    residual_sd: float  # of the levels about the line [N]
    n: int  # regions
    rate_min_N_s: float  # the smallest and largest |A·dp_strut/dt| of them [N/s]
    rate_max_N_s: float
    slope_se: float  # the standard error of the slope [s], dof = n − 2

    def skew_limit(self) -> float:
        """The two-sided Student-t quantile at ``SKEW_SIGNIFICANCE`` (dof n − 2) times the
        slope's standard error [s]: a slope beyond it is a skew the run measures, within it
        the largest skew the run leaves possible besides the slope itself."""
        from scipy.special import stdtrit

        return float(stdtrit(self.n - 2, 1.0 - SKEW_SIGNIFICANCE / 2)) * self.slope_se

    def skew_found(self) -> bool:
        """Whether the slope differs from zero significantly (``skew_limit``)."""
        return abs(self.slope) > self.skew_limit()

    def words(self) -> str:
        """How the value was obtained, for a note or a table."""
        return (
            f"{RATE_REMOVED} of {self.n} regions (|A·dp_strut/dt| "
            f"{self.rate_min_N_s / 1e3:.3g}-{self.rate_max_N_s / 1e3:.3g} kN/s), slope "
            f"{self.slope * 1e6:.3g} N per MN/s (a load-cell/pressure timing skew of "
            f"{self.slope * 1e6:.3g} µs), SD {self.residual_sd:.2g} N about the line, "
            f"dof {self.n - 2}"
        )


def rate_fit_refusal(rates: np.ndarray) -> str | None:
    """Why the regions' pressure rates do not determine the slope of ``pressure_rate_fit``
    (fewer than ``MIN_RATE_FIT_REGIONS``, a rate unknown or zero, the largest |rate| under
    ``MIN_RATE_SPREAD`` times the smallest), or None when they do."""
    r = np.asarray(rates, dtype=float)
    if r.size < MIN_RATE_FIT_REGIONS:
        return f"{r.size} region(s), the fit on the pressure rate needs {MIN_RATE_FIT_REGIONS}"
    if not np.isfinite(r).all():
        return "a region's pressure rate is not known"
    mag = np.abs(r)
    if mag.min() <= 0 or mag.max() < MIN_RATE_SPREAD * mag.min():
        return (
            f"too little spread of rates (|A·dp_strut/dt| {mag.min() / 1e3:.3g}-"
            f"{mag.max() / 1e3:.3g} kN/s, the fit needs the largest {MIN_RATE_SPREAD:g} "
            "times the smallest)"
        )
    return None


def pressure_rate_fit(
    levels: np.ndarray, rates: np.ndarray, level_se: np.ndarray | None = None
) -> PressureRateFit | str:
    """``levels = F + δ·rates`` by least squares over the regions: F the friction level at
    zero pressure rate, δ the relative time shift of load cell and p_strut that their delay
    compensation leaves (the error δ·A·dp_strut/dt of "load cell − p_strut·A" over a region
    whose hydraulic force changes at ``rates`` = A·dp_strut/dt [N/s]).

    ``levels`` and ``rates`` signed alike: friction and rate signed (both change sign with
    the stroke), or their magnitudes (the error has the sign of the friction in both
    directions). The standard error of F is the regression's, s·√((XᵀX)⁻¹)₀₀ with
    s² = Σres²/(k − 2); with ``level_se`` (the regions' own standard errors) at least those
    carried through the fit, √Σ(w_i·se_i)² with F = Σ w_i·level_i: three regions that
    happen to lie on a line do not make F exact. The slope's the same way, s·√((XᵀX)⁻¹)₁₁
    and at least √Σ(u_i·se_i)² with δ = Σ u_i·level_i.

    A string instead, saying why, when the rates do not determine δ: fewer than
    ``MIN_RATE_FIT_REGIONS`` regions, a rate unknown (NaN) or zero, or the largest |rate|
    under ``MIN_RATE_SPREAD`` times the smallest.
    """
    y = np.asarray(levels, dtype=float)
    r = np.asarray(rates, dtype=float)
    refused = rate_fit_refusal(r)
    if refused is not None:
        return refused
    if not np.isfinite(y).all():
        return "a region's friction level is not known"
    mag = np.abs(r)
    x = np.column_stack([np.ones(y.size), r])
    coef, *_ = np.linalg.lstsq(x, y, rcond=None)
    res = y - x @ coef
    s2 = float(res @ res) / (y.size - 2)
    inv = np.linalg.inv(x.T @ x)
    se = math.sqrt(s2 * float(inv[0, 0]))
    slope_se = math.sqrt(s2 * float(inv[1, 1]))
    if level_se is not None:
        weights = inv @ x.T  # (F, δ) = weights · levels
        own = np.asarray(level_se, dtype=float)
        se = max(se, float(np.sqrt(np.nansum((weights[0] * own) ** 2))))
        slope_se = max(slope_se, float(np.sqrt(np.nansum((weights[1] * own) ** 2))))
    return PressureRateFit(
        float(coef[0]),
        se,
        float(coef[1]),
        math.sqrt(s2),
        int(y.size),
        float(mag.min()),
        float(mag.max()),
        slope_se,
    )


@dataclass(frozen=True)
class PressureFrictionFit:
    """One direction's friction against the strut pressure, ``pressure_friction_fit``: the
    slope k from regions at one speed and different pressures, then the level at p_ref and
    zero pressure rate of the values less k·(p − p_ref) (``plateau_rate_fit``)."""

    value: float  # the level at p_ref (and zero pressure rate where fitted) [N], signed
    se: float  # its standard error [N]
    p_ref_Pa: float  # the pressure the value is stated at: the plateau's median mean p_strut
    k_N_Pa: float  # the friction's rise with the strut pressure [N/Pa]
    k_se_N_Pa: float
    n_k: int  # regions in speed groups of two or more, behind k
    groups: int  # those speed groups
    dof_k: int  # n_k − groups − 1
    p_min_Pa: float  # the regions' smallest and largest mean p_strut
    p_max_Pa: float
    rate_fit: PressureRateFit | str  # of the corrected plateau: the skew, or why none
    band: np.ndarray  # the corrected plateau (rows of the direction)
    n: int  # regions behind the level

    def pressure_found(self) -> bool:
        """k beyond the two-sided Student-t quantile at ``PRESSURE_SIGNIFICANCE`` (dof
        ``dof_k``) times its standard error."""
        from scipy.special import stdtrit

        t = float(stdtrit(self.dof_k, 1.0 - PRESSURE_SIGNIFICANCE / 2))
        return abs(self.k_N_Pa) > t * self.k_se_N_Pa

    def excludes(self, k_N_Pa: float) -> bool:
        """Whether k is known well enough to rule out a slope of ``k_N_Pa`` (the same
        quantile)."""
        from scipy.special import stdtrit

        t = float(stdtrit(self.dof_k, 1.0 - PRESSURE_SIGNIFICANCE / 2))
        return abs(k_N_Pa - self.k_N_Pa) > t * self.k_se_N_Pa

    def words(self) -> str:
        """How the dynamic level was obtained, for ``dynamic_method``."""
        rate = (
            self.rate_fit.words()
            if isinstance(self.rate_fit, PressureRateFit)
            else f"median, {RATE_NOT_REMOVED}: {self.rate_fit}"
        )
        return (
            f"level at {self.p_ref_Pa / 1e6:.3g} MPa strut pressure: friction rises "
            f"{self.k_N_Pa * 1e6:.3g} ± {self.k_se_N_Pa * 1e6:.2g} N/MPa with the pressure "
            f"(from {self.n_k} regions in {self.groups} speed groups at different pressures, "
            f"p_strut {self.p_min_Pa / 1e6:.3g}-{self.p_max_Pa / 1e6:.3g} MPa, dof {self.dof_k}); "
            f"of the values less that: {rate}"
        )


def _within_group_slope(
    speed: np.ndarray, y: np.ndarray, p: np.ndarray, r: np.ndarray, se: np.ndarray
) -> tuple[float, float, int, int, int] | str:
    """(k, SE(k), regions, groups, dof) of ``y = g_j + k·p (+ δ·r)`` with a free level g_j
    per speed group (``speed_groups``): k from the differences between regions at one speed
    alone, so a friction that changes with speed (a Stribeck decay, a viscous rise) does not
    enter it. Where the rates ``r`` differ within a group (two accumulator selections: the
    largest |rate| of a group ``MIN_RATE_SPREAD`` times its smallest) a skew δ·r is fitted
    with it, so that a skew between the regions at one speed is not read as a pressure
    dependence. SE the regression's, at least the regions' own carried through; a string with
    fewer than two groups of two or a dof under 1."""
    groups = [g for g in speed_groups(speed, SPEED_GROUP_REL) if g.size >= 2]
    if len(groups) < 2:
        return "fewer than two speeds measured at two pressures or more"
    idx = np.concatenate(groups)
    yd = np.concatenate([y[g] - y[g].mean() for g in groups])
    cols = [np.concatenate([p[g] - p[g].mean() for g in groups])]
    mag = np.abs(r)
    if any(mag[g].min() > 0 and mag[g].max() >= MIN_RATE_SPREAD * mag[g].min() for g in groups):
        cols.append(np.concatenate([r[g] - r[g].mean() for g in groups]))
    x = np.column_stack(cols)
    dof = idx.size - len(groups) - x.shape[1]
    if dof < 1 or float(cols[0] @ cols[0]) <= 0:
        return "the regions at one speed do not differ in pressure"
    xtx = x.T @ x
    if np.linalg.cond(xtx) > 1e12:
        return "the regions at one speed differ in pressure only as their rates do"
    inv = np.linalg.inv(xtx)
    coef = inv @ x.T @ yd
    res = yd - x @ coef
    s2 = float(res @ res) / dof
    own = float(np.sqrt(np.nansum(((inv @ x.T)[0] * se[idx]) ** 2)))
    k = float(coef[0])
    return k, max(math.sqrt(s2 * float(inv[0, 0])), own), int(idx.size), len(groups), dof


def pressure_friction_fit(
    d: pd.DataFrame, fast: np.ndarray, sign: float
) -> PressureFrictionFit | str:
    """The strut pressure's part in one direction's friction rows ``d`` (``sign`` +1
    compression, −1 rebound; ``fast`` the rows in the dynamic level's speed band).

    A seal friction F0 + k·p_strut and a timing skew δ (an error δ·A·dp_strut/dt) both make
    the regions' friction rise with speed in compression, where pressure and rate rise
    together. At one speed, though, two CVV currents give two damping pressures at about one
    rate: k is fitted from the regions' differences within their speed groups
    (``_within_group_slope``: any dependence on speed itself drops out), and the dynamic level
    is then the pressure-rate fit (``plateau_rate_fit``: the skew, the plateau) of the values
    less k·(p − p_ref), p_ref the median pressure of the band, its standard error widened by
    SE(k)·|p̄ − p_ref| of the plateau's mean pressure. A string, saying why, when the rows do
    not determine k."""
    values = d["friction_N"].to_numpy(dtype=float)
    p = d["p_strut_mean_Pa"].to_numpy(dtype=float)
    se = d["friction_se_N"].to_numpy(dtype=float)
    speed = np.abs(d["velocity_m_s"].to_numpy(dtype=float))
    finite = (
        np.isfinite(values)
        & np.isfinite(p)
        & np.isfinite(d["pressure_rate_N_s"].to_numpy(dtype=float))
    )
    use = np.flatnonzero(fast & finite)
    if use.size < MIN_PRESSURE_FIT_REGIONS:
        return (
            f"{use.size} region(s) with a known pressure, the fit on the strut pressure needs "
            f"{MIN_PRESSURE_FIT_REGIONS}"
        )
    rates = sign * d["pressure_rate_N_s"].to_numpy(dtype=float)
    within = _within_group_slope(speed[use], sign * values[use], p[use], rates[use], se[use])
    if isinstance(within, str):
        return within
    k, k_se, n_k, groups, dof = within
    p_ref = float(np.median(p[use]))
    corrected = d.copy()
    corrected["friction_N"] = values - sign * k * (p - p_ref)
    _, band, rate_fit = plateau_rate_fit(corrected)
    # a magnitude that still falls with speed on rates that grow with it alone is not taken
    # for a skew (``_falls_with_speed``): the plateau's median then, as ``friction_summary``
    if isinstance(rate_fit, PressureRateFit) and not _falls_with_speed(corrected, band, rate_fit):
        value = rate_fit.value
        p_mean = float(np.mean(p[band]))
        level_se = math.hypot(rate_fit.se, k_se * abs(p_mean - p_ref))
    else:
        med, med_se, n = _median_se(corrected["friction_N"].to_numpy(dtype=float)[band])
        value = med
        floor = float(np.sqrt(np.nanmean(se[band] ** 2) / n)) if n else math.nan
        level_se = max(med_se, floor) if math.isfinite(med_se) else floor
    return PressureFrictionFit(
        value,
        level_se,
        p_ref,
        k,
        k_se,
        n_k,
        groups,
        dof,
        float(p[use].min()),
        float(p[use].max()),
        rate_fit,
        band,
        int(rate_fit.n) if isinstance(rate_fit, PressureRateFit) else int(band.sum()),
    )


@dataclass(frozen=True)
class FrictionExplanation:
    """What one direction's friction levels, correlated with the pressure rate, are taken for
    (``explain_friction``): ``kind`` "pressure" (a friction that grows with the strut
    pressure, with or without a skew: ``pressure_fit``), "skew" (a timing skew alone:
    ``rate_fit``), "confounded" (one or the other, the run cannot tell), "falling" (a
    magnitude that falls as the rate grows, on rates that grow with the speed alone: a
    friction still falling with speed, or a load cell lagging the pressures) or "none"."""

    kind: str
    rate_fit: PressureRateFit | str
    pressure_fit: PressureFrictionFit | str
    fast: np.ndarray  # the rows in the dynamic level's speed band
    band: np.ndarray  # the plateau of the pressure-rate fit among them
    why: str  # for "confounded" and "skew": what decided it


def _pressure_slope_alone(d: pd.DataFrame, band: np.ndarray, sign: float) -> float:
    """The slope [N/Pa] of the plateau's |friction| on its regions' pressure alone: the k a
    friction growing with the pressure would need to explain the slope on the rate."""
    y = sign * d["friction_N"].to_numpy(dtype=float)[band]
    p = d["p_strut_mean_Pa"].to_numpy(dtype=float)[band]
    ok = np.isfinite(y) & np.isfinite(p)
    if ok.sum() < 2 or np.ptp(p[ok]) <= 0:
        return math.nan
    return float(np.polyfit(p[ok], y[ok], 1)[0])


def _rates_differ_at_one_speed(d: pd.DataFrame, band: np.ndarray) -> bool:
    """Whether two of the plateau's regions at one speed (within ``SPEED_GROUP_REL``) have
    pressure rates ``MIN_RATE_SPREAD`` apart (two accumulator selections: two spring
    stiffnesses), so that a slope on the rate is not a slope on the speed."""
    v = np.abs(d["velocity_m_s"].to_numpy(dtype=float))[band]
    r = np.abs(d["pressure_rate_N_s"].to_numpy(dtype=float))[band]
    ok = np.isfinite(v) & np.isfinite(r) & (r > 0)
    v, r = v[ok], r[ok]
    for i in range(v.size):
        same = np.abs(v - v[i]) <= SPEED_GROUP_REL * v[i]
        if same.sum() > 1 and r[same].max() >= MIN_RATE_SPREAD * r[same].min():
            return True
    return False


def _falls_with_speed(d: pd.DataFrame, band: np.ndarray, fit: PressureRateFit | str) -> bool:
    """The plateau's friction magnitude falls as its pressure rate grows (a negative slope in
    either direction: the rate's sign is the direction's), on rates that grow with the speed
    alone (``_rates_differ_at_one_speed`` false): what a friction still falling with speed
    gives (``FALLING_WORDS``), as well as a load cell lagging the pressures."""
    return (
        isinstance(fit, PressureRateFit)
        and fit.slope < 0
        and not _rates_differ_at_one_speed(d, band)
    )


#: the two readings of a "falling" plateau's level (the fastest regions', at zero pressure
#: rate) differ when they are this many standard errors of their difference apart (95 %)
FALLING_SIGMAS = 2.0
#: why a magnitude that falls with the pressure rate is not taken for a timing skew
FALLING_WORDS = (
    "on one accumulator selection the pressure rate grows with the speed alone, so a friction "
    "that still falls with speed (the tail of the stick-slip peak, thesis fig. 4.11) gives "
    "that slope as well as a load cell lagging the pressures; regions at one speed on two "
    "accumulator selections would tell them apart"
)


def _pressures_known(d: pd.DataFrame) -> bool:
    """Whether the rows carry any region's mean strut pressure (``p_strut_mean_Pa``)."""
    if "p_strut_mean_Pa" not in d.columns:
        return False
    return bool(np.isfinite(d["p_strut_mean_Pa"].to_numpy(dtype=float)).any())


def explain_friction(table: pd.DataFrame) -> dict[str, FrictionExplanation]:
    """Per direction of the friction rows, which explanation of friction that correlates with
    the pressure rate across regions the run supports; one rule for the summary
    (``friction_summary``) and the rows (``friction_skew``):

    * regions at one speed and different pressures give a pressure dependence
      (``pressure_friction_fit``): "pressure" (the friction is real; a skew only as far as the
      pressure-rate fit of the values less it finds one);
    * the pressure-rate fit (``plateau_rate_fit``) finds a skew, and either those regions rule
      out the slope on the pressure a friction would need to give it (the plateau's |friction|
      on its pressure alone, ``_pressure_slope_alone``), or the other direction's pressure-rate
      fit finds the same skew (within t·√(SE₁² + SE₂²)): "skew". A skew moves both directions'
      signed friction by one δ·rate; a friction that grows with the pressure makes the
      rebound's magnitude fall with its rate (the pressure falls as the rebound speed grows),
      the opposite sign of slope;
    * the pressure-rate fit finds a slope the run cannot attribute: "confounded" (rows
      without the regions' pressures, ``p_strut_mean_Pa`` all NaN, as tables made before
      they were kept: "skew", as they were judged then);
    * the magnitude falls as the rate grows, and no two regions at one speed have different
      rates (``_falls_with_speed``): "falling", a friction still falling with speed or a load
      cell lagging the pressures (a friction that grows with speed on one selection is taken
      with the skew: both give the Coulomb level at zero rate; one that falls has no level
      there);
    * else "none" (no slope: the rows stand as the compensation leaves them)."""
    out: dict[str, FrictionExplanation] = {}
    parts: dict[str, tuple[pd.DataFrame, np.ndarray, np.ndarray, Any, Any]] = {}
    for direction, sign in (("compression", 1.0), ("rebound", -1.0)):
        d = table[table["direction"] == direction]
        fast, band, rate_fit = plateau_rate_fit(d)
        pfit: PressureFrictionFit | str = (
            pressure_friction_fit(d, fast, sign)
            if _pressures_known(d)
            else "the regions' pressures are not known"
        )
        parts[direction] = (d, fast, band, rate_fit, pfit)
    for direction, other in (("compression", "rebound"), ("rebound", "compression")):
        d, fast, band, rate_fit, pfit = parts[direction]
        sign = 1.0 if direction == "compression" else -1.0
        other_fit = parts[other][3]
        kind, why = "none", ""
        if isinstance(pfit, PressureFrictionFit) and pfit.pressure_found():
            kind = "pressure"
        elif _pressures_known(d) and _falls_with_speed(d, band, rate_fit):
            kind, why = "falling", FALLING_WORDS
        elif isinstance(rate_fit, PressureRateFit) and rate_fit.skew_found():
            agree = (
                isinstance(other_fit, PressureRateFit)
                and other_fit.skew_found()
                and abs(other_fit.slope - rate_fit.slope)
                <= math.hypot(rate_fit.skew_limit(), other_fit.skew_limit())
            )
            known = _pressures_known(d)
            needed = _pressure_slope_alone(d, band, sign) if known else math.nan
            if not known:
                kind = "skew"  # rows from before the pressures were kept: not weighed
            elif isinstance(pfit, PressureFrictionFit) and pfit.excludes(needed):
                kind, why = (
                    "skew",
                    f"the regions at one speed and different pressures give "
                    f"{pfit.k_N_Pa * 1e6:.2g} ± {pfit.k_se_N_Pa * 1e6:.2g} N/MPa, which rules "
                    f"out the {needed * 1e6:.2g} N/MPa a friction growing with the pressure "
                    "would need",
                )
            elif agree:
                assert isinstance(other_fit, PressureRateFit)
                kind, why = (
                    "skew",
                    f"the {other} regions find the same skew ({other_fit.slope * 1e6:.0f} ± "
                    f"{other_fit.slope_se * 1e6:.0f} µs), which a friction growing with the "
                    "pressure would not give",
                )
            else:
                kind = "confounded"
                why = (
                    f"the regions at one speed and different pressures give "
                    f"{pfit.k_N_Pa * 1e6:.2g} ± {pfit.k_se_N_Pa * 1e6:.2g} N/MPa, which does "
                    f"not rule out the {needed * 1e6:.2g} N/MPa a friction growing with the "
                    "pressure would need"
                    if isinstance(pfit, PressureFrictionFit)
                    else f"no pressure dependence can be fitted apart from it: {pfit}"
                ) + (
                    f"; the {other} regions do not find the same skew"
                    + (
                        f" ({other_fit.slope * 1e6:.0f} ± {other_fit.slope_se * 1e6:.0f} µs)"
                        if isinstance(other_fit, PressureRateFit)
                        else f" ({other_fit})"
                    )
                )
        out[direction] = FrictionExplanation(kind, rate_fit, pfit, fast, band, why)
    return out


BREAKAWAY_COLUMNS = [
    "direction",
    "peak_N",
    "velocity_m_s",
    "onset",
    "static_N",
    "accel_m_s2",
    "resolved",
    "noise_bias_N",
    "pressure_rate_N_s",
]


def breakaway_peaks(
    friction: np.ndarray,
    regions: pd.DataFrame,
    velocity: np.ndarray,
    controlled: np.ndarray | None = None,
) -> pd.DataFrame:
    """The breakaway friction per direction from the onsets of motion (see ``friction_tables``).

    Onsets faster than ``BREAKAWAY_MAX_ACCEL_M_S2`` cannot show the peak through the sensors'
    low-passes; they are listed (``resolved`` False) but give no trace. Every other onset gives
    a trace of friction from ``BREAKAWAY_PRE_S`` before it to ``BREAKAWAY_POST_S`` after it
    (samples past ``BREAKAWAY_MAX_SPEED_M_S`` left out); spikes are left out of it
    (``_despike``: beyond ``OUTLIER_SIGMAS`` robust σ of its ``BREAKAWAY_MEDIAN_SAMPLES`` running
    median). Each onset's peak is the largest value, in the direction of motion, of its own
    trace's centred running mean over ``BREAKAWAY_MEAN_S`` (``_running_mean``): measured the
    same way on every breakaway, whatever the speed its stroke goes on to, and needing no
    alignment of one trace to another (traces aligned at onsets found from a differentiated,
    perhaps quantised displacement are off by several ms, and their sample-by-sample median
    flattened a 10 ms peak by a fifth). The static value is the median of the peaks and its
    standard error the scatter between them (``static_friction``): a stroke that disagrees
    shows in it. The running mean's maximum still lies above the friction by the maximum of
    the noise left in it, the more the flatter the peak (on a plateau with no stick-slip peak,
    a standard deviation or two of it): each peak has that expected excess taken off
    (``_noise_max_bias``, from the trace's noise and shape; ``noise_bias_N``), half of it in
    the standard error; the low-pass' overshoot is not fully averaged: a bias of the method of
    about 1 %, in the standard error too (``static_friction``). Returns one row per onset:
    ``direction``, ``peak_N`` (that onset's own peak, its noise's excess taken off),
    ``velocity_m_s`` at it, ``onset``
    (sample), ``static_N`` (the median of the direction's peaks, the same for every row of
    it), ``accel_m_s2`` and ``resolved``.
    """
    return breakaway_table(breakaway_traces(friction, regions, velocity, controlled))


@dataclass
class BreakawayTraces:
    """The onsets of motion before the regions (``breakaway_peaks``), gathered region by
    region (and block by block): those too fast to resolve, and the friction traces of the
    others; ``seen``: the onsets taken [samples of the run]."""

    too_fast: list[dict[str, Any]]
    #: direction -> (onset, the friction trace's running mean over ``BREAKAWAY_MEAN_S``, the
    #: velocity, the running mean's noise [N], its window [samples], p_strut·A through the same
    #: running mean times the rate [N/s per sample] or None without a pressure) per onset
    traces: dict[str, list[tuple[int, np.ndarray, np.ndarray, float, int, np.ndarray | None]]]
    seen: set[int]

    @classmethod
    def empty(cls) -> BreakawayTraces:
        return cls([], {"compression": [], "rebound": []}, set())


def breakaway_traces(
    friction: np.ndarray,
    regions: pd.DataFrame,
    velocity: np.ndarray,
    controlled: np.ndarray | None = None,
    *,
    into: BreakawayTraces | None = None,
    offset: int = 0,
    first_row: int = 0,
    pressure_force: np.ndarray | None = None,
) -> BreakawayTraces:
    """The onsets before ``regions`` and their traces (``breakaway_peaks``), added to ``into``;
    ``pressure_force``: p_strut·A_piston per sample [N], whose rate at each peak the table
    gives (``pressure_rate_N_s``: what a lag of the pressure behind the load cell moves the
    peak by, per second of lag; ``static_lag``).

    In blocks: the arrays are a block read with overlap, ``offset`` the run's sample number of
    its first row and ``first_row`` the first row whose values are the run's; a region whose
    onset search would reach before it (or before the run's start) is refused
    (``AnalysisError``): a block after the first must be read with ``BREAKAWAY_MAX_S`` and
    ``BREAKAWAY_PRE_S`` before its own rows.
    """
    out = into if into is not None else BreakawayTraces.empty()
    traces, too_fast, seen = out.traces, out.too_fast, out.seen
    n = friction.size
    ok = np.isfinite(velocity) & np.isfinite(friction)
    if controlled is not None:
        ok &= controlled
    bad_idx = np.nonzero(~ok)[0]
    for r in iter_rows(regions):
        a = int(r.start)
        sign = 1.0 if float(r.velocity_m_s) > 0 else -1.0
        if a + offset <= 0 or a >= n:
            continue
        rate = _rate_of(r)
        reach = a - int(BREAKAWAY_MAX_S * rate) - round(BREAKAWAY_PRE_S * rate)
        if offset and reach < first_row:
            raise AnalysisError(
                "the onset of motion before a region lies before the samples read for its "
                f"block (region at t = {float(r.t_start_s):.3f} s)",
                field="overlap_s",
                allowed=f">= {BREAKAWAY_MAX_S + BREAKAWAY_PRE_S:g} s",
            )
        lo = max(0, a - int(BREAKAWAY_MAX_S * rate))
        still = np.nonzero(~(sign * velocity[lo:a] > _still_of(r)))[0]
        if still.size == 0:
            continue  # no onset within reach: the region follows a long motion
        onset = lo + int(still[-1])
        pre = onset - round(BREAKAWAY_PRE_S * rate)
        post = onset + round(BREAKAWAY_POST_S * rate)
        if pre + offset < 0 or post > n or onset + offset in seen:
            continue
        k = np.searchsorted(bad_idx, pre)
        if k < bad_idx.size and bad_idx[k] < post:
            continue  # a gap, a NaN or the end of control inside the window
        seen.add(onset + offset)
        # the onset's acceleration, from the speed one window later (a lower bound once the
        # stroke cruises): too fast, and the sensors' low-passes flatten the peak
        accel = float(getattr(r, "accel_m_s2", math.nan))
        if not math.isfinite(accel):  # no commanded acceleration: estimated, a lower bound
            later = min(onset + round(BREAKAWAY_ACCEL_S * rate), n - 1)
            accel = abs(float(velocity[later])) / BREAKAWAY_ACCEL_S
        direction = "compression" if sign > 0 else "rebound"
        if not accel <= BREAKAWAY_MAX_ACCEL_M_S2:
            too_fast.append({"direction": direction, "onset": onset + offset, "accel_m_s2": accel})
            continue
        trace = _despike(friction[pre:post])
        vel = velocity[pre:post].copy()  # not a view: a block's array is not kept
        trace = np.where(sign * vel > BREAKAWAY_MAX_SPEED_M_S, np.nan, trace)
        width = max(1, round(BREAKAWAY_MEAN_S * rate))
        mean = _running_mean(trace, width)
        # the noise of the running mean: from its region (constant velocity: the friction
        # constant, what moves is noise) where long enough, and about the trace's own median;
        # the larger (a median over a few windows follows part of a filtered noise)
        cruise = friction[a : min(int(r.stop), a + REGION_NOISE_SAMPLES)]
        noise = float(np.nanmax([_trace_noise(mean, width), _region_noise(cruise, width)]))
        # p_strut·A through the same running mean: its rate at the peak is what a relative lag
        # of the pressure and the load cell moves the peak by per second of lag
        pa = (
            _running_mean(np.asarray(pressure_force[pre:post], dtype=float), width) * rate
            if pressure_force is not None
            else None
        )
        traces[direction].append((onset + offset, mean, vel, noise, width, pa))
    return out


def breakaway_table(gathered: BreakawayTraces | None) -> pd.DataFrame:
    """One row per onset (``breakaway_peaks``) from the traces of every region."""
    if gathered is None:
        return pd.DataFrame(columns=BREAKAWAY_COLUMNS)
    too_fast, traces = gathered.too_fast, gathered.traces
    rows: list[dict[str, Any]] = [
        {
            **r,
            "peak_N": math.nan,
            "velocity_m_s": math.nan,
            "static_N": math.nan,
            "resolved": False,
            "noise_bias_N": math.nan,
        }
        for r in too_fast
    ]
    for direction, items in traces.items():
        sign = 1.0 if direction == "compression" else -1.0
        own: list[dict[str, Any]] = []
        for onset, mean, vel, noise, k, pa in items:
            if not np.isfinite(mean).any():
                continue
            j = int(np.nanargmax(sign * mean))
            bias = _noise_max_bias(sign * mean, noise, k)
            # the rate of p_strut·A at the peak [N/s]: its running mean's difference over one
            # window either side (``pa`` is that mean times the rate, so per sample → per second)
            lo, hi = max(j - k, 0), min(j + k, len(mean) - 1)
            rate_at = float(pa[hi] - pa[lo]) / (hi - lo) if pa is not None and hi > lo else math.nan
            own.append(
                {
                    "direction": direction,
                    "peak_N": float(mean[j]) - sign * bias,
                    "velocity_m_s": float(vel[j]),
                    "onset": onset,
                    "accel_m_s2": math.nan,
                    "resolved": True,
                    "noise_bias_N": bias,
                    "pressure_rate_N_s": rate_at,
                }
            )
        static = static_friction(
            np.array([r["peak_N"] for r in own], dtype=float),
            np.array([r["noise_bias_N"] for r in own], dtype=float),
        )[0]
        rows += [{**r, "static_N": static} for r in own]
    return pd.DataFrame(rows, columns=BREAKAWAY_COLUMNS)


def static_friction(
    peaks: np.ndarray, noise_bias: np.ndarray | None = None
) -> tuple[float, float, int]:
    """(static friction [N], its standard error [N], n) from breakaway peaks [N, signed] of one
    direction (``breakaway_peaks``, their noise's maximum taken off): their median, and the
    median's standard error from their scatter (``_median_se``: at least the standard
    deviation's for a few), so that breakaways that disagree more than their noise widen it,
    with the method's bias (``BREAKAWAY_BIAS_REL`` of the value) and half the median noise
    correction (``noise_bias``, per peak: ``_noise_max_bias``) added in quadrature. ``rigctl
    analyze`` and ``rigctl identify`` (over the runs' breakaways together) both take it from
    here."""
    value, se, n = _median_se(np.asarray(peaks, dtype=float))
    bias = np.asarray(noise_bias if noise_bias is not None else [], dtype=float)
    half = 0.5 * float(np.median(bias[np.isfinite(bias)])) if np.isfinite(bias).any() else 0.0
    return value, math.sqrt(se**2 + (BREAKAWAY_BIAS_REL * value) ** 2 + half**2), n


#: noise draws behind the expected bias of a breakaway's largest value (``_noise_max_bias``:
#: its standard error is under 5 % of the bias with 400)
BIAS_DRAWS = 400


#: the noise of a breakaway trace's running mean is what is left of it about its running median
#: over this many running-mean windows (short against a peak of 10 ms or more, long against
#: the noise)
NOISE_MEDIAN_WINDOWS = 5


#: the region's noise is measured over at most this many of its first samples
REGION_NOISE_SAMPLES = 4000


def _region_noise(friction: np.ndarray, width: int) -> float:
    """The standard deviation [N] of the running mean (``width`` samples) of a region's friction
    about its least-squares line; NaN with fewer than 20 windows of finite samples."""
    y = _running_mean(_despike(friction), width)
    y = y[np.isfinite(y)]
    if y.size < 20 * width:
        return math.nan
    # fv's line fit gives the residuals' rms; n − 2 degrees of freedom
    return _line_fit(y)[1] * math.sqrt(y.size / (y.size - 2))


def _trace_noise(mean: np.ndarray, width: int) -> float:
    """The standard deviation [N] of a breakaway trace's running mean (``width`` samples) about
    its running median over ``NOISE_MEDIAN_WINDOWS`` windows: 1.4826·MAD of the residual (the
    few samples of a sharp peak's top that the median cuts off do not move it); NaN with fewer
    than 3 windows' worth of finite samples."""
    y = mean[np.isfinite(mean)]
    size = NOISE_MEDIAN_WINDOWS * width
    if y.size < max(3 * width, 5):
        return math.nan
    r = y - median_filter(y, size=max(size, 3), mode="nearest")
    return 1.4826 * float(np.median(np.abs(r - np.median(r))))


def _smooth_shape(y: np.ndarray, k: int) -> np.ndarray:
    """``y`` without its noise, its peak kept: the least-squares parabola through each
    ``NOISE_MEDIAN_WINDOWS`` windows of ``k`` samples (Savitzky–Golay, order 2; a median over
    as many cuts the top off a peak), the ends as they are."""
    from rigctl.analysis.conditioning import savgol_coeffs

    width = max(NOISE_MEDIAN_WINDOWS * k, 5) | 1
    if y.size < width:
        return y.copy()
    out = y.copy()
    half = width // 2
    out[half : y.size - half] = np.convolve(y, savgol_coeffs(width, 2), mode="valid")
    return out


def _noise_max_bias(trace: np.ndarray, noise: float, k: int) -> float:
    """How far above the friction the largest value of a noisy trace lies, expected [N].

    For the trace's shape without its noise (``_smooth_shape``), one value per window of ``k``
    samples (independent): the mean over ``BIAS_DRAWS`` draws of the largest of shape + normal
    noise of the trace's standard deviation, less the shape's largest. On a flat plateau every
    window competes and the maximum is mostly noise; a sharp peak well above the noise has few
    competitors and almost no bias. ``trace`` is signed so that the peak is its maximum; 0 when
    the noise is unknown. The draws are seeded: the same trace gives the same value."""
    finite = trace[np.isfinite(trace)]
    if finite.size < 3 or not math.isfinite(noise) or not noise > 0:
        return 0.0
    shape = _smooth_shape(finite, k)[::k]
    draws = np.random.default_rng(0).normal(0.0, noise, (BIAS_DRAWS, shape.size))
    return max(0.0, float(np.mean(np.max(shape + draws, axis=1))) - float(shape.max()))


def _running_mean(y: np.ndarray, k: int) -> np.ndarray:
    """Centred running mean of ``y`` over ``k`` samples, of the finite ones; NaN where fewer
    than half of a window's samples are finite (a spike left out, the end of the trace)."""
    if k <= 1:
        return y.copy()
    ok = np.isfinite(y)
    kernel = np.ones(k)
    total = np.convolve(np.where(ok, y, 0.0), kernel, mode="same")
    count = np.convolve(ok.astype(float), kernel, mode="same")
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count >= 0.5 * k, total / count, np.nan)


def _despike(y: np.ndarray) -> np.ndarray:
    """``y`` with the samples beyond OUTLIER_SIGMAS robust σ of its running median set to NaN."""
    if y.size < BREAKAWAY_MEDIAN_SAMPLES or not np.isfinite(y).all():
        return y.copy()
    r = y - median_filter(y, size=BREAKAWAY_MEDIAN_SAMPLES, mode="nearest")
    sigma = 1.4826 * float(np.median(np.abs(r)))
    if not sigma > 0:
        return y.copy()
    return np.where(np.abs(r) > OUTLIER_SIGMAS * sigma, np.nan, y)


def _rate_of(region: Any) -> float:
    span = float(region.t_end_s) - float(region.t_start_s)
    return (int(region.n_samples) - 1) / span if span > 0 else 1.0


def _still_of(region: Any) -> float:
    """Standstill threshold [m/s] for the onset before a region: ``BREAKAWAY_STILL_M_S``, the
    same for every region, or half the region's speed where that is lower (a region slower
    than 1 mm/s)."""
    return min(BREAKAWAY_STILL_M_S, 0.5 * abs(float(region.velocity_m_s)))


def speed_groups(speed: np.ndarray, rel: float) -> list[np.ndarray]:
    """The indices of ``speed`` (finite, ≥ 0) in groups of one test speed, slowest first: sorted,
    a speed at most ``rel`` above its group's slowest joins the group, else starts the next (the
    repeats of one commanded speed, or the pieces of one stroke, measure a few µm/s apart)."""
    order = np.argsort(speed, kind="stable")
    groups: list[list[int]] = []
    for i in order.tolist():
        if groups and speed[i] <= speed[groups[-1][0]] * (1.0 + rel):
            groups[-1].append(i)
        else:
            groups.append([i])
    return [np.asarray(g, dtype=np.int64) for g in groups]


def _friction_plateau(speed: np.ndarray, values: np.ndarray, candidate: np.ndarray) -> np.ndarray:
    """The regions of the speed groups (``SPEED_GROUP_REL``) whose median |friction| lies within
    ``FRICTION_PLATEAU_N`` of the lowest group's: the dynamic level's plateau."""
    out = np.zeros(speed.size, dtype=bool)
    idx = np.nonzero(candidate & np.isfinite(values))[0]
    if idx.size == 0:
        return out
    groups = [idx[g] for g in speed_groups(speed[idx], SPEED_GROUP_REL)]
    level = [float(np.median(np.abs(values[g]))) for g in groups]
    low = min(level)
    for g, lv in zip(groups, level, strict=True):
        if lv <= low + FRICTION_PLATEAU_N:
            out[g] = True
    return out


def _rate_plateau(
    speed: np.ndarray, values: np.ndarray, rates: np.ndarray, candidate: np.ndarray
) -> np.ndarray:
    """The plateau (``_friction_plateau``) judged on the friction less its pressure-rate
    error: the error lifts the regions of a large rate (a fast stroke on the small
    accumulator: +3 N at 100 kN/s on the simulated bench) by more than ``FRICTION_PLATEAU_N``
    above those of a small one at the same speed, and the plain plateau would keep only the
    latter. The slope is fitted (``pressure_rate_fit``) over the candidates as fast as the
    plain plateau's slowest group or faster (past the stick-slip decay, which falls with
    speed); the plateau of the values less slope·rate is taken where the fit on it is
    determined, else the plain one."""
    plain = _friction_plateau(speed, values, candidate) & np.isfinite(values)
    if not plain.any():
        return plain
    past = candidate & np.isfinite(values)
    past &= speed >= float(speed[plain].min()) * (1.0 - SPEED_GROUP_REL)
    first = pressure_rate_fit(values[past], rates[past])
    if not isinstance(first, PressureRateFit):
        return plain
    corrected = _friction_plateau(speed, values - first.slope * rates, candidate)
    corrected &= np.isfinite(values)
    if isinstance(pressure_rate_fit(values[corrected], rates[corrected]), PressureRateFit):
        return corrected
    return plain


#: below this many values the spread behind a median's standard error is the larger of the
#: MAD's and the standard deviation's: the MAD of a few values understates it (of three, it is
#: the smaller of the two distances from the middle one, 0 when two agree)
MAD_MIN_N = 10


def _median_se(values: np.ndarray) -> tuple[float, float, int]:
    """(median, its standard error 1.2533·σ/√n, n) of the finite values; σ is 1.4826·MAD,
    or for fewer than ``MAD_MIN_N`` values the larger of that and the standard deviation."""
    v = values[np.isfinite(values)]
    if v.size == 0:
        return math.nan, math.nan, 0
    med = float(np.median(v))
    if v.size < 2:
        return med, math.nan, 1
    mad = 1.4826 * float(np.median(np.abs(v - med)))
    sd = mad if mad > 0 else float(np.std(v, ddof=1))
    if v.size < MAD_MIN_N:
        sd = max(mad, float(np.std(v, ddof=1)))
    return med, 1.2533 * sd / math.sqrt(v.size), int(v.size)


def _lag_error_N(t: np.ndarray, hydraulic_force: np.ndarray) -> float:
    """How far a lag of ``UNALIGNED_LAG_BOUND_S`` moves ``load cell − hydraulic_force`` [N]: the
    fitted slope of the hydraulic force over the region [N/s] times the lag (NaN: unknown)."""
    ok = np.isfinite(t) & np.isfinite(hydraulic_force)
    if ok.sum() < 3 or np.ptp(t[ok]) <= 0:
        return math.nan
    slope = np.polyfit(t[ok] - t[ok][0], hydraulic_force[ok], 1)[0]
    return abs(float(slope)) * UNALIGNED_LAG_BOUND_S


def _line_slopes(t: np.ndarray, y: np.ndarray, starts: np.ndarray, stops: np.ndarray) -> np.ndarray:
    """Least-squares slope dy/dt over every range [start, stop) at once, where both are finite
    (closed form, two passes: equal to ``np.polyfit``'s to rounding); NaN with fewer than 3
    such samples. Of the hydraulic force p_strut·A: the region's pressure rate [N/s], whose
    product with a lag of ``UNALIGNED_LAG_BOUND_S`` is ``_lag_error_N``."""
    from rigctl.analysis._robust import line_slopes

    if len(starts) == 0:
        return np.zeros(0)
    return np.asarray(
        line_slopes(
            np.ascontiguousarray(t, dtype=np.float64),
            np.ascontiguousarray(y, dtype=np.float64),
            np.asarray(starts, dtype=np.int64),
            np.asarray(stops, dtype=np.int64),
        ),
        dtype=float,
    )


def _friction_status(
    value: float, se: float, n: int, what: str, least: int = MIN_FRICTION_COUNT
) -> str:
    if n == 0 or not math.isfinite(value):
        return f"no {what}"
    if n < least:
        return f"too few: {n} {what}(s) < {least}"
    if not se <= MAX_FRICTION_SE_N:
        return f"uncertain (standard error {se:.3g} N > {MAX_FRICTION_SE_N:g} N)"
    return "ok"


def _kept_std(y: np.ndarray) -> float:
    est = robust_mean(y)
    r = y[np.isfinite(y)] - est.value
    sd = 1.4826 * float(np.median(np.abs(r))) if r.size else math.nan
    return sd


def dynamic_friction(summary: pd.DataFrame) -> dict[str, float]:
    """direction -> dynamic friction [N] (signed) where known."""
    out: dict[str, float] = {}
    for r in iter_rows(summary):
        value = float(r.dynamic_N)
        if math.isfinite(value):
            out[str(r.direction)] = value
    return out


def _accs(ch: ChannelView, a: int) -> str:
    return accumulator_label(bool(ch.valve1[a]), bool(ch.valve2[a]))


# --- spring ------------------------------------------------------------------------------------

#: regions at or below this speed [m/s] are quasi-static: damping and gas heating are small
#: (thesis 4.4: "operating the actuator at a very low velocity")
SPRING_MAX_SPEED_M_S = 0.02
#: ... and so are regions measured up to this fraction above it: a stroke commanded at the
#: limit measures a hair either side of it (servo error, the velocity fit's noise: 1e-7 m/s
#: on 0.02 m/s), so a strict cut kept or dropped the same stroke by noise. 1 % is far above
#: that scatter and far below the next test speed (damping and gas heating change by per cent
#: only over tens of per cent of speed)
SPRING_SPEED_TOLERANCE = 0.01
#: displacement bin of the spring table [m]
SPRING_BIN_M = 2e-3
#: room for the bin numbers of one (selection, direction, speed) in the combined integer key
_BIN_SPAN = 1 << 32
#: resolution [m/s] of the stroke speed a spring bin is keyed by: the bins of strokes at
#: different speeds are never pooled, because a gas spring's force at one displacement depends
#: on how fast it got there (heat exchange with the wall, thermal time constant τ: slow strokes
#: are near isothermal, fast ones near adiabatic, up to γ = 1.4 times stiffer). 1 µm/s: far
#: below any test speed's spacing, far above the rounding of a nominal speed
SPRING_SPEED_STEP_M_S = 1e-6

SPRING_COLUMNS = [
    "accumulators",
    "direction",
    "displacement_m",
    "n_samples",
    "spring_force_N",
    "spring_force_std_N",
    "spring_force_se_N",
    "n_used",
    "n_rejected",
    "n_effective",
    "status",
    "loadcell_force_N",
    "model_isothermal_N",
    "model_energy_N",
    "speed_m_s",
]


def spring_table(
    samples: pd.DataFrame,
    regions: pd.DataFrame,
    piston_area_m2: float,
    model_spring_force: np.ndarray | None = None,
    isothermal: Mapping[str, Any] | None = None,
) -> tuple[pd.DataFrame, list[Finding]]:
    """Spring force against displacement from the slow regions, per accumulator selection.

    ``spring_force_N`` = p_acc,oil · A_piston of the connected accumulator(s) (the gas-spring term
    of eq. 4.20); ``loadcell_force_N`` = the load cell in the same bin (spring + friction + the
    little damping of a slow stroke, so compression lies above and rebound below the spring).
    ``model_energy_N``: the reference model's gas-spring force at the same samples, the model
    driven by the measured displacement (energy equation, eq. 4.13) when ``model_spring_force`` is
    given; ``model_isothermal_N``: ``isothermal[accumulators](displacement)`` (a callable) when
    given. Bins of ``SPRING_BIN_M``, per stroke speed ``speed_m_s`` (the segment's nominal
    speed when recorded, else that of its group of measured speeds, ``spring_speed_steps``, to
    ``SPRING_SPEED_STEP_M_S``): strokes
    at different speeds are different curves (the gas' heat exchange), never one bin. Locked
    strut ("none"): only the load cell.

    Per bin, the spring force is the mean of the samples left after the outlier rule of
    ``fv.robust_mean`` (residuals about the bin's least-squares line in displacement beyond
    ``OUTLIER_SIGMAS`` robust σ, counted in ``n_rejected``); ``spring_force_se_N`` is the
    standard error of the line at the bin's mean displacement, with the AR(1) effective sample
    size of the residuals (``n_effective``); ``status`` as for an F–V point.

    A run read in blocks gets the same table, to the bit, from ``analysis.spring_stream``.
    """
    slow = spring_regions(regions)
    if len(slow) == 0:
        return pd.DataFrame(columns=SPRING_COLUMNS), spring_empty_findings(len(regions))
    keys, xs, springs, loads, models, crossed, _ = spring_samples(
        samples, slow, piston_area_m2, model_spring_force
    )
    from rigctl.analysis import _robust

    uniq, inv = _unique_inverse(keys, _BIN_SPAN)
    count = np.bincount(inv)

    def mean(values: np.ndarray) -> np.ndarray:
        return finite_mean(*_robust.finite_sums(inv, values, uniq.size))

    stats = _bin_line_stats(inv, uniq.size, xs, springs)
    regions_per_bin = np.bincount(np.searchsorted(uniq, crossed), minlength=uniq.size)
    table, findings = spring_frame(
        uniq, count, mean(xs), stats, mean(loads), mean(models), isothermal, regions_per_bin
    )
    return table, spring_tolerance_findings(*spring_over_limit(slow)) + findings


#: the columns of the per-stroke spring bins (``spring_strokes``): one row per slow region
#: ("stroke") and displacement bin
SPRING_STROKE_COLUMNS = [
    "accumulators",
    "direction",
    "speed_m_s",
    "stroke",
    "displacement_m",
    "spring_force_N",
    "spring_force_se_N",
    "n_used",
    "n_effective",
    "force_source",
]
#: a per-stroke spring bin's force from the load cell (no accumulator pressure recorded): the
#: stroke's damping and friction in it, which its own intercept takes
SPRING_FROM_LOAD_CELL = "load cell"


def spring_strokes(
    samples: pd.DataFrame, regions: pd.DataFrame, piston_area_m2: float, first_stroke: int = 0
) -> pd.DataFrame:
    """The spring table's bins kept apart per stroke: for each slow region (``spring_regions``,
    numbered from ``first_stroke`` in region order) and each ``SPRING_BIN_M`` bin it crosses,
    the same figures as ``spring_table``'s (``_bin_line_stats``: mean spring force after the
    outlier rule about the bin's line, its standard error with the AR(1) effective size of the
    residuals) from that stroke's samples alone.

    Why: strokes of one selection, speed and direction need not lie on one curve. The gas'
    temperature at a displacement depends on the stroke's thermal history (what the gas did in
    the last few τ: an approach, a dwell, the stroke before), so two repeats of one slow stroke
    can differ by tens of N at every displacement (an independent bench: 47 N at −20 mm, τ 5 s,
    1 s dwell) while each has a well-determined slope. A pooled bin's residuals are then one
    offset per stroke (lag-1 ρ near 1, a few effective samples: "too few samples", rightly
    for a pooled mean), and the spring rate (``headline.spring_rates``) is fitted per stroke
    from these bins instead, each stroke with its own intercept.

    Each stroke's bins depend on its own samples only, so a run read in blocks (each region in
    one block) gets the same rows, to the bit (``spring_stream``)."""
    slow = spring_regions(regions)
    if not len(slow):
        return pd.DataFrame(columns=SPRING_STROKE_COLUMNS)
    keys, xs, springs, loads, _, _, stroke = spring_samples(samples, slow, piston_area_m2, None)
    from rigctl.analysis import _robust

    names = SPRING_SELECTIONS
    if not keys.size:
        return pd.DataFrame(columns=SPRING_STROKE_COLUMNS)
    # a stroke with an accumulator connected but no pressure of it recorded: its load cell,
    # whose damping and friction are constant over a constant-velocity stroke, so the stroke's
    # own intercept takes them and its slope is the spring's (``headline.spring_rates``
    # fits each stroke with its own intercept); not the locked strut's ("none": the oil's)
    selection = ((keys // _BIN_SPAN) % (2 * len(names))) // 2
    has_gas = np.bincount(stroke, weights=np.isfinite(springs), minlength=int(stroke.max()) + 1)
    from_load = (has_gas[stroke] == 0) & (selection != names.index("none"))
    springs = np.where(from_load, loads, springs)
    # the bins of every stroke at once, numbered in (stroke, key) order: a bin holds samples of
    # one stroke only, so its sums, median and neighbour pairs are those of the stroke alone
    order = np.lexsort((keys, stroke))
    sorted_keys, sorted_strokes = keys[order], stroke[order]
    new = np.ones(order.size, dtype=bool)
    new[1:] = (sorted_keys[1:] != sorted_keys[:-1]) | (sorted_strokes[1:] != sorted_strokes[:-1])
    inv = np.empty(order.size, dtype=np.int64)
    inv[order] = np.cumsum(new) - 1
    uniq, strokes_of = sorted_keys[new], sorted_strokes[new]
    mean_y, _, se, n_used, _, n_eff = _bin_line_stats(inv, uniq.size, xs, springs)
    load_bin = np.bincount(inv, weights=from_load, minlength=uniq.size) > 0
    n_x, sum_x = _robust.finite_sums(inv, xs, uniq.size)
    group = uniq // _BIN_SPAN
    sel_dir = group % (2 * len(names))
    table = pd.DataFrame(
        {
            "accumulators": [names[q // 2] for q in sel_dir],
            "direction": np.where(sel_dir % 2 == 0, "compression", "rebound"),
            "speed_m_s": (group // (2 * len(names))) * SPRING_SPEED_STEP_M_S,
            "stroke": first_stroke + strokes_of.astype(np.int64),
            "displacement_m": finite_mean(n_x, sum_x),
            "spring_force_N": mean_y,
            "spring_force_se_N": se,
            "n_used": n_used,
            "n_effective": n_eff,
            "force_source": np.where(load_bin, SPRING_FROM_LOAD_CELL, "pressure"),
        }
    )
    return table[SPRING_STROKE_COLUMNS]


def spring_regions(regions: pd.DataFrame) -> pd.DataFrame:
    """The quasi-static regions the spring table is made of: measured |velocity| at most
    ``SPRING_MAX_SPEED_M_S`` · (1 + ``SPRING_SPEED_TOLERANCE``)."""
    if not len(regions):
        return regions
    limit = SPRING_MAX_SPEED_M_S * (1.0 + SPRING_SPEED_TOLERANCE)
    return regions[np.abs(regions["velocity_m_s"]) <= limit]


def spring_speed_words() -> str:
    """The quasi-static rule in words, for findings."""
    return (
        f"|measured velocity| <= {SPRING_MAX_SPEED_M_S * 1e3:g} mm/s (within "
        f"{SPRING_SPEED_TOLERANCE:.0%}: up to "
        f"{SPRING_MAX_SPEED_M_S * (1.0 + SPRING_SPEED_TOLERANCE) * 1e3:.4g} mm/s)"
    )


def spring_empty_findings(n_regions: int) -> list[Finding]:
    """What the spring table says when no region is slow enough (``n_regions`` found)."""
    if not n_regions:
        return []
    return [Finding("info", "spring", f"no region with {spring_speed_words()}: no spring curve")]


def spring_tolerance_findings(n_over: int, fastest_m_s: float) -> list[Finding]:
    """Which regions the tolerance let in: ``n_over`` slow regions measured above
    ``SPRING_MAX_SPEED_M_S``, the fastest at ``fastest_m_s`` [m/s] (none: no finding)."""
    if n_over <= 0:
        return []
    return [
        Finding(
            "info",
            "spring",
            f"{n_over} region(s) measured above {SPRING_MAX_SPEED_M_S * 1e3:g} mm/s (the "
            f"fastest at {fastest_m_s * 1e3:.7g} mm/s) used for the spring curve: quasi-static "
            f"is {spring_speed_words()}, as a stroke commanded at the limit measures a hair "
            "either side of it",
        )
    ]


def spring_over_limit(slow: pd.DataFrame) -> tuple[int, float]:
    """(count, fastest |velocity|) of the slow regions above ``SPRING_MAX_SPEED_M_S``."""
    speed = np.abs(slow["velocity_m_s"].to_numpy(dtype=float))
    over = speed[speed > SPRING_MAX_SPEED_M_S]
    return int(over.size), float(over.max()) if over.size else math.nan


def spring_samples(
    samples: pd.DataFrame,
    slow: pd.DataFrame,
    piston_area_m2: float,
    model_spring_force: np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The samples of the ``slow`` regions with a displacement, in region and sample order:
    (bin key, displacement, spring force, load cell, model spring force or NaN), the bin
    keys each region crosses, once per region (how many regions a bin's samples come from),
    and each sample's region (its row number in ``slow``).
    The key is one integer per (speed, selection, direction, bin): ``((speed·4 + selection)·2
    + direction)·_BIN_SPAN + bin + _BIN_SPAN/2``, speed in steps of ``SPRING_SPEED_STEP_M_S``."""
    ch = ChannelView.of(samples)
    names = SPRING_SELECTIONS
    keys, xs, springs, loads, models, crossed, stroke = [], [], [], [], [], [], []
    steps = spring_speed_steps(slow)
    for k, (r, step) in enumerate(zip(iter_rows(slow), steps.tolist(), strict=True)):
        a, b = int(r.start), int(r.stop)
        down = downstream_pressure(ch, a, b)
        x = ch.displacement[a:b]
        ok = np.isfinite(x)
        sel = names.index(_accs(ch, a))
        direction = 0 if r.direction == "compression" else 1
        bins = np.round(x[ok] / SPRING_BIN_M).astype(np.int64)
        group = (step * len(names) + sel) * 2 + direction
        keys.append(group * _BIN_SPAN + bins + _BIN_SPAN // 2)
        crossed.append(np.unique(keys[-1]))
        xs.append(x[ok])
        stroke.append(np.full(int(ok.sum()), k, np.int64))
        springs.append((down.values * piston_area_m2)[ok])
        loads.append(ch.force[a:b][ok])
        models.append(
            model_spring_force[a:b][ok]
            if model_spring_force is not None
            else np.full(ok.sum(), np.nan)
        )
    if not keys:
        empty = np.zeros(0)
        none = np.zeros(0, np.int64)
        return none, empty, empty, empty, empty, none, none
    return (
        np.concatenate(keys),
        np.concatenate(xs),
        np.concatenate(springs),
        np.concatenate(loads),
        np.concatenate(models),
        np.concatenate(crossed),
        np.concatenate(stroke),
    )


#: a spring bin's residuals are "autocorrelated" in its status' words from this lag-1 ρ on:
#: n_eff is then at most a ninth of the samples (n·(1 − ρ)/(1 + ρ), ρ = 0.8)
STRONG_AUTOCORRELATION = 0.8
#: the accumulator selections in the order of the spring table's bin keys
SPRING_SELECTIONS = ("1", "2", "both", "none")


def spring_speed_steps(slow: pd.DataFrame) -> np.ndarray:
    """Each region's stroke speed in steps of ``SPRING_SPEED_STEP_M_S``: |nominal velocity| of
    its segment when recorded (the strokes of one test speed share it exactly); else one speed
    per group of measured speeds that agree within ``SPEED_GROUP_REL``: the regions sorted by
    |measured mean velocity|, a group starting where a speed lies more than that fraction above
    its group's slowest, and every region of a group keyed by the group's median speed. Without
    markers one stroke cut into pieces by lost samples, or a test speed repeated, measures a few
    µm/s differently each time (19.991-20.002 mm/s for one 20 mm/s test): as its own speed each
    piece would make its own spring curve, with a stroke time of the piece, not of the stroke."""
    n = len(slow)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    nominal = (
        np.abs(pd.to_numeric(slow["nominal_velocity_m_s"], errors="coerce").to_numpy(dtype=float))
        if "nominal_velocity_m_s" in slow.columns
        else np.full(n, np.nan)
    )
    measured = np.abs(slow["velocity_m_s"].to_numpy(dtype=float))
    has_nominal = np.isfinite(nominal) & (nominal > 0)
    speed = np.where(has_nominal, nominal, measured)
    free = np.nonzero(~has_nominal & np.isfinite(measured))[0]
    for group in speed_groups(measured[free], SPEED_GROUP_REL):
        members = free[group]
        speed[members] = float(np.median(measured[members]))
    return np.round(speed / SPRING_SPEED_STEP_M_S).astype(np.int64)


def too_few_samples_status(n_used: float, n_eff: float, n_regions: int) -> str:
    """Why a spring bin has too few samples, in words. Its standard error counts the kept
    samples as n_eff = n·(1 − ρ)/(1 + ρ) independent ones (ρ the lag-1 autocorrelation of the
    residuals about the bin's line, in sample order: ``bin_line_finish``), so ρ follows from
    n and n_eff: ρ = (n − n_eff)/(n + n_eff). A bin crossed by a few strokes whose forces
    differ from stroke to stroke (the gas' temperature, the charge) has residuals that are one
    offset per stroke, ρ near 1 and n_eff of the order of the strokes, and so has a bin whose
    force wavers slower than the bin is crossed; a bin of a few samples (the stroke's ends)
    has a small n. ``n_regions`` counts slow regions: a stroke cut by lost samples counts once
    per piece."""
    rho = (n_used - n_eff) / (n_used + n_eff) if n_used + n_eff > 0 else 0.0
    crossed = f"crossed by {n_regions} stroke{'s' if n_regions != 1 else ''}"
    why = (
        f"its residuals are autocorrelated (lag-1 ρ = {rho:.2f}: they change slowly, an "
        f"offset between strokes or a slow wave, not from sample to sample), {crossed}"
        if rho >= STRONG_AUTOCORRELATION
        else crossed
    )
    eff = below_limit_words(n_eff, MIN_EFFECTIVE_SAMPLES, decimals=1)
    return f"too few samples ({eff} effective of {n_used:.0f} < {MIN_EFFECTIVE_SAMPLES:g}: {why})"


def finite_mean(n: np.ndarray, total: np.ndarray) -> np.ndarray:
    """Per bin: the mean of the finite values from their count and sum (NaN without one)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        m = total / n
    return np.where(n > 0, m, np.nan)


def spring_frame(
    uniq: np.ndarray,
    count: np.ndarray,
    x_mean: np.ndarray,
    stats: tuple[np.ndarray, ...],
    load_mean: np.ndarray,
    model_mean: np.ndarray,
    isothermal: Mapping[str, Any] | None,
    regions_per_bin: np.ndarray,
) -> tuple[pd.DataFrame, list[Finding]]:
    """The spring table of bins ``uniq`` (sorted keys) from their per-bin figures;
    ``regions_per_bin``: how many slow regions each bin's samples come from."""
    findings: list[Finding] = []
    names = SPRING_SELECTIONS
    spring_mean, spring_std, spring_se, n_used, n_rejected, n_eff = stats
    limit = np.maximum(MAX_REL_SE * np.abs(spring_mean), MAX_ABS_SE_N)
    status = np.where(
        ~np.isfinite(spring_mean),
        "no value",
        np.where(
            n_eff < MIN_EFFECTIVE_SAMPLES,
            "too few samples",
            np.where(spring_se <= limit, "ok", "uncertain"),
        ),
    ).astype(object)
    few = np.nonzero(status == "too few samples")[0]
    status[few] = [
        too_few_samples_status(float(n_used[i]), float(n_eff[i]), int(regions_per_bin[i]))
        for i in few
    ]
    group = uniq // _BIN_SPAN
    sel_dir = group % (2 * len(names))
    table = pd.DataFrame(
        {
            "accumulators": [names[k // 2] for k in sel_dir],
            "direction": np.where(sel_dir % 2 == 0, "compression", "rebound"),
            "displacement_m": x_mean,
            "n_samples": count,
            "spring_force_N": spring_mean,
            "spring_force_std_N": spring_std,
            "spring_force_se_N": spring_se,
            "n_used": n_used,
            "n_rejected": n_rejected,
            "n_effective": n_eff,
            "status": status,
            "loadcell_force_N": load_mean,
            "model_energy_N": model_mean,
            "speed_m_s": (group // (2 * len(names))) * SPRING_SPEED_STEP_M_S,
        }
    )
    iso = np.full(len(table), np.nan)
    if isothermal:
        for accs, fn in isothermal.items():
            m = (table["accumulators"] == accs).to_numpy()
            if m.any():
                iso[m] = np.asarray(fn(table.loc[m, "displacement_m"].to_numpy()), dtype=float)
    table["model_isothermal_N"] = iso
    if table["spring_force_N"].isna().all():
        findings.append(
            Finding(
                "warning",
                "spring",
                "accumulator pressures missing: no spring force (the connected "
                "accumulator's pressure × the piston area); the spring rates are the load "
                "cell's slope stroke by stroke, each stroke's intercept taking its damping and "
                "friction (spring_rate.csv force_source; a friction that grows with the "
                "pressure adds to the slope); spring.csv's loadcell_force_N is the whole strut "
                "force",
            )
        )
    return table[SPRING_COLUMNS], findings


def _unique_inverse(key: np.ndarray, span: int) -> tuple[np.ndarray, np.ndarray]:
    """``np.unique(key, return_inverse=True)`` of keys ``group·span + rest`` (0 <= rest <
    span) with few groups and rests in a narrow range, without a sort: each key's place in the
    (group, rest) grid counted, the present places numbered in order (the keys' order)."""
    if key.size == 0:
        return np.unique(key, return_inverse=True)
    # the groups (far apart: they carry the stroke speed) numbered densely, in order, by hash
    group_code, groups = pd.factorize(key // span, sort=True)
    group_code = np.asarray(group_code, dtype=np.int64)
    groups = np.asarray(groups, dtype=np.int64)
    rest = key - groups[group_code] * span
    r0 = int(rest.min())
    width = int(rest.max()) - r0 + 1
    cells = groups.size * width
    if cells > 4 * key.size + 1_000_000:  # sparse keys: the sort is the cheaper
        return np.unique(key, return_inverse=True)
    code = group_code * width + (rest - r0)
    present = np.bincount(code, minlength=cells) > 0
    rank = np.cumsum(present) - 1
    cell = np.nonzero(present)[0]
    return groups[cell // width] * span + cell % width + r0, rank[code]


def bin_line(
    n: np.ndarray, sx: np.ndarray, sy: np.ndarray, sxx: np.ndarray, sxy: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per bin: (mean x, mean y, slope) of the least-squares line from its sums."""
    with np.errstate(invalid="ignore", divide="ignore"):
        mx, my = sx / n, sy / n
        dxx = sxx - n * mx * mx
        slope = np.where(dxx > 0, (sxy - n * mx * my) / dxx, 0.0)
    return mx, my, slope


def bin_keep(good: np.ndarray, resid: np.ndarray, sigma_of_sample: np.ndarray) -> np.ndarray:
    """The samples the outlier rule keeps: good, and within ``OUTLIER_SIGMAS`` robust σ of
    their bin's line (``sigma_of_sample``: the σ of each sample's bin)."""
    keep = good & ~(np.abs(np.nan_to_num(resid)) > OUTLIER_SIGMAS * sigma_of_sample)
    keep &= good
    return keep


def bin_line_finish(
    n: np.ndarray, my: np.ndarray, ss: np.ndarray, lag: np.ndarray, rejected: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``_bin_line_stats``' figures from the kept samples' count, mean and residual sums."""
    with np.errstate(invalid="ignore", divide="ignore"):
        rho = np.clip(np.where(ss > 0, lag / ss, 0.0), 0.0, 0.99)
        n_eff = np.clip(n * (1 - rho) / (1 + rho), 1.0, np.maximum(n, 1.0))
        var = np.where(n > 2, ss / (n - 2), np.nan)
        se = np.sqrt(var / n_eff)
        std = np.where(n > 1, np.sqrt(ss / np.maximum(n - 1, 1)), np.nan)
    return (
        np.where(n > 0, my, np.nan),
        std,
        se,
        n.astype(np.int64),
        rejected.astype(np.int64),
        n_eff,
    )


def _bin_line_stats(
    inv: np.ndarray, nbins: int, x: np.ndarray, y: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per bin (``inv`` the bin of each sample, in sample order): mean of y after outlier
    rejection about the bin's line y(x), std, standard error, n kept, n rejected, n_eff."""
    from rigctl.analysis import _robust

    good = np.isfinite(y) & np.isfinite(x)

    def line(keep: np.ndarray) -> tuple[np.ndarray, ...]:
        # the sums of np.bincount(inv, weights=...), all in one pass (same order, same bits)
        n, sx, sy, sxx, sxy = _robust.line_sums(inv, keep, x, y, nbins)
        mx, my, slope = bin_line(n, sx, sy, sxx, sxy)
        resid = _robust.line_residuals(inv, keep, x, y, mx, my, slope)
        return n, my, resid

    n, my, resid = line(good)
    scale = pd.Series(np.abs(resid)).groupby(inv).median().reindex(range(nbins)).to_numpy()
    sigma = 1.4826 * scale
    keep = bin_keep(good, resid, sigma[inv])
    n, my, resid = line(keep)
    e = np.nan_to_num(resid)
    ss, lag, rejected = _robust.residual_sums(inv, keep, good, e, nbins)
    return bin_line_finish(n, my, ss, lag, rejected)


# --- force–displacement loops -------------------------------------------------------------------

#: a cycle is closed when it ends within this distance [m] of its start
LOOP_CLOSURE_M = 1e-3

LOOP_COLUMNS = [
    "cycle",
    "group",
    "repeat",
    "speed_m_s",
    "cvv_current_A",
    "accumulators",
    "t_start_s",
    "t_end_s",
    "start",
    "stop",
    "stroke_m",
    "energy_J",
    "model_energy_J",
    "status",
]


def loop_table(
    samples: pd.DataFrame,
    segments: pd.DataFrame,
    model_force: np.ndarray | None = None,
) -> tuple[pd.DataFrame, list[Finding]]:
    """Force–displacement cycles and the energy dissipated per cycle (fig. 4.17b-d).

    A cycle is a stroke segment followed by a stroke segment in the other direction at the same
    nominal speed, CVV current and valve state. Energy dissipated = ∮ F dx over the cycle
    (trapezoidal rule over the samples; F and x both positive in compression, so a damper gives
    a positive number). Only closed cycles (end within ``LOOP_CLOSURE_M`` of the start) and cycles
    without missing samples get a number; the others are listed with the reason.
    """
    if segments is None or len(segments) == 0 or "kind" not in segments.columns:
        return pd.DataFrame(columns=LOOP_COLUMNS), []
    table = loop_rows(samples, loop_cycles(segments), model_force)
    return table, loop_findings(table)


def loop_cycles(segments: pd.DataFrame) -> list[tuple[dict[Any, Any], dict[Any, Any]]]:
    """The cycles of ``loop_table``: pairs of stroke segments (column -> value), in order."""
    if segments is None or len(segments) == 0 or "kind" not in segments.columns:
        return []
    seg = segments.sort_values("t_start_s").reset_index(drop=True)
    # the stroke segments as dicts (column -> value), read once: not a pandas row per lookup
    strokes = seg[seg["kind"] == "stroke"].reset_index(drop=True).to_dict("records")
    cycles = []
    j = 0
    while j + 1 < len(strokes):
        s1, s2 = strokes[j], strokes[j + 1]
        v1 = float(s1.get("nominal_velocity_m_s", math.nan))
        v2 = float(s2.get("nominal_velocity_m_s", math.nan))
        same = (
            np.sign(v1) == -np.sign(v2)
            and math.isclose(abs(v1), abs(v2), rel_tol=1e-6)
            and math.isclose(
                float(s1.get("cvv_current_A", 0)), float(s2.get("cvv_current_A", 0)), abs_tol=1e-6
            )
            and bool(s1.get("valve1")) == bool(s2.get("valve1"))
            and bool(s1.get("valve2")) == bool(s2.get("valve2"))
        )
        if not same:
            j += 1
            continue
        cycles.append((s1, s2))
        j += 2
    return cycles


def loop_rows(
    samples: pd.DataFrame,
    cycles: list[tuple[dict[Any, Any], dict[Any, Any]]],
    model_force: np.ndarray | None = None,
    *,
    first_cycle: int = 0,
    offset: int = 0,
) -> pd.DataFrame:
    """The ``loop_table`` rows of ``cycles`` (``loop_cycles``) over ``samples``; in blocks,
    ``first_cycle`` numbers the first and ``offset`` is the run's sample number of the first
    row (the block must hold every sample of its cycles)."""
    t = samples["time_s"].to_numpy(dtype=float)
    x = samples["displacement"].to_numpy(dtype=float)
    f = samples["force"].to_numpy(dtype=float)
    seq = samples["seq"].to_numpy().astype(np.int64)
    rows = []
    for cycle, (s1, s2) in enumerate(cycles, start=first_cycle):
        v1 = float(s1.get("nominal_velocity_m_s", math.nan))
        a = int(np.searchsorted(t, float(s1["t_start_s"])))
        b = int(np.searchsorted(t, float(s2["t_end_s"]), side="right"))
        row: dict[str, Any] = {
            "cycle": cycle,
            "group": str(s1.get("group", "")),
            "repeat": int(s1.get("repeat", -1)) if pd.notna(s1.get("repeat", None)) else -1,
            "speed_m_s": abs(v1),
            "cvv_current_A": float(s1.get("cvv_current_A", math.nan)),
            "accumulators": _accs_of(bool(s1.get("valve1")), bool(s1.get("valve2"))),
            "t_start_s": float(s1["t_start_s"]),
            "t_end_s": float(s2["t_end_s"]),
            "start": a + offset,
            "stop": b + offset,
            "stroke_m": math.nan,
            "energy_J": math.nan,
            "model_energy_J": math.nan,
            "status": "",
        }
        xs, fs = x[a:b], f[a:b]
        if b - a < 3:
            row["status"] = "no samples"
        elif not (np.isfinite(xs).all() and np.isfinite(fs).all()) or np.any(
            np.diff(seq[a:b]) % 2**32 != 1
        ):
            row["status"] = "gap or missing samples in the cycle: no energy"
        elif abs(xs[-1] - xs[0]) > LOOP_CLOSURE_M:
            row["status"] = f"open cycle (ends {abs(xs[-1] - xs[0]) * 1e3:.1f} mm from its start)"
        else:
            row["stroke_m"] = float(np.max(xs) - np.min(xs))
            row["energy_J"] = float(np.trapezoid(fs, xs))
            if model_force is not None and np.isfinite(model_force[a:b]).all():
                row["model_energy_J"] = float(np.trapezoid(model_force[a:b], xs))
            row["status"] = "ok"
        rows.append(row)
    return pd.DataFrame(rows, columns=LOOP_COLUMNS)


def loop_findings(table: pd.DataFrame) -> list[Finding]:
    """A warning for each cycle of ``loop_rows`` without an energy, with the reason."""
    bad = table[table["status"] != "ok"]
    return [
        Finding("warning", "loops", f"cycle {r.cycle} ({r.group}): {r.status}", float(r.t_start_s))
        for r in iter_rows(bad)
    ]


def _accs_of(valve1: bool, valve2: bool) -> str:
    return accumulator_label(valve1, valve2)

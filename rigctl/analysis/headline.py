"""The numbers an engineer reads first: the headline tables of the terminal summary and of the top
of the report, each value with its uncertainty, the count behind it and a status.

* **F–V at reference velocities**, per CVV current level, accumulator selection and direction:
  the force at each reference *piston* velocity (what a procedure commands and a damper
  specification quotes; the F–V figure's valve-flow velocity differs from it by the oil
  compliance's share), measured near it (a condition within ``REF_MATCH_REL`` of it, moved
  to the reference along the power law to its neighbour: a bench runs a few tenths of a percent
  to a few percent off its commanded speed, and a force read at 0.202 m/s is not the force at
  0.2 m/s; the move's error, from the other neighbour's power law, is in the ±) or else
  interpolated between the two measured conditions that bracket it (nothing is extrapolated
  further than ``REF_MATCH_REL``),
  and the damping coefficient c = F/v there [N·s/m]. Uncertainty: the points' standard errors
  carried through, and for an interpolated value also the interpolation's own error.
* **Interpolation** is by the power law through the two bracketing points, F = F₁·(v/v₁)ⁿ
  (a straight line in log F against log v): a damper's force below its blow-off knee grows
  about with v² (orifice flow), above it about with v, and a power law follows either, where a
  straight line in F against v is a chord of the curve (on a v² curve between 50 and 200 mm/s
  it reads 51 % high at 100 mm/s). Its error is estimated, not assumed away: with a third
  measured condition next to the bracket, the difference between the power law and the
  parabola in (log v, log F) through the three points (the curvature of the curve in log–log,
  each neighbour tried, the larger taken); with none, the difference between the power law and
  the straight line. It is added to the points' uncertainty in quadrature
  (``force_interp_u_N`` in the CSV is the interpolation's part, or the move's for a value
  measured near the reference; ``velocity_measured_m_s`` the speed a value measured near the
  reference was measured at, empty for an interpolated one). An interpolated value is
  never "ok": its status is "interpolated" (mark ``~``), or "uncertain; interpolated" when its
  uncertainty misses the bar below ("point not ok; interpolated" from a point not ok: marks
  ``?~``, ``!~``). Where a bracketing force is not positive the straight line is used and
  its error is half the bracket.
* **Blow-off** per current: force and velocity of the knee, ± half the confidence interval
  the blow-off table gives.
* **Friction** static and dynamic per direction.
* **Spring rate** [N/mm] per accumulator selection, stroke speed and direction: the slope at
  the charge position (x = 0) of a cubic in dx = x − x0 fitted, stroke by stroke, to each
  slow stroke's own bins within ``SPRING_RATE_HALF_SPAN_M`` of it (``_stroke_rate``; each
  stroke its own intercept: repeats offset by their thermal history each keep their slope,
  where a bin pooling them is a poorly determined mean), the strokes' slopes combined by
  their inverse variances, the ± widened to their spread where there are several, or to
  the excess scatter the strokes of both directions show together when that is larger (two
  strokes that happen to agree do not hide it) (``n_strokes``, ``rate_spread_N_mm``); from a
  spring table alone (no strokes), a cubic
  through one direction's "ok" bins (weighted by their sample counts); each direction on
  its own: the gas' thermal hysteresis does not only shift compression and
  rebound apart, it changes their slopes (between isothermal and adiabatic the gas is warmer
  than the wall on the way in and cooler on the way out, by more the smaller its volume: on
  the truth bench's ideal gas with τ = 2 s the compression branch is 6 % stiffer than the
  rebound one at x = 0 for a 5 τ stroke, 2.4 % softer for a 0.75 τ one), and so does a
  pressure transducer that lags the displacement; one slope shared by both directions lay
  between the branches, its ± the misfit of two curves to one slope. Uncertainty of a fit:
  its covariance scaled by its residual (``SPRING_FIT_COEFFICIENTS`` coefficients, at least
  ``SPRING_MIN_BINS`` bins beyond them, or the status says "too few bins"), for a stroke's
  fit at least the bins' own standard errors carried through it. Where a
  direction's ok bins do not reach x = 0 its rate is taken at their median and says so in its
  status, never "ok"; a direction without an ok bin says which statuses its bins have and why
  (the spring table's "too few samples" names the effective count, the residuals' lag-1
  autocorrelation and the strokes that cross the bin). Where both directions have a rate at
  the same displacement and they differ by more than ``SPRING_DIFF_SIGMAS`` times the
  difference's uncertainty, a finding states the difference ± its uncertainty (a warning when
  it also exceeds ``OK_REL`` of their mean). A cubic, not a quadratic: over a symmetric
  window the cubic term of a gas spring's curve would leak into a quadratic's slope by
  (3/5)·(A·h/V₀)² of it (2.4 % for 0.04 l, ±10 mm), the quartic does not. One rate per
  stroke speed (``speed_m_s``), never one fit over strokes at different speeds: the gas
  exchanges heat with the accumulator wall with a thermal time constant τ, so a slow stroke
  meets the isothermal rate A²·p/V and a fast one up to γ = 1.4 times it (the adiabatic
  rate). With Newtonian heat exchange (dT/dt = (T_w − T)/τ − (γ−1)·T·dV/(V·dt)) and
  the gas settled at the stroke's start, the rate after a time t of stroking is
  A²·p/V·(1 + (γ−1)·e^(−t/τ)): ``adiabatic_fraction`` = e^(−t/τ) at the charge position
  reached after half the stroke time t_s = stroke / speed (``stroke_time_s``), 0 isothermal,
  1 adiabatic. ``thermal_state`` says "near isothermal" at most ``THERMAL_STATE_FRACTION``,
  "near adiabatic" at least 1 − it, "between isothermal and adiabatic" otherwise, and
  "unknown" without τ. τ is the strut's parameter ``thermal_time_constant_s`` from the run's
  model record or the rig file (``thermal_time_constant_source`` says which, and whether it is a
  nominal value); without either the rate is still the measured one at its speed, and its
  thermal state is "unknown".

A value is "ok" only when it rests on a measured condition within ``REF_MATCH_REL`` of the
reference velocity, every point it uses is itself "ok" (where the extraction says), and its
uncertainty is within ``OK_REL`` of it or ``OK_ABS_N``. Conditions are grouped by current level
(the commanded current where the extraction gives it, else clusters of the measured one);
each is printed as measured (the median over its points), to the driver's resolution
(``Constants.current_resolution_A``).

The points' own uncertainty is the extraction's standard error when it gives one
(``force_se_N``); otherwise the within-region standard deviation over √n_eff, with n_eff the
number of independent samples the force channel's low-pass allows in the region
(duration · 2 · f_c; all samples when no filter is known), and the table says which.

Counts: ``n_points`` and ``n_samples`` are the points (and their samples) a reference
velocity's value rests on; two neighbouring values may rest on the same points.
``condition_n_samples`` counts every point of the condition once (the console's "samples").
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any

import numpy as np
import pandas as pd

from rigctl.analysis.characteristics import (
    KNEE_COVERAGE,
    RATE_NOT_REMOVED,
    RATE_REMOVED,
    SPRING_BIN_M,
    SPRING_FROM_LOAD_CELL,
    SPRING_SPEED_STEP_M_S,
    speed_groups,
)
from rigctl.analysis.constants import Constants
from rigctl.analysis.findings import Finding, iter_rows
from rigctl.analysis.fv import REST_OFFSET_STATUS
from rigctl.analysis.rest import CHARGE_DRIFT_STATUS

#: a measured condition within this fraction of a reference velocity is taken as it is
REF_MATCH_REL = 0.03
#: without a nominal velocity (no segment markers), points whose measured speeds agree within
#: this fraction are repeats of one test speed (a servo holds a speed to a few 0.1 %; test
#: speeds differ by 10 % or more)
REPEAT_SPEED_REL = 0.02
#: "ok" needs the uncertainty within this fraction of the value ...
OK_REL = 0.02
#: ... or within this many N (the issue's accuracy bar: max(2 %, 20 N))
OK_ABS_N = 20.0
#: half-width of the displacement window of the spring-rate fit [m]
SPRING_RATE_HALF_SPAN_M = 10e-3
#: the spring-rate fit needs at least this many bins beyond its coefficients
SPRING_MIN_BINS = 3
#: the coefficients of that fit: a cubic in dx (module docstring: why cubic)
SPRING_FIT_COEFFICIENTS = 4
#: each direction's bins make their own rate, in this order
SPRING_DIRECTIONS = ("compression", "rebound")
#: a compression–rebound difference of the rates at one selection, speed and displacement is
#: stated when it exceeds this many of its standard uncertainties (noise exceeds 3 σ once in
#: 370: a finding on every run that has both rates would otherwise say noise) ...
SPRING_DIFF_SIGMAS = 3.0
#: two current readings closer than this many resolution steps are one level ...
LEVEL_GAP_STEPS = 5
#: ... and never closer than this [A]
LEVEL_GAP_MIN_A = 5e-3

HEADLINE_FV_COLUMNS = [
    "direction",
    "cvv_current_A",
    "cvv_current_measured_A",
    "accumulators",
    "reference_velocity_m_s",
    "velocity_measured_m_s",
    "force_N",
    "force_u_N",
    "force_interp_u_N",
    "damping_Ns_m",
    "damping_u_Ns_m",
    "n_points",
    "n_samples",
    "status",
    "condition_n_samples",
]
SPRING_RATE_COLUMNS = [
    "accumulators",
    "direction",
    "rate_N_mm",
    "rate_u_N_mm",
    "at_displacement_m",
    "n_bins",
    "n_samples",
    "n_strokes",
    "rate_spread_N_mm",
    "status",
    "speed_m_s",
    "stroke_time_s",
    "thermal_time_constant_s",
    "thermal_time_constant_source",
    "stroke_time_over_tau",
    "adiabatic_fraction",
    "thermal_state",
    "force_source",
]
#: what a spring rate's forces are (``force_source``): the connected accumulator's pressure ×
#: the piston area, or, where the run records no accumulator pressure, the load cell stroke by
#: stroke (``characteristics.spring_strokes``: each stroke's own intercept takes its constant
#: damping and friction; a friction that changes along the stroke, with the position or the
#: pressure, is in the slope)
RATE_FROM_PRESSURE = "p_acc × A"
RATE_FROM_LOAD_CELL = (
    "load cell, stroke by stroke (no accumulator pressure: each stroke's intercept takes its "
    "damping and friction)"
)
#: a spring rate is "near isothermal" when the adiabatic part left at the charge position,
#: e^(−t/τ), is at most this (5 %: the rate then lies within 2 % — ``OK_REL`` — of the
#: isothermal one, (γ−1)·5 % = 2 %), "near adiabatic" when it is at least 1 − this
THERMAL_STATE_FRACTION = 0.05
#: γ of nitrogen near room temperature (ideal diatomic gas, c_p/c_v = 7/5): how much stiffer
#: than the isothermal rate an adiabatic one is, for the findings' wording
GAMMA_N2 = 1.4
#: the thermal state of a rate without a thermal time constant (the source column says why)
THERMAL_UNKNOWN = "unknown (no thermal time constant)"


@dataclass
class Headline:
    fv: pd.DataFrame
    spring: pd.DataFrame
    #: how the points' uncertainty was obtained, in words
    uncertainty_method: str
    reference_velocities_m_s: tuple[float, ...]
    notes: list[str] = field(default_factory=list)


def amps(current_A: float, resolution_A: float) -> str:
    """A current rounded to ``resolution_A``, never ``-0``: ``0.600``, ``0.000``."""
    if not math.isfinite(current_A):
        return "–"
    digits = max(0, -math.floor(math.log10(resolution_A) + 1e-9)) if resolution_A > 0 else 3
    value = round(round(current_A / resolution_A) * resolution_A, digits) + 0.0
    return f"{value:.{digits}f}"


def current_levels(currents: np.ndarray, resolution_A: float) -> np.ndarray:
    """Each reading's level: the mean of its cluster (readings sorted, split where neighbours
    are more than ``LEVEL_GAP_STEPS`` resolution steps apart), rounded to the resolution."""
    c = np.asarray(currents, dtype=float)
    out = np.full(c.shape, np.nan)
    ok = np.isfinite(c)
    if not ok.any():
        return out
    order = np.argsort(c[ok])
    values = c[ok][order]
    gap = max(LEVEL_GAP_STEPS * resolution_A, LEVEL_GAP_MIN_A)
    cluster = np.concatenate([[0], np.cumsum(np.diff(values) > gap)])
    means = np.bincount(cluster, weights=values) / np.bincount(cluster)
    level = np.round(means[cluster] / resolution_A) * resolution_A + 0.0
    placed = np.empty_like(values)
    placed[order] = level
    out[ok] = placed
    return out


def _point_uncertainty(fv: pd.DataFrame, consts: Constants) -> tuple[np.ndarray, str]:
    if "force_se_N" in fv.columns:
        return fv["force_se_N"].to_numpy(dtype=float), "the extraction's standard error"
    std = fv["force_pressure_std_N"].to_numpy(dtype=float)
    if "force_source" in fv.columns:
        lc = (fv["force_source"] == "loadcell").to_numpy()
        std = np.where(lc, fv["force_loadcell_std_N"].to_numpy(dtype=float), std)
    n = fv["n_samples"].to_numpy(dtype=float)
    duration = (fv["t_end_s"] - fv["t_start_s"]).to_numpy(dtype=float)
    cutoffs = [f.cutoff_hz for f in consts.filters.values()]
    if cutoffs:
        fc = min(cutoffs)
        n_eff = np.clip(duration * 2.0 * fc, 1.0, n)
        how = (
            f"within-region std / √n_eff, n_eff = duration · 2 · {fc:g} Hz (the slowest "
            "channel filter)"
        )
    else:
        n_eff = np.maximum(n, 1.0)
        how = "within-region std / √n (no filter known: samples taken as independent)"
    return std / np.sqrt(n_eff), how


def _ok_points(fv: pd.DataFrame) -> np.ndarray:
    if "status" in fv.columns:
        return (fv["status"].astype(str) == "ok").to_numpy()
    ok = np.isfinite(fv["force_N"].to_numpy(dtype=float))
    if "agrees_with_segment" in fv.columns:
        ok &= fv["agrees_with_segment"].to_numpy(dtype=bool)
    return ok


def _speed_keys(speeds: np.ndarray) -> np.ndarray:
    """One key per test speed (``characteristics.speed_groups`` within ``REPEAT_SPEED_REL``:
    repeats of one stroke speed measured 0.0501437 and 0.0501567 m/s, which rounding to
    0.1 mm/s split into two conditions): the group's slowest speed."""
    keys = np.empty(speeds.size)
    for group in speed_groups(speeds, REPEAT_SPEED_REL):
        keys[group] = speeds[group[0]]
    return keys


def _conditions(g: pd.DataFrame) -> pd.DataFrame:
    """One row per measured velocity of a group (repeats combined): |v|, |F|, u, n, ok. A
    repeat is a point of the same nominal velocity where the runs' segments give one, else of
    a measured speed within ``REPEAT_SPEED_REL`` (``_speed_keys``)."""
    nominal = np.abs(g["nominal_velocity_m_s"].to_numpy(dtype=float))
    measured = _speed_keys(np.abs(g["v"].to_numpy(dtype=float)))
    g = g.assign(key=np.where(np.isfinite(nominal), np.round(nominal, 6), measured))
    rows = []
    for _, c in g.groupby("key"):
        u = c["u"].to_numpy()
        k = len(c)
        # repeats: their mean; its uncertainty the larger of the propagated and the scatter's
        prop = math.sqrt(float(np.sum(u**2))) / k
        scatter = float(np.std(c["f"], ddof=1)) / math.sqrt(k) if k > 1 else 0.0
        rows.append(
            {
                "v": float(np.mean(c["v"])),
                "f": float(np.mean(c["f"])),
                "u": max(prop, scatter),
                "n": int(c["n_samples"].sum()),
                "k": k,
                "ok": bool(c["ok"].all()),
            }
        )
    return pd.DataFrame(rows).sort_values("v").reset_index(drop=True)


def _knees(blowoff: pd.DataFrame | None, resolution_A: float) -> dict[tuple[str, float, str], Any]:
    """The "ok" blow-off knees by (direction, current level, accumulators): |v|, |F| and the
    force's standard uncertainty (its whole 95 % interval over ``KNEE_COVERAGE``)."""
    out: dict[tuple[str, float, str], Any] = {}
    if blowoff is None or not len(blowoff) or "status" not in blowoff.columns:
        return out
    ok = blowoff[blowoff["status"].astype(str) == "ok"]
    levels: np.ndarray = (
        current_levels(ok["cvv_current_A"].to_numpy(), resolution_A) if len(ok) else np.zeros(0)
    )
    for r, level in zip(iter_rows(ok), levels, strict=True):
        v, f = abs(float(r.blowoff_velocity_m_s)), abs(float(r.blowoff_force_N))
        half = 0.5 * abs(float(r.blowoff_force_ci_high_N) - float(r.blowoff_force_ci_low_N))
        if v > 0 and f > 0 and math.isfinite(half):
            key = (str(r.direction), round(float(level), 6), str(r.accumulators))
            out[key] = SimpleNamespace(v=v, f=f, u=half / KNEE_COVERAGE)
    return out


def _at(
    cond: pd.DataFrame, v_ref: float, knee: Any = None
) -> tuple[float, float, float, int, int, bool, str, float]:
    """(F, u, u_interp, points, samples, ok, how, v_measured) at |v| = v_ref from the group's
    conditions: ``u`` the whole uncertainty, ``u_interp`` its interpolation (or move) part,
    ``v_measured`` the speed of the condition a value measured near v_ref rests on (NaN for an
    interpolated one) (module docstring)."""
    v = cond["v"].to_numpy()
    near = np.abs(v - v_ref) <= REF_MATCH_REL * v_ref
    if near.any():
        j = int(np.argmin(np.abs(v - v_ref)))
        r = cond.iloc[j]
        f, u_move = _moved(cond, j, v_ref)
        u_stat = float(r.u) * (f / float(r.f) if r.f > 0 else 1.0)
        return (
            f, math.hypot(u_stat, u_move), u_move, int(r.k), int(r.n), bool(r.ok), "", float(r.v)
        )  # fmt: skip
    lo = np.nonzero(v < v_ref)[0]
    hi = np.nonzero(v > v_ref)[0]
    if not len(lo) or not len(hi):
        return (
            math.nan,
            math.nan,
            math.nan,
            0,
            0,
            False,
            "outside the range of the F–V points",
            math.nan,
        )
    ia, ib = int(lo[-1]), int(hi[0])
    a, b = cond.iloc[ia], cond.iloc[ib]
    k, n, ok = int(a.k + b.k), int(a.n + b.n), bool(a.ok and b.ok)
    w = (v_ref - a.v) / (b.v - a.v)
    linear = (1 - w) * a.f + w * b.f
    if not (a.v > 0 and a.f > 0 and b.f > 0):
        u_stat = math.hypot((1 - w) * a.u, w * b.u)
        u_int = 0.5 * abs(b.f - a.f)
        return linear, math.hypot(u_stat, u_int), u_int, k, n, ok, "interpolated", math.nan
    if knee is not None and a.v < knee.v < b.v and a.v > 0 and a.f > 0 and b.f > 0:
        return _through_knee(a, b, knee, v_ref, k, n, ok)
    # the power law through both points: log F linear in log v
    wl = math.log(v_ref / a.v) / math.log(b.v / a.v)
    f = math.exp((1 - wl) * math.log(a.f) + wl * math.log(b.f))
    u_stat = math.hypot((1 - wl) * f / a.f * a.u, wl * f / b.f * b.u)
    # its error: against the log-log parabola through a neighbour of the bracket as well
    third = [
        cond.iloc[j]
        for j in (ia - 1, ib + 1)
        if 0 <= j < len(cond) and cond.iloc[j].v > 0 and cond.iloc[j].f > 0
    ]
    if third:
        u_int = max(abs(_log_parabola((a, b, c), v_ref) - f) for c in third)
    else:
        u_int = abs(linear - f)
    return f, math.hypot(u_stat, u_int), u_int, k, n, ok, "interpolated", math.nan


def _through_knee(
    a: Any, b: Any, knee: Any, v_ref: float, k: int, n: int, ok: bool
) -> tuple[float, float, float, int, int, bool, str, float]:
    """The value between two conditions with the blow-off knee between them: the power law
    from the bracket's point on v_ref's side to the knee (the curve bends there, not along
    one power law across the gap), its error the knee's force uncertainty by its weight and
    the difference from the straight line over that part (as with no third condition)."""
    p = a if v_ref <= knee.v else b
    lo, hi = (p, knee) if v_ref <= knee.v else (knee, p)
    wl = math.log(v_ref / lo.v) / math.log(hi.v / lo.v)
    f = math.exp((1 - wl) * math.log(lo.f) + wl * math.log(hi.f))
    w_knee = wl if v_ref <= knee.v else 1 - wl
    u_point = float(p.u) * f / float(p.f) * (1 - w_knee)
    u_stat = math.hypot(u_point, w_knee * f / knee.f * knee.u)
    linear = lo.f + (v_ref - lo.v) / (hi.v - lo.v) * (hi.f - lo.f)
    u_int = abs(linear - f)
    return f, math.hypot(u_stat, u_int), u_int, k, n, ok, "interpolated", math.nan


def _moved(cond: pd.DataFrame, j: int, v_ref: float) -> tuple[float, float]:
    """(F at v_ref, its error) from condition ``j``, measured near v_ref (within
    ``REF_MATCH_REL``), moved to v_ref along the power law to a neighbour (module docstring):
    the neighbour on v_ref's side where there is one, the error the difference from the move
    along the other neighbour's; with one neighbour, half the move; with none, the move of a
    force between constant and ∝ v² (a damper's force grows at most with v² below blow-off:
    orifice flow), taken as ∝ v, its error half that span."""
    r = cond.iloc[j]
    f0, ratio = float(r.f), v_ref / float(r.v)
    if ratio == 1.0 or not f0 > 0:
        return f0, 0.0
    toward = j + 1 if ratio > 1.0 else j - 1
    away = j - 1 if ratio > 1.0 else j + 1
    slopes = []
    for i in (toward, away):
        if 0 <= i < len(cond):
            c = cond.iloc[i]
            if c.v > 0 and c.f > 0 and c.v != r.v:
                slopes.append(math.log(c.f / f0) / math.log(c.v / r.v))
    if not slopes:
        return f0 * ratio, 0.5 * f0 * abs(ratio**2 - 1.0)
    f = f0 * ratio ** slopes[0]
    if len(slopes) == 1:
        return f, 0.5 * abs(f - f0)
    return f, abs(f - f0 * ratio ** slopes[1])


def _log_parabola(points: Sequence[Any], v_ref: float) -> float:
    """F at v_ref of the parabola in (log v, log F) through three conditions (Lagrange form)."""
    x = [math.log(p.v) for p in points]
    y = [math.log(p.f) for p in points]
    t = math.log(v_ref)
    total = 0.0
    for i in range(3):
        term = y[i]
        for j in range(3):
            if j != i:
                term *= (t - x[j]) / (x[i] - x[j])
        total += term
    return math.exp(total)


def _status(f: float, u: float, ok: bool, how: str) -> str:
    """A headline value's status; an interpolated value that is also not ok for another
    reason says both ("point not ok; interpolated"), so its mark keeps the ``~``."""
    if not math.isfinite(f):
        return how or "not measured"
    also = "; interpolated" if how == "interpolated" else ""
    if not ok:
        return "point not ok" + also
    if not (math.isfinite(u) and u <= max(OK_REL * abs(f), OK_ABS_N)):
        return "uncertain" + also
    return how or "ok"


def fv_headline(
    fv: pd.DataFrame,
    consts: Constants,
    references: Sequence[float],
    blowoff: pd.DataFrame | None = None,
) -> tuple[pd.DataFrame, str]:
    """Force and damping coefficient at each reference velocity (module docstring);
    ``blowoff``: the blow-off table, whose "ok" knees the interpolation bends at."""
    if not len(fv):
        return pd.DataFrame(columns=HEADLINE_FV_COLUMNS), ""
    knees = _knees(blowoff, consts.current_resolution_A)
    u, how = _point_uncertainty(fv, consts)
    measured = fv.get("cvv_current_measured_A", fv["cvv_current_A"])
    pts = fv.assign(
        measured=measured.to_numpy(dtype=float),
        v=np.abs(fv["velocity_m_s"].to_numpy(dtype=float)),
        f=np.abs(fv["force_N"].to_numpy(dtype=float)),
        u=u,
        ok=_ok_points(fv),
        level=current_levels(fv["cvv_current_A"].to_numpy(), consts.current_resolution_A),
    )
    pts = pts[np.isfinite(pts["f"]) & np.isfinite(pts["v"])]
    rows = []
    for (direction, level, accs), g in pts.groupby(
        ["direction", "level", "accumulators"], sort=True
    ):
        cond = _conditions(g)
        sign = 1.0 if direction == "compression" else -1.0
        shown = float(np.nanmedian(g["measured"])) if np.isfinite(g["measured"]).any() else level
        # every F–V point of the condition, once (a reference velocity's value may rest on
        # the same points as its neighbour's)
        condition_n = int(g["n_samples"].sum())
        knee = knees.get((str(direction), round(float(level), 6), str(accs)))
        for v_ref in references:
            f, uf, u_int, k, n, ok, note, v_meas = _at(cond, v_ref, knee)
            rows.append(
                {
                    "direction": direction,
                    "cvv_current_A": float(level),
                    "cvv_current_measured_A": shown,
                    "accumulators": accs,
                    "reference_velocity_m_s": sign * v_ref,
                    "velocity_measured_m_s": sign * v_meas,
                    "force_N": sign * f,
                    "force_u_N": uf,
                    "force_interp_u_N": u_int,
                    "damping_Ns_m": f / v_ref,
                    "damping_u_Ns_m": uf / v_ref,
                    "n_points": k,
                    "n_samples": n,
                    "status": _status(f, uf, ok, note),
                    "condition_n_samples": condition_n,
                }
            )
    return pd.DataFrame(rows, columns=HEADLINE_FV_COLUMNS), how


@dataclass(frozen=True)
class ThermalTime:
    """The gas' thermal time constant τ [s] the spring rates are set against, and its source
    (NaN and the reason when unknown)."""

    tau_s: float
    source: str

    @staticmethod
    def of(consts: Constants | None) -> ThermalTime:
        name = "thermal_time_constant_s"
        if consts is None or consts.params is None:
            why = consts.params_source if consts is not None else "no constants"
            return ThermalTime(math.nan, f"unknown ({why})")
        tau = float(getattr(consts.params, name))
        source = consts.param_sources.get(name, consts.params_source)
        return ThermalTime(tau, source)


def thermal_state(stroke_time_s: float, tau_s: float) -> tuple[float, float, str]:
    """(stroke time / τ, adiabatic fraction e^(−t_s/(2τ)), thermal state) (module docstring)."""
    if not (math.isfinite(stroke_time_s) and math.isfinite(tau_s) and tau_s > 0):
        return math.nan, math.nan, THERMAL_UNKNOWN
    ratio = stroke_time_s / tau_s
    frac = math.exp(-ratio / 2.0)
    if frac <= THERMAL_STATE_FRACTION:
        state = "near isothermal"
    elif frac >= 1.0 - THERMAL_STATE_FRACTION:
        state = "near adiabatic"
    else:
        state = "between isothermal and adiabatic"
    return ratio, frac, state


def spring_rates(
    spring: pd.DataFrame,
    thermal: ThermalTime | None = None,
    strokes: pd.DataFrame | None = None,
) -> pd.DataFrame:
    """Spring rate [N/mm] at the charge position per accumulator selection, stroke speed and
    direction (module docstring); ``thermal``: τ and its source (unknown when not given);
    ``strokes``: the spring bins per stroke (``characteristics.spring_strokes``), from which
    each rate is fitted stroke by stroke (``_stroke_rate``) where they have spring forces;
    without them (a spring table alone) from the table's "ok" bins (``_direction_rate``)."""
    rows: list[dict[str, Any]] = []
    if not len(spring):
        return pd.DataFrame(columns=SPRING_RATE_COLUMNS)
    per_stroke = _stroke_groups(strokes)
    thermal = thermal or ThermalTime(math.nan, "unknown: not given")
    if "speed_m_s" not in spring.columns:  # a table written before the speed was kept
        spring = spring.assign(speed_m_s=math.nan)
    keys = spring[["accumulators"]].assign(speed=spring["speed_m_s"].fillna(-1.0))
    for (accs, key), g in spring.groupby([keys["accumulators"], keys["speed"]], sort=True):
        speed_key = float(key)  # type: ignore[arg-type]
        speed = speed_key if speed_key >= 0 else math.nan
        x_all = g["displacement_m"].to_numpy(dtype=float)
        span = float(np.nanmax(x_all) - np.nanmin(x_all)) if np.isfinite(x_all).any() else 0.0
        # the bins' span is the stroke less one bin width (a bin's mean lies within it)
        stroke = span + SPRING_BIN_M  # a stroke's length: its bins' span plus one bin
        t_stroke = stroke / speed if speed > 0 else math.nan
        ratio, frac, state = thermal_state(t_stroke, thermal.tau_s)
        extra = {
            "speed_m_s": speed,
            "stroke_time_s": t_stroke,
            "thermal_time_constant_s": thermal.tau_s,
            "thermal_time_constant_source": thermal.source,
            "stroke_time_over_tau": ratio,
            "adiabatic_fraction": frac,
            "thermal_state": state,
        }
        mine = {
            d: _stroke_slopes(per_stroke[(str(accs), d, _speed_key(speed))])
            for d in SPRING_DIRECTIONS
            if (str(accs), d, _speed_key(speed)) in per_stroke
        }
        pooled = _pooled_birge(list(mine.values()))
        for direction in SPRING_DIRECTIONS:
            bins = g[g["direction"] == direction]
            if len(bins):
                ss = mine.get(direction)
                row = _direction_rate(bins) if ss is None else _stroke_rate(ss, bins, pooled)
                group = per_stroke.get((str(accs), direction, _speed_key(speed)))
                from_load = (
                    group is not None
                    and "force_source" in group.columns
                    and bool((group["force_source"] == SPRING_FROM_LOAD_CELL).any())
                ) or (
                    bins["spring_force_N"].isna().all()
                    and bool(np.isfinite(bins["loadcell_force_N"].to_numpy(dtype=float)).any())
                )
                row["force_source"] = RATE_FROM_LOAD_CELL if from_load else RATE_FROM_PRESSURE
                rows.append({"accumulators": accs, "direction": direction, **row, **extra})
    return pd.DataFrame(rows, columns=SPRING_RATE_COLUMNS)


def _speed_key(speed_m_s: float) -> int:
    """A stroke speed [m/s] as the integer steps of ``SPRING_SPEED_STEP_M_S`` it was binned by
    (-1: unknown), so that the spring table's and the strokes' speeds match exactly."""
    if not math.isfinite(speed_m_s):
        return -1
    return round(speed_m_s / SPRING_SPEED_STEP_M_S)


def _stroke_groups(strokes: pd.DataFrame | None) -> dict[tuple[str, str, int], pd.DataFrame]:
    """The per-stroke bins with a finite spring force, by (selection, direction, speed key);
    none for a table without them (the locked strut's "none": the load cell only)."""
    if strokes is None or not len(strokes):
        return {}
    s = strokes[
        np.isfinite(strokes["spring_force_N"].to_numpy(dtype=float))
        & np.isfinite(strokes["displacement_m"].to_numpy(dtype=float))
    ]
    if not len(s):
        return {}
    speed = [_speed_key(float(v)) for v in s["speed_m_s"]]
    groups = s.groupby([s["accumulators"].astype(str), s["direction"].astype(str), speed])
    return {(str(a), str(d), int(k)): g for (a, d, k), g in groups}


def _cubic_slope(
    dx: np.ndarray, y: np.ndarray, n: np.ndarray, se: np.ndarray
) -> tuple[float, float]:
    """(slope at dx = 0 [N/m], its standard error) of the cubic in dx through one stroke's bins
    (forces ``y``, weighted by their kept sample counts ``n``): the larger of the error from
    the residual-scaled covariance (6-7 degrees of freedom: itself uncertain by a quarter or
    more) and the bins' own standard errors ``se`` carried through the fit (the floor the
    samples' noise sets, independent from bin to bin)."""
    design = np.column_stack([np.ones_like(dx), dx, dx**2, dx**3])
    w = np.sqrt(n)
    wd = design * w[:, None]
    coef, *_ = np.linalg.lstsq(wd, y * w, rcond=None)
    resid = (y - design @ coef) * w
    dof = max(len(y) - design.shape[1], 1)
    inv = np.linalg.pinv(wd.T @ wd)
    var_fit = float(resid @ resid) / dof * float(inv[1, 1])
    # the estimate is linear in y: slope = g·y, g = row 1 of (XᵀWX)⁻¹XᵀW, var = Σ g²·se²
    gain = (inv @ (design * n[:, None]).T)[1]
    se_ok = np.where(np.isfinite(se), se, 0.0)
    var_bins = float(np.sum(gain**2 * se_ok**2))
    return float(coef[1]), math.sqrt(max(var_fit, var_bins, 0.0))


@dataclass(frozen=True)
class StrokeSlopes:
    """The per-stroke slopes of one direction, selection and speed (``_stroke_slopes``)."""

    slopes: np.ndarray  # [N/m]
    errors: np.ndarray  # [N/m]
    n_bins: int
    n_samples: int
    inside: bool  # some stroke's bins reach the charge position
    x0: float  # where the slopes are taken [m]
    x_all: np.ndarray  # every stroke bin's displacement [m]

    def chi2(self) -> tuple[float, int]:
        """(χ² of the slopes about their inverse-variance mean, its degrees of freedom)."""
        if self.slopes.size < 2:
            return 0.0, 0
        wk = 1.0 / self.errors**2
        mean = float(np.sum(wk * self.slopes) / np.sum(wk))
        return float(np.sum(wk * (self.slopes - mean) ** 2)), self.slopes.size - 1


def _stroke_slopes(strokes: pd.DataFrame) -> StrokeSlopes:
    """Each stroke's slope at x0 and its error (``_stroke_rate``'s docstring)."""
    x_all = strokes["displacement_m"].to_numpy(dtype=float)
    spans = strokes.groupby("stroke")["displacement_m"].agg(["min", "max"])
    crosses = (spans["min"] <= 0.0) & (spans["max"] >= 0.0)
    inside = bool(crosses.any())
    x0 = 0.0 if inside else float(np.median(x_all))
    slopes, errors = [], []
    n_bins = n_samples = 0
    for _, g in strokes.groupby("stroke", sort=True):
        x = g["displacement_m"].to_numpy(dtype=float)
        if not x.min() <= x0 <= x.max():
            continue  # a stroke that does not reach x0 would extrapolate its cubic
        w = g[np.abs(x - x0) <= SPRING_RATE_HALF_SPAN_M]
        if len(w) < SPRING_MIN_BINS + SPRING_FIT_COEFFICIENTS:
            continue
        slope, u = _cubic_slope(
            w["displacement_m"].to_numpy(dtype=float) - x0,
            w["spring_force_N"].to_numpy(dtype=float),
            w["n_used"].to_numpy(dtype=float),
            w["spring_force_se_N"].to_numpy(dtype=float),
        )
        if not (math.isfinite(slope) and math.isfinite(u) and u > 0):
            continue
        slopes.append(slope)
        errors.append(u)
        n_bins += len(w)
        n_samples += int(w["n_used"].sum())
    return StrokeSlopes(
        np.asarray(slopes), np.asarray(errors), n_bins, n_samples, inside, x0, x_all
    )


def _pooled_birge(slopes: list[StrokeSlopes]) -> float:
    """√(Σχ²/Σdof) of the strokes' slopes over the directions given (1 without any dof)."""
    chi2 = [s.chi2() for s in slopes]
    dof = sum(d for _, d in chi2)
    return math.sqrt(sum(c for c, _ in chi2) / dof) if dof else 1.0


def _stroke_rate(ss: StrokeSlopes, bins: pd.DataFrame, pooled: float) -> dict[str, Any]:
    """``_direction_rate``'s figures of one direction, selection and speed from its strokes'
    own bins (``characteristics.spring_strokes``): each stroke that crosses x0 (x = 0, the
    charge position, where a stroke's bins reach it, else the median of every stroke's bins)
    with at least ``SPRING_MIN_BINS`` + ``SPRING_FIT_COEFFICIENTS`` bins within
    ``SPRING_RATE_HALF_SPAN_M`` of it gets its own cubic (its own intercept: strokes offset by
    their thermal history each keep their slope, ``_cubic_slope``; where no stroke does, the
    pooled table's "ok" bins give the rate, ``_direction_rate``), and the rate is the
    inverse-variance mean of the strokes' slopes. Its uncertainty is the larger of the
    internal one, (Σ 1/u_k²)^(-1/2), and, with several strokes, the external one, the same
    times the larger of √(χ²/(K − 1)) of the slopes about their mean and the same ratio pooled
    over both directions of the selection and speed (``pooled``, from ``_pooled_birge``):
    strokes whose slopes differ by more than their errors (the gas' thermal history changes
    the slope as well as the level; a transducer's slow error changes it from stroke to
    stroke) widen it to their spread over √K, and two strokes that happen to agree do not
    hide a scatter the other direction's strokes show. ``n_strokes`` says how many strokes it
    rests on (with one there is no spread of its own in the ±, only the other direction's) and
    ``rate_spread_N_mm`` their slopes' standard deviation. The spring table's bins (``bins``)
    only pass on what they say of the run beyond their own statistics (a drifting charge, a
    force scale off): their "too few samples" is a pooled mean's, not the rate's."""
    row: dict[str, Any] = {
        "rate_N_mm": math.nan,
        "rate_u_N_mm": math.nan,
        "at_displacement_m": ss.x0,
        "n_bins": ss.n_bins,
        "n_samples": ss.n_samples,
        "status": "",
        "n_strokes": int(ss.slopes.size),
        "rate_spread_N_mm": math.nan,
    }
    if not ss.slopes.size:
        # no single stroke spans the window (a direction's pass cut into strokes that meet at
        # x0, e.g. -L → 0 and 0 → +L): the pooled table's "ok" bins, where each bin is met by
        # one stroke and so is no mean of offset strokes
        return _direction_rate(bins)
    k = ss.slopes
    wk = 1.0 / ss.errors**2
    mean = float(np.sum(wk * k) / np.sum(wk))
    u_internal = float(1.0 / math.sqrt(float(np.sum(wk))))
    factor = max(1.0, pooled)
    if k.size > 1:
        chi2, dof = ss.chi2()
        factor = max(factor, math.sqrt(chi2 / dof))
        row["rate_spread_N_mm"] = float(np.std(k, ddof=1)) * 1e-3
    u = u_internal * factor
    row["rate_N_mm"] = mean * 1e-3
    row["rate_u_N_mm"] = u * 1e-3
    row["status"] = _rate_status(mean, u, ss.inside, "the strokes' bins", ss.x_all)
    return _flagged(row, bins)


#: the spring bins' statuses that say how well a pooled bin's mean is determined: the
#: per-stroke rate does not inherit them (``_stroke_rate``); any other status of a bin (a
#: drifting charge, a force scale off) is about the run and is carried to the rate
SPRING_BIN_STATISTICAL = ("ok", "too few samples", "uncertain", "no value")


def _rate_status(rate: float, u: float, inside: bool, bins: str, x: np.ndarray) -> str:
    """A spring rate's status: "ok" within ``OK_REL`` at the charge position, "uncertain"
    beyond it, and where it was taken when the ``bins`` (their displacements ``x`` [m]) do not
    reach the charge position."""
    if not inside:
        return (
            f"charge position outside {bins} ({_num(x.min() * 1e3, 0)} to "
            f"{_num(x.max() * 1e3, 0)} mm): rate at their median"
        )
    return "ok" if u <= OK_REL * abs(rate) else "uncertain"


def _level_only(kind: pd.Series) -> pd.Series:
    """The bins whose status (its words before a reason in brackets, ``kind``) says a
    transducer's zero offset at rest moves them (``fv.REST_OFFSET_STATUS``): one force added to
    every bin of the selection, a level and no slope, so a rate fitted through them is not
    moved (each stroke's cubic has its own intercept) and does not inherit it."""
    return kind.str.endswith(REST_OFFSET_STATUS)


def _flagged(row: dict[str, Any], bins: pd.DataFrame) -> dict[str, Any]:
    """``row`` with the first of the bins' statuses that is not a statistical one
    (``SPRING_BIN_STATISTICAL``) as its status, what the fit alone gives after it ("...; the
    fit alone: ok"), as ``_direction_rate`` marks a drifting charge: a rate on bins that are not
    ok is not ok, whatever its fit."""
    if "status" not in bins.columns:
        return row
    kind = bins["status"].astype(str).str.split(" (", n=1, regex=False).str[0]
    other = bins["status"].astype(str)[~kind.isin(SPRING_BIN_STATISTICAL) & ~_level_only(kind)]
    if len(other):
        row["status"] = f"{other.iloc[0]}; the fit alone: {row['status']}"
    return row


def _direction_rate(bins: pd.DataFrame) -> dict[str, Any]:
    """rate_N_mm, rate_u_N_mm, at_displacement_m, n_bins, n_samples and status of one
    direction's bins of one selection and speed: the slope at x0 of the cubic in dx = x − x0
    through the bins within ``SPRING_RATE_HALF_SPAN_M`` of x0 (x0 = 0, the charge position,
    where the bins reach it, else their median), weighted by √n_samples, its standard error
    from the fit's covariance scaled by its residual (module docstring)."""
    force = bins["spring_force_N"].where(
        np.isfinite(bins["spring_force_N"]), bins["loadcell_force_N"]
    )
    g = bins.assign(force=force)
    g = g[np.isfinite(g["force"]) & np.isfinite(g["displacement_m"])]
    drifting = False
    if "status" in g.columns:
        # a bin on a drifting charge is measured well but not of one charge: the rate is
        # fitted, and says so in its status
        status = g["status"].astype(str)
        drifting = bool((status == CHARGE_DRIFT_STATUS).any())
        level = _level_only(status.str.split(" (", n=1, regex=False).str[0])
        # no accumulator pressure recorded (an accumulator connected, not the locked strut's
        # oil): the bin's load cell, its damping and friction alike at each bin of one
        # direction and speed, which the cubic's intercept takes
        load_only = (
            (status == "no value")
            & ~np.isfinite(g["spring_force_N"].to_numpy(dtype=float))
            & (g["accumulators"].astype(str) != "none").to_numpy()
        )
        g = g[(status == "ok") | (status == CHARGE_DRIFT_STATUS) | level | load_only]
    row: dict[str, Any] = {
        "rate_N_mm": math.nan,
        "rate_u_N_mm": math.nan,
        "at_displacement_m": math.nan,
        "n_bins": 0,
        "n_samples": 0,
        "status": "",
        "n_strokes": math.nan,  # not known from a pooled table
        "rate_spread_N_mm": math.nan,
    }
    if not len(g):
        row["status"] = "no ok bin: " + _bin_statuses(bins)
        return row
    x = g["displacement_m"].to_numpy()
    inside = x.min() <= 0.0 <= x.max()
    x0 = 0.0 if inside else float(np.median(x))
    w = g[np.abs(x - x0) <= SPRING_RATE_HALF_SPAN_M]
    row["at_displacement_m"] = x0
    row["n_bins"] = len(w)
    row["n_samples"] = int(w["n_samples"].sum()) if len(w) else 0
    if len(w) < SPRING_MIN_BINS + SPRING_FIT_COEFFICIENTS:
        row["status"] = f"too few bins near x = {_num(x0 * 1e3, 0)} mm ({len(w)})"
        return row
    dx = w["displacement_m"].to_numpy() - x0
    design = np.column_stack([np.ones_like(dx), dx, dx**2, dx**3])
    weights = np.sqrt(w["n_samples"].to_numpy(dtype=float))
    y = w["force"].to_numpy()
    wd = design * weights[:, None]
    coef, *_ = np.linalg.lstsq(wd, y * weights, rcond=None)
    resid = (y - design @ coef) * weights
    dof = max(len(y) - design.shape[1], 1)
    s2 = float(resid @ resid) / dof
    cov = s2 * np.linalg.pinv(wd.T @ wd)
    rate = float(coef[1]) * 1e-3
    u = math.sqrt(max(float(cov[1, 1]), 0.0)) * 1e-3
    row["rate_N_mm"] = rate
    row["rate_u_N_mm"] = u
    row["status"] = _rate_status(rate, u, inside, "the ok bins", x)
    if drifting:
        row["status"] = f"{CHARGE_DRIFT_STATUS}; the fit alone: {row['status']}"
    return row


def _bin_statuses(g: pd.DataFrame) -> str:
    """The statuses of bins in words, counted by their kind (the words before a reason in
    brackets), the reason of the median bin of the most common kind as an example:
    ``51 'too few samples', 3 'no value'; e.g. too few samples (2.0 effective of 400 < 10:
    ...)``."""
    if "status" not in g.columns or not len(g):
        return "no bins"
    status = g["status"].astype(str)
    kind = status.str.split(" (", n=1, regex=False).str[0]
    counts = kind.value_counts()
    text = ", ".join(f"{n} '{k}'" for k, n in counts.items())
    common = status[kind == counts.index[0]]
    example = common.iloc[len(common) // 2]
    return text + (f"; e.g. {example}" if example != counts.index[0] else "")


#: spring rates of several speeds more than this apart in displacement [m] are said to be at
#: different places (a spring bin's width, ``characteristics.SPRING_BIN_M``)
SPRING_PLACE_M = 2e-3


def spring_rate_findings(rates: pd.DataFrame) -> list[Finding]:
    """What the spring rates say: a warning when one selection has rates at several stroke
    speeds (they differ by the gas' heat exchange, not by its charge), an info giving the
    thermal state of a single speed's rates, and where compression and rebound both have a
    rate at the same displacement and they differ by more than ``SPRING_DIFF_SIGMAS`` of the
    difference's uncertainty, that difference (``spring_direction_findings``)."""
    out: list[Finding] = []
    if not len(rates) or "speed_m_s" not in rates.columns:
        return out
    for accs, g in rates.groupby("accumulators", sort=True):
        g = g.sort_values(["speed_m_s", "direction"])
        tau = g["thermal_time_constant_s"].iloc[0]
        src = str(g["thermal_time_constant_source"].iloc[0])
        tau_text = (
            f"τ = {tau:.3g} s, {src}"
            if math.isfinite(tau)
            else f"its thermal time constant is {src}, so whether a speed is slow enough to be "
            "isothermal is not known"
        )

        def rate(r: Any) -> str:
            if not math.isfinite(r.rate_N_mm):
                return f"{r.direction} no rate"
            return f"{r.direction} {r.rate_N_mm:.4g} ± {r.rate_u_N_mm:.2g} N/mm"

        def at(s: pd.DataFrame, apart: bool) -> str:
            r = s.iloc[0]
            both = ", ".join(rate(d) for d in iter_rows(s))
            if apart:
                x = s["at_displacement_m"].to_numpy(dtype=float)
                x = x[np.isfinite(x)]
                both += f" (at {x[0] * 1e3:+.1f} mm)" if x.size else ""
            if r.thermal_state == THERMAL_UNKNOWN:
                return f"{both} at {r.speed_m_s * 1e3:g} mm/s"
            return (
                f"{both} at {r.speed_m_s * 1e3:g} mm/s (stroke {r.stroke_time_s:.3g} s = "
                f"{r.stroke_time_over_tau:.2g} τ: {r.thermal_state})"
            )

        speeds = [s for _, s in g.groupby(g["speed_m_s"].fillna(-1.0), sort=True)]
        # the speeds' rates at different places: a gas spring stiffens as it is compressed, so
        # their difference is not the speed's alone
        where = np.asarray(
            g["at_displacement_m"] if "at_displacement_m" in g.columns else [], dtype=float
        )
        where = where[np.isfinite(where)]
        apart = len(speeds) > 1 and where.size > 1 and float(np.ptp(where)) > SPRING_PLACE_M
        parts = "; ".join(at(s, apart) for s in speeds)
        if len(speeds) > 1:
            out.append(
                Finding(
                    "warning",
                    "spring",
                    f"accumulators {accs}: spring rates at {len(speeds)} stroke speeds, "
                    f"{parts}: the gas exchanges heat with the wall ({tau_text}), slow strokes "
                    f"give the isothermal rate and fast ones up to γ = {GAMMA_N2:g} times it"
                    + (
                        ", and the rates are at different displacements, where a gas spring's "
                        "rate differs too (it stiffens as it is compressed): the speeds' rates "
                        "differ by both"
                        if apart
                        else ""
                    )
                    + "; each rate holds for its speed (and place) only (spring_rate.csv: one "
                    "row per speed and direction)",
                )
            )
        else:
            out.append(
                Finding(
                    "info",
                    "spring",
                    f"accumulators {accs}: spring rate {parts}, {tau_text}: it holds for this "
                    "stroke speed (slow strokes give the isothermal rate, fast ones up to "
                    f"γ = {GAMMA_N2:g} times it)",
                )
            )
    return out + spring_direction_findings(rates)


def spring_direction_findings(rates: pd.DataFrame) -> list[Finding]:
    """The compression–rebound difference d = k_C − k_R of the rates of one selection and
    speed, at the same displacement, ± √(u_C² + u_R²) (the two fits share no bin): stated when
    |d| exceeds ``SPRING_DIFF_SIGMAS`` times that, as a warning when it also exceeds ``OK_REL``
    of their mean (one rate for both directions would then miss the headline's bar), else as an
    info. A gas spring stroked between isothermal and adiabatic is stiffer on the way in than on
    the way out at the same displacement (thermal hysteresis), and a pressure transducer that
    lags the displacement shifts the two branches apart in a way that changes their slopes."""
    out: list[Finding] = []
    if not len(rates) or "direction" not in rates.columns:
        return out
    speed = rates["speed_m_s"].fillna(-1.0)
    for (accs, _key), g in rates.groupby([rates["accumulators"], speed], sort=True):
        by = {str(r.direction): r for r in iter_rows(g)}
        if set(by) != set(SPRING_DIRECTIONS):
            continue
        c, r = by["compression"], by["rebound"]
        values = (c.rate_N_mm, r.rate_N_mm, c.rate_u_N_mm, r.rate_u_N_mm)
        if not all(math.isfinite(float(v)) for v in values):
            continue
        if abs(float(c.at_displacement_m) - float(r.at_displacement_m)) > 0.5 * SPRING_BIN_M:
            continue  # not at one displacement: a difference of two places, not of directions
        d = float(c.rate_N_mm - r.rate_N_mm)
        u = math.hypot(float(c.rate_u_N_mm), float(r.rate_u_N_mm))
        if not abs(d) > SPRING_DIFF_SIGMAS * u:
            continue
        mean = 0.5 * float(c.rate_N_mm + r.rate_N_mm)
        severe = abs(d) > OK_REL * abs(mean)
        where = f"x = {_num(float(c.at_displacement_m) * 1e3, 0)} mm"
        at_speed = f" at {c.speed_m_s * 1e3:g} mm/s" if math.isfinite(float(c.speed_m_s)) else ""
        out.append(
            Finding(
                "warning" if severe else "info",
                "spring",
                f"accumulators {accs}{at_speed}: the compression rate differs from the rebound "
                f"rate at {where} by {d:+.3g} ± {u:.2g} N/mm ({d / mean:+.1%} of their mean; "
                f"compression {c.rate_N_mm:.4g} ± {c.rate_u_N_mm:.2g}, rebound "
                f"{r.rate_N_mm:.4g} ± {r.rate_u_N_mm:.2g} N/mm): the gas' thermal hysteresis "
                "(a stroke between isothermal and adiabatic) or a pressure transducer lagging "
                "the displacement shows as such a difference; each direction's rate holds for "
                "its direction only",
            )
        )
    return out


def headline(
    fv: pd.DataFrame,
    spring: pd.DataFrame,
    consts: Constants,
    references: Sequence[float],
    strokes: pd.DataFrame | None = None,
    blowoff: pd.DataFrame | None = None,
) -> Headline:
    table, how = fv_headline(fv, consts, references, blowoff)
    rates = spring_rates(spring, ThermalTime.of(consts), strokes)
    return Headline(table, rates, how, tuple(references))


def params_file_text(consts: Constants) -> str | None:
    """What the ``--params`` file set, for the headlines, as ``rigctl model --params`` says it:
    ``model parameters: 2 from strut.toml (a, b), the others from <source>``; None without one.
    """
    use = consts.params_file
    if use is None:
        return None
    names = ", ".join(use.names) or "none"
    if use.others is None:
        return (
            f"model parameters: {use.file} not used ({len(use.names)} given: {names}): the run "
            "records no model parameters for the others and no --rig FILE gives them"
        )
    return (
        f"model parameters: {len(use.names)} from {use.file} ({names}), the others from "
        f"{use.others}"
    )


def damping_pivot(h: Headline, resolution_A: float) -> pd.DataFrame:
    """The F–V headline as one row per (current, accumulators, direction), one column per
    reference velocity: ``F ± u`` in N, status mark (for the terminal and the report)."""
    if not len(h.fv):
        return pd.DataFrame()
    rows = []
    for (_level, accs, direction), g in h.fv.groupby(
        ["cvv_current_A", "accumulators", "direction"], sort=True
    ):
        row: dict[str, Any] = {
            "I [A]": amps(float(g["cvv_current_measured_A"].iloc[0]), resolution_A),
            "acc.": accs,
            "dir.": "C" if direction == "compression" else "R",
        }
        for r in iter_rows(g):
            row[f"{abs(r.reference_velocity_m_s) * 1e3:g}"] = _pm(r.force_N, r.force_u_N, r.status)
        first = g.iloc[0]
        row["c [N·s/m]"] = _pm(first.damping_Ns_m, first.damping_u_Ns_m, first.status)
        # the condition's F–V points once: the reference velocities' counts overlap
        row["samples"] = (
            int(first.condition_n_samples)
            if "condition_n_samples" in g.columns
            else int(g["n_samples"].sum())
        )
        rows.append(row)
    return pd.DataFrame(rows)


#: short marks of a headline value that is not "ok" (the CSV has the words)
_MARKS = {
    "uncertain": "?",
    "point not ok": "!",
    "outside the range of the F–V points": "–",
    "interpolated": "~",
}


def _pm(value: float, u: float, status: str) -> str:
    """``F±u`` in N (u to 0.1 N below 10 N), with a mark when the status is not ok."""
    if not math.isfinite(value):
        return "–"
    text = _num(value, 0)
    if math.isfinite(u):
        text += f"±{_num(u, 1 if u < 10 else 0)}"
    if status == "ok":
        return text
    marks = "".join(mark for word, mark in _MARKS.items() if word in status.split("; "))
    return f"{text}{marks or '?'}"


def force_title(fv: pd.DataFrame) -> str:
    """What the F–V forces are, from how they were measured (``force_source``): a run without
    a strut pressure sensor has no pressure drop to speak of."""
    sources = set(fv["force_source"]) if len(fv) and "force_source" in fv.columns else set()
    if sources == {"pressure"}:
        return "pressure drop × piston area"
    if sources == {"loadcell"}:
        return "load cell − spring (p_acc × A) − friction look-up; no strut pressure"
    if sources - {"none"}:
        return "pressure drop × piston area; load cell where the strut pressure is missing"
    return "no force measured"


def _u(row: Any, base: str) -> float:
    """The uncertainty of ``row.<base>_N`` as the extraction names it (standard error, or half
    a confidence interval); NaN when it gives none."""
    for name in (f"{base}_u_N", f"{base}_se_N"):
        value = getattr(row, name, None)
        if value is not None:
            return float(value)
    for low, high in ((f"{base}_lo_N", f"{base}_hi_N"), (f"{base}_ci_low_N", f"{base}_ci_high_N")):
        lo, hi = getattr(row, low, None), getattr(row, high, None)
        if lo is not None and hi is not None:
            return 0.5 * (float(hi) - float(lo))
    return math.nan


def _status_of(row: Any, u: float, value: float, kind: str = "") -> str:
    status = str(getattr(row, f"{kind}_status" if kind else "status", None) or "")
    if not status and kind:
        status = str(getattr(row, "status", "") or "")
    if status == "ok" and not math.isfinite(u):
        # "ok" is earned: a value without an uncertainty is not one
        return "no uncertainty"
    return status or ("ok" if math.isfinite(value) else "not resolved")


def blowoff_rows(blowoff: pd.DataFrame, resolution_A: float) -> pd.DataFrame:
    """Blow-off force and velocity per direction and current, for reading."""
    rows = []
    for r in iter_rows(blowoff):
        f = float(r.blowoff_force_N)
        u = _u(r, "blowoff_force")
        rows.append(
            {
                "dir.": "C" if r.direction == "compression" else "R",
                "current [A]": amps(float(r.cvv_current_A), resolution_A),
                "acc.": str(r.accumulators),
                "force [N]": _pm(f, u, "ok"),
                "velocity [mm/s]": _velocity_pm(r),  # ± half the interval, as the force
                "n (points)": int(getattr(r, "n_points", 0) or 0),
                "status": _status_of(r, u, f),
            }
        )
    return pd.DataFrame(rows)


def _velocity_pm(row: Any) -> str:
    """The knee's velocity [mm/s] ± half its interval (two significant digits)."""
    v = float(row.blowoff_velocity_m_s) * 1e3
    lo = getattr(row, "blowoff_velocity_ci_low_m_s", None)
    hi = getattr(row, "blowoff_velocity_ci_high_m_s", None)
    if lo is None or hi is None or not math.isfinite(v):
        return _num(v, 0)
    return _pm1(v, 0.5 * (float(hi) - float(lo)) * 1e3)


def friction_rows(summary: pd.DataFrame) -> pd.DataFrame:
    """Static and dynamic friction per direction, for reading."""
    rows = []
    for r in iter_rows(summary):
        for kind in ("static", "dynamic"):
            value = float(getattr(r, f"{kind}_N"))
            u = _u(r, kind)
            counts = {
                "static": ("static_n", "static_n_breakaways"),
                "dynamic": ("dynamic_n", "dynamic_n_regions"),
            }
            n = next((getattr(r, c) for c in counts[kind] if getattr(r, c, None) is not None), None)
            unit = "breakaway" if kind == "static" else "region"
            count = "" if n is None or pd.isna(n) else f"{int(n)} {unit}"
            count += "" if not count or count.startswith("1 ") else "s"
            where = ""
            if kind == "static" and math.isfinite(float(getattr(r, "static_velocity_m_s", 0))):
                where = f"at {float(r.static_velocity_m_s) * 1e3:.0f} mm/s"
            method = str(getattr(r, "dynamic_method", "") or "") if kind == "dynamic" else ""
            if method.startswith(RATE_REMOVED):
                where = "at zero pressure rate"
            elif RATE_NOT_REMOVED in method:
                where = "pressure-rate error not removed"
            rows.append(
                {
                    "friction": kind,
                    "dir.": "C" if r.direction == "compression" else "R",
                    "force [N]": _pm1(value, u),
                    "from": count,
                    "where": where,
                    "status": _status_of(r, u, value, kind),
                }
            )
    return pd.DataFrame(rows)


def spring_rows(rates: pd.DataFrame) -> pd.DataFrame:
    """Spring rate per accumulator selection, stroke speed and direction, for reading."""
    rows = []
    for r in iter_rows(rates):
        rows.append(
            {
                "acc.": str(r.accumulators),
                "dir.": "C" if r.direction == "compression" else "R",
                "speed [mm/s]": _num(float(r.speed_m_s) * 1e3, 1),
                "rate [N/mm]": _pm1(float(r.rate_N_mm), float(r.rate_u_N_mm)),
                "at x [mm]": _num(float(r.at_displacement_m) * 1e3, 0),
                "n (strokes / bins / samples)": f"{_count(getattr(r, 'n_strokes', math.nan))} "
                f"/ {int(r.n_bins)} / {int(r.n_samples)}",
                "status": str(r.status),
            }
        )
    return pd.DataFrame(rows)


def _count(value: Any) -> str:
    """A count for reading: "–" where there is none (NaN)."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        return "–"
    return str(int(number)) if math.isfinite(number) else "–"


def _num(value: float, digits: int) -> str:
    if not math.isfinite(value):
        return "–"
    text = f"{value:.{digits}f}"
    return text[1:] if float(text) == 0 and text.startswith("-") else text


def _pm1(value: float, u: float) -> str:
    """``value ± u`` with u to two significant digits (at least one decimal)."""
    if not math.isfinite(value):
        return "–"
    if not math.isfinite(u):
        return _num(value, 1)
    digits = 1 if not u > 0 else min(max(1, 1 - math.floor(math.log10(u))), 4)
    return f"{_num(value, digits)} ± {_num(u, digits)}"

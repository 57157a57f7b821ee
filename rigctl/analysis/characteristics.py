"""Characteristics derived from the force–velocity points and the samples: blow-off points and
flutter (thesis 4.1.5.2, fig. 4.8, 4.9), friction (4.2, fig. 4.11), spring curves (4.4,
fig. 4.17a, 4.18) and force–displacement loops with their dissipated energy (fig. 4.17b-d).

Pure numpy/pandas; every function takes tables produced by ``rigctl.analysis.fv`` and
returns a table plus the ``Finding``s the reader must see.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
from scipy.optimize import minimize_scalar

from rigctl.analysis.findings import Finding, iter_rows
from rigctl.analysis.fv import ChannelView, RangeStats, accumulator_label, downstream_pressure

# --- blow-off ----------------------------------------------------------------------------------

#: fewest points a branch of the blow-off fit needs (two determine its area with a check)
MIN_POINTS_PER_BRANCH = 2
#: the two-branch fit must explain the points this much better than one orifice (SSE ratio)
KNEE_SSE_RATIO = 0.25
#: a point counts as above the knee only when its force exceeds F_b by this fraction (a knee
#: placed on a point would otherwise "fit" one point with a branch of its own)
KNEE_MARGIN = 0.01
#: one orifice must miss the points by at least this relative RMS in velocity for a knee to be
#: claimed (steady F–V points are repeatable to ~0.1 %; a real blow-off bends the curve by tens
#: of per cent)
KNEE_MIN_BEND = 0.01
#: points within this fraction of the blow-off force count as "near" it for the flutter indicator
FLUTTER_BAND = 0.15


@dataclass(frozen=True)
class KneeFit:
    """The piecewise orifice fit of one branch of the characteristic (see :func:`fit_blowoff`)."""

    force_N: float  # magnitude of the blow-off force
    velocity_m_s: float  # magnitude of the velocity at the knee
    c_below: float  # [m/s / sqrt(N)]
    c_above: float
    sse: float
    sse_single: float


def _branch_design(force: np.ndarray, f_b: float) -> np.ndarray:
    return np.column_stack((np.sqrt(np.minimum(force, f_b)), np.sqrt(np.maximum(force - f_b, 0.0))))


def _sse(force: np.ndarray, speed: np.ndarray, f_b: float) -> tuple[float, np.ndarray]:
    x = _branch_design(force, f_b)
    coef, *_ = np.linalg.lstsq(x, speed, rcond=None)
    resid = speed - x @ coef
    return float(resid @ resid), coef


def fit_blowoff(speed: np.ndarray, force: np.ndarray) -> KneeFit | None:
    """Blow-off point of one direction's F–V points (magnitudes ``speed`` [m/s], ``force`` [N]).

    The fit follows the valve's physics (eq. 4.21 as ``rigctl.model.damping`` reads it): below the
    blow-off force ``F_b`` the flow passes fixed orifices, ``v = c_1·sqrt(F)``; above it those keep
    their blow-off flow and the opening annulus adds its own orifice::

        v = c_1·sqrt(min(F, F_b)) + c_2·sqrt(max(F - F_b, 0))

    For a given ``F_b`` the model is linear in ``c_1, c_2`` (least squares); ``F_b`` is the value
    that minimises the residual: a grid over the span of the measured forces, refined by a bounded
    scalar search. The knee is the force where the characteristic changes slope (the thesis'
    "blow-off point"). Returns None (not reached / not resolved) when fewer than two points lie on
    either side (above: by more than ``KNEE_MARGIN``), when one orifice already fits the points
    (relative RMS below ``KNEE_MIN_BEND``), when the opening branch has no positive area, or when
    the two-branch fit is not clearly better than one orifice (SSE ratio above
    ``KNEE_SSE_RATIO``).
    Valid for the steady F–V points of one CVV current and one direction.
    """
    ok = np.isfinite(speed) & np.isfinite(force) & (force > 0) & (speed > 0)
    s, f = speed[ok], force[ok]
    if s.size < 2 * MIN_POINTS_PER_BRANCH:
        return None
    order = np.argsort(f)
    s, f = s[order], f[order]
    c0, *_ = np.linalg.lstsq(np.sqrt(f)[:, None], s, rcond=None)
    sse_single = float(np.sum((s - np.sqrt(f) * c0[0]) ** 2))
    lo, hi = f[MIN_POINTS_PER_BRANCH - 1], f[-MIN_POINTS_PER_BRANCH]
    if not hi > lo:
        return None
    grid = np.linspace(lo, hi, 200)
    sses = np.array([_sse(f, s, g)[0] for g in grid])
    k = int(np.argmin(sses))
    a, b = grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]
    res = minimize_scalar(lambda g: _sse(f, s, g)[0], bounds=(a, b), method="bounded")
    f_b = float(res.x) if res.success else float(grid[k])
    sse, coef = _sse(f, s, f_b)
    below = int(np.sum(f <= f_b))
    above = int(np.sum(f > f_b * (1.0 + KNEE_MARGIN)))
    if below < MIN_POINTS_PER_BRANCH or above < MIN_POINTS_PER_BRANCH:
        return None
    if math.sqrt(sse_single / s.size) < KNEE_MIN_BEND * float(np.mean(s)):
        return None
    if coef[1] <= 0 or coef[0] <= 0:
        return None
    if sse_single > 0 and sse / sse_single > KNEE_SSE_RATIO:
        return None
    return KneeFit(
        f_b, float(coef[0] * math.sqrt(f_b)), float(coef[0]), float(coef[1]), sse, sse_single
    )


BLOWOFF_COLUMNS = [
    "direction",
    "cvv_current_A",
    "accumulators",
    "n_points",
    "blowoff_force_N",
    "blowoff_velocity_m_s",
    "fit_sse_ratio",
    "flutter_N",
    "flutter_baseline_N",
    "flutter_ratio",
    "status",
]


def valve_velocity(fv: pd.DataFrame) -> np.ndarray:
    """The valve-flow velocity of each F–V point (the piston velocity where it is unknown)."""
    v = fv["velocity_m_s"].to_numpy(dtype=float)
    if "valve_velocity_m_s" not in fv.columns:
        return v
    vv = fv["valve_velocity_m_s"].to_numpy(dtype=float)
    return np.where(np.isfinite(vv), vv, v)


def blowoff_table(fv: pd.DataFrame, piston_area_m2: float) -> tuple[pd.DataFrame, list[Finding]]:
    """Blow-off point and flutter indicator per direction, CVV current and accumulator selection.

    Forces and velocities are signed (rebound negative); the fit is on the valve-flow velocity
    (``fv.fv_points``), as the valve's characteristic is a function of its flow. The
    flutter indicator (fig. 4.9) is the largest pressure-drop fluctuation, as a force
    (std × A_piston), among the points within ±15 % of the blow-off force, and its ratio to the
    median fluctuation of the other points.
    """
    rows: list[dict[str, Any]] = []
    findings: list[Finding] = []
    pts = fv[np.isfinite(fv["force_N"])] if len(fv) else fv
    if len(pts) == 0:
        return pd.DataFrame(columns=BLOWOFF_COLUMNS), findings
    cur = pts["cvv_current_A"].round(2)
    groups: Any = pts.groupby([pts["direction"], cur, "accumulators"])
    for (direction, current, accs), grp in groups:
        sign = 1.0 if direction == "compression" else -1.0
        speed = sign * valve_velocity(grp)
        force = sign * grp["force_N"].to_numpy()
        fit = fit_blowoff(speed, force)
        fluct = grp["p_strut_fluctuation_Pa"].to_numpy() * piston_area_m2
        row: dict[str, Any] = {
            "direction": direction,
            "cvv_current_A": float(current),
            "accumulators": accs,
            "n_points": len(grp),
            "blowoff_force_N": math.nan,
            "blowoff_velocity_m_s": math.nan,
            "fit_sse_ratio": math.nan,
            "flutter_N": math.nan,
            "flutter_baseline_N": math.nan,
            "flutter_ratio": math.nan,
            "status": "",
        }
        if fit is None:
            row["status"] = (
                "not resolved: too few points"
                if len(grp) < 2 * MIN_POINTS_PER_BRANCH
                else "not reached or not resolved (no clear change of slope)"
            )
        else:
            row.update(
                blowoff_force_N=sign * fit.force_N,
                blowoff_velocity_m_s=sign * fit.velocity_m_s,
                fit_sse_ratio=fit.sse / fit.sse_single if fit.sse_single > 0 else 0.0,
                status="ok",
            )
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

#: above this speed [m/s] friction has settled at its dynamic value (fig. 4.11: the static peak
#: decays within about 0.1-0.2 m/s)
DYNAMIC_FRICTION_MIN_M_S = 0.2

FRICTION_COLUMNS = [
    "direction",
    "velocity_m_s",
    "friction_N",
    "friction_std_N",
    "cvv_current_A",
    "accumulators",
    "region",
    "t_start_s",
]
FRICTION_SUMMARY_COLUMNS = [
    "direction",
    "static_N",
    "static_velocity_m_s",
    "dynamic_N",
    "dynamic_n_regions",
    "dynamic_min_speed_m_s",
    "status",
]


def friction_tables(
    samples: pd.DataFrame, regions: pd.DataFrame, piston_area_m2: float
) -> tuple[pd.DataFrame, pd.DataFrame, list[Finding]]:
    """Friction per constant-velocity region and its static/dynamic values per direction.

    Friction = load cell - p_strut · A_piston (thesis 4.2): the load cell carries the whole strut
    force, the strut pressure times the piston area its hydraulic part (eq. 4.20), the rest is
    seal friction (and the inertia of the rod, zero at constant velocity). Signed: positive in
    compression. Static value: the largest magnitude over the regions of that direction (the
    stick-slip peak of fig. 4.11, as far as the velocities tested resolve it); dynamic value: the
    median over regions faster than ``DYNAMIC_FRICTION_MIN_M_S``.
    """
    findings: list[Finding] = []
    ch = ChannelView.of(samples)
    clip = (
        samples["p_strut_clipped"].to_numpy(dtype=bool)
        if "p_strut_clipped" in samples.columns
        else np.zeros(len(samples), dtype=bool)
    )
    # prefix sums: one pass over the run whatever the number of regions
    fr_all = ch.force - ch.p_strut * piston_area_m2
    if len(regions):
        a = regions["start"].to_numpy(dtype=np.int64)
        b = regions["stop"].to_numpy(dtype=np.int64)
        stats = RangeStats(fr_all, a, b)
        count = stats.count
        clipped = RangeStats(clip.astype(float), a, b, with_std=False).s1 if clip.any() else 0.0
        keep = (count >= 0.9 * (b - a)) & (np.asarray(clipped) == 0) & (count >= 2)
        idx = np.nonzero(keep)[0]
        full = count[keep] == (b - a)[keep]
        mean, std = stats.mean_std()
        mean, std = mean[keep], std[keep]
        a, b = a[keep], b[keep]
        # regions with a few missing samples: computed on their own
        for j in np.nonzero(~full)[0]:
            seg = fr_all[a[j] : b[j]]
            seg = seg[np.isfinite(seg)]
            mean[j], std[j] = float(np.mean(seg)), float(np.std(seg))
        cur_mean = RangeStats(ch.current, a, b, with_std=False).mean_std()[0]
        sub = regions.iloc[idx]
        table = pd.DataFrame(
            {
                "direction": sub["direction"].to_numpy(),
                "velocity_m_s": sub["velocity_m_s"].to_numpy(dtype=float),
                "friction_N": mean,
                "friction_std_N": std,
                "cvv_current_A": cur_mean,
                "accumulators": [_accs(ch, int(k)) for k in a],
                "region": idx,
                "t_start_s": sub["t_start_s"].to_numpy(dtype=float),
            },
            columns=FRICTION_COLUMNS,
        )
    else:
        table = pd.DataFrame(columns=FRICTION_COLUMNS)
    rows = table
    if len(regions) and not len(rows):
        findings.append(
            Finding(
                "warning",
                "friction",
                "no friction values: the load cell or the strut pressure is missing",
            )
        )
    summary = []
    for direction, sign in (("compression", 1.0), ("rebound", -1.0)):
        d = table[table["direction"] == direction]
        row: dict[str, Any] = {
            "direction": direction,
            "static_N": math.nan,
            "static_velocity_m_s": math.nan,
            "dynamic_N": math.nan,
            "dynamic_n_regions": 0,
            "dynamic_min_speed_m_s": DYNAMIC_FRICTION_MIN_M_S,
            "status": "",
        }
        if len(d) == 0:
            row["status"] = "no constant-velocity region in this direction"
            summary.append(row)
            continue
        k = int(np.argmax(sign * d["friction_N"].to_numpy()))
        row["static_N"] = float(d["friction_N"].iat[k])
        row["static_velocity_m_s"] = float(d["velocity_m_s"].iat[k])
        fast = d[np.abs(d["velocity_m_s"]) >= DYNAMIC_FRICTION_MIN_M_S]
        if len(fast):
            row["dynamic_N"] = float(np.median(fast["friction_N"]))
            row["dynamic_n_regions"] = len(fast)
            row["status"] = "ok"
        else:
            row["status"] = (
                f"no region faster than {DYNAMIC_FRICTION_MIN_M_S:g} m/s: dynamic value unknown"
            )
        summary.append(row)
    return table, pd.DataFrame(summary, columns=FRICTION_SUMMARY_COLUMNS), findings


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
#: displacement bin of the spring table [m]
SPRING_BIN_M = 2e-3
#: room for the bin numbers of one (selection, direction) in the combined integer key
_BIN_SPAN = 1 << 32

SPRING_COLUMNS = [
    "accumulators",
    "direction",
    "displacement_m",
    "n_samples",
    "spring_force_N",
    "spring_force_std_N",
    "loadcell_force_N",
    "model_isothermal_N",
    "model_energy_N",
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
    given. Bins of ``SPRING_BIN_M``. Locked strut ("none"): only the load cell.
    """
    findings: list[Finding] = []
    ch = ChannelView.of(samples)
    slow = (
        regions[np.abs(regions["velocity_m_s"]) <= SPRING_MAX_SPEED_M_S]
        if len(regions)
        else regions
    )
    if len(slow) == 0:
        if len(regions):
            findings.append(
                Finding(
                    "info",
                    "spring",
                    f"no region at or below {SPRING_MAX_SPEED_M_S * 1e3:g} mm/s: no spring curve",
                )
            )
        return pd.DataFrame(columns=SPRING_COLUMNS), findings
    # vectorised binning: one integer key per (selection, direction, bin), sums by bincount
    names = ("1", "2", "both", "none")
    keys, xs, springs, loads, models = [], [], [], [], []
    for r in iter_rows(slow):
        a, b = int(r.start), int(r.stop)
        down = downstream_pressure(ch, a, b)
        x = ch.displacement[a:b]
        ok = np.isfinite(x)
        sel = names.index(_accs(ch, a))
        direction = 0 if r.direction == "compression" else 1
        bins = np.round(x[ok] / SPRING_BIN_M).astype(np.int64)
        keys.append((sel * 2 + direction) * _BIN_SPAN + bins + _BIN_SPAN // 2)
        xs.append(x[ok])
        springs.append((down.values * piston_area_m2)[ok])
        loads.append(ch.force[a:b][ok])
        models.append(
            model_spring_force[a:b][ok]
            if model_spring_force is not None
            else np.full(ok.sum(), np.nan)
        )
    key = np.concatenate(keys)
    uniq, inv = np.unique(key, return_inverse=True)
    count = np.bincount(inv)

    def mean(values: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        v = np.concatenate(values)
        good = np.isfinite(v)
        n = np.bincount(inv, weights=good.astype(float), minlength=uniq.size)
        total = np.bincount(inv, weights=np.where(good, v, 0.0), minlength=uniq.size)
        sq = np.bincount(inv, weights=np.where(good, v * v, 0.0), minlength=uniq.size)
        with np.errstate(invalid="ignore", divide="ignore"):
            m = total / n
            var = (sq - n * m * m) / (n - 1)
        return np.where(n > 0, m, np.nan), np.sqrt(np.maximum(np.where(n > 1, var, np.nan), 0))

    spring_mean, spring_std = mean(springs)
    sel_dir = uniq // _BIN_SPAN
    table = pd.DataFrame(
        {
            "accumulators": [names[k // 2] for k in sel_dir],
            "direction": np.where(sel_dir % 2 == 0, "compression", "rebound"),
            "displacement_m": mean(xs)[0],
            "n_samples": count,
            "spring_force_N": spring_mean,
            "spring_force_std_N": spring_std,
            "loadcell_force_N": mean(loads)[0],
            "model_energy_N": mean(models)[0],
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
                "accumulator pressures missing: the spring table has the load cell only",
            )
        )
    return table[SPRING_COLUMNS], findings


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
    findings: list[Finding] = []
    if segments is None or len(segments) == 0 or "kind" not in segments.columns:
        return pd.DataFrame(columns=LOOP_COLUMNS), findings
    seg = segments.sort_values("t_start_s").reset_index(drop=True)
    t = samples["time_s"].to_numpy(dtype=float)
    x = samples["displacement"].to_numpy(dtype=float)
    f = samples["force"].to_numpy(dtype=float)
    seq = samples["seq"].to_numpy().astype(np.int64)
    strokes = seg[seg["kind"] == "stroke"].reset_index(drop=True)
    rows = []
    j = 0
    cycle = 0
    while j + 1 < len(strokes):
        s1, s2 = strokes.iloc[j], strokes.iloc[j + 1]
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
            "start": a,
            "stop": b,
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
        cycle += 1
        j += 2
    table = pd.DataFrame(rows, columns=LOOP_COLUMNS)
    bad = table[table["status"] != "ok"]
    for r in iter_rows(bad):
        findings.append(
            Finding(
                "warning", "loops", f"cycle {r.cycle} ({r.group}): {r.status}", float(r.t_start_s)
            )
        )
    return table, findings


def _accs_of(valve1: bool, valve2: bool) -> str:
    return accumulator_label(valve1, valve2)

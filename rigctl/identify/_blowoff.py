"""Group ``blowoff``: the blow-off opening (cracking) pressure per direction (eq. 4.4).

From the analysis' blow-off table (``analysis.characteristics.blowoff_table``: the knee of each
direction's F–V points at one CVV current and accumulator selection, status "ok"). The knee
force is the damping force F_b = P_vfc·A_piston at cracking, whatever the current
(``model.damping.blowoff_points``), so every knee of a direction estimates the same

    P_vfc = |F_b| / A_piston,

and the model parameter is the spring preload of eq. 4.4, ``preload = P_vfc·A_m / K`` with the
seat area A_m and spring rate K of the nominal model (written beside the value: they are not
identified, only their product with the preload is). P_vfc itself is written beside it
(``blowoff_opening_{direction}_Pa``, a table value); where A_m or K is the thesis prototype's
(not in the run's model record nor ``--params``), the preload is *derived*, not measured
(``Estimate.rests_on``: no SE or interval, the group "partial").

With k ≥ 2 knees of a direction: P_vfc is their mean, its standard error their standard
deviation over √k, the 95 % interval mean ± t(0.975, k − 1)·SE; its count ``n`` is the k
knees (``KNEES``), the F–V points the analysis fitted them to are said in the residual. With
one knee the interval is the analysis' own 95 % interval of that knee
(``blowoff_force_ci_low_N``/``_high_N``, SE taken as its half-width / 1.96; it holds the F–V
systematic below already, so it is not added again);
without one the value is written with "uncertainty unknown": give runs at two or more CVV
currents, or repeats. Every knee force is an F–V force, and those carry the
analysis' systematic error, stated as 2 % (``tests/analysis/test_accuracy.py``; the same as in
``_cvv``), common to all knees: taken as uniform, SD 2 %/√3 of P_vfc, it is added in
quadrature to the SE, and to the interval as ±1.96 of it beside the t-quantile of the spread.

The opening gradient: above the knee the annular gap adds its own orifice to the parallel
paths (eq. 4.21 as ``rigctl.model.damping`` reads it),

    Q = A_v·sqrt(2(ΔP − P_vfc)/ρ) + A_tot(I)·sqrt(2·P_vfc/ρ),    Q = A_piston·v_valve,

so with P_vfc of the direction (above) and A_tot(I) of the points below the knee at the same
current (``_cvv.total_areas``), each F–V point with ΔP = |F|/A_piston above
(1 + ``ABOVE_MARGIN``)·P_vfc gives y = Q − A_tot(I)·sqrt(2P_vfc/ρ) against
x = sqrt(2(ΔP − P_vfc)/ρ), and ``blowoff_area_{compression,rebound}_m2`` is the least-squares
slope through the origin, A_v = Σxy/Σx². Its standard error: the regression's (s/√Σx²,
s² = Σ(y − A_v·x)²/(n − 1)) and, in quadrature, what moving P_vfc by its SE and all A_tot(I) by
theirs (together: one force calibration) does to A_v. ρ is the nominal model's (stated).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd

from rigctl.identify._cvv import FV_AREA_SYSTEMATIC
from rigctl.identify._result import (
    FV_POINTS,
    KNEES,
    Estimate,
    GroupResult,
    Undetermined,
    derived,
    interval,
)
from rigctl.identify._runs import Run

_DIRECTIONS = ("compression", "rebound")
#: relative SD of a knee force from the analysis' F–V force accuracy (2 %, uniform; docstring)
FV_FORCE_SYSTEMATIC = 2.0 * FV_AREA_SYSTEMATIC
#: the name of the opening pressure P_vfc of a direction (a table value: the model's parameter
#: is the preload, P_vfc·A_m/K)
OPENING_PRESSURE = "blowoff_opening_{}_Pa"
#: F–V points this far (relative) above the opening pressure determine the opening gradient
ABOVE_MARGIN = 0.02
#: fewest F–V points above the knee for the opening gradient of a direction
MIN_ABOVE_POINTS = 3


def _knees(runs: list[Run]) -> pd.DataFrame:
    parts = []
    for run in runs:
        table = run.analysis.blowoff
        if table is None or not len(table):
            continue
        ok = table[table["status"] == "ok"]
        if len(ok):
            parts.append(ok.assign(run=run.name, area=run.analysis.piston_area_m2))
    return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame()


def _gradual(runs: list[Run], direction: str) -> list[str]:
    """Where the analysis found the ``direction`` curve bending gradually (no knee: the valve
    opens progressively; ``characteristics.fit_blowoff``): "I A in RUN" per row."""
    out = []
    for run in runs:
        table = run.analysis.blowoff
        if table is None or not len(table):
            continue
        rows = table[
            (table["direction"] == direction)
            & table["status"].astype(str).str.startswith("gradual")
        ]
        out += [f"{float(c):g} A in {run.name}" for c in rows["cvv_current_A"]]
    return out


def identify_blowoff(runs: list[Run], fixed: dict[str, float]) -> GroupResult:
    """Opening pressure per direction, as the preload of eq. 4.4 (module docstring)."""
    nominal = runs[0].nominal
    knees = _knees(runs)
    estimates: list[Estimate] = []
    undetermined: list[Undetermined] = []
    k_spring, seat = nominal.blowoff_spring_rate_N_m, nominal.blowoff_seat_area_m2
    #: the thesis prototype constants a preload was converted with (``Run.rests_on``)
    derived_from: list[str] = []
    for direction in _DIRECTIONS:
        name = f"blowoff_preload_{direction}_m"
        if name in fixed:
            continue
        d = knees[knees["direction"] == direction] if len(knees) else knees
        if not len(d):
            gradual = _gradual(runs, direction)
            why = (
                f"not determined by these runs: the {direction} F–V curve bends gradually, "
                f"with no knee ({', '.join(gradual)}: the valve opens progressively, "
                "blowoff.csv gives the range), so no single opening pressure is measured"
                if gradual
                else f"not excited by these runs: no {direction} blow-off knee in the F–V "
                "points (a blow-off sweep, procedures/blowoff.toml, excites it)"
            )
            undetermined.append(Undetermined(name, "blowoff", getattr(nominal, name), "m", why))
            continue
        p = np.abs(d["blowoff_force_N"].to_numpy(dtype=float)) / d["area"].to_numpy(dtype=float)
        k = len(p)
        p_open = float(np.mean(p))
        scale = seat / k_spring  # preload per pascal
        nominal_p = getattr(nominal, name) / scale
        where = ", ".join(
            f"{c:g} A/{a}" for c, a in zip(d["cvv_current_A"], d["accumulators"], strict=True)
        )
        # the value is the mean of the k knees and its SE their scatter: n counts knees; the
        # F–V points the analysis fitted them to are said beside it
        n_points = int(d["n_points"].sum())
        where += f"; {n_points} {FV_POINTS} in their fits"
        if k >= 2:
            se_p = float(np.std(p, ddof=1) / math.sqrt(k))
            residual = f"SD {np.std(p, ddof=1) / 1e3:.1f} kPa between {k} knees ({where})"
            note = ""
        else:
            se_p = math.nan
            residual = f"one knee ({where})"
            note = (
                "uncertainty unknown: one knee has no spread; "
                "runs at two or more CVV currents give one"
            )
        low, high = interval(p_open, se_p, k - 1)
        ci = _knee_interval(d)
        with_systematic = False
        if k == 1 and ci is not None:
            # one knee: the analysis' own 95 % interval of it, which holds the F–V force
            # systematic already (``analysis.characteristics.fit_blowoff``)
            low, high = ci
            se_p = (high - low) / (2 * 1.96)
            note = (
                "one knee: the interval is the analysis' 95 % interval of that knee (fit, "
                f"shape and the F-V force systematic {FV_FORCE_SYSTEMATIC:.2%})"
            )
            with_systematic = True
        if math.isfinite(se_p) and not with_systematic:
            sys_p = FV_FORCE_SYSTEMATIC * p_open
            half_low, half_high = p_open - low, high - p_open
            low = p_open - math.hypot(half_low, 1.96 * sys_p)
            high = p_open + math.hypot(half_high, 1.96 * sys_p)
            se_p = math.hypot(se_p, sys_p)
            note = (note + "; " if note else "") + (
                f"SE and interval include the F-V force systematic {FV_FORCE_SYSTEMATIC:.2%}"
            )
        gradient = _opening_area(runs, direction, p_open, se_p, nominal, fixed)
        if isinstance(gradient, Estimate):
            estimates.append(gradient)
        elif gradient is not None:
            undetermined.append(gradient)
        used = tuple(sorted(set(d["run"])))
        preload = Estimate(
            name,
            "blowoff",
            p_open * scale,
            se_p * scale,
            low * scale,
            high * scale,
            float(getattr(nominal, name)),
            "m",
            used,
            residual,
            k,
            KNEES,
            (
                f"opening pressure {p_open / 1e6:.4g} MPa (nominal {nominal_p / 1e6:.4g} MPa"
                + (f", SE {se_p / 1e3:.1f} kPa" if math.isfinite(se_p) else "")
                + f"); preload = P·A_m/K with the nominal A_m = {seat:g} m2, "
                f"K = {k_spring:g} N/m" + (f"; {note}" if note else "")
            ),
        )
        # with the thesis' spring or seat the preload is the measured opening pressure
        # converted by them: written so that --params gives the model that pressure
        rests_on = runs[0].rests_on("blowoff_seat_area_m2", "blowoff_spring_rate_N_m")
        preload = derived(
            preload,
            rests_on,
            f"the runs determine only {OPENING_PRESSURE.format(direction)} (were A_m and K "
            "exact, its interval would be the preload's); give the valve's spring rate and "
            "seat area (the run's model record, or --params FILE) for a measured preload",
        )
        estimates.append(
            Estimate(
                OPENING_PRESSURE.format(direction),
                "blowoff",
                p_open,
                se_p,
                low,
                high,
                nominal_p,
                "Pa",
                used,
                residual,
                k,
                KNEES,
                "|F_b|/A_piston at the knee; a table value (P_vfc of eq. 4.4), not a --params "
                "name" + (f"; {note}" if note else ""),
            )
        )
        estimates.append(preload)
        derived_from += [
            n
            for n in ("blowoff_seat_area_m2", "blowoff_spring_rate_N_m")
            if runs[0].rests_on(n) and n not in derived_from
        ]
    if not estimates:
        return GroupResult(
            "blowoff",
            "not excited",
            "not excited by these runs: no blow-off knee in the F–V points",
            undetermined=undetermined,
        )
    message = f"{len(knees)} blow-off knee(s)"
    if derived_from:
        message += (
            "; the preloads are derived, not measured: the opening pressures converted with "
            "the thesis prototype's " + " and ".join(derived_from) + " (the runs give none)"
        )
    return GroupResult(
        "blowoff",
        "identified" if not (undetermined or derived_from) else "partial",
        message,
        estimates,
        undetermined,
        runs=tuple(sorted(set(knees["run"]))),
    )


def _opening_area(
    runs: list[Run],
    direction: str,
    p_open: float,
    se_p: float,
    nominal: Any,
    fixed: dict[str, float],
) -> Estimate | Undetermined | None:
    """A_v of ``direction`` from the F–V points above the knee (module docstring)."""
    from rigctl.identify._cvv import _points, points_above, total_areas

    name = f"blowoff_area_{direction}_m2"
    if name in fixed:
        return None
    rho = nominal.oil_density_kg_m3
    below, _ = _points(runs)
    a_tot = {r.current: r for r in total_areas(below, rho)}
    pts = points_above(runs, direction, p_open, ABOVE_MARGIN)
    if len(pts):
        pts = pts[pts["current"].isin(list(a_tot))]
    if len(pts) < MIN_ABOVE_POINTS:
        return Undetermined(
            name,
            "blowoff",
            getattr(nominal, name),
            "m2",
            f"not excited: fewer than {MIN_ABOVE_POINTS} {direction} F–V points above "
            f"{1 + ABOVE_MARGIN:g} x the opening pressure at a current whose area below the "
            "knee is measured (a damping-envelope run excites it)",
        )

    def fit(p: float, a_scale: float) -> tuple[float, float, int]:
        q = pts["area"].to_numpy() * pts["v"].to_numpy()
        dp = pts["f"].to_numpy() / pts["area"].to_numpy()
        a = np.array([a_tot[c].a_tot for c in pts["current"]]) * a_scale
        y = q - a * math.sqrt(2.0 * p / rho)
        x = np.sqrt(2.0 * np.clip(dp - p, 0.0, None) / rho)
        av = float(x @ y / (x @ x))
        n = len(x)
        s = float(np.sqrt(np.sum((y - av * x) ** 2) / (n - 1)))
        return av, s / math.sqrt(float(x @ x)), n

    value, se_reg, n = fit(p_open, 1.0)
    parts = [se_reg]
    if math.isfinite(se_p):
        parts.append(abs(fit(p_open + se_p, 1.0)[0] - value))
    rel_a = max(r.se / r.a_tot for r in a_tot.values() if r.a_tot > 0)
    parts.append(abs(fit(p_open, 1.0 + rel_a)[0] - value))
    se = float(np.sqrt(np.sum(np.square(parts))))
    low, high = interval(value, se, n - 1)
    currents = ", ".join(f"{c:g}" for c in sorted(set(pts["current"])))
    return Estimate(
        name,
        "blowoff",
        value,
        se,
        low,
        high,
        float(getattr(nominal, name)),
        "m2",
        tuple(sorted(set(pts["run"]))),
        f"regression SE {se_reg:.3g} m2 over {n} F–V points above the knee at {currents} A",
        n,
        FV_POINTS,
        f"slope of eq. 4.21 above the opening pressure {p_open / 1e6:.4g} MPa, with the "
        f"measured A_tot(I) below the knee and rho = {rho:g} kg/m3; the SE includes the "
        "opening pressure's and the areas' errors",
    )


def _knee_interval(d: pd.DataFrame) -> tuple[float, float] | None:
    """The analysis' 95 % interval of a single knee as opening pressures [Pa], if it has one."""
    if not {"blowoff_force_ci_low_N", "blowoff_force_ci_high_N"} <= set(d.columns):
        return None
    lo = abs(float(d["blowoff_force_ci_low_N"].iat[0])) / float(d["area"].iat[0])
    hi = abs(float(d["blowoff_force_ci_high_N"].iat[0])) / float(d["area"].iat[0])
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo == hi:
        return None
    return min(lo, hi), max(lo, hi)

"""Group ``cvv``: the valve block's effective orifice area at each CVV current (eq. 4.2, 4.3).

Below blow-off the valve block is the parallel orifice C_d·A_p and the CVV (eq. 4.21 as
``rigctl.model.damping`` reads it), one orifice of area A_tot(I) = C_d·A_p + A_CVV(I):

    Q = A_tot·sqrt(2ΔP/ρ),   Q = A_piston·v_valve,   ΔP = F/A_piston

so each F–V point (the analysis' ``fv`` table, valve-flow velocity ``valve_velocity``) below the
knee lies on v = c·sqrt(|F|), c = (A_tot/A_piston)·sqrt(2/(A_piston·ρ)). Per current, both
directions together: c by least squares through the origin, c = Σv·√F / ΣF, its standard error
s/√ΣF with s² = Σ(v − c√F)²/(n − 1), and

    A_tot = c·A_piston·sqrt(A_piston·ρ/2),    A_CVV(I) = A_tot(I) − A_tot(0 A)

with ρ of the nominal model (stated). At 0 A the CVV is shut (eq. 4.3 clipped at zero area), so
A_tot(0 A) is the parallel orifice C_d·A_p as these runs measure it; without F–V points at 0 A
the nominal C_d·A_p is taken instead, and the note says so: a strut's parallel drilling and
its discharge coefficient are known to some ±``PARALLEL_NOMINAL_TOLERANCE`` (8 %, 0.07 mm²),
taken as uniform within it, so the nominal's SE is 8 %/√3 of it, which enters every CVV area
(at 0.3 A, an area of a third of the parallel orifice's, that is ±14 % of the area at 95 %;
an independent bench whose orifice was 3.6 % below the nominal had the 0.3 A area 8.6 % low
outside an interval of ±6.6 % before). The SE of A_CVV(I) is that of A_tot(I) and A_tot(0 A)
in quadrature. The regression's standard error only sees
the scatter of the points about the orifice law; the analysis' F–V forces also carry a
systematic error, stated as 2 % (``tests/analysis/test_accuracy.py`` holds the F–V points to
2 % or 20 N of the true model). A force error of ±2 % is an area error of ±1 % (A ∝ F^−½); taken
as uniform within it, its standard deviation ``FV_AREA_SYSTEMATIC`` = 1 %/√3 is added in
quadrature to the regression's. "Below the knee": |F| < ``KNEE_FRACTION`` ×
the knee force of that direction and current where the analysis found one, else × the mean
knee force of that direction at the other currents (the knee force does not depend on the
current), else × the nominal opening pressure × A_piston (the message says which). Points
whose strut pressure clipped (cavitation) and points slower than ``MIN_SPEED_M_S`` (friction
and compressibility dominate) are left out.

Between the transducers: ΔP is p_strut less the accumulator's oil pressure, read at the
accumulator, so A_tot is the effective area of everything the oil passes between them: the
valve block, and the SV10 and lines in series with it. Their drop grows as Q² as an orifice's
does, so these points cannot tell it from the valve block's: it makes A_CVV read below the
valve's own area, most at the largest openings (an independent bench whose SV10 dropped 15 kPa
at 300 mm/s: −2 % at 1 A, −5 % at 1.5 A), and it stays in the areas written
(``BETWEEN_TRANSDUCERS``, said in each note). The model drives the same ΔP between the same
transducers, so its F–V follows the bench with them; a different SV10 or accumulator line
changes them.

What is written: the area at each current above 0 A (companion table and comments); at 0 A
(CVV shut) ``blowoff_parallel_area_m2`` = A_tot(0)/C_d is identified (C_d nominal); with areas at
four or more currents above 0 A the eq. 4.3 cubic is fitted (weighted by 1/SE) and its
coefficients written; with fewer, the coefficients stay nominal and the message says so. (The
cubic through exactly four currents has no residual to check it by: its chi-square is 0.)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from rigctl.analysis.characteristics import valve_velocity
from rigctl.identify._result import (
    CVV_CURRENTS,
    FV_POINTS,
    Estimate,
    GroupResult,
    Undetermined,
    interval,
)
from rigctl.identify._runs import Run

KNEE_FRACTION = 0.85
#: relative half-width of the nominal C_d·A_p's error when no 0 A run measures it (docstring)
PARALLEL_NOMINAL_TOLERANCE = 0.08


#: what every area written rests on (module docstring, "Between the transducers")
BETWEEN_TRANSDUCERS = (
    "an effective area between the strut and accumulator oil transducers: a drop across the "
    "SV10 and lines in series (∝ Q², as the valve's) is in it, so the valve's own area may be "
    "larger, most at the largest openings"
)
#: relative standard deviation of an area from the F–V force accuracy of the analysis (docstring)
FV_AREA_SYSTEMATIC = 0.01 / math.sqrt(3.0)
MIN_SPEED_M_S = 0.02
#: CVV currents closer than this are one setting [A]
CURRENT_ROUND = 2

_COEFFS = ("cvv_area_c3_m2_A3", "cvv_area_c2_m2_A2", "cvv_area_c1_m2_A", "cvv_area_c0_m2")
_UNITS = ("m2/A3", "m2/A2", "m2/A", "m2")


@dataclass(frozen=True)
class _Area:
    current: float
    a_tot: float
    se: float
    n: int
    rel_rms: float
    runs: tuple[str, ...]


def _points(runs: list[Run]) -> tuple[pd.DataFrame, list[str]]:
    notes: list[str] = []
    parts = []
    # the knee force does not depend on the current (eq. 4.21): a direction's knees at other
    # currents bound the points below blow-off where a current has none of its own
    every = [r.analysis.blowoff for r in runs if r.analysis.blowoff is not None]
    every = [k[k["status"] == "ok"] for k in every if len(k)]
    other = {
        d: [abs(float(f)) for k in every for f in k[k["direction"] == d]["blowoff_force_N"]]
        for d in ("compression", "rebound")
    }
    for run in runs:
        fv = run.analysis.fv
        if fv is None or not len(fv):
            continue
        area = run.analysis.piston_area_m2
        nom = run.nominal
        from rigctl.model.damping import blowoff_points

        knees = run.analysis.blowoff
        ok = knees[knees["status"] == "ok"] if len(knees) else knees
        cur = fv["cvv_current_A"].round(CURRENT_ROUND)
        limit = np.empty(len(fv))
        for j, (direction, c, accs) in enumerate(
            zip(fv["direction"], cur, fv["accumulators"], strict=True)
        ):
            k = (
                ok[
                    (ok["direction"] == direction)
                    & (ok["cvv_current_A"].round(CURRENT_ROUND) == c)
                    & (ok["accumulators"] == accs)
                ]
                if len(ok)
                else ok
            )
            if len(k):
                limit[j] = abs(float(k["blowoff_force_N"].iat[0]))
            elif other[direction]:
                limit[j] = float(np.mean(other[direction]))
                note = (
                    f"no knee at {c:g} A {direction}: the knees at the other currents bound the "
                    "points below blow-off there"
                )
                if note not in notes:
                    notes.append(note)
            else:
                comp, reb = blowoff_points(min(float(c), nom.cvv_max_current_A), nom)
                limit[j] = abs(comp.force_N if direction == "compression" else reb.force_N)
                note = (
                    f"no knee at {c:g} A {direction}: the nominal opening pressure bounds "
                    "the points below blow-off there"
                )
                if note not in notes:
                    notes.append(note)
        v = np.abs(valve_velocity(fv))
        f = np.abs(fv["force_N"].to_numpy(dtype=float))
        clipped = fv["notes"].astype(str).str.contains("clipped").to_numpy()
        keep = (f < KNEE_FRACTION * limit) & (v >= MIN_SPEED_M_S) & ~clipped & np.isfinite(v * f)
        if keep.any():
            parts.append(
                pd.DataFrame(
                    {
                        "current": cur.to_numpy()[keep],
                        "v": v[keep],
                        "f": f[keep],
                        "area": area,
                        "run": run.name,
                    }
                )
            )
    return (pd.concat(parts, ignore_index=True) if parts else pd.DataFrame()), notes


def total_areas(pts: pd.DataFrame, rho: float) -> list[_Area]:
    """A_tot per current from the points below blow-off (``_points``), module docstring."""
    rows: list[_Area] = []
    if pts.empty:
        return rows
    for current, g in pts.groupby("current"):  # current: the group key, a float
        n = len(g)
        if n < 2:
            continue
        v, sf = g["v"].to_numpy(), np.sqrt(g["f"].to_numpy())
        area = float(g["area"].iat[0])
        c = float(v @ sf / (sf @ sf))
        s = float(np.sqrt(np.sum((v - c * sf) ** 2) / (n - 1)))
        scale = area * math.sqrt(area * rho / 2.0)
        rows.append(
            _Area(
                float(current),  # type: ignore[arg-type]
                c * scale,
                math.hypot(s / math.sqrt(float(sf @ sf)), FV_AREA_SYSTEMATIC * c) * scale,
                n,
                s / float(np.mean(v)),
                tuple(sorted(set(g["run"]))),
            )
        )
    return rows


def points_above(runs: list[Run], direction: str, p_open: float, margin: float) -> pd.DataFrame:
    """F–V points of ``direction`` whose pressure drop exceeds (1 + margin)·``p_open`` [Pa]:
    current (rounded), |valve velocity|, |force|, piston area, run; cavitated points left out."""
    parts = []
    for run in runs:
        fv = run.analysis.fv
        if fv is None or not len(fv):
            continue
        area = run.analysis.piston_area_m2
        v = np.abs(valve_velocity(fv))
        f = np.abs(fv["force_N"].to_numpy(dtype=float))
        clipped = fv["notes"].astype(str).str.contains("clipped").to_numpy()
        ok = fv["status"].to_numpy() == "ok" if "status" in fv.columns else np.ones(len(fv), bool)
        keep = (
            (fv["direction"].to_numpy() == direction)
            & (f > (1.0 + margin) * p_open * area)
            & ~clipped
            & ok
            & np.isfinite(v * f)
        )
        if keep.any():
            parts.append(
                pd.DataFrame(
                    {
                        "current": fv["cvv_current_A"].round(CURRENT_ROUND).to_numpy()[keep],
                        "v": v[keep],
                        "f": f[keep],
                        "area": area,
                        "run": run.name,
                    }
                )
            )
    return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame()


def identify_cvv(runs: list[Run], fixed: dict[str, float]) -> GroupResult:
    """Effective area per current, A_p from 0 A, eq. 4.3 when four currents (module docstring)."""
    nominal = runs[0].nominal
    pts, notes = _points(runs)
    rho, cd = nominal.oil_density_kg_m3, nominal.discharge_coefficient
    a_par = cd * nominal.blowoff_parallel_area_m2
    names = ["blowoff_parallel_area_m2", *_COEFFS]
    if pts.empty:
        return GroupResult(
            "cvv",
            "not excited",
            "not excited by these runs: no F–V point below blow-off faster than "
            f"{MIN_SPEED_M_S:g} m/s (a damping-envelope run excites it)",
            undetermined=[
                Undetermined(n, "cvv", getattr(nominal, n), "", "not excited by these runs")
                for n in names
                if n not in fixed
            ],
        )
    rows = total_areas(pts, rho)
    if not rows:
        return GroupResult(
            "cvv", "not excited", "fewer than two F–V points below blow-off at every current"
        )
    estimates: list[Estimate] = []
    undetermined: list[Undetermined] = []
    lines = []
    zero = [r for r in rows if r.current == 0.0]
    if zero:
        base, base_se = zero[0].a_tot, zero[0].se
        base_note = (
            f"A_tot(I) - A_tot(0 A), A_tot(0 A) = {base:.4g} m2 measured in these runs "
            f"(the parallel orifice), rho = {rho:g} kg/m3"
        )
    else:
        base, base_se = a_par, PARALLEL_NOMINAL_TOLERANCE * a_par / math.sqrt(3.0)
        base_note = (
            f"A_tot(I) - C_d*A_p with the nominal C_d*A_p = {a_par:g} m2 (no F-V points at "
            f"0 A measure it: its error, taken as ±{PARALLEL_NOMINAL_TOLERANCE:.0%} uniform, "
            f"SE {base_se:.2g} m2, is in the SE), rho = {rho:g} kg/m3"
        )
    above: list[_Area] = []
    for r in rows:
        if r.current == 0.0:
            continue
        a_cvv = r.a_tot - base
        se = math.hypot(r.se, base_se)
        above.append(_Area(r.current, a_cvv, se, r.n, r.rel_rms, r.runs))
        low, high = interval(a_cvv, se, r.n - 1)
        lines.append(
            f"A_CVV({r.current:g} A) = {a_cvv * 1e6:.4g} mm2 (SE {se * 1e6:.3g} mm2, "
            f"95 % {low * 1e6:.4g}..{high * 1e6:.4g} mm2, {r.n} points)"
        )
        estimates.append(
            Estimate(
                f"cvv_area_at_{r.current:g}A_m2",
                "cvv",
                a_cvv,
                se,
                low,
                high,
                float(_nominal_area(nominal, r.current)),
                "m2",
                r.runs,
                f"relative RMS {r.rel_rms:.2%} of the valve velocity over {r.n} points",
                r.n,
                FV_POINTS,
                base_note + "; " + BETWEEN_TRANSDUCERS + "; a table value, not a --params name",
            )
        )
    name = "blowoff_parallel_area_m2"
    if zero and name not in fixed:
        r = zero[0]
        value = r.a_tot / cd
        low, high = interval(value, r.se / cd, r.n - 1)
        lines.insert(
            0,
            f"C_d*A_p = A_tot(0 A) = {r.a_tot * 1e6:.4g} mm2 (SE {r.se * 1e6:.3g} mm2, "
            f"{r.n} points)",
        )
        estimates.append(
            Estimate(
                name,
                "cvv",
                value,
                r.se / cd,
                low,
                high,
                nominal.blowoff_parallel_area_m2,
                "m2",
                r.runs,
                f"relative RMS {r.rel_rms:.2%} over {r.n} points at 0 A",
                r.n,
                FV_POINTS,
                f"A_tot(0 A)/C_d, C_d = {cd:g} nominal (the CVV is shut at 0 A)",
            )
        )
    elif name not in fixed:
        undetermined.append(
            Undetermined(name, "cvv", nominal.blowoff_parallel_area_m2, "m2", "no run at 0 A")
        )
    free = [c for c in _COEFFS if c not in fixed]
    if len(above) >= 4 and len(free) == len(_COEFFS):
        estimates += _cubic(above, nominal)
    else:
        reason = (
            f"eq. 4.3 needs areas at four or more currents above 0 A; these runs give {len(above)}"
            if len(above) < 4
            else "a coefficient is fixed by --fix: the cubic is fitted only as a whole"
        )
        for coeff, unit in zip(_COEFFS, _UNITS, strict=True):
            if coeff not in fixed:
                undetermined.append(
                    Undetermined(coeff, "cvv", getattr(nominal, coeff), unit, reason)
                )
    message = "; ".join(lines + notes)
    return GroupResult(
        "cvv",
        "partial" if undetermined else "identified",
        message,
        estimates,
        undetermined,
        runs=tuple(sorted(set(pts["run"]))),
    )


def _nominal_area(params: object, current: float) -> float:
    from rigctl.model.damping import cvv_area

    return float(cvv_area(current, params))  # type: ignore[arg-type]


def _cubic(above: list[_Area], nominal: object) -> list[Estimate]:
    """Eq. 4.3 through the CVV areas above 0 A (``a_tot`` holds A_CVV here), weighted by 1/SE
    (``numpy.polyfit``).

    The covariance is the unscaled one (the SEs are taken as known), so the intervals use the
    normal quantile (``interval`` with a large dof).
    """
    cur = np.array([r.current for r in above])
    area = np.array([r.a_tot for r in above])
    se = np.array([r.se for r in above])
    coef, cov = np.polyfit(cur, area, 3, w=1.0 / se, cov="unscaled")
    sd = np.sqrt(np.diag(cov))
    chi = float(np.sum(((np.polyval(coef, cur) - area) / se) ** 2))
    runs = tuple(sorted({n for r in above for n in r.runs}))
    out = []
    for name, unit, c, e in zip(_COEFFS, _UNITS, coef, sd, strict=True):
        low, high = interval(float(c), float(e), 10**6)
        out.append(
            Estimate(
                name,
                "cvv",
                float(c),
                float(e),
                low,
                high,
                float(getattr(nominal, name)),
                unit,
                runs,
                f"chi-square {chi:.2f} over {len(above)} currents (4 coefficients)",
                len(above),
                CVV_CURRENTS,
                "eq. 4.3 weighted by 1/SE of each current's area",
            )
        )
    return out

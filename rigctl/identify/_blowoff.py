"""Group ``blowoff``: the blow-off opening (cracking) pressure per direction (eq. 4.4).

From the analysis' blow-off table (``analysis.characteristics.blowoff_table``: the knee of each
direction's F–V points at one CVV current and accumulator selection, status "ok"). The knee
force is the damping force F_b = P_vfc·A_piston at cracking, whatever the current
(``model.damping.blowoff_points``), so every knee of a direction estimates the same

    P_vfc = |F_b| / A_piston,

and the model parameter is the spring preload of eq. 4.4, ``preload = P_vfc·A_m / K`` with the
seat area A_m and spring rate K of the nominal model (written beside the value: they are not
identified, only their product with the preload is).

With k ≥ 2 knees of a direction: P_vfc is their mean, its standard error their standard
deviation over √k, the 95 % interval mean ± t(0.975, k − 1)·SE. With one knee the interval is the
analysis' own 95 % interval of that knee (``blowoff_force_ci_low_N``/``_high_N``, SE taken as
its half-width / 1.96); without one the value is written with "uncertainty unknown": give runs
at two or more CVV currents, or repeats.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from rigctl.identify._result import Estimate, GroupResult, Undetermined, interval
from rigctl.identify._runs import Run

_DIRECTIONS = ("compression", "rebound")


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


def identify_blowoff(runs: list[Run], fixed: dict[str, float]) -> GroupResult:
    """Opening pressure per direction, as the preload of eq. 4.4 (module docstring)."""
    nominal = runs[0].nominal
    knees = _knees(runs)
    estimates: list[Estimate] = []
    undetermined: list[Undetermined] = []
    k_spring, seat = nominal.blowoff_spring_rate_N_m, nominal.blowoff_seat_area_m2
    for direction in _DIRECTIONS:
        name = f"blowoff_preload_{direction}_m"
        if name in fixed:
            continue
        d = knees[knees["direction"] == direction] if len(knees) else knees
        if not len(d):
            undetermined.append(
                Undetermined(
                    name,
                    "blowoff",
                    getattr(nominal, name),
                    "m",
                    f"not excited by these runs: no {direction} blow-off knee in the F–V points "
                    "(a blow-off sweep, procedures/blowoff.toml, excites it)",
                )
            )
            continue
        p = np.abs(d["blowoff_force_N"].to_numpy(dtype=float)) / d["area"].to_numpy(dtype=float)
        k = len(p)
        p_open = float(np.mean(p))
        scale = seat / k_spring  # preload per pascal
        nominal_p = getattr(nominal, name) / scale
        where = ", ".join(
            f"{c:g} A/{a}" for c, a in zip(d["cvv_current_A"], d["accumulators"], strict=True)
        )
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
        if k == 1 and ci is not None:
            # one knee: the analysis' own 95 % interval of it (its fit's profile)
            low, high = ci
            se_p = (high - low) / (2 * 1.96)
            note = "one knee: the interval is the analysis' 95 % interval of that knee"
        estimates.append(
            Estimate(
                name,
                "blowoff",
                p_open * scale,
                se_p * scale,
                low * scale,
                high * scale,
                float(getattr(nominal, name)),
                "m",
                tuple(sorted(set(d["run"]))),
                residual,
                int(d["n_points"].sum()),
                (
                    f"opening pressure {p_open / 1e6:.4g} MPa (nominal {nominal_p / 1e6:.4g} MPa"
                    + (f", SE {se_p / 1e3:.1f} kPa" if math.isfinite(se_p) else "")
                    + f"); preload = P·A_m/K with the nominal A_m = {seat:g} m2, "
                    f"K = {k_spring:g} N/m" + (f"; {note}" if note else "")
                ),
            )
        )
    if not estimates:
        return GroupResult(
            "blowoff",
            "not excited",
            "not excited by these runs: no blow-off knee in the F–V points",
            undetermined=undetermined,
        )
    return GroupResult(
        "blowoff",
        "identified" if not undetermined else "partial",
        f"{len(knees)} blow-off knee(s)",
        estimates,
        undetermined,
        runs=tuple(sorted(set(knees["run"]))),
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

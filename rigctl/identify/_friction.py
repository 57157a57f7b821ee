"""Group ``friction``: static and dynamic seal friction per direction (thesis 4.2, fig. 4.11).

From the analysis' friction table (``analysis.characteristics.friction_tables``: friction =
load cell − p_strut·A_piston over each constant-velocity region) of every run:

The model's look-up (``rigctl.model.friction``) per direction is
``|F|(v) = F_s·|v|/v_p`` up to the peak velocity v_p, ``F_d + (F_s − F_d)·e(v)`` above it with
``e(v) = exp(−(|v| − v_p)/v_d)``; v_p and v_d are those of the nominal model (stated in the
output), so each measured region value is turned into the level it implies:

* static, per direction: from the region of largest friction magnitude (the stick-slip peak
  as far as the velocities tested resolve it), ``F_s = |F|·v_p/|v|`` (|v| <= v_p) or
  ``F_s = F_d + (|F| − F_d)/e(v)`` above; a region far from v_p leaves F_s resting on v_p, v_d
  (the note gives the velocity). Its standard error is the region's sample standard deviation over
  √(n/``SAMPLES_PER_INDEPENDENT``) (the analysis' own ``friction_se_N`` where its table has
  one): the load cell is low-passed at 400 Hz, at 2 kHz about
  every 2.5th sample is an independent error; 5 is taken to stay on the safe side.
* dynamic, per direction: the mean over the regions faster than
  ``DYNAMIC_FRICTION_MIN_M_S`` of ``F_d = (|F| − F_s·e(v))/(1 − e(v))`` (the remaining decay of
  the peak removed: 1.5 N at 0.2 m/s with the thesis scales), averaged first per test
  condition (run, accumulator selection, CVV current: the extraction's small error depends on
  the pressure level and its rate, 1-2 N between conditions on the simulated bench) and then
  over the k conditions; its standard error the standard deviation of the condition means
  over √k (k ≥ 2; with one condition, that of its regions; with one region, the region's own
  standard error as for static).

95 % intervals: value ± t(0.975, dof)·SE with dof = k − 1 (dynamic, k ≥ 2), else n/5 − 1.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from rigctl.analysis.characteristics import DYNAMIC_FRICTION_MIN_M_S
from rigctl.identify._result import Estimate, GroupResult, Undetermined, interval
from rigctl.identify._runs import Run
from rigctl.model.params import StrutParams

SAMPLES_PER_INDEPENDENT = 5

_SIGN = {"compression": 1.0, "rebound": -1.0}


def _table(runs: list[Run]) -> pd.DataFrame:
    parts = []
    for run in runs:
        fr = run.analysis.friction
        if fr is None or not len(fr):
            continue
        reg = run.analysis.regions
        idx = fr["region"].to_numpy(dtype=int)
        n = (reg["stop"].to_numpy()[idx] - reg["start"].to_numpy()[idx]).astype(int)
        parts.append(fr.assign(run=run.name, n_samples=n))
    return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame()


def identify_friction(runs: list[Run], fixed: dict[str, float]) -> GroupResult:
    """Static and dynamic friction per direction (module docstring)."""
    table = _table(runs)
    nominal = runs[0].nominal
    names = [
        f"friction_{kind}_{d}_N"
        for kind in ("static", "dynamic")
        for d in ("compression", "rebound")
    ]
    if table.empty:
        return GroupResult(
            "friction",
            "not excited",
            "not excited by these runs: no constant-velocity region with load cell and strut "
            "pressure (a friction run, procedures/friction.toml, excites it)",
            undetermined=[
                Undetermined(n, "friction", getattr(nominal, n), "N", "not excited by these runs")
                for n in names
                if n not in fixed
            ],
        )
    estimates: list[Estimate] = []
    undetermined: list[Undetermined] = []
    for direction, sign in _SIGN.items():
        d = table[table["direction"] == direction]
        static = f"friction_static_{direction}_N"
        dynamic = f"friction_dynamic_{direction}_N"
        if not len(d):
            for n in (static, dynamic):
                if n not in fixed:
                    undetermined.append(
                        Undetermined(
                            n, "friction", getattr(nominal, n), "N", f"no {direction} stroke"
                        )
                    )
            continue
        k = int(np.argmax(sign * d["friction_N"].to_numpy(dtype=float)))
        peak_row = d.iloc[k]
        f_s = fixed.get(static, abs(float(peak_row["friction_N"])))
        f_d = fixed.get(dynamic, float(getattr(nominal, dynamic)))
        fast = d[np.abs(d["velocity_m_s"].to_numpy(dtype=float)) >= DYNAMIC_FRICTION_MIN_M_S]
        for _ in range(3):  # F_s and F_d each correct the other (a fixed point, settles fast)
            if static not in fixed:
                f_s = _static(peak_row, f_d, nominal)
            if dynamic not in fixed and len(fast):
                f_d = float(np.mean(_dynamic(fast, f_s, nominal)))
        if static not in fixed:
            row = peak_row
            value = f_s
            se, dof = _region_se(row)
            se *= _static_gain(row, nominal)
            low, high = interval(value, se, dof)
            estimates.append(
                Estimate(
                    static,
                    "friction",
                    value,
                    se,
                    low,
                    high,
                    float(getattr(nominal, static)),
                    "N",
                    (str(row["run"]),),
                    f"sample SD {float(row['friction_std_N']):.1f} N over "
                    f"{int(row['n_samples'])} samples of the region",
                    int(row["n_samples"]),
                    f"from the largest {direction} friction over the velocities tested, "
                    f"{abs(float(row['friction_N'])):.1f} N at "
                    f"{abs(float(row['velocity_m_s'])) * 1e3:.3g} mm/s, with the nominal "
                    f"v_p = {nominal.friction_peak_velocity_m_s:g} m/s, "
                    f"v_d = {nominal.friction_decay_velocity_m_s:g} m/s",
                )
            )
        if dynamic not in fixed:
            if not len(fast):
                undetermined.append(
                    Undetermined(
                        dynamic,
                        "friction",
                        getattr(nominal, dynamic),
                        "N",
                        f"not excited: no {direction} stroke faster than "
                        f"{DYNAMIC_FRICTION_MIN_M_S:g} m/s",
                    )
                )
                continue
            vals = _dynamic(fast, f_s, nominal)
            cond = fast.assign(
                level=vals, cur=fast["cvv_current_A"].astype(float).round(2)
            ).groupby(["run", "accumulators", "cur"])["level"]
            means = cond.mean().to_numpy(dtype=float)
            if len(means) >= 2:
                value = float(np.mean(means))
                se = float(np.std(means, ddof=1) / math.sqrt(len(means)))
                dof = len(means) - 1
                residual = (
                    f"SD {np.std(means, ddof=1):.1f} N between {len(means)} test conditions "
                    f"({len(vals)} regions)"
                )
            elif len(vals) >= 2:
                value = float(np.mean(vals))
                se = float(np.std(vals, ddof=1) / math.sqrt(len(vals)))
                dof = len(vals) - 1
                residual = f"SD {np.std(vals, ddof=1):.1f} N between {len(vals)} regions"
            else:
                value = float(vals[0])
                se, dof = _region_se(fast.iloc[0])
                residual = f"sample SD {float(fast['friction_std_N'].iat[0]):.1f} N, one region"
            low, high = interval(value, se, dof)
            estimates.append(
                Estimate(
                    dynamic,
                    "friction",
                    value,
                    se,
                    low,
                    high,
                    float(getattr(nominal, dynamic)),
                    "N",
                    tuple(sorted(set(fast["run"]))),
                    residual,
                    int(fast["n_samples"].sum()),
                    f"mean over {len(vals)} region(s) faster than {DYNAMIC_FRICTION_MIN_M_S:g} m/s",
                )
            )
    status = "identified" if not undetermined else ("partial" if estimates else "not excited")
    message = (
        f"{len(estimates)} friction value(s) from {len(table)} constant-velocity regions"
        if estimates
        else "no friction value determined by these runs"
    )
    return GroupResult(
        "friction",
        status,
        message,
        estimates,
        undetermined,
        runs=tuple(sorted(set(table["run"]))),
    )


def _decay(speed: np.ndarray, nominal: StrutParams) -> np.ndarray:
    v_p, v_d = nominal.friction_peak_velocity_m_s, nominal.friction_decay_velocity_m_s
    return np.exp(-(speed - v_p) / v_d)


def _static(row: pd.Series, f_d: float, nominal: StrutParams) -> float:
    speed, mag = abs(float(row["velocity_m_s"])), abs(float(row["friction_N"]))
    v_p = nominal.friction_peak_velocity_m_s
    if speed <= v_p:
        return mag * v_p / speed
    return f_d + (mag - f_d) / float(_decay(np.array([speed]), nominal)[0])


def _static_gain(row: pd.Series, nominal: StrutParams) -> float:
    """dF_s/d|F| of ``_static``: how the region's error carries into F_s."""
    speed, v_p = abs(float(row["velocity_m_s"])), nominal.friction_peak_velocity_m_s
    if speed <= v_p:
        return v_p / speed
    return 1.0 / float(_decay(np.array([speed]), nominal)[0])


def _dynamic(fast: pd.DataFrame, f_s: float, nominal: StrutParams) -> np.ndarray:
    speed = np.abs(fast["velocity_m_s"].to_numpy(dtype=float))
    mag = np.abs(fast["friction_N"].to_numpy(dtype=float))
    e = _decay(speed, nominal)
    return np.asarray((mag - f_s * e) / (1.0 - e), dtype=float)


def _region_se(row: pd.Series) -> tuple[float, int]:
    """The region's standard error: the analysis' own (``friction_se_N``, from its effective
    sample count) where the table has it, else SD/√(n/``SAMPLES_PER_INDEPENDENT``)."""
    n_eff = int(row["n_samples"]) // SAMPLES_PER_INDEPENDENT
    if n_eff < 2:
        return math.nan, 0
    se = float(row["friction_se_N"]) if "friction_se_N" in row.index else math.nan
    if not math.isfinite(se):
        se = float(row["friction_std_N"]) / math.sqrt(n_eff)
    return se, n_eff - 1

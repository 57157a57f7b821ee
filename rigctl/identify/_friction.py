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
  (the note gives the velocity), and when it keeps less than ``MIN_PEAK_LEFT`` of the peak
  (e(v) below it) F_s is not determined and stays nominal. Its standard error is the
  region's sample standard deviation over √(n/``SAMPLES_PER_INDEPENDENT``) (the analysis' own
  ``friction_se_N`` where its table has one): the load cell is low-passed at 400 Hz, at 2 kHz
  about every 2.5th sample is an independent error; 5 is taken to stay on the safe side.
  That SE holds v_p and v_d at their nominal values: the runs do not determine them and the
  model record states no uncertainty for them (its source: "read off fig. 4.11"), so no
  number is made up for them here; the note gives dF_s/dv_p and dF_s/dv_d instead
  (``_shape_sensitivity``), with which an uncertainty of v_p, v_d carries into F_s, and says
  "not propagated: no uncertainty stated for v_p, v_d" and where none was found. From a
  region far above v_p it is large: at 50 mm/s with the thesis scales F_s moves by about
  12 N per 10 mm/s of v_d, against an SE of 0.4 N.
  Where a standard error of v_p or v_d is stated (the ``[standard_error]`` table of the
  parameter file, ``rigctl identify --params FILE``), it is carried into F_s to first order:
  SE² = SE_stat² + (dF_s/dv_p·σ_vp)² + (dF_s/dv_d·σ_vd)², the derivatives central differences
  (``_shape_gradient``, within 1e-4 of the look-up's own derivative) and F_d held (its own
  dependence on F_s is the 1.5 N decay above).
  No correlation of v_p and v_d is stated anywhere (identify does not identify them, so its
  correlation table has none): they are taken as uncorrelated and the note says so. The note
  gives each σ, its source and each term; the interval's dof is Welch-Satterthwaite's with
  the stated σ as exactly known (its dof infinite): ν = SE⁴ / (SE_stat⁴ / ν_stat).
* dynamic, per direction: from the regions faster than ``DYNAMIC_FRICTION_MIN_M_S``, each
  turned into the level it implies, ``F_d,i = (|F_i| − F_s·e(v_i))/(1 − e(v_i))`` (the
  remaining decay of the peak removed: 1.5 N at 0.2 m/s with the thesis scales). Friction is
  the load cell less p_strut·A_piston, two channels through different filters; what their
  delay compensation leaves is a small relative time shift δ, and with it an error
  δ·A·ṗ_strut that grows with the pressure rate of the region (on the simulated bench
  δ ≈ 35 µs: +1 to +2 N at 30-50 kN/s, the same sign as the friction in both directions).
  So the levels are regressed on the region's |A·ṗ_strut| (its least-squares slope over the
  region, the analysis' ``pressure_rate_N_s``), ``F_d,i = F_d + β·|A·ṗ_strut,i|``, and F_d is
  the intercept (the level at zero pressure rate) with its regression standard error,
  dof = k − 2: the analysis' own fit (``analysis.characteristics.pressure_rate_fit``, which
  ``rigctl analyze`` uses for its dynamic friction too). This needs its
  ``MIN_RATE_FIT_REGIONS`` (three) or more regions whose rates differ by its
  ``MIN_RATE_SPREAD`` (1.5 times) or more; otherwise the mean of the levels
  per test condition (run, accumulator selection, CVV current), its SE the SD of the k
  condition means over √k (k ≥ 2; with one condition, that of its regions; with one region,
  the region's own standard error as for static), and the note says the rate error is not
  removed.

95 % intervals: value ± t(0.975, dof)·SE with dof = k − 1 (dynamic, k ≥ 2), else n/5 − 1.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from rigctl.analysis.characteristics import (
    DYNAMIC_FRICTION_MIN_M_S,
    PressureRateFit,
    pressure_rate_fit,
)
from rigctl.identify._result import Estimate, GroupResult, Undetermined, interval
from rigctl.identify._runs import CARRIED_STANDARD_ERRORS, Run
from rigctl.model.params import StrutParams

SAMPLES_PER_INDEPENDENT = 5

#: the static friction is identified from a region that keeps at least this fraction of the
#: stick-slip peak over the dynamic level, e(v) = exp(−(|v| − v_p)/v_d); below it F_s would
#: rest on the nominal v_d (a gain 1/e(v) on the region's value and on any error of v_d)
MIN_PEAK_LEFT = 0.25

#: relative step of v_p and v_d for the sensitivity of F_s to them
SHAPE_STEP = 0.01

_SIGN = {"compression": 1.0, "rebound": -1.0}


def _table(runs: list[Run]) -> pd.DataFrame:
    parts = []
    for run in runs:
        fr = run.analysis.friction
        if fr is None or not len(fr):
            continue
        reg = run.analysis.regions
        idx = fr["region"].to_numpy(dtype=int)
        start = reg["start"].to_numpy()[idx].astype(int)
        stop = reg["stop"].to_numpy()[idx].astype(int)
        parts.append(fr.assign(run=run.name, n_samples=stop - start))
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
        f_d_static = f_d  # the dynamic level F_s was last solved with
        for _ in range(3):  # F_s and F_d each correct the other (a fixed point, settles fast)
            if static not in fixed:
                f_s = _static(peak_row, f_d, nominal)
                f_d_static = f_d
            if dynamic not in fixed and len(fast):
                f_d = float(np.mean(_dynamic(fast, f_s, nominal)))
        peak_speed = abs(float(peak_row["velocity_m_s"]))
        peak_left = float(_decay(np.array([peak_speed]), nominal)[0])
        if (
            static not in fixed
            and peak_speed > nominal.friction_peak_velocity_m_s
            and (peak_left < MIN_PEAK_LEFT)
        ):
            undetermined.append(
                Undetermined(
                    static,
                    "friction",
                    getattr(nominal, static),
                    "N",
                    f"not determined by these runs: their largest {direction} friction, "
                    f"{abs(float(peak_row['friction_N'])):.1f} N at {peak_speed * 1e3:.3g} mm/s, "
                    f"keeps {peak_left:.0%} of the stick-slip peak (the nominal v_d = "
                    f"{nominal.friction_decay_velocity_m_s:g} m/s), under "
                    f"{MIN_PEAK_LEFT:.0%}: F_s would rest on v_d, not on the data "
                    "(slow strokes from rest, procedures/friction.toml, excite it)",
                )
            )
        elif static not in fixed:
            row = peak_row
            value = f_s
            se, dof = _region_se(row)
            se *= _static_gain(row, nominal)
            se, dof, shape = _shape_uncertainty(row, f_d, f_d_static, runs[0], se, dof)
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
                    f"v_d = {nominal.friction_decay_velocity_m_s:g} m/s; " + shape,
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
            rates = np.abs(fast["pressure_rate_N_s"].to_numpy(dtype=float))
            fit = pressure_rate_fit(vals, rates)
            cond = fast.assign(
                level=vals, cur=fast["cvv_current_A"].astype(float).round(2)
            ).groupby(["run", "accumulators", "cur"])["level"]
            means = cond.mean().to_numpy(dtype=float)
            how = f"mean over {len(vals)} region(s) faster than {DYNAMIC_FRICTION_MIN_M_S:g} m/s"
            if isinstance(fit, PressureRateFit):
                value, se, beta = fit.value, fit.se, fit.slope
                dof = fit.n - 2
                residual = (
                    f"SD {fit.residual_sd:.1f} N about the line over {fit.n} regions "
                    f"(|A*dp/dt| {fit.rate_min_N_s / 1e3:.3g}-{fit.rate_max_N_s / 1e3:.3g} kN/s)"
                )
                how = (
                    f"intercept at zero pressure rate of the levels of {len(vals)} region(s) "
                    f"faster than {DYNAMIC_FRICTION_MIN_M_S:g} m/s, slope "
                    f"{beta * 1e6:.3g} N per MN/s (a load-cell/pressure timing skew of "
                    f"{beta * 1e6:.3g} us)"
                )
            elif len(means) >= 2:
                value = float(np.mean(means))
                se = float(np.std(means, ddof=1) / math.sqrt(len(means)))
                dof = len(means) - 1
                residual = (
                    f"SD {np.std(means, ddof=1):.1f} N between {len(means)} test conditions "
                    f"({len(vals)} regions)"
                )
                how += f"; the pressure-rate error is not removed: {fit}"
            elif len(vals) >= 2:
                value = float(np.mean(vals))
                se = float(np.std(vals, ddof=1) / math.sqrt(len(vals)))
                dof = len(vals) - 1
                residual = f"SD {np.std(vals, ddof=1):.1f} N between {len(vals)} regions"
                how += f"; the pressure-rate error is not removed: {fit}"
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
                    how,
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


#: the look-up's shape parameters whose stated uncertainty carries into the static friction
SHAPE = CARRIED_STANDARD_ERRORS
_SYMBOL = {"friction_peak_velocity_m_s": "v_p", "friction_decay_velocity_m_s": "v_d"}


def _one_sided(row: pd.Series, f_d: float, nominal: StrutParams, name: str) -> tuple[float, float]:
    """dF_s/d(name) of ``_static`` [N per m/s], forward and backward differences of
    ``SHAPE_STEP`` relative."""
    v = float(getattr(nominal, name))
    h = SHAPE_STEP * v
    mid = _static(row, f_d, nominal)
    up = (_static(row, f_d, nominal.replace({name: v + h})) - mid) / h
    down = (mid - _static(row, f_d, nominal.replace({name: v - h}))) / h
    return up, down


def _shape_sensitivity(row: pd.Series, f_d: float, nominal: StrutParams) -> tuple[float, float]:
    """|dF_s/dv_p| and |dF_s/dv_d| [N per m/s] of ``_static`` at the nominal shape, in the
    note's words: the larger of the one-sided differences (where v_p crosses the region's
    velocity the kink of the look-up makes the two sides differ)."""
    out = [max(abs(u), abs(d)) for u, d in (_one_sided(row, f_d, nominal, n) for n in SHAPE)]
    return out[0], out[1]


def _shape_gradient(row: pd.Series, f_d: float, nominal: StrutParams) -> tuple[float, float]:
    """dF_s/dv_p and dF_s/dv_d [N per m/s] of ``_static`` at the nominal shape, signed, for
    carrying σ_vp, σ_vd into F_s: the central difference, or where the step of v_p crosses the
    region's velocity (the look-up's kink) the one-sided difference of larger magnitude."""
    speed = abs(float(row["velocity_m_s"]))
    v_p = nominal.friction_peak_velocity_m_s
    out = []
    for name in SHAPE:
        up, down = _one_sided(row, f_d, nominal, name)
        kink = name == "friction_peak_velocity_m_s" and abs(speed - v_p) <= SHAPE_STEP * v_p
        out.append((up if abs(up) >= abs(down) else down) if kink else (up + down) / 2)
    return out[0], out[1]


def _shape_uncertainty(
    row: pd.Series, f_d: float, f_d_static: float, run: Run, se_stat: float, dof_stat: int
) -> tuple[float, int, str]:
    """The static friction's SE and dof with the stated uncertainties of v_p, v_d carried in
    (module docstring), and how it rests on them, in words.

    ``f_d_static``: the dynamic level the F_s written was solved with (the derivatives are
    those of that F_s); ``f_d``: the last one, with which the words without a stated σ give
    the sensitivities as they always have. Without a stated uncertainty the SE is
    conditional on the nominal shape (as the words say) and the sensitivities let the user
    carry an uncertainty of their own into F_s."""
    nominal = run.nominal
    stated = {n: run.stated_se[n] for n in SHAPE if n in run.stated_se}
    grad = _shape_gradient(row, f_d_static, nominal)
    # the words of a propagated SE give the derivatives it used; without one, as before
    d_p, d_d = (abs(g) for g in grad) if stated else _shape_sensitivity(row, f_d, nominal)
    changes = (
        f"F_s changes by {d_p * 1e-3:.3g} N per mm/s of v_p and "
        f"{d_d * 1e-2:.3g} N per 10 mm/s of v_d"
    )
    if run.params_file is None:
        nowhere = f"{run.nominal_source}; no --params file"
    elif run.stated_se:
        nowhere = f"the [standard_error] table of --params {run.params_file} gives none"
    else:
        nowhere = f"--params {run.params_file} has no [standard_error] table"
    if not stated:
        return (
            se_stat,
            dof_stat,
            "the SE holds v_p and v_d at their nominal values (the model record states no "
            f"uncertainty for them): {changes}; not propagated: no uncertainty stated for "
            f"v_p, v_d ({nowhere})",
        )
    terms = {n: g * stated[n] for n, g in zip(SHAPE, grad, strict=True) if n in stated}
    se = math.sqrt(se_stat**2 + sum(t**2 for t in terms.values()))
    # Welch-Satterthwaite with the stated sigmas exact: only the statistical part has a dof
    dof = dof_stat
    if math.isfinite(se) and se_stat > 0 and dof_stat >= 1:
        dof = int(min(se**4 / (se_stat**4 / dof_stat), 10**6))
    carried = " and ".join(
        f"{_SYMBOL[n]} (σ {stated[n] * 1e3:.3g} mm/s, --params {run.params_file} [standard_error])"
        for n in stated
    )
    parts = " + ".join(
        [f"(statistical {se_stat:.3g} N)²"]
        + [f"(dF_s/d{_SYMBOL[n]}·σ = {abs(t):.3g} N)²" for n, t in terms.items()]
    )
    words = (
        f"the SE carries the stated uncertainty of {carried}: {changes}; "
        f"SE² = {parts}, SE {se:.3g} N"
    )
    if len(stated) == 2:
        words += "; v_p and v_d taken as uncorrelated (no correlation of them is stated)"
    else:
        (left,) = (_SYMBOL[n] for n in SHAPE if n not in stated)
        words += (
            f"; the SE holds {left} at its nominal value, not propagated: no uncertainty "
            f"stated for {left} ({nowhere})"
        )
    return se, dof, words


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

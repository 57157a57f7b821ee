"""Group ``friction``: static and dynamic seal friction per direction (thesis 4.2, fig. 4.11).

The static friction written is the breakaway peak, measured as ``rigctl analyze`` measures it
(``analysis.characteristics.static_friction`` over the resolved breakaways of all the runs
pooled: the median of the peaks, SE from their scatter and the method's bias, dof n − 1); the
look-up's peak is the breakaway peak, so no shape constant enters. With fewer than
``MIN_BREAKAWAYS`` resolved breakaways in a direction it stays nominal, the reason printed,
and the group is "partial". The dynamic level is solved with the breakaways' F_s where they
give it (its SE, and its few degrees of freedom, carried into F_d's: Welch–Satterthwaite);
where they do not, by the region solve below, whose static level rests on the assumed v_p,
v_d and is not written; and when that one is not determined either (held nominal), F_d comes
only from the regions where the decay leaves under ``NEGLIGIBLE_DECAY`` of F_s − F_d, the
nominal F_s's whole value times its weight in F_d's SE, or F_d is not determined. With the
breakaways' F_s the runs can also test the look-up's decay: the fast regions' levels solved
through it must not change along it (``_shape_refused``, ``SHAPE_SIGMAS``); where they do (a
strut whose stick-slip peak is spent within a few mm/s: levels 14-45 N for a flat 45 N), F_d
comes only from the regions past ``NEGLIGIBLE_DECAY``, as without F_s, and the note says so.

From the analysis' friction table (``analysis.characteristics.friction_tables``: friction =
load cell − p_strut·A_piston over each constant-velocity region) of every run:

The model's look-up (``rigctl.model.friction``) per direction is
``|F|(v) = F_s·|v|/v_p`` up to the peak velocity v_p, ``F_d + (F_s − F_d)·e(v)`` above it with
``e(v) = exp(−(|v| − v_p)/v_d)``; v_p and v_d are those of the nominal model (stated in the
output), so each measured region value is turned into the level it implies:

* static, per direction: from the region of largest friction magnitude (the stick-slip peak
  as far as the velocities tested resolve it), ``|F| = F_s·|v|/v_p`` (|v| <= v_p) or
  ``|F| = F_s·e(v) + F_d·(1 − e(v))`` above; a region far from v_p leaves F_s resting on
  v_p, v_d (the note gives the velocity), and when it keeps less than ``MIN_PEAK_LEFT`` of the
  peak (e(v) below it) F_s is not determined and stays nominal (F_d is then solved with the
  nominal F_s, and says so). The region's standard error is its sample standard deviation
  over √(n/``SAMPLES_PER_INDEPENDENT``) (the analysis' own ``friction_se_N`` where its table
  has one): the load cell is low-passed at 400 Hz, at 2 kHz about every 2.5th sample is an
  independent error; 5 is taken to stay on the safe side.
* dynamic, per direction: from the regions faster than ``DYNAMIC_FRICTION_MIN_M_S`` (and
  above v_p: a region on the rising branch says nothing of F_d), each turned into the level
  it implies, ``F_d,i = (|F_i| − F_s·e(v_i))/(1 − e(v_i))`` (the remaining decay of the peak
  removed). Friction is the load cell less p_strut·A_piston, two channels through different
  filters; what their delay compensation leaves is a small relative time shift δ, and with
  it an error δ·A·ṗ_strut that grows with the pressure rate of the region (on the simulated
  bench δ ≈ 35 µs: +1 to +2 N at 30-50 kN/s, the same sign as the friction in both
  directions). So the levels are regressed on the region's |A·ṗ_strut| (its least-squares
  slope over the region, the analysis' ``pressure_rate_N_s``), ``F_d,i = F_d + β·|A·ṗ_strut,i|``,
  and F_d is the intercept (the level at zero pressure rate) with its regression standard
  error, dof = k − 2: the analysis' own fit (``analysis.characteristics.pressure_rate_fit``,
  which ``rigctl analyze`` uses for its dynamic friction too). This needs
  ``MIN_RATE_FIT_REGIONS`` (three) or more regions whose rates differ by ``MIN_RATE_SPREAD``
  (1.5 times) or more; otherwise the
  mean of the levels per test condition (run, accumulator selection, CVV current), its SE
  the SD of the k condition means over √k (k ≥ 2; with one condition, that of its regions;
  with one region, the region's own standard error over 1 − e(v)), and the note says the
  rate error is not removed.
* jointly: each estimator of F_d is linear in the levels (weights w_i, ``_level_weights``),
  so for fixed v_p, v_d the two relations are linear in (F_s, F_d) (``_Relations``):
  ``c_s·F_s + c_d·F_d = |F_p|`` and ``b·F_s + F_d = a`` with a = Σ w_i·|F_i|/(1 − e_i),
  b = Σ w_i·e_i/(1 − e_i). They are solved directly as one 2x2 system (``_solve``): the
  values written satisfy both exactly (to rounding), whatever their coupling
  g = b·c_d/c_s (solving them in turn settles only as g^n: on the recorded smoke run g is
  0.68 and 0.79, and three passes left F_s moving by up to a newton). The determinant is
  c_s·(1 − g): each level moves 1/|1 − g| times the error of either relation, which the SE
  carries (first order, ``_joint_covariance``: the peak region's SE and the estimator's,
  correlated where the peak region is one of the fast ones; dof Welch-Satterthwaite's).
  Their correlation (and that of a stated shape σ carried into both) is the group's
  correlation table (correlations.csv); the two directions' regions are apart: 0 between them.
  Over ``MAX_AMPLIFICATION`` (fast regions all near the peak region's speed) the runs do not
  tell F_s and F_d apart: neither is identified, the status and the reason say so. With no
  fast region F_d stays nominal, and an F_s above v_p (c_d > 0) would rest on it: it stays
  nominal too, the reason gives the value it would have and ``--fix`` of F_d as the way to it.
  A level given by ``--fix`` is held and the other solved from its relation alone.
* the shape: the SEs hold v_p and v_d at their nominal values: the runs do not determine
  them and the model record states no uncertainty for them (its source: "read off fig.
  4.11"), so no number is made up for them here; the note gives the derivatives of the
  level written with respect to them instead (``_derivatives`` of ``_Solver``: both
  relations formed and solved again at v ± 1 %; for F_s also with F_d held, the static
  relation's own), with which an uncertainty of v_p, v_d carries into the level, and says
  "not propagated: no uncertainty stated for v_p, v_d" and where none was found. Where a
  standard error of v_p or v_d is stated (the ``[standard_error]`` table of the parameter
  file, ``rigctl identify --params FILE``), it is carried into F_s and F_d to first order:
  SE² = SE_stat² + (dF/dv_p·σ_vp)² + (dF/dv_d·σ_vd)², the derivatives those of the joint
  solution (central differences). No correlation of v_p and v_d is stated anywhere
  (identify does not identify them, so its correlation table has none): they are taken as
  uncorrelated and the note says so. The note gives each σ, its source and each term; the
  interval's dof is Welch-Satterthwaite's with the stated σ as exactly known (its dof
  infinite): ν = SE⁴ / (SE_stat⁴ / ν_stat).

95 % intervals: value ± t(0.975, dof)·SE with the dof above (n/5 − 1 for one region).
Counts (``Estimate.n``): F_s from the breakaways counts them; F_d counts the fast regions its
estimator combines (the samples in them are said in the residual).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pandas as pd

from rigctl.analysis.characteristics import (
    BREAKAWAY_MAX_ACCEL_M_S2,
    DYNAMIC_FRICTION_MIN_M_S,
    MIN_BREAKAWAYS,
    PressureRateFit,
    pressure_rate_fit,
    rate_fit_refusal,
    static_friction,
)
from rigctl.identify._result import (
    BREAKAWAYS,
    REGIONS,
    SAMPLES,
    Estimate,
    GroupResult,
    Undetermined,
    interval,
)
from rigctl.identify._runs import CARRIED_STANDARD_ERRORS, Run
from rigctl.model.params import StrutParams

SAMPLES_PER_INDEPENDENT = 5

#: the static friction is identified from a region that keeps at least this fraction of the
#: stick-slip peak over the dynamic level, e(v) = exp(−(|v| − v_p)/v_d); below it F_s would
#: rest on the nominal v_d (a gain 1/e(v) on the region's value and on any error of v_d)
MIN_PEAK_LEFT = 0.25
#: with F_s undetermined (held nominal), F_d comes only from the regions whose decay
#: e(v) = exp(−(|v| − v_p)/v_d) is at most this: the nominal F_s, wrong by its whole value,
#: then moves F_d by at most this fraction of it
NEGLIGIBLE_DECAY = 0.01

#: the nominal decay is refused by the data when the fast regions' levels, solved with it and
#: the breakaways' F_s, change along its decay term e/(1 − e) by more than this many standard
#: errors (weighted least squares, the pressure-rate term beside it where the rates allow)
SHAPE_SIGMAS = 4.0

#: F_s and F_d solved jointly move 1/|1 − g| times the error of either relation (g the
#: coupling of the two, ``_coupling``): over this gain the runs do not tell them apart (fast
#: regions all near the peak region's speed) and neither is written as identified
MAX_AMPLIFICATION = 10.0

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
        parts.append(
            fr.assign(
                run=run.name,
                n_samples=stop - start,
            )
        )
    return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame()


def _breakaways(runs: list[Run]) -> pd.DataFrame:
    """The runs' breakaways (``Analysis.breakaways``: one row per onset), with their run."""
    parts = [
        run.analysis.breakaways.assign(run=run.name) for run in runs if len(run.analysis.breakaways)
    ]
    return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame()


def _static_from_breakaways(
    direction: str, found: pd.DataFrame, nominal: StrutParams
) -> Estimate | Undetermined:
    """F_s of ``direction`` from the runs' breakaways together, as ``rigctl analyze`` measures
    them (``analysis.characteristics.static_friction``: the median of the peaks, each with its
    noise's expected excess taken off, its SE from their scatter, the method's bias and half
    that excess; dof n − 1), or why not."""
    name = f"friction_static_{direction}_N"
    rows = found[found["direction"] == direction] if len(found) else found
    resolved = rows[rows["resolved"].astype(bool)] if len(rows) else rows
    peaks = np.abs(resolved["peak_N"].to_numpy(dtype=float)) if len(resolved) else np.zeros(0)
    bias = (
        resolved["noise_bias_N"].to_numpy(dtype=float)
        if len(resolved) and "noise_bias_N" in resolved.columns
        else None
    )
    value, se, n = static_friction(peaks, bias)
    if n < MIN_BREAKAWAYS:
        too_fast = len(rows) - len(resolved)
        why = f"{n} resolved {direction} breakaway(s) in these runs, {MIN_BREAKAWAYS} needed" + (
            f" ({too_fast} onset(s) faster than {BREAKAWAY_MAX_ACCEL_M_S2:g} m/s²: the "
            "sensors' low-passes flatten the peak)"
            if too_fast
            else ""
        )
        return Undetermined(
            name,
            "friction",
            getattr(nominal, name),
            "N",
            f"not determined by these runs: the static friction is the breakaway peak, and {why} "
            "(strokes from rest at a gentle acceleration, procedures/friction.toml, excite it); "
            "from the constant-velocity regions it would rest on the look-up's assumed shape "
            "(v_p, v_d), not on the data",
        )
    spec = StrutParams.specs()[name]
    if not spec.check(value):
        return Undetermined(
            name,
            "friction",
            getattr(nominal, name),
            "N",
            f"the breakaways give {value:.4g} N, outside {spec.allowed()}",
        )
    low, high = interval(value, se, n - 1)
    speeds = np.abs(resolved["velocity_m_s"].to_numpy(dtype=float)) * 1e3
    return Estimate(
        name,
        "friction",
        value,
        se,
        low,
        high,
        float(getattr(nominal, name)),
        "N",
        tuple(sorted(set(resolved["run"]))),
        f"SD {float(np.std(peaks, ddof=1)):.1f} N between {n} breakaway peaks",
        n,
        BREAKAWAYS,
        f"the median of {n} breakaway peaks measured in the runs (as rigctl analyze measures "
        "them: each onset's peak on its own friction trace), SE from their scatter and the "
        "method's bias; the look-up's peak is the breakaway peak, so no shape constant enters "
        f"(peaks at {np.nanmin(speeds):.2g}-{np.nanmax(speeds):.2g} mm/s); the dynamic level "
        "is solved with this value, its SE carried into the dynamic's",
    )


#: a run's pressure dependence of friction (``characteristics.explain_friction``) is said
#: beside the dynamic level when it lies this many of its standard errors from zero
PRESSURE_DEPENDENCE_SIGMAS = 2.0


def pressure_dependence(runs: list[Run], direction: str) -> str:
    """Where the runs' analyses find the ``direction`` friction growing with the strut
    pressure (``friction_summary``'s ``pressure_slope_N_Pa``, beyond
    ``PRESSURE_DEPENDENCE_SIGMAS`` of its SE), the words that say so beside the dynamic level:
    the model's friction has no pressure term, so the value holds at the regions' pressures
    only; "" where none does."""
    said = []
    for run in runs:
        table = getattr(run.analysis, "friction_summary", None)
        if table is None or "pressure_slope_N_Pa" not in table.columns:
            continue
        for r in table[table["direction"] == direction].itertuples(index=False):
            k = float(getattr(r, "pressure_slope_N_Pa", math.nan))
            u = float(getattr(r, "pressure_slope_se_N_Pa", math.nan))
            if math.isfinite(k) and math.isfinite(u) and abs(k) > PRESSURE_DEPENDENCE_SIGMAS * u:
                p = float(getattr(r, "dynamic_pressure_Pa", math.nan))
                at = f", its level stated at {p / 1e6:.3g} MPa" if math.isfinite(p) else ""
                said.append(f"{k * 1e6:+.3g} ± {u * 1e6:.2g} N/MPa in {run.name}{at}")
    if not said:
        return ""
    return (
        f"the analysis finds this friction growing with the strut pressure ({'; '.join(said)}): "
        "the model's friction has no pressure term, so this value holds at the pressures of "
        "the regions it comes from"
    )


def identify_friction(runs: list[Run], fixed: dict[str, float]) -> GroupResult:
    """Static and dynamic friction per direction (module docstring)."""
    if _table(runs).empty:
        return _identify_from_regions(runs, fixed)
    found = _breakaways(runs)
    nominal = runs[0].nominal
    statics = {
        f"friction_static_{d}_N": _static_from_breakaways(d, found, nominal)
        for d in _SIGN
        if f"friction_static_{d}_N" not in fixed
    }
    # F_d is solved with the breakaways' F_s where they give it (its SE carried into F_d's)
    measured = {
        n: (e.value, e.se, max(e.n - 1, 1)) for n, e in statics.items() if isinstance(e, Estimate)
    }
    result = _identify_from_regions(runs, fixed, measured)
    estimates = [e for e in result.estimates if e.name not in statics]
    undetermined = [u for u in result.undetermined if u.name not in statics]
    for got in statics.values():
        if isinstance(got, Estimate):
            estimates.append(got)
        else:
            undetermined.append(got)
    order = {
        n: i
        for i, n in enumerate(f"friction_{k}_{d}_N" for d in _SIGN for k in ("static", "dynamic"))
    }
    estimates.sort(key=lambda e: order.get(e.name, 99))
    undetermined.sort(key=lambda u: order.get(u.name, 99))
    names = [e.name for e in estimates]
    corr = result.correlation
    if len(corr):
        keep = [n for n in corr.index if n in names and n not in statics]
        corr = corr.loc[keep, keep] if len(keep) > 1 else pd.DataFrame()
    if not undetermined:
        status = "identified"
    elif result.status == "ill-conditioned" and not estimates:
        status = "ill-conditioned"
    else:
        status = "partial" if estimates else "not excited"
    n_breaks = int(found["resolved"].astype(bool).sum()) if len(found) else 0
    message = (
        f"{len(estimates)} friction value(s) from {len(_table(runs))} constant-velocity regions "
        f"and {n_breaks} breakaways"
        if estimates
        else "no friction value determined by these runs"
    )
    if ";" in result.message:
        message += result.message[result.message.index(";") :]
    return GroupResult("friction", status, message, estimates, undetermined, corr, runs=result.runs)


def _identify_from_regions(
    runs: list[Run],
    fixed: dict[str, float],
    measured: dict[str, tuple[float, float, int]] | None = None,
) -> GroupResult:
    """Friction per direction from the constant-velocity regions (module docstring); the
    static values of this are replaced by the breakaways' (``identify_friction``), and
    ``measured`` (name -> (value, SE, dof)) gives the static levels the breakaways determined: F_d
    is solved with them, their SE carried into its."""
    measured = measured or {}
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
    ill: list[str] = []
    #: the correlation of F_s and F_d of one direction, solved together
    pairs: list[tuple[str, str, float]] = []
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
        peak_pos = d.index[k]
        speeds = np.abs(d["velocity_m_s"].to_numpy(dtype=float))
        fast = d[
            (speeds >= DYNAMIC_FRICTION_MIN_M_S) & (speeds > nominal.friction_peak_velocity_m_s)
        ]
        peak_speed = abs(float(peak_row["velocity_m_s"]))
        peak_left = float(_decay(np.array([peak_speed]), nominal)[0])
        # what each level is solved with when it is not solved for: --fix, or the nominal
        # value of one the runs leave undetermined (said so below)
        known_s = fixed.get(static, measured[static][0] if static in measured else None)
        known_d = fixed.get(dynamic)
        static_free = static not in fixed and static not in measured
        dynamic_free = dynamic not in fixed
        shape_words = ""
        if static in measured and dynamic_free and known_s is not None and len(fast) >= 3:
            refused = _shape_refused(fast, known_s, nominal)
            if refused is not None:
                e = _decay(np.abs(fast["velocity_m_s"].to_numpy(dtype=float)), nominal)
                if not (e <= NEGLIGIBLE_DECAY).any():
                    undetermined.append(
                        Undetermined(
                            dynamic,
                            "friction",
                            getattr(nominal, dynamic),
                            "N",
                            f"not determined by these runs: {refused}, and no {direction} "
                            f"region is faster than {_negligible_speed_mm_s(nominal):.0f} mm/s, "
                            f"where the decay would leave under {NEGLIGIBLE_DECAY:.0%} of "
                            "F_s − F_d whatever its shape (faster strokes determine it)",
                        )
                    )
                    continue
                fast = fast[e <= NEGLIGIBLE_DECAY]
                shape_words = (
                    f"; {refused}: F_d from the {len(fast)} region(s) faster than "
                    f"{_negligible_speed_mm_s(nominal):.0f} mm/s only, where the decay leaves "
                    f"under {NEGLIGIBLE_DECAY:.0%} of F_s − F_d"
                )
        weights = _level_weights(fast) if len(fast) else None
        static_reason = ""
        if (
            static_free
            and peak_speed > nominal.friction_peak_velocity_m_s
            and (peak_left < MIN_PEAK_LEFT)
        ):
            static_reason = (
                f"not determined by these runs: their largest {direction} friction, "
                f"{abs(float(peak_row['friction_N'])):.1f} N at {peak_speed * 1e3:.3g} mm/s, "
                f"keeps {peak_left:.0%} of the stick-slip peak (the nominal v_d = "
                f"{nominal.friction_decay_velocity_m_s:g} m/s), under "
                f"{MIN_PEAK_LEFT:.0%}: F_s would rest on v_d, not on the data "
                "(slow strokes from rest, procedures/friction.toml, excite it)"
            )
            known_s = float(getattr(nominal, static))
            if dynamic_free and len(fast):
                # F_d would rest on the nominal F_s through each region's decay e_i: only the
                # regions where e_i is negligible give it
                e = _decay(np.abs(fast["velocity_m_s"].to_numpy(dtype=float)), nominal)
                if not (e <= NEGLIGIBLE_DECAY).any():
                    reason = (
                        f"not determined by these runs: F_s is not ({static} stays nominal), "
                        f"and every {direction} region faster than "
                        f"{DYNAMIC_FRICTION_MIN_M_S:g} m/s ({_speeds_mm_s(fast)} mm/s) keeps "
                        f"more than {NEGLIGIBLE_DECAY:.0%} of F_s − F_d (e = exp(−(|v| − v_p)"
                        f"/v_d), the nominal v_d = {nominal.friction_decay_velocity_m_s:g} "
                        "m/s): F_d would rest on the nominal F_s (strokes faster than "
                        f"{_negligible_speed_mm_s(nominal):.0f} mm/s, or gentle starts from "
                        "rest for F_s, determine it)"
                    )
                    undetermined.append(
                        Undetermined(dynamic, "friction", getattr(nominal, dynamic), "N", reason)
                    )
                    undetermined.append(
                        Undetermined(
                            static, "friction", getattr(nominal, static), "N", static_reason
                        )
                    )
                    continue
                fast = fast[e <= NEGLIGIBLE_DECAY]
                weights = _level_weights(fast)
        rel = _relations(peak_row, fast, weights, nominal)
        if static_free and not static_reason and weights is None and known_d is None:
            if rel.c_d > 0:
                # one relation for two levels: F_s would rest on the nominal F_d
                at_nominal = (rel.m_p - rel.c_d * float(getattr(nominal, dynamic))) / rel.c_s
                static_reason = (
                    f"not determined by these runs: their largest {direction} friction, "
                    f"{rel.m_p:.1f} N at {peak_speed * 1e3:.3g} mm/s (above v_p = "
                    f"{nominal.friction_peak_velocity_m_s:g} m/s), is F_s·e + F_d·(1 − e) with "
                    f"e = {rel.c_s:.3g}, and no {direction} stroke faster than "
                    f"{DYNAMIC_FRICTION_MIN_M_S:g} m/s gives F_d: one relation for two levels "
                    f"(with the nominal F_d it would be {at_nominal:.1f} N; --fix {dynamic}="
                    "VALUE solves F_s with a known F_d)"
                )
                known_s = float(getattr(nominal, static))
            known_d = float(getattr(nominal, dynamic))
        elif weights is None and known_d is None:
            known_d = float(getattr(nominal, dynamic))
        gain = _coupling(rel) if known_s is None and known_d is None else 0.0
        amplification = 1.0 / abs(1.0 - gain) if gain != 1.0 else math.inf
        if amplification > MAX_AMPLIFICATION:
            reason = (
                f"not separable by these runs (ill-conditioned): the {direction} regions "
                f"faster than {DYNAMIC_FRICTION_MIN_M_S:g} m/s "
                f"({_speeds_mm_s(fast)} mm/s) and the largest friction "
                f"({rel.m_p:.1f} N at {peak_speed * 1e3:.3g} mm/s) say nearly the same of "
                f"F_s and F_d (coupling {gain:.3f}): their joint solution would move "
                f"{amplification:.3g} times the error of either relation, over the limit of "
                f"{MAX_AMPLIFICATION:g} (strokes slower and faster than the ones run, or "
                "--fix one of the two levels, separate them)"
            )
            ill.append(f"{direction} F_s and F_d ill-conditioned ({amplification:.3g}x)")
            for n in (static, dynamic):
                if n not in fixed:
                    undetermined.append(
                        Undetermined(n, "friction", getattr(nominal, n), "N", reason)
                    )
            continue
        f_s, f_d = _solve(rel, known_s, known_d)
        solve_words = _solve_words(rel, known_s, known_d, fixed, static, dynamic, measured)
        solved = {static: f_s} if known_s is None else {}
        if known_d is None:
            solved[dynamic] = f_d
        specs = StrutParams.specs()
        outside = {n: v for n, v in solved.items() if not specs[n].check(v)}
        if outside:
            reason = (
                "the relations give no physical solution: "
                + ", ".join(
                    f"{n} = {v:.4g} N (allowed {specs[n].allowed()})" for n, v in outside.items()
                )
                + f" ({solve_words}; the largest {direction} friction {rel.m_p:.1f} N at "
                f"{peak_speed * 1e3:.3g} mm/s)"
            )
            for n in solved:
                undetermined.append(Undetermined(n, "friction", getattr(nominal, n), "N", reason))
            if static_reason:
                undetermined.append(
                    Undetermined(static, "friction", getattr(nominal, static), "N", static_reason)
                )
            continue
        if static_reason:
            undetermined.append(
                Undetermined(static, "friction", getattr(nominal, static), "N", static_reason)
            )
        dyn = _level_estimate(fast, f_s, nominal) if len(fast) else None
        cov, dofs, cov_sd = _joint_covariance(
            rel,
            known_s,
            known_d,
            _region_se(peak_row),
            None if dyn is None else dyn[1],
            fast,
            peak_pos,
            weights,
        )
        solve = _Solver(peak_row, fast, weights, known_s, known_d)

        if static_free and not static_reason:
            # solved jointly, F_s rests on the fast regions' runs too
            static_runs = list(fast["run"]) if known_d is None else []
            value = f_s
            se, dof = math.sqrt(cov[0]), dofs[0]
            se, dof, shape, terms_s = _shape_uncertainty(
                "F_s",
                solve.static,
                solve.held(f_d) if known_d is None else None,
                peak_speed,
                runs[0],
                se,
                dof,
            )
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
                    tuple(sorted({str(peak_row["run"]), *static_runs})),
                    f"sample SD {float(peak_row['friction_std_N']):.1f} N over "
                    f"{int(peak_row['n_samples'])} samples of the region",
                    int(peak_row["n_samples"]),
                    SAMPLES,
                    f"from the largest {direction} friction over the velocities tested, "
                    f"{abs(float(peak_row['friction_N'])):.1f} N at "
                    f"{peak_speed * 1e3:.3g} mm/s, with the nominal "
                    f"v_p = {nominal.friction_peak_velocity_m_s:g} m/s, "
                    f"v_d = {nominal.friction_decay_velocity_m_s:g} m/s; "
                    + solve_words
                    + "; "
                    + shape,
                )
            )
        if dynamic_free:
            if dyn is None:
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
            value, _, residual, how = dyn
            se, dof = math.sqrt(cov[1]), dofs[1]
            se, dof, shape, terms_d = _shape_uncertainty(
                "F_d", solve.dynamic, None, peak_speed, runs[0], se, dof
            )
            if static in measured and static not in fixed:
                f_s_value, f_s_se, f_s_dof = measured[static]
                held = abs(rel.b) * f_s_se
                # the breakaways' few degrees of freedom carried with it (Welch–Satterthwaite)
                dof = _welch([(se**2, dof), (held**2, f_s_dof)])
                se = math.hypot(se, held)
                how += (
                    f"; F_s from the breakaways, {f_s_value:.4g} ± {f_s_se:.2g} N "
                    f"({f_s_dof} dof): it moves F_d by {abs(rel.b):.2g} N per N, {held:.2g} N "
                    "in the SE"
                )
            how += shape_words
            if static_reason and static_free:
                # the nominal F_s it was solved with: its whole value as the error it may have
                held = abs(rel.b) * abs(float(known_s or 0.0))
                se = math.hypot(se, held)
                how += (
                    f"; F_s not determined: F_d from the {len(fast)} region(s) faster than "
                    f"{_negligible_speed_mm_s(nominal):.0f} mm/s only, where the stick-slip "
                    f"decay leaves under {NEGLIGIBLE_DECAY:.0%} of F_s − F_d; the nominal F_s "
                    f"moves it by {abs(rel.b):.2g} N per N, {held:.2g} N (its whole value) "
                    "in the SE"
                )
            if static_free and not static_reason:
                # both from one solve: correlated through it (and through a stated shape σ)
                se_s = estimates[-1].se
                shared = sum(terms_s.get(n, 0.0) * t for n, t in terms_d.items())
                pairs.append((static, dynamic, (cov_sd + shared) / (se_s * se)))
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
                    f"{residual}; {int(fast['n_samples'].sum())} {SAMPLES} in the regions",
                    # the levels of the regions are what the estimator combines, its SE and
                    # dof are theirs: n counts regions (the samples are said in the residual)
                    len(fast),
                    REGIONS,
                    how
                    + "; "
                    + solve_words
                    + "; "
                    + shape
                    + (f"; {depends}" if (depends := pressure_dependence(runs, direction)) else ""),
                )
            )
    if not undetermined:
        status = "identified"
    elif ill and not estimates:
        status = "ill-conditioned"
    else:
        status = "partial" if estimates else "not excited"
    message = (
        f"{len(estimates)} friction value(s) from {len(table)} constant-velocity regions"
        if estimates
        else "no friction value determined by these runs"
    )
    if ill:
        message += "; " + "; ".join(ill) + ": see the reasons below"
    names_est = [e.name for e in estimates]
    correlation = pd.DataFrame(
        np.eye(len(names_est)), index=names_est, columns=names_est, dtype=float
    )
    for a, b, r in pairs:  # the two directions' regions are apart: uncorrelated
        correlation.loc[a, b] = correlation.loc[b, a] = r
    return GroupResult(
        "friction",
        status,
        message,
        estimates,
        undetermined,
        correlation if pairs else pd.DataFrame(),
        runs=tuple(sorted(set(table["run"]))),
    )


def _shape_refused(fast: pd.DataFrame, f_s: float, nominal: StrutParams) -> str | None:
    """Why the fast regions refuse the look-up's nominal decay (``SHAPE_SIGMAS``), in words;
    None when they do not. With the right decay the levels F_d,i = (|F_i| − F_s·e_i)/(1 − e_i)
    are one level (and the pressure-rate error); with a strut whose stick-slip peak decays
    faster than the look-up's they fall as e_i/(1 − e_i) grows, by F_s − F_d per unit (a Stribeck
    velocity of 10 mm/s against the nominal 50: levels from 14 to 45 N for a flat 45 N)."""
    speed = np.abs(fast["velocity_m_s"].to_numpy(dtype=float))
    e = _decay(speed, nominal)
    x = e / (1.0 - e)
    if float(np.ptp(x)) <= 0.0:
        return None
    levels = _dynamic(fast, f_s, nominal)
    se = np.array([_region_se(row)[0] for _, row in fast.iterrows()]) / (1.0 - e)
    ok = np.isfinite(levels) & np.isfinite(se) & (se > 0)
    if ok.sum() < 3:
        return None
    rates = np.abs(fast["pressure_rate_N_s"].to_numpy(dtype=float))
    columns = [np.ones(len(x)), x]
    if rate_fit_refusal(rates[ok]) is None and ok.sum() >= 4:
        columns.append(rates)
    design = np.column_stack(columns)[ok] / se[ok, None]
    y = levels[ok] / se[ok]
    coef, *_ = np.linalg.lstsq(design, y, rcond=None)
    resid = y - design @ coef
    dof = len(y) - design.shape[1]
    birge = max(1.0, float(resid @ resid) / dof) if dof > 0 else 1.0
    cov = np.linalg.pinv(design.T @ design) * birge
    slope, slope_se = float(coef[1]), math.sqrt(float(cov[1, 1]))
    if not (math.isfinite(slope_se) and abs(slope) > SHAPE_SIGMAS * slope_se):
        return None
    measured = np.abs(fast["friction_N"].to_numpy(dtype=float))
    slow, quick = int(np.argmin(speed)), int(np.argmax(speed))
    return (
        f"the nominal decay (v_p = {nominal.friction_peak_velocity_m_s:g} m/s, v_d = "
        f"{nominal.friction_decay_velocity_m_s:g} m/s) does not fit these runs: solved with it, "
        f"the levels of the {len(fast)} region(s) at {_speeds_mm_s(fast)} mm/s change by "
        f"{slope * float(np.ptp(x)):.3g} N along its decay ({abs(slope) / slope_se:.1f} SE), "
        f"while the friction measured there is {measured[slow]:.1f} N at "
        f"{speed[slow] * 1e3:.3g} mm/s and {measured[quick]:.1f} N at {speed[quick] * 1e3:.3g} "
        "mm/s"
    )


def _negligible_speed_mm_s(nominal: StrutParams) -> float:
    """The speed [mm/s] above which the decay is under ``NEGLIGIBLE_DECAY``."""
    v_p, v_d = nominal.friction_peak_velocity_m_s, nominal.friction_decay_velocity_m_s
    return (v_p - v_d * math.log(NEGLIGIBLE_DECAY)) * 1e3


def _decay(speed: np.ndarray, nominal: StrutParams) -> np.ndarray:
    v_p, v_d = nominal.friction_peak_velocity_m_s, nominal.friction_decay_velocity_m_s
    return np.exp(-(speed - v_p) / v_d)


@dataclass(frozen=True)
class _Relations:
    """The two relations of one direction, linear in (F_s, F_d) for a fixed v_p, v_d:

    * static, the region of largest friction |F_p|: ``c_s·F_s + c_d·F_d = m_p`` with
      c_s = |v|/v_p, c_d = 0 up to v_p and c_s = e(v), c_d = 1 − e(v) above;
    * dynamic, the fast regions: ``b·F_s + F_d = a``, the level estimator (linear in the
      levels, weights w_i: ``_level_weights``) applied to F_d,i = (|F_i| − F_s·e_i)/(1 − e_i),
      so a = Σ w_i·|F_i|/(1 − e_i), b = Σ w_i·e_i/(1 − e_i); NaN without a fast region.
    """

    c_s: float
    c_d: float
    m_p: float
    b: float
    a: float


def _relations(
    peak: pd.Series, fast: pd.DataFrame, weights: np.ndarray | None, shape: StrutParams
) -> _Relations:
    speed, mag = abs(float(peak["velocity_m_s"])), abs(float(peak["friction_N"]))
    v_p = shape.friction_peak_velocity_m_s
    if speed <= v_p:
        c_s, c_d = speed / v_p, 0.0
    else:
        e_p = float(_decay(np.array([speed]), shape)[0])
        c_s, c_d = e_p, 1.0 - e_p
    b = a = math.nan
    if weights is not None:
        e = _decay(np.abs(fast["velocity_m_s"].to_numpy(dtype=float)), shape)
        m = np.abs(fast["friction_N"].to_numpy(dtype=float))
        b, a = float(weights @ (e / (1.0 - e))), float(weights @ (m / (1.0 - e)))
    return _Relations(c_s, c_d, mag, b, a)


def _coupling(rel: _Relations) -> float:
    """g = b·c_d/c_s: the determinant of the two relations is c_s·(1 − g), so their joint
    solution moves 1/|1 − g| times the error of either (g is also the gain of solving them in
    turn, which settles only as g^n)."""
    return rel.b * rel.c_d / rel.c_s


def _solve(rel: _Relations, known_s: float | None, known_d: float | None) -> tuple[float, float]:
    """(F_s, F_d) satisfying both relations (the 2x2 linear system, solved directly), or the
    one relation left where a level is known (--fix, or nominal where the runs leave it)."""
    if known_s is not None and known_d is not None:
        return known_s, known_d
    if known_d is not None:
        return (rel.m_p - rel.c_d * known_d) / rel.c_s, known_d
    if known_s is not None:
        return known_s, rel.a - rel.b * known_s
    x = np.linalg.solve(np.array([[rel.c_s, rel.c_d], [rel.b, 1.0]]), np.array([rel.m_p, rel.a]))
    return float(x[0]), float(x[1])


@dataclass(frozen=True)
class _Solver:
    """The levels of one direction as functions of the look-up's shape (v_p, v_d), both
    relations formed and solved again at each: for the derivatives of the values written."""

    peak: pd.Series
    fast: pd.DataFrame
    weights: np.ndarray | None
    known_s: float | None
    known_d: float | None

    def _at(self, shape: StrutParams, known_d: float | None) -> tuple[float, float]:
        rel = _relations(self.peak, self.fast, self.weights, shape)
        return _solve(rel, self.known_s, known_d)

    def static(self, shape: StrutParams) -> float:
        return self._at(shape, self.known_d)[0]

    def dynamic(self, shape: StrutParams) -> float:
        return self._at(shape, self.known_d)[1]

    def held(self, f_d: float) -> Callable[[StrutParams], float]:
        """F_s with F_d held at ``f_d`` (the static relation alone)."""
        return lambda shape: self._at(shape, f_d)[0]


def _solve_words(
    rel: _Relations,
    known_s: float | None,
    known_d: float | None,
    fixed: dict[str, float],
    static: str,
    dynamic: str,
    measured: dict[str, tuple[float, float, int]] | None = None,
) -> str:
    measured = measured or {}
    if known_s is None and known_d is None:
        gain = _coupling(rel)
        return (
            "F_s and F_d solved jointly and exactly (the 2x2 linear system of the largest "
            "friction's relation and the fast regions' level): coupling "
            f"{gain:.3g}, so each moves {1.0 / abs(1.0 - gain):.3g} times the error of either "
            "relation (in the SE)"
        )
    if known_s is None:
        if rel.c_d == 0.0:
            return "F_s = |F|·v_p/|v| (the rising branch of the look-up: F_d does not enter)"
        src = "--fix" if dynamic in fixed else "nominal: no region determines it"
        return f"F_s solved with F_d = {known_d:g} N ({src})"
    if known_d is None:
        src = (
            "--fix"
            if static in fixed
            else "the breakaways'"
            if static in measured
            else "nominal: not determined by these runs"
        )
        return f"F_d solved with F_s = {known_s:.4g} N ({src})"
    return ""


#: the look-up's shape parameters whose stated uncertainty carries into the friction levels
SHAPE = CARRIED_STANDARD_ERRORS
_SYMBOL = {"friction_peak_velocity_m_s": "v_p", "friction_decay_velocity_m_s": "v_d"}


def _derivatives(
    solved: Callable[[StrutParams], float], nominal: StrutParams, peak_speed: float
) -> tuple[tuple[float, float], tuple[float, float]]:
    """d(solved)/dv_p and d(solved)/dv_d [N per m/s] at the nominal shape, by differences of
    ``SHAPE_STEP`` relative: (signed, for carrying σ: the central difference, or where the step
    of v_p crosses the peak region's velocity, the look-up's kink, the one-sided difference of
    larger magnitude), (magnitude for the note: the larger one-sided difference)."""
    mid = solved(nominal)
    grad, sens = [], []
    v_p = nominal.friction_peak_velocity_m_s
    for name in SHAPE:
        v = float(getattr(nominal, name))
        h = SHAPE_STEP * v
        up = (solved(nominal.replace({name: v + h})) - mid) / h
        down = (mid - solved(nominal.replace({name: v - h}))) / h
        kink = name == "friction_peak_velocity_m_s" and abs(peak_speed - v_p) <= SHAPE_STEP * v_p
        grad.append((up if abs(up) >= abs(down) else down) if kink else (up + down) / 2)
        sens.append(max(abs(up), abs(down)))
    return (grad[0], grad[1]), (sens[0], sens[1])


def _shape_uncertainty(
    symbol: str,
    solved: Callable[[StrutParams], float],
    held: Callable[[StrutParams], float] | None,
    peak_speed: float,
    run: Run,
    se_stat: float,
    dof_stat: int,
) -> tuple[float, int, str, dict[str, float]]:
    """A level's SE and dof with the stated uncertainties of v_p, v_d carried in (module
    docstring), how it rests on them, in words, and the carried terms dF/dθ·σ_θ (signed).

    ``solved``: the written level as a function of the shape (both relations solved again:
    its derivatives are those of the value written); ``held``: F_s with F_d held at the value
    solved, whose sensitivities the note gives first (the static relation's own). Without a
    stated uncertainty the SE is conditional on the nominal shape (as the words say) and the
    sensitivities let the user carry an uncertainty of their own into the level."""
    nominal = run.nominal
    stated = {n: run.stated_se[n] for n in SHAPE if n in run.stated_se}
    grad, sens = _derivatives(solved, nominal, peak_speed)
    # the words of a propagated SE give the derivatives it used; without one, the larger side
    d_p, d_d = (abs(g) for g in grad) if stated else sens
    joint = f"{d_p * 1e-3:.3g} N per mm/s of v_p and {d_d * 1e-2:.3g} N per 10 mm/s of v_d"
    if held is not None:
        h_grad, h_sens = _derivatives(held, nominal, peak_speed)
        h_p, h_d = (abs(g) for g in h_grad) if stated else h_sens
        changes = (
            f"{symbol} changes by {h_p * 1e-3:.3g} N per mm/s of v_p and "
            f"{h_d * 1e-2:.3g} N per 10 mm/s of v_d with F_d held, and by {joint} with F_d "
            "solved with it (the derivatives of the value written)"
        )
    else:
        changes = f"{symbol} changes by {joint}"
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
            {},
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
        + [f"(d{symbol}/d{_SYMBOL[n]}·σ = {abs(t):.3g} N)²" for n, t in terms.items()]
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
    return se, dof, words, terms


def _welch(terms: list[tuple[float, int]]) -> int:
    """Welch-Satterthwaite dof of a sum of variances [(variance, dof)] (0: unknown)."""
    used = [(v, n) for v, n in terms if v > 0]
    if not used or any(n < 1 or not math.isfinite(v) for v, n in used):
        return 0
    return int(min(sum(v for v, _ in used) ** 2 / sum(v**2 / n for v, n in used), 10**6))


def _joint_covariance(
    rel: _Relations,
    known_s: float | None,
    known_d: float | None,
    static: tuple[float, int],
    levels: tuple[float, int] | None,
    fast: pd.DataFrame,
    peak_pos: object,
    weights: np.ndarray | None,
) -> tuple[tuple[float, float], tuple[int, int], float]:
    """Variances, dofs and the covariance of (F_s, F_d) as solved (``_solve``), to first order
    in the errors of the two relations' right-hand sides: m_p (the peak region's SE
    ``static``) and a (the level estimator's SE ``levels``, at the F_s solved), correlated
    through the peak region where it is also one of the fast ones (weight w_p/(1 − e_p) in
    a)."""
    s_p, n_p = static
    s_a, n_a = levels if levels is not None else (math.nan, 0)
    cov_pa = 0.0
    if weights is not None and peak_pos in fast.index:
        w_p = float(weights[list(fast.index).index(peak_pos)])
        cov_pa = w_p / rel.c_d * s_p**2 if rel.c_d > 0 else 0.0
        if math.isfinite(s_a):
            cov_pa = max(-s_p * s_a, min(s_p * s_a, cov_pa))
    if known_s is None and known_d is None:
        jac = np.linalg.inv(np.array([[rel.c_s, rel.c_d], [rel.b, 1.0]]))
    else:
        jac = np.array(
            [
                [0.0 if known_s is not None else 1.0 / rel.c_s, 0.0],
                [0.0, 0.0 if known_d is not None else 1.0],
            ]
        )
    sigma = np.array([[s_p**2, cov_pa], [cov_pa, s_a**2 if math.isfinite(s_a) else 0.0]])
    out_var: list[float] = []
    out_dof: list[int] = []
    for i in (0, 1):
        j_p, j_a = float(jac[i, 0]), float(jac[i, 1])
        if j_a != 0.0 and not math.isfinite(s_a):
            out_var.append(math.nan)
            out_dof.append(0)
            continue
        out_var.append(float(jac[i] @ sigma @ jac[i]))
        out_dof.append(_welch([((j_p * s_p) ** 2, n_p), ((j_a * s_a) ** 2, n_a)]))
    return (out_var[0], out_var[1]), (out_dof[0], out_dof[1]), float(jac[0] @ sigma @ jac[1])


def _speeds_mm_s(fast: pd.DataFrame) -> str:
    speeds = np.abs(fast["velocity_m_s"].to_numpy(dtype=float)) * 1e3
    return f"{speeds.min():.3g}-{speeds.max():.3g}" if len(speeds) else "none"


def _dynamic(fast: pd.DataFrame, f_s: float, nominal: StrutParams) -> np.ndarray:
    speed = np.abs(fast["velocity_m_s"].to_numpy(dtype=float))
    mag = np.abs(fast["friction_N"].to_numpy(dtype=float))
    e = _decay(speed, nominal)
    return np.asarray((mag - f_s * e) / (1.0 - e), dtype=float)


def _conditions(fast: pd.DataFrame) -> np.ndarray:
    """The test condition (run, accumulator selection, CVV current) of each fast region, as
    group numbers."""
    cur = fast["cvv_current_A"].astype(float).round(2)
    return np.asarray(
        fast.assign(cur=cur).groupby(["run", "accumulators", "cur"]).ngroup(), dtype=int
    )


def _estimator(fast: pd.DataFrame) -> str:
    """Which level estimator the fast regions allow: "fit" (regressed on the pressure rate),
    "conditions" (mean of the test conditions' means), "mean" or "one" (module docstring)."""
    rates = np.abs(fast["pressure_rate_N_s"].to_numpy(dtype=float))
    if rate_fit_refusal(rates) is None:
        return "fit"
    if len(set(_conditions(fast))) >= 2:
        return "conditions"
    return "mean" if len(fast) >= 2 else "one"


def _level_weights(fast: pd.DataFrame) -> np.ndarray:
    """The weights w_i with which the level estimator (``_estimator``) gives F_d = Σ w_i·F_d,i:
    each estimator is linear in the levels (and Σ w_i = 1)."""
    kind = _estimator(fast)
    n = len(fast)
    if kind == "fit":
        rates = np.abs(fast["pressure_rate_N_s"].to_numpy(dtype=float))
        x = np.column_stack([np.ones(n), rates])
        return np.asarray(np.linalg.pinv(x)[0], dtype=float)
    if kind == "conditions":
        groups = _conditions(fast)
        counts = np.bincount(groups)
        return np.asarray(1.0 / (len(counts) * counts[groups]), dtype=float)
    return np.full(n, 1.0 / n)


def _level_estimate(
    fast: pd.DataFrame, f_s: float, nominal: StrutParams
) -> tuple[float, tuple[float, int], str, str]:
    """F_d from the fast regions' levels at ``f_s``: (value, (SE, dof) of the estimator at
    that F_s, residual in words, how in words)."""
    vals = _dynamic(fast, f_s, nominal)
    rates = np.abs(fast["pressure_rate_N_s"].to_numpy(dtype=float))
    kind = _estimator(fast)
    how = f"mean over {len(vals)} region(s) faster than {DYNAMIC_FRICTION_MIN_M_S:g} m/s"
    fit = pressure_rate_fit(vals, rates)
    unremoved = f"; the pressure-rate error is not removed: {fit}"
    if kind == "fit":
        assert isinstance(fit, PressureRateFit)  # _estimator checked the rates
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
    elif kind == "conditions":
        means = pd.Series(vals).groupby(_conditions(fast)).mean().to_numpy(dtype=float)
        value = float(np.mean(means))
        se = float(np.std(means, ddof=1) / math.sqrt(len(means)))
        dof = len(means) - 1
        residual = (
            f"SD {np.std(means, ddof=1):.1f} N between {len(means)} test conditions "
            f"({len(vals)} regions)"
        )
        how += unremoved
    elif kind == "mean":
        value = float(np.mean(vals))
        se = float(np.std(vals, ddof=1) / math.sqrt(len(vals)))
        dof = len(vals) - 1
        residual = f"SD {np.std(vals, ddof=1):.1f} N between {len(vals)} regions"
        how += unremoved
    else:
        value = float(vals[0])
        se, dof = _region_se(fast.iloc[0])
        se /= 1.0 - float(_decay(np.abs(fast["velocity_m_s"].to_numpy(dtype=float)), nominal)[0])
        residual = f"sample SD {float(fast['friction_std_N'].iat[0]):.1f} N, one region"
    return value, (se, dof), residual, how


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

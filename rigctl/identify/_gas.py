"""Group ``gas``: charge pressure per accumulator and the thermal time constant τ.

The reference model's strut (``rigctl.model.strut.StrutModel``: BWR nitrogen, energy equation
eq. 4.13, oil compressibility, flow split, SV10 delay) is driven by each run's measured
displacement, CVV current and valve states, from the same start the analysis uses (gas at
ambient at the first sample's displacement, the safe valve state; ``model_comparison.run_model``).
Its gas pressures ``p_acc1``, ``p_acc2`` are compared with the gas-side transducers
``p_acc1_gas``, ``p_acc2_gas``; the parameters θ = (p_charge,1, p_charge,2, τ) minimise

    S(θ) = Σ_runs Σ_k Σ_i (p_model,k(t_i; θ) − p_meas,k(t_i))²

(``scipy.optimize.least_squares``, trust-region reflective within the bounds below, forward
difference Jacobian J). Samples are taken every ``DECIMATE`` samples: the transducers are
low-passed at 256 Hz, so neighbouring samples at 2 kHz are not independent errors.

Uncertainty, three parts, added as covariances:

1. noise: s² = S/(n − p), C_GN = s²·(JᵀJ)⁻¹ (Gauss–Newton; e.g. Seber & Wild, Nonlinear
   Regression, 2003, ch. 2), scaled by the AR(1) variance inflation (1 + ρ₁)/(1 − ρ₁), ρ₁ the
   lag-one autocorrelation of the residuals (the effective sample count n·(1 − ρ₁)/(1 + ρ₁);
   von Storch & Zwiers, Statistical Analysis in Climate Research, 1999, 17.1);
2. slow misfit: the residuals are not white noise about the model. A lag in fast strokes, the
   SV10 switches, a drift make whole stretches alike, and those stretches are where τ and the
   charge are read. The cluster-robust ("sandwich") covariance over blocks of time of each
   pressure channel, C_CR = G/(G − 1)·(JᵀJ)⁻¹ (Σ_g J_gᵀ r_g r_gᵀ J_g)(JᵀJ)⁻¹
   (G blocks; Liang & Zeger, Biometrika 73, 1986; Cameron & Miller, J. Human Resources 50,
   2015), sees that misfit in the fitted parameters; per parameter the larger of the two
   variances is taken (a white residual gives C_CR ≈ C_GN, a structured one a larger C_CR).
   The blocks must be nearly independent of each other, so each channel's blocks are as long
   as its residuals stay correlated: ``BLOCK_S``, or the lag at which the channel's residual
   autocorrelation first falls below ``BLOCK_ACF``, if longer. A misfit of the heat exchange
   lasts about τ: on the simulated bench the residuals of a thermal hold are correlated 0.25
   at 10 s and fall below 0.1 at about 15 s, and 1 s blocks cut that misfit into pieces whose
   scores look independent. With them the four identification runs (spring, thermal, CVV
   steps, SV10) gave τ = 5.789 ± 0.0036 s for a true 5.8 s (3 SE off); with blocks as long as
   the correlation, ± 0.011 s. This is the residual-block bootstrap's linearisation (the
   sandwich is its limit for a linear model) without its refits; an effective sample size
   from the lag-one autocorrelation alone (part 1) sees only the white part;
3. timing: the gas-side pressures and the displacement come through different analogue
   filters whose delays the analysis removes as a pure group delay (``analysis.conditioning``);
   what is left is taken as a relative time shift δ, uniform within ± half a DAQ sample
   (the run's own rate: SD 1/(2·√3·rate)). Its effect on θ is linear,
   ∂θ/∂δ = (JᵀJ)⁻¹Jᵀ·ṗ_meas (a shift δ of the measured pressure moves each residual by
   −ṗ_meas·δ), so C_δ = (∂θ/∂δ)(∂θ/∂δ)ᵀ·SD². On simulated runs a shift of a quarter of a
   millisecond moves τ by about 0.2 % and the charge pressures by a few ppm;
4. zero: a constant error of a gas-pressure channel smaller than its ADC quantum
   q = range/2^bits (the run's calibration record) is not seen in the data but moves the
   charge pressure one for one; it is taken as uniform within ± q/2 per channel (SD q/√12,
   220 Pa for 16 bits over 50 MPa), ∂θ/∂b_k = −(JᵀJ)⁻¹Jᵀ·1_k,
   C_b = Σ_k (∂θ/∂b_k)(∂θ/∂b_k)ᵀ·q_k²/12. On simulated runs the charge pressure of the larger
   accumulator came out 100-150 Pa high (20 ppm) on every strut: within this, outside the
   noise part alone. A channel without an ADC record gets no such term (said in the note).

Standard error √C_jj, 95 % interval θ_j ± t(0.975, dof)·SE with dof the smaller of the
effective sample count less p and the block count less p, correlation C_jk/√(C_jj·C_kk).

Runs against each other (several runs): the model does not follow every run equally (the
damping envelope's valve-block flow: the model takes all the oil's compression from it, the
bench a 120 ml chamber; its gas pressures miss by 75 kPa RMS where the other runs' miss by the
transducer noise), and one such run pulls the joint fit off the truth of all (the seven
standard runs: the charge 28 SE off). So each run is also fitted on its own: one Gauss–Newton
step from the joint solution on its residuals alone, in the parameters it determines alone
(relative SE at most ``MAX_RELATIVE_SE``), with the covariance above from its own residuals
(no model evaluation: the joint fit's Jacobian rows of the run). Then

* a run whose residual RMS on a gas channel, fitted on its own, exceeds ``MAX_NOISE_RATIO``
  times that transducer's stated noise SD (the run's calibration record; without one the run
  is not judged so, and the message says the RMS only) is one the model cannot follow: left
  out (misfit² = RMS² − noise²: at 3x the model's error has 8 times the noise's variance).
  What the misfit most likely is, is read from its shape (``_misfit_shape``): the worst
  channel's residual (fitted on its own) is regressed, with the fitted parameters' Jacobian
  columns free, on one candidate shape at a time, from the model at the joint solution:
  its pressures' sensitivity to the *gas volume* at the charge position, ∂p/∂ln V0 (a gas
  volume, piston area or oil compliance off: a stiffness error; one more model run), its
  *thermal part* p·(1 − T_w/T) (the pressure its gas's heating adds: a gas whose heating
  on compression is not the model's nitrogen, e.g. an ideal gas with γ = 1.4, whose
  isentropic exponent is 1.40 where BWR nitrogen's is 1.49 at 5 MPa and 20 °C, scales it, and
  no τ takes that out), the *measured pressure's rate* (a time shift between pressure and
  displacement) and a *constant* (a transducer zero). The shape that takes the largest
  fraction R² = 1 − Σe²/Σr² of the residual is named, with its coefficient and the others'
  R²; under ``MIN_SHAPE_R2`` none is, and under ``SINGLE_SHAPE_SHARE`` of what all shapes
  take together (two misfits at once) it is said to be more than one, with each R². The
  samples where the model's strut side cavitates (its nominal damping's doing: its gas then
  does not follow the piston) are left out of this comparison and counted. On an
  independent bench's run (ideal N₂, γ = 1.4, τ = 4 s, 5 MPa) the thermal part took 99 % of
  the residual (the gas volume 97 %), coefficient 0.19: the run's thermal part is
  (1 − 0.19) of the model's, an exponent 1 + 0.81·0.49 ≈ 1.39;
  On the channel of an accumulator whose charge these runs leave at its nominal (closed and at
  rest, say) the residual's mean is taken out first: that level is the nominal charge's
  error, not the model's (a sealed accumulator 2 at 6.55 MPa against 6.5 vetoed the charge of
  accumulator 1, the only one stroked);
* of the others, with three or more runs, the one whose own estimates differ most from those
  of the other runs together (χ² = dᵀ(C_run + C_others)⁻¹d over the parameters both determine)
  is left out when its χ² probability is below ``P_OUTLIER`` over the number of runs tested
  (Bonferroni); one run at most: with two runs that disagree neither can be preferred;
* the runs kept are fitted again together (from the step's values), and each parameter's own
  estimates of the kept runs are tested against their weighted mean (Cochran's
  χ² = Σ (θ_i − θ̄)²/σ_i², k − 1 dof). When the scatter exceeds the SEs, the SE is scaled by
  S = √(χ²/(k − 1)) (the Particle Data Group's scale factor, Review of Particle Physics,
  Introduction, "unconstrained averaging"): the runs then say the SEs are too small by that
  much, and the interval widens rather than exclude values the runs support. The joint fit
  weighs the runs by their samples, the weighted mean by their SEs: when the two differ by
  more than the joint SE (a run the model follows badly but not badly enough to be left out
  pulls the joint value), the difference is added to the SE in quadrature. When S exceeds
  ``MAX_SCALE``, or the difference exceeds ``MAX_SCALE`` joint SEs, the status is
  ``inconsistent``, not ``identified``: the model does not
  describe the runs with one set of values, and the values, written with the widened SE,
  need the runs looked at (the message gives each run's own estimates). The test is on the
  size of the widening, not on a probability: the runs' SEs rest on the model's misfit and
  are seldom exact (on drawn struts behind the simulated bench's effects the four
  identification runs give S ≈ 2.4 for τ with χ² probability 0.0007, and S-scaled intervals
  that hold the truth); SEs that must grow more than ``MAX_SCALE`` times, or a joint value
  further than that many of its SEs from the mean, are no longer a matter of width.

Every run left out is named with the reason, its RMS and what it gives alone (the message, the
parameter file's comments, the terminal table, the report); never a silent drop.

Identifiability: a parameter whose relative standard error exceeds ``MAX_RELATIVE_SE`` (the runs
barely change the pressures when it changes: e.g. τ from strokes so slow that the gas stays
isothermal) is not determined: it is dropped, kept at its nominal value, and the fit repeated.
A parameter's accumulator is excited when its gas transducer has data and its valve was open
while the piston moved (``MIN_STROKE_M``).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from scipy import optimize, stats

from rigctl.analysis.rest import ChargeDrift, charge_drift
from rigctl.identify._result import (
    GAS_READINGS,
    Estimate,
    GroupResult,
    LeftOut,
    Undetermined,
    interval,
)
from rigctl.identify._runs import Run

#: every DECIMATE-th sample is a residual (2 kHz sampling, 256 Hz transducer filter)
DECIMATE = 8
#: a parameter with a larger relative standard error is "not determined by these runs"
MAX_RELATIVE_SE = 0.2
#: an accumulator is excited when its valve was open over at least this displacement range [m]
MIN_STROKE_M = 2e-3
#: identification bounds, as fractions of the nominal value (well inside StrutParams' ranges);
#: a result on a bound is reported, not written as identified
BOUNDS = {
    "acc1_charge_pressure_Pa": (0.5, 1.5),
    "acc2_charge_pressure_Pa": (0.5, 1.5),
    "thermal_time_constant_s": (0.05, 20.0),
}
PARAMETERS = tuple(BOUNDS)
#: shortest block of the cluster-robust covariance [s] (longer than a stroke's misfit)
BLOCK_S = 1.0
#: a channel's blocks are at least as long as the lag at which its residuals' autocorrelation
#: first falls below this
BLOCK_ACF = 0.1
#: a run whose residual RMS on a gas channel, the run fitted on its own, exceeds this many
#: times that transducer's stated noise SD is one the model cannot follow: it is left out
MAX_NOISE_RATIO = 3.0
#: with three or more runs, the run whose own estimates disagree most with the others' is left
#: out when the chi-square probability of the difference is below this over the runs tested
P_OUTLIER = 1e-3
#: the runs kept are inconsistent (status) when their own estimates of a parameter scatter
#: more than this many times their SEs (the scale factor S), or the joint value lies further
#: than this many of its SEs from their weighted mean
MAX_SCALE = 3.0
#: a residual is systematic, not noise, when its lag-one autocorrelation (at the decimated
#: samples, ``DECIMATE``: the transducers' low-pass leaves their noise there nearly
#: uncorrelated) exceeds this: more than half of each residual is carried into the next
SYSTEMATIC_RHO1 = 0.5
#: a misfit shape (``_misfit_shape``) is named when it takes at least this fraction of the
#: residual's sum of squares (with the fitted parameters free): more than half of the misfit
MIN_SHAPE_R2 = 0.5
#: one shape is named alone when it takes at least this share of what all the shapes together
#: take (``_misfit_shape``); else the misfit is said to be more than one, with each's R²
SINGLE_SHAPE_SHARE = 0.8
#: relative step of the gas volume for the pressures' sensitivity to it (``_misfit_shape``)
_VOLUME_STEP = 1e-3
#: where a channel's noise SD comes from when the run states it
STATED = "calibration record"
#: model evaluations the fit may take (each runs every spring run through the model once)
MAX_NFEV = 60
#: a value this close (relative to the bound interval) to a bound counts as at the bound
_AT_BOUND = 1e-3


@dataclass
class _Series:
    run: Run
    t: np.ndarray
    x: np.ndarray
    current: np.ndarray
    valve1: np.ndarray
    valve2: np.ndarray
    #: measured gas pressures at the decimated samples, per accumulator (NaN where missing)
    meas: dict[int, np.ndarray]
    pick: np.ndarray
    #: DAQ sample rate of the run [Hz] (from its sample times)
    rate_hz: float
    #: ADC quantum of each gas-pressure channel [Pa] (NaN: not recorded)
    quantum: dict[int, float]
    #: noise SD of each gas-pressure channel [Pa] (NaN: none known) and where it is from:
    #: the calibration record, else the readings' SD about a line over the run's rests
    noise: dict[int, float]
    noise_source: dict[int, str]
    #: the charge drift of each accumulator read at the run's rests (``rest.charge_drift``)
    drifts: list[ChargeDrift]


def _series(run: Run) -> _Series | None:
    s = run.analysis.samples
    t = s["time_s"].to_numpy(dtype=float)
    x = s["displacement"].to_numpy(dtype=float)
    if not np.isfinite(x).all():
        ok = np.isfinite(x)
        if ok.sum() < 2:
            return None
        x = np.interp(np.arange(x.size), np.nonzero(ok)[0], x[ok])
    cur = np.nan_to_num(s["cvv_current"].to_numpy(dtype=float), nan=0.0)
    cur = np.clip(cur, 0.0, run.nominal.cvv_max_current_A)
    v1 = s["valve1"].to_numpy().astype(bool)
    v2 = s["valve2"].to_numpy().astype(bool)
    pick = np.arange(0, t.size, DECIMATE)
    meas = {}
    for k in (1, 2):
        col = f"p_acc{k}_gas"
        if col in s.columns:
            meas[k] = s[col].to_numpy(dtype=float)[pick]
    dt = np.diff(t)
    rate = 1.0 / float(np.median(dt)) if dt.size else math.nan
    quantum, noise = _channel_records(run)
    source = {k: STATED for k in noise if math.isfinite(noise[k])}
    for k in (1, 2):
        if k in source:
            continue
        sds = [r.std_Pa for r in run.analysis.gas_rests if r.accumulator == k]
        sds = [v for v in sds if math.isfinite(v) and v > 0]
        if sds:
            # an upper bound: the SD about a line holds what of the relaxation a line misses
            noise[k] = float(np.median(sds))
            source[k] = f"none stated: the readings' median SD about a line at {len(sds)} rests"
    drifts = charge_drift(run.analysis.gas_rests)
    return _Series(run, t, x, cur, v1, v2, meas, pick, rate, quantum, noise, source, drifts)


def _channel_records(run: Run) -> tuple[dict[int, float], dict[int, float]]:
    """ADC quantum range/2^bits and stated noise SD of each gas-pressure channel [Pa], from
    the run's calibration record (NaN where it does not say)."""
    cal = run.analysis.metadata.get("calibration", {})
    quantum, noise = {}, {}
    for k in (1, 2):
        name = f"p_acc{k}_gas"
        try:
            span = float(cal[f"{name}.range_max"]) - float(cal[f"{name}.range_min"])
            quantum[k] = span / 2.0 ** int(cal[f"{name}.adc_bits"])
        except (KeyError, ValueError):
            quantum[k] = math.nan
        try:
            noise[k] = float(cal[f"{name}.noise_std"])
        except (KeyError, ValueError):
            noise[k] = math.nan
        if not (noise[k] > 0):
            noise[k] = math.nan
    return quantum, noise


def _excited(series: list[_Series]) -> dict[int, list[str]]:
    """accumulator -> runs in which it was connected while the piston moved and measured."""
    out: dict[int, list[str]] = {1: [], 2: []}
    for s in series:
        for k, valve in ((1, s.valve1), (2, s.valve2)):
            m = s.meas.get(k)
            if m is None or not np.isfinite(m).any() or not valve.any():
                continue
            x = s.x[valve]
            if float(np.ptp(x)) >= MIN_STROKE_M:
                out[k].append(s.run.name)
    return out


def _model_pressures(s: _Series, params: Any) -> dict[int, np.ndarray]:
    from rigctl.analysis.model_comparison import SAFE_VALVE1_OPEN, SAFE_VALVE2_OPEN
    from rigctl.model.strut import StrutModel

    model = StrutModel(params)
    state = model.initial_state(
        valve1=SAFE_VALVE1_OPEN, valve2=SAFE_VALVE2_OPEN, displacement_m=float(s.x[0])
    )
    result, _ = model.run(state, s.t, s.x, s.current, s.valve1, s.valve2)
    return {
        1: np.asarray(result.p_acc1, dtype=float)[s.pick],
        2: np.asarray(result.p_acc2, dtype=float)[s.pick],
    }


def _free_parameters(
    series: list[_Series], fixed: dict[str, float], nominal: Any
) -> tuple[list[str], list[Undetermined], list[str]]:
    """The parameters these runs excite (not fixed), those they leave nominal, the runs used."""
    excited = _excited(series)
    used = sorted({n for names in excited.values() for n in names})
    undetermined: list[Undetermined] = []
    free: list[str] = []
    for k in (1, 2):
        name = f"acc{k}_charge_pressure_Pa"
        if name in fixed:
            continue
        if excited[k]:
            free.append(name)
        else:
            undetermined.append(
                Undetermined(
                    name,
                    "gas",
                    getattr(nominal, name),
                    "Pa",
                    f"not excited by these runs: no run strokes accumulator {k} with its gas "
                    f"pressure p_acc{k}_gas recorded",
                )
            )
    tau = "thermal_time_constant_s"
    if tau not in fixed:
        if free:
            free.append(tau)
        else:
            undetermined.append(
                Undetermined(
                    tau,
                    "gas",
                    nominal.thermal_time_constant_s,
                    "s",
                    "not excited: no spring stroke",
                )
            )
    return free, undetermined, used


def identify_gas(runs: list[Run], fixed: dict[str, float]) -> GroupResult:
    """Fit charge pressures and τ (module docstring); ``fixed``: user values held constant."""
    series = [s for s in (_series(r) for r in runs) if s is not None]
    nominal = runs[0].nominal.replace({k: v for k, v in fixed.items() if k in PARAMETERS})
    free, undetermined, used = _free_parameters(series, fixed, nominal)
    if not free:
        return GroupResult(
            "gas",
            "not excited",
            "not excited by these runs: no accumulator was stroked with its gas pressure "
            "recorded (a spring run, procedures/spring.toml, excites it)",
            undetermined=undetermined,
        )
    active = [s for s in series if s.run.name in used]
    left_out: list[LeftOut] = []
    leaking = {s.run.name: d for s in active if (d := _drifting(s))}
    if leaking:
        # a charge that drifts through a run (a leak) is no one charge pressure: the run is
        # not fitted, and a parameter only it excited stays nominal, said so with the rate
        left_out += [_left_out_drifting(name, d) for name, d in leaking.items()]
        words = "; ".join(f"{name}: {_drift_words(d)}" for name, d in leaking.items())
        was_free = set(free)
        active = [s for s in active if s.run.name not in leaking]
        free, undetermined, used = _free_parameters(active, fixed, nominal)
        undetermined = [
            replace(
                u,
                reason=(
                    "not determined by these runs: the gas charge drifts through the run(s) "
                    f"that excite it ({words}): one charge pressure does not describe them, "
                    "and the pressures' misfit would be read as the other gas parameters' "
                    "(a tight accumulator's run determines it)"
                ),
            )
            if u.name in was_free
            else u
            for u in undetermined
        ]
        if not free:
            return GroupResult(
                "gas",
                "refused",
                f"the gas charge drifts through every run that excites the gas group ({words}): "
                "a leak; no single charge pressure describes them, no value is written",
                undetermined=undetermined,
                runs=tuple(sorted(leaking)),
                left_out=left_out,
            )
    fit = _fit_determined(active, nominal, free, undetermined, used, None)
    if isinstance(fit, GroupResult):
        fit.left_out = left_out + fit.left_out
        return fit
    # both tests on the joint fit's linearisation (no model evaluation), the second among the
    # runs the first keeps; then one fit of the runs kept
    checks = _run_checks(fit)
    drop = _to_leave_out(checks, "residual")
    kept_checks = [c for c in checks if c.index not in {d.index for d in drop}]
    drop += _to_leave_out(_against_others(fit, kept_checks), "estimates")
    if drop:
        drop = [
            replace(c, systematic=c.systematic + _misfit_shape(fit, c, nominal))
            if c.ratio > MAX_NOISE_RATIO and c.systematic.endswith("not noise")
            else c
            for c in drop
        ]
        left_out += [_left_out(c, fit, nominal) for c in drop]
        gone = {c.name for c in drop}
        kept = [s for s in active if s.run.name not in gone]
        if not kept:
            specs = nominal.specs()
            undetermined = undetermined + [
                Undetermined(
                    n,
                    "gas",
                    getattr(nominal, n),
                    specs[n].unit,
                    "not determined by these runs: the model cannot follow the run(s) that "
                    "excite it (left out: see the reason below); no value of it is claimed",
                )
                for n in fit.free
            ]
            return GroupResult(
                "gas",
                "refused",
                "the model cannot follow any run that excites the gas group (see the runs "
                "left out); no value is written",
                undetermined=undetermined,
                runs=tuple(used),
                left_out=left_out,
            )
        mask = np.isin(fit.rows.run, [i for i, s in enumerate(active) if s.run.name not in gone])
        start = _determined(fit, mask)
        guess = {fit.free[j]: float(v) for j, v in zip(start.cols, start.value, strict=True)}
        free, undetermined, used = _free_parameters(kept, fixed, nominal)
        for u in undetermined:
            if u.name in fit.free:
                undetermined[undetermined.index(u)] = replace(
                    u, reason=u.reason + " (the runs that did were left out: see above)"
                )
        if not free:
            return GroupResult(
                "gas",
                "refused",
                "every run that excites the gas group was left out; no value is written",
                undetermined=undetermined,
                runs=tuple(used),
                left_out=left_out,
            )
        active = kept
        x0 = np.array([guess.get(n, getattr(nominal, n)) for n in free])
        fit = _fit_determined(active, nominal, free, undetermined, used, x0)
        if isinstance(fit, GroupResult):
            fit.left_out = left_out
            return fit
        checks = _run_checks(fit)
    return _result(fit, nominal, undetermined, used, left_out, checks)


def _drifting(s: _Series) -> list[ChargeDrift]:
    """The accumulators of ``s`` whose charge drifts through the run (``rest.charge_drift``
    of its rests, as ``rigctl analyze`` reads it) and that the run strokes."""
    stroked = [k for k, names in _excited([s]).items() if names]
    return [d for d in s.drifts if d.drifting and d.accumulator in stroked]


def _drift_words(drifts: list[ChargeDrift]) -> str:
    return ", ".join(
        f"accumulator {d.accumulator}'s charge {'falls' if d.rate_per_s < 0 else 'rises'} "
        f"{abs(d.pct_per_h):.3g} %/h (± {d.rate_u_per_s * 360000:.2g} %/h; "
        f"{abs(d.kpa_per_min):.3g} kPa/min) over {d.n_rests} rests in {d.span_s:.0f} s"
        for d in drifts
    )


def _left_out_drifting(name: str, drifts: list[ChargeDrift]) -> LeftOut:
    return LeftOut(
        name,
        f"its gas charge drifts through the run: {_drift_words(drifts)} (each rest's settled "
        "pressure p + τ·dp/dt at one position, rigctl analyze's charge drift): a leak; one "
        "charge pressure does not describe it",
        "not fitted",
    )


def _fit_determined(
    active: list[_Series],
    nominal: Any,
    free: list[str],
    undetermined: list[Undetermined],
    used: list[str],
    x0: np.ndarray | None,
) -> _Fit | GroupResult:
    """The fit in the parameters the runs determine (the others are dropped, stay nominal and
    are added to ``undetermined``, and the fit repeated)."""
    specs = nominal.specs()
    free = list(free)
    while True:
        fit = _fit(active, nominal, free, x0)
        if isinstance(fit, str):
            return GroupResult("gas", "refused", fit, undetermined=undetermined, runs=tuple(used))
        weak = [
            n
            for n, rel in zip(free, fit.rel_se, strict=True)
            if not (rel <= MAX_RELATIVE_SE)  # also NaN: singular Jacobian
        ]
        if not weak:
            return fit
        at_noise = _noise_limited_rel_se(fit)
        for n in weak:
            j = free.index(n)
            reason = _weak_reason(fit, n, float(fit.rel_se[j]), float(at_noise[j]))
            if x0 is not None:
                x0 = np.delete(x0, free.index(n))
            free.remove(n)
            undetermined.append(Undetermined(n, "gas", getattr(nominal, n), specs[n].unit, reason))
        if not free:
            return GroupResult(
                "gas",
                "not excited",
                "no gas parameter is determined by these runs",
                undetermined=undetermined,
                runs=tuple(used),
            )


@dataclass
class _Rows:
    """What each residual of a fit belongs to (one entry per residual, run-ordered)."""

    #: index of the residual's series (run) in the fit's list
    run: np.ndarray
    #: its time from the start of its run [s]
    time: np.ndarray
    #: its block of the cluster-robust covariance (run, channel, a stretch of time as long as
    #: the channel's residuals stay correlated: ``_blocks``)
    block: np.ndarray
    #: the measured pressure's rate there [Pa/s]
    rate: np.ndarray
    #: its channel (run, accumulator), an index into the lists below
    channel: np.ndarray
    #: per channel: "<run> p_acc<k>_gas", its ADC quantum and stated noise SD [Pa] (0 / NaN:
    #: not recorded)
    channel_name: list[str]
    quantum: list[float]
    noise: list[float]
    no_quantum: list[str]
    timing_sd_s: float
    #: per channel: where its noise SD is from (``_Series.noise_source``)
    noise_source: list[str] = field(default_factory=list)


def _rows(series: list[_Series]) -> _Rows:
    runs, times, rates, channels = [], [], [], []
    names: list[str] = []
    quanta: list[float] = []
    noise: list[float] = []
    noise_source: list[str] = []
    no_quantum: list[str] = []
    for i, s in enumerate(series):
        tp = s.t[s.pick]
        for k, meas in s.meas.items():
            ok = np.isfinite(meas)
            times.append((tp - tp[0])[ok])
            rates.append(_rate(tp, meas)[ok])
            runs.append(np.full(int(ok.sum()), i))
            channels.append(np.full(int(ok.sum()), len(quanta)))
            names.append(f"{s.run.name} p_acc{k}_gas")
            q = s.quantum.get(k, math.nan)
            if not math.isfinite(q):
                no_quantum.append(names[-1])
            quanta.append(q if math.isfinite(q) else 0.0)
            noise.append(s.noise.get(k, math.nan))
            noise_source.append(s.noise_source.get(k, "none"))

    def cat(parts: list[np.ndarray], dtype: Any) -> np.ndarray:
        return np.concatenate(parts) if parts else np.zeros(0, dtype)

    return _Rows(
        cat(runs, np.int64), cat(times, float), np.zeros(0, np.int64), cat(rates, float),
        cat(channels, np.int64),
        names, quanta, noise, no_quantum,
        max(0.5 / (math.sqrt(3.0) * s.rate_hz) for s in series), noise_source,
    )  # fmt: skip


@dataclass
class _Cov:
    """The covariance of a least-squares estimate from its Jacobian and residuals."""

    cov: np.ndarray
    #: the timing and zero parts of each standard error (the value's unit)
    se_timing: np.ndarray
    se_zero: np.ndarray
    rho1: float
    blocks: int
    dof: int
    s2: float


def _covariance(jac: np.ndarray, r: np.ndarray, rows: _Rows, mask: np.ndarray) -> _Cov:
    """Parts 1-4 of the module docstring for the residuals ``r`` (those of ``rows`` where
    ``mask``) and their Jacobian ``jac`` (one row per residual)."""
    n, p = jac.shape
    s2 = float(r @ r) / max(n - p, 1)
    rho1 = _lag_one(r)
    inflation = (1.0 + rho1) / (1.0 - rho1)
    n_eff = max(int(n / inflation), p + 1)
    block = rows.block[mask]
    size = int(block.max()) + 1 if block.size else 0
    present = np.bincount(block, minlength=size) > 0
    g = int(present.sum())
    try:
        inv = np.linalg.inv(jac.T @ jac)
    except np.linalg.LinAlgError:
        inv = np.full((p, p), np.nan)
    cov_noise = s2 * inflation * inv
    cov = cov_noise
    if g > p:
        scores = np.column_stack(
            [np.bincount(block, weights=jac[:, j] * r, minlength=size)[present] for j in range(p)]
        )
        cov_cr = g / (g - 1.0) * inv @ (scores.T @ scores) @ inv
        # per parameter the larger variance; correlations from the covariance that gave it
        d_noise, d_cr = np.diag(cov_noise), np.diag(cov_cr)
        with np.errstate(invalid="ignore", divide="ignore"):
            scale = np.sqrt(np.maximum(d_noise, d_cr) / np.where(d_cr > 0, d_cr, np.nan))
        cov = cov_cr * np.outer(scale, scale)
    sens = inv @ (jac.T @ rows.rate[mask])
    se_timing = np.abs(sens) * rows.timing_sd_s
    cov = cov + np.outer(sens, sens) * rows.timing_sd_s**2
    cov_zero = np.zeros((p, p))
    channel = rows.channel[mask]
    for c in np.unique(channel):
        d = inv @ jac[channel == c].sum(axis=0)
        cov_zero += np.outer(d, d) * rows.quantum[c] ** 2 / 12.0
    cov = cov + cov_zero
    dof = min(n_eff, g if g > p else n_eff) - p
    return _Cov(cov, se_timing, np.sqrt(np.diag(cov_zero)), rho1, g, max(dof, 1), s2)


@dataclass
class _Fit:
    value: np.ndarray
    se: np.ndarray
    rel_se: np.ndarray
    corr: np.ndarray
    rms: float
    n: int
    dof: int
    at_bound: list[str]
    message: str
    rho1: float
    #: blocks of the cluster-robust covariance
    blocks: int
    #: the timing part of each parameter's standard error (same unit as the value)
    se_timing: np.ndarray
    timing_sd_s: float
    #: the zero part of each standard error, and the channels without an ADC record
    se_zero: np.ndarray
    no_quantum: list[str]
    #: the fitted runs, their residuals at the solution, its Jacobian and what each row is
    series: list[_Series]
    r: np.ndarray
    jac: np.ndarray
    rows: _Rows
    cov: np.ndarray
    #: the fitted parameters' names, and each channel's block length [s]
    free: list[str]
    block_s: list[float]
    #: per run: its name, the RMS of its residuals [Pa] and their count
    per_run: list[tuple[str, float, int]] = field(default_factory=list)


def _fit(
    series: list[_Series], nominal: Any, free: list[str], x0: np.ndarray | None = None
) -> _Fit | str:
    start = np.array([getattr(nominal, n) for n in free])
    lo = np.array([BOUNDS[n][0] * getattr(nominal, n) for n in free])
    hi = np.array([BOUNDS[n][1] * getattr(nominal, n) for n in free])
    # a start from an earlier fit of these parameters (inside the bounds)
    x_start = start if x0 is None else np.clip(x0, lo + 1e-6 * (hi - lo), hi - 1e-6 * (hi - lo))

    def residuals(theta: np.ndarray) -> np.ndarray:
        params = nominal.replace(dict(zip(free, map(float, theta), strict=True)))
        out = []
        for s in series:
            model = _model_pressures(s, params)
            for k, meas in s.meas.items():
                ok = np.isfinite(meas)
                out.append((model[k] - meas)[ok])
        return np.concatenate(out)

    rows = _rows(series)
    try:
        sol = optimize.least_squares(
            residuals,
            x_start,
            bounds=(lo, hi),
            x_scale=np.abs(start),
            diff_step=1e-4,
            method="trf",
            max_nfev=MAX_NFEV,
        )
    except (ValueError, ArithmeticError) as exc:
        return f"the gas fit failed: {exc}"
    if not sol.success and sol.status == 0:
        return (
            f"the gas fit did not converge in {sol.nfev} model evaluations "
            f"(scipy: {sol.message}); no value is written"
        )
    r = sol.fun
    n, p = r.size, len(free)
    if n <= p:
        return f"too few samples for the gas fit ({n} for {p} parameters)"
    jac = np.asarray(sol.jac)
    rows.block, block_s = _blocks(rows, r)
    c = _covariance(jac, r, rows, np.ones(n, bool))
    var = np.diag(c.cov)
    se = np.sqrt(np.where(var >= 0, var, np.nan))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = c.cov / np.outer(se, se)
        rel = se / np.abs(sol.x)
    span = hi - lo
    at_bound = [
        n
        for n, v, a, b, w in zip(free, sol.x, lo, hi, span, strict=True)
        if (v - a) <= _AT_BOUND * w or (b - v) <= _AT_BOUND * w
    ]
    per_run = []
    for i, s in enumerate(series):
        part = r[rows.run == i]
        if part.size:
            per_run.append((s.run.name, float(np.sqrt(np.mean(part**2))), int(part.size)))
    return _Fit(
        sol.x, se, rel, corr, math.sqrt(c.s2), n, c.dof, at_bound, str(sol.message), c.rho1,
        c.blocks, c.se_timing, rows.timing_sd_s, c.se_zero, rows.no_quantum, series, r, jac,
        rows, c.cov, list(free), list(block_s.values()) or [BLOCK_S], per_run,
    )  # fmt: skip


@dataclass
class _Linear:
    """A Gauss-Newton step from a fit on a subset of its residuals and parameters."""

    cols: list[int]
    value: np.ndarray
    cov: np.ndarray
    #: residuals after the step
    r: np.ndarray


def _linear(fit: _Fit, mask: np.ndarray, cols: list[int]) -> _Linear:
    jac = fit.jac[mask][:, cols]
    r = fit.r[mask]
    try:  # the normal equations: a few well-scaled columns, many rows
        step = np.linalg.solve(jac.T @ jac, -(jac.T @ r)) if cols else np.zeros(0)
    except np.linalg.LinAlgError:
        step = np.linalg.lstsq(jac, -r, rcond=None)[0]
    r_new = r + jac @ step
    cov = _covariance(jac, r_new, fit.rows, mask).cov if cols else np.zeros((0, 0))
    return _Linear(cols, fit.value[cols] + step, cov, r_new)


def _determined(fit: _Fit, mask: np.ndarray) -> _Linear:
    """The residuals in ``mask`` fitted on their own (one Gauss-Newton step from ``fit``), in
    the parameters they determine (relative SE at most ``MAX_RELATIVE_SE``)."""
    jac = fit.jac[mask]
    cols = [j for j in range(jac.shape[1]) if np.any(jac[:, j] != 0.0)]
    while True:
        lin = _linear(fit, mask, cols)
        with np.errstate(invalid="ignore", divide="ignore"):
            rel = np.sqrt(np.diag(lin.cov)) / np.abs(lin.value)
        keep = [c for c, x in zip(cols, rel, strict=True) if x <= MAX_RELATIVE_SE]
        if keep == cols:
            return lin
        cols = keep


@dataclass
class _RunCheck:
    """One run of a fit on its own (``_determined``) and against the other runs."""

    index: int
    name: str
    #: the parameters (indices into the fit's) the run alone determines, its estimates of
    #: them and their covariance
    cols: list[int]
    value: np.ndarray
    cov: np.ndarray
    #: RMS of its residuals fitted on its own [Pa]; the largest ratio of a channel's RMS to
    #: that channel's stated noise (NaN: no noise recorded), and that channel's words
    rms: float
    ratio: float
    worst: str
    #: chi-square of its estimates against those of the other runs, degrees of freedom, p
    chi2: float = math.nan
    dof: int = 0
    p: float = math.nan
    #: words for the worst channel's residual when far beyond the noise (``_systematic_words``,
    #: and for a run left out for it, ``_misfit_shape``'s)
    systematic: str = ""
    #: the worst channel (an index into the fit's rows' channels; -1: none judged)
    worst_channel: int = -1


def _run_checks(fit: _Fit) -> list[_RunCheck]:
    """Each run of ``fit`` on its own: a Gauss-Newton step from the joint solution on its
    residuals alone (no model evaluation)."""
    out = []
    for i, s in enumerate(fit.series):
        mask = fit.rows.run == i
        if not mask.any():
            continue
        own = _determined(fit, mask)
        channel = fit.rows.channel[mask]
        ratio, worst, rms_all = math.nan, "", float(np.sqrt(np.mean(own.r**2)))
        systematic = ""
        worst_channel = -1
        for c in np.unique(channel):
            part = own.r[channel == c]
            k = fit.rows.channel_name[c].rsplit(" ", 1)[1]
            if _charge_of(k) not in fit.free:
                # the accumulator's charge is held (not excited: closed and at rest, say): its
                # level is the nominal charge's error, no misfit of the model; its shape is
                part = part - float(np.mean(part))
            rms = float(np.sqrt(np.mean(part**2)))
            noise = fit.rows.noise[c]
            if math.isfinite(noise) and not (rms / noise <= ratio):
                ratio = rms / noise
                worst = (
                    f"{k} RMS {rms / 1e3:.3g} kPa, {ratio:.1f}x its transducer's "
                    f"{'stated ' if fit.rows.noise_source[c] == STATED else ''}noise "
                    f"{noise / 1e3:.3g} kPa ({fit.rows.noise_source[c]})"
                )
                systematic = _systematic_words(part, ratio)
                worst_channel = int(c)
        if not worst:
            worst = f"RMS {rms_all / 1e3:.3g} kPa (no noise in the calibration record)"
        out.append(
            _RunCheck(
                i, s.run.name, own.cols, own.value, own.cov, rms_all, ratio, worst,
                systematic=systematic, worst_channel=worst_channel,
            )
        )  # fmt: skip
    return out


def _charge_of(channel: str) -> str:
    """The charge parameter of a gas channel's accumulator (``p_acc2_gas`` ->
    ``acc2_charge_pressure_Pa``); "" for another channel."""
    match = re.fullmatch(r"p_acc(\d)_gas", channel)
    return f"acc{match.group(1)}_charge_pressure_Pa" if match else ""


def _systematic_words(r: np.ndarray, ratio: float) -> str:
    """Words for a residual far beyond the noise (over ``MAX_NOISE_RATIO`` times) that is
    systematic (lag-one autocorrelation over ``SYSTEMATIC_RHO1``); "" otherwise."""
    if not ratio > MAX_NOISE_RATIO:
        return ""
    rho = _lag_one(r)
    if rho <= SYSTEMATIC_RHO1:
        return ", far beyond the noise"
    return (
        f", far beyond the noise and systematic (lag-one autocorrelation {rho:.2f}, over "
        f"{SYSTEMATIC_RHO1:g}): a misfit of the model, not noise"
    )


def _model_trace(s: _Series, params: Any, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The model's gas pressure [Pa gauge] and temperature [K] of accumulator ``k`` and its
    strut-side cavity volume [m³] at the run's decimated samples (as ``_model_pressures``)."""
    from rigctl.analysis.model_comparison import SAFE_VALVE1_OPEN, SAFE_VALVE2_OPEN
    from rigctl.model.strut import StrutModel

    model = StrutModel(params)
    state = model.initial_state(
        valve1=SAFE_VALVE1_OPEN, valve2=SAFE_VALVE2_OPEN, displacement_m=float(s.x[0])
    )
    result, _ = model.run(state, s.t, s.x, s.current, s.valve1, s.valve2)
    p = np.asarray(result.p_acc1 if k == 1 else result.p_acc2, dtype=float)
    temp = np.asarray(result.T_gas1 if k == 1 else result.T_gas2, dtype=float)
    cavity = np.asarray(result.cavity_volume, dtype=float)
    return p[s.pick], temp[s.pick], cavity[s.pick]


def _isentropic_exponent(params: Any, k: int) -> float:
    """κ = −(v/p)·(∂p/∂v)_s = −(v/p)·[(∂p/∂v)_T − T·(∂p/∂T)_v²/cv] of the model's nitrogen
    (BWR) at accumulator ``k``'s charge state (1.4 for an ideal diatomic gas; 1.49 for
    nitrogen at 5 MPa gauge and 20 °C by Span et al., J. Phys. Chem. Ref. Data 29, 2000)."""
    from rigctl.model import nitrogen as n2

    p = getattr(params, f"acc{k}_charge_pressure_Pa") + params.atmospheric_pressure_Pa
    temp = params.charge_temperature_K
    v = n2.specific_volume_s(p, temp)
    dpdt = n2.dp_dT_s(v, temp)
    return float(-(v / p) * (n2.dp_dv_s(v, temp) - temp * dpdt**2 / n2.cv_s(v, temp)))


def _misfit_shape(fit: _Fit, check: _RunCheck, nominal: Any) -> str:
    """Words for what the worst channel's misfit most likely is, from its shape (module
    docstring: isothermal swing, thermal part, time shift, constant); "" when it cannot be
    read (no channel judged, too few samples)."""
    c = check.worst_channel
    if c < 0:
        return ""
    s = fit.series[check.index]
    name = fit.rows.channel_name[c].rsplit(" ", 1)[1]
    k = int(name[len("p_acc")])
    mask = fit.rows.run == check.index
    own = _determined(fit, mask)
    sel = fit.rows.channel[mask] == c
    r = own.r[sel]
    jac = fit.jac[mask][sel][:, own.cols]
    rate = fit.rows.rate[mask][sel]
    params = nominal.replace(dict(zip(fit.free, map(float, fit.value), strict=True)))
    p_gauge, temp, cavity = _model_trace(s, params, k)
    ok = np.isfinite(s.meas[k])
    p_abs = p_gauge[ok] + params.atmospheric_pressure_Pa
    temp, cavity = temp[ok], cavity[ok]
    if not (p_abs.size == r.size and np.isfinite(temp).all()):
        return ""
    keep = cavity <= 0.0
    iso = p_abs * params.ambient_temperature_K / temp
    vol_name = f"acc{k}_gas_volume_m3"
    vol = getattr(params, vol_name)
    bigger = params.replace({vol_name: vol * (1.0 + _VOLUME_STEP)})
    # the pressures' sensitivity to the gas volume, d p / d ln V0: a stiffness error
    p_vol = (_model_trace(s, bigger, k)[0][ok] - p_gauge[ok]) / _VOLUME_STEP
    shapes = {
        "volume": p_vol,
        "thermal": p_abs - iso,
        "lag": rate,
        "offset": np.ones_like(r),
    }
    r, jac = r[keep], jac[keep]
    if r.size <= jac.shape[1] + 1:
        return ""
    total = float(r @ r)
    fits: dict[str, tuple[float, float]] = {}
    for key, shape in shapes.items():
        x = np.column_stack([jac, shape[keep]])
        norm = np.linalg.norm(x, axis=0)
        norm[norm == 0] = 1.0
        coef = np.linalg.lstsq(x / norm, r, rcond=None)[0] / norm
        e = r - x @ coef
        fits[key] = (1.0 - float(e @ e) / total, float(coef[-1]))
    x_all = np.column_stack([jac] + [shape[keep] for shape in shapes.values()])
    norm_all = np.linalg.norm(x_all, axis=0)
    norm_all[norm_all == 0] = 1.0
    coef_all = np.linalg.lstsq(x_all / norm_all, r, rcond=None)[0] / norm_all
    e_all = r - x_all @ coef_all
    r2_all = 1.0 - float(e_all @ e_all) / total
    best = max(fits, key=lambda key: fits[key][0])
    r2, coef = fits[best]
    others = ", ".join(f"{_SHAPE_NAMES[key]} {fits[key][0]:.2f}" for key in fits if key != best)
    cavitates = int((~keep).sum())
    note = (
        f"; {cavitates} sample(s) where the model's strut side cavitates (its nominal damping; "
        "its gas does not follow the piston there) left out of this comparison"
        if cavitates
        else ""
    )
    if r2 < MIN_SHAPE_R2:
        return (
            f"; its shape is no one of the misfits weighed (R² of the residual, with the fitted "
            f"parameters free: {_SHAPE_NAMES[best]} {r2:.2f}, {others}; each under "
            f"{MIN_SHAPE_R2:g}){note}"
        )
    if r2 < SINGLE_SHAPE_SHARE * r2_all:
        # the shapes are far from orthogonal to each other and to the fitted parameters'
        # columns, so the joint coefficients are not each misfit's size: only the R² are said
        return (
            f"; its shape is more than one of the misfits weighed: alone each takes R² "
            f"{_SHAPE_NAMES[best]} {r2:.2f}, {others}; all together {r2_all:.2f} (with the "
            f"fitted parameters free): check the gas volume at the charge position ({vol_name} "
            f"= {vol * 1e3:.4g} l), the piston area, the oil compliance and that the gas is "
            f"nitrogen{note}"
        )
    head = f"; most likely, from its shape (R² {r2:.2f} of the residual, with the fitted "
    head += f"parameters free; {others}): "
    if best == "thermal":
        kappa = _isentropic_exponent(params, k)
        words = (
            f"the gas heats {'less' if coef > 0 else 'more'} on compression than the model's "
            f"nitrogen: the run's thermal part of the pressure (the pressure above the "
            f"isothermal one at the same gas volume) is {1 - coef:.0%} of the model's, an "
            f"isentropic exponent of about {1 + (1 - coef) * (kappa - 1):.3g} "
            f"against BWR nitrogen's {kappa:.3g} at the charge state, which no τ takes out: "
            "check that the accumulator gas is nitrogen (a bench or simulator with an ideal "
            "gas of γ = 1.4 gives this) and the energy equation's heat capacity"
        )
    elif best == "volume":
        compliance = params.oil_volume_m3 / params.oil_bulk_modulus_Pa
        words = (
            f"a stiffness error: the run's pressures follow a gas volume {-coef:+.1%} "
            f"against the model's {vol * 1e3:.4g} l at the charge position: check the gas "
            f"volume at the charge position ({vol_name} = {vol * 1e3:.4g} l), the "
            f"piston area ({params.piston_area_m2 * 1e6:.6g} mm²) and the oil compliance "
            f"(oil_volume_m3 / oil_bulk_modulus_Pa = {compliance * 1e18:.4g} mm³/MPa)"
        )
    elif best == "lag":
        words = (
            f"a time shift: the measured pressure {'lags' if coef > 0 else 'leads'} the model "
            f"by {abs(coef) * 1e3:.3g} ms (the residual follows its rate): check the pressure "
            "transducer's and the displacement's filters against the calibration record"
        )
    else:
        words = (
            f"a constant: the transducer reads {-coef / 1e3:+.4g} kPa against the model "
            "throughout: check its zero"
        )
    return head + words + note


#: the candidate misfit shapes of ``_misfit_shape``, in words
_SHAPE_NAMES = {
    "volume": "gas volume (stiffness)",
    "thermal": "thermal part (the gas's heating)",
    "lag": "pressure rate (a time shift)",
    "offset": "a constant (a zero)",
}


def _noise_limited_rel_se(fit: _Fit) -> np.ndarray:
    """Each parameter's relative SE if the residuals were the transducers' noise alone (white,
    each channel's noise SD): (JᵀJ)⁻¹Jᵀ·diag(σ²)·J(JᵀJ)⁻¹. How much the pressures depend on
    the parameter, apart from how well the model follows them; NaN without a noise SD."""
    sigma = np.asarray(fit.rows.noise, dtype=float)[fit.rows.channel]
    if not sigma.size or not np.isfinite(sigma).all():
        return np.full(len(fit.free), math.nan)
    try:
        inv = np.linalg.inv(fit.jac.T @ fit.jac)
    except np.linalg.LinAlgError:
        return np.full(len(fit.free), math.nan)
    cov = inv @ (fit.jac.T * sigma**2) @ fit.jac @ inv
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.asarray(np.sqrt(np.diag(cov)) / np.abs(fit.value), dtype=float)


def _weak_reason(fit: _Fit, name: str, rel: float, noise_rel: float) -> str:
    """Why ``name`` (relative SE ``rel`` over ``MAX_RELATIVE_SE``) is not determined: the
    pressures hardly depend on it (its SE at the noise alone, ``noise_rel``, is over the
    limit too), or the model does not follow the runs (the residual far beyond the noise)."""
    tau = "thermal_time_constant_s"
    noise = np.asarray(fit.rows.noise, dtype=float)
    if math.isfinite(noise_rel) and noise_rel <= MAX_RELATIVE_SE:
        ratio = fit.rms / float(np.sqrt(np.mean(noise**2)))
        systematic = (
            f", systematic (lag-one autocorrelation {fit.rho1:.2f})"
            if fit.rho1 > SYSTEMATIC_RHO1
            else ""
        )
        return (
            f"not determined by these runs: its relative standard error is {rel:.0%}, above "
            f"{MAX_RELATIVE_SE:.0%}, though the measured pressures do depend on it (with "
            f"residuals at the transducers' noise it would be {noise_rel:.1%}): the fit leaves "
            f"RMS {fit.rms / 1e3:.3g} kPa, {ratio:.1f}x the noise{systematic}, so the model "
            "does not follow these runs with one value of it"
        )
    at_noise = (
        f"; at the transducers' noise alone {noise_rel:.0%}" if math.isfinite(noise_rel) else ""
    )
    return (
        "not determined by these runs: the measured pressures hardly depend on it "
        f"(relative standard error above {MAX_RELATIVE_SE:.0%}{at_noise}"
        + (
            "; strokes faster than the gas's heat exchange and holds after them determine τ)"
            if name == tau
            else ")"
        )
    )


def _against_others(fit: _Fit, checks: list[_RunCheck]) -> list[_RunCheck]:
    """``checks`` with each run's estimates tested against those of the other runs of
    ``checks`` together (the chi-square of the difference)."""
    among = np.isin(fit.rows.run, [c.index for c in checks])
    out = []
    for check in checks:
        check = replace(check)
        others = among & (fit.rows.run != check.index)
        if check.cols and others.any():
            rest = _determined(fit, others)
            common = [c for c in check.cols if c in rest.cols]
            if common:
                a = [check.cols.index(c) for c in common]
                b = [rest.cols.index(c) for c in common]
                d = check.value[a] - rest.value[b]
                cov = check.cov[np.ix_(a, a)] + rest.cov[np.ix_(b, b)]
                try:
                    check.chi2 = float(d @ np.linalg.solve(cov, d))
                    check.dof = len(common)
                    check.p = float(stats.chi2.sf(check.chi2, check.dof))
                except np.linalg.LinAlgError:
                    pass
        out.append(check)
    return out


def _to_leave_out(checks: list[_RunCheck], stage: str) -> list[_RunCheck]:
    """``residual``: the runs the model cannot follow (``MAX_NOISE_RATIO``); ``estimates``:
    with three or more runs that determine a parameter, the one whose estimates disagree most
    with the others', when their chi-square probability is below ``P_OUTLIER`` over the number
    of runs tested (Bonferroni)."""
    if stage == "residual":
        return [c for c in checks if c.ratio > MAX_NOISE_RATIO]
    tested = [c for c in checks if c.dof > 0 and math.isfinite(c.p)]
    if len(tested) < 3:
        return []
    worst = min(tested, key=lambda c: c.p)
    return [worst] if worst.p < P_OUTLIER / len(tested) else []


def _own_words(check: _RunCheck, fit: _Fit, nominal: Any) -> str:
    specs = nominal.specs()
    se = np.sqrt(np.diag(check.cov))
    parts = [
        f"{fit.free[c]} {v:.6g} ± {e:.2g} {specs[fit.free[c]].unit}"
        for c, v, e in zip(check.cols, check.value, se, strict=True)
    ]
    return ", ".join(parts) if parts else "no parameter determined by it alone"


def _left_out(check: _RunCheck, fit: _Fit, nominal: Any) -> LeftOut:
    specs = nominal.specs()
    if check.ratio > MAX_NOISE_RATIO:
        reason = (
            "the model cannot follow its gas pressures: fitted on its own, "
            f"{check.worst}, above {MAX_NOISE_RATIO:g}x{check.systematic}"
        )
    else:
        reason = (
            "its estimates disagree with those of the other runs: chi-square "
            f"{check.chi2:.1f} for {check.dof} parameter(s), p = {check.p:.2g}, below "
            f"{P_OUTLIER:g} over the runs tested"
        )
    se = np.sqrt(np.diag(check.cov))
    rms = f"RMS {check.rms / 1e3:.3g} kPa over its gas channels, fitted on its own"
    return LeftOut(
        check.name,
        reason,
        rms if check.ratio > MAX_NOISE_RATIO else f"{rms} ({check.worst})",
        tuple(
            (fit.free[c], float(v), float(e), specs[fit.free[c]].unit)
            for c, v, e in zip(check.cols, check.value, se, strict=True)
        ),
    )


@dataclass
class _Agreement:
    """The runs' own estimates of one parameter against each other (Cochran's Q)."""

    runs: int
    chi2: float
    p: float
    #: the PDG scale factor sqrt(chi2/(runs − 1)), at least 1
    scale: float
    #: their weighted mean
    mean: float


def _agreement(checks: list[_RunCheck], j: int) -> _Agreement | None:
    vals, var = [], []
    for c in checks:
        if j in c.cols:
            k = c.cols.index(j)
            vals.append(float(c.value[k]))
            var.append(float(c.cov[k, k]))
    v, w = np.array(vals), 1.0 / np.array(var)
    if v.size < 2 or not np.isfinite(w).all() or (w <= 0).any():
        return None
    mean = float(np.sum(w * v) / w.sum())
    chi2 = float(np.sum(w * (v - mean) ** 2))
    dof = v.size - 1
    return _Agreement(
        v.size, chi2, float(stats.chi2.sf(chi2, dof)), max(1.0, math.sqrt(chi2 / dof)), mean
    )


def _blocks(rows: _Rows, r: np.ndarray) -> tuple[np.ndarray, dict[int, float]]:
    """The block of each residual, and each channel's block length [s]: stretches of
    ``BLOCK_S``, or longer, up to the lag at which the channel's residual autocorrelation first
    falls below ``BLOCK_ACF`` (a misfit of the heat exchange lasts about τ)."""
    block = np.zeros(r.size, np.int64)
    length: dict[int, float] = {}
    next_block = 0
    for c in range(len(rows.channel_name)):
        sel = np.nonzero(rows.channel == c)[0]
        if not sel.size:
            continue
        t = rows.time[sel]
        length[c] = max(BLOCK_S, _correlation_time(t, r[sel]))
        b = np.floor((t - t[0]) / length[c]).astype(np.int64)
        block[sel] = b + next_block
        next_block += int(b.max()) + 1
    return block, length


def _correlation_time(t: np.ndarray, r: np.ndarray) -> float:
    """The lag [s] at which the autocorrelation of ``r`` (samples at times ``t``, evenly
    spaced) first falls below ``BLOCK_ACF`` (0 for a single sample)."""
    if r.size < 3:
        return 0.0
    d = r - r.mean()
    f = np.fft.rfft(d, 2 * d.size)
    acf = np.fft.irfft(f * np.conj(f))[: d.size]
    if acf[0] <= 0:
        return 0.0
    below = np.nonzero(acf / acf[0] < BLOCK_ACF)[0]
    lag = int(below[0]) if below.size else d.size
    return lag * float(np.median(np.diff(t)))


def _rate(t: np.ndarray, p: np.ndarray) -> np.ndarray:
    """dp/dt of a measured series (central differences; NaN stretches give NaN) [Pa/s]."""
    if p.size < 2:
        return np.zeros_like(p)
    return np.nan_to_num(np.gradient(p, t), nan=0.0)


def _lag_one(r: np.ndarray) -> float:
    """Lag-one autocorrelation of the residuals, held within [0, 0.99] (negative: no inflation)."""
    if r.size < 3:
        return 0.0
    d = r - r.mean()
    den = float(d @ d)
    if den == 0.0:
        return 0.0
    return min(max(float(d[1:] @ d[:-1]) / den, 0.0), 0.99)


def _result(
    fit: _Fit,
    nominal: Any,
    undetermined: list[Undetermined],
    used: list[str],
    left_out: list[LeftOut],
    checks: list[_RunCheck],
) -> GroupResult:
    import pandas as pd

    free = fit.free
    specs = nominal.specs()
    residual = (
        f"RMS {fit.rms / 1e3:.2f} kPa of the gas pressures over {fit.n} {GAS_READINGS} "
        f"(every {DECIMATE}th sample of each gas channel; lag-one autocorrelation "
        f"{fit.rho1:.2f}; {fit.blocks} blocks of "
        f"{min(fit.block_s):.3g}-{max(fit.block_s):.3g} s)"
    )
    estimates = []
    refused = []
    disagree = []
    agreement_words = []
    for j, name in enumerate(free):
        if name in fit.at_bound:
            lo, hi = BOUNDS[name]
            refused.append(
                f"{name} ran to its identification bound ({fit.value[j]:.6g} {specs[name].unit}, "
                f"allowed {lo:g}-{hi:g} x nominal): the model cannot follow these runs with it; "
                "it stays nominal"
            )
            undetermined.append(
                Undetermined(
                    name,
                    "gas",
                    getattr(nominal, name),
                    specs[name].unit,
                    "at its bound: " + refused[-1],
                )
            )
            continue
        agree = _agreement(checks, j)
        se = float(fit.se[j])
        scale_words = ""
        if agree is not None:
            # the joint fit weighs the runs by their samples, the mean by their SEs: a joint
            # value that a run it does not follow pulls away from the others is seen here
            shift = float(fit.value[j]) - agree.mean
            z = abs(shift) / se if se > 0 else math.inf
            words = (
                f"{name}: {agree.runs} runs, chi-square {agree.chi2:.1f} for {agree.runs - 1} "
                f"dof (p = {agree.p:.2g}, scale factor {agree.scale:.2f}), their weighted "
                f"mean {agree.mean:.6g} {specs[name].unit}, {z:.1f} SE from the joint fit"
            )
            agreement_words.append(words)
            if agree.scale > MAX_SCALE or z > MAX_SCALE:
                disagree.append(words)
            if agree.scale > 1.0:
                scale_words = (
                    f"; SE scaled by {agree.scale:.2f} = sqrt(chi-square/dof) for the scatter "
                    f"of the {agree.runs} runs' own estimates"
                )
            if z > 1.0:
                scale_words += (
                    f"; the joint value's {abs(shift):.3g} {specs[name].unit} from the runs' "
                    "weighted mean added in quadrature"
                )
            se = math.hypot(se * agree.scale, shift if z > 1.0 else 0.0)
        low, high = interval(float(fit.value[j]), se, fit.dof)
        estimates.append(
            Estimate(
                name=name,
                group="gas",
                value=float(fit.value[j]),
                se=se,
                low=low,
                high=high,
                nominal=float(getattr(nominal, name)),
                unit=specs[name].unit,
                runs=tuple(used),
                residual=residual,
                n=fit.n,
                n_of=GAS_READINGS,
                note=(
                    f"SE includes {fit.se_timing[j]:.3g} {specs[name].unit} for a "
                    f"pressure-displacement timing uncertainty of "
                    f"{fit.timing_sd_s * 1e3:.3g} ms SD (half a DAQ sample), "
                    f"{fit.se_zero[j]:.3g} {specs[name].unit} for the gas transducers' zero "
                    "within half an ADC quantum, and the misfit between blocks "
                    "(cluster-robust)"
                    + (
                        f"; no ADC record for {', '.join(fit.no_quantum)}: no zero term there"
                        if fit.no_quantum
                        else ""
                    )
                    + scale_words
                    + ("; left out: " + ", ".join(x.run for x in left_out) if left_out else "")
                ),
            )
        )
    corr = pd.DataFrame(fit.corr, index=free, columns=free)
    if disagree:
        status = "inconsistent"
    else:
        status = "identified" if not refused and not undetermined else "partial"
    message = f"least squares on the gas pressures: {residual}"
    if len(fit.per_run) > 1:
        message += "; per run: " + ", ".join(
            f"{name} RMS {rms / 1e3:.3g} kPa ({c} readings)" for name, rms, c in fit.per_run
        )
    if len(checks) > 1:
        message += "; each run fitted on its own: " + ", ".join(
            f"{c.name} {c.worst if math.isfinite(c.ratio) else f'RMS {c.rms / 1e3:.3g} kPa'}"
            f" ({_own_words(c, fit, nominal)})"
            for c in checks
        )
    if agreement_words:
        message += "; the runs' own estimates against each other: " + "; ".join(agreement_words)
    if disagree:
        message += (
            f"; INCONSISTENT: the runs disagree beyond their uncertainties (scale factor or "
            f"distance above {MAX_SCALE:g}) in {', '.join(w.split(':')[0] for w in disagree)}: the "
            "model does not describe them all with one set of values; the SEs are scaled by "
            "the scatter, but check the runs (the per-run estimates above)"
        )
    for x in left_out:
        message += f"; LEFT OUT {x.run}: {x.reason}"
    if refused:
        message += "; " + "; ".join(refused)
    return GroupResult("gas", status, message, estimates, undetermined, corr, tuple(used), left_out)

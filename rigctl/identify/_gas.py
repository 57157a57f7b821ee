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
   charge are read. The cluster-robust ("sandwich") covariance over blocks of ``BLOCK_S``
   seconds of each pressure channel, C_CR = G/(G − 1)·(JᵀJ)⁻¹ (Σ_g J_gᵀ r_g r_gᵀ J_g)(JᵀJ)⁻¹
   (G blocks; Liang & Zeger, Biometrika 73, 1986; Cameron & Miller, J. Human Resources 50,
   2015), sees that misfit in the fitted parameters; per parameter the larger of the two
   variances is taken (a white residual gives C_CR ≈ C_GN, a structured one a larger C_CR);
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

Identifiability: a parameter whose relative standard error exceeds ``MAX_RELATIVE_SE`` (the runs
barely change the pressures when it changes: e.g. τ from strokes so slow that the gas stays
isothermal) is not determined: it is dropped, kept at its nominal value, and the fit repeated.
A parameter's accumulator is excited when its gas transducer has data and its valve was open
while the piston moved (``MIN_STROKE_M``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import optimize

from rigctl.identify._result import Estimate, GroupResult, Undetermined, interval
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
#: length of the blocks of the cluster-robust covariance [s] (longer than a stroke's misfit)
BLOCK_S = 1.0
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
    return _Series(run, t, x, cur, v1, v2, meas, pick, rate, _quanta(run))


def _quanta(run: Run) -> dict[int, float]:
    """ADC quantum range/2^bits of each gas-pressure channel from the calibration record."""
    cal = run.analysis.metadata.get("calibration", {})
    out = {}
    for k in (1, 2):
        name = f"p_acc{k}_gas"
        try:
            span = float(cal[f"{name}.range_max"]) - float(cal[f"{name}.range_min"])
            out[k] = span / 2.0 ** int(cal[f"{name}.adc_bits"])
        except (KeyError, ValueError):
            out[k] = math.nan
    return out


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


def identify_gas(runs: list[Run], fixed: dict[str, float]) -> GroupResult:
    """Fit charge pressures and τ (module docstring); ``fixed``: user values held constant."""
    series = [s for s in (_series(r) for r in runs) if s is not None]
    excited = _excited(series)
    nominal = runs[0].nominal.replace({k: v for k, v in fixed.items() if k in PARAMETERS})
    used = sorted({n for names in excited.values() for n in names})
    undetermined: list[Undetermined] = []
    free: list[str] = []
    specs = nominal.specs()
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
    if not free:
        return GroupResult(
            "gas",
            "not excited",
            "not excited by these runs: no accumulator was stroked with its gas pressure "
            "recorded (a spring run, procedures/spring.toml, excites it)",
            undetermined=undetermined,
        )
    active = [s for s in series if s.run.name in used]
    while True:
        fit = _fit(active, nominal, free)
        if isinstance(fit, str):
            return GroupResult("gas", "refused", fit, undetermined=undetermined, runs=tuple(used))
        weak = [
            n
            for n, rel in zip(free, fit.rel_se, strict=True)
            if not (rel <= MAX_RELATIVE_SE)  # also NaN: singular Jacobian
        ]
        if not weak:
            break
        for n in weak:
            free.remove(n)
            undetermined.append(
                Undetermined(
                    n,
                    "gas",
                    getattr(nominal, n),
                    specs[n].unit,
                    "not determined by these runs: the measured pressures hardly depend on it "
                    f"(relative standard error above {MAX_RELATIVE_SE:.0%}"
                    + (
                        "; strokes faster than the gas's heat exchange and holds after them "
                        "determine τ)"
                        if n == tau
                        else ")"
                    ),
                )
            )
        if not free:
            return GroupResult(
                "gas",
                "not excited",
                "no gas parameter is determined by these runs",
                undetermined=undetermined,
                runs=tuple(used),
            )
    return _result(fit, free, nominal, undetermined, used)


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
    #: blocks of the cluster-robust covariance, and which part set each SE (noise/blocks)
    blocks: int
    #: the timing part of each parameter's standard error (same unit as the value)
    se_timing: np.ndarray
    timing_sd_s: float
    #: the zero part of each standard error, and the channels without an ADC record
    se_zero: np.ndarray
    no_quantum: list[str]
    #: per run: its name, the RMS of its residuals [Pa] and their count
    per_run: list[tuple[str, float, int]] = field(default_factory=list)


def _fit(series: list[_Series], nominal: Any, free: list[str]) -> _Fit | str:
    x0 = np.array([getattr(nominal, n) for n in free])
    lo = np.array([BOUNDS[n][0] * getattr(nominal, n) for n in free])
    hi = np.array([BOUNDS[n][1] * getattr(nominal, n) for n in free])

    def residuals(theta: np.ndarray) -> np.ndarray:
        params = nominal.replace(dict(zip(free, map(float, theta), strict=True)))
        out = []
        for s in series:
            model = _model_pressures(s, params)
            for k, meas in s.meas.items():
                ok = np.isfinite(meas)
                out.append((model[k] - meas)[ok])
        return np.concatenate(out)

    # per residual: its block (run, channel, BLOCK_S of time) and the measured pressure's rate
    # and its channel (run, accumulator), with that channel's ADC quantum
    blocks: list[np.ndarray] = []
    counts: dict[str, int] = {}
    rates: list[np.ndarray] = []
    channels: list[np.ndarray] = []
    quanta: list[float] = []
    no_quantum: list[str] = []
    next_block = 0
    for s in series:
        tp = s.t[s.pick]
        for k, meas in s.meas.items():
            ok = np.isfinite(meas)
            counts[s.run.name] = counts.get(s.run.name, 0) + int(ok.sum())
            b = np.floor((tp - tp[0]) / BLOCK_S).astype(np.int64)
            blocks.append(b[ok] + next_block)
            next_block += int(b.max()) + 1 if b.size else 0
            rates.append(_rate(tp, meas)[ok])
            channels.append(np.full(int(ok.sum()), len(quanta)))
            q = s.quantum.get(k, math.nan)
            if not math.isfinite(q):
                no_quantum.append(f"{s.run.name} p_acc{k}_gas")
            quanta.append(q if math.isfinite(q) else 0.0)
    block = np.concatenate(blocks) if blocks else np.zeros(0, np.int64)
    rate = np.concatenate(rates) if rates else np.zeros(0)
    channel = np.concatenate(channels) if channels else np.zeros(0, np.int64)
    timing_sd = max(0.5 / (math.sqrt(3.0) * s.rate_hz) for s in series)

    try:
        sol = optimize.least_squares(
            residuals,
            x0,
            bounds=(lo, hi),
            x_scale=np.abs(x0),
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
    s2 = float(r @ r) / (n - p)
    rho1 = _lag_one(r)
    inflation = (1.0 + rho1) / (1.0 - rho1)
    n_eff = max(int(n / inflation), p + 1)
    jac = np.asarray(sol.jac)
    ids, inverse = np.unique(block, return_inverse=True)
    g = int(ids.size) if r.size == block.size else 0
    try:
        inv = np.linalg.inv(jac.T @ jac)
    except np.linalg.LinAlgError:
        inv = np.full((p, p), np.nan)
    cov_noise = s2 * inflation * inv
    cov = cov_noise
    if g > p:
        scores = np.zeros((g, p))
        np.add.at(scores, inverse, jac * r[:, None])
        cov_cr = g / (g - 1.0) * inv @ (scores.T @ scores) @ inv
        # per parameter the larger variance; correlations from the covariance that gave it
        d_noise, d_cr = np.diag(cov_noise), np.diag(cov_cr)
        scale = np.sqrt(np.maximum(d_noise, d_cr) / np.where(d_cr > 0, d_cr, np.nan))
        cov = cov_cr * np.outer(scale, scale)
    sens = inv @ (jac.T @ rate) if rate.size == r.size else np.full(p, np.nan)
    se_timing = np.abs(sens) * timing_sd
    cov = cov + np.outer(sens, sens) * timing_sd**2
    cov_zero = np.zeros((p, p))
    if channel.size == r.size:
        for c, q in enumerate(quanta):
            d = inv @ jac[channel == c].sum(axis=0)
            cov_zero += np.outer(d, d) * q**2 / 12.0
    se_zero = np.sqrt(np.diag(cov_zero))
    cov = cov + cov_zero
    var = np.diag(cov)
    se = np.sqrt(np.where(var >= 0, var, np.nan))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(se, se)
        rel = se / np.abs(sol.x)
    span = hi - lo
    at_bound = [
        n
        for n, v, a, b, w in zip(free, sol.x, lo, hi, span, strict=True)
        if (v - a) <= _AT_BOUND * w or (b - v) <= _AT_BOUND * w
    ]
    dof = min(n_eff, g if g > p else n_eff) - p
    per_run = []
    if sum(counts.values()) == r.size:
        start = 0
        for name, c in counts.items():
            part = r[start : start + c]
            start += c
            per_run.append((name, float(np.sqrt(np.mean(part**2))) if c else math.nan, c))
    return _Fit(
        sol.x, se, rel, corr, math.sqrt(s2), n, max(dof, 1), at_bound, str(sol.message), rho1,
        g, se_timing, timing_sd, se_zero, no_quantum, per_run,
    )  # fmt: skip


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
    fit: _Fit, free: list[str], nominal: Any, undetermined: list[Undetermined], used: list[str]
) -> GroupResult:
    import pandas as pd

    specs = nominal.specs()
    residual = (
        f"RMS {fit.rms / 1e3:.2f} kPa of the gas pressures over {fit.n} samples "
        f"(lag-one autocorrelation {fit.rho1:.2f}; {fit.blocks} blocks of {BLOCK_S:g} s)"
    )
    estimates = []
    refused = []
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
        low, high = interval(float(fit.value[j]), float(fit.se[j]), fit.dof)
        estimates.append(
            Estimate(
                name=name,
                group="gas",
                value=float(fit.value[j]),
                se=float(fit.se[j]),
                low=low,
                high=high,
                nominal=float(getattr(nominal, name)),
                unit=specs[name].unit,
                runs=tuple(used),
                residual=residual,
                n=fit.n,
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
                ),
            )
        )
    corr = pd.DataFrame(fit.corr, index=free, columns=free)
    status = "identified" if not refused and not undetermined else "partial"
    message = f"least squares on the gas pressures: {residual}"
    if len(fit.per_run) > 1:
        message += "; per run: " + ", ".join(
            f"{name} RMS {rms / 1e3:.3g} kPa ({c} samples)" for name, rms, c in fit.per_run
        )
    if refused:
        message += "; " + "; ".join(refused)
    return GroupResult("gas", status, message, estimates, undetermined, corr, tuple(used))

"""Group ``sv10``: the SV10-24 switching delay against the pressure drop (eq. 4.18).

The model (``rigctl.model.valves``, ``rigctl.model.gas``): a valve command ramps the valve's
opening f linearly from its value to the commanded end over the delay
T(ΔP) = c2·ΔP² + c1·ΔP + c0 (ΔP [MPa] the drop over the valve at the command, T [s]), and an
accumulator behind a partly open valve gets the fraction φ = 1 − (1 − f)^(dt / 1 ms) of the
update toward the oil pressure per step (eq. 4.19).

What excites it: a valve **opened** onto an accumulator at another pressure while the other
valve is open (``procedures/identify-sv10.toml``: one accumulator stroked alone and held, then
both connected; a switch in mid-stroke serves as well: the law below holds whatever the oil
pressure does). The open accumulator A sets the oil pressure at the valve block
(its valve is fully open: P_oil = P_A); the opening one, B, follows the model's law, which is
tested here on the gas-side transducers alone, without the gas model (so neither the charges
nor τ enter, nor the other groups' results):

    B[k] = B_c[k] + φ_k·(A[k] − B_c[k]),  B_c[k] = B[k−1] + ḃ·dt,  φ_k = φ(f_k, dt),
    f_k = min((k − k_0 + 1)·dt / T, 1)   for k ≥ k_0 (k_0 the first sample with the valve open)

driven by the measured A (``p_acc{1,2}_gas``, delay-compensated by the analysis), from the
level and drift ḃ of B over the ``PRE_S`` before the command (a closed accumulator relaxes
toward ambient), as ``gas_step`` advances a valve at the DAQ rate. The measured B is that plus
a constant b, the two transducers' relative zero, solved linearly for each T; T by a bounded
scalar search (``scipy.optimize.minimize_scalar``) over the ``POST_S`` after the command. The
pressure drop of the switch is ΔP = A − B + b at the sample before the command (the drop
``gas_step`` evaluates eq. 4.18 at), its sign is immaterial (eq. 4.18 takes the magnitude).

Observability: the two pressures meet within about √(2·T·1 ms) (10 ms at T = 50 ms; faster
when the opening accumulator is the larger one), so the transient moves with √T and a
timing error δ of the command moves T by ∂T/∂δ ≈ −2T/t_meet, 10-25 ms per ms. Each switch's
SE therefore has two parts: the noise, s²/(JᵀJ) with J = ∂r/∂T (central differences) and the
AR(1) inflation (1 + ρ₁)/(1 − ρ₁) of the residuals (as ``_gas``), and the command's timing
within its sample, uniform over one DAQ period (SD dt/√12: the bench latches the command at a
sample; when in that sample the coil was switched is not recorded), ∂T/∂δ from the same
search repeated with the ramp shifted by ±δ. The SE of ΔP (the pre-command levels, ~1 kPa) moves
T by under 0.01 ms and is left out. On the simulated bench the delays come out 0.4-1.5 ms short
(four drawn struts, ``tests/identify/test_coverage.py``): its transducer filters are the
bilinear transform of the 256 Hz Butterworth with the cut-off pre-warped, whose delay at DC is
0.024 ms shorter than the analogue filter's that the analysis removes, so the pressures come
0.024 ms early; ×(10-25) is the shortfall. With a 900 Hz filter the mismatch is 0.19 ms and the
shortfall 2.5-7 ms: a real (analogue) filter has no such mismatch.

The coefficients: weighted least squares of T_i on (ΔP_i², |ΔP_i|, 1) with weights 1/SE_i²,
covariance (XᵀWX)⁻¹ scaled by the Birge ratio χ²/(n − p) when that exceeds 1 (switches that
scatter about the curve by more than their SEs say), 95 % intervals with t(0.975, n − p).
A coefficient whose SE exceeds ``MAX_RELATIVE_SE`` of its value (a term not two SEs from zero;
c1 typically: 0.2 ms/MPa over 10 MPa is 2 ms, within the other two's freedom) is not
determined by these switches: it stays nominal, is subtracted, and the others are fitted
again. The delay itself, T(ΔP) at the
round pressure drops ``REPORT_DROPS_MPA`` inside the range the switches covered (no
extrapolation), is reported with its SE from the covariance (``sv10_delay_at_<x>MPa_s``, a
table value, not a ``--params`` name): the issue's target is on that delay (±3 ms).

Whether a switch follows the law at all is tested before its delay is used: the law has one
shape of transient for every T (an opening whose flow is limited only by f and the 1 ms scale,
so a fully open valve equalises within about a millisecond), and a valve whose own flow
conductance limits the flow (an orifice: the flow goes as √ΔP, the pressures approach each
other over many milliseconds whatever the opening law), or that does not move for a dead time
and then opens, gives another shape that a longer T only imitates. The fit's residual variance
is compared with what the transducers alone leave: the opening accumulator's pressure about its
line over the ``PRE_S`` before the command (it is closed and at rest there), its variance
s_B², twice it for the residual (the fit subtracts a second transducer's reading, the open
accumulator's, after the meeting). A residual variance above the F distribution's
``FOLLOWS_QUANTILE`` quantile of that (n − 2 and m − 2 degrees of freedom, n and m the samples
after and before the command) is more than noise: the transient is not eq. 4.19's, and the
switch's delay is not used. On the simulated bench (which is eq. 4.19) the ratio is 0.5-1.0 at
0.6-10 MPa; on an independent bench with an orifice of 3.7e-5 m² (C_d·A, 90 l/min at 0.7 MPa)
after a 30 ms ramp it is 3-580, and the "delays" 77-421 ms for a 30 ms ramp. A switch whose
search runs to the end of ``T_BOUNDS`` has no delay either; the message gives when the
pressures began to move (10 % of the drop) and met (90 %), which shows a dead time: eq. 4.19
with even the longest T moves them by 10 % within ``√(2·0.105·T·1 ms)`` ≈ 10 ms. When as many
switches fail either way as follow, the valve is not the model's and the group is refused with
what was seen; otherwise the failing ones are left out and counted.

Not used: closings (an open valve has no pressure drop over it: eq. 4.18 is then c0 alone, and
at rest the pressures stay equal, nothing to see), openings from the locked state (the oil's
small compliance meets the accumulator's pressure in the first step, whatever T is), a valve
switched within ``SETTLED_S`` before the window (it may not be fully open or closed yet) or
again within it, and drops below ``MIN_DROP_PA``; the message counts them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import optimize, stats

from rigctl.identify._result import SV10_OPENINGS, Estimate, GroupResult, Undetermined, interval
from rigctl.identify._runs import Run
from rigctl.model.valves import blend_factor, switching_delay

GROUP = "sv10"
#: eq. 4.18's coefficients, in the order of the design matrix's columns (ΔP², ΔP, 1)
NAMES = ("sv10_delay_c2_s_MPa2", "sv10_delay_c1_s_MPa", "sv10_delay_c0_s")
UNITS = {"sv10_delay_c2_s_MPa2": "s/MPa2", "sv10_delay_c1_s_MPa": "s/MPa", "sv10_delay_c0_s": "s"}
#: window before the command (levels and drift) and after it (the fit) [s]
PRE_S = 0.02
POST_S = 0.05
#: both valves must have held their states this long before the window (fully open or closed:
#: twice the delay at 10 MPa, five times at no drop) [s]
SETTLED_S = 0.2
#: smallest pressure drop of a switch used [Pa]: 50x the transducers' noise of the prototype
MIN_DROP_PA = 0.2e6
#: search interval of each switch's delay T [s]
T_BOUNDS = (2e-3, 0.5)
#: quantile of the F distribution above which a switch's residual variance, against twice its
#: transducer's variance before the command, is more than noise (module docstring)
FOLLOWS_QUANTILE = 0.999
#: fractions of the pressure drop gone at which the measured transient "began" and "met"
ONSET_FRACTION = 0.1
MEET_FRACTION = 0.9
#: a coefficient with a larger relative SE is not determined by the switches (module docstring)
MAX_RELATIVE_SE = 0.5
#: pressure drops at which the identified delay is reported (inside the switches' range) [MPa]
REPORT_DROPS_MPA = (1.0, 2.0, 4.0, 6.0, 8.0, 10.0)
_PA_PER_MPA = 1e6


@dataclass
class Switch:
    """One valve opened under a pressure drop (module docstring)."""

    run: str
    valve: int
    t_cmd: float
    #: time from the command [s], the open accumulator's and the opening one's gas pressure [Pa]
    t: np.ndarray
    a: np.ndarray
    b: np.ndarray
    #: the open accumulator's and the opening one's level at the sample before the command [Pa]
    a0: float
    b0: float
    #: the opening accumulator's drift before the command [Pa/s]
    b_rate: float
    dt: float
    #: the opening accumulator's noise about its line before the command [Pa], and the
    #: number of samples it was taken from
    noise_Pa: float = math.nan
    noise_n: int = 0
    #: filled by the fit
    delay_s: float = math.nan
    se_s: float = math.nan
    drop_Pa: float = math.nan
    zero_Pa: float = 0.0
    rms_Pa: float = math.nan
    timing_s: float = math.nan
    rho: float = math.nan
    #: residual variance over twice the pre-command noise variance, and the largest that is
    #: still noise (``FOLLOWS_QUANTILE``)
    excess: float = math.nan
    excess_limit: float = math.nan

    @property
    def follows(self) -> bool:
        """The fit's residual is the transducers' noise (module docstring)."""
        return bool(self.excess <= self.excess_limit)

    def gone_s(self, fraction: float) -> float:
        """Time after the command [s] at which ``fraction`` of the measured drop is gone
        (NaN: not within the window)."""
        rel = (self.b - self.a) / (self.b0 - self.a0)
        hit = np.flatnonzero(rel <= 1.0 - fraction)
        return float(self.t[hit[0]]) if hit.size else math.nan


def _simulate(sw: Switch, delay: float, shift: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """The opening accumulator's pressure by the model's law (zero relative offset) and the
    weight W_k = Π(1 − φ) of its start value (module docstring)."""
    k = np.arange(sw.a.size)
    f = np.clip(((k + 1) * sw.dt - shift) / delay, 0.0, 1.0)
    keep = 1.0 - blend_factor(f, sw.dt)
    out = np.empty(sw.a.size)
    w = np.empty(sw.a.size)
    b, wk = sw.b0, 1.0
    step = sw.b_rate * sw.dt
    for i in range(sw.a.size):
        bc = b + step
        b = sw.a[i] + keep[i] * (bc - sw.a[i])
        wk *= keep[i]
        out[i] = b
        w[i] = wk
    return out, w


def _residual(sw: Switch, delay: float, shift: float = 0.0) -> tuple[np.ndarray, float]:
    """Measured minus model over the window, with the relative zero b solved linearly."""
    y0, w = _simulate(sw, delay, shift)
    # the model's start is the measured level less b: y = y0 − b·W + b
    x = 1.0 - w
    den = float(x @ x)
    b = float(x @ (sw.b - y0)) / den if den > 0.0 else 0.0
    return sw.b - y0 - b * x, b


def _lag_one(r: np.ndarray) -> float:
    d = r - r.mean()
    den = float(d @ d)
    if r.size < 3 or den == 0.0:
        return 0.0
    return min(max(float(d[1:] @ d[:-1]) / den, 0.0), 0.99)


def _best_delay(sw: Switch, shift: float = 0.0) -> tuple[float, bool]:
    sol = optimize.minimize_scalar(
        lambda d: float(np.sum(_residual(sw, d, shift)[0] ** 2)),
        bounds=T_BOUNDS,
        method="bounded",
        options={"xatol": 1e-6},
    )
    lo, hi = T_BOUNDS
    ok = bool(sol.success) and sol.x - lo > 1e-4 and hi - sol.x > 1e-3
    return float(sol.x), ok


def _fit_switch(sw: Switch) -> bool:
    """Fill ``sw``'s delay, SE, pressure drop (module docstring); False when the search ran to
    the end of its interval (the switch does not follow the model's law)."""
    delay, ok = _best_delay(sw)
    if not ok:
        return False
    r, zero = _residual(sw, delay)
    h = max(1e-5, 0.01 * delay)
    jac = (_residual(sw, delay + h)[0] - _residual(sw, delay - h)[0]) / (2 * h)
    n = r.size
    s2 = float(r @ r) / max(n - 2, 1)
    rho = _lag_one(r)
    infl = (1 + rho) / (1 - rho)
    var_noise = s2 * infl / float(jac @ jac) if float(jac @ jac) > 0 else math.inf
    shift = 0.25 * sw.dt
    d_plus, _ = _best_delay(sw, shift)
    d_minus, _ = _best_delay(sw, -shift)
    dt_ddelta = (d_plus - d_minus) / (2 * shift)
    timing = abs(dt_ddelta) * sw.dt / math.sqrt(12.0)
    sw.delay_s = delay
    sw.se_s = math.sqrt(var_noise + timing**2)
    sw.timing_s = timing
    sw.zero_Pa = zero
    sw.drop_Pa = sw.a0 - sw.b0 + zero
    sw.rms_Pa = math.sqrt(s2)
    sw.rho = rho
    if sw.noise_n > 2 and sw.noise_Pa > 0.0:
        sw.excess = s2 / (2.0 * sw.noise_Pa**2)
        sw.excess_limit = float(stats.f.ppf(FOLLOWS_QUANTILE, n - 2, sw.noise_n - 2))
    else:  # no noise to compare with (a noise-free record): the test cannot be made
        sw.excess, sw.excess_limit = 0.0, math.inf
    return True


def switches(runs: list[Run]) -> tuple[list[Switch], dict[str, int]]:
    """Every valve opened under a pressure drop, and the count of switches left out."""
    out: list[Switch] = []
    left = {
        "closing": 0,
        "from the locked state": 0,
        "switched again": 0,
        "small drop": 0,
        "incomplete window": 0,
        "run(s) without both gas-side pressures": 0,
    }
    for run in runs:
        s = run.analysis.samples
        if any(
            c not in s.columns or not np.isfinite(s[c].to_numpy(dtype=float)).any()
            for c in ("p_acc1_gas", "p_acc2_gas")
        ):
            left["run(s) without both gas-side pressures"] += 1
            continue
        t = s["time_s"].to_numpy(dtype=float)
        rate = float(run.analysis.rate_hz)
        dt = 1.0 / rate
        pre, post = round(PRE_S * rate), round(POST_S * rate)
        settle = round(SETTLED_S * rate)
        opened = {1: s["valve1"].to_numpy().astype(bool), 2: s["valve2"].to_numpy().astype(bool)}
        gas = {
            1: s["p_acc1_gas"].to_numpy(dtype=float),
            2: s["p_acc2_gas"].to_numpy(dtype=float),
        }
        for valve in (1, 2):
            other = 3 - valve
            v, o = opened[valve], opened[other]
            change = np.nonzero(v[1:] != v[:-1])[0] + 1
            for k in change:
                k0 = int(k)
                if not v[k0]:
                    left["closing"] += 1
                    continue
                if k0 - pre - settle < 0 or k0 + post > t.size:
                    left["incomplete window"] += 1
                    continue
                win = slice(k0 - pre, k0 + post)
                if not o[k0 - pre - settle : k0 + post].all():
                    # the other valve closed, or opened too shortly before to be fully open
                    left["from the locked state"] += 1
                    continue
                if v[k0 - pre - settle : k0].any() or not v[k0 : k0 + post].all():
                    left["switched again"] += 1  # not fully closed, or closed again
                    continue
                a_all, b_all = gas[other][win], gas[valve][win]
                if not (np.isfinite(a_all).all() and np.isfinite(b_all).all()):
                    left["incomplete window"] += 1
                    continue
                tp = t[k0 - pre : k0] - t[k0 - 1]
                ca = np.polyfit(tp, a_all[:pre], 1)
                cb = np.polyfit(tp, b_all[:pre], 1)
                if abs(float(ca[1] - cb[1])) < MIN_DROP_PA:
                    left["small drop"] += 1
                    continue
                noise = b_all[:pre] - np.polyval(cb, tp)
                sw = Switch(
                    run.name,
                    valve,
                    float(t[k0]),
                    t[k0 : k0 + post] - t[k0],
                    a_all[pre:],
                    b_all[pre:],
                    float(ca[1]),
                    float(cb[1]),
                    float(cb[0]),
                    dt,
                    noise_Pa=float(np.sqrt(noise @ noise / max(pre - 2, 1))),
                    noise_n=pre,
                )
                out.append(sw)
    return out, left


def _not_excited(nominal: object, fixed: dict[str, float], why: str) -> GroupResult:
    return GroupResult(
        GROUP,
        "not excited",
        why,
        undetermined=[
            Undetermined(n, GROUP, float(getattr(nominal, n)), UNITS[n], "not excited")
            for n in NAMES
            if n not in fixed
        ],
    )


def _left_text(left: dict[str, int]) -> str:
    parts = [f"{v} {k}" for k, v in left.items() if v]
    return ("; not used: " + ", ".join(parts)) if parts else ""


def _span(values: list[float], scale: float = 1e3, fmt: str = ".3g") -> str:
    """``lo-hi`` of finite ``values`` × ``scale`` (one number when they agree), or "-"."""
    v = [x * scale for x in values if math.isfinite(x)]
    if not v:
        return "-"
    lo, hi = format(min(v), fmt), format(max(v), fmt)
    return lo if lo == hi else f"{lo}-{hi}"


def _not_the_law(
    found: list[Switch], unbounded: list[Switch], strays: list[Switch], fitted: list[Switch]
) -> str:
    """What the failing switches showed, leading the refusal (module docstring)."""
    parts = []
    if strays:
        parts.append(
            f"{len(strays)} of {len(found)} valve opening(s) do not follow eq. 4.19's "
            "transient: the fit leaves a residual variance "
            f"{_span([sw.excess for sw in strays], 1.0, '.2g')} times the gas transducers' "
            f"noise before the command (noise allows up to "
            f"{_span([sw.excess_limit for sw in strays], 1.0, '.2g')}), systematic (lag-1 "
            f"correlation {_span([sw.rho for sw in strays], 1.0, '.2f')}); the pressures "
            f"begin to move {_span([sw.gone_s(ONSET_FRACTION) for sw in strays])} ms and "
            f"meet {_span([sw.gone_s(MEET_FRACTION) for sw in strays])} ms after the command "
            "(10 % and 90 % of the drop gone), where "
            "eq. 4.19's fully open valve equalises within ~1 ms: a "
            "flow-limited valve (its flow conductance, not its opening, sets how fast the "
            "pressures equalise), which eq. 4.19 does not model; the delays fitted to them "
            f"({_span([sw.delay_s for sw in strays])} ms) would not be the valve's"
        )
    if unbounded:
        slowest = math.sqrt(2.0 * -math.log1p(-ONSET_FRACTION) * T_BOUNDS[1] * 1e-3)
        onsets = [sw.gone_s(ONSET_FRACTION) for sw in unbounded]
        late = [x for x in onsets if math.isfinite(x)]
        cause = (
            "where eq. 4.19's opening starts at the command and moves them by 10 % within "
            f"{slowest * 1e3:.2g} ms even at the longest delay: a valve that does not open for "
            "a dead time after its command, which the model does not have"
            if late and float(np.median(late)) > slowest
            else "a transient eq. 4.19 cannot make with any delay in that interval"
        )
        parts.append(
            f"{len(unbounded)} of {len(found)} valve opening(s) have no delay eq. 4.19 can "
            f"follow (the search over {T_BOUNDS[0] * 1e3:g}-{T_BOUNDS[1] * 1e3:g} ms ran to "
            f"its end): the pressures begin to move {_span(onsets)} ms and meet "
            f"{_span([sw.gone_s(MEET_FRACTION) for sw in unbounded])} ms after the command "
            f"(10 % and 90 % of the drop gone), {cause}"
        )
    verdict = (
        "no switch left to fit"
        if len(fitted) < 2
        else f"as many fail as the {len(fitted)} that follow: the valve is not the model's"
    )
    return "; ".join(parts) + f"; {verdict}"


def identify_sv10(runs: list[Run], fixed: dict[str, float]) -> GroupResult:
    """eq. 4.18's coefficients from valve openings (module docstring)."""
    nominal = runs[0].nominal
    found, left = switches(runs)
    if not found:
        return _not_excited(
            nominal,
            fixed,
            "not excited by these runs: no SV10 opened under a pressure drop of at "
            f"least {MIN_DROP_PA / 1e6:g} MPa with the other valve open "
            "(procedures/identify-sv10.toml excites it)" + _left_text(left),
        )
    searched = [sw for sw in found if _fit_switch(sw)]
    unbounded = [sw for sw in found if sw not in searched]
    strays = [sw for sw in searched if not sw.follows]
    fitted = [sw for sw in searched if sw.follows]
    if unbounded:
        left["no fit (delay at the end of its search interval)"] = len(unbounded)
    if strays:
        left["transient not eq. 4.19's (residual above the noise)"] = len(strays)
    free = [n for n in NAMES if n not in fixed]
    if not free:
        return GroupResult(GROUP, "skipped", "every coefficient fixed by --fix")
    failed = len(unbounded) + len(strays)
    if len(fitted) < 2 or (failed and failed >= len(fitted)):
        if failed:
            why = _not_the_law(found, unbounded, strays, fitted)
            reason = "the switches do not follow eq. 4.19"
        else:
            why = (
                f"{len(found)} opening(s) found, {len(fitted)} switch(es) fitted: too few for "
                "eq. 4.18's coefficients (at least 2; procedures/identify-sv10.toml has 10 at "
                "1-10 MPa)"
            )
            reason = "too few switches"
        result = _not_excited(nominal, fixed, why + "; they stay nominal" + _left_text(left))
        result.status = "refused"
        result.undetermined = [
            Undetermined(u.name, GROUP, u.nominal, u.unit, reason) for u in result.undetermined
        ]
        return result
    drops = np.array([abs(sw.drop_Pa) / _PA_PER_MPA for sw in fitted])
    y = np.array([sw.delay_s for sw in fitted])
    se = np.array([sw.se_s for sw in fitted])
    design = {
        NAMES[0]: drops**2,
        NAMES[1]: drops,
        NAMES[2]: np.ones_like(drops),
    }
    values = {n: float(fixed.get(n, getattr(nominal, n))) for n in NAMES}
    undetermined: list[Undetermined] = []
    # too few switches for every coefficient: the linear term goes first, then the quadratic
    while len(fitted) - len(free) < 2 and len(free) > 1:
        drop = NAMES[1] if NAMES[1] in free else NAMES[0]
        free.remove(drop)
        undetermined.append(
            Undetermined(
                drop,
                GROUP,
                values[drop],
                UNITS[drop],
                f"{len(fitted)} switches are too few to fit it with the others",
            )
        )
    while True:
        x = np.column_stack([design[n] for n in free])
        rhs = y - sum((design[n] * values[n] for n in NAMES if n not in free), np.zeros_like(y))
        w = 1.0 / se**2
        xtwx = x.T @ (x * w[:, None])
        cov0 = np.linalg.inv(xtwx)
        coef = cov0 @ (x.T @ (w * rhs))
        resid = rhs - x @ coef
        dof = len(fitted) - len(free)
        chi2 = float(np.sum(w * resid**2))
        birge = max(chi2 / dof, 1.0) if dof > 0 else 1.0
        cov = cov0 * birge
        ses = np.sqrt(np.diag(cov))
        rel = [ses[j] / abs(coef[j]) if coef[j] != 0 else math.inf for j in range(len(free))]
        negative = [j for j in range(len(free)) if coef[j] < 0.0 and rel[j] <= MAX_RELATIVE_SE]
        if negative and len(free) > 1:
            # a determined term below its bound: kept nominal (said so), the others refitted
            j = min(negative, key=lambda i: coef[i] / ses[i])
            name = free.pop(j)
            undetermined.append(
                Undetermined(
                    name,
                    GROUP,
                    values[name],
                    UNITS[name],
                    f"driven below its bound 0 ({coef[j]:.3g} ± {ses[j]:.2g} {UNITS[name]}): "
                    "the switches do not follow eq. 4.18 with a non-negative term; kept "
                    "nominal and the others fitted again",
                )
            )
            continue
        worst = int(np.argmax(rel))
        if rel[worst] <= MAX_RELATIVE_SE or len(free) == 1:
            break
        name = free.pop(worst)
        undetermined.append(
            Undetermined(
                name,
                GROUP,
                values[name],
                UNITS[name],
                f"not determined by these switches (fitted {coef[worst]:.3g} ± "
                f"{ses[worst]:.2g} {UNITS[name]}, relative SE above {MAX_RELATIVE_SE:g}): "
                "kept nominal and the others fitted again",
            )
        )
    used = tuple(sorted({sw.run for sw in fitted}))
    estimates: list[Estimate] = []
    resid_text = (
        f"RMS {math.sqrt(float(np.mean(resid**2))) * 1e3:.2g} ms of {len(fitted)} switch "
        f"delays about eq. 4.18 (chi2/dof {chi2 / dof if dof else math.nan:.2g}); each switch "
        f"fitted to {np.median([sw.rms_Pa for sw in fitted]) / 1e3:.2g} kPa RMS (median)"
    )
    below = False
    for j, name in enumerate(free):
        value, s_j = float(coef[j]), float(ses[j])
        if value < 0.0:
            below = True
            undetermined.append(
                Undetermined(
                    name,
                    GROUP,
                    values[name],
                    UNITS[name],
                    f"driven below its bound 0 ({value:.3g} ± {s_j:.2g} {UNITS[name]}): the "
                    "switches do not follow eq. 4.18 with a non-negative term; kept nominal "
                    "(no delay is written)",
                )
            )
            continue
        low, high = interval(value, s_j, dof)
        estimates.append(
            Estimate(
                name, GROUP, value, s_j, low, high, float(getattr(nominal, name)), UNITS[name],
                used, resid_text, len(fitted), SV10_OPENINGS,
                f"eq. 4.18 with ΔP in MPa; from {len(fitted)} openings at "
                f"{drops.min():.2g}-{drops.max():.2g} MPa",
            )
        )  # fmt: skip
        values[name] = value
    status = "identified" if not undetermined else "partial"
    # the delay itself at round drops inside the covered range
    idx = [NAMES.index(n) for n in free]
    for p_mpa in REPORT_DROPS_MPA:
        if below or not (drops.min() - 1e-9 <= p_mpa <= drops.max() + 1e-9):
            continue
        g = np.array([design_row(p_mpa)[i] for i in idx])
        val = float(switching_delay(p_mpa * _PA_PER_MPA, *(values[n] for n in NAMES)))
        s_d = float(math.sqrt(g @ cov @ g))
        low, high = interval(val, s_d, dof)
        estimates.append(
            Estimate(
                f"sv10_delay_at_{p_mpa:g}MPa_s", GROUP, val, s_d, low, high,
                float(switching_delay(p_mpa * _PA_PER_MPA, *(getattr(nominal, n) for n in NAMES))),
                "s", used, resid_text, len(fitted), SV10_OPENINGS,
                "switching delay at this pressure drop; a table value, not a --params name",
            )
        )  # fmt: skip
    message = (
        f"{len(fitted)} valve opening(s), pressure drops "
        f"{drops.min():.2g}-{drops.max():.2g} MPa; delay "
        f"{y.min() * 1e3:.3g}-{y.max() * 1e3:.3g} ms (per-switch SE "
        f"{np.median(se) * 1e3:.2g} ms median, of which timing "
        f"{np.median([sw.timing_s for sw in fitted]) * 1e3:.2g} ms)" + _left_text(left)
    )
    if not estimates:
        status = "refused"
    names = [e.name for e in estimates if e.name in NAMES]
    sel = [free.index(n) for n in names]
    sd = np.sqrt(np.diag(cov))[sel]
    corr = pd.DataFrame(cov[np.ix_(sel, sel)] / np.outer(sd, sd), index=names, columns=names)
    return GroupResult(GROUP, status, message, estimates, undetermined, corr, runs=used)


def design_row(p_mpa: float) -> tuple[float, float, float]:
    """The row of eq. 4.18's design matrix at a drop of ``p_mpa`` [MPa]: (ΔP², ΔP, 1)."""
    return (p_mpa * p_mpa, p_mpa, 1.0)

"""The hydro-pneumatic spring: two floating-piston accumulators behind SV10 valves, and the oil.

Thesis section 4.3 (eq. 4.7–4.19) with the BWR nitrogen model of ``rigctl.model.nitrogen``.

The system
----------
The strut piston (area A) pushes oil, ``dV_piston = A·dx`` per step (> 0 in compression), into
the valve block. Behind it, SV10 valve 1 (normally open) leads to accumulator 1 (0.16 l gas)
and valve 2 (normally closed) to accumulator 2 (0.04 l gas); each accumulator is a floating
piston with nitrogen above it. This module returns the oil pressure at the valve block on the
accumulator side; the damping valves (``rigctl.model.damping``) sit between it and the strut.

* **Gas**: BWR per kg, eq. 4.14; gas mass from BWR at the charge state
  (``nitrogen.mass_for_charge``), not from the ideal-gas law of eq. 4.8, so the model starts at
  its own charge pressure. Charge and returned pressures are **gauge**; the gas model uses
  absolute pressure = gauge + ``atmospheric_pressure_Pa``. Specific volume v = V_gas / m
  (eq. 4.9, 4.10) with V_gas = V0 − A·x + ΔV_oil: eq. 4.9 as printed adds disp·A, i.e. its
  displacement is positive in extension; here compression is positive (DESIGN.md).
  Validity: that of BWR (``nitrogen``: 250–400 K, up to ~30 MPa tested); the stepper keeps
  running, finite, beyond it (end stops, 50+ MPa), with growing EOS error.
* **Energy equation** (eq. 4.13) per accumulator, T_s = ambient temperature, time constant τ.
  Discretised with the trapezoidal rule (implicit, second order, time-symmetric): a closed
  stroke retraced returns to its starting state, and the relaxation factor
  (1 − h/2)/(1 + h/2), h = dt/τ, matches e^(−dt/τ) to O(h³) and cannot overshoot ambient for
  any dt < 2τ. A closed valve keeps its gas volume; the gas there only relaxes toward ambient.
* **Oil compressibility** (eq. 4.7): the oil between piston and valves, V_oil, has compliance
  C = V_oil/β; its volume change is C·(P − P_before) per step. The thesis adds ΔV = P·V_oil/β to
  the gas volume; only the change matters and it is referred to the state at the start of the
  step. With both valves closed (locked) the oil is the only spring: P rises by dV/C. Oil
  compressibility switched off removes it from the gas spring, but the locked state always
  keeps it (a rigid lock would leave the pressure undefined).
* **Flow split** (eq. 4.15–4.17): Q_piston = Q_1 + Q_2 + Q_oil with equal pressures on an open
  path. Eq. 4.16 as printed (Q3 = Q_frac·Q1 + (1 − Q_frac)·Q2) mixes the split and the flows;
  what it means is Q1 = s·Q3, Q2 = (1 − s)·Q3 with the split s such that P1 = P2 (eq. 4.17).
  Here the split is not iterated on by itself: each step solves the mass balance and the
  pressure condition of each connected accumulator together, by Newton's method on (P, v1, v2)
  with the analytic Jacobian reduced to one scalar equation for P (the Schur complement, whose
  denominator C + Σ m_k φ_k / |∂F_k/∂v| is always positive, so the step is always defined).
  The split is then s = Q1 / (Q1 + Q2) from the state. Newton is warm-started with the
  previous step's changes (volumes, temperatures, oil pressure) carried forward and stops when
  its correction is below 1e-6 (relative; the error left is its square, ~1e-12) and the
  midpoint temperature has settled: 1 evaluation per step at constant velocity, 2 in
  accelerating strokes, 3–4 at a valve switch or a reversal. Cost (this machine, one core,
  CPU time, heavily shared): about 100–130 ns per step at constant velocity with both
  accumulators connected (the thesis 4.3.2 case; the same step with a free ideal-gas EOS in
  place of BWR takes about 40 ns). What bounds it: each step depends on the one before, so its
  time is the latency of one evaluation's chain, from the step's start values to its end: three
  divisions, two exponentials (BWR's exp(−γ/v²) and cv0's Planck–Einstein term, both at the
  midpoint; inline, ``nitrogen.exp_neg_s``), the heating coefficient's polynomials and the
  Schur complement. The step keeps everything else off that chain: the other divisions
  (``_end_state``, the Schur complement), BWR's volume terms at the end state (evaluated while
  the end temperature is solved for, ``nitrogen.pressure_parts_inv_s``), reference counting
  (no array enters an inlined helper). Every iterate is projected into the end stops. If Newton
  has not converged in ``_NEWTON_MAX_ITER`` iterations, a bracketed solve takes over (bisection
  on P, in which the mass balance is monotone, with a bracketed Newton per accumulator) and the
  step is flagged ``FLAG_SOLVER_FALLBACK``. There are no secant steps: the thesis' secant
  solve overshot at valve switches (fig. 4.13).
* **SV10 switching** (eq. 4.18–4.19, ``rigctl.model.valves``): a command ramps the valve's
  opening f linearly over the delay of eq. 4.18 at the pressure drop over the valve at that
  moment; an accumulator behind a partly open valve gets the fraction φ of the pressure update
  toward the oil pressure (eq. 4.19, read as the thesis' per-millisecond fraction).
* **End stops**: the gas volume can never exceed the accumulator volume (floating piston on
  its bottom stop, ``accN_volume_m3``): there the accumulator decouples and the oil pressure
  falls by oil compressibility alone (``FLAG_STOP_BOTTOM``). The gas volume is kept above
  ``_GAS_VOLUME_FLOOR`` × its charge volume (floating piston near its top) and the step is
  flagged ``FLAG_STOP_TOP``. The oil pressure is kept above ``_OIL_MIN_ABS_PA`` absolute
  (cavitation, ``FLAG_CAVITATION``). A gas mass lowered to zero (a leak) is held at
  ``_MASS_FLOOR_KG``. Nothing produces NaN.

State vector (``gas_initial_state``), float64, indices ``GAS_*``: pressures are gauge [Pa];
temperatures [K]; gas volumes [m³]; gas masses [kg] (a leak may lower them between steps; the
pressures follow on the next step); flows into each accumulator [m³/s] (> 0 in compression);
opening fractions [0..1]; the last command of each valve (1 open, 0 closed); the ramp rate of
each valve's opening [1/s]; the flags and Newton iterations of the last step; the last step's
oil pressure and gas temperature changes (the warm start).

Stability (tested in ``tests/model/test_gas.py``): each step solves the implicit balance to
~1e-12, so there is no numerical overshoot. Two bounds are checked with 1 m/s strokes and valve
commands in mid-stroke at 1 and 2 kHz: (1) the second law: a gas that exchanges heat only with
the wall at T_s keeps its entropy between s(v_min, T_s) and s(v_max, T_s) of the volumes it
reaches, so its pressure at volume v lies between the isentropes through those two states
(integrated independently with scipy); (2) the difference to a 20 kHz reference run stays below
2·max|dP/dt|·dt, the effect of a command landing up to one sample late plus the one-sample lag
of the step. Across a valve opening the pressure difference between the accumulators decays
without changing sign (up to the heat exchanged during one sample, ~100 Pa).

A step with ``dt ≤ 0`` (a repeated time stamp) is a quasi-static move: the valves' ramps do not
advance, the gas exchanges no heat, and the flows are reported as 0.
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path
from typing import Any, Literal

import numba
import numpy as np
from numpy.typing import NDArray

from rigctl.errors import ParameterError
from rigctl.model import nitrogen as n2
from rigctl.model import valves
from rigctl.model.params import StrutParams

__all__ = [
    "FLAG_CAVITATION",
    "FLAG_SOLVER_FALLBACK",
    "FLAG_STOP_BOTTOM",
    "FLAG_STOP_TOP",
    "GAS_CMD1",
    "GAS_CMD2",
    "GAS_DP_OIL",
    "GAS_DT1",
    "GAS_DT2",
    "GAS_FLAGS",
    "GAS_ITER",
    "GAS_MASS1",
    "GAS_MASS2",
    "GAS_OPEN1",
    "GAS_OPEN2",
    "GAS_P1",
    "GAS_P2",
    "GAS_P_OIL",
    "GAS_Q1",
    "GAS_Q2",
    "GAS_RATE1",
    "GAS_RATE2",
    "GAS_SIZE",
    "GAS_T1",
    "GAS_T2",
    "GAS_VOL1",
    "GAS_VOL2",
    "GP_AREA",
    "GP_SIZE",
    "charge_masses",
    "gas_initial_state",
    "gas_params",
    "gas_step",
    "run_gas",
    "spring_curve",
]

# --- state vector indices ------------------------------------------------------------------
GAS_P_OIL = 0  #: oil pressure at the valve block, accumulator side [Pa gauge]
GAS_P1 = 1  #: gas pressure, accumulator 1 [Pa gauge]
GAS_P2 = 2  #: gas pressure, accumulator 2 [Pa gauge]
GAS_T1 = 3  #: gas temperature, accumulator 1 [K]
GAS_T2 = 4  #: gas temperature, accumulator 2 [K]
GAS_VOL1 = 5  #: gas volume, accumulator 1 [m³]
GAS_VOL2 = 6  #: gas volume, accumulator 2 [m³]
GAS_MASS1 = 7  #: gas mass, accumulator 1 [kg]
GAS_MASS2 = 8  #: gas mass, accumulator 2 [kg]
GAS_Q1 = 9  #: oil flow into accumulator 1 over the last step [m³/s]
GAS_Q2 = 10  #: oil flow into accumulator 2 over the last step [m³/s]
GAS_OPEN1 = 11  #: opening fraction of valve 1 [0..1]
GAS_OPEN2 = 12  #: opening fraction of valve 2 [0..1]
GAS_CMD1 = 13  #: last command of valve 1 (1 open, 0 closed)
GAS_CMD2 = 14  #: last command of valve 2
GAS_RATE1 = 15  #: ramp rate of valve 1's opening [1/s] (0 when settled)
GAS_RATE2 = 16  #: ramp rate of valve 2's opening [1/s]
GAS_FLAGS = 17  #: FLAG_* bits of the last step
GAS_ITER = 18  #: Newton iterations of the last step
GAS_DP_OIL = 19  #: oil pressure change over the last step [Pa] (warm start)
GAS_DT1 = 20  #: gas temperature change of accumulator 1 over the last step [K] (warm start)
GAS_DT2 = 21  #: gas temperature change of accumulator 2 over the last step [K] (warm start)
GAS_SIZE = 22

# --- flags (bits of state[GAS_FLAGS]) ---------------------------------------------------------
FLAG_STOP_BOTTOM = 1  #: a floating piston sat on its bottom stop (gas at accumulator volume)
FLAG_STOP_TOP = 2  #: a gas volume was held at its floor
FLAG_CAVITATION = 4  #: the oil pressure was held at its absolute minimum
FLAG_SOLVER_FALLBACK = 8  #: Newton did not converge; the bracketed solve was used

# --- parameter vector indices (gas_params) ---------------------------------------------------
GP_AREA = 0  #: piston area [m²]
GP_P_ATM = 1  #: atmospheric pressure [Pa]
GP_VACC1 = 2  #: accumulator 1 volume = largest gas volume [m³]
GP_VACC2 = 3  #: accumulator 2 volume [m³]
GP_VMIN1 = 4  #: smallest gas volume kept, accumulator 1 [m³]
GP_VMIN2 = 5  #: smallest gas volume kept, accumulator 2 [m³]
GP_C_OIL = 6  #: oil compliance V_oil/β in the gas spring [m³/Pa] (0 when switched off)
GP_C_LOCK = 7  #: oil compliance of the locked state [m³/Pa]
GP_T_AMB = 8  #: ambient (wall) temperature T_s [K]
GP_INV_TAU = 9  #: 1/τ [1/s] (0: adiabatic)
GP_ENERGY = 10  #: 1 energy equation on, 0 isothermal
GP_DELAY = 11  #: 1 SV10 switching delay on, 0 instantaneous
GP_DELAY_C2 = 12  #: eq. 4.18 quadratic coefficient [s/MPa²]
GP_DELAY_C1 = 13  #: eq. 4.18 linear coefficient [s/MPa]
GP_DELAY_C0 = 14  #: eq. 4.18 constant [s]
GP_P_OIL_MIN = 15  #: lowest absolute oil pressure [Pa]
GP_SIZE = 16

#: the gas volume is held above this fraction of its charge volume (floating piston near the top;
#: the pressure there is already ~30x the charge, far beyond the 50 MPa sensors)
_GAS_VOLUME_FLOOR = 0.02
#: assumed: absolute pressure at which the oil column cavitates (vapour and dissolved air), ~1 kPa
_OIL_MIN_ABS_PA = 1.0e3
#: a leaked-out gas mass is held here so v = V/m stays finite [kg]
_MASS_FLOOR_KG = 1.0e-9
#: Newton tolerance, relative to the pressure
_RTOL = 1.0e-10
#: Newton stops when its last correction is below this (relative): the error left is of the
#: order of its square (quadratic convergence), ~1e-12
_NEWTON_STEP_RTOL = 1.0e-6
#: the midpoint temperature of the energy equation is iterated with Newton (a fixed point);
#: converged when the end temperature moves less than this (relative) in one evaluation, which
#: leaves ~1e-7 of the step's temperature change: a closed cycle still returns to 1e-3 K
_T_FIXED_POINT_RTOL = 1.0e-7
_NEWTON_MAX_ITER = 30
_BISECT_MAX_ITER = 200
#: largest displacement increment [m] of the adiabatic spring curve's march
_CURVE_STEP_M = 0.5e-3

_MODE_CLOSED = 0
_MODE_ACTIVE = 1
_MODE_PINNED = 2


def gas_params(params: StrutParams) -> NDArray[np.float64]:
    """Pack what ``gas_step`` needs from ``params`` into a float64 vector (indices ``GP_*``)."""
    gp = np.zeros(GP_SIZE, dtype=np.float64)
    c_oil = params.oil_volume_m3 / params.oil_bulk_modulus_Pa
    gp[GP_AREA] = params.piston_area_m2
    gp[GP_P_ATM] = params.atmospheric_pressure_Pa
    gp[GP_VACC1] = params.acc1_volume_m3
    gp[GP_VACC2] = params.acc2_volume_m3
    gp[GP_VMIN1] = _GAS_VOLUME_FLOOR * params.acc1_gas_volume_m3
    gp[GP_VMIN2] = _GAS_VOLUME_FLOOR * params.acc2_gas_volume_m3
    gp[GP_C_OIL] = c_oil if params.oil_compressibility_enabled else 0.0
    gp[GP_C_LOCK] = c_oil
    gp[GP_T_AMB] = params.ambient_temperature_K
    gp[GP_INV_TAU] = 1.0 / params.thermal_time_constant_s
    gp[GP_ENERGY] = 1.0 if params.energy_equation_enabled else 0.0
    gp[GP_DELAY] = 1.0 if params.sv10_delay_enabled else 0.0
    gp[GP_DELAY_C2] = params.sv10_delay_c2_s_MPa2
    gp[GP_DELAY_C1] = params.sv10_delay_c1_s_MPa
    gp[GP_DELAY_C0] = params.sv10_delay_c0_s
    gp[GP_P_OIL_MIN] = _OIL_MIN_ABS_PA
    return gp


def charge_masses(params: StrutParams) -> tuple[float, float]:
    """Gas masses [kg] of accumulators 1 and 2 from BWR at the charge state (gauge + atm)."""
    p_atm = params.atmospheric_pressure_Pa
    t_c = params.charge_temperature_K
    # the scalar core of nitrogen.mass_for_charge: no array machinery on this path
    m1 = params.acc1_gas_volume_m3 / n2.specific_volume_s(
        params.acc1_charge_pressure_Pa + p_atm, t_c
    )
    m2 = params.acc2_gas_volume_m3 / n2.specific_volume_s(
        params.acc2_charge_pressure_Pa + p_atm, t_c
    )
    return float(m1), float(m2)


def gas_initial_state(
    params: StrutParams, valve1: bool = True, valve2: bool = False
) -> NDArray[np.float64]:
    """State at displacement 0 (the charge position): design gas volumes, gas at ambient.

    ``valve1``/``valve2``: True = open (accumulator connected), settled (no ramp running).
    With the ambient temperature equal to the charge temperature the gas pressures are the
    charge pressures. The oil is at the pressure of the first connected accumulator (1, then 2);
    locked, at accumulator 1's. With both valves open and different charge pressures this is
    not an equilibrium: the first step equalises them through the valves (eq. 4.17).
    """
    m1, m2 = charge_masses(params)
    t = params.ambient_temperature_K
    p_atm = params.atmospheric_pressure_Pa
    s = np.zeros(GAS_SIZE, dtype=np.float64)
    s[GAS_VOL1] = params.acc1_gas_volume_m3
    s[GAS_VOL2] = params.acc2_gas_volume_m3
    s[GAS_MASS1], s[GAS_MASS2] = m1, m2
    s[GAS_T1] = s[GAS_T2] = t
    s[GAS_P1] = n2.pressure_s(s[GAS_VOL1] / m1, t) - p_atm
    s[GAS_P2] = n2.pressure_s(s[GAS_VOL2] / m2, t) - p_atm
    s[GAS_OPEN1] = s[GAS_CMD1] = 1.0 if valve1 else 0.0
    s[GAS_OPEN2] = s[GAS_CMD2] = 1.0 if valve2 else 0.0
    s[GAS_P_OIL] = s[GAS_P2] if (valve2 and not valve1) else s[GAS_P1]
    return s


# ----------------------------------------------------------------------------------------------
# compiled kernel
# ----------------------------------------------------------------------------------------------
def _end_state_impl(
    v0: float, t0: float, v: float, t_guess: float, h: float, t_s: float, energy: float
) -> tuple[float, float, float, float]:
    """End of a step that takes v0 → v: (T [K], P [Pa abs], dP/dv and dT/dv along the step).

    Trapezoidal energy equation: T' − T = h (T_s − T̄) − T̄ g Δv, g = (∂P/∂T)_v / cv at the
    midpoint (T̄ from ``t_guess``, the caller's current estimate of T'), h = dt/τ.
    Multiplied through by cv this is T' = a/b with a = T (cv (1 − h/2) − (∂P/∂T)_v Δv/2) +
    h T_s cv and b = cv (1 + h/2) + (∂P/∂T)_v Δv/2 (the same value; any positive common
    factor of cv and (∂P/∂T)_v cancels): one division, r = 1/(a b), gives T' = a² r, 1/T' =
    b² r and dT/dv. The step's critical path is a chain of divisions and exponentials; this
    keeps three divisions of the five out of it.
    """
    iv = 1.0 / v
    if energy == 0.0:
        p, p_v, _ = n2.pressure_derivs_inv_s(iv, t0, 1.0 / t0, n2.exp_neg_s(n2.GAMMA * (iv * iv)))
        return t0, p, p_v, 0.0
    vm = 0.5 * (v0 + v)
    tm = 0.5 * (t0 + t_guess)
    pt_m, cv_m, gam_m, e_m = n2.heating_parts_inv_s(1.0 / vm, tm, 1.0 / tm)
    dv = v - v0
    hp = 0.5 * pt_m * dv
    a = t0 * (cv_m * (1.0 - 0.5 * h) - hp) + h * t_s * cv_m
    bb = cv_m * (1.0 + 0.5 * h) + hp
    r = 1.0 / (a * bb)
    ar = a * r
    t1 = a * ar
    # exp(−γ/v²) from the midpoint's: e_m · exp(d), d = γ/vm² − γ/v² (|d| ~ 1e-6 per step), by
    # its Taylor series when |d| < 1e-3 (remainder d⁶/720 < 2e-21, below rounding)
    d = gam_m - n2.GAMMA * (iv * iv)
    if abs(d) < 1.0e-3:
        e = e_m * (1.0 + d * (1.0 + d * (0.5 + d * (1.0 / 6.0 + d * (1.0 / 24.0 + d / 120.0)))))
    else:
        e = n2.exp_neg_s(n2.GAMMA * (iv * iv))
    # P = T K_T(v) + K_0(v) + K_C(v)/T² exactly: the volume's terms do not wait for T'
    k_t, k_0, k_c, k_tv, k_0v, k_cv = n2.pressure_parts_inv_s(iv, e)
    p, p_v, p_t = n2.pressure_from_parts_s(k_t, k_0, k_c, k_tv, k_0v, k_cv, t1, bb * bb * r)
    # dT/dv = −g T̄ / (1 + h/2 + g Δv/2) = −T̄ (∂P/∂T)_v / b, and 1/b = a r
    dt_dv = (-0.5 * pt_m * ar) * (t0 + t1)
    return t1, p, p_v + p_t * dt_dv, dt_dv


#: the step's own evaluations inline it (the hot path); the bracketed fallback calls it
_end_state = numba.njit(cache=True, inline="always")(_end_state_impl)
_end_state_call = numba.njit(cache=True)(_end_state_impl)


@numba.njit(cache=True, inline="always")
def _closed_temperature(t0: float, h: float, t_s: float, energy: float) -> float:
    """Trapezoidal relaxation at constant volume."""
    if energy == 0.0:
        return t0
    return (t0 * (1.0 - 0.5 * h) + h * t_s) / (1.0 + 0.5 * h)


@numba.njit(cache=True)
def _inner_volume(
    target: float,
    v0: float,
    t0: float,
    vmin: float,
    vmax: float,
    h: float,
    t_s: float,
    energy: float,
) -> tuple[float, float, float]:
    """Bracketed solve of F(v) = target on [vmin, vmax] (F decreasing): (v, T', F(v)).

    Returns the bound when the target lies outside F's range (the piston is on a stop).
    """
    t_lo, f_lo, _, _ = _end_state_call(v0, t0, vmin, t0, h, t_s, energy)
    t_lo, f_lo, _, _ = _end_state_call(v0, t0, vmin, t_lo, h, t_s, energy)
    if f_lo <= target:
        return vmin, t_lo, f_lo
    t_hi, f_hi, _, _ = _end_state_call(v0, t0, vmax, t0, h, t_s, energy)
    t_hi, f_hi, _, _ = _end_state_call(v0, t0, vmax, t_hi, h, t_s, energy)
    if f_hi >= target:
        return vmax, t_hi, f_hi
    lo, hi = vmin, vmax
    v = min(max(v0, lo), hi)
    t1 = t0
    f = 0.0
    for _ in range(_BISECT_MAX_ITER):
        t1, f, d, _ = _end_state_call(v0, t0, v, t1, h, t_s, energy)
        r = f - target
        if abs(r) <= _RTOL * target:
            break
        if r > 0.0:
            lo = v
        else:
            hi = v
        vn = v - r / d if d < 0.0 else 0.5 * (lo + hi)
        if not (lo < vn < hi):
            vn = 0.5 * (lo + hi)
        if hi - lo <= 1e-15 * hi:
            break
        v = vn
    return v, t1, f


@numba.njit(cache=True)
def _bracketed_step(
    v10, t10, m1, mode1, phi1, p10, v1min, v1max,
    v20, t20, m2, mode2, phi2, p20, v2min, v2max,
    p_oil0, c, dv_piston, h, t_s, energy, p_min,
):  # fmt: skip
    """Robust fallback: bisection on the oil pressure P; the mass balance is monotone in P."""

    def balance(p):  # type: ignore[no-untyped-def]
        r = c * (p - p_oil0) - dv_piston
        v1, t1, v2, t2 = v10, t10, v20, t20
        if mode1 == _MODE_ACTIVE:
            v1, t1, _ = _inner_volume(
                p10 + phi1 * (p - p10), v10, t10, v1min, v1max, h, t_s, energy
            )
            r += m1 * (v10 - v1)
        if mode2 == _MODE_ACTIVE:
            v2, t2, _ = _inner_volume(
                p20 + phi2 * (p - p20), v20, t20, v2min, v2max, h, t_s, energy
            )
            r += m2 * (v20 - v2)
        return r, v1, t1, v2, t2

    lo = p_min
    r_lo, v1, t1, v2, t2 = balance(lo)
    if r_lo >= 0.0:
        return lo, v1, t1, v2, t2
    hi = max(p_oil0, p_min) * 2.0
    r_hi, v1, t1, v2, t2 = balance(hi)
    for _ in range(200):
        if r_hi >= 0.0:
            break
        lo, r_lo = hi, r_hi
        hi *= 2.0
        r_hi, v1, t1, v2, t2 = balance(hi)
    p = hi
    for _ in range(_BISECT_MAX_ITER):
        p = 0.5 * (lo + hi)
        r, v1, t1, v2, t2 = balance(p)
        if r > 0.0:
            hi = p
        else:
            lo = p
        if hi - lo <= _RTOL * hi:
            break
    return p, v1, t1, v2, t2


@numba.njit(cache=True, inline="always")
def _solve_step(
    v10, t10, m1, phi1, v1min, v1max, v1guess, t1guess,
    v20, t20, m2, phi2, v2min, v2max, v2guess, t2guess,
    p_oil0, p_guess, c_oil, c_lock, dv_piston, h, t_s, energy, p_min,
):  # fmt: skip
    """One implicit step of the gas spring.

    Returns (P_oil, v1, T1, P1, v2, T2, P2, iterations, flags): pressures absolute [Pa],
    specific volumes [m³/kg]. ``v*guess``, ``t*guess`` and ``p_guess`` warm-start Newton (the
    previous step's increments carried forward); with a good guess one evaluation suffices.
    """
    flags = 0
    # an accumulator's start pressure enters only through a partly open valve (eq. 4.19): with
    # φ = 1 the target p10 + φ (P − p10) is P itself, so p10 = 0 there (and no BWR evaluation)
    p10 = n2.pressure_s(v10, t10) if 0.0 < phi1 < 1.0 else 0.0
    p20 = n2.pressure_s(v20, t20) if 0.0 < phi2 < 1.0 else 0.0
    mode1 = _MODE_ACTIVE if phi1 > 0.0 else _MODE_CLOSED
    mode2 = _MODE_ACTIVE if phi2 > 0.0 else _MODE_CLOSED
    # closed accumulators: constant volume, relaxing temperature
    v1, v2 = v10, v20
    if mode1 == _MODE_CLOSED:
        t1 = _closed_temperature(t10, h, t_s, energy)
        f1 = n2.pressure_s(v1, t1)
    else:
        v1 = min(max(v1guess, v1min), v1max)
        t1 = t1guess
        f1 = p10
    if mode2 == _MODE_CLOSED:
        t2 = _closed_temperature(t20, h, t_s, energy)
        f2 = n2.pressure_s(v2, t2)
    else:
        v2 = min(max(v2guess, v2min), v2max)
        t2 = t2guess
        f2 = p20
    p = p_guess
    iters = 0
    for _pass in range(3):
        n_active = (mode1 == _MODE_ACTIVE) + (mode2 == _MODE_ACTIVE)
        if n_active == 0:
            # locked (or every connected piston on a stop): only the oil
            pinned = 0.0
            if mode1 == _MODE_PINNED:
                pinned += m1 * (v10 - v1)
            if mode2 == _MODE_PINNED:
                pinned += m2 * (v20 - v2)
            p = p_oil0 + (dv_piston - pinned) / c_lock
            break
        c = c_oil
        converged = False
        for _ in range(_NEWTON_MAX_ITER):
            iters += 1
            r0 = c * (p - p_oil0) - dv_piston
            r1 = r2 = 0.0
            # the slopes of the inactive accumulators are 1 and their terms 0 below
            d1 = d2 = 1.0
            w1 = w2 = 0.0
            s1 = s2 = 0.0
            g1 = g2 = 0.0
            dt1 = dt2 = 0.0
            if mode1 == _MODE_ACTIVE:
                t_used = t1
                t1, f1, d1, g1 = _end_state(v10, t10, v1, t1, h, t_s, energy)
                dt1 = t1 - t_used
                r1 = f1 - (p10 + phi1 * (p - p10))
                w1 = m1 * r1
                s1 = m1 * phi1
            if mode1 != _MODE_CLOSED:
                r0 += m1 * (v10 - v1)
            if mode2 == _MODE_ACTIVE:
                t_used = t2
                t2, f2, d2, g2 = _end_state(v20, t20, v2, t2, h, t_s, energy)
                dt2 = t2 - t_used
                r2 = f2 - (p20 + phi2 * (p - p20))
                w2 = m2 * r2
                s2 = m2 * phi2
            if mode2 != _MODE_CLOSED:
                r0 += m2 * (v20 - v2)
            # dp = (num − r0)/den with num = −Σ m r/d and den = c − Σ m φ/d (the Schur
            # complement), both multiplied through by d1 d2; one division, q, gives dp, 1/d1
            # and 1/d2 (three divisions in a row on the step's critical path otherwise)
            d12 = d1 * d2
            den = c * d12 - s1 * d2 - s2 * d1
            q = 1.0 / (den * d12)
            dp = (-w1 * d2 - w2 * d1 - r0 * d12) * d12 * q
            inv_d1 = den * d2 * q
            inv_d2 = den * d1 * q
            p += dp
            dv1 = dv2 = 0.0
            if mode1 == _MODE_ACTIVE:
                v_new = min(max(v1 + (-r1 + phi1 * dp) * inv_d1, v1min), v1max)
                dv1 = v_new - v1
                v1 = v_new
                # first-order carry of T and P to the updated volume (the next evaluation, or
                # none when converged: the remaining correction is quadratically small)
                t1 += g1 * dv1
                f1 += d1 * dv1
            if mode2 == _MODE_ACTIVE:
                v_new = min(max(v2 + (-r2 + phi2 * dp) * inv_d2, v2min), v2max)
                dv2 = v_new - v2
                v2 = v_new
                t2 += g2 * dv2
                f2 += d2 * dv2
            if not math.isfinite(p):
                break
            if (
                abs(dp) <= _NEWTON_STEP_RTOL * abs(p)
                and abs(dv1) <= _NEWTON_STEP_RTOL * v1
                and abs(dv2) <= _NEWTON_STEP_RTOL * v2
                and abs(dt1) <= _T_FIXED_POINT_RTOL * t1
                and abs(dt2) <= _T_FIXED_POINT_RTOL * t2
            ):
                converged = True
                break
        if not converged:
            flags |= FLAG_SOLVER_FALLBACK
            p, v1b, t1b, v2b, t2b = _bracketed_step(
                v10, t10, m1, mode1, phi1, p10, v1min, v1max,
                v20, t20, m2, mode2, phi2, p20, v2min, v2max,
                p_oil0, c, dv_piston, h, t_s, energy, p_min,
            )  # fmt: skip
            if mode1 == _MODE_ACTIVE:
                v1, t1 = v1b, t1b
                f1 = n2.pressure_s(v1, t1)
            if mode2 == _MODE_ACTIVE:
                v2, t2 = v2b, t2b
                f2 = n2.pressure_s(v2, t2)
        # active set: a piston that the oil would push past a stop is pinned there
        changed = False
        if mode1 == _MODE_ACTIVE and (v1 >= v1max or v1 <= v1min):
            target = p10 + phi1 * (p - p10)
            if (v1 >= v1max and f1 > target) or (v1 <= v1min and f1 < target):
                mode1 = _MODE_PINNED
                changed = True
        if mode2 == _MODE_ACTIVE and (v2 >= v2max or v2 <= v2min):
            target = p20 + phi2 * (p - p20)
            if (v2 >= v2max and f2 > target) or (v2 <= v2min and f2 < target):
                mode2 = _MODE_PINNED
                changed = True
        if not changed:
            break
        p = p_guess
    if mode1 == _MODE_PINNED or mode2 == _MODE_PINNED:
        if (mode1 == _MODE_PINNED and v1 >= v1max) or (mode2 == _MODE_PINNED and v2 >= v2max):
            flags |= FLAG_STOP_BOTTOM
        if (mode1 == _MODE_PINNED and v1 <= v1min) or (mode2 == _MODE_PINNED and v2 <= v2min):
            flags |= FLAG_STOP_TOP
    if p < p_min:
        p = p_min
        flags |= FLAG_CAVITATION
    return p, v1, t1, f1, v2, t2, f2, iters, flags


@numba.njit(cache=True, inline="always")
def _update_valve(
    opening: float,
    last_cmd: float,
    rate: float,
    cmd: float,
    dp_valve: float,
    dt: float,
    delay_on: float,
    c2: float,
    c1: float,
    c0: float,
) -> tuple[float, float, float]:
    """One valve's (opening fraction, last command, ramp rate) after applying command ``cmd``
    (1/0) and advancing by dt.

    Scalars in and out: an array passed to an inlined function costs a reference count
    increment and decrement (two atomic operations) per call on the step's path.
    """
    if cmd != last_cmd:
        last_cmd = cmd
        if delay_on != 0.0:
            delay = valves.switching_delay_s(dp_valve, c2, c1, c0)
            rate = (cmd - opening) / delay if delay > 0.0 else 0.0
            if delay <= 0.0:
                opening = cmd
        else:
            opening = cmd
            rate = 0.0
    if rate != 0.0:
        f = opening + rate * dt
        if (rate > 0.0 and f >= cmd) or (rate < 0.0 and f <= cmd):
            f = cmd
            rate = 0.0
        opening = f
    return opening, last_cmd, rate


#: fused multiply-add (one rounding instead of two, never less accurate) is the one fast-math
#: liberty taken: ~10 % of the step; no NaN/inf assumptions (the step checks for them)
@numba.njit(cache=True, fastmath={"contract"})
def gas_step(state, gp, dV_piston, dt, valve1_cmd, valve2_cmd):  # type: ignore[no-untyped-def]
    """Advance the gas spring by ``dt`` [s]; return the oil pressure at the valve block [Pa gauge].

    ``dV_piston`` [m³]: oil volume the piston displaced this step (A·dx, > 0 in compression).
    ``valve1_cmd``/``valve2_cmd``: commanded open (True/1) or closed. Updates ``state`` in place
    (see the ``GAS_*`` indices); allocation-free.
    """
    p_atm = gp[GP_P_ATM]
    # a repeated time stamp is a quasi-static move: no ramp progress, no heat, no flow rate
    dt_ramp = dt if dt > 0.0 else 0.0
    cmd1 = 1.0 if valve1_cmd else 0.0
    cmd2 = 1.0 if valve2_cmd else 0.0
    delay_on = gp[GP_DELAY]
    c2 = gp[GP_DELAY_C2]
    c1 = gp[GP_DELAY_C1]
    c0 = gp[GP_DELAY_C0]
    open1, last1, rate1 = _update_valve(
        state[GAS_OPEN1], state[GAS_CMD1], state[GAS_RATE1], cmd1,
        state[GAS_P_OIL] - state[GAS_P1], dt_ramp, delay_on, c2, c1, c0,
    )  # fmt: skip
    open2, last2, rate2 = _update_valve(
        state[GAS_OPEN2], state[GAS_CMD2], state[GAS_RATE2], cmd2,
        state[GAS_P_OIL] - state[GAS_P2], dt_ramp, delay_on, c2, c1, c0,
    )  # fmt: skip
    state[GAS_OPEN1] = open1
    state[GAS_CMD1] = last1
    state[GAS_RATE1] = rate1
    state[GAS_OPEN2] = open2
    state[GAS_CMD2] = last2
    state[GAS_RATE2] = rate2
    # a zero step still connects an open valve fully (quasi-static equality); a settled valve
    # (fully open or shut, nearly every step) without the call
    dt_blend = dt_ramp if dt_ramp > 0.0 else 1e-3
    phi1 = 1.0 if open1 >= 1.0 else 0.0 if open1 <= 0.0 else valves.blend_factor_s(open1, dt_blend)
    phi2 = 1.0 if open2 >= 1.0 else 0.0 if open2 <= 0.0 else valves.blend_factor_s(open2, dt_blend)
    m1 = max(state[GAS_MASS1], _MASS_FLOOR_KG)
    m2 = max(state[GAS_MASS2], _MASS_FLOOR_KG)
    # one division per mass (and per step length) instead of one per quantity: a division
    # costs ~15 cycles on the step's critical path, a multiplication 3-4
    inv_m1 = 1.0 / m1
    inv_m2 = 1.0 / m2
    vol1 = state[GAS_VOL1]
    vol2 = state[GAS_VOL2]
    h = dt_ramp * gp[GP_INV_TAU]
    v10 = vol1 * inv_m1
    v20 = vol2 * inv_m2
    # warm start: the previous step's changes carried forward
    t10 = state[GAS_T1]
    t20 = state[GAS_T2]
    p_oil0 = state[GAS_P_OIL] + p_atm
    p, v1, t1, f1, v2, t2, f2, iters, flags = _solve_step(
        v10, t10, m1, phi1, gp[GP_VMIN1] * inv_m1, gp[GP_VACC1] * inv_m1,
        v10 - state[GAS_Q1] * dt_ramp * inv_m1, t10 + state[GAS_DT1],
        v20, t20, m2, phi2, gp[GP_VMIN2] * inv_m2, gp[GP_VACC2] * inv_m2,
        v20 - state[GAS_Q2] * dt_ramp * inv_m2, t20 + state[GAS_DT2],
        p_oil0, p_oil0 + state[GAS_DP_OIL], gp[GP_C_OIL], gp[GP_C_LOCK], dV_piston, h,
        gp[GP_T_AMB], gp[GP_ENERGY], gp[GP_P_OIL_MIN],
    )  # fmt: skip
    state[GAS_DP_OIL] = p - p_oil0
    state[GAS_DT1] = t1 - t10
    state[GAS_DT2] = t2 - t20
    new1 = v1 * m1
    new2 = v2 * m2
    inv_dt = 1.0 / dt if dt > 0.0 else 0.0
    state[GAS_Q1] = (vol1 - new1) * inv_dt
    state[GAS_Q2] = (vol2 - new2) * inv_dt
    state[GAS_VOL1] = new1
    state[GAS_VOL2] = new2
    state[GAS_T1] = t1
    state[GAS_T2] = t2
    state[GAS_P1] = f1 - p_atm
    state[GAS_P2] = f2 - p_atm
    state[GAS_P_OIL] = p - p_atm
    state[GAS_FLAGS] = flags
    state[GAS_ITER] = iters
    return p - p_atm


@numba.njit(cache=True)
def _run(state, gp, dv, dt, valve1, valve2, out):  # type: ignore[no-untyped-def]
    """Drive ``gas_step`` over arrays (tests, curves); out[i] = the returned pressure."""
    for i in range(dv.shape[0]):
        out[i] = gas_step(state, gp, dv[i], dt, valve1[i], valve2[i])


@numba.njit(cache=True)
def _run_record(state, gp, dv, dt, valve1, valve2, index, out, rec):  # type: ignore[no-untyped-def]
    """``_run`` that also keeps ``state[index]`` after every step in ``rec``."""
    for i in range(dv.shape[0]):
        out[i] = gas_step(state, gp, dv[i], dt, valve1[i], valve2[i])
        for j in range(index.shape[0]):
            rec[i, j] = state[index[j]]


def run_gas(
    state: NDArray[np.float64],
    gp: NDArray[np.float64],
    dV_piston: NDArray[np.float64],
    dt: float,
    valve1: NDArray[np.bool_],
    valve2: NDArray[np.bool_],
    record: tuple[int, ...] = (),
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Step ``gas_step`` over arrays; returns (oil pressure [Pa gauge], recorded state columns).

    ``record``: state indices to keep per sample (an (n, len(record)) array). ``state`` is
    advanced in place.
    """
    n = len(dV_piston)
    out = np.empty(n)
    rec = np.empty((n, len(record)))
    dv = np.asarray(dV_piston, dtype=np.float64)
    v1 = np.asarray(valve1, dtype=np.bool_)
    v2 = np.asarray(valve2, dtype=np.bool_)
    if not record:
        _run(state, gp, dv, dt, v1, v2, out)
    else:
        index = np.asarray(record, dtype=np.int64)
        _run_record(state, gp, dv, dt, v1, v2, index, out, rec)
    return out, rec


def _drop_stale_caches() -> None:
    """Flush this module's on-disk numba caches when a compiled callee's source changed.

    numba checks only the cached function's own file, so an edit of nitrogen.py or valves.py
    would otherwise leave ``gas_step`` running the old inlined code. Best effort: a read-only or
    missing cache directory just means numba's own behaviour.
    """
    digest = hashlib.sha256()
    for module in (n2, valves):
        digest.update(Path(str(module.__file__)).read_bytes())
    text = digest.hexdigest()
    cache: Any = getattr(gas_step, "_cache", None)
    if cache is None or not hasattr(cache, "_cache_path"):
        return
    stamp = Path(cache._cache_path) / "gas.callees.sha256"
    try:
        if stamp.is_file() and stamp.read_text(encoding="ascii") == text:
            return
        for value in list(globals().values()):
            sub: Any = getattr(value, "_cache", None)
            if sub is not None and hasattr(sub, "flush") and hasattr(value, "py_func"):
                sub.flush()
        stamp.parent.mkdir(parents=True, exist_ok=True)
        stamp.write_text(text, encoding="ascii")
    except OSError:
        return


_drop_stale_caches()


# ----------------------------------------------------------------------------------------------
# quasi-static spring curves
# ----------------------------------------------------------------------------------------------
Accumulators = Literal["1", "2", "both", "none"]
Process = Literal["isothermal", "adiabatic"]


def spring_curve(
    params: StrutParams,
    accumulators: Accumulators,
    process: Process,
    displacement_m: NDArray[np.float64],
) -> dict[str, NDArray[np.float64]]:
    """Quasi-static gas-spring characteristic over strut displacement [m] (> 0 compression).

    ``accumulators``: which are connected ("none" = locked, oil only). ``process``:
    "isothermal" (gas at the ambient temperature) or "adiabatic" (isentropic real-gas
    compression: the energy equation with τ → ∞, marched from the charge position in steps of
    at most 0.5 mm). Oil compressibility (if enabled) and the end stops are included.

    Returns ``pressure_Pa`` (gauge oil pressure), ``temperature_K`` (gas temperature; the
    connected accumulators share it; ambient for "none") and ``force_N`` = pressure × piston
    area, each shaped like ``displacement_m``.
    """
    if accumulators not in ("1", "2", "both", "none"):
        raise ParameterError(
            "unknown accumulator selection",
            field="accumulators",
            value=accumulators,
            allowed="1 | 2 | both | none",
        )
    if process not in ("isothermal", "adiabatic"):
        raise ParameterError(
            "unknown process", field="process", value=process, allowed="isothermal | adiabatic"
        )
    x = np.asarray(displacement_m, dtype=np.float64)
    if not np.all(np.isfinite(x)):
        raise ParameterError(
            "displacements must be finite", field="displacement_m", allowed="finite values [m]"
        )
    flat = x.ravel()
    valve1 = accumulators in ("1", "both")
    valve2 = accumulators in ("2", "both")
    gp = gas_params(params)
    gp[GP_DELAY] = 0.0
    area = gp[GP_AREA]
    pressure = np.empty(flat.shape)
    temperature = np.empty(flat.shape)
    if process == "isothermal":
        gp[GP_ENERGY] = 0.0
        for i, xi in enumerate(flat):
            s = gas_initial_state(params, valve1, valve2)
            pressure[i] = gas_step(s, gp, area * xi, 1.0, valve1, valve2)
            temperature[i] = params.ambient_temperature_K
    else:
        gp[GP_ENERGY] = 1.0
        gp[GP_INV_TAU] = 0.0
        order = np.argsort(flat)
        for branch in (order[flat[order] >= 0.0], order[flat[order] < 0.0][::-1]):
            s = gas_initial_state(params, valve1, valve2)
            x_now = 0.0
            for i in branch:
                target = flat[i]
                n_sub = max(1, math.ceil(abs(target - x_now) / _CURVE_STEP_M))
                dv = np.full(n_sub, area * (target - x_now) / n_sub)
                ones = np.full(n_sub, valve1)
                twos = np.full(n_sub, valve2)
                out = np.empty(n_sub)
                _run(s, gp, dv, 1.0, ones, twos, out)
                x_now = target
                pressure[i] = s[GAS_P_OIL]
                temperature[i] = _gas_temperature(s, valve1, valve2, params)
    return {
        "pressure_Pa": pressure.reshape(x.shape),
        "temperature_K": temperature.reshape(x.shape),
        "force_N": (pressure * area).reshape(x.shape),
    }


def _gas_temperature(
    s: NDArray[np.float64], valve1: bool, valve2: bool, params: StrutParams
) -> float:
    """Mass-weighted temperature of the connected gas (ambient when none is)."""
    if valve1 and valve2:
        m1, m2 = s[GAS_MASS1], s[GAS_MASS2]
        return float((m1 * s[GAS_T1] + m2 * s[GAS_T2]) / (m1 + m2))
    if valve1:
        return float(s[GAS_T1])
    if valve2:
        return float(s[GAS_T2])
    return params.ambient_temperature_K

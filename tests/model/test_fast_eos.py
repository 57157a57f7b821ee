"""The gas stepper's fast BWR path against the exact equations, over the operating envelope.

The stepper evaluates BWR (eq. 4.14) regrouped by its temperature terms
(``nitrogen.pressure_parts_inv_s``, ``pressure_from_parts_s``), its heating coefficient without a
division (``heating_parts_inv_s``) and exp(−x) inline (``exp_neg_s``). The truth here: exp in
40-digit decimal arithmetic, eq. 4.14 written out below with ``math.exp`` and differentiated by
the complex step (exact to rounding), and the reference scalar functions of ``nitrogen``
(``pressure_s``, ``dp_dT_s``, ``cv_s``, with ``math.exp``). Along model runs the stepper's
outputs must satisfy the exact equations: P = P_BWR(v, T) and the trapezoidal energy equation
(eq. 4.13) with the exact (∂P/∂T)_v / cv. Envelope: 0.5–30 MPa, 200–450 K.
"""

from __future__ import annotations

import cmath
import math
from decimal import Decimal, localcontext

import numpy as np
import pytest

from rigctl.model import gas
from rigctl.model import nitrogen as n2
from rigctl.model.params import DEFAULT_PARAMS as P
from rigctl.model.strut import StrutModel

#: far below any analysis (the acceptance bound is 1e-6 relative in pressure and temperature)
EOS_RTOL = 1e-13
ULP = 2.0**-52


def _bwr(v: complex, t: complex) -> complex:
    """Eq. 4.14 as printed (per kg, the module's constants), complex-safe for the complex step."""
    r = n2.R_SPECIFIC
    return (
        r * t / v
        + (n2.B0 * r * t - n2.A0 - n2.C0 / t**2) / v**2
        + (n2.b * r * t - n2.a) / v**3
        + n2.a * n2.ALPHA / v**6
        + n2.C / (v**3 * t**2) * (1.0 + n2.GAMMA / v**2) * cmath.exp(-n2.GAMMA / v**2)
    )


def _envelope_grid(n_p: int = 41, n_t: int = 41) -> list[tuple[float, float, float]]:
    """(p [Pa abs], T [K], v [m³/kg]) on a log-pressure × temperature grid over the envelope."""
    pressures = np.geomspace(0.5e6, 30e6, n_p)
    temperatures = np.linspace(200.0, 450.0, n_t)
    pp, tt = np.meshgrid(pressures, temperatures)
    vv = n2.specific_volume(pp, tt)
    return list(zip(pp.ravel().tolist(), tt.ravel().tolist(), vv.ravel().tolist(), strict=True))


def test_inline_exponential_is_exact_to_rounding():
    """exp_neg_s against exp in 40-digit decimals: within 2 ulp, at the table's nodes, half-way
    between them, and at random points, over [0, 64) and past it (the library's exp)."""
    rng = np.random.default_rng(11)
    nodes = np.arange(0, 64 * 16) / 16.0
    xs = np.concatenate(
        [
            nodes,
            nodes + 1.0 / 32.0,
            nodes + 1.0 / 32.0 - 1e-15,
            rng.uniform(0.0, 64.0, 3000),
            rng.uniform(0.0, 1.5, 1000),  # γ/v² in the envelope
            np.array([7.4, 16.8, 63.999999, 64.0, 70.0, 700.0]),  # θ/T at 450 and 200 K; past
        ]
    )
    worst = 0.0
    with localcontext() as ctx:
        ctx.prec = 40
        for x in xs.tolist():
            truth = (-Decimal(x)).exp()
            got = n2.exp_neg_s(x)
            worst = max(worst, float(abs((Decimal(got) - truth) / truth)))
    assert worst <= 2.0 * ULP
    assert n2.exp_neg_s(0.0) == 1.0
    assert math.isnan(n2.exp_neg_s(math.nan))
    assert n2.exp_neg_s(math.inf) == 0.0


def test_regrouped_pressure_and_derivatives_are_eq_4_14():
    """P, (∂P/∂v)_T, (∂P/∂T)_v of the stepper's path against eq. 4.14 written out and its
    complex-step derivatives, on a dense grid of the envelope."""
    h = 1e-30
    worst = [0.0, 0.0, 0.0]
    for _p, t, v in _envelope_grid():
        iv = 1.0 / v
        p, p_v, p_t = n2.pressure_derivs_inv_s(iv, t, 1.0 / t, n2.exp_neg_s(n2.GAMMA * iv * iv))
        truth = _bwr(v, t).real
        truth_v = _bwr(complex(v, v * h), t).imag / (v * h)
        truth_t = _bwr(v, complex(t, t * h)).imag / (t * h)
        for k, (got, ref) in enumerate(((p, truth), (p_v, truth_v), (p_t, truth_t))):
            worst[k] = max(worst[k], abs(got / ref - 1.0))
    assert worst[0] <= EOS_RTOL
    assert worst[1] <= EOS_RTOL
    assert worst[2] <= EOS_RTOL


def test_heating_coefficient_of_the_stepper_is_the_exact_ratio():
    """heating_parts_inv_s (division-free, inline exp) against (∂P/∂T)_v / cv of the reference
    functions with math.exp, and its exponential against exp(−γ/v²), on the same grid."""
    worst_g = worst_e = 0.0
    for _p, t, v in _envelope_grid():
        pt_s, cv_s, g, e = n2.heating_parts_inv_s(1.0 / v, t, 1.0 / t)
        ratio = n2.dp_dT_s(v, t) / n2.cv_s(v, t)
        worst_g = max(worst_g, abs((pt_s / cv_s) / ratio - 1.0))
        worst_e = max(worst_e, abs(e / math.exp(-n2.GAMMA / v**2) - 1.0))
        assert g == pytest.approx(n2.GAMMA / v**2, rel=1e-15)
    assert worst_g <= EOS_RTOL
    assert worst_e <= 4.0 * ULP


def _check_run_against_exact_bwr(
    state: np.ndarray, gp: np.ndarray, dv: np.ndarray, dt: float, v1: np.ndarray, v2: np.ndarray
) -> tuple[float, float]:
    """Step the gas model and check each accumulator's outputs against the exact equations.

    Returns (worst relative pressure residual, worst energy-equation residual relative to T).
    """
    cols = (gas.GAS_VOL1, gas.GAS_VOL2, gas.GAS_T1, gas.GAS_T2, gas.GAS_P1, gas.GAS_P2)
    start = np.array([state[c] for c in cols])
    _, rec = gas.run_gas(state, gp, dv, dt, v1, v2, record=cols)
    rec = np.vstack([start, rec])
    p_atm = gp[gas.GP_P_ATM]
    h = dt * gp[gas.GP_INV_TAU]
    t_s = gp[gas.GP_T_AMB]
    masses = (state[gas.GAS_MASS1], state[gas.GAS_MASS2])
    worst_p = worst_t = 0.0
    for k in range(2):
        vol, temp, p_gauge = rec[:, k], rec[:, 2 + k], rec[:, 4 + k]
        v = vol / masses[k]
        for i in range(1, len(v)):
            # P = P_BWR(v, T), exactly (math.exp)
            p_exact = n2.pressure_s(v[i], temp[i])
            worst_p = max(worst_p, abs((p_gauge[i] + p_atm) / p_exact - 1.0))
            # eq. 4.13, trapezoidal: T' − T = h (T_s − T̄) − T̄ g(v̄, T̄) Δv, g = (∂P/∂T)_v / cv
            t_bar = 0.5 * (temp[i] + temp[i - 1])
            v_bar = 0.5 * (v[i] + v[i - 1])
            g = n2.dp_dT_s(v_bar, t_bar) / n2.cv_s(v_bar, t_bar)
            resid = (temp[i] - temp[i - 1]) - h * (t_s - t_bar) + t_bar * g * (v[i] - v[i - 1])
            worst_t = max(worst_t, abs(resid) / temp[i])
    return worst_p, worst_t


def test_thesis_stroke_satisfies_exact_bwr_and_energy_equation():
    """Thesis 4.3.2 (the benchmark case): 10 000 samples at 1 kHz, 10 mm/s, both accumulators
    open, energy equation and oil compressibility on; -50 → +50 mm, 5.4 → 9.2 MPa, up to 324 K."""
    model = StrutModel(P)
    state = model.initial_state(valve1=True, valve2=True, displacement_m=-0.05).gas.copy()
    n = 10_000
    x = -0.05 + 0.01 * np.arange(n) / 1000.0
    dv = np.diff(x, prepend=x[0]) * P.piston_area_m2
    ones = np.ones(n, dtype=bool)
    worst_p, worst_t = _check_run_against_exact_bwr(state, gas.gas_params(P), dv, 1e-3, ones, ones)
    assert state[gas.GAS_T1] > 320.0  # the stroke did heat the gas
    assert worst_p <= 1e-10
    assert worst_t <= 1e-10


def test_fast_switched_strokes_satisfy_exact_bwr_and_energy_equation():
    """Sine strokes of ±40 mm at 3 Hz (0.75 m/s peak), then a compression ramp, with
    accumulator 2 switched in and out every 0.25 s (SV10 delay on: partly open valves, 1–4
    Newton evaluations a step): 4.8–15 MPa, 268–372 K."""
    gp = gas.gas_params(P)
    state = gas.gas_initial_state(P, valve1=True, valve2=False)
    dt = 1e-3
    t = np.arange(3000) * dt
    x = 0.04 * np.sin(2.0 * np.pi * 3.0 * t) + np.where(t > 2.0, 0.06 * (t - 2.0), 0.0)
    dv = np.diff(x, prepend=0.0) * P.piston_area_m2
    v1 = np.ones(t.size, dtype=bool)
    v2 = (np.floor(t / 0.25) % 2).astype(bool)
    worst_p, worst_t = _check_run_against_exact_bwr(state, gp, dv, dt, v1, v2)
    assert worst_p <= 1e-10
    assert worst_t <= 1e-8


@pytest.mark.parametrize(
    ("charge_Pa", "ambient_K", "stroke_m"),
    [
        (1.0e6, 210.0, -0.13),  # extension to the floating piston's bottom stop: < 0.5 MPa, cold
        (6.5e6, 400.0, 0.15),  # compression of accumulator 1 alone: > 30 MPa, > 450 K
    ],
)
def test_envelope_edges_satisfy_exact_bwr_and_energy_equation(charge_Pa, ambient_K, stroke_m):
    """Accumulator 1 alone, out to a pressure and temperature edge of the envelope and back at
    0.3 m/s (0.5 s each way, 1 kHz), τ as nominal."""
    params = P.replace(
        {
            "acc1_charge_pressure_Pa": charge_Pa,
            "ambient_temperature_K": ambient_K,
            "charge_temperature_K": ambient_K,
        }
    )
    gp = gas.gas_params(params)
    state = gas.gas_initial_state(params, valve1=True, valve2=False)
    n = int(abs(stroke_m) / 0.3 * 1000)
    x = np.concatenate([np.linspace(0.0, stroke_m, n), np.linspace(stroke_m, 0.0, n)])
    dv = np.diff(x, prepend=0.0) * params.piston_area_m2
    v1 = np.ones(x.size, dtype=bool)
    v2 = np.zeros(x.size, dtype=bool)
    _, rec = gas.run_gas(state.copy(), gp, dv, 1e-3, v1, v2, record=(gas.GAS_P1, gas.GAS_T1))
    if stroke_m < 0:
        assert rec[:, 0].min() < 0.5e6 and rec[:, 1].min() < 200.0
    else:
        assert rec[:, 0].max() > 30e6 and rec[:, 1].max() > 450.0
    worst_p, worst_t = _check_run_against_exact_bwr(state, gp, dv, 1e-3, v1, v2)
    assert worst_p <= 1e-10
    assert worst_t <= 1e-8

"""The hydro-pneumatic spring (rigctl.model.gas): charge, flow split, valves, energy equation.

Reference numbers: the thesis (6.5 MPa on a 32 mm piston ≈ 5.23 kN; SV10 delay 41.9 ms at
zero pressure drop), CoolProp's reference EOS for nitrogen (isothermal and isentropic
compression), hand calculations written out below.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rigctl.errors import ParameterError
from rigctl.model import gas
from rigctl.model import nitrogen as n2
from rigctl.model.params import DEFAULT_PARAMS as P
from tests.helpers.coolprop import CP

A = P.piston_area_m2
P_ATM = P.atmospheric_pressure_Pa
T_AMB = P.ambient_temperature_K


def _run(state, gp, dv, dt, v1, v2, record=()):
    n = len(dv)
    v1 = np.broadcast_to(np.asarray(v1, dtype=bool), (n,))
    v2 = np.broadcast_to(np.asarray(v2, dtype=bool), (n,))
    return gas.run_gas(state, gp, np.asarray(dv, dtype=float), dt, v1, v2, record=record)


def _isentrope_bounds(vol: np.ndarray, mass: float) -> tuple[np.ndarray, np.ndarray]:
    """Second-law temperature bounds for a gas exchanging heat only with the wall at T_s.

    Its entropy can only move toward s(v, T_s) at its current v, so it stays between
    s(v_min, T_s) and s(v_max, T_s) (v_min, v_max: the extremes it reaches). At volume v the
    temperature therefore lies between the isentropes through (v_min, T_s) and (v_max, T_s),
    integrated here independently of the stepper (dT/dv = −T (∂P/∂T)_v / cv, scipy).
    """
    from scipy.integrate import solve_ivp

    v = vol / mass
    v_min, v_max = float(v.min()), float(v.max())

    def rhs(_v, t):  # type: ignore[no-untyped-def]
        return -t * n2.dp_dT(_v, t) / n2.cv(_v, t)

    def isentrope(v_start: float, v_end: float) -> np.ndarray:
        if v_start == v_end:
            return np.full_like(v, T_AMB)
        sol = solve_ivp(rhs, (v_start, v_end), [T_AMB], rtol=1e-10, atol=1e-8, dense_output=True)
        return np.asarray(sol.sol(v)[0])

    return isentrope(v_min, v_max), isentrope(v_max, v_min)


# --- charge state ---------------------------------------------------------------------------
def test_model_starts_at_its_charge_pressure():
    s = gas.gas_initial_state(P, valve1=True, valve2=True)
    assert s[gas.GAS_P1] == pytest.approx(P.acc1_charge_pressure_Pa, rel=1e-10)
    assert s[gas.GAS_P2] == pytest.approx(P.acc2_charge_pressure_Pa, rel=1e-10)
    assert s[gas.GAS_P_OIL] == pytest.approx(6.5e6, rel=1e-10)
    # and stays there when nothing moves
    gp = gas.gas_params(P)
    out, _ = _run(s, gp, np.zeros(100), 1e-3, True, True)
    assert np.allclose(out, 6.5e6, rtol=1e-10)


def test_gas_mass_is_the_bwr_mass_of_the_charge():
    m1, m2 = gas.charge_masses(P)
    p_abs = 6.5e6 + 101325.0
    # independent: CoolProp density at the charge state times the gas volume, within the EOS
    # difference at this state (0.2 %)
    assert m1 == pytest.approx(
        CP.PropsSI("D", "P", p_abs, "T", 293.15, "Nitrogen") * 0.16e-3, rel=3e-3
    )
    assert m2 == pytest.approx(m1 / 4.0, rel=1e-12)
    # eq. 4.8's ideal-gas mass is smaller: the thesis' model starts ~0.7 % below its charge
    m_ideal = p_abs * 0.16e-3 / (n2.R_SPECIFIC * 293.15)
    assert m_ideal < m1


def test_static_force_at_the_charge_position_is_5_23_kN():
    # 6.5e6 Pa * pi/4 * 0.032^2 m^2 = 5227.6 N ("a static force of 5 kN", thesis 3.4.1)
    for acc in ("1", "2", "both"):
        r = gas.spring_curve(P, acc, "isothermal", np.array([0.0]))
        assert r["force_N"][0] == pytest.approx(5227.6, abs=0.5)


def test_gauge_charge_pressure_is_made_absolute_for_bwr():
    m1, _ = gas.charge_masses(P)
    v = P.acc1_gas_volume_m3 / m1
    assert float(n2.pressure(v, P.charge_temperature_K)) == pytest.approx(6.5e6 + P_ATM, rel=1e-10)


def test_charge_at_another_temperature_changes_the_start_pressure():
    warm = P.replace({"ambient_temperature_K": 313.15})
    s = gas.gas_initial_state(warm)
    # gas charged to 6.5 MPa at 20 °C, now at 40 °C: about (313.15/293.15) times the abs pressure
    assert 6.8e6 < s[gas.GAS_P1] < 7.1e6


# --- flow split -----------------------------------------------------------------------------
def test_flow_split_equals_gas_volume_ratio_at_equal_temperatures():
    gp = gas.gas_params(P)
    s = gas.gas_initial_state(P, valve1=True, valve2=True)
    dv = np.full(200, A * 1.0 * 1e-3)  # 1 m/s at 1 kHz, 0.2 m... first 200 ms
    _, rec = _run(
        s, gp, dv, 1e-3, True, True, record=(gas.GAS_Q1, gas.GAS_Q2, gas.GAS_VOL1, gas.GAS_VOL2)
    )
    q1, q2, vol1, vol2 = rec.T
    # the gas volumes before each step: charge volumes, then the recorded ones
    before1 = np.concatenate([[P.acc1_gas_volume_m3], vol1[:-1]])
    before2 = np.concatenate([[P.acc2_gas_volume_m3], vol2[:-1]])
    assert np.allclose(q1 / q2, before1 / before2, rtol=1e-9)
    assert before1[0] / before2[0] == pytest.approx(4.0)
    # equal pressures (eq. 4.17) and the continuity of eq. 4.15 with the oil's share
    s2 = gas.gas_initial_state(P, valve1=True, valve2=True)
    p_before = s2[gas.GAS_P_OIL]
    p = gas.gas_step(s2, gp, A * 1e-3, 1e-3, True, True)
    assert s2[gas.GAS_P1] == pytest.approx(s2[gas.GAS_P2], rel=1e-9)
    oil_share = P.oil_volume_m3 / P.oil_bulk_modulus_Pa * (p - p_before)
    assert (s2[gas.GAS_Q1] + s2[gas.GAS_Q2]) * 1e-3 + oil_share == pytest.approx(A * 1e-3, rel=1e-9)


def test_locked_state_is_oil_only():
    gp = gas.gas_params(P)
    s = gas.gas_initial_state(P, valve1=False, valve2=False)
    dx = 1e-4  # 0.1 mm
    p = gas.gas_step(s, gp, A * dx, 1e-3, False, False)
    # beta * dV / V_oil = 1.5e9 * 8.042e-8 / 0.3e-3 = 0.402 MPa
    assert p - 6.5e6 == pytest.approx(1.5e9 * A * dx / 0.3e-3, rel=1e-9)
    assert s[gas.GAS_Q1] == 0.0 and s[gas.GAS_Q2] == 0.0
    assert s[gas.GAS_P1] == pytest.approx(6.5e6, rel=1e-6)  # behind its closed valve


# --- SV10 delay in the stepper ----------------------------------------------------------------
def test_valve_opens_over_41_9_ms_at_zero_pressure_drop():
    gp = gas.gas_params(P)
    s = gas.gas_initial_state(P, valve1=True, valve2=False)
    n = 60
    _, rec = _run(s, gp, np.zeros(n), 1e-3, True, True, record=(gas.GAS_OPEN2,))
    f = rec[:, 0]
    # command at the first step; the ramp reaches 1 after 41.908 ms: step 42 (t = 42 ms)
    assert f[0] == pytest.approx(1e-3 / 41.908e-3)
    assert f[40] < 1.0
    assert np.all(f[41:] == 1.0)
    assert np.all(np.diff(f) >= 0.0)


def test_valve_switches_instantly_without_the_delay_model():
    gp = gas.gas_params(P.replace({"sv10_delay_enabled": False}))
    s = gas.gas_initial_state(P, valve1=True, valve2=False)
    gas.gas_step(s, gp, 0.0, 1e-3, False, True)
    assert (s[gas.GAS_OPEN1], s[gas.GAS_OPEN2]) == (0.0, 1.0)


# --- quasi-static curves ----------------------------------------------------------------------
#: displacement ranges within both end stops (gas volume between its floor and the accumulator)
RANGES = {"1": (-0.12, 0.15), "2": (-0.03, 0.04), "both": (-0.15, 0.2), "none": (-1e-3, 5e-3)}


@settings(max_examples=30, deadline=None)
@given(
    acc=st.sampled_from(["1", "2", "both", "none"]),
    process=st.sampled_from(["isothermal", "adiabatic"]),
    u=st.lists(st.integers(0, 1000), min_size=2, max_size=12, unique=True),
)
def test_spring_force_rises_with_compression(acc: str, process: str, u: list[int]):
    lo, hi = RANGES[acc]
    x = np.sort(lo + (hi - lo) * np.asarray(u) / 1000.0)  # at least 1/1000 of the range apart
    f = gas.spring_curve(P, acc, process, x)["force_N"]
    assert np.all(np.diff(f) > 0.0)
    assert np.all(np.isfinite(f))


def test_isothermal_curve_matches_coolprop_at_constant_temperature():
    """Independent: m (v0 − v(P)) + C (P − P0) = A x with v(P) from CoolProp at 20 °C."""
    from scipy.optimize import brentq

    x = np.array([-0.1, -0.05, 0.0, 0.05, 0.1, 0.15])
    model = gas.spring_curve(P, "both", "isothermal", x)["pressure_Pa"]
    p0 = 6.5e6 + P_ATM
    vol0 = P.acc1_gas_volume_m3 + P.acc2_gas_volume_m3
    m = CP.PropsSI("D", "P", p0, "T", T_AMB, "Nitrogen") * vol0
    c_oil = P.oil_volume_m3 / P.oil_bulk_modulus_Pa

    def balance(p: float, xi: float) -> float:
        vol = m / CP.PropsSI("D", "P", p, "T", T_AMB, "Nitrogen")
        return (vol0 - vol) + c_oil * (p - p0) - A * xi

    for xi, pm in zip(x, model, strict=True):
        ref = brentq(balance, 1e6, 60e6, args=(xi,), xtol=1.0) - P_ATM
        assert pm == pytest.approx(ref, rel=3e-3)


def test_adiabatic_curve_is_the_reference_isentrope():
    """CoolProp: T and P at the compressed density on the charge state's isentrope."""
    p2 = P.replace({"oil_compressibility_enabled": False})
    x = np.array([-0.1, -0.05, 0.05, 0.1])
    r = gas.spring_curve(p2, "1", "adiabatic", x)
    p0 = 6.5e6 + P_ATM
    rho0 = CP.PropsSI("D", "P", p0, "T", T_AMB, "Nitrogen")
    s0 = CP.PropsSI("Smass", "P", p0, "T", T_AMB, "Nitrogen")
    for xi, pm, tm in zip(x, r["pressure_Pa"], r["temperature_K"], strict=True):
        rho = rho0 * P.acc1_gas_volume_m3 / (P.acc1_gas_volume_m3 - A * xi)
        t_ref = CP.PropsSI("T", "Dmass", rho, "Smass", s0, "Nitrogen")
        p_ref = CP.PropsSI("P", "Dmass", rho, "Smass", s0, "Nitrogen") - P_ATM
        assert tm == pytest.approx(t_ref, abs=1.0)
        assert pm == pytest.approx(p_ref, rel=5e-3)


def test_adiabatic_is_stiffer_than_isothermal():
    x = np.array([0.05])
    iso = gas.spring_curve(P, "1", "isothermal", x)
    adi = gas.spring_curve(P, "1", "adiabatic", x)
    assert adi["force_N"][0] > iso["force_N"][0]
    assert adi["temperature_K"][0] > T_AMB == iso["temperature_K"][0]


def test_end_stops_never_give_nan():
    x = np.array([-0.3, -0.14, 0.0, 0.3])
    for acc in ("1", "2", "both", "none"):
        for process in ("isothermal", "adiabatic"):
            r = gas.spring_curve(P, acc, process, x)
            assert np.all(np.isfinite(r["pressure_Pa"]))
            # an absolute pressure never below zero, even with the floating piston on its stop
            assert np.all(r["pressure_Pa"] > -P_ATM)


def test_floating_piston_bottom_stop_lets_the_oil_pressure_fall():
    gp = gas.gas_params(P)
    s = gas.gas_initial_state(P, valve1=False, valve2=True)
    # rebound past the 34.31 mm charge stroke of accumulator 2
    dv = np.full(400, -A * 0.1e-3)
    _run(s, gp, dv, 1e-3, False, True)
    assert s[gas.GAS_VOL2] == pytest.approx(P.acc2_volume_m3, rel=1e-12)
    assert s[gas.GAS_P_OIL] < s[gas.GAS_P2]
    assert int(s[gas.GAS_FLAGS]) & (gas.FLAG_STOP_BOTTOM | gas.FLAG_CAVITATION)


def test_spring_curve_rejects_bad_input_with_a_parameter_error():
    with pytest.raises(ParameterError) as err:
        gas.spring_curve(P, "3", "isothermal", np.zeros(1))  # type: ignore[arg-type]
    assert err.value.field == "accumulators" and err.value.allowed == "1 | 2 | both | none"
    with pytest.raises(ParameterError, match="process"):
        gas.spring_curve(P, "1", "polytropic", np.zeros(1))  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="finite"):
        gas.spring_curve(P, "1", "isothermal", np.array([0.0, np.nan]))


def test_repeated_time_stamp_is_a_quasi_static_move():
    gp = gas.gas_params(P)
    s = gas.gas_initial_state(P, True, False)
    p = gas.gas_step(s, gp, A * 1e-3, 0.0, True, True)
    assert np.all(np.isfinite(s))
    assert s[gas.GAS_Q1] == 0.0 and s[gas.GAS_OPEN2] == 0.0  # no ramp progress
    iso = gas.spring_curve(P, "1", "adiabatic", np.array([1e-3]))["pressure_Pa"][0]
    assert p == pytest.approx(iso, rel=1e-6)


# --- energy equation --------------------------------------------------------------------------
@settings(max_examples=20, deadline=None)
@given(
    amplitude=st.floats(0.005, 0.03),
    omega=st.floats(5.0, 60.0),
    rate=st.sampled_from([1000.0, 2000.0]),
    acc=st.sampled_from(["1", "2", "both"]),
)
def test_closed_cycle_of_the_adiabatic_gas_returns_to_its_start(
    amplitude: float, omega: float, rate: float, acc: str
):
    gp = gas.gas_params(P)
    gp[gas.GP_INV_TAU] = 0.0  # tau -> infinity
    v1, v2 = acc in ("1", "both"), acc in ("2", "both")
    dt = 1.0 / rate
    t = np.arange(1, int(2 * math.pi / omega / dt) + 1) * dt
    x = np.concatenate([amplitude * (1 - np.cos(omega * t)), [0.0]])
    dv = np.diff(np.concatenate([[0.0], x])) * A
    s = gas.gas_initial_state(P, v1, v2)
    start = s.copy()
    _, rec = _run(s, gp, dv, dt, v1, v2, record=(gas.GAS_T1, gas.GAS_T2))
    k = gas.GAS_T1 if v1 else gas.GAS_T2
    assert rec[:, k - gas.GAS_T1].max() > T_AMB + 5.0  # it did heat up on the way
    assert s[k] == pytest.approx(start[k], abs=1e-3)
    assert s[gas.GAS_P_OIL] == pytest.approx(start[gas.GAS_P_OIL], rel=1e-6)


def test_temperature_relaxes_to_ambient_with_time_constant_tau():
    tau = P.thermal_time_constant_s
    gp = gas.gas_params(P)
    dt = 1e-3
    s = gas.gas_initial_state(P, valve1=True, valve2=False)
    s[gas.GAS_T1] = T_AMB + 30.0
    s[gas.GAS_T2] = T_AMB - 20.0  # behind its closed valve
    n = round(tau / dt)
    _, rec = _run(s, gp, np.zeros(n), dt, True, False, record=(gas.GAS_T1, gas.GAS_T2))
    # after tau: 1/e of the initial difference (valve 2 closed: exactly isochoric; accumulator 1
    # open: nearly, the oil compliance lets its volume move a little)
    assert (rec[-1, 1] - T_AMB) / -20.0 == pytest.approx(math.exp(-1.0), rel=1e-6)
    assert (rec[-1, 0] - T_AMB) / 30.0 == pytest.approx(math.exp(-1.0), rel=2e-3)
    # the 1/e crossing of accumulator 2 happens at tau, to one sample
    crossing = np.argmax((rec[:, 1] - T_AMB) / -20.0 <= math.exp(-1.0))
    assert abs((crossing + 1) * dt - tau) <= dt
    assert np.all(np.diff(rec[:, 0]) < 0.0)  # monotone, no overshoot


def test_long_run_temperatures_stay_physical_and_return_to_ambient():
    """Thesis 4.3.2.1: 300 mm/s strokes of 100 mm, hard/soft switches (valve 2) at random
    positions for 120 s, then 5 tau at rest. Temperatures stay inside the second-law bounds of
    the volumes reached and return to ambient; nothing drifts."""
    gp = gas.gas_params(P)
    dt = 1e-3
    t = np.arange(1, 120_001) * dt
    period = 2 * 0.1 / 0.3
    ph = (t / period) % 1.0
    x = 0.05 * np.where(ph < 0.5, 4 * ph - 1, 3 - 4 * ph)  # triangle -50..+50 mm
    x = np.concatenate([x, np.full(round(5 * P.thermal_time_constant_s / dt), x[-1])])
    dv = np.diff(np.concatenate([[0.0], x])) * A
    rng = np.random.default_rng(7)
    switches = np.sort(rng.uniform(0, 120, 15))
    v2 = np.searchsorted(switches, np.arange(1, len(x) + 1) * dt) % 2 == 1
    s = gas.gas_initial_state(P, True, False)
    _, rec = _run(
        s, gp, dv, dt, True, v2, record=(gas.GAS_T1, gas.GAS_T2, gas.GAS_VOL1, gas.GAS_VOL2)
    )
    assert np.all(np.isfinite(rec))
    for k, mass in ((0, s[gas.GAS_MASS1]), (1, s[gas.GAS_MASS2])):
        t_lo, t_hi = _isentrope_bounds(rec[:, 2 + k], mass)
        assert np.all(rec[:, k] >= t_lo - 0.05)
        assert np.all(rec[:, k] <= t_hi + 0.05)
        assert t_hi.max() - T_AMB > 20.0  # the bound is not trivially wide... nor vacuous
    # after 5 tau at rest both gases are back at ambient (e^-5 of ~30 K is 0.2 K)
    assert np.all(np.abs(rec[-1, :2] - T_AMB) < 0.5)
    # no drift: the mean temperature over the last 10 s of strokes is within 5 K of ambient
    strokes_end = 120_000
    assert abs(rec[strokes_end - 10_000 : strokes_end, 0].mean() - T_AMB) < 5.0


# --- stability: 1 m/s strokes with valve switches in mid-stroke --------------------------------
def _switching_run(rate: float, duration: float = 0.5):
    """Triangle strokes at 1 m/s, ±25 mm; valve 2 opens at 0.05 s (mid-stroke), valve 1 closes
    at 0.12 s and reopens at 0.31 s, valve 2 closes at 0.4 s."""
    dt = 1.0 / rate
    t = np.arange(1, round(duration * rate) + 1) * dt
    period = 4 * 0.025 / 1.0
    ph = (t / period) % 1.0
    x = 0.025 * np.where(ph < 0.25, 4 * ph, np.where(ph < 0.75, 2 - 4 * ph, 4 * ph - 4))
    dv = np.diff(np.concatenate([[0.0], x])) * A
    v1 = ~((t > 0.12) & (t < 0.31))
    v2 = (t > 0.05) & (t < 0.4)
    s = gas.gas_initial_state(P, True, False)
    out, rec = gas.run_gas(
        s, gas.gas_params(P), dv, dt, v1, v2,
        record=(
            gas.GAS_P1, gas.GAS_P2, gas.GAS_FLAGS, gas.GAS_OPEN2, gas.GAS_MASS1, gas.GAS_MASS2,
            gas.GAS_VOL1, gas.GAS_VOL2,
        ),
    )  # fmt: skip
    return t, out, rec


@pytest.fixture(scope="module")
def reference_run():
    return _switching_run(20_000.0)


@pytest.mark.parametrize("rate", [1000.0, 2000.0])
def test_no_overshoot_at_1_and_2_khz_with_mid_stroke_switches(rate: float, reference_run):
    """Bound: a command lands up to one sample late and the step itself lags one sample, so the
    pressure may differ from a 20 kHz reference by at most 2·max|dP/dt|·dt; a solver overshoot
    (the thesis' secant spikes) would exceed it."""
    t_ref, p_ref, rec_ref = reference_run
    dpdt_max = np.max(np.abs(np.diff(p_ref))) * 20_000.0
    t, p, rec = _switching_run(rate)
    bound = 2.0 * dpdt_max / rate
    for col, ref in ((p, p_ref), (rec[:, 0], rec_ref[:, 0]), (rec[:, 1], rec_ref[:, 1])):
        assert np.max(np.abs(col - np.interp(t, t_ref, ref))) < bound
    assert np.all(np.isfinite(p))
    assert not np.any(rec[:, 2].astype(int) & gas.FLAG_SOLVER_FALLBACK)
    # and within the second-law bounds of the gas volumes reached (no numerical overshoot)
    for k, mass in ((0, rec[0, 4]), (1, rec[0, 5])):
        t_lo, t_hi = _isentrope_bounds(rec[:, 6 + k], mass)
        v = rec[:, 6 + k] / mass
        p_gas = rec[:, k] + P_ATM
        assert np.all(p_gas >= n2.pressure(v, t_lo) * (1 - 1e-4))
        assert np.all(p_gas <= n2.pressure(v, t_hi) * (1 + 1e-4))


@pytest.mark.parametrize("rate", [1000.0, 2000.0])
def test_opening_valve_equalises_without_overshoot(rate: float):
    """Accumulator 1 compressed to ~8.7 MPa and held; valve 2 (6.5 MPa) opens: the pressure
    difference decays to zero without changing sign, the common pressure lies between them."""
    gp = gas.gas_params(P)
    dt = 1.0 / rate
    s = gas.gas_initial_state(P, True, False)
    n_in = round(0.05 / dt)
    _run(s, gp, np.full(n_in, A * 0.05 / n_in), dt, True, False)  # 50 mm in 50 ms
    p1, p2 = s[gas.GAS_P1], s[gas.GAS_P2]
    assert p1 > 8e6 and p2 == pytest.approx(6.5e6, rel=1e-3)
    n = round(0.2 / dt)
    _, rec = _run(
        s, gp, np.zeros(n), dt, True, True, record=(gas.GAS_P1, gas.GAS_P2, gas.GAS_T1, gas.GAS_T2)
    )
    diff = rec[:, 0] - rec[:, 1]
    # allowance: heat exchange moves each gas pressure by about P |T − T_s| / T · dt / tau per
    # sample while the valve ramps (~100 Pa here), a physical, not a numerical, effect
    thermal = 2 * p1 * np.max(np.abs(rec[:, 2:] - T_AMB)) / T_AMB * dt / P.thermal_time_constant_s
    assert thermal < 2e-4 * (p1 - p2)  # small against the 3.6 MPa being equalised
    assert np.all(diff >= -thermal)
    assert np.all(np.diff(diff) <= thermal)
    assert abs(diff[-1]) < thermal
    assert p2 < rec[-1, 0] < p1


def test_gas_leak_lowers_the_pressure_without_nan():
    gp = gas.gas_params(P)
    s = gas.gas_initial_state(P, True, False)
    s[gas.GAS_MASS1] *= 0.9
    p = gas.gas_step(s, gp, 0.0, 1e-3, True, False)
    assert 5.5e6 < p < 6.2e6
    s[gas.GAS_MASS1] = 0.0  # all gone
    out, _ = _run(s, gp, np.full(50, A * 1e-4), 1e-3, True, False)
    assert np.all(np.isfinite(out)) and np.all(np.isfinite(s))


def test_bracketed_fallback_agrees_with_newton():
    """The fallback solve (used when Newton does not converge) gives the same step."""
    m1, m2 = gas.charge_masses(P)
    v10, v20 = P.acc1_gas_volume_m3 / m1, P.acc2_gas_volume_m3 / m2
    c = P.oil_volume_m3 / P.oil_bulk_modulus_Pa
    p0 = 6.5e6 + P_ATM
    dv, h = A * 2e-3, 1e-3 / P.thermal_time_constant_s
    vmin1, vmax1 = 0.02 * v10, P.acc1_volume_m3 / m1
    vmin2, vmax2 = 0.02 * v20, P.acc2_volume_m3 / m2
    newton = gas._solve_step(
        v10, T_AMB, m1, 1.0, vmin1, vmax1, v10, T_AMB,
        v20, T_AMB, m2, 0.6, vmin2, vmax2, v20, T_AMB,
        p0, p0, c, c, dv, h, T_AMB, 1.0, 1e3,
    )  # fmt: skip
    assert newton[-1] == 0  # no flags: Newton converged
    p_b, v1_b, t1_b, v2_b, t2_b = gas._bracketed_step(
        v10, T_AMB, m1, 1, 1.0, p0, vmin1, vmax1,
        v20, T_AMB, m2, 1, 0.6, p0, vmin2, vmax2,
        p0, c, dv, h, T_AMB, 1.0, 1e3,
    )  # fmt: skip
    assert p_b == pytest.approx(newton[0], rel=1e-8)
    assert (v1_b, v2_b) == (pytest.approx(newton[1], rel=1e-8), pytest.approx(newton[4], rel=1e-8))
    assert (t1_b, t2_b) == (pytest.approx(newton[2], abs=1e-6), pytest.approx(newton[5], abs=1e-6))


@settings(max_examples=40, deadline=None)
@given(
    steps=st.lists(
        st.tuples(st.floats(-2e-3, 2e-3), st.booleans(), st.booleans()), min_size=1, max_size=300
    ),
    dt=st.sampled_from([0.5e-3, 1e-3]),
)
def test_every_step_conserves_oil_volume_and_stays_finite(steps, dt):
    """Piston volume = flow into the accumulators + oil compression (eq. 4.7, 4.15), each step,
    for any sequence of strokes (up to 4 m/s) and valve commands."""
    dx, c1, c2 = (np.array(col) for col in zip(*steps, strict=True))
    gp = gas.gas_params(P)
    s = gas.gas_initial_state(P, True, False)
    c_oil = P.oil_volume_m3 / P.oil_bulk_modulus_Pa
    cols = (gas.GAS_Q1, gas.GAS_Q2, gas.GAS_FLAGS, gas.GAS_OPEN1, gas.GAS_OPEN2, gas.GAS_T1)
    p, rec = _run(s, gp, A * dx, dt, c1, c2, record=cols)
    assert np.all(np.isfinite(p)) and np.all(np.isfinite(rec)) and np.all(np.isfinite(s))
    p_before = np.concatenate([[6.5e6], p[:-1]])
    flow = (rec[:, 0] + rec[:, 1]) * dt + c_oil * (p - p_before)
    ok = (rec[:, 2].astype(int) & gas.FLAG_CAVITATION) == 0
    assert np.allclose(flow[ok], (A * dx)[ok], rtol=1e-6, atol=1e-15)
    assert np.all((rec[:, 3:5] >= 0.0) & (rec[:, 3:5] <= 1.0))
    assert np.all(p > -P_ATM)

"""The whole strut (eq. 4.20 plus friction): composition, energy, blocks, starts, bad input."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rigctl.errors import ParameterError
from rigctl.model.params import StrutParams
from rigctl.model.strut import StrutModel, StrutResult

A_PISTON = math.pi / 4 * 0.032**2
CD_AP = 0.62 * 1.33e-6  # eq. 4.21
RHO = 870.0
P = StrutParams()
MODEL = StrutModel(P)


def _stroke(v: float, n: int = 2000, rate: float = 1000.0, x0: float = 0.0):
    t = np.arange(n) / rate
    return t, x0 + v * t


def test_static_force_at_the_charge_position() -> None:
    # at rest at the charge position the oil carries the 6.5 MPa charge: 6.5e6 * 8.0425e-4 m2
    t = np.arange(500) / 1000.0
    for v1, v2 in ((True, False), (False, True), (True, True)):
        r = MODEL.simulate(t, np.zeros_like(t), 0.6, v1, v2)
        assert np.allclose(r.force, 6.5e6 * A_PISTON, rtol=2e-3), (v1, v2)
        assert np.all(r.delta_p == 0.0) and np.all(r.friction == 0.0)


def test_force_is_eq_4_20_plus_friction() -> None:
    t, x = _stroke(0.2, 500)
    r = MODEL.simulate(t, x, 0.6, True, True)
    spring = r.p_strut - r.delta_p
    assert np.allclose(r.force, (spring + r.delta_p) * A_PISTON + r.friction, rtol=1e-12)
    assert np.all(r.friction > 0)  # compression: friction pushes back
    assert np.all(r.delta_p > 0)


def test_damping_in_a_steady_stroke_is_the_orifice_equation() -> None:
    # no oil compressibility: all piston flow passes the valve block; 0 A, 0.05 m/s is stage 1
    params = P.replace({"oil_compressibility_enabled": False, "friction_enabled": False})
    model = StrutModel(params)
    v = 0.05
    t, x = _stroke(v, 300)
    r = model.simulate(t, x, 0.0, True, False)
    expected = 0.5 * RHO * (A_PISTON * v / CD_AP) ** 2  # eq. 4.21 stage 1 written out
    assert np.allclose(r.delta_p[1:], expected, rtol=1e-6)
    assert np.allclose(r.q_acc1[1:], A_PISTON * v, rtol=1e-6)
    # 0.5 m/s is past blow-off: P_vfc (eq. 4.4) plus the annular orifice A_v = 5.74 mm2 carrying
    # what exceeds the blow-off flow
    v = 0.5
    t, x = _stroke(v, 100)
    r = model.simulate(t, x, 0.0, True, False)
    p_vfc = 21.99e3 * 0.6e-3 / 3e-6
    q_bo = CD_AP * math.sqrt(2 * p_vfc / RHO)
    expected = p_vfc + 0.5 * RHO * ((A_PISTON * v - q_bo) / 5.74e-6) ** 2
    assert np.allclose(r.delta_p[1:], expected, rtol=1e-6)


def test_damping_follows_the_current_sample_by_sample() -> None:
    # a current held, stepped, ramped, and back to an earlier value: each sample's pressure
    # drop is eq. 4.21 stage 1 at that sample's CVV area (eq. 4.3 with the thesis'
    # coefficients, clamped at zero), written out; the valve block carries A·v (no oil
    # compressibility), 0.05 m/s stays below blow-off at every current
    params = P.replace({"oil_compressibility_enabled": False, "friction_enabled": False})
    model = StrutModel(params)
    v = 0.05
    t, x = _stroke(v, 400)
    current = np.concatenate(
        [np.zeros(100), np.full(100, 1.5), np.linspace(0.0, 1.5, 100), np.full(50, 0.6),
         np.zeros(50)]
    )  # fmt: skip
    r = model.simulate(t, x, current, True, False)
    poly = ((-5.044e-6 * current + 1.1997e-5) * current + 5.065e-8) * current - 3.33e-8
    a_par = CD_AP + np.maximum(poly, 0.0)
    expected = 0.5 * RHO * (A_PISTON * v / a_par) ** 2
    assert np.allclose(r.delta_p[1:], expected[1:], rtol=1e-6)
    assert np.all(expected < 21.99e3 * 0.6e-3 / 3e-6)  # below P_vfc (eq. 4.4): stage 1


def test_locked_strut_has_no_damping_and_is_stiff() -> None:
    t, x = _stroke(0.01, 200)  # 2 mm in 0.2 s, both valves closed: oil column only
    r = MODEL.simulate(t, x, 0.0, False, False)
    assert np.all(np.abs(r.q_acc1) < 1e-12) and np.all(np.abs(r.q_acc2) < 1e-12)
    assert np.max(np.abs(r.delta_p)) < 1.0
    # eq. 4.7: dp = beta * A dx / V_oil
    dp_expected = P.oil_bulk_modulus_Pa * A_PISTON * (x[-1] - x[0]) / P.oil_volume_m3
    assert r.p_strut[-1] - r.p_strut[0] == pytest.approx(dp_expected, rel=0.05)


def test_velocity_is_the_backward_difference_or_given() -> None:
    t = np.arange(6) / 1000.0
    x = np.array([0.0, 1e-4, 3e-4, 6e-4, 1e-3, 1.5e-3])
    r = MODEL.simulate(t, x, 1.0, True, False)
    assert r.velocity[0] == pytest.approx(0.1)  # forward difference for the very first sample
    assert np.allclose(r.velocity[1:], np.diff(x) / 1e-3)
    given_v = np.full(6, 0.25)
    r2 = MODEL.simulate(t, x, 1.0, True, False, v=given_v)
    assert np.all(r2.velocity == 0.25)


@pytest.mark.parametrize("sizes", [(1000,), (2, 1, 997), (137, 500, 363), (2, 2, 1, 995)])
def test_blocks_equal_one_shot(sizes: tuple[int, ...]) -> None:
    n = 2000
    t = np.arange(n) / 1000.0
    x = 0.05 * np.sin(2 * np.pi * 1.5 * t)
    cur = np.where(t < 0.7, 0.2, 1.1)
    v1 = t < 1.2  # switch valve 1 closed in mid-stroke
    v2 = t > 0.4  # open valve 2 in mid-stroke
    one = MODEL.run(MODEL.initial_state(True, False), t, x, cur, v1, v2)[0]
    state = MODEL.initial_state(True, False)
    parts: list[StrutResult] = []
    edges = np.cumsum((0, *sizes))
    edges = np.append(edges[edges < n], n)
    for a, b in itertools.pairwise(edges):
        part, state = MODEL.run(state, t[a:b], x[a:b], cur[a:b], v1[a:b], v2[a:b])
        parts.append(part)
    joined = StrutResult.concatenate(parts)
    for name, col in one.columns().items():
        np.testing.assert_array_equal(joined.columns()[name], col, err_msg=name)


@settings(max_examples=10, deadline=None)
@given(
    cuts=st.lists(st.integers(min_value=2, max_value=598), min_size=1, max_size=6, unique=True),
    switch=st.integers(min_value=0, max_value=599),
    current=st.floats(min_value=0.0, max_value=1.5),
)
def test_blocks_equal_one_shot_anywhere(cuts: list[int], switch: int, current: float) -> None:
    n = 600
    t = np.arange(n) / 2000.0  # 2 kHz, as the simulated bench runs
    x = 0.03 * np.sin(2 * np.pi * 4.0 * t)
    v2 = np.arange(n) >= switch  # valve 2 opens somewhere, possibly in mid-stroke
    one = MODEL.run(MODEL.initial_state(True, False), t, x, current, True, v2)[0]
    state = MODEL.initial_state(True, False)
    parts = []
    for a, b in itertools.pairwise([0, *sorted(cuts), n]):
        part, state = MODEL.run(state, t[a:b], x[a:b], current, True, v2[a:b])
        parts.append(part)
    joined = StrutResult.concatenate(parts)
    np.testing.assert_array_equal(joined.force, one.force)
    np.testing.assert_array_equal(joined.T_gas2, one.T_gas2)


def test_run_does_not_modify_the_state() -> None:
    state = MODEL.initial_state(True, True)
    gas, last = state.gas.copy(), state.last.copy()
    t, x = _stroke(0.3, 100)
    MODEL.run(state, t, x, 0.5, True, True)
    np.testing.assert_array_equal(state.gas, gas)
    np.testing.assert_array_equal(state.last, last)


def test_start_mid_stroke_is_in_equilibrium() -> None:
    # a simulation starting at x0 at rest: gas at ambient temperature, spring force steady
    t = np.arange(300) / 1000.0
    r = MODEL.simulate(t, np.full_like(t, 0.03), 0.6, True, False)
    assert np.allclose(r.T_gas1, P.ambient_temperature_K, atol=0.05)
    assert np.ptp(r.force) < 1.0
    assert r.force[0] > 6.5e6 * A_PISTON * 1.1  # compressed: stiffer than at the charge position


@settings(max_examples=15, deadline=None)
@given(
    current=st.floats(min_value=0.0, max_value=1.5),
    amplitude=st.floats(min_value=0.005, max_value=0.06),
    freq=st.floats(min_value=0.2, max_value=3.0),
    valves=st.sampled_from([(True, False), (False, True), (True, True)]),
)
def test_closed_cycle_dissipates_energy(
    current: float, amplitude: float, freq: float, valves: tuple[bool, bool]
) -> None:
    rate = 1000.0
    n = round(rate / freq) + 1  # exactly one period
    t = np.arange(n) / rate
    x = amplitude * np.sin(2 * np.pi * freq * t)
    x[-1] = x[0]
    r = MODEL.simulate(t, x, current, *valves)
    work = float(np.sum(0.5 * (r.force[1:] + r.force[:-1]) * np.diff(r.displacement)))
    assert work > 0.0  # the strut takes energy out of a closed cycle


def test_bad_input_is_an_error() -> None:
    t = np.arange(10) / 1000.0
    x = np.zeros(10)
    with pytest.raises(ParameterError, match="increase"):
        MODEL.simulate(t[::-1], x, 0.5, True, False)
    with pytest.raises(ParameterError) as info:
        MODEL.simulate(t, x, np.full(10, 1.7), True, False)
    assert info.value.field == "cvv_current_A"
    with pytest.raises(ParameterError, match="one value per sample"):
        MODEL.simulate(t, x[:5], 0.5, True, False)
    bad = x.copy()
    bad[3] = np.nan
    with pytest.raises(ParameterError, match="finite"):
        MODEL.simulate(t, bad, 0.5, True, False)
    state = MODEL.run(MODEL.initial_state(), t, x, 0.5, True, False)[1]
    with pytest.raises(ParameterError, match="before the previous"):
        MODEL.run(state, t, x, 0.5, True, False)


def test_no_force_jump_at_a_smooth_reversal() -> None:
    # a sine passes v = 0 smoothly; a Coulomb friction would jump by 100 + 150 N there
    t = np.arange(4001) / 1000.0
    x = 0.01 * np.sin(2 * np.pi * 0.5 * t)
    r = MODEL.simulate(t, x, 0.6, True, False)
    reversal = np.argmin(np.abs(t - 0.5))  # top of the sine: velocity changes sign
    window = slice(reversal - 20, reversal + 20)
    assert np.sign(r.velocity[reversal - 20]) == 1 and np.sign(r.velocity[reversal + 20]) == -1
    assert np.max(np.abs(np.diff(r.force[window]))) < 10.0
    assert np.max(np.abs(np.diff(r.friction[window]))) < 10.0


# --- cavitation on the strut side (not in the thesis; see rigctl.model.strut) ----------------
P_ATM = 101325.0
P_FLOOR_ABS = 3.0e3  # cavitation_pressure_Pa default: assumed air release, a few kPa abs
P_FLOOR = P_FLOOR_ABS - P_ATM  # the same as a gauge pressure, -98.3 kPa
P_VFC_R = 21.99e3 * 0.5e-3 / 3e-6  # eq. 4.4, rebound preload 0.5 mm: 3.665 MPa
A_V_R = 7.55e-6  # annular area after blow-off in rebound (C_d included)
NO_CAV = StrutModel(P.replace({"cavitation_enabled": False}))


def _rebound_and_back(v: float, n_rest: int, n_out: int, n_back: int, rate: float = 1000.0):
    """Rest, a rebound stroke at -v, then compression at +v (velocity steps)."""
    n = n_rest + n_out + n_back
    t = np.arange(n) / rate
    vel = np.zeros(n)
    vel[n_rest : n_rest + n_out] = -v
    vel[n_rest + n_out :] = v
    x = np.concatenate([[0.0], np.cumsum(vel[1:]) / rate])
    return t, x


def _eq_4_21_rebound_flow(dp_mag: np.ndarray, cd_a_par: float) -> np.ndarray:
    """Eq. 4.21 written out for rebound past blow-off: Q = A_v sqrt(2(dp - P_vfc)/rho) + Q_bo."""
    q_bo = cd_a_par * math.sqrt(2 * P_VFC_R / RHO)
    return A_V_R * np.sqrt(2 * (dp_mag - P_VFC_R) / RHO) + q_bo


def test_fast_rebound_at_0_A_cavitates_at_the_floor() -> None:
    # 1.2 m/s rebound at 0 A: the piston draws 0.97 l/s, the valve block passes ~0.6 l/s at the
    # whole accumulator pressure; without the floor p_strut falls to about -5 MPa gauge
    t, x = _rebound_and_back(1.2, 20, 50, 60)
    r = MODEL.simulate(t, x, 0.0, True, False)
    old = NO_CAV.simulate(t, x, 0.0, True, False)
    assert old.p_strut.min() < -4e6  # the model without the floor: far below absolute zero
    assert r.p_strut.min() >= P_FLOOR  # never below the floor
    cav = r.cavity_volume > 0.0
    assert cav[25:70].all() and not cav[:20].any()
    assert np.all(r.p_strut[cav] == P_FLOOR)
    # while cavitating: F = (p_floor - p_atm) * A + friction = -79.08 N + friction (-80 N dynamic
    # rebound friction of fig. 4.11 at 1.2 m/s): the rod pulls against the atmosphere only
    assert pytest.approx(-79.08, abs=0.01) == (P_FLOOR_ABS - P_ATM) * A_PISTON
    np.testing.assert_allclose(r.force[cav], -79.08 + r.friction[cav], atol=0.01)
    np.testing.assert_allclose(r.friction[25:70], -80.0, atol=0.5)
    # the valve block passes what p_spring - p_floor drives through it: at 0 A the CVV is shut,
    # so C_d A_p and the open rebound blow-off path (eq. 4.21) carry it
    rebound = np.arange(25, 70)
    dp_mag = r.p_acc1[rebound] - P_FLOOR  # valve 1 open and settled: oil at the gas pressure
    np.testing.assert_allclose(-r.delta_p[rebound], dp_mag, rtol=1e-6)
    q_valve = r.q_valve[rebound]
    np.testing.assert_allclose(-q_valve, _eq_4_21_rebound_flow(dp_mag, CD_AP), rtol=1e-6)
    assert np.all(-q_valve < A_PISTON * 1.2)  # less than the piston draws: the cavity grows


def test_cavity_volume_is_piston_minus_valve_flow_integrated() -> None:
    # dV_c = (Q_valve - A v) dt, both negative in rebound; backward differences: A v dt = A dx
    t, x = _rebound_and_back(1.2, 20, 50, 80)
    r = MODEL.simulate(t, x, 0.0, True, False)
    q_valve = r.q_valve
    dt = np.diff(t)
    increments = q_valve[1:] * dt - A_PISTON * r.velocity[1:] * dt
    expected = np.cumsum(increments)
    collapsed = int(np.argmax(r.cavity_volume[21:] == 0.0)) + 21  # first sample without cavity
    assert 70 < collapsed < 150
    np.testing.assert_allclose(
        r.cavity_volume[21:collapsed], expected[20 : collapsed - 1], rtol=1e-9, atol=1e-13
    )
    assert r.cavity_volume.max() > 10e-6  # over 10 cm3 at the end of a 60 mm rebound at 1.2 m/s


def test_locked_cavity_collapses_after_its_volume_over_the_piston_area() -> None:
    # both SV10 valves shut: only the oil column (V_oil / beta) springs. The rebound first
    # relieves the oil from 6.5 MPa gauge to the floor, then opens a cavity; on the way back the
    # pressure stays at the floor for exactly V_c / A of stroke, then rises by A dx beta / V_oil
    params = P.replace({"friction_enabled": False})
    model = StrutModel(params)
    c_lock = params.oil_volume_m3 / params.oil_bulk_modulus_Pa  # eq. 4.7 compliance [m3/Pa]
    rate, v = 1000.0, 0.1
    t, x = _rebound_and_back(v, 10, 100, 200, rate)  # 10 mm out, 20 mm back
    state = model.initial_state(False, False)
    r, end = model.run(state, t, x, 0.0, False, False)
    x_rev = x[109]
    relief = c_lock * (6.5e6 + P_ATM - P_FLOOR_ABS)  # oil volume released down to the floor
    assert relief / A_PISTON == pytest.approx(1.64e-3, rel=1e-2)  # 1.64 mm of stroke
    v_c = A_PISTON * (0.0 - x_rev) - relief
    assert r.cavity_volume[109] == pytest.approx(v_c, rel=1e-6)
    shift = v_c / A_PISTON  # 8.36 mm
    x_collapse = x_rev + shift
    during = (x > x_rev + 1e-9) & (x < x_collapse - 1e-9) & (np.arange(x.size) > 109)
    after = (x > x_collapse + 1e-9) & (np.arange(x.size) > 109)
    assert during.sum() > 80 and after.sum() > 100
    assert np.all(r.p_strut[during] == P_FLOOR)
    np.testing.assert_allclose(
        r.cavity_volume[during], v_c - A_PISTON * (x[during] - x_rev), rtol=1e-6, atol=1e-12
    )
    assert np.all(r.cavity_volume[after] == 0.0)
    np.testing.assert_allclose(
        r.p_strut[after], P_FLOOR + A_PISTON * (x[after] - x_collapse) / c_lock, rtol=1e-5
    )
    assert end.cavity_volume_m3 == 0.0


def test_open_valve_cavity_collapses_sooner_than_its_volume_over_the_area() -> None:
    # with the valve block open the accumulator side keeps driving oil into the cavity after
    # the reversal, so the pressure builds before the piston alone has made up V_c / A
    t, x = _rebound_and_back(1.2, 20, 50, 80)
    r = MODEL.simulate(t, x, 0.0, True, False)
    k_rev = 69
    v_c = r.cavity_volume[k_rev]
    collapsed = int(np.argmax(r.cavity_volume[k_rev:] == 0.0)) + k_rev
    assert np.all(r.p_strut[k_rev:collapsed] == P_FLOOR)
    assert r.p_strut[collapsed] > P_FLOOR
    shift = x[collapsed] - x[k_rev]
    assert shift < 0.75 * v_c / A_PISTON
    # piston and inflow together made up the cavity: what was left before the last sample
    before = collapsed - 1
    inflow = -np.sum(r.q_valve[k_rev + 1 : collapsed]) * 1e-3
    assert np.all(r.q_valve[k_rev + 1 : collapsed] < 0.0)  # oil still flows into the strut
    left = v_c - A_PISTON * (x[before] - x[k_rev]) - inflow
    assert r.cavity_volume[before] == pytest.approx(left, rel=1e-9)
    assert 0.0 < left < A_PISTON * 1.2e-3 - r.q_valve[before] * 1e-3  # one sample's worth


def test_cavitation_switched_off_is_the_model_without_it() -> None:
    t, x = _rebound_and_back(1.2, 20, 50, 60)
    r = NO_CAV.simulate(t, x, 0.0, True, False)
    assert np.all(r.cavity_volume == 0.0)
    assert r.p_strut.min() < -P_ATM  # below absolute zero, as before
    # p_strut = p_spring + dp of eq. 4.21 at the whole piston flow (steady rebound, no floor)
    rebound = np.arange(30, 70)
    q = -r.q_valve[rebound]
    np.testing.assert_allclose(q, -(r.q_acc1 + r.q_acc2)[rebound], rtol=1e-9)  # all to acc. 1
    dp_mag = P_VFC_R + 0.5 * RHO * ((q - CD_AP * math.sqrt(2 * P_VFC_R / RHO)) / A_V_R) ** 2
    np.testing.assert_allclose(-r.delta_p[rebound], dp_mag, rtol=1e-6)
    np.testing.assert_allclose(r.p_strut[rebound], r.p_acc1[rebound] + r.delta_p[rebound])
    with pytest.raises(ParameterError):
        P.replace({"cavitation_pressure_Pa": 500.0})  # below the gas stepper's 1 kPa floor


@settings(max_examples=10, deadline=None)
@given(
    current=st.floats(min_value=0.4, max_value=1.5),
    # below 34.31 mm (thesis 3.4.1 step 7): accumulator 2's floating piston reaches its bottom
    # stop at -34.31 mm, and beyond it the strut cavitates at any speed
    amplitude=st.floats(min_value=0.005, max_value=0.03),
    freq=st.floats(min_value=0.3, max_value=1.2),
    valves=st.sampled_from([(True, False), (False, True), (True, True)]),
)
def test_above_the_floor_the_result_is_unchanged(
    current: float, amplitude: float, freq: float, valves: tuple[bool, bool]
) -> None:
    # up to 0.3 m/s with the CVV at least partly open: p_strut stays well above zero (checked
    # on the model without the floor), and then the floor changes nothing, bit for bit
    t = np.arange(2000) / 1000.0
    x = amplitude * np.sin(2 * np.pi * freq * t)
    old = NO_CAV.simulate(t, x, current, *valves)
    assert old.p_strut.min() > 0.5e6
    new = MODEL.simulate(t, x, current, *valves)
    for name, col in old.columns().items():
        np.testing.assert_array_equal(new.columns()[name], col, err_msg=name)


@settings(max_examples=8, deadline=None)
@given(
    current=st.floats(min_value=0.0, max_value=0.4),
    amplitude=st.floats(min_value=0.02, max_value=0.05),
    freq=st.floats(min_value=4.0, max_value=8.0),
    valves=st.sampled_from([(True, False), (False, True), (True, True)]),
)
def test_closed_cycle_with_cavitation_dissipates_energy(
    current: float, amplitude: float, freq: float, valves: tuple[bool, bool]
) -> None:
    rate = 2000.0
    n = round(rate / freq) + 1
    t = np.arange(n) / rate
    x = amplitude * np.sin(2 * np.pi * freq * t)
    x[-1] = x[0]
    r = MODEL.simulate(t, x, current, *valves)
    work = float(np.sum(0.5 * (r.force[1:] + r.force[:-1]) * np.diff(r.displacement)))
    assert work > 0.0


def test_fast_cycle_at_0_A_cavitates_and_dissipates() -> None:
    # 40 mm at 6 Hz (1.5 m/s peak) at 0 A: a cavity every rebound, energy still taken out
    rate = 2000.0
    n = round(rate / 6.0) * 3 + 1
    t = np.arange(n) / rate
    x = 0.04 * np.sin(2 * np.pi * 6.0 * t)
    r = MODEL.simulate(t, x, 0.0, True, False)
    assert r.cavity_volume.max() > 5e-6 and r.p_strut.min() == P_FLOOR
    work = float(np.sum(0.5 * (r.force[1:] + r.force[:-1]) * np.diff(r.displacement)))
    assert work > 0.0


@pytest.mark.parametrize("sizes", [(60,), (2, 1, 57), (35, 1, 1, 50), (2, 2, 1, 995)])
def test_blocks_equal_one_shot_through_a_cavity(sizes: tuple[int, ...]) -> None:
    t, x = _rebound_and_back(1.2, 20, 50, 80)
    n = t.size
    one = MODEL.simulate(t, x, 0.0, True, False)
    assert one.cavity_volume[35:70].min() > 0.0  # the cuts fall inside the cavitating stretch
    state = MODEL.initial_state(True, False)
    parts: list[StrutResult] = []
    edges = np.cumsum((0, *sizes))
    edges = np.append(edges[edges < n], n)
    for a, b in itertools.pairwise(edges):
        part, state = MODEL.run(state, t[a:b], x[a:b], 0.0, True, False)
        parts.append(part)
    joined = StrutResult.concatenate(parts)
    for name, col in one.columns().items():
        np.testing.assert_array_equal(joined.columns()[name], col, err_msg=name)


@settings(max_examples=12, deadline=None)
@given(
    current=st.floats(min_value=0.0, max_value=1.5),
    amplitude=st.floats(min_value=0.01, max_value=0.1),
    freq=st.floats(min_value=1.0, max_value=8.0),
    switch=st.integers(min_value=0, max_value=1999),
    v1=st.booleans(),
    v2=st.booleans(),
    variant=st.sampled_from(["nominal", "no damping", "basic valve", "isothermal, rigid oil"]),
)
def test_strut_side_never_below_the_floor(
    current: float, amplitude: float, freq: float, switch: int, v1: bool, v2: bool, variant: str
) -> None:
    # any stroke, valve states switching in mid-stroke (locked included), model variants: the
    # strut pressure stays at or above the floor, the cavity is never negative, all finite
    overrides: dict[str, object] = {
        "nominal": {},
        "no damping": {"damping_enabled": False},
        "basic valve": {"blowoff_basic_model": True},
        "isothermal, rigid oil": {
            "energy_equation_enabled": False,
            "oil_compressibility_enabled": False,
        },
    }[variant]
    model = StrutModel(P.replace(overrides))
    t = np.arange(2000) / 2000.0
    x = amplitude * np.sin(2 * np.pi * freq * t)
    k = np.arange(t.size)
    r = model.simulate(
        t, x, current, np.where(k < switch, v1, not v1), np.where(k < switch, v2, True)
    )
    for name, col in r.columns().items():
        assert np.all(np.isfinite(col)), name
    assert r.p_strut.min() >= P_FLOOR
    assert r.cavity_volume.min() >= 0.0
    cav = r.cavity_volume > 0.0
    assert np.all(r.p_strut[cav] == P_FLOOR)


@pytest.mark.parametrize("pieces", [0.5, 1.0, 3.2])
def test_run_kept_gives_the_values_of_run_over_pieces_and_their_edges(pieces) -> None:
    """The kept outputs are ``run``'s to the bit and the state continues as ``run``'s: over
    half a piece, exactly one, and three pieces and a bit (valves switching and the current
    moving across the piece edges)."""
    from rigctl.model.strut import KEPT_PIECE

    n = int(pieces * KEPT_PIECE)
    t = np.arange(n) / 2000.0
    x = 0.04 * np.sin(2 * np.pi * t / 1.3)
    v = 0.04 * 2 * np.pi / 1.3 * np.cos(2 * np.pi * t / 1.3)
    current = np.clip(0.6 + 0.4 * np.sin(t), 0.0, 1.5)
    valve1, valve2 = (t % 3.0) < 2.0, (t % 5.0) < 1.0
    state = MODEL.initial_state(displacement_m=float(x[0]))
    keep = ("force", "p_acc1", "friction", "T_gas2", "q_valve")
    full, after_run = MODEL.run(state, t, x, current, valve1, valve2, v=v)
    kept, after_kept = MODEL.run_kept(state, t, x, current, valve1, valve2, v=v, keep=keep)
    assert list(kept) == list(keep)
    for name in keep:
        assert np.array_equal(kept[name], getattr(full, name)), name
    assert np.array_equal(after_kept.gas, after_run.gas)
    assert np.array_equal(after_kept.last, after_run.last, equal_nan=True)


def test_run_kept_refuses_what_is_not_a_model_output() -> None:
    t, x = _stroke(0.1, n=10)
    with pytest.raises(ParameterError, match="not a model output") as info:
        MODEL.run_kept(MODEL.initial_state(), t, x, 0.5, True, False, keep=("force", "time"))
    assert info.value.field == "keep" and info.value.value == "time"

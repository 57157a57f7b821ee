"""The simulated bench's own effects (``[sim.*]``) against physics a hand can trace.

Each effect is checked on its own compiled part where it can be (coil, spool, plate, actuator),
against a textbook result written out here: the L/R step response, the first-order lag's t63,
two lags in series, sqrt(k/m) of a mass on a spring, eq. 4.4's cracking pressure, the closed
loop of a valve-controlled actuator (Merritt). The bench-level tests look for what the thesis
reports of the real strut and the model lacks.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from rigctl.rig import _bench_strut as bs
from rigctl.rig._coil import CoilDriver
from rigctl.rig._cvv import CvvValve
from rigctl.rig.base import TrajectorySegment
from rigctl.rig.config import load_rig
from rigctl.rig.sim import SimRig
from tests.helpers.rigs import without_effects
from tests.rig.backend_contract import collect, ended

RATE = 2000.0


@pytest.fixture(scope="module")
def rig():
    return load_rig()


def _crossing(t: np.ndarray, y: np.ndarray, level: float) -> float:
    """First time ``y`` reaches ``level`` (linear interpolation between samples)."""
    i = int(np.argmax(y >= level))
    return float(t[i - 1] + (level - y[i - 1]) / (y[i] - y[i - 1]) * (t[i] - t[i - 1]))


def test_coil_step_response_time_constant_is_l_over_r(rig):
    cfg = replace(rig.sim_effects.coil, noise_A=0.0)
    coil = CoilDriver(cfg, RATE)
    n = 400
    t = np.arange(n) / RATE
    mean, _ = coil.step(np.full(n, 1.0), t, np.zeros(n, bool), np.zeros(n))
    tau = cfg.inductance_H / cfg.resistance_ohm
    assert tau == pytest.approx(0.1 / 7.2)  # 13.9 ms on the packaged rig
    # i(t) = 1 - exp(-t/τ) sampled at t = (k+1)·dt (the first sample has had one step)
    ts = (np.arange(n) + 1) / RATE
    assert _crossing(ts, mean, 1 - math.exp(-1)) == pytest.approx(tau, rel=1e-3)
    assert _crossing(ts, mean, 0.9) == pytest.approx(tau * math.log(10), rel=1e-3)


def test_pwm_ripple_matches_a_switched_rl_circuit(rig):
    # an independent Euler integration of the switched circuit: V_s for D/f, 0 V for the rest
    cfg = rig.sim_effects.coil
    r, ind, vs, f = cfg.resistance_ohm, cfg.inductance_H, cfg.supply_V, cfg.pwm_Hz
    current = 0.75
    duty = r * current / vs
    h = 1 / f / 2000
    i = current
    samples = []
    for k in range(int(40 / f / h)):  # 40 periods: settled, then the last one's ripple
        on = (k * h * f) % 1.0 < duty
        i += h * ((vs if on else 0.0) - r * i) / ind
        samples.append(i)
    last = np.array(samples[-2000:])
    coil = CoilDriver(cfg, RATE)
    assert np.ptp(last) == pytest.approx(coil.ripple_peak_to_peak_A(current), rel=0.03)


def test_measured_current_is_noisy_and_lags_the_command(rig):
    cfg = rig.sim_effects.coil
    coil = CoilDriver(cfg, RATE)
    n = 4000
    t = np.arange(n) / RATE
    noise = np.random.default_rng(1).standard_normal(n)
    _mean, measured = coil.step(np.full(n, 0.6), t, np.zeros(n, bool), noise)
    settled = measured[400:]
    assert np.mean(settled) == pytest.approx(0.6, abs=1e-4)
    ripple_rms = coil.ripple_gain * coil.ripple_peak_to_peak_A(0.6) / math.sqrt(12)
    assert np.std(settled) == pytest.approx(math.hypot(cfg.noise_A, ripple_rms), rel=0.1)
    assert len(np.unique(np.round(settled, 6))) > 1000  # not an echo of the command


def test_spool_t63_is_its_time_constant_and_area_is_the_documented_deviation(rig):
    from rigctl.model.damping import damping_params

    cfg = rig.sim_effects.cvv
    valve = CvvValve(cfg, damping_params(rig.sim_truth), RATE)
    n = 400
    spool, area = valve.step(np.full(n, 0.8))
    ts = (np.arange(n) + 1) / RATE
    assert _crossing(ts, spool, 0.8 * (1 - math.exp(-1))) == pytest.approx(
        cfg.time_constant_s, rel=1e-3
    )
    # eq. 4.3 with the thesis' coefficients, 10 mA later and 2 % smaller (the rig file)
    i = spool[-1] - 0.010
    poly = -5.044e-6 * i**3 + 1.1997e-5 * i**2 + 5.065e-8 * i - 3.33e-8
    assert area[-1] == pytest.approx(0.98 * poly, rel=1e-6)


def _hp(rig, **changes):
    hp = bs.bench_params(rig)
    for key, value in changes.items():
        hp[getattr(bs, key)] = value
    return hp


def test_blowoff_plate_rings_at_sqrt_k_over_m(rig):
    # no damping, no flow force: a plate released off its equilibrium swings at sqrt(K/m)
    hp = _hp(rig, H_CPOP=0.0, H_KFLOW=0.0)
    k, m = hp[bs.H_K], hp[bs.H_MPOP]
    y_eq = 0.1e-3
    dp = k * (hp[bs.H_Y0C] + y_eq) / (hp[bs.H_RATIO] * hp[bs.H_AM])
    st = np.zeros(bs.S_SIZE)
    st[bs.S_YC] = y_eq + 0.02e-3
    h = 2e-6
    ys = []
    for _ in range(20000):  # 40 ms: about 8.6 periods at 215 Hz
        bs._plate(hp, st, bs.S_YC, bs.S_VC, dp, hp[bs.H_Y0C], hp[bs.H_AVC], h)
        ys.append(st[bs.S_YC])
    y = np.array(ys) - y_eq
    ups = np.flatnonzero((y[:-1] < 0) & (y[1:] >= 0))
    period = np.mean(np.diff(ups)) * h
    assert 1 / period == pytest.approx(math.sqrt(k / m) / (2 * math.pi), rel=0.01)
    assert 1 / period == pytest.approx(215.4, rel=0.01)  # 21.99 N/mm and 12 g


def test_blowoff_cracks_below_eq_4_4_by_the_pressure_area_ratio(rig):
    # the flow force only acts once oil flows through the gap: left out, the plate lifts
    # exactly where the pressure on r·A_m beats the preloaded spring
    hp = _hp(rig, H_KFLOW=0.0)
    p_vfc = 21990 * 0.6e-3 / 3e-6  # eq. 4.4, compression preload: 4.398 MPa
    assert hp[bs.H_PVFC_C] == pytest.approx(p_vfc)
    crack = p_vfc / 1.1
    for dp, opens in ((0.99 * crack, False), (1.01 * crack, True)):
        st = np.zeros(bs.S_SIZE)
        lift = 0.0
        for _ in range(2000):
            bs._plate(hp, st, bs.S_YC, bs.S_VC, dp, hp[bs.H_Y0C], hp[bs.H_AVC], 2e-6)
            lift = max(lift, st[bs.S_YC])
        assert bool(lift > 0.0) is opens


def test_poppet_flutters_where_eq_4_21_is_smooth(rig):
    # a 0.6 m/s compression at 0 A is past blow-off: the real valve's pressure drop fluctuates
    # (fig. 4.9) and sits below the model's (fig. 4.8: "significantly lower than expected")
    def stroke(r):
        b = SimRig(r, seed=1)
        b.open()
        b.arm()
        b.submit(TrajectorySegment(0, -0.06, 0.3, 20.0, 0.3, 0.0, True, False))
        b.submit(TrajectorySegment(1, 0.06, 0.6, 20.0, 0.3, 0.0, True, False))
        s, _, _ = collect(b, ended(1))
        t = s["daq_time_ns"] * 1e-9
        v = np.gradient(s["displacement"], t)
        cruise = (v > 0.58) & (v < 0.62) & (t > 0.55)
        return (s["p_strut"] - s["p_acc1_oil"])[cruise]

    real, model = stroke(rig), stroke(without_effects(rig))
    assert real.size > 100 and model.size > 100
    assert np.std(real) > 3 * np.std(model)
    assert np.mean(real) < 0.9 * np.mean(model)


def _merritt_gain(hp, f):
    s = 2j * math.pi * f
    kv, ti = hp[bs.H_KV], hp[bs.H_TI]
    aa, ch, kc, m = hp[bs.H_AA], hp[bs.H_CH], hp[bs.H_KC], hp[bs.H_MA]
    w_h = aa / math.sqrt(ch * m)
    z_h = kc / (2 * aa) * math.sqrt(m / ch)
    c = kv * (1 + 1 / (s * ti))
    return abs(c / (s * (s * s / w_h**2 + 2 * z_h * s / w_h + 1) + c))


@pytest.mark.parametrize("f", [10.0, 40.0])
def test_actuator_follows_a_sine_as_the_valve_controlled_loop_predicts(rig, f):
    # strut without damping: the gas spring (~40 kN/m) is nothing against the oil column
    # (m·ω_h² = 35 MN/m), so the loop is Merritt's valve-controlled mass with a PI controller
    r = replace(rig, sim_truth=rig.sim_truth.replace({"damping_enabled": False}))
    bench = bs.BenchStrut(r)
    n = 4000
    t = np.arange(1, n + 1) / RATE
    sp = 0.5e-3 * np.sin(2 * math.pi * f * t)
    z = np.zeros(n)
    res = bench.run(sp, z, np.ones(n, bool), np.zeros(n, bool), z, z)
    half = t > 1.0
    basis = np.column_stack([np.sin(2 * math.pi * f * t), np.cos(2 * math.pi * f * t)])[half]
    coef, *_ = np.linalg.lstsq(basis, res.x[half] - res.x[half].mean(), rcond=None)
    gain = math.hypot(*coef) / 0.5e-3
    assert gain == pytest.approx(_merritt_gain(bench.hp, f), rel=0.03)
    assert np.max(np.abs(res.actuator_force)) <= rig.actuator.force_max_N


def test_over_pressure_is_held_within_the_force_rating_and_stroke(rig):
    # 45 MPa on the piston would be 36 kN, beyond the 25 kN rating: the actuator yields a
    # few mm and the trapped oil's pressure falls with the extension (β·A·Δx/V_s)
    b = SimRig(rig, faults=["over-pressure:peak_MPa=45,at_s=0.2"])
    b.open()
    b.arm()
    b.submit(TrajectorySegment(0, 0.0, 0.0, 5.0, 1.0, 0.0, True, False))
    blocks, forces = [], []
    for _ in range(20):
        blocks.append(b.poll(0.05).samples)
        forces.append(b.last_actuator_force)
    s = np.concatenate(blocks)
    f_act = np.concatenate(forces)
    assert np.max(np.abs(f_act)) <= rig.actuator.force_max_N * (1 + 1e-9)
    x = s["displacement"]
    assert rig.actuator.stroke_min_m <= x.min() and x.max() <= rig.actuator.stroke_max_m
    assert -10e-3 < x.min() < -1e-3  # it gave way by millimetres, not to the end stop
    # while the actuator gives way the load cell sees the rating plus the moving mass's
    # inertia, never the 36 kN the excursion asks for; held again, no more than the rating
    area = rig.sim_truth.piston_area_m2
    assert np.max(s["force"]) < 0.85 * 45e6 * area
    t = s["daq_time_ns"] * 1e-9
    assert np.max(s["force"][t > 0.6]) <= rig.actuator.force_max_N


def test_current_step_gives_a_force_response_of_two_lags_in_series(rig):
    # a small step (0.50 -> 0.53 A) at the start of a 0.2 m/s compression: the damping force
    # follows the spool, which lags the coil (L/R) and itself (τ_v); the same stroke without
    # the step (same seed) removes the spring and the noise
    from rigctl.rig.base import SegmentAction

    def stroke(step):
        b = SimRig(rig, seed=3)
        b.open()
        b.arm()
        acts = (SegmentAction(0.0, 0.53, True, False),) if step else ()
        b.submit(TrajectorySegment(0, -0.04, 0.3, 20.0, 0.2, 0.5, True, False))
        b.submit(TrajectorySegment(1, 0.04, 0.2, 20.0, 0.2, 0.5, True, False, acts))
        return collect(b, ended(1))

    s, _, events = stroke(True)
    ref, _, _ = stroke(False)
    t0 = next(e.daq_time_ns for e in events if e.data.get("cvv_current_A") == 0.53) * 1e-9
    t = s["daq_time_ns"] * 1e-9
    window = (t >= t0) & (t < t0 + 0.2)
    drop = (ref["force"] - s["force"])[window]
    tt = t[window] - t0
    final = np.mean(drop[-40:])
    assert final > 100.0  # a softer valve: less force
    t1, t2 = rig.sim_effects.coil.time_constant_s, rig.sim_effects.cvv.time_constant_s
    x = np.linspace(0, 0.2, 20001)
    cascade = 1 - (t1 * np.exp(-x / t1) - t2 * np.exp(-x / t2)) / (t1 - t2)
    for level, rel in ((0.1, 0.35), (0.632, 0.12), (0.9, 0.12)):
        measured = tt[int(np.argmax(drop >= level * final))]
        expected = x[int(np.argmax(cascade >= level))]
        assert measured == pytest.approx(expected, rel=rel), level

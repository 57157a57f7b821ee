"""The simulated bench's actuator, sensors, clock and determinism, against hand calculations.

These tests drive the bench with the linear stand-in strut (``tests.helpers.strut``) so that
what they check (servo lag, filter, noise, quantisation, clock) does not depend on the strut's
physics; the physics through the real model is in ``test_sim_physics.py``.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from rigctl.errors import RigError
from rigctl.rig._sensors import SensorChain
from rigctl.rig._servo import SERVO_DAMPING_RATIO
from rigctl.rig.base import SegmentAction, TrajectorySegment
from rigctl.rig.config import load_rig
from rigctl.rig.sim import SimRig
from tests.helpers.rigs import without_effects
from tests.helpers.strut import LinearStrut
from tests.rig.backend_contract import collect, ended


@pytest.fixture(scope="module")
def rig():
    return load_rig()


def _bench(rig, **kwargs):
    b = SimRig(rig, model=LinearStrut(), **kwargs)
    b.open()
    b.arm()
    return b


def _run(b, *segments):
    for s in segments:
        b.submit(s)
    samples, host, events = collect(b, ended(segments[-1].index), max_polls=2000)
    return samples, host, events


def test_servo_lags_a_ramp_by_two_zeta_over_omega(rig):
    # a position loop without feed-forward lags a ramp of velocity v by 2ζv/ωn (textbook
    # second-order system, steady-state ramp error): 2·0.7·0.1 m/s / (2π·40 Hz) = 0.557 mm
    from rigctl.rig._servo import Servo

    v = 0.1
    servo = Servo(dt=5e-4, bandwidth_hz=40.0, force_max=25e3, velocity_max=1.2)
    r = v * np.arange(4000) * 5e-4
    x, xdot = servo.step(r, strut_force=0.0)
    assert np.mean(r[-1000:] - x[-1000:]) == pytest.approx(0.557e-3, rel=1e-3)
    assert np.allclose(xdot[-1000:], v, rtol=1e-6)


def test_bench_displacement_lags_by_servo_and_filter(rig):
    # what the LVDT reports lags the setpoint by the servo's 2ζv/ωn plus the 400 Hz
    # 2nd-order Butterworth's group delay at low frequency, √2/ωc (0.56 ms)
    v = 0.1
    b = _bench(rig)
    s, _, _ = _run(b, TrajectorySegment(0, 0.08, v, 5.0, 0.0, 0.0, True, False))
    omega = 2 * math.pi * rig.actuator.servo_bandwidth_hz
    omega_c = 2 * math.pi * rig.sensors["displacement"].filter_hz
    expected = v * (2 * SERVO_DAMPING_RATIO / omega + math.sqrt(2) / omega_c)
    cruise = (s["setpoint"] > 0.02) & (s["setpoint"] < 0.07)
    lag = np.mean(s["setpoint"][cruise] - s["displacement"][cruise])
    assert lag == pytest.approx(expected, rel=0.02)


def test_servo_velocity_saturates_at_the_actuator_limit(rig):
    from rigctl.rig._servo import Servo

    servo = Servo(dt=5e-4, bandwidth_hz=40.0, force_max=25e3, velocity_max=1.2)
    # a 50 mm setpoint step: the loop asks for far more than 1.2 m/s
    x, v = servo.step(np.full(400, 0.05), strut_force=0.0)
    assert np.max(np.abs(v)) == pytest.approx(1.2)
    assert x[-1] == pytest.approx(0.05, abs=1e-3)


def test_servo_stalls_when_the_strut_force_reaches_the_rating(rig):
    from rigctl.rig._servo import Servo

    servo = Servo(dt=5e-4, bandwidth_hz=40.0, force_max=25e3, velocity_max=1.2)
    # the strut already pushes back with the actuator's whole rating: it cannot compress it
    x, _ = servo.step(np.full(400, 0.05), strut_force=25e3)
    assert np.max(x) <= 1e-12


@pytest.mark.parametrize(("fc", "order"), [(400.0, 2), (256.0, 2), (256.0, 4)])
def test_sensor_filter_is_3_db_down_at_its_cut_off(rig, fc, order):
    # a Butterworth's magnitude at its cut-off is 1/sqrt(2) (-3.01 dB) whatever its order
    from dataclasses import replace

    rate = rig.daq_rate_hz
    cfg = replace(rig.sensors["p_strut"], filter_hz=fc, filter_order=order, noise_std=0.0)
    chain = SensorChain(cfg, rate)
    t = np.arange(int(rate)) / rate  # 1 s
    amplitude, mean = 10e6, 20e6
    out = np.concatenate(
        [
            chain.measure(mean + amplitude * np.sin(2 * np.pi * fc * tb), np.zeros(tb.size))
            for tb in np.array_split(t, 23)
        ]
    )
    half = slice(t.size // 2, None)  # steady state; the blocks carried the filter state
    # amplitude by least squares on sin/cos at fc (5 samples a period: peaks are not sampled)
    basis = np.column_stack(
        [np.sin(2 * np.pi * fc * t[half]), np.cos(2 * np.pi * fc * t[half]), np.ones(t[half].size)]
    )
    coef, *_ = np.linalg.lstsq(basis, out[half], rcond=None)
    gain = math.hypot(coef[0], coef[1]) / amplitude
    assert 20 * np.log10(gain) == pytest.approx(-3.01, abs=0.1)


def test_sensor_filter_passes_dc_and_starts_settled(rig):
    cfg = rig.sensors["force"]
    chain = SensorChain(cfg, rig.daq_rate_hz)
    out = chain.measure(np.full(50, 5230.0), np.zeros(50))
    # no start-up transient: a bench that has been on a while reads its value at once
    assert np.all(np.abs(out - 5230.0) <= cfg.quantum)


def test_quantisation_to_the_adc_step_and_clipping(rig):
    cfg = rig.sensors["force"]
    # 16 bits over ±49 kN (thesis 3.2 Helios DAQ, 5 t load cell): 98 kN / 65536 = 1.495 N
    assert cfg.quantum == pytest.approx(98e3 / 65536)
    chain = SensorChain(cfg, rig.daq_rate_hz)
    out = chain.measure(np.full(10, 1000.3), np.zeros(10))
    steps = (out - cfg.range_min) / cfg.quantum
    assert np.allclose(steps, np.round(steps))
    over = SensorChain(cfg, rig.daq_rate_hz).measure(np.full(10, 80e3), np.zeros(10))
    assert np.all(over == pytest.approx(cfg.range_max))


def test_calibration_gain_and_offset(rig):
    from dataclasses import replace

    cfg = replace(
        rig.sensors["p_strut"], calibration_gain=1.02, calibration_offset=0.1e6, noise_std=0.0
    )
    out = SensorChain(cfg, rig.daq_rate_hz).measure(np.full(20, 6.5e6), np.zeros(20))
    assert out[-1] == pytest.approx(1.02 * 6.5e6 + 0.1e6, abs=1.02 * cfg.quantum)


def test_noise_std_as_configured(rig):
    b = _bench(rig, seed=11)
    s, _, _ = _run(b, TrajectorySegment(0, 0.0, 0.0, 5.0, 2.0, 0.0, True, False))
    # at rest the reading varies by the configured noise and the ADC's rounding (q²/12)
    for name in ("force", "p_strut", "displacement"):
        cfg = rig.sensors[name]
        expected = math.sqrt(cfg.noise_std**2 + cfg.quantum**2 / 12)
        assert np.std(s[name][200:]) == pytest.approx(expected, rel=0.06), name


def test_missing_sensor_reads_nan(rig, tmp_path):
    text = rig.source_text.replace("[sensors.p_acc2_gas]", "[sensors.p_acc2_gas]\npresent = false")
    path = tmp_path / "rig.toml"
    path.write_text(text)
    from rigctl.rig.config import load_rig as load

    b = _bench(load(path))
    block = b.poll(0.05)
    assert np.isnan(block.samples["p_acc2_gas"]).all()
    assert np.isfinite(block.samples["p_acc2_oil"]).all()


def test_clock_is_integer_ns_at_the_daq_rate(rig, tmp_path):
    # 3 kHz: the period 333 333.3 ns is not an integer; sample k is at floor(k·1e9/3000)
    path = tmp_path / "rig.toml"
    path.write_text(rig.source_text.replace("rate_Hz = 2000.0", "rate_Hz = 3000.0"))
    from rigctl.rig.config import load_rig as load

    b = _bench(load(path))
    t = np.concatenate([b.poll(0.05).samples["daq_time_ns"] for _ in range(20)])
    k = np.arange(t.size)
    assert (t == (k * 1_000_000_000) // 3000).all()


def test_same_seed_same_samples_other_seed_other_noise(rig):
    seg = TrajectorySegment(0, 0.01, 0.05, 5.0, 0.1, 0.3, True, False)
    a, _, _ = _run(_bench(rig, seed=5), seg)
    b, _, _ = _run(_bench(rig, seed=5), seg)
    c, _, _ = _run(_bench(rig, seed=6), seg)
    assert a.tobytes() == b.tobytes()
    assert a.size == c.size
    assert not np.array_equal(a["force"], c["force"])
    # the noise is what differs, not the motion
    assert np.allclose(a["setpoint"], c["setpoint"])


def test_noise_does_not_depend_on_the_block_size(rig):
    seg = TrajectorySegment(0, 0.0, 0.0, 5.0, 0.5, 0.0, True, False)
    a, _, _ = _run(_bench(rig, seed=5, block_s=0.05), seg)
    b, _, _ = _run(_bench(rig, seed=5, block_s=0.013), seg)
    n = min(a.size, b.size)
    # at rest the strut force is constant, so every reading is the same noise draw
    assert np.array_equal(a["p_strut"][:n], b["p_strut"][:n])


def test_action_applied_when_the_setpoint_passes_its_position(rig):
    # without the coil's lag and noise the sample field shows the exact sample of the switch
    seg = TrajectorySegment(
        0, 0.02, 0.05, 5.0, 0.1, 0.2, True, False, (SegmentAction(0.01, 0.8, True, True),)
    )
    s, _, events = _run(_bench(without_effects(rig)), seg)
    switched = np.flatnonzero(s["cvv_current"] == 0.8)
    assert switched.size and (s["valve2"][switched] == 1).all()
    first = switched[0]
    assert s["setpoint"][first] >= 0.01 > s["setpoint"][first - 1]
    assert any(e.kind == "state" and e.data.get("cvv_current_A") == 0.8 for e in events)


def test_valve_fields_are_coil_states(rig):
    # valve 1 normally open: energised to close it; valve 2 normally closed: energised to open
    cases = {
        (True, False): (0, 0),
        (False, False): (1, 0),
        (True, True): (0, 1),
        (False, True): (1, 1),
    }
    for (open1, open2), coils in cases.items():
        s, _, _ = _run(_bench(rig), TrajectorySegment(0, 0.0, 0.0, 5.0, 0.05, 0.0, open1, open2))
        assert (int(s["valve1"][-1]), int(s["valve2"][-1])) == coils


def test_queue_depth_is_enforced(rig):
    b = _bench(rig)
    seg = TrajectorySegment(0, 0.0, 0.0, 5.0, 0.1, 0.0, True, False)
    for _ in range(b.queue_depth):
        b.submit(seg)
    with pytest.raises(RigError, match="queue full"):
        b.submit(seg)


def test_realtime_paces_to_the_wall_clock(rig):
    import time

    b = _bench(rig, realtime=True)
    t0 = time.monotonic()
    n = 0
    while time.monotonic() - t0 < 0.3:
        n += b.poll(0.05).samples.size
    wall = time.monotonic() - t0
    # never ahead of the wall clock, and not far behind it
    assert n <= wall * rig.daq_rate_hz + 1
    assert n >= (wall - 0.1) * rig.daq_rate_hz


def test_safe_state_stops_a_fast_stroke_within_its_braking_distance(rig):
    # from 0.5 m/s at the actuator's 30 m/s² the setpoint stops within v²/2a = 4.2 mm
    b = _bench(rig)
    b.submit(TrajectorySegment(0, 0.08, 0.5, 25.0, 0.0, 0.0, True, False))
    s = np.concatenate([b.poll(0.05).samples for _ in range(2)])  # 100 ms: cruising
    assert np.diff(s["setpoint"][-2:])[0] * rig.daq_rate_hz == pytest.approx(0.5)
    at, v_at = b.actuator_state  # the stop starts where the actuator is, at its speed
    b.safe_state("test")
    after = np.concatenate([b.poll(0.05).samples for _ in range(10)])
    assert v_at == pytest.approx(0.5, rel=1e-3)
    braking = 0.5**2 / (2 * rig.actuator.accel_max_m_s2)
    assert braking == pytest.approx(4.17e-3, abs=1e-5)
    assert after["setpoint"][-1] - at == pytest.approx(braking, abs=0.3e-3)
    # the actuator has come to rest there (within the LVDT's noise)
    assert np.ptp(after["displacement"][-100:]) < 1e-4
    assert after["displacement"][-1] == pytest.approx(after["setpoint"][-1], abs=1e-4)


def test_a_logger_at_500_hz_is_a_rig_and_100_hz_is_refused_with_the_range(rig, tmp_path):
    """Another lab's logger at 500 Hz (``rigctl import`` needs its rig file); below the
    slowest rate the analysis can use, the field, the value and the range are named."""
    from rigctl.errors import ConfigError
    from rigctl.rig.config import DAQ_RATE_MIN_HZ
    from rigctl.rig.config import load_rig as load

    path = tmp_path / "rig.toml"
    # its anti-aliasing filters below its Nyquist frequency (250 Hz), as the rig file demands
    text = re.sub(r"filter_Hz = [\d.]+", "filter_Hz = 200.0", rig.source_text)
    path.write_text(text.replace("rate_Hz = 2000.0", "rate_Hz = 500.0"))
    b = _bench(load(path))
    t = np.concatenate([b.poll(0.05).samples["daq_time_ns"] for _ in range(4)])
    assert (np.diff(t) == 2_000_000).all()
    path.write_text(rig.source_text.replace("rate_Hz = 2000.0", "rate_Hz = 100.0"))
    with pytest.raises(ConfigError) as raised:
        load(path)
    text = str(raised.value)
    assert "rate_Hz" in text and "100" in text and f"{DAQ_RATE_MIN_HZ:g}" in text, text

"""After any abort the actuator is held within its stroke and force rating (property test).

Aborts at random instants of fast strokes near the ends of the stroke, some with a strut
over-pressure excursion beyond the actuator's rating: the setpoint stops at the actuator's
acceleration limit, the actuator follows it and holds; what the strut does is physics. The
actuator's force is checked at every sub-step of the bench loop, not only at the samples.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from rigctl.rig.base import TrajectorySegment
from rigctl.rig.config import load_rig
from rigctl.rig.sim import SimRig

RIG = load_rig()
ACT = RIG.actuator


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.floats(0.05, 1.0),  # velocity of the strokes [m/s]
    st.integers(1, 30),  # abort after this many 50 ms blocks
    st.booleans(),  # with an over-pressure excursion just before the abort
    st.sampled_from([0.0, 1.0]),  # CVV current [A]
)
# pushed back by the excursion while the setpoint runs ahead at 1 m/s: held where it is
@example(1.0, 1, True, 0.0)
def test_abort_holds_the_actuator(v, blocks, excursion, current):
    t_abort = blocks * 0.05
    faults = [f"over-pressure:peak_MPa=45,at_s={max(t_abort - 0.03, 0.0):g}"] if excursion else []
    b = SimRig(RIG, seed=2, faults=faults)
    b.open()
    b.arm()
    for i, target in enumerate((0.09, -0.09, 0.09, -0.09)):
        b.submit(TrajectorySegment(i, target, v, ACT.accel_max_m_s2, 0.0, current, True, False))
    for _ in range(blocks):
        before = b.poll(0.05).samples
    x0 = float(before["displacement"][-1])
    b.safe_state("property test")
    after, f_act = [], []
    for _ in range(30):  # 1.5 s
        after.append(b.poll(0.05).samples)
        f_act.append(b.last_actuator_force_peak)
    s = np.concatenate(after)
    x = s["displacement"]
    # never beyond the stroke, never above the rating
    assert ACT.stroke_min_m - 1e-4 <= x.min() and x.max() <= ACT.stroke_max_m + 1e-4
    assert np.max(np.abs(np.concatenate(f_act))) <= ACT.force_max_N * (1 + 1e-9)
    # it stops within the braking distance v²/2a plus the loop's lag v/K_v (and what an
    # excursion beyond the rating pushes it back), then holds still
    k_v = 2 * np.pi * ACT.servo_bandwidth_hz
    reach = v * v / (2 * ACT.accel_max_m_s2) + v / k_v + (0.01 if excursion else 0.002)
    assert np.max(np.abs(x - x0)) <= reach
    assert np.ptp(x[-200:]) < 2e-4


def test_a_load_cell_reading_above_the_rating_is_the_strut_pushing_the_actuator_back():
    # a 45 MPa excursion at +50 mm puts ~27 kN of strut force on the 25 kN actuator; the
    # run aborts when the load cell passes the force limit, as the runner does
    area = RIG.sim_truth.piston_area_m2
    b = SimRig(RIG, seed=2, faults=["over-pressure:peak_MPa=45,at_s=0.3"])
    b.open()
    b.arm()
    b.submit(TrajectorySegment(0, 0.05, 0.3, ACT.accel_max_m_s2, 0.0, 1.0, True, False))
    blocks, f_act, aborted = [], [], False
    for _ in range(30):  # 1.5 s
        samples = b.poll(0.05).samples
        blocks.append(samples)
        f_act.append(b.last_actuator_force_peak)
        if not aborted and np.abs(samples["force"]).max() > RIG.limits.force_max_N:
            b.safe_state("force limit")
            aborted = True
    assert aborted
    s = np.concatenate(blocks)
    f = np.concatenate(f_act)
    x = s["displacement"]
    # the load cell reads more than the actuator can push: it is the strut's force, the
    # pressure behind the piston times the piston area (another sensor and the rig file)
    i_peak = int(np.argmax(s["force"]))
    assert s["force"][i_peak] > 1.05 * ACT.force_max_N
    assert s["force"][i_peak] == pytest.approx(s["p_strut"].max() * area, rel=0.03)
    # the actuator's own force reaches its rating and stays within it at every sub-step ...
    assert np.abs(f).max() <= ACT.force_max_N * (1 + 1e-9)
    assert np.abs(f).max() >= ACT.force_max_N * (1 - 1e-6)
    # ... so the strut pushes it back into rebound (a servo without a force limit would hold
    # +50 mm to within a few µm), within its stroke, and then it holds
    x_before = x[599]  # the sample before the excursion (0.3 s after arming)
    assert x_before - x[i_peak] > 0.5e-3
    assert ACT.stroke_min_m <= x.min() and x.max() <= ACT.stroke_max_m
    assert np.ptp(x[-200:]) < 2e-4

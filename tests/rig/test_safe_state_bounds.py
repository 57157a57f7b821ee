"""After any abort the actuator is held within its stroke and force rating (property test).

Aborts at random instants of fast strokes near the ends of the stroke, some with a strut
over-pressure excursion beyond the actuator's rating: the setpoint stops at the actuator's
acceleration limit, the actuator follows it and holds; what the strut does is physics.
"""

from __future__ import annotations

import numpy as np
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
        f_act.append(b.last_actuator_force)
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

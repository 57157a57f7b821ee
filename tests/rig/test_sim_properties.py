"""Invariants of the simulated bench's interpolator and of the runner's limit check (hypothesis)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rigctl.procedure.runner import LimitMonitor
from rigctl.recording.schema import PRESSURE_FIELDS, SAMPLE_DTYPE
from rigctl.rig.base import TrajectorySegment
from rigctl.rig.config import load_rig
from rigctl.rig.sim import SimRig
from rigctl.rig.trajectory import profile
from tests.helpers.rigs import without_effects
from tests.helpers.strut import LinearStrut
from tests.rig.backend_contract import collect, ended

RIG = load_rig()
#: the interpolator's current switches, seen exactly: no coil lag or monitor noise
RIG_EXACT = without_effects(RIG)

segments = st.lists(
    st.tuples(
        st.floats(-0.05, 0.05),  # target [m]
        st.floats(0.01, 0.5),  # velocity [m/s]
        st.floats(1.0, 30.0),  # acceleration [m/s²]
        st.floats(0.0, 0.05),  # dwell [s]
        st.sampled_from([0.0, 0.3, 1.5]),  # CVV current [A]
    ),
    min_size=1,
    max_size=4,
)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(segments, st.sampled_from([0.005, 0.02, 0.05]))
def test_interpolator_executes_segments_back_to_back(specs, block_s):
    bench = SimRig(RIG_EXACT, seed=0, block_s=block_s, model=LinearStrut())
    bench.open()
    bench.arm()
    segs = [
        TrajectorySegment(i, x, v, a, d, c, True, False) for i, (x, v, a, d, c) in enumerate(specs)
    ]
    for s in segs:
        bench.submit(s)
    samples, _, events = collect(bench, ended(segs[-1].index), max_polls=20_000)
    marks = [e for e in events if e.kind in ("segment_start", "segment_end")]
    # start i, end i, start i+1, ... with end i at the same instant as start i+1
    assert [(e.kind, e.data["index"]) for e in marks] == [
        (k, i) for i in range(len(segs)) for k in ("segment_start", "segment_end")
    ]
    for a, b in zip(marks[1:-1:2], marks[2::2], strict=True):
        assert a.daq_time_ns == b.daq_time_ns
    x0 = 0.0
    t = samples["daq_time_ns"]
    for seg, start, end in zip(segs, marks[0::2], marks[1::2], strict=True):
        prof = profile(x0, seg)
        n = math.ceil(prof.duration * RIG.daq_rate_hz - 1e-9)
        assert (end.daq_time_ns - start.daq_time_ns) == round(n * 1e9 / RIG.daq_rate_hz)
        inside = (t >= start.daq_time_ns) & (t < end.daq_time_ns)
        sp = samples["setpoint"][inside]
        if sp.size:
            # the setpoint stays between the segment's ends (a trapezoid never overshoots)
            lo, hi = sorted((x0, seg.target_m))
            assert sp.min() >= lo - 1e-12 and sp.max() <= hi + 1e-12
            assert np.all(samples["cvv_current"][inside] == seg.cvv_current_A)
        x0 = seg.target_m
    # a segment's samples are [start, end): the last one can sit a hair before the target;
    # from the end on the bench holds the target exactly
    after = bench.poll(0.05).samples
    assert np.all(after["setpoint"] == x0)
    assert (np.diff(samples["seq"].astype(np.int64)) == 1).all()


@settings(max_examples=60, deadline=None)
@given(
    st.integers(1, 60),
    st.sampled_from(["force", "displacement", "cvv_current", *PRESSURE_FIELDS]),
    st.floats(0.5, 1.5),
    st.integers(0, 59),
)
def test_limit_monitor_trips_exactly_when_a_sample_is_beyond_a_limit(n, field, scale, where):
    lim = RIG.limits
    block = np.zeros(n, SAMPLE_DTYPE)
    block["daq_time_ns"] = np.arange(n) * 500_000
    for name in PRESSURE_FIELDS:
        block[name] = 6.5e6
    limit = {
        "force": lim.force_max_N,
        "displacement": lim.displacement_max_m,
        "cvv_current": lim.cvv_current_max_A,
    }.get(field, lim.pressure_max_Pa)
    value = scale * limit
    if field == "displacement":
        # held there from the first sample: a jump would (rightly) trip the velocity limit
        i = 0
        block["displacement"] = value
    else:
        i = where % n
        block[field][i] = value
    mon = LimitMonitor(lim, RIG.daq_rate_hz)
    v = mon.check(block)
    if value > limit:
        assert v is not None
        assert v.daq_time_ns == block["daq_time_ns"][i]
    else:
        assert v is None

"""The contract every bench backend keeps (``rigctl.rig.base.RigBackend``), as a reusable suite.

Use it by subclassing ``BackendContract`` in a test module and providing the ``make_backend``
fixture: a callable returning a *new, unopened* backend for the packaged prototype rig::

    class TestMyBackend(BackendContract):
        @pytest.fixture
        def make_backend(self):
            def make():
                return MyRig(load_rig(), ...)
            return make

A backend from another package is tested the same way, made through the registry that finds
it by its entry point (``open_backend("mybench", load_rig(), BackendOptions(...))``; see
``docs/backends.md`` and ``tests/rig/test_example_backend.py``).

The suite only uses the public interface, with short segments (a few hundred ms of DAQ time),
so it runs in seconds against the simulated bench and against the CAN backend on a virtual bus.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
import pytest

from rigctl.errors import RigError
from rigctl.recording.schema import SAMPLE_DTYPE
from rigctl.rig.base import RigBackend, RigEvent, TelemetryBlock, TrajectorySegment

#: two short moves: 5 mm out at 50 mm/s and back, 2 m/s² at the ends, short dwells
SEGMENTS = (
    TrajectorySegment(0, 0.005, 0.05, 2.0, 0.05, 0.2, True, False),
    TrajectorySegment(1, 0.0, 0.05, 2.0, 0.05, 0.0, True, True),
)
#: generous bound on polls, so that a broken backend fails instead of hanging
MAX_POLLS = 400


def collect(
    backend: RigBackend,
    until: Callable[[list[RigEvent]], bool],
    *,
    max_polls: int = MAX_POLLS,
    timeout_s: float = 0.05,
) -> tuple[np.ndarray, np.ndarray, list[RigEvent]]:
    """Poll until ``until(events so far)``; all samples, host times and events."""
    blocks: list[TelemetryBlock] = []
    events: list[RigEvent] = []
    for _ in range(max_polls):
        block = backend.poll(timeout_s)
        blocks.append(block)
        events.extend(block.events)
        if until(events):
            break
    else:
        pytest.fail(f"condition not reached in {max_polls} polls; events: {events}")
    samples = np.concatenate([b.samples for b in blocks]) if blocks else np.zeros(0, SAMPLE_DTYPE)
    host = np.concatenate([b.host_time_ns for b in blocks]) if blocks else np.zeros(0, np.int64)
    return samples, host, events


def ended(index: int) -> Callable[[list[RigEvent]], bool]:
    return lambda events: any(
        e.kind == "segment_end" and e.data.get("index") == index for e in events
    )


def run_segments(backend: RigBackend) -> tuple[np.ndarray, np.ndarray, list[RigEvent]]:
    """The two SEGMENTS run to completion on an open backend: (samples, host times, events)."""
    backend.arm()
    for seg in SEGMENTS:
        backend.submit(seg)
    return collect(backend, ended(SEGMENTS[-1].index))


#: the finished run of each contract class, made by its first test that reads one
_FINISHED: dict[type, tuple[RigBackend, np.ndarray, np.ndarray, list[RigEvent]]] = {}


class BackendContract:
    """Tests any ``RigBackend`` must pass. Subclasses provide ``make_backend``."""

    @pytest.fixture
    def make_backend(self) -> Callable[[], RigBackend]:  # pragma: no cover - overridden
        raise NotImplementedError

    @pytest.fixture
    def backend(self, make_backend: Callable[[], RigBackend]):
        b = make_backend()
        b.open()
        try:
            yield b
        finally:
            b.safe_state("test over")
            b.close()

    @pytest.fixture
    def run(self, backend: RigBackend):
        """The two SEGMENTS run to completion: (backend, samples, host times, events); the
        backend still open, for a test that goes on with it."""
        return (backend, *run_segments(backend))

    @pytest.fixture
    def finished(self, request: pytest.FixtureRequest, make_backend: Callable[[], RigBackend]):
        """``run`` for the tests that only read what it recorded, made once per class on a new
        backend that is closed since (its ``config`` still says how it was set up): each run of
        a real-time backend is a second or more of bench time, seven times over otherwise."""
        if request.cls not in _FINISHED:
            b = make_backend()
            b.open()
            try:
                _FINISHED[request.cls] = (b, *run_segments(b))
            finally:
                b.safe_state("test over")
                b.close()
        return _FINISHED[request.cls]

    # --- lifecycle -------------------------------------------------------------------------

    def test_name_and_info(self, make_backend):
        b = make_backend()
        assert b.name
        assert b.queue_depth >= 1
        b.open()
        try:
            info = b.info()
            assert info["backend"] == b.name
            assert all(isinstance(k, str) and isinstance(v, str) for k, v in info.items())
        finally:
            b.close()

    def test_close_is_idempotent_and_context_manager_safe_states(self, make_backend):
        with make_backend() as b:
            b.arm()
        b.close()  # a second close must not raise

    def test_safe_state_is_idempotent_and_never_raises(self, make_backend):
        b = make_backend()
        b.open()
        b.safe_state("before arming")
        b.arm()
        b.safe_state("first")
        b.safe_state("second")
        b.close()
        b.safe_state("after close")  # the link is gone: still no exception

    def test_poll_after_close_raises_rig_error(self, make_backend):
        b = make_backend()
        b.open()
        b.close()
        with pytest.raises(RigError):
            b.poll(0.01)

    def test_submit_to_unarmed_bench_is_refused(self, backend):
        with pytest.raises(RigError):
            backend.submit(SEGMENTS[0])

    def test_poll_returns_within_its_timeout(self, backend):
        backend.arm()
        t0 = time.monotonic()
        block = backend.poll(0.02)
        assert time.monotonic() - t0 < 2.0
        assert block.samples.dtype == SAMPLE_DTYPE

    # --- segments --------------------------------------------------------------------------

    def test_segment_events_in_order(self, finished):
        _, _, _, events = finished
        marks = [
            (e.kind, e.data["index"]) for e in events if e.kind in ("segment_start", "segment_end")
        ]
        assert marks == [
            ("segment_start", 0),
            ("segment_end", 0),
            ("segment_start", 1),
            ("segment_end", 1),
        ]
        times = [e.daq_time_ns for e in events if e.kind in ("segment_start", "segment_end")]
        assert times == sorted(times)

    def test_segment_duration_matches_the_profile(self, finished):
        from rigctl.rig.trajectory import profile

        backend, _, _, events = finished
        start = {e.data["index"]: e.daq_time_ns for e in events if e.kind == "segment_start"}
        end = {e.data["index"]: e.daq_time_ns for e in events if e.kind == "segment_end"}
        expected = profile(0.0, SEGMENTS[0]).duration
        period = 1.0 / backend.config.daq_rate_hz
        measured = (end[0] - start[0]) * 1e-9
        assert abs(measured - expected) <= 2 * period

    def test_setpoint_reaches_each_target(self, finished):
        _, samples, _, events = finished
        end0 = next(e.daq_time_ns for e in events if e.kind == "segment_end")
        before = samples[samples["daq_time_ns"] < end0]
        assert before["setpoint"][-1] == pytest.approx(SEGMENTS[0].target_m, abs=1e-6)
        assert samples["setpoint"][-1] == pytest.approx(SEGMENTS[1].target_m, abs=1e-6)
        # the actuator follows: it has been within 1 mm of the 5 mm target
        assert np.nanmax(samples["displacement"]) == pytest.approx(0.005, abs=1e-3)

    def test_commands_appear_in_samples(self, finished):
        _, samples, _, events = finished
        start1 = next(
            e.daq_time_ns for e in events if e.kind == "segment_start" and e.data["index"] == 1
        )
        seg0 = samples[samples["daq_time_ns"] < start1]
        seg1 = samples[samples["daq_time_ns"] >= start1]
        # the samples carry the measured coil current: it settles at the command (a real
        # coil lags it by L/R, ~14 ms on the packaged rig, so only the segments' ends are held)
        assert np.allclose(seg0["cvv_current"][-10:], 0.2, atol=0.01)
        assert np.allclose(seg1["cvv_current"][-10:], 0.0, atol=0.01)
        # coil states: accumulator 2 connected = valve 2 energised
        assert (seg1["valve2"] == 1).all()
        assert (seg0["valve2"][-10:] == 0).all()

    # --- samples ---------------------------------------------------------------------------

    def test_samples_layout(self, finished):
        _, samples, host, _ = finished
        assert samples.dtype == SAMPLE_DTYPE
        assert host.shape == samples.shape
        assert host.dtype == np.int64

    def test_seq_and_time_monotonic_at_the_daq_rate(self, finished):
        backend, samples, _, _ = finished
        seq = samples["seq"].astype(np.int64)
        assert (np.diff(seq) == 1).all()  # no faults injected: nothing lost, nothing repeated
        t = samples["daq_time_ns"]
        dt = np.diff(t)
        period_ns = 1e9 / backend.config.daq_rate_hz
        assert (dt > 0).all()
        assert np.abs(dt - period_ns).max() <= 1.0  # integer ns, rounding only

    def test_no_samples_invented(self, finished):
        # every sample has its own seq, and there are never more samples than seq values
        _, samples, _, _ = finished
        seq = samples["seq"].astype(np.int64)
        assert np.unique(seq).size == seq.size
        assert seq.size <= seq[-1] - seq[0] + 1

    def test_safe_state_holds_actuator_and_de_energises(self, run):
        backend = run[0]
        backend.submit(TrajectorySegment(2, 0.02, 0.1, 2.0, 0.0, 0.5, False, True))
        collect(backend, lambda ev: any(e.kind == "segment_start" for e in ev))
        moving, _, _ = collect(backend, lambda ev: True)
        backend.safe_state("contract test")
        after: list[np.ndarray] = []
        for _ in range(40):  # about a second of DAQ time at most
            block = backend.poll(0.05)
            after.append(block.samples)
        s = np.concatenate(after)
        assert s.size > 0  # the DAQ keeps streaming in the safe state
        tail = s[-max(s.size // 4, 1) :]
        # the measured coil current (monitor noise on the simulated bench)
        assert np.allclose(tail["cvv_current"], 0.0, atol=0.01)
        assert (tail["valve1"] == 0).all() and (tail["valve2"] == 0).all()
        # the setpoint has stopped
        assert np.ptp(tail["setpoint"]) < 1e-6
        # and it stopped near where the actuator was, not back at a target
        assert abs(tail["setpoint"][-1] - moving["setpoint"][-1]) < 0.01
        with pytest.raises(RigError):
            backend.submit(TrajectorySegment(3, 0.0, 0.1, 2.0, 0.0, 0.0, True, False))

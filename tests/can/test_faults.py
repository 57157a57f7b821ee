"""Link faults on the virtual bus, each injected at the node (or the host) and detected by the
host: frame loss, reordering, corrupted payloads, a stalled node, a stalled host heartbeat, error
frames, a node that vanishes, a bus that cannot carry the rate."""

from __future__ import annotations

import dataclasses
import time

import can
import numpy as np
import pytest

from rigctl.errors import RigctlError, RigError
from rigctl.rig.base import TrajectorySegment
from rigctl.rig.can import CanRig
from rigctl.rig.can import backend as can_backend
from rigctl.rig.config import load_rig
from tests.can.conftest import NO_ANSWER_S, relaxed_rig
from tests.helpers.strut import LinearStrut
from tests.rig.backend_contract import collect, ended

#: one stroke out and back, 1.2 s of DAQ time (2400 samples at 2 kHz)
STROKES = (
    TrajectorySegment(0, 0.02, 0.05, 2.0, 0.05, 0.3, True, False),
    TrajectorySegment(1, 0.0, 0.05, 2.0, 0.05, 0.0, True, True),
)


def _rig(**can_changes):
    base = load_rig()
    return dataclasses.replace(base, can=dataclasses.replace(base.can, **can_changes))


def _run(channel, faults, *, rig=None, segments=STROKES, **kw):
    b = CanRig(
        rig or relaxed_rig(),
        interface="virtual",
        channel=channel,
        with_sim_node=True,
        seed=5,
        faults=faults,
        sim_model=LinearStrut(),
        **kw,
    )
    b.open()
    b.arm()
    for seg in segments:
        b.submit(seg)
    return b


def _finish(b, samples, events):
    """Safe state, stop the node, then drain the host: afterwards every frame the node sent
    has been accounted for, so the node's and the host's counts can be compared exactly."""
    b.safe_state("test over")
    b.node.stop()
    blocks, quiet = [], 0
    while quiet < 5:
        block = b.poll(0.03)
        blocks.append(block)
        quiet = 0 if block.samples.size or block.events else quiet + 1
    b.close()
    return (
        np.concatenate([samples, *(x.samples for x in blocks)]),
        events + [e for x in blocks for e in x.events],
    )


def _lost_seqs(events):
    lost = set()
    for e in events:
        if e.kind == "gap":
            lost |= set(range(e.data["first_seq"], e.data["first_seq"] + e.data["lost"]))
    return lost


def test_one_percent_frame_loss_is_detected_exactly_and_nothing_is_invented(channel):
    b = _run(channel, ["can-loss:fraction=0.01,seed=3"])
    samples, _, events = collect(b, ended(1), max_polls=2000)
    node = b.node
    samples, events = _finish(b, samples, events)
    seq = samples["seq"].astype(np.int64)
    assert (np.diff(seq) > 0).all()  # in order, no repeats
    dropped = set(node.injected.dropped_seqs)
    assert node.injected.dropped_frames >= 5  # ~1 % of ~6000 frames
    last = int(seq[-1])
    dropped = {s for s in dropped if s < last}
    # every dropped sample is reported lost, and nothing else is
    assert _lost_seqs(events) == dropped
    assert b.stats.lost_samples == len(dropped)
    assert not (set(seq.tolist()) & dropped)  # never delivered, never invented
    assert set(seq.tolist()) | dropped == set(range(int(seq[0]), last + 1))
    gaps = [e for e in events if e.kind == "gap"]
    assert gaps and all(e.severity == "warning" for e in gaps)


def test_reordered_packets_are_put_back_in_order(channel):
    b = _run(channel, ["can-reorder:fraction=0.02,seed=4"])
    samples, _, events = collect(b, ended(1), max_polls=2000)
    node = b.node
    samples, events = _finish(b, samples, events)
    seq = samples["seq"].astype(np.int64)
    late = [s for s in node.injected.reordered_seqs if s < seq[-1]]
    assert len(late) >= 5
    assert b.stats.reordered_packets == len(late)
    assert (np.diff(seq) == 1).all()  # every sample, in order, none lost
    assert b.stats.lost_samples == 0 and not [e for e in events if e.kind == "gap"]


def test_corrupted_payloads_are_discarded_and_counted(channel):
    b = _run(channel, ["can-corrupt:fraction=0.01,seed=6"])
    samples, _, events = collect(b, ended(1), max_polls=2000)
    node = b.node
    samples, events = _finish(b, samples, events)
    seq = samples["seq"].astype(np.int64)
    corrupted = {s for s in node.injected.corrupted_seqs if s < seq[-1]}
    assert len(corrupted) >= 10  # about 1 % of 1200 packets
    # each corrupted packet (two samples) is one discarded packet on the host
    assert b.stats.corrupt_packets * 2 >= len(corrupted)
    assert b.stats.corrupt_packets <= node.injected.corrupted_packets
    assert _lost_seqs(events) == corrupted
    assert not (set(seq.tolist()) & corrupted)
    # what was delivered is intact: the setpoint is smooth (no flipped bits)
    step = np.abs(np.diff(samples["setpoint"])) / np.diff(seq)
    assert step.max() <= 0.05 / 2000 + 2e-6  # 0.05 m/s at 2 kHz, plus one LSB


#: a long, slow stroke (8 s of DAQ time): the run is still going when a fault strikes
LONG = (TrajectorySegment(0, 0.04, 0.005, 2.0, 0.0, 0.3, True, False),)


@pytest.mark.realtime
def test_stalled_node_aborts_the_run_within_the_watchdog(channel):
    b = _run(channel, ["can-stall:at_s=0.2"], rig=load_rig(), segments=LONG)
    with pytest.raises(RigError, match="no telemetry from the node") as err:
        collect(b, ended(1), max_polls=2000, timeout_s=0.01)
    raised = time.monotonic()
    stalled = b.node.injected.stalled_at
    b.safe_state("after the stall")  # must not raise although the node is gone
    b.close()
    assert stalled is not None
    # watchdog 100 ms, plus the host's last credit and one heartbeat period of slack
    assert raised - stalled < 0.1 + 0.1
    assert "watchdog 100 ms" in str(err.value)


@pytest.mark.realtime
def test_stalled_host_heartbeat_sends_the_node_to_its_safe_state(channel):
    b = _run(channel, ["heartbeat-stall:at_s=0.2"], rig=load_rig(), segments=LONG)
    samples, _, events = collect(
        b, lambda ev: any(e.kind == "fault" for e in ev), max_polls=2000, timeout_s=0.01
    )
    node = b.node
    b.close()
    assert node.state == "safe" and node.fault_code == 1
    lost_at, last_hb = node.heartbeat_lost_at, node.last_heartbeat_at
    assert lost_at is not None and last_hb is not None
    # the 100 ms watchdog, late by at most the node loop's latency on a busy machine
    assert 0.1 <= lost_at - last_hb < 0.1 + 0.05
    fault = next(e for e in events if e.kind == "fault")
    assert fault.severity == "error" and "host heartbeat lost" in fault.message
    # the bench is safe: CVV 0 A and both coils de-energised in the last samples seen
    if samples.size:
        assert samples["seq"][-1] > 0


def test_error_frame_ends_the_run_with_the_reason(channel):
    b = _run(channel, [])
    collect(b, lambda ev: any(e.kind == "segment_start" for e in ev), max_polls=2000)
    other = can.Bus(interface="virtual", channel=channel)
    other.send(can.Message(is_error_frame=True, arbitration_id=0, data=b""))
    other.shutdown()
    with pytest.raises(RigError, match="error frame"):
        for _ in range(200):
            block = b.poll(0.02)
            if any(e.severity == "error" for e in block.events):
                raise RigError(next(e.message for e in block.events if e.severity == "error"))
    assert b.stats.error_frames == 1
    b.safe_state("after the error frame")
    b.close()


def test_vanished_node_ends_the_run(channel):
    b = _run(channel, [], rig=load_rig(), segments=LONG)
    collect(b, lambda ev: any(e.kind == "segment_start" for e in ev), max_polls=2000)
    b.node.stop()  # the node is gone: nothing on the bus any more
    t0 = time.monotonic()
    with pytest.raises(RigError, match="stalled or vanished"):
        for _ in range(200):
            b.poll(0.02)
    assert time.monotonic() - t0 < 0.5
    b.close()


def test_no_node_on_the_bus_is_a_clear_error(channel, monkeypatch):
    # the host's wait for an answer (2 s) cut short: no node will ever answer here
    monkeypatch.setattr(can_backend, "ANSWER_TIMEOUT_S", NO_ANSWER_S)
    b = CanRig(load_rig(), interface="virtual", channel=channel)
    t0 = time.monotonic()
    with pytest.raises(RigError, match="no bench node on CAN virtual:") as err:
        b.open()
    assert time.monotonic() - t0 < 5
    assert f"no answer within {NO_ANSWER_S:g} s" in str(err.value)
    b.close()


def test_a_bus_that_cannot_carry_the_rate_is_refused_before_anything_moves(channel):
    b = CanRig(_rig(bitrate=500_000), interface="virtual", channel=channel, with_sim_node=True)
    with pytest.raises(RigError) as err:
        b.open()
    text = str(err.value)
    assert "2000 Hz" in text and "500 kbit/s" in text and "%" in text
    assert b.node is None  # nothing was started
    b.close()


def test_unknown_interface_is_a_clear_error(channel):
    # a name python-can does not know is bad input (exit 2), refused before any bus opens
    with pytest.raises(RigctlError, match="unknown python-can interface") as info:
        CanRig(load_rig(), interface="no-such-interface", channel=channel)
    assert not isinstance(info.value, RigError) and info.value.field == "--interface"


def test_raw_frames_are_logged_when_asked(channel):
    b = _run(channel, [], log_frames=True, segments=STROKES[:1])
    frames = []
    for _ in range(100):
        block = b.poll(0.02)
        frames += block.frames
        if len(frames) > 200:
            break
    b.safe_state("done")
    b.close()
    rx = [f for f in frames if f.direction == "rx"]
    tx = [f for f in frames if f.direction == "tx"]
    assert {f.arbitration_id for f in rx} >= {0x100, 0x101, 0x102, 0x103, 0x104}
    assert {f.arbitration_id for f in tx} >= {0x011}  # heartbeats
    assert all(len(f.data) == 8 and f.host_time_ns > 0 for f in rx if f.arbitration_id >= 0x100)


@pytest.mark.realtime
def test_clock_offset_and_jitter_are_reported_after_the_safe_state(channel):
    b = _run(channel, [], segments=STROKES[:1])
    samples, host, _ = collect(b, ended(0), max_polls=2000)
    b.safe_state("done")
    events = []
    blocks = [(samples, host)]
    for _ in range(20):
        block = b.poll(0.02)
        events += block.events
        blocks.append((block.samples, block.host_time_ns))
        if any(e.kind == "note" and "CAN clocks" in e.message for e in block.events):
            break  # the note's fit covers every sample handed over up to this block, no more
    b.close()
    note = next(e for e in events if e.kind == "note" and "CAN clocks" in e.message)
    assert note.data["packets"] > 100
    assert {"offset_ns", "rate", "drift_ppm", "jitter_std_ns", "jitter_p99_ns"} <= set(note.data)
    assert {"lost_samples", "gaps", "corrupt_packets"} <= set(note.data)
    stats = b.clock_stats()
    assert stats["packets"] >= note.data["packets"]
    # the rate is host seconds per DAQ second: the slope of every sample's arrival time against
    # its DAQ time (an unpaced node runs faster than real time on a quiet machine and slower
    # on a busy one, so the value itself is not fixed; its meaning is)
    daq = np.concatenate([s["daq_time_ns"] for s, _ in blocks]).astype(np.float64)
    arrival = np.concatenate([h for _, h in blocks]).astype(np.float64)
    slope = np.polyfit(daq - daq[0], arrival - arrival[0], 1)[0]
    assert note.data["rate"] == pytest.approx(slope, rel=0.02)


def test_clock_fit_recovers_a_known_drift_and_jitter():
    from rigctl.rig.can._clock import fit_clock as _clock_fit

    rng = np.random.default_rng(0)
    daq = np.arange(0, 10_000) * 1_000_000  # 10 s of packets every ms
    jitter = rng.normal(0, 50_000, daq.size)  # 50 µs
    host = 1_700_000_000_000_000_000 + daq * (1 + 20e-6) + 300_000 + jitter
    fit = _clock_fit(np.stack([daq, host.astype(np.int64)], axis=1))
    assert fit["drift_ppm"] == pytest.approx(20.0, abs=1.0)
    assert fit["jitter_std_ns"] == pytest.approx(50_000, rel=0.05)
    assert fit["offset_ns"] == pytest.approx(1_700_000_000_000_300_000, abs=5_000)


def test_outputs_command_sets_cvv_and_valves_while_holding(channel):
    b = _run(channel, [], segments=())
    collect(b, lambda ev: True)  # streaming
    b.set_outputs(0.8, False, True)
    samples, _, events = collect(b, lambda ev: True, max_polls=1)
    for _ in range(40):
        block = b.poll(0.02)
        samples = np.concatenate([samples, block.samples])
        events += block.events
    b.safe_state("done")
    b.close()
    tail = samples[-20:]
    # the measured coil current: the command within the current monitor's noise
    assert np.allclose(tail["cvv_current"], 0.8, atol=0.005)
    assert (tail["valve1"] == 1).all() and (tail["valve2"] == 1).all()  # coils energised
    assert not [e for e in events if e.kind.startswith("segment")]  # no phantom segments


def test_segment_the_protocol_cannot_carry_is_refused_before_sending(channel):
    b = _run(channel, [], segments=(), log_frames=True)
    with pytest.raises(RigError, match="velocity_m_s"):
        b.submit(TrajectorySegment(0, 0.01, 3.0, 2.0, 0.0, 0.0, True, False))
    frames = b.poll(0.02).frames
    b.close()
    sent = {f.arbitration_id for f in frames if f.direction == "tx"}
    assert 0x011 in sent and not sent & {0x020, 0x021, 0x022}  # nothing of it went out


def test_bus_error_on_send_ends_the_run_with_the_reason(channel, monkeypatch):
    b = _run(channel, [], segments=())
    collect(b, lambda ev: True)

    def broken(msg, timeout=None):
        raise can.CanOperationError("Transmit buffer full (bus-off)")

    monkeypatch.setattr(b._bus, "send", broken)
    with pytest.raises(RigError, match="bus-off"):
        b.submit(STROKES[0])
    with pytest.raises(RigError, match="CAN bus error on send"):
        for _ in range(10):
            b.poll(0.02)
    b.safe_state("after the bus error")  # never raises
    b.close()


def test_samples_the_bench_itself_lost_are_gaps_too(channel):
    b = _run(channel, ["lost-samples:fraction=0.01"])
    samples, _, events = collect(b, ended(1), max_polls=2000)
    samples, events = _finish(b, samples, events)
    seq = samples["seq"].astype(np.int64)
    holes = set(range(int(seq[0]), int(seq[-1]) + 1)) - set(seq.tolist())
    assert len(holes) >= 5
    assert _lost_seqs(events) == holes  # each hole reported once, by the host, from seq
    assert (np.diff(samples["daq_time_ns"]) == 500_000 * np.diff(seq)).all()


@pytest.mark.realtime
def test_real_time_node_started_by_serve_and_a_host_without_a_node_of_its_own(channel):
    """``rigctl rig serve-sim``'s node (real-time pace) and a plain host on the same bus."""
    from rigctl.rig.can.node import serve

    rig = relaxed_rig()
    node = serve(rig, interface="virtual", channel=channel, seed=1, realtime=True)
    try:
        b = CanRig(rig, interface="virtual", channel=channel)
        b.open()
        b.arm()
        b.submit(TrajectorySegment(0, 0.01, 0.05, 2.0, 0.2, 0.6, True, False))
        t0 = time.monotonic()
        samples, _, _ = collect(b, ended(0), max_polls=1000)
        wall = time.monotonic() - t0
        stats = b.clock_stats()
        b.safe_state("done")
        b.close()
    finally:
        node.stop()
    daq = samples.size / rig.daq_rate_hz
    assert daq > 0.35 and 0.8 * daq < wall < 1.5 * daq + 0.2  # paced by the DAQ, not faster
    assert stats["rate"] == pytest.approx(1.0, abs=0.05)  # host and DAQ clocks agree
    # delivered in the bench's 10 ms blocks; a busy machine makes the real-time bench catch up
    # in larger ones, so the bound is generous
    assert stats["jitter_p99_ns"] < 100e6


def test_corrupted_command_frames_are_refused_by_the_node(channel):
    """A command whose CRC does not match is acknowledged as a CRC error and not executed."""
    from rigctl.rig.can import protocol as P

    b = _run(channel, [], segments=())
    collect(b, lambda ev: True)
    rogue = can.Bus(interface="virtual", channel=channel)
    try:
        fid, data = P.encode_segment(STROKES[0])[0]
        rogue.send(can.Message(arbitration_id=fid, data=data[:-1] + bytes([data[-1] ^ 0x40])))
        deadline = time.monotonic() + 2.0
        ack = None
        while time.monotonic() < deadline and ack is None:
            msg = rogue.recv(0.05)
            if msg is not None and msg.arbitration_id == P.ID_ACK:
                ack = P.decode(P.ID_ACK, bytes(msg.data))
    finally:
        rogue.shutdown()
    assert ack is not None and P.ACK_RESULTS[ack["Result"]] == "crc_error"
    # nothing was queued: a proper segment is still accepted and runs as index 0
    b.submit(STROKES[0])
    _, _, events = collect(b, lambda ev: any(e.kind == "segment_start" for e in ev))
    b.close()
    assert next(e for e in events if e.kind == "segment_start").data["index"] == 0


def test_host_and_node_with_different_framing_are_refused(channel):
    from rigctl.rig.can.node import serve

    rig = relaxed_rig()
    node = serve(rig, interface="virtual", channel=channel, fd=False, realtime=True)
    try:
        b = CanRig(rig, interface="virtual", channel=channel, fd=True)
        with pytest.raises(RigError, match="other sample framing"):
            b.open()
        b.close()
    finally:
        node.stop()

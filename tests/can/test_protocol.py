"""Encoding and decoding: every message round-trips within one LSB; sample packets carry every
field; corruption and missing frames are detected, never repaired."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rigctl.recording.schema import SAMPLE_DTYPE, empty_samples
from rigctl.rig.base import SegmentAction, TrajectorySegment
from rigctl.rig.can import protocol as P


def test_crc8_check_value():
    # CRC-8/SAE-J1850 catalogue check value (reveng.sourceforge.io, "CRC-8/SAE-J1850")
    assert P.crc8(b"123456789") == 0x4B


MESSAGES = [c for c in P.codecs().values()]


@pytest.mark.parametrize("c", MESSAGES, ids=lambda c: c.name)
@settings(max_examples=40, deadline=None)
@given(data=st.data())
def test_every_message_round_trips_within_one_lsb(c, data):
    values: dict[str, float] = {}
    for s in c.message.signals:
        if s.name == "Crc":
            continue
        values[s.name] = data.draw(
            st.floats(float(s.minimum), float(s.maximum), allow_nan=False), label=s.name
        )
    decoded = c.decode(c.encode(values))
    for name, v in values.items():
        assert abs(decoded[name] - v) <= c.info[name].scale * 0.5 + 1e-9 * max(1.0, abs(v)), name


def _block(n: int, rng: np.random.Generator, seq0: int = 0) -> np.ndarray:
    b = empty_samples(n)
    b["seq"] = np.arange(seq0, seq0 + n, dtype=np.int64) & 0xFFFFFFFF
    b["displacement"] = rng.uniform(-0.12, 0.12, n)
    b["setpoint"] = rng.uniform(-0.12, 0.12, n)
    b["force"] = rng.uniform(-49e3, 49e3, n)
    for f in ("p_strut", "p_acc1_oil", "p_acc1_gas", "p_acc2_oil", "p_acc2_gas"):
        b[f] = rng.uniform(-0.5e6, 50e6, n)
    b["cvv_current"] = rng.uniform(0, 1.5, n)
    b["valve1"] = rng.integers(0, 2, n)
    b["valve2"] = rng.integers(0, 2, n)
    b["flags"] = rng.integers(0, 16, n)
    return b


def _decode_all(packets, fd: bool) -> tuple[list[P.SamplePacket], P.SampleAssembler]:
    asm = P.SampleAssembler()
    out = []
    for frames in packets:
        for fid, data in frames:
            assert len(data) == (64 if fd else 8)
            got = asm.feed(fid, data, 0)
            if got is not None:
                out.append(got)
    return out, asm


@pytest.mark.parametrize("fd", [False, True], ids=["classic", "fd"])
@pytest.mark.parametrize("n", [1, 2, 3, 7, 100])
def test_sample_packets_round_trip_within_half_an_lsb(fd, n):
    rng = np.random.default_rng(n)
    block = _block(n, rng, seq0=40_000)
    block["p_acc2_gas"][n // 2] = np.nan  # a dropped-out sensor stays NaN
    packets = P.encode_samples(block, fd=fd)
    assert len(packets) == math.ceil(n / P.samples_per_packet(fd))
    decoded, asm = _decode_all(packets, fd)
    assert asm.stats.corrupt_packets == 0 and asm.stats.orphan_frames == 0
    got = np.concatenate([p.samples for p in decoded])
    assert got.dtype == SAMPLE_DTYPE and len(got) == n
    bits = P.seq_bits(fd)
    starts = [p.seq_low for p in decoded]
    per = P.samples_per_packet(fd)
    assert starts == [(40_000 + i * per) % (1 << bits) for i in range(len(decoded))]
    for field, q in P.QUANTUM.items():
        a, b = got[field], block[field]
        assert (np.isnan(a) == np.isnan(b)).all(), field
        ok = ~np.isnan(b)
        if not ok.any():
            continue
        assert np.abs(a[ok] - b[ok]).max() <= q / 2 + 1e-9 * np.abs(b[ok]).max(), field
    for field in ("valve1", "valve2", "flags"):
        assert (got[field] == block[field]).all()


def test_values_outside_a_signal_are_clipped_not_wrapped():
    block = _block(2, np.random.default_rng(0))
    block["displacement"] = [0.5, -0.5]  # beyond ±131 mm
    block["force"] = [1e6, -1e6]
    (p,), _ = _decode_all(P.encode_samples(block, fd=False), False)
    assert p.samples["displacement"][0] == pytest.approx(0.131068)
    assert p.samples["displacement"][1] == pytest.approx(-0.131072)
    assert p.samples["force"][0] > 6e4 and p.samples["force"][1] < -6e4


@pytest.mark.parametrize("fd", [False, True], ids=["classic", "fd"])
def test_a_flipped_bit_anywhere_discards_the_packet(fd):
    block = _block(2, np.random.default_rng(1))
    frames = P.encode_samples(block, fd=fd)[0]
    total_bits = sum(8 * len(d) for _, d in frames)
    for bit in range(0, total_bits, 7):
        corrupted = []
        pos = bit
        for fid, d in frames:
            d = bytearray(d)
            if 0 <= pos < 8 * len(d):
                d[pos // 8] ^= 1 << (pos % 8)
            pos -= 8 * len(d)
            corrupted.append((fid, bytes(d)))
        got, asm = _decode_all([corrupted], fd)
        assert got == [] and asm.stats.corrupt_packets == 1, bit


def test_a_missing_frame_loses_exactly_the_samples_it_carries():
    """0x101 holds only slot 0's motion, 0x103 only slot 1's: losing one of them keeps the
    other sample of the packet (bit for bit); 0x100, 0x102 and 0x104 hold parts of both."""
    block = _block(6, np.random.default_rng(2))
    packets = P.encode_samples(block, fd=False)
    kept = {1: 3, 3: 2}  # dropped frame -> the seq of the sample that survives
    whole, _ = _decode_all([list(p) for p in packets], False)
    decoded = np.concatenate([p.samples for p in whole])  # what the frames carry, quantised
    for drop in range(5):
        pk = [list(p) for p in packets]
        del pk[1][drop]
        got, asm = _decode_all(pk, False)
        expected = [0, kept[drop], 4] if drop in kept else [0, 4]
        assert [p.seq_low for p in got] == expected, drop
        assert [len(p.samples) for p in got] == ([2, 1, 2] if drop in kept else [2, 2])
        if drop in kept:
            one, original = got[1].samples[0], decoded[kept[drop]]
            for name in one.dtype.names:
                if name not in ("seq", "daq_time_ns"):  # set by the receiver
                    assert one[name] == original[name] or np.isnan(original[name]), name
            assert asm.stats.partial_packets == 1 and asm.stats.orphan_frames == 0
        else:
            assert asm.stats.orphan_frames == 4 and asm.stats.partial_packets == 0


def test_unwrap_seq():
    assert P.unwrap(5, 15, 32760) == 32773
    assert P.unwrap(32760, 15, 32773) == 32760
    assert P.unwrap(100, 16, 100) == 100
    assert P.unwrap(0, 16, 3 * 65536 - 1) == 3 * 65536


def test_segment_round_trip_and_quantisation():
    seg = TrajectorySegment(
        index=1234,
        target_m=-0.0423456,
        velocity_m_s=0.7512,
        accel_m_s2=29.999,
        dwell_s=0.2505,
        cvv_current_A=0.6,
        valve1=False,
        valve2=True,
        actions=(SegmentAction(-0.02, 1.2, True, True), SegmentAction(-0.03, 0.0, False, False)),
    )
    q = P.quantise_segment(seg)
    assert q.index == seg.index and q.valve1 is False and q.valve2 is True
    assert abs(q.target_m - seg.target_m) <= 0.5e-6
    assert abs(q.velocity_m_s - seg.velocity_m_s) <= 12.5e-6
    assert abs(q.accel_m_s2 - seg.accel_m_s2) <= 1e-3 + 1e-12
    assert abs(q.dwell_s - seg.dwell_s) <= 0.5e-3 + 1e-12
    assert q.cvv_current_A == pytest.approx(0.6)
    assert len(q.actions) == 2
    assert q.actions[0].at_position_m == pytest.approx(-0.02)
    assert q.actions[0].cvv_current_A == pytest.approx(1.2)
    assert (q.actions[1].valve1, q.actions[1].valve2) == (False, False)
    # round values of procedure files are exact
    q2 = P.quantise_segment(TrajectorySegment(0, 0.04, 0.1, 30.0, 0.5, 0.3, True, False))
    assert (q2.target_m, q2.velocity_m_s, q2.accel_m_s2, q2.dwell_s) == pytest.approx(
        (0.04, 0.1, 30.0, 0.5), abs=1e-12
    )


def test_segment_outside_the_protocol_is_refused():
    from rigctl.errors import RigError

    with pytest.raises(RigError, match="velocity_m_s"):
        P.encode_segment(TrajectorySegment(0, 0.0, 5.0, 1.0, 0.0, 0.0, True, False))
    with pytest.raises(RigError, match="dwell_s"):
        P.encode_segment(TrajectorySegment(0, 0.0, 0.1, 1.0, 600.0, 0.0, True, False))


def test_segment_frames_out_of_order_are_refused():
    frames = P.encode_segment(TrajectorySegment(7, 0.01, 0.1, 1.0, 0.0, 0.0, True, False))
    asm = P.SegmentAssembler()
    with pytest.raises(P.SegmentError):
        asm.feed(*frames[1])  # tail without its head
    fid, data = frames[0]
    with pytest.raises(P.SegmentError) as err:
        asm.feed(fid, data[:-1] + bytes([data[-1] ^ 1]))
    assert P.ACK_RESULTS[err.value.result] == "crc_error"


def test_daq_clock_law_is_exact():
    law = P.DaqClockLaw.for_rate(3000.0, epoch_ns=17)
    assert law.time_ns(3) == 17 + 1_000_000
    assert law.time_ns(1) == 17 + 333_333
    seq = np.arange(0, 10_000)
    assert (law.times_ns(seq) == [law.time_ns(int(k)) for k in seq]).all()
    assert all(law.seq_at(law.time_ns(k)) == k for k in range(0, 5000, 7))


def test_status_round_trip():
    st0 = P.Status("safe", 3, 1, 0b101, None, 200, 0.042)
    got = P.decode_status(P.encode_status(st0)[1])
    assert got.state == "safe" and got.fault == "host heartbeat lost"
    assert got.active_segment is None and got.limit_flags == 0b101
    assert got.heartbeat_age_s == pytest.approx(0.042)

"""The receive-side ordering and the clock fit as pure logic, on synthetic packets: no bus,
no threads. The truth is how the packets were made (which were dropped, delayed, repeated)."""

from __future__ import annotations

import numpy as np
import pytest

from rigctl.recording.schema import empty_samples
from rigctl.rig.can._clock import fit_clock
from rigctl.rig.can._receive import Gap, PacketOrder, Released

HOLD_S = 0.02
BITS = 15  # classic framing


def _packet(first: int, n: int = 2) -> tuple[int, np.ndarray]:
    samples = empty_samples(n)
    samples["force"] = np.arange(first, first + n)  # each sample names its own seq
    return first & ((1 << BITS) - 1), samples


def _drain(order: PacketOrder, now: float) -> list[Released | Gap]:
    return order.release(now)


def _delivered(items) -> list[int]:
    return [int(f) for it in items if isinstance(it, Released) for f in it.samples["force"]]


def test_in_order_packets_pass_straight_through_and_wrap_around():
    order = PacketOrder(BITS, HOLD_S)
    start = (1 << BITS) - 6  # the 15-bit counter wraps within the run
    items = []
    for first in range(start, start + 20, 2):
        order.push(*_packet(first), host_time_ns=first, now=0.0)
        items += order.release(0.0)
    assert _delivered(items) == list(range(start, start + 20))
    # unwrapped from the first packet on: consecutive across the 15-bit wrap
    firsts = [it.first_seq for it in items]
    assert np.all(np.diff(firsts) == 2) and firsts[0] % (1 << BITS) == start
    assert not [it for it in items if isinstance(it, Gap)]


def test_a_late_packet_within_the_hold_is_put_back_in_order():
    order = PacketOrder(BITS, HOLD_S)
    order.push(*_packet(0), host_time_ns=0, now=0.0)
    order.push(*_packet(4), host_time_ns=0, now=0.001)  # 2-3 is late
    assert _delivered(order.release(0.005)) == [0, 1]  # waits for it
    order.push(*_packet(2), host_time_ns=0, now=0.010)
    assert _delivered(order.release(0.010)) == [2, 3, 4, 5]
    assert order.reordered == 1 and order.late == 0


def test_a_packet_that_never_comes_is_a_gap_after_the_hold_and_its_late_arrival_is_dropped():
    order = PacketOrder(BITS, HOLD_S)
    order.push(*_packet(0), host_time_ns=0, now=0.0)
    order.push(*_packet(4), host_time_ns=0, now=0.0)
    first = order.release(0.0)
    assert _delivered(first) == [0, 1] and not [g for g in first if isinstance(g, Gap)]
    later = order.release(HOLD_S)
    assert later[0] == Gap(2, 2)  # the gap comes before the samples after it
    assert _delivered(later) == [4, 5]
    order.push(*_packet(2), host_time_ns=0, now=0.1)  # too late: never handed over
    assert order.release(0.1) == [] and order.late == 1


def test_a_repeated_packet_is_not_handed_over_twice():
    order = PacketOrder(BITS, HOLD_S)
    order.push(*_packet(0), host_time_ns=0, now=0.0)
    order.push(*_packet(2), host_time_ns=0, now=0.0)
    order.push(*_packet(2), host_time_ns=0, now=0.0)
    assert _delivered(order.release(0.0)) == [0, 1, 2, 3]
    assert order.late == 1


def test_random_loss_and_reordering_deliver_exactly_what_arrived_in_order():
    rng = np.random.default_rng(11)
    firsts = list(range(0, 4000, 2))
    dropped = {f for f in firsts if rng.random() < 0.05}
    sent = [f for f in firsts if f not in dropped]
    # swap some neighbours: reordering by at most one packet, well within the hold
    for i in range(1, len(sent) - 1, 17):  # the first packet starts the count: not moved
        sent[i], sent[i + 1] = sent[i + 1], sent[i]
    order = PacketOrder(BITS, HOLD_S)
    items = []
    for k, f in enumerate(sent):
        now = k * 1e-3
        order.push(*_packet(f), host_time_ns=0, now=now)
        items += order.release(now)
    items += order.release(10.0)
    expected = sorted(s for f in firsts if f not in dropped for s in (f, f + 1))
    assert _delivered(items) == expected
    gaps = [g for g in items if isinstance(g, Gap)]
    lost = {s for g in gaps for s in range(g.first_seq, g.first_seq + g.count)}
    assert lost == {s for f in dropped if f < max(sent) for s in (f, f + 1)}


def test_clock_fit_recovers_a_known_offset_drift_and_jitter():
    rng = np.random.default_rng(2)
    daq = np.arange(0, 10_000_000_000, 25_000_000, dtype=np.int64)  # 10 s, a packet per 25 ms
    jitter = rng.normal(0.0, 200_000.0, len(daq))  # 0.2 ms
    host = 1_700_000_000_000_000_000 + np.rint(daq * (1 + 50e-6) + jitter).astype(np.int64)
    fit = fit_clock(np.stack([daq, host], axis=1))
    assert fit["drift_ppm"] == pytest.approx(50.0, abs=2.0)
    assert fit["offset_ns"] == pytest.approx(1_700_000_000_000_000_000, abs=50_000)
    assert fit["jitter_std_ns"] == pytest.approx(200_000.0, rel=0.1)
    assert fit_clock(np.zeros((1, 2), np.int64)) == {}

"""Receive-side ordering of sample packets: reordering within a hold window, gap detection.

Pure logic, no bus, no threads, no clock of its own: the caller hands in each packet with the
time it arrived (``push``) and asks what can be handed over now (``release``). Testable with
synthetic packets.

* Sequence numbers arrive as their low ``seq_bits`` bits and are unwrapped against the newest
  one seen (``rigctl.rig.can.protocol.unwrap``).
* A packet that arrives before the ones ahead of it waits up to ``hold_s`` for them (in the
  caller's arrival time: the interface's timestamps, so a reader that falls behind does not
  shorten the window); a gap that is still open after that is declared (``Gap``: the first
  missing sequence number and the count), never filled: no sample is invented or interpolated.
* A packet that arrives after its gap was declared is discarded and counted (``late``); one
  that arrives after a later one and is put back in order is counted (``reordered``).
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass

import numpy as np

from rigctl.rig.can.protocol import unwrap


@dataclass(frozen=True)
class Released:
    """Consecutive samples ready to hand over: the unwrapped sequence number of the first,
    the samples (their ``seq`` and ``daq_time_ns`` not yet set), the host receive time [ns]."""

    first_seq: int
    samples: np.ndarray
    host_time_ns: int


@dataclass(frozen=True)
class Gap:
    """Samples that never arrived: ``count`` from unwrapped sequence number ``first_seq``."""

    first_seq: int
    count: int


class PacketOrder:
    """Puts sample packets back in sequence order and finds the gaps (see the module doc)."""

    def __init__(self, seq_bits: int, hold_s: float) -> None:
        self.seq_bits = seq_bits
        self.hold_s = hold_s
        #: (first seq, n, arrival number, samples, host time); the arrival number keeps two
        #: packets with one sequence number (a repeat) from being compared by their arrays
        self._heap: list[tuple[int, int, int, np.ndarray, int]] = []
        self._since: dict[int, float] = {}
        #: the next sample to hand over (unwrapped; None before the first packet)
        self.next_seq: int | None = None
        #: the newest unwrapped sequence number seen, the reference for unwrapping
        self.newest = 0
        self.packets = 0
        self.reordered = 0
        self.late = 0
        #: the latest arrival time given to ``push`` [s]
        self.newest_arrival = -float("inf")

    def unwrap(self, low: int, bits: int) -> int:
        """The unwrapped sequence number nearest the newest one seen whose low ``bits`` are
        ``low`` (also for events, which carry more bits than packets)."""
        return unwrap(low, bits, self.newest)

    def push(self, seq_low: int, samples: np.ndarray, host_time_ns: int, now: float) -> None:
        """Take one packet (``seq_low``: its first sample's low sequence bits) that arrived at
        ``now`` [s] (the time it reached the interface, not when it was read)."""
        self.newest_arrival = max(self.newest_arrival, now)
        first = self.unwrap(seq_low, self.seq_bits)
        n = len(samples)
        self.newest = max(self.newest, first + n - 1)
        self.packets += 1
        if self.next_seq is None:
            self.next_seq = first
        if first < self.next_seq:
            self.late += 1  # its gap was already declared: not re-inserted
            return
        if self._heap and first < self._heap[0][0]:
            self.reordered += 1
        heapq.heappush(self._heap, (first, n, self.packets, samples, host_time_ns))
        self._since.setdefault(first, now)

    @property
    def held(self) -> int:
        """Samples received and waiting behind a gap."""
        return sum(entry[1] for entry in self._heap)

    def release(self, now: float) -> list[Released | Gap]:
        """What can be handed over at ``now``, in sequence order: runs of samples, and the
        gaps before them whose hold window has passed."""
        out: list[Released | Gap] = []
        while self._heap:
            first, n, _, samples, host_ns = self._heap[0]
            assert self.next_seq is not None
            if first > self.next_seq:
                if now - self._since.get(first, now) < self.hold_s:
                    break
                out.append(Gap(self.next_seq, first - self.next_seq))
                self.next_seq = first
            heapq.heappop(self._heap)
            self._since.pop(first, None)
            if first + n <= self.next_seq:  # a repeat of samples already handed over
                self.late += 1
                continue
            out.append(Released(first, samples, host_ns))
            self.next_seq = first + n
        return out

"""``MockRig``: a backend that records every call and delivers scripted telemetry.

Not a simulation (that is ``SimRig``): the "actuator" is exactly at the setpoint, the force and
pressures are constants unless a test injects values, and segments last their profile's
duration. Tests use it to drive the runner down its safety paths deterministically:

* ``inject(field, value, at_s)``: from DAQ time ``at_s`` on, samples carry ``value`` in ``field``;
* ``raise_on_poll = (n, exc)``: the n-th poll (1-based) raises ``exc``;
* ``stall_at_s``: from then on polls return nothing (a lost link);
* ``emit(event, at_s)``: deliver a ``RigEvent`` with the block that covers ``at_s``;
* ``on_poll``: a callback run at the start of every poll (e.g. to send a signal).

``calls`` lists ``(method, argument)`` in order; ``safe_state_reasons`` the reasons given.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np

from rigctl.errors import RigError
from rigctl.recording.schema import empty_samples
from rigctl.rig.base import RigBackend, RigEvent, TelemetryBlock, TrajectorySegment
from rigctl.rig.config import RigConfig
from rigctl.rig.trajectory import profile

#: what the mock's sensors read unless a test injects something else
STATIC_FORCE_N = 5000.0
STATIC_PRESSURE_PA = 6.5e6


class MockRig(RigBackend):
    name = "mock"
    queue_depth = 2

    def __init__(self, config: RigConfig, *, block_s: float = 0.05) -> None:
        # its sensors read constants: say so, or the runner's plausibility checks would
        # (rightly) call every channel frozen
        config = replace(
            config,
            sensors={n: replace(s, noise_std=0.0) for n, s in config.sensors.items()},
        )
        super().__init__(config)
        self.rate = config.daq_rate_hz
        self.block_n = max(1, round(block_s * self.rate))
        self.calls: list[tuple[str, Any]] = []
        self.safe_state_reasons: list[str] = []
        self.submitted: list[TrajectorySegment] = []
        self.injections: list[tuple[str, float, float]] = []
        self.events_at: list[tuple[float, RigEvent]] = []
        self.raise_on_poll: tuple[int, BaseException] | None = None
        self.stall_at_s: float | None = None
        self.on_poll: Callable[[MockRig], None] | None = None
        self.state = "new"
        self.k = 0
        self.polls = 0
        self._queue: deque[TrajectorySegment] = deque()
        self._running: tuple[TrajectorySegment, Any, int, int] | None = None
        self._hold = 0.0
        self._pending: list[RigEvent] = []

    # --- scripting -------------------------------------------------------------------------

    def inject(self, field: str, value: float, at_s: float) -> None:
        self.injections.append((field, value, at_s))

    def emit(self, event: RigEvent, at_s: float) -> None:
        self.events_at.append((at_s, event))

    # --- RigBackend --------------------------------------------------------------------------

    def open(self) -> None:
        self.calls.append(("open", None))
        self.state = "open"

    def arm(self) -> None:
        self.calls.append(("arm", None))
        if self.state == "new":
            raise RigError("not open")
        self.state = "armed"

    def submit(self, segment: TrajectorySegment) -> None:
        self.calls.append(("submit", segment.index))
        if self.state != "armed":
            raise RigError("not armed")
        if len(self._queue) >= self.queue_depth:
            raise RigError("queue full")
        self.submitted.append(segment)
        self._queue.append(segment)

    def safe_state(self, reason: str) -> None:
        self.calls.append(("safe_state", reason))
        self.safe_state_reasons.append(reason)
        if self.state == "armed":
            self.state = "safe"
            self._queue.clear()
            self._running = None

    def close(self) -> None:
        self.calls.append(("close", None))
        self.state = "closed"

    def info(self) -> dict[str, str]:
        return {"backend": self.name, "mock": "true"}

    def poll(self, timeout_s: float) -> TelemetryBlock:
        self.polls += 1
        self.calls.append(("poll", self.polls))
        if self.on_poll is not None:
            self.on_poll(self)
        if self.raise_on_poll is not None and self.raise_on_poll[0] == self.polls:
            raise self.raise_on_poll[1]
        if self.state in ("new", "closed"):
            raise RigError("not open")
        if self.state == "open":
            return TelemetryBlock.empty()
        if self.stall_at_s is not None and self.k / self.rate >= self.stall_at_s:
            time.sleep(timeout_s)
            return TelemetryBlock.empty()
        n = self.block_n
        k0 = self.k
        sp = np.empty(n)
        cvv = np.zeros(n)
        events: list[RigEvent] = []
        for i in range(n):
            k = k0 + i
            if self._running is None and self.state == "armed" and self._queue:
                seg = self._queue.popleft()
                prof = profile(self._hold, seg)
                end = k + max(0, math.ceil(prof.duration * self.rate - 1e-9))
                self._running = (seg, prof, k, end)
                events.append(self._ev("segment_start", k, seg.index))
            if self._running is not None:
                seg, prof, start, end = self._running
                sp[i] = float(prof.position(np.array([(k - start) / self.rate]))[0])
                cvv[i] = seg.cvv_current_A
                if k + 1 >= end:
                    events.append(self._ev("segment_end", end, seg.index))
                    self._hold = prof.target
                    self._running = None
            else:
                sp[i] = self._hold
        block = empty_samples(n)
        t_ns = (np.arange(k0, k0 + n) * (1e9 / self.rate)).astype(np.int64)
        block["daq_time_ns"] = t_ns
        block["seq"] = np.arange(k0, k0 + n).astype(np.uint32)
        block["setpoint"] = sp
        block["displacement"] = sp
        block["force"] = STATIC_FORCE_N
        for name in ("p_strut", "p_acc1_oil", "p_acc1_gas", "p_acc2_oil", "p_acc2_gas"):
            block[name] = STATIC_PRESSURE_PA
        block["cvv_current"] = cvv
        t_s = np.arange(k0, k0 + n) / self.rate
        for field, value, at_s in self.injections:
            block[field][t_s >= at_s] = value
        for at_s, ev in list(self.events_at):
            if at_s < t_s[-1] + 1 / self.rate:
                events.append(ev)
                self.events_at.remove((at_s, ev))
        self.k = k0 + n
        return TelemetryBlock(block, t_ns.copy(), events)

    def _ev(self, kind: str, k: int, index: int) -> RigEvent:
        return RigEvent(kind, int(k * 1e9 / self.rate), f"{kind} {index}", data={"index": index})

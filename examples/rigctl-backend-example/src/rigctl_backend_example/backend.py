"""``ExampleRig``: a rigctl bench backend for a bench behind its own controller.

What a backend does for rigctl (``rigctl.rig.base.RigBackend``), and where this one does it:

* ``from_options``: build itself from what the user gave. This backend takes only its own
  settings (``--backend-option stiffness_N_mm=30``, ``bandwidth_Hz=40``); rigctl refuses any
  other option (``--interface``, ``--seed``) because ``accepts`` does not name it.
* ``open`` / ``close``: connect to the controller and let go of it.
* ``arm``: servo on, the setpoint held where the actuator is.
* ``submit``: queue a ``TrajectorySegment``; segments run back to back on the DAQ clock, each
  along ``rigctl.rig.trajectory.profile`` (the motion profile the plan was checked with), and
  each occupies ``ceil(duration · rate)`` DAQ samples.
* ``poll``: the samples since the last poll (``rigctl.recording.schema.SAMPLE_DTYPE``: DAQ
  time in integer ns, a sequence number, the measured channels, the commands) and the events
  (``segment_start`` / ``segment_end`` with the segment's index, stamped with DAQ time).
  Channels the bench does not measure stay NaN (here: every pressure).
* ``safe_state``: actuator held where it is, CVV 0 A, both SV10 coils de-energised; never
  raises, and may be called at any time, also twice or after ``close``.

Valve states: a segment's ``valve1`` / ``valve2`` are the *open* states; the samples carry the
SV10 *coil* commands (valve 1 is normally open: energised = closed; valve 2 normally closed:
energised = open), so the safe state is both coils 0.
"""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from rigctl.errors import ConfigError, RigError
from rigctl.recording.schema import empty_samples
from rigctl.rig import BackendOptions
from rigctl.rig.base import (
    RigBackend,
    RigEvent,
    SegmentAction,
    TelemetryBlock,
    TrajectorySegment,
)
from rigctl.rig.config import RigConfig
from rigctl.rig.trajectory import Profile, profile
from rigctl_backend_example.controller import Controller

#: the settings this backend takes (``--backend-option KEY=VALUE``), each with the value it
#: uses when not given and its allowed range; ``info()`` reports the values used
SETTINGS: dict[str, tuple[float, float, float]] = {
    # stand-in strut: a linear spring [N/mm]
    "stiffness_N_mm": (20.0, 0.0, 1e4),
    # the controller's position-loop bandwidth [Hz]
    "bandwidth_Hz": (40.0, 1.0, 500.0),
}
#: DAQ time one poll hands over [s]
BLOCK_S = 0.02
_NS = 1_000_000_000


@dataclass
class _Running:
    segment: TrajectorySegment
    profile: Profile
    start_k: int
    end_k: int
    #: the segment's CVV/valve changes still to come: (sample, action), in time order
    actions: list[tuple[int, SegmentAction]]


class ExampleRig(RigBackend):
    """A bench behind its own servo controller and DAQ (see the module docstring)."""

    name = "example"
    queue_depth = 4
    accepts = frozenset({"settings"})

    def __init__(
        self,
        config: RigConfig,
        *,
        stiffness_N_mm: float = SETTINGS["stiffness_N_mm"][0],
        bandwidth_Hz: float = SETTINGS["bandwidth_Hz"][0],
    ) -> None:
        super().__init__(config)
        self.rate = float(config.daq_rate_hz)
        self.stiffness_N_mm = stiffness_N_mm
        self.bandwidth_Hz = bandwidth_Hz
        self.controller = Controller(self.rate, bandwidth_Hz, stiffness_N_mm * 1e3)
        # sample k is at k * 1e9 / rate ns, in integers
        period = Fraction(_NS) / Fraction(self.rate).limit_denominator(1000)
        self._period = (period.numerator, period.denominator)
        self._block_n = max(1, round(BLOCK_S * self.rate))
        self._state = "new"  # new | open | armed | safe | closed
        self._k = 0  # next DAQ sample
        self._streaming = False  # the DAQ streams from the first arm until close
        self._queue: deque[TrajectorySegment] = deque()
        self._running: _Running | None = None
        self._hold = 0.0  # the setpoint when no segment runs
        self._last_setpoint = 0.0  # the newest setpoint the controller was given
        self._cvv = 0.0
        self._open1, self._open2 = True, False
        self._events: list[RigEvent] = []

    @classmethod
    def from_options(cls, config: RigConfig, options: BackendOptions) -> ExampleRig:
        values: dict[str, float] = {}
        for key, text in options.settings.items():
            if key not in SETTINGS:
                raise ConfigError(
                    f"unknown setting of the {cls.name!r} backend",
                    field="--backend-option",
                    value=key,
                    allowed=", ".join(SETTINGS),
                )
            _, lo, hi = SETTINGS[key]
            try:
                value = float(text)
            except ValueError:
                value = math.nan
            if not lo <= value <= hi:
                raise ConfigError(
                    f"{key}: not a number in range",
                    field="--backend-option",
                    value=text,
                    allowed=f"{lo:g} to {hi:g}",
                )
            values[key] = value
        return cls(config, **values)

    # --- lifecycle -------------------------------------------------------------------------

    def open(self) -> None:
        if self._state == "closed":
            raise RigError("the example bench was closed; make a new one")
        if self._state == "new":
            self.controller.connect()
            self._hold = self._last_setpoint = self.controller.position_m
            self._state = "open"

    def arm(self) -> None:
        if self._state in ("new", "closed"):
            raise RigError("the example bench is not open", hint="call open() first")
        if self._state != "armed":
            self.controller.enable()
            self._streaming = True
            self._state = "armed"

    def submit(self, segment: TrajectorySegment) -> None:
        if self._state != "armed":
            raise RigError("segments can be submitted only to an armed bench", value=self._state)
        if len(self._queue) >= self.queue_depth:
            raise RigError("segment queue full", allowed=f"at most {self.queue_depth} queued")
        self._queue.append(segment)

    def safe_state(self, reason: str) -> None:
        if self._state not in ("open", "armed"):
            return  # never opened, already safe, or closed: nothing moves
        self._queue.clear()
        if self._running is not None:
            self._hold = self._last_setpoint  # held where the setpoint is, not at the target
            self._event(
                "segment_end",
                f"segment {self._running.segment.index} cut short by the safe state",
                index=self._running.segment.index,
                completed=False,
            )
            self._running = None
        self._cvv, self._open1, self._open2 = 0.0, True, False
        self._state = "safe"
        self._event("state", f"safe state: actuator held, CVV 0 A, SV10 off ({reason})")

    def close(self) -> None:
        if self._state != "closed":
            self.controller.disconnect()
            self._state = "closed"

    def info(self) -> dict[str, str]:
        return {
            "backend": self.name,
            "controller": "in-process stand-in (rigctl_backend_example.controller)",
            "stiffness_N_mm": f"{self.stiffness_N_mm:g}",
            "bandwidth_Hz": f"{self.bandwidth_Hz:g}",
            "daq_rate_Hz": f"{self.rate:g}",
        }

    # --- telemetry -------------------------------------------------------------------------

    def poll(self, timeout_s: float) -> TelemetryBlock:
        if self._state in ("new", "closed"):
            raise RigError("the example bench is not open")
        if not self._streaming:
            events, self._events = self._events, []
            return TelemetryBlock(empty_samples(0), np.zeros(0, np.int64), events)
        n = self._block_n
        block = empty_samples(n)
        setpoint = np.empty(n)
        for i in range(n):
            k = self._k + i
            self._advance_segments(k)
            run = self._running
            if run is None:
                setpoint[i] = self._hold
            else:
                setpoint[i] = run.profile.position(np.asarray(self._since(run, k)))
            block["cvv_current"][i] = self._cvv
            block["valve1"][i] = 0 if self._open1 else 1  # valve 1: energised = closed
            block["valve2"][i] = 1 if self._open2 else 0  # valve 2: energised = open
        ks = np.arange(self._k, self._k + n, dtype=np.int64)
        block["daq_time_ns"] = ks * self._period[0] // self._period[1]
        block["seq"] = (ks & 0xFFFFFFFF).astype(np.uint32)
        block["setpoint"] = setpoint
        self._last_setpoint = float(setpoint[-1])
        block["displacement"], block["force"] = self.controller.play(setpoint)
        self._k += n
        events, self._events = self._events, []
        return TelemetryBlock(block, np.full(n, time.time_ns(), np.int64), events)

    def _advance_segments(self, k: int) -> None:
        """End the running segment at its last sample, start the next one at the same one,
        take the running segment's actions that are due."""
        if self._running is not None and k >= self._running.end_k:
            seg = self._running.segment
            self._hold = seg.target_m
            self._running = None
            self._event("segment_end", f"segment {seg.index} done", k=k, index=seg.index)
        if self._running is None and self._queue and self._state == "armed":
            seg = self._queue.popleft()
            prof = profile(self._hold, seg)
            end_k = k + max(1, math.ceil(prof.duration * self.rate))
            # an action is taken at the first sample at which the setpoint has passed it
            actions = []
            for action in seg.actions:
                t = prof.time_at(action.at_position_m)
                if t is not None:
                    actions.append((k + math.ceil(t * self.rate), action))
            actions.sort(key=lambda item: item[0])
            self._running = _Running(seg, prof, k, end_k, actions)
            self._cvv, self._open1, self._open2 = seg.cvv_current_A, seg.valve1, seg.valve2
            self._event("segment_start", f"segment {seg.index}", k=k, index=seg.index)
        run = self._running
        while run is not None and run.actions and run.actions[0][0] <= k:
            _, action = run.actions.pop(0)
            self._cvv, self._open1, self._open2 = action.cvv_current_A, action.valve1, action.valve2

    def _since(self, run: _Running, k: int) -> float:
        """Time since the segment started at sample ``k`` [s]."""
        return (k - run.start_k) / self.rate

    def _event(self, kind: str, message: str, *, k: int | None = None, **data: object) -> None:
        at = self._k if k is None else k
        daq_ns = at * self._period[0] // self._period[1]
        self._events.append(RigEvent(kind, daq_ns, message, data=dict(data)))

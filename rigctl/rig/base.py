"""The rig backend interface: what the runner needs from a bench, simulated or real.

Kept small on purpose (adding an abstract method later breaks every backend). A backend

* accepts trajectory segments ahead of time and executes them on its own clock: the gateway (or
  the simulated bench) interpolates the motion, so host timing never reaches the actuator;
* delivers telemetry in blocks of samples (``SAMPLE_DTYPE``) with the events that happened;
* can always be put into its safe state: actuator held, CVV 0 A, both SV10 de-energised.

Lifecycle::

    with backend:                       # open() ... close()
        backend.arm()
        backend.submit(segment)         # as many as the backend's queue takes (``queue_depth``)
        block = backend.poll(0.05)      # samples + events (segment starts/ends, faults, gaps)
        ...
        backend.safe_state("done")

``poll`` never invents samples: a lost sample is a gap in ``seq`` and an event, never a value.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from types import TracebackType
from typing import TYPE_CHECKING, Any, ClassVar, Self

import numpy as np

from rigctl.recording.schema import SAMPLE_DTYPE
from rigctl.rig.config import RigConfig

if TYPE_CHECKING:
    from rigctl.rig import BackendOptions


@dataclass(frozen=True)
class SegmentAction:
    """A CVV/valve change inside a segment, taken when the actuator passes ``at_position_m``."""

    at_position_m: float
    cvv_current_A: float
    valve1: bool
    valve2: bool


@dataclass(frozen=True)
class TrajectorySegment:
    """One motion command: go to ``target_m`` at up to ``velocity_m_s`` with at most
    ``accel_m_s2``, then hold for ``dwell_s``. CVV and valve states are applied at the segment's
    start; ``actions`` change them on the way (e.g. an SV10 switch in mid-stroke).

    A hold is a segment whose target is where the actuator already is.

    A sine segment (``sine_cycles > 0``, as on a crank or scotch-yoke dyno) moves
    ``x(t) = x0 + A (1 - cos 2πft)`` for ``sine_cycles`` whole cycles from where the actuator is
    (the rebound end of the motion, centre ``x0 + A``) and ends there, at rest; then it dwells.
    Its ``target_m`` is that start and end position, ``velocity_m_s`` the peak velocity
    ``2πfA`` and ``accel_m_s2`` the peak acceleration ``(2πf)² A``, so that envelope checks
    read it like any other segment.
    """

    index: int
    target_m: float
    velocity_m_s: float
    accel_m_s2: float
    dwell_s: float
    cvv_current_A: float
    valve1: bool
    valve2: bool
    actions: tuple[SegmentAction, ...] = ()
    #: sine motion: amplitude A [m], frequency f [Hz], whole cycles (0 = trapezoidal motion)
    sine_amplitude_m: float = 0.0
    sine_frequency_hz: float = 0.0
    sine_cycles: int = 0

    @property
    def is_sine(self) -> bool:
        return self.sine_cycles > 0


@dataclass(frozen=True)
class RigEvent:
    """Something that happened on the bench, stamped with DAQ time."""

    #: "segment_start", "segment_end", "limit", "fault", "gap", "state", "note", "abort"
    kind: str
    daq_time_ns: int
    message: str
    severity: str = "info"  # info | warning | error
    data: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class RawFrame:
    """One bus frame as seen by the host, for optional raw-frame logging (``--log-frames``)."""

    host_time_ns: int
    arbitration_id: int
    data: bytes
    is_fd: bool = False
    #: "rx" (received from the bench) or "tx" (sent by the host)
    direction: str = "rx"


@dataclass
class TelemetryBlock:
    """What one ``poll`` returns."""

    samples: np.ndarray  # SAMPLE_DTYPE
    #: host receive time per sample [ns] (for the sim: the simulated host clock)
    host_time_ns: np.ndarray
    events: list[RigEvent] = field(default_factory=list)
    #: raw frames, only when the backend was asked to log them
    frames: list[RawFrame] = field(default_factory=list)

    @classmethod
    def empty(cls) -> TelemetryBlock:
        return cls(np.zeros(0, SAMPLE_DTYPE), np.zeros(0, np.int64), [])


class RigBackend(ABC):
    """Base of every bench backend. Subclasses register under ``name`` (see ``rigctl.rig``)."""

    #: registry name (``--backend NAME``)
    name: ClassVar[str] = ""
    #: how many segments may be submitted ahead of the one executing
    queue_depth: int = 4
    #: the ``rigctl.rig.BackendOptions`` this backend takes (``seed``, ``interface``,
    #: ``settings``, ...); ``open_backend`` refuses any other option the user gives
    accepts: ClassVar[frozenset[str]] = frozenset()

    def __init__(self, config: RigConfig) -> None:
        self.config = config

    @classmethod
    def from_options(cls, config: RigConfig, options: BackendOptions) -> Self:
        """The backend for ``config`` built from what the user gave (only options named in
        ``accepts`` are set). ``rigctl.rig.open_backend`` calls this; a backend with options
        overrides it. Raise ``ConfigError`` for a bad option value, naming the option."""
        return cls(config)

    @abstractmethod
    def open(self) -> None:
        """Connect; raise ``RigError`` with the reason if the bench cannot be reached."""

    @abstractmethod
    def arm(self) -> None:
        """Enable the actuator (servo on, tracking the current position)."""

    @abstractmethod
    def submit(self, segment: TrajectorySegment) -> None:
        """Queue a segment; it starts when the previous one has ended."""

    @abstractmethod
    def poll(self, timeout_s: float) -> TelemetryBlock:
        """Telemetry since the last poll (waiting at most ``timeout_s`` for some)."""

    @abstractmethod
    def safe_state(self, reason: str) -> None:
        """Hold the actuator, CVV to 0 A, both SV10 de-energised. Must not raise if the link
        is already gone; idempotent."""

    @abstractmethod
    def close(self) -> None:
        """Release the connection. Idempotent."""

    def info(self) -> dict[str, str]:
        """Facts about the backend for the run's metadata (name, versions, interface...)."""
        return {"backend": self.name}

    def __enter__(self) -> RigBackend:
        self.open()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        try:
            self.safe_state("closing" if exc is None else f"closing after {type(exc).__name__}")
        finally:
            self.close()

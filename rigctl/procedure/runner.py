"""The runner: executes a plan on any bench backend, checks every sample, records everything.

``run_plan(plan, backend, writer)`` takes an *open* backend (``with backend:``) and a ``RunWriter``
that has not been started. In order it

1. starts the file and writes the metadata (rig, calibration, procedure with its sha256,
   software, sign conventions, run facts such as the seed, the nominal model parameters and,
   on the simulated bench, its true ones, the backend, the gas-charge record) and attachments
   (procedure and rig files), so that even a run that dies at once says what it was;
2. arms the bench and keeps its segment queue filled (``backend.queue_depth``);
3. polls, and for every block writes the samples, the segment markers (``start``/``end`` with
   the plan segment's record), the events and the commands sent, and checks the limits on every
   sample (vectorised per block: force, displacement, pressures, velocity, CVV current);
4. ends when the bench reports the end of the last segment.

Any way out other than the normal end (a limit, a bench fault, a lost link, Ctrl-C or SIGTERM,
a storage failure, an exception anywhere) puts the bench in its safe state, records the reason
as an event, finishes the file properly and raises a domain error (``LimitExceeded``,
``RigError``, ``RunAborted``, ``StorageError``) carrying the reason; the normal end also leaves
the bench in its safe state. While the file is being finished, further SIGINT/SIGTERM/SIGHUP
are only counted, so a second Ctrl-C cannot corrupt it; a caller that passes its own
``signal_guard`` (the CLI) keeps them counted until the process ends. Samples already written
are never dropped: the writer is finished on every path. A storage failure (disk full, the
file or its folder removed) is a bench failure like any other: the writer raises
``StorageError`` once, the bench goes safe, and the writer's ``outcome`` after finishing says
what the storage took (a run that completed but could not be written whole is not "ok").

A bench event with severity ``error`` is a bench fault and aborts the run. Injected faults of the
simulated bench are ``warning`` events: the run goes on, and what they cause (a limit tripped by
a pressure excursion, telemetry that stops) is caught like on a real bench.

Velocity is not a sample field: the limit check differentiates displacement over a window of
``VELOCITY_WINDOW_S`` (a backward difference over 5 ms: with the LVDT's 10 µm noise the
estimate's noise is about √2 · 10 µm / 5 ms = 3 mm/s, far below any velocity limit, while a
velocity beyond the limit shows within 5 ms).
"""

from __future__ import annotations

import math
import platform
import signal
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from contextlib import suppress
from dataclasses import dataclass, field
from datetime import UTC, datetime
from types import FrameType
from typing import Any, Protocol

import numpy as np

from rigctl import __version__
from rigctl._charge_record import CHARGE_PARAMETERS
from rigctl._charge_record import parse as parse_charge_record
from rigctl.errors import LimitExceeded, RigctlError, RigError, RunAborted, StorageError
from rigctl.procedure._plan import Plan, PlanSegment
from rigctl.recording.schema import PRESSURE_FIELDS
from rigctl.rig.base import RigBackend, RigEvent, TelemetryBlock, TrajectorySegment
from rigctl.rig.config import Limits, RigConfig

#: window of the displacement difference that estimates velocity for the limit check [s]
VELOCITY_WINDOW_S = 5e-3
#: default: abort when no telemetry arrived for this long (wall clock) [s]
DEFAULT_WATCHDOG_S = 0.5
#: poll timeout [s]; the bench batches 10-50 ms of samples per block
DEFAULT_POLL_S = 0.05
#: after the safe state, keep recording this much DAQ time (the actuator decelerating) [s]
DEFAULT_SETTLE_S = 0.2
#: how far the actuator may be from the procedure's ``start_mm`` when a run begins: far beyond
#: LVDT noise (0.01 mm), small against any planned stroke, so the plan's predictions still hold
START_TOLERANCE_M = 2e-3
#: never spend more than this (wall clock) recording the settle [s]
_SETTLE_WALL_MAX_S = 2.0

SIGN_CONVENTIONS: dict[str, str] = {
    "displacement": "positive in compression (strut shortening); 0 = charge position",
    "velocity": "positive in compression",
    "force": "positive when the strut pushes back in compression",
    "pressure": "gauge",
    "valve_segments": "segment valve1/valve2 = accumulator connected (valve open)",
    "valve_samples": "sample valve1/valve2 = SV10 coil energised (valve 1 normally open, "
    "valve 2 normally closed)",
    "time": "log_time = DAQ time + the time_base record's offset_ns [ns] (UTC), "
    "publish_time = host receive time [ns]",
}


class Writer(Protocol):
    """What the runner needs of ``rigctl.recording.RunWriter``."""

    def start(self) -> Any: ...
    def add_metadata(self, name: str, data: Mapping[str, str]) -> None: ...
    def add_attachment(self, name: str, data: bytes, media_type: str) -> None: ...
    def write_samples(self, block: np.ndarray, host_time_ns: np.ndarray) -> None: ...
    def write_segment(self, record: Mapping[str, Any]) -> None: ...
    def write_event(self, record: Mapping[str, Any]) -> None: ...
    def write_command(self, record: Mapping[str, Any]) -> None: ...
    def finish(self, *, closed: str = "normally") -> None: ...


class Tap(Protocol):
    """A subscriber to what the run records (the live view, ``rigctl.recording.live``): it is
    handed every block of samples, segment marker, event and command right after the writer,
    and must neither block nor raise. ``close`` (before the file is finished) returns metadata
    records for the file (e.g. how many messages each live client got)."""

    def write_samples(self, block: np.ndarray, host_time_ns: np.ndarray) -> None: ...
    def write_segment(self, record: Mapping[str, Any]) -> None: ...
    def write_event(self, record: Mapping[str, Any]) -> None: ...
    def write_command(self, record: Mapping[str, Any]) -> None: ...
    def close(self) -> Mapping[str, Mapping[str, str]]: ...


class _Tee:
    """The writer, with every record also handed to the taps after the writer took it (also
    when the writer raised: it keeps what it was given). A tap that raises is handed nothing
    more, and still closed. Everything else is the writer's (``state``, ``outcome``, ...)."""

    def __init__(self, writer: Writer, taps: Sequence[Tap]) -> None:
        self._writer = writer
        self._taps = list(taps)
        self._active = list(taps)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._writer, name)

    def start(self) -> Any:
        return self._writer.start()

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        self._writer.add_metadata(name, data)

    def add_attachment(self, name: str, data: bytes, media_type: str) -> None:
        self._writer.add_attachment(name, data, media_type)

    def finish(self, *, closed: str = "normally") -> None:
        self._writer.finish(closed=closed)

    def _hand(self, method: str, *args: Any) -> None:
        for tap in list(self._active):
            try:
                getattr(tap, method)(*args)
            except Exception:  # the tap's failure must not reach the run
                self._active.remove(tap)

    def write_samples(self, block: np.ndarray, host_time_ns: np.ndarray) -> None:
        try:
            self._writer.write_samples(block, host_time_ns)
        finally:
            self._hand("write_samples", block, host_time_ns)

    def write_segment(self, record: Mapping[str, Any]) -> None:
        try:
            self._writer.write_segment(record)
        finally:
            self._hand("write_segment", record)

    def write_event(self, record: Mapping[str, Any]) -> None:
        try:
            self._writer.write_event(record)
        finally:
            self._hand("write_event", record)

    def write_command(self, record: Mapping[str, Any]) -> None:
        try:
            self._writer.write_command(record)
        finally:
            self._hand("write_command", record)

    def close_taps(self) -> None:
        """Close the taps and add the metadata they return to the file; never raises."""
        taps, self._taps, self._active = self._taps, [], []
        for tap in taps:
            with suppress(Exception):
                for name, data in tap.close().items():
                    self._writer.add_metadata(name, dict(data))


@dataclass(frozen=True)
class RunProgress:
    """A snapshot for a live display, handed to ``progress`` after every block."""

    segment: int  # 1-based number of the segment executing (0 before the first)
    segments: int
    label: str
    kind: str
    velocity_m_s: float  # nominal signed velocity of the segment (a sine's: its peak)
    cvv_current_A: float  # last sample's
    valve1: bool  # accumulator 1 connected (last sample)
    valve2: bool
    force_N: float  # last sample's
    p_strut_Pa: float
    elapsed_s: float  # DAQ time since the first sample
    remaining_s: float  # plan time left
    samples: int
    #: the bench is in its safe state (the run's end or an abort): the values are the hold's,
    #: no longer the segment's
    safe: bool = False


@dataclass
class RunResult:
    """What a run produced."""

    path: str | None
    samples: int
    duration_s: float
    segments_done: int
    segments_total: int
    events: list[dict[str, Any]] = field(default_factory=list)
    peak_force_N: float = math.nan  # largest |force|
    peak_pressure_Pa: float = math.nan  # largest pressure on any channel
    lost_samples: int = 0
    aborted: str | None = None

    @property
    def ok(self) -> bool:
        return self.aborted is None


#: quantity -> (display unit, scale from SI to it), for the operator's abort message
_LIMIT_DISPLAY: dict[str, tuple[str, float]] = {
    "force": ("kN", 1e-3),
    "displacement": ("mm", 1e3),
    "velocity": ("m/s", 1.0),
    "CVV current": ("A", 1.0),
    "pressure": ("MPa", 1e-6),
}

#: significant digits of a measured value in a message: a 0.01 % step of a 22 kN load cell
#: is below the last digit shown, so the figure is not noisier than the sensor
_VALUE_DIGITS = 4


@dataclass
class Violation:
    """The first sample of a block that broke a limit. ``value`` and ``bounds`` are SI."""

    quantity: str
    value: float
    limit: str
    daq_time_ns: int
    field: str
    #: the limit as (low, high); ``low`` is -high for a limit on the magnitude
    bounds: tuple[float, float] = (-math.inf, math.inf)

    def describe(self) -> str:
        """Value and limit in engineering units: ``force 22.46 kN exceeds the limit 22 kN``;
        a pressure names its channel, a two-sided range is given whole."""
        unit, scale = _LIMIT_DISPLAY[self.quantity]
        low, high = self.bounds
        what = f"{self.quantity} {self.field}" if self.quantity == "pressure" else self.quantity
        val = f"{self.value * scale:.{_VALUE_DIGITS}g} {unit}"
        if low == -high:  # a limit on the magnitude, either sign
            lim = f"{high * scale:g} {unit}" if self.value >= 0 else f"±{high * scale:g} {unit}"
            return f"{what} {val} exceeds the limit {lim}"
        if math.isinf(low):
            return f"{what} {val} exceeds the limit {high * scale:g} {unit}"
        return f"{what} {val} is outside the limits {low * scale:g} to {high * scale:g} {unit}"


class LimitMonitor:
    """Checks blocks of samples against the rig's limits, vectorised; tracks peaks."""

    def __init__(self, limits: Limits, rate_hz: float, cvv_tolerance_A: float = 0.0) -> None:
        self.limits = limits
        #: the CVV current sample is the measured coil current (ripple, noise, lag): it trips
        #: the limit only beyond this much above it (the plausibility bound on the current)
        self.cvv_tolerance_A = cvv_tolerance_A
        self._window_n = max(1, round(VELOCITY_WINDOW_S * rate_hz))
        self._tail_t = np.zeros(0, np.int64)
        self._tail_x = np.zeros(0)
        self.peak_force = math.nan
        self.peak_pressure = math.nan

    def velocity(self, t_ns: np.ndarray, x: np.ndarray) -> np.ndarray:
        """Backward difference of displacement over ``VELOCITY_WINDOW_S`` worth of samples
        [m/s], divided by the actual time between them (so lost samples only lengthen the
        window); NaN until the window is filled. The previous block's tail is carried over."""
        m = self._window_n
        t = np.concatenate([self._tail_t, t_ns])
        xs = np.concatenate([self._tail_x, x])
        n = t_ns.size
        v = np.full(n, np.nan)
        start = t.size - n  # index of the block's first sample in t
        lo = max(start, m)
        if lo < t.size:
            dt = (t[lo:] - t[lo - m : t.size - m]).astype(float) * 1e-9
            v[lo - start :] = (xs[lo:] - xs[lo - m : t.size - m]) / dt
        self._tail_t, self._tail_x = t[-m:], xs[-m:]
        return v

    def check(self, block: np.ndarray) -> Violation | None:
        """The earliest limit violation in ``block`` (None if none); updates the peaks.

        NaN readings (a dropped-out or unfitted sensor) never trip a limit: there is nothing to
        compare. The fast path does one comparison per quantity over the whole block; only a
        block that breaks a limit is searched for the first offending sample.
        """
        if block.size == 0:
            return None
        lim = self.limits
        force = block["force"]
        abs_force = np.abs(force)
        # element-wise maximum over the pressure channels, NaN only where all are NaN
        p_max = block[PRESSURE_FIELDS[0]]
        for name in PRESSURE_FIELDS[1:]:
            p_max = np.fmax(p_max, block[name])
        x = block["displacement"]
        v = self.velocity(block["daq_time_ns"], x)
        cvv = block["cvv_current"]
        self.peak_force = _nanmax(self.peak_force, abs_force)
        self.peak_pressure = _nanmax(self.peak_pressure, p_max)
        with np.errstate(invalid="ignore"):
            bad_force = abs_force > lim.force_max_N
            bad_x = (x > lim.displacement_max_m) | (x < lim.displacement_min_m)
            bad_v = np.abs(v) > lim.velocity_max_m_s
            bad_cvv = cvv > lim.cvv_current_max_A + self.cvv_tolerance_A
            bad_p = p_max > lim.pressure_max_Pa
        if not (bad_force.any() or bad_x.any() or bad_v.any() or bad_cvv.any() or bad_p.any()):
            return None
        inf = math.inf
        tests: list[tuple[str, str, np.ndarray, np.ndarray, str, tuple[float, float]]] = [
            ("force", "force", bad_force, force, f"|force| <= {lim.force_max_N:g} N",
             (-lim.force_max_N, lim.force_max_N)),
            ("displacement", "displacement", bad_x, x,
             f"{lim.displacement_min_m:g} to {lim.displacement_max_m:g} m",
             (lim.displacement_min_m, lim.displacement_max_m)),
            ("velocity", "velocity", bad_v, v, f"|velocity| <= {lim.velocity_max_m_s:g} m/s",
             (-lim.velocity_max_m_s, lim.velocity_max_m_s)),
            ("CVV current", "cvv_current", bad_cvv, cvv, f"<= {lim.cvv_current_max_A:g} A",
             (-inf, lim.cvv_current_max_A)),
        ]  # fmt: skip
        if bad_p.any():
            with np.errstate(invalid="ignore"):
                for name in PRESSURE_FIELDS:
                    tests.append(
                        ("pressure", name, block[name] > lim.pressure_max_Pa, block[name],
                         f"<= {lim.pressure_max_Pa / 1e6:g} MPa", (-inf, lim.pressure_max_Pa))
                    )  # fmt: skip
        first: Violation | None = None
        for quantity, fld, bad, values, allowed, bounds in tests:
            if bad.any():
                i = int(np.argmax(bad))
                t = int(block["daq_time_ns"][i])
                if first is None or t < first.daq_time_ns:
                    first = Violation(quantity, float(values[i]), allowed, t, fld, bounds)
        return first


def _nanmax(current: float, values: np.ndarray) -> float:
    m = float(np.fmax.reduce(values)) if values.size else math.nan  # NaN only if all are NaN
    if math.isnan(m):
        return current
    return m if math.isnan(current) else max(current, m)


#: signals that stop a run the orderly way (safe state, file finished): Ctrl-C, a kill, and
#: the operator's terminal or ssh session going away (SIGHUP, where the platform has it),
#: which would otherwise end the process with the bench moving and the file without a footer
_GUARDED_SIGNALS = tuple(
    getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, name)
)


class SignalGuard:
    """SIGINT/SIGTERM/SIGHUP become a flag the run loop checks; while finishing they are
    deferred. ``install`` it for as long as any number of signals, at any moment, must end
    in the orderly way (the CLI holds one until it exits)."""

    def __init__(self) -> None:
        self.signals: list[int] = []
        self._previous: dict[int, Any] = {}
        self.active = threading.current_thread() is threading.main_thread()

    def _handler(self, signum: int, frame: FrameType | None) -> None:
        self.signals.append(signum)

    @property
    def interrupted(self) -> bool:
        return bool(self.signals)

    def reason(self) -> str:
        if self.signals and self.signals[0] != signal.SIGINT:
            return f"run stopped by {signal.Signals(self.signals[0]).name}"
        return "run interrupted by the operator (Ctrl-C)"

    def install(self) -> None:
        if not self.active:
            return
        for sig in _GUARDED_SIGNALS:
            self._previous[sig] = signal.signal(sig, self._handler)

    def ignore(self) -> None:
        """From now on ignore these signals (the exit code is decided). Python puts back the
        default action, which ends the process by the signal, for every signal with a Python
        handler while it shuts down; an ignored signal stays ignored."""
        if not self.active:
            return
        for sig in _GUARDED_SIGNALS:
            previous = signal.signal(sig, signal.SIG_IGN)
            self._previous.setdefault(sig, previous)

    def restore(self) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous.clear()


class _Abort(Exception):
    """Internal: leave the run loop with a domain error to raise after finishing."""

    def __init__(
        self,
        error: RigctlError,
        kind: str,
        daq_time_ns: int | None = None,
        data: dict[str, Any] | None = None,
    ) -> None:
        super().__init__(str(error))
        self.error = error
        #: the kind of the event that says why ("limit", "fault", "abort"); "" when the bench's
        #: own event already said it
        self.kind = kind
        self.daq_time_ns = daq_time_ns
        self.data = data or {}


def _display_velocity(seg: PlanSegment | None) -> float:
    """The segment's nominal signed velocity; a sine's peak velocity (it has no constant one)."""
    if seg is None:
        return 0.0
    return seg.segment.velocity_m_s if seg.kind == "sine" else seg.nominal_velocity_m_s


def _event_dict(e: RigEvent) -> dict[str, Any]:
    return {
        "daq_time_ns": int(e.daq_time_ns),
        "kind": e.kind,
        "message": e.message,
        "severity": e.severity,
        "data": dict(e.data),
    }


def _segment_command(seg: TrajectorySegment, t_ns: int) -> dict[str, Any]:
    return {
        "daq_time_ns": t_ns,
        "kind": "submit",
        "index": seg.index,
        "target_m": seg.target_m,
        "velocity_m_s": seg.velocity_m_s,
        "accel_m_s2": seg.accel_m_s2,
        "dwell_s": seg.dwell_s,
        "cvv_current_A": seg.cvv_current_A,
        "valve1": seg.valve1,
        "valve2": seg.valve2,
        "actions": [
            {
                "at_position_m": a.at_position_m,
                "cvv_current_A": a.cvv_current_A,
                "valve1": a.valve1,
                "valve2": a.valve2,
            }
            for a in seg.actions
        ],
    }


def _strings(mapping: Mapping[str, Any]) -> dict[str, str]:
    return {str(k): v if isinstance(v, str) else repr(v) for k, v in mapping.items()}


def _plausibility_monitor(rig: RigConfig) -> Any:
    """The live plausibility checks (imported here: their compiled scan loads numba, which a
    command that never runs a plan should not wait for)."""
    from rigctl.procedure._plausibility import PlausibilityMonitor

    return PlausibilityMonitor(rig)


def charge_metadata(text: str, rig: RigConfig) -> dict[str, str]:
    """The run's ``gas_charge`` record: the record whole (``json``), whether it is complete
    (``status``, ``complete``, ``incomplete`` saying what it lacks), and each charge value the
    run stands for with its source: ``NAME`` (SI, repr) and ``NAME.source``, the record's
    ``model_overrides`` or, for what the record does not give, the rig file's nominal model."""
    charge = parse_charge_record(text, "gas-charge record")
    out = {
        "json": text,
        "status": charge.status or "not stated",
        "complete": str(charge.complete).lower(),
        "incomplete": charge.incomplete() or "",
    }
    names = [*CHARGE_PARAMETERS, *(n for n in charge.model_overrides if n not in CHARGE_PARAMETERS)]
    for name in names:
        if name in charge.model_overrides:
            out[name] = repr(charge.model_overrides[name])
            out[f"{name}.source"] = "gas-charge record (model_overrides)"
        else:
            out[name] = repr(float(getattr(rig.model, name)))
            out[f"{name}.source"] = "rig file (nominal; not in the gas-charge record)"
    return out


def run_metadata(
    plan: Plan,
    backend: RigBackend,
    *,
    seed: int | None = None,
    charge_record: str | None = None,
    extra: Mapping[str, Mapping[str, str]] | None = None,
) -> dict[str, dict[str, str]]:
    """The metadata records a run file starts with (name -> flat string map)."""
    rig: RigConfig = backend.config
    import numpy
    import scipy

    info = backend.info()
    records: dict[str, dict[str, str]] = {
        "rig": rig.metadata(),
        "calibration": rig.calibration_metadata(),
        "procedure": plan.metadata(),
        "software": {
            "rigctl": __version__,
            "python": platform.python_version(),
            "numpy": numpy.__version__,
            "scipy": scipy.__version__,
            "platform": platform.platform(),
        },
        "conventions": dict(SIGN_CONVENTIONS),
        "run": {
            "started_utc": datetime.now(UTC).isoformat(timespec="seconds"),
            "backend": backend.name,
            "seed": "" if seed is None else str(seed),
            "daq_rate_Hz": f"{rig.daq_rate_hz:g}",
            "planned_duration_s": f"{plan.duration_s:.6g}",
        },
        "model_nominal": rig.model_record(),
        "backend": dict(info),
        "plausibility": _plausibility_monitor(rig).metadata(),
    }
    if backend.name == "sim":
        records["sim_truth"] = {name: repr(value) for name, value, _ in rig.sim_truth.items()}
    if charge_record is not None:
        records["gas_charge"] = charge_metadata(charge_record, rig)
    for name, data in (extra or {}).items():
        records[name] = dict(data)
    return records


def run_plan(
    plan: Plan,
    backend: RigBackend,
    writer: Writer,
    *,
    progress: Callable[[RunProgress], None] | None = None,
    seed: int | None = None,
    charge_record: str | None = None,
    metadata: Mapping[str, Mapping[str, str]] | None = None,
    path: str | None = None,
    watchdog_s: float = DEFAULT_WATCHDOG_S,
    poll_s: float = DEFAULT_POLL_S,
    settle_s: float = DEFAULT_SETTLE_S,
    result: RunResult | None = None,
    signal_guard: SignalGuard | None = None,
    taps: Sequence[Tap] = (),
) -> RunResult:
    """Execute ``plan`` on the open ``backend``, recording to ``writer`` (see the module doc).

    ``charge_record`` is the gas-charge record's JSON text (stored whole, metadata
    ``gas_charge``/``json``, with the charge values it gives: ``charge_metadata``);
    ``metadata`` adds records; ``path`` is only reported back.
    ``result``: a ``RunResult`` to fill in (so that a caller still has the facts of a run that
    ended in an exception). ``signal_guard``: an installed ``SignalGuard`` the caller keeps
    (signals before and after the run are then the caller's); by default the run installs its
    own and restores the previous handlers when the file is finished. ``taps``: subscribers
    to every record (``Tap``: the live view), closed before the file is finished.
    Returns the ``RunResult`` of a completed run; raises ``LimitExceeded``, ``RigError`` or
    ``RunAborted`` (after finishing the file) otherwise.
    """
    rig = backend.config
    segments: tuple[PlanSegment, ...] = plan.segments
    by_index = {s.index: s for s in segments}
    monitor = LimitMonitor(rig.limits, rig.daq_rate_hz, rig.plausibility.current_error_A)
    if result is None:
        result = RunResult(path, 0, 0.0, 0, len(segments))
    own_guard = signal_guard is None
    guard = SignalGuard() if signal_guard is None else signal_guard
    tee = _Tee(writer, taps) if taps else None
    if tee is not None:
        writer = tee
    run = _Loop(plan, backend, writer, monitor, result, by_index, progress)
    error: RigctlError | None = None
    if own_guard:
        guard.install()
    try:
        if getattr(writer, "state", "new") == "new":
            writer.start()
        for name, data in run_metadata(
            plan, backend, seed=seed, charge_record=charge_record, extra=metadata
        ).items():
            writer.add_metadata(name, data)
        writer.add_attachment(
            _attachment_name(plan.source_path, "procedure.toml"),
            plan.source_text.encode(),
            "application/toml",
        )
        writer.add_attachment(
            _attachment_name(rig.source_path, "rig.toml"),
            rig.source_text.encode(),
            "application/toml",
        )
        if charge_record is not None:
            writer.add_attachment("gas_charge.json", charge_record.encode(), "application/json")
        run.loop(guard, watchdog_s, poll_s)
    except _Abort as abort:
        error = abort.error
        run.record_abort(abort.kind, str(error), abort.daq_time_ns, abort.data)
    except StorageError as exc:
        error = exc
        run.record_abort("fault", exc.message, None, {"source": "storage"})
    except RigctlError as exc:
        error = exc
        run.record_abort("", f"{type(exc).__name__}: {exc}", None)
    except KeyboardInterrupt:
        error = RunAborted("run interrupted by the operator (Ctrl-C)")
        run.record_abort("", str(error), None)
    except Exception as exc:  # a bug or an unexpected failure: the bench still goes safe
        error = RigError(f"run aborted by an unexpected error: {type(exc).__name__}: {exc}")
        error.__cause__ = exc
        run.record_abort("", str(error), None)
    except BaseException as exc:  # SystemExit and the like: make safe, finish, let it go on
        run.record_abort("", f"{type(exc).__name__}", None)
        raise
    finally:
        # from here on SIGINT/SIGTERM are only counted: the file must be finished
        try:
            run.finish(error, settle_s)
        finally:
            try:
                if tee is not None:
                    tee.close_taps()
                closed = "normally" if error is None else f"run aborted: {error.message}"
                writer.finish(closed=closed[:500])
            finally:
                if own_guard:
                    guard.restore()
    outcome = getattr(writer, "outcome", "complete")
    if error is None and outcome not in ("", "complete"):
        # the bench did its part, the storage did not: not a completed run
        error = StorageError(
            f"the run file could not be written whole: {getattr(writer, 'outcome_text', '')}",
            file=path,
        )
    if error is not None:
        result.aborted = str(error.message)
        raise error
    return result


def _attachment_name(source: str, default: str) -> str:
    from pathlib import PurePath

    name = PurePath(source).name if source else ""
    return name or default


class _Loop:
    """The run loop's state, kept apart so the finishing code can reach it."""

    def __init__(
        self,
        plan: Plan,
        backend: RigBackend,
        writer: Writer,
        monitor: LimitMonitor,
        result: RunResult,
        by_index: dict[int, PlanSegment],
        progress: Callable[[RunProgress], None] | None,
    ) -> None:
        self.plan = plan
        self.backend = backend
        self.writer = writer
        self.monitor = monitor
        self.result = result
        self.by_index = by_index
        self.progress = progress
        self.started: set[int] = set()
        self.ended: set[int] = set()
        self.submitted = 0
        self.current: PlanSegment | None = None
        self.current_start_ns = 0
        self.first_ns: int | None = None
        self.last_ns = 0
        self.last_sample: np.ndarray | None = None
        self.armed = False
        self.safe = False
        self.link_ok = True
        self.last_seq: int | None = None
        self.plausibility = _plausibility_monitor(backend.config)
        self.storage_error: StorageError | None = None

    # --- the loop ----------------------------------------------------------------------------

    def loop(self, guard: SignalGuard, watchdog_s: float, poll_s: float) -> None:
        segs = self.plan.segments
        self.backend.arm()
        self.armed = True
        self.writer.write_command({"daq_time_ns": self.last_ns, "kind": "arm"})
        self._check_start_position(guard, watchdog_s, poll_s)
        last_telemetry = time.monotonic()
        while len(self.ended) < len(segs):
            if guard.interrupted:
                raise _Abort(RunAborted(guard.reason()), "abort")
            # keep the queue filled: queued = submitted but not yet started
            while (
                self.submitted < len(segs)
                and self.submitted - len(self.started) < self.backend.queue_depth
            ):
                seg = segs[self.submitted].segment
                self.backend.submit(seg)
                self.writer.write_command(_segment_command(seg, self.last_ns))
                self.submitted += 1
            try:
                block = self.backend.poll(poll_s)
            except RigctlError as exc:
                self.link_ok = False
                raise _Abort(
                    RigError(f"bench failed: {exc.message}", hint=exc.hint), "fault"
                ) from exc
            now = time.monotonic()
            if block.samples.size or block.events:
                last_telemetry = now
            elif now - last_telemetry > watchdog_s:
                self.link_ok = False
                raise _Abort(
                    RigError(
                        f"lost link: no telemetry for {now - last_telemetry:.2f} s",
                        allowed=f"watchdog {watchdog_s:g} s",
                    ),
                    "fault",
                )
            self.handle(block, check=True)
            if guard.interrupted:
                raise _Abort(RunAborted(guard.reason()), "abort")

    def _check_start_position(self, guard: SignalGuard, watchdog_s: float, poll_s: float) -> None:
        """Refuse to start a plan from a position the actuator is not at.

        The plan (durations, predicted forces and pressures) was made from the procedure's
        ``start_mm``; nothing has been submitted yet, so refusing here moves nothing.
        """
        waited_from = time.monotonic()
        while self.last_sample is None:
            if guard.interrupted:
                raise _Abort(RunAborted(guard.reason()), "abort")
            block = self.backend.poll(poll_s)
            self.handle(block, check=True)
            if self.last_sample is None and time.monotonic() - waited_from > watchdog_s:
                self.link_ok = False
                raise _Abort(
                    RigError(
                        "no telemetry from the bench after arming",
                        allowed=f"watchdog {watchdog_s:g} s",
                    ),
                    "fault",
                )
        assert self.last_sample is not None
        x = float(self.last_sample["displacement"])
        if math.isfinite(x) and abs(x - self.plan.start_m) > START_TOLERANCE_M:
            raise _Abort(
                RigError(
                    f"the actuator is at {x * 1e3:.1f} mm but the procedure starts at "
                    f"{self.plan.start_m * 1e3:.1f} mm",
                    field="start_mm",
                    value=round(self.plan.start_m * 1e3, 3),
                    allowed=f"within {START_TOLERANCE_M * 1e3:g} mm of the actuator's position",
                    hint="move the actuator there first, or set start_mm to where it is",
                ),
                "fault",
            )

    def handle(self, block: TelemetryBlock, *, check: bool) -> None:
        """Write one block, then act on what it says."""
        samples = block.samples
        if samples.size:
            self._write(self.writer.write_samples, samples, block.host_time_ns)
            frames = getattr(block, "frames", None)
            if frames and hasattr(self.writer, "write_frames"):
                self._write(self.writer.write_frames, frames)
            self.result.samples += int(samples.size)
            t = samples["daq_time_ns"]
            if self.first_ns is None:
                self.first_ns = int(t[0])
            self.last_ns = int(t[-1])
            self.last_sample = samples[-1]
            self.result.duration_s = (self.last_ns - self.first_ns) * 1e-9
            self._count_lost(samples["seq"])
        elif block.frames and hasattr(self.writer, "write_frames"):
            self._write(self.writer.write_frames, block.frames)
        fault: RigEvent | None = None
        for e in block.events:
            self._write_event(_event_dict(e))
            if e.kind in ("segment_start", "segment_end"):
                self._segment_marker(e)
            if e.severity == "error" and e.kind in ("fault", "limit", "abort") and fault is None:
                fault = e
        violation = self.monitor.check(samples)
        # live plausibility checks (rigctl.procedure._plausibility): events, and the first
        # unsafe one aborts the run like a bench fault
        self.plausibility.observe(block.events, self.by_index)
        implausible = None
        for finding in self.plausibility.check(samples):
            self._write_event(finding.event())
            if finding.unsafe and implausible is None:
                implausible = finding
        self.result.peak_force_N = self.monitor.peak_force
        self.result.peak_pressure_Pa = self.monitor.peak_pressure
        if self.progress is not None and samples.size:
            self.progress(self._snapshot())
        if not check:
            return
        if self.storage_error is not None:
            error, self.storage_error = self.storage_error, None
            raise _Abort(error, "fault", self.last_ns, {"source": "storage"})
        if implausible is not None and (
            violation is None or implausible.daq_time_ns <= violation.daq_time_ns
        ):
            raise _Abort(
                RigError(f"implausible data: {implausible.message}", field=implausible.sensor),
                "",
                implausible.daq_time_ns,
            )
        if violation is not None:
            raise _Abort(
                # the value is in the message with its unit (the SI figure is in the
                # recorded limit event), so the error does not repeat it unitless
                LimitExceeded(f"limit exceeded: {violation.describe()}", field=violation.field),
                "limit",
                violation.daq_time_ns,
                {
                    "quantity": violation.quantity,
                    "field": violation.field,
                    "value": violation.value,
                    "allowed": violation.limit,
                },
            )
        if fault is not None:  # the bench's own event is already in the file
            cls = LimitExceeded if fault.kind == "limit" else RigError
            raise _Abort(cls(f"bench {fault.kind}: {fault.message}"), "", fault.daq_time_ns)

    def _count_lost(self, seq: np.ndarray) -> None:
        """Samples missing from the ``seq`` count (it wraps at 2**32). The counter only moves
        forward, so the gaps of a block add up to its first-to-last span minus its samples."""
        wrap = 1 << 32
        first, last = int(seq[0]), int(seq[-1])
        lost = (last - first) % wrap - (seq.size - 1)
        if self.last_seq is not None:
            lost += (first - self.last_seq - 1) % wrap
        self.result.lost_samples += max(lost, 0)
        self.last_seq = last

    def _write(self, method: Callable[..., None], *args: Any) -> None:
        """A write whose storage failure is acted on after the whole block is recorded (the
        writer keeps what it was given in memory), so a block's events are not lost with it."""
        try:
            method(*args)
        except StorageError as exc:
            if self.storage_error is None:
                self.storage_error = exc

    def _write_event(self, event: dict[str, Any]) -> None:
        self.result.events.append(event)
        self._write(self.writer.write_event, event)

    def _segment_marker(self, e: RigEvent) -> None:
        index = int(e.data.get("index", -1))
        seg = self.by_index.get(index)
        record: dict[str, Any] = seg.to_record() if seg is not None else {"index": index}
        phase = "start" if e.kind == "segment_start" else "end"
        record |= {
            "daq_time_ns": int(e.daq_time_ns),
            "phase": phase,
            "velocity_m_s": record.get("nominal_velocity_m_s", math.nan),
        }
        if phase == "end":
            record["completed"] = bool(e.data.get("completed", True))
        self._write(self.writer.write_segment, record)
        if phase == "start":
            self.started.add(index)
            self.current = seg
            self.current_start_ns = int(e.daq_time_ns)
        else:
            if record["completed"]:
                self.ended.add(index)
                self.result.segments_done = len(self.ended)

    def _snapshot(self) -> RunProgress:
        s = self.last_sample
        assert s is not None
        seg = self.current
        elapsed = self.result.duration_s
        if seg is not None:
            done_s = seg.t_start_s + max(
                0.0, min(seg.duration_s, (self.last_ns - self.current_start_ns) * 1e-9)
            )
        else:
            done_s = 0.0
        return RunProgress(
            segment=len(self.started),
            segments=len(self.plan.segments),
            label=seg.label if seg else "",
            kind=seg.kind if seg else "",
            velocity_m_s=_display_velocity(seg),
            cvv_current_A=float(s["cvv_current"]),
            valve1=not bool(s["valve1"]),  # coil energised = valve 1 closed
            valve2=bool(s["valve2"]),
            force_N=float(s["force"]),
            p_strut_Pa=float(s["p_strut"]),
            elapsed_s=elapsed,
            remaining_s=max(self.plan.duration_s - done_s, 0.0),
            samples=self.result.samples,
            safe=self.safe,
        )

    # --- the ways out --------------------------------------------------------------------------

    def record_abort(
        self, kind: str, reason: str, daq_time_ns: int | None, data: dict[str, Any] | None = None
    ) -> None:
        """Safe-state first (nothing matters more), then say why in the file: an event of
        ``kind`` (unless empty or "abort") and the ``abort`` event."""
        self._safe(reason)
        t = self.last_ns if daq_time_ns is None else daq_time_ns
        with suppress(Exception):
            if kind and kind != "abort":
                self._write_event(
                    {
                        "daq_time_ns": t,
                        "kind": kind,
                        "message": reason,
                        "severity": "error",
                        "data": dict(data or {}),
                    }
                )
            self._write_event(
                {
                    "daq_time_ns": t,
                    "kind": "abort",
                    "message": f"run aborted: {reason}",
                    "severity": "error",
                    "data": {"reason": reason, "cause": kind or "bench"},
                }
            )

    def _safe(self, reason: str) -> None:
        if self.safe:
            return
        self.safe = True
        self.plausibility.safe_state(self.last_ns)
        try:
            self.backend.safe_state(reason)
        finally:
            with suppress(Exception):
                self.writer.write_command(
                    {"daq_time_ns": self.last_ns, "kind": "safe_state", "reason": reason}
                )

    def finish(self, error: RigctlError | None, settle_s: float) -> None:
        """Safe state (if not yet), then record the settling actuator for ``settle_s``."""
        self._safe("run complete" if error is None else str(error.message))
        if not self.armed or not self.link_ok:
            return
        t_end = self.last_ns + round(settle_s * 1e9)
        wall_end = time.monotonic() + _SETTLE_WALL_MAX_S
        try:
            while time.monotonic() < wall_end:
                block = self.backend.poll(DEFAULT_POLL_S)
                self.handle(block, check=False)
                if self.last_ns >= t_end:
                    break
        except Exception as exc:  # the bench failing now must not cost the file
            with suppress(Exception):
                self._write_event(
                    {
                        "daq_time_ns": self.last_ns,
                        "kind": "note",
                        "message": f"telemetry after the safe state failed: {exc}",
                        "severity": "warning",
                        "data": {},
                    }
                )

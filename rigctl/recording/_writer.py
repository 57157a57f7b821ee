"""``RunWriter``: one MCAP file per bench run.

Channels (see ``schema``):

``/rig/samples``   every DAQ sample one ros2msg/CDR message (``rigctl_msgs/msg/Sample``);
                   log time = ``daq_time_ns``, publish time = host receive time, MCAP message
                   sequence = the sample's ``seq``. Units in the channel metadata (``units``).
``/rig/segments``  JSON: a ``phase="start"`` and a ``phase="end"`` marker per plan segment,
                   each with ``index`` and the segment's fields (``schema.SEGMENT_FIELDS``).
``/rig/events``    JSON: limits, faults, aborts, gaps, state changes, notes.
``/rig/commands``  JSON: what the host sent to the bench.
``/can/frames``    optional raw CAN frames (``write_frames``), log time = host time of the frame.

Metadata records carry the rig, calibration, procedure (with its hash), software, conventions,
seed, ...; attachments carry the procedure and rig files. The writer itself adds one metadata
record, ``recording``, when it finishes (how the file was closed, chunk length).

Crash safety: messages are gathered into chunks of ``chunk_duration_s`` of DAQ time (at 2 kHz
one chunk is 2000 samples, about 240 kB before zstd). A complete chunk is compressed, written
with its message indexes and flushed to the operating system at once, so a writer killed at any
moment loses at most the chunk it was filling (about one second); ``recover`` rebuilds the rest.
Metadata and attachments are written and flushed when added.

Writing is vectorised: a block of samples becomes its MCAP message records with a handful of
numpy assignments into a structured array (``_mcapio.SAMPLE_RECORD_DTYPE``), never a Python loop
per sample; at 2 kHz and 50x real time the writer must take 100 000 samples a second in stride.
"""

from __future__ import annotations

import json
import math
import signal
import threading
import time
from collections import defaultdict
from collections.abc import Iterable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from types import TracebackType
from typing import Any, BinaryIO

import numpy as np

from rigctl import __version__
from rigctl.errors import RecordingError
from rigctl.recording import _mcapio
from rigctl.recording.schema import (
    CDR_HEADER,
    COMMANDS_TOPIC,
    CONDITIONS_TOPIC,
    EVENTS_TOPIC,
    FRAME_SCHEMA_NAME,
    FRAME_SCHEMA_TEXT,
    FRAMES_TOPIC,
    SAMPLE_DTYPE,
    SAMPLE_SCHEMA_NAME,
    SAMPLE_SCHEMA_TEXT,
    SAMPLE_UNITS,
    SAMPLES_TOPIC,
    SEGMENT_PHASES,
    SEGMENTS_TOPIC,
    json_channel_schema,
    json_channel_units,
)

#: a chunk is closed at this size even inside its time span (a 10 kHz DAQ gives 1.2 MB/s)
MAX_CHUNK_BYTES = 8 * 1024 * 1024
#: allowed chunk durations [s]: shorter chunks compress badly, longer ones lose more on a kill
CHUNK_DURATION_RANGE_S = (0.01, 60.0)
SIGN_CONVENTION = (
    "displacement, velocity and force positive in compression (strut shortening); "
    "displacement 0 at the charge position"
)
TIME_CONVENTION = "log_time = DAQ time of the sample [ns]; publish_time = host receive time [ns]"

#: wall clock for closing chunks a slow bench leaves open (not for any recorded time)
_wall_clock = time.monotonic

_FRAME_FIXED = "<I??xxI"  # arbitration_id, is_fd, is_rx, padding to 4, data length
_CLOSED_TEXT_MAX = 500  # characters of the exception kept in the "recording" metadata


def _json_default(value: Any) -> Any:
    """numpy scalars and arrays, paths and sets as plain JSON values."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (Path, set, frozenset, tuple)):
        return str(value) if isinstance(value, Path) else list(value)
    raise TypeError(f"{type(value).__name__} is not JSON-serialisable")


def _finite(value: Any) -> Any:
    """JSON has no NaN or infinity: they become null (Foxglove's JSON parser rejects them)."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    return value


def encode_json(record: Mapping[str, Any], topic: str) -> bytes:
    """The JSON bytes of a record; ``RecordingError`` if it cannot be encoded."""
    try:
        try:
            text = json.dumps(record, default=_json_default, allow_nan=False)
        except ValueError:
            plain = json.loads(json.dumps(record, default=_json_default))
            text = json.dumps(_finite(plain), allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise RecordingError(f"{topic} record is not JSON-serialisable: {exc}") from None
    return text.encode()


@contextmanager
def _sigint_deferred() -> Iterator[None]:
    """Hold a Ctrl-C back while the file's summary is written (a second Ctrl-C must not leave
    a half-written footer), then deliver it."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    received: list[int] = []
    try:
        previous = signal.signal(signal.SIGINT, lambda signum, frame: received.append(signum))
    except ValueError:  # not in the main interpreter
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        if received:
            signal.raise_signal(signal.SIGINT)


class _Chunk:
    """The chunk being filled: record bytes, per-channel (log time, offset) lists."""

    def __init__(self) -> None:
        self.pieces: list[bytes] = []
        self.size = 0
        self.count = 0
        #: DAQ time that opened the chunk (samples and JSON records only; frames run on the
        #: host clock and never decide when a chunk is complete)
        self.t0: int | None = None
        self.start_time: int | None = None
        self.end_time: int | None = None
        self.times: dict[int, list[np.ndarray]] = defaultdict(list)
        self.offsets: dict[int, list[np.ndarray]] = defaultdict(list)
        self.opened = _wall_clock()

    def add(self, channel_id: int, data: bytes, times: np.ndarray, offsets: np.ndarray) -> None:
        if self.count == 0:
            self.opened = _wall_clock()
        self.times[channel_id].append(times)
        self.offsets[channel_id].append(offsets + self.size)
        self.pieces.append(data)
        self.size += len(data)
        self.count += len(times)
        low, high = int(times.min()), int(times.max())
        self.start_time = low if self.start_time is None else min(self.start_time, low)
        self.end_time = high if self.end_time is None else max(self.end_time, high)


class RunWriter:
    """Writes one run to one MCAP file.

    State machine: ``start()`` (or entering the ``with`` block) opens the file; then
    ``add_metadata``, ``add_attachment``, ``write_samples``, ``write_segment``, ``write_event``,
    ``write_command`` and ``write_frames`` in any order; ``finish()`` writes the summary and
    footer. Used as a context manager it finishes the file on any way out, exceptions included,
    so nothing already recorded is lost. Calls out of order raise ``RecordingError``.

    ``chunk_duration_s``: DAQ time per chunk [s], the most a killed writer loses.
    ``overwrite``: replace an existing file (by default an existing file is never touched).
    """

    def __init__(
        self,
        path: str | Path,
        *,
        chunk_duration_s: float = 1.0,
        overwrite: bool = False,
    ) -> None:
        low, high = CHUNK_DURATION_RANGE_S
        if not (low <= chunk_duration_s <= high):
            raise RecordingError(
                "chunk duration out of range",
                field="chunk_duration_s",
                value=chunk_duration_s,
                allowed=f"{low}–{high} s",
            )
        self.path = Path(path)
        self.chunk_duration_s = float(chunk_duration_s)
        self._chunk_ns = round(chunk_duration_s * 1e9)
        self._overwrite = overwrite
        self._state = "new"
        self._file: BinaryIO | None = None
        self._sink: _mcapio.McapSink | None = None
        self._chunk = _Chunk()
        self._channels: dict[str, int] = {}
        self._sequence: dict[int, int] = defaultdict(int)
        self._last_daq_ns = 0
        #: host - DAQ time of the latest sample [ns]; None before the first sample
        self._host_offset_ns: int | None = None
        self._pending_frames: list[tuple[int, int, bytes, bool, bool]] = []
        self.sample_count = 0
        self.chunk_count = 0

    # --- state machine -------------------------------------------------------------------------

    @property
    def state(self) -> str:
        """``new``, ``recording`` or ``finished``."""
        return self._state

    def _require_recording(self, what: str) -> _mcapio.McapSink:
        if self._state != "recording" or self._sink is None:
            hint = "call start() first" if self._state == "new" else "the file is already finished"
            raise RecordingError(
                f"cannot {what}: writer is {self._state}", file=self.path, hint=hint
            )
        return self._sink

    def start(self) -> RunWriter:
        """Create the file and write the header, schemas and channels."""
        if self._state != "new":
            raise RecordingError(f"cannot start: writer is {self._state}", file=self.path)
        try:
            self._file = open(self.path, "wb" if self._overwrite else "xb")  # noqa: SIM115
        except FileExistsError:
            raise RecordingError(
                "file exists; refusing to overwrite a recorded run",
                file=self.path,
                hint="choose another --out directory or remove the file",
            ) from None
        except OSError as exc:
            raise RecordingError(
                f"cannot create the run file: {exc.strerror}", file=self.path
            ) from None
        import mcap

        sink = _mcapio.McapSink(self._file)
        self._sink = sink
        sink.start(profile="", library=f"rigctl {__version__}; mcap {mcap.__version__}")
        sample_schema = sink.add_schema(SAMPLE_SCHEMA_NAME, "ros2msg", SAMPLE_SCHEMA_TEXT.encode())
        self._channels[SAMPLES_TOPIC] = sink.add_channel(
            SAMPLES_TOPIC,
            "cdr",
            sample_schema,
            {
                "units": json.dumps(SAMPLE_UNITS),
                "sign_convention": SIGN_CONVENTION,
                "time": TIME_CONVENTION,
                "missing": "a missing or dropped-out sensor reads NaN",
            },
        )
        for topic in (SEGMENTS_TOPIC, EVENTS_TOPIC, COMMANDS_TOPIC):
            name, schema = json_channel_schema(topic)
            schema_id = sink.add_schema(name, "jsonschema", json.dumps(schema).encode())
            self._channels[topic] = sink.add_channel(
                topic,
                "json",
                schema_id,
                {
                    "units": json.dumps(json_channel_units(topic)),
                    "time": "log_time = daq_time_ns of the record [ns]",
                },
            )
        sink.flush()
        self._state = "recording"
        return self

    def finish(self, *, closed: str = "normally") -> None:
        """Write the last chunk, the summary and the footer, and close the file. Idempotent."""
        if self._state != "recording" or self._sink is None or self._file is None:
            self._state = "finished"
            return
        self._state = "finished"
        sink, stream = self._sink, self._file
        with _sigint_deferred():
            try:
                self._flush_frames(self._host_offset_ns or 0)
                self._close_chunk(sink)
                sink.add_metadata(
                    "recording",
                    {
                        "closed": closed,
                        "chunk_duration_s": repr(self.chunk_duration_s),
                        "samples": str(self.sample_count),
                        "writer": f"rigctl {__version__}",
                    },
                )
                sink.finish()
            except OSError as exc:
                raise RecordingError(
                    f"cannot finish the run file: {exc.strerror}",
                    file=self.path,
                    hint="run `rigctl recover` on it",
                ) from None
            finally:
                stream.close()

    def __enter__(self) -> RunWriter:
        if self._state == "new":
            self.start()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        closed = "normally" if exc is None else f"after {type(exc).__name__}: {exc}"
        self.finish(closed=closed[:_CLOSED_TEXT_MAX])

    # --- records -------------------------------------------------------------------------------

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """One MCAP metadata record (rig, calibration, procedure, software, conventions, seed,
        model parameters, gas charge, ...): string keys to string values."""
        sink = self._require_recording("add metadata")
        if not isinstance(name, str) or not name:
            raise RecordingError("metadata name must be a non-empty string", value=name)
        for key, value in data.items():
            if not isinstance(key, str) or not isinstance(value, str):
                raise RecordingError(
                    "metadata keys and values must be strings",
                    field=f"{name}.{key}",
                    value=value,
                    hint="format numbers with repr() and structures with json.dumps()",
                )
        sink.add_metadata(name, dict(data))

    def add_attachment(
        self, name: str, data: bytes, media_type: str = "application/octet-stream"
    ) -> None:
        """Attach a file (the procedure, the rig file, a charge record) under ``name``."""
        sink = self._require_recording("add an attachment")
        if not isinstance(name, str) or not name:
            raise RecordingError("attachment name must be a non-empty string", value=name)
        if not isinstance(data, (bytes, bytearray, memoryview)):
            raise RecordingError(
                "attachment data must be bytes", field=name, value=type(data).__name__
            )
        sink.add_attachment(
            name, media_type, bytes(data), log_time=self._last_daq_ns, create_time=time.time_ns()
        )

    def write_samples(self, block: np.ndarray, host_time_ns: np.ndarray) -> None:
        """Record a block of samples (``SAMPLE_DTYPE``) with the host receive time of each
        [ns]. Samples normally come in DAQ-time order; a late one is kept where it came (the
        reader sorts by DAQ time), never dropped."""
        self._require_recording("write samples")
        if not isinstance(block, np.ndarray) or block.dtype != SAMPLE_DTYPE or block.ndim != 1:
            raise RecordingError(
                "sample block must be a 1-D numpy array of SAMPLE_DTYPE",
                value=getattr(block, "dtype", type(block).__name__),
            )
        host = np.asarray(host_time_ns)
        if host.shape != block.shape:
            raise RecordingError(
                "host_time_ns must have one entry per sample",
                value=host.shape,
                allowed=str(block.shape),
            )
        n = len(block)
        if n == 0:
            return
        if int(block["daq_time_ns"].min()) < 0 or int(host.min()) < 0:
            raise RecordingError(
                "sample times must not be negative (MCAP times are unsigned nanoseconds)",
                field="daq_time_ns",
                value=int(min(block["daq_time_ns"].min(), host.min())),
            )
        records = np.empty(n, dtype=_mcapio.SAMPLE_RECORD_DTYPE)
        records["opcode"] = _mcapio.Opcode.MESSAGE
        records["length"] = _mcapio.SAMPLE_RECORD_LENGTH
        records["channel_id"] = self._channels[SAMPLES_TOPIC]
        records["sequence"] = block["seq"]
        records["log_time"] = block["daq_time_ns"]
        records["publish_time"] = host
        records["cdr_header"] = _mcapio.CDR_HEADER_U32
        records["sample"] = block
        times = records["log_time"]
        ordered = n < 2 or bool(np.all(times[1:] >= times[:-1]))
        item = records.itemsize
        channel_id = self._channels[SAMPLES_TOPIC]
        i = 0
        while i < n:
            chunk = self._chunk
            if chunk.t0 is None:
                chunk.t0 = int(times[i])
            limit = chunk.t0 + self._chunk_ns
            if ordered:
                cut = int(np.searchsorted(times[i:], limit, side="left"))
            else:
                beyond = times[i:] >= limit
                cut = int(np.argmax(beyond)) if beyond.any() else n - i
            if cut:
                part = records[i : i + cut]
                chunk.add(
                    channel_id,
                    part.tobytes(),
                    times[i : i + cut].copy(),
                    np.arange(cut, dtype=np.int64) * item,
                )
                i += cut
            if i < n:
                self._close_chunk(self._sink)
        self.sample_count += n
        self._last_daq_ns = int(times[-1])
        self._host_offset_ns = int(host[-1]) - self._last_daq_ns
        if self._pending_frames:
            self._flush_frames(self._host_offset_ns)
        self._maybe_close_chunk()

    def write_segment(self, record: Mapping[str, Any]) -> None:
        """A segment marker: ``daq_time_ns``, ``index``, ``phase`` ("start" or "end") and the
        segment's fields (``schema.SEGMENT_FIELDS``: kind, label, velocity_m_s, cvv_current_A,
        valve1, valve2, ...). The reader joins the start and end markers of each index."""
        self._require_recording("write a segment")
        index = record.get("index")
        if not isinstance(index, (int, np.integer)) or isinstance(index, bool):
            raise RecordingError("segment record needs an integer 'index'", value=index)
        if record.get("phase") not in SEGMENT_PHASES:
            raise RecordingError(
                "segment record needs a 'phase'",
                field="phase",
                value=record.get("phase"),
                allowed=" | ".join(SEGMENT_PHASES),
            )
        self._write_json(SEGMENTS_TOPIC, record)

    def write_event(self, record: Mapping[str, Any]) -> None:
        """An event (``schema.EVENT_FIELDS``: daq_time_ns, kind, message, severity, data)."""
        self._require_recording("write an event")
        self._write_json(EVENTS_TOPIC, record)

    def write_command(self, record: Mapping[str, Any]) -> None:
        """A command sent to the bench (``daq_time_ns``, ``kind`` and its fields)."""
        self._require_recording("write a command")
        self._write_json(COMMANDS_TOPIC, record)

    def write_condition(self, record: Mapping[str, Any]) -> None:
        """A slow test condition (``schema.CONDITION_FIELDS``: daq_time_ns, window_s, samples,
        temperature_K). The ``/rig/conditions`` channel is added with the first record."""
        sink = self._require_recording("write a condition")
        if CONDITIONS_TOPIC not in self._channels:
            name, schema = json_channel_schema(CONDITIONS_TOPIC)
            schema_id = sink.add_schema(name, "jsonschema", json.dumps(schema).encode())
            self._channels[CONDITIONS_TOPIC] = sink.add_channel(
                CONDITIONS_TOPIC,
                "json",
                schema_id,
                {
                    "units": json.dumps(json_channel_units(CONDITIONS_TOPIC)),
                    "time": "log_time = daq_time_ns of the window's first sample [ns]",
                },
            )
        self._write_json(CONDITIONS_TOPIC, record)

    def write_frames(self, frames: Iterable[Any]) -> None:
        """Raw CAN frames: objects (or tuples in this order) with ``host_time_ns``,
        ``arbitration_id``, ``data``, ``is_fd`` and ``direction`` ("rx" or "tx").

        A frame carries host time only. Its publish time is that host time; its log time is
        the host time moved onto the DAQ clock by the latest sample's (host - DAQ) offset, so
        frames and samples share one timeline in Foxglove (to within the receive jitter).
        Frames that come before the first sample wait for it (or for ``finish``)."""
        self._require_recording("write frames")
        for frame in frames:
            if isinstance(frame, tuple):
                host_time_ns, arbitration_id, data, is_fd, direction = frame
            else:
                host_time_ns, arbitration_id, data = (
                    frame.host_time_ns,
                    frame.arbitration_id,
                    frame.data,
                )
                is_fd, direction = frame.is_fd, frame.direction
            self._pending_frames.append(
                (
                    int(host_time_ns),
                    int(arbitration_id),
                    bytes(data),
                    bool(is_fd),
                    direction == "rx",
                )
            )
        if self._host_offset_ns is not None:
            self._flush_frames(self._host_offset_ns)

    def _flush_frames(self, offset_ns: int) -> None:
        import struct

        frames, self._pending_frames = self._pending_frames, []
        if not frames or self._sink is None:
            return
        sink = self._sink
        channel_id = self._channels.get(FRAMES_TOPIC)
        if channel_id is None:
            schema_id = sink.add_schema(FRAME_SCHEMA_NAME, "ros2msg", FRAME_SCHEMA_TEXT.encode())
            channel_id = sink.add_channel(
                FRAMES_TOPIC,
                "cdr",
                schema_id,
                {
                    "time": "publish_time = host time of the frame [ns]; log_time = that host "
                    "time on the DAQ clock (offset from the latest sample)"
                },
            )
            self._channels[FRAMES_TOPIC] = channel_id
        fixed = struct.Struct(_FRAME_FIXED)
        pieces: list[bytes] = []
        times: list[int] = []
        offsets: list[int] = []
        size = 0
        sequence = self._sequence[channel_id]
        for host_time_ns, arbitration_id, payload, is_fd, is_rx in frames:
            body = CDR_HEADER + fixed.pack(arbitration_id, is_fd, is_rx, len(payload)) + payload
            log_time = max(0, host_time_ns - offset_ns)
            record = _mcapio.encode_message(channel_id, sequence, log_time, host_time_ns, body)
            sequence += 1
            pieces.append(record)
            times.append(log_time)
            offsets.append(size)
            size += len(record)
        self._sequence[channel_id] = sequence
        self._chunk.add(
            channel_id,
            b"".join(pieces),
            np.asarray(times, dtype=np.int64),
            np.asarray(offsets, dtype=np.int64),
        )
        self._maybe_close_chunk()

    # --- chunks --------------------------------------------------------------------------------

    def _write_json(self, topic: str, record: Mapping[str, Any]) -> None:
        if not isinstance(record, Mapping):
            raise RecordingError(f"{topic} record must be a dict", value=type(record).__name__)
        daq_time = record.get("daq_time_ns")
        if not isinstance(daq_time, (int, np.integer)) or isinstance(daq_time, bool):
            raise RecordingError(
                f"{topic} record needs an integer 'daq_time_ns' [ns]", value=daq_time
            )
        log_time = int(daq_time)
        host = record.get("host_time_ns", log_time)
        if log_time < 0 or not isinstance(host, (int, np.integer)) or host < 0:
            raise RecordingError(
                f"{topic} record times must be non-negative integers [ns]",
                field="daq_time_ns",
                value=(log_time, host),
            )
        data = encode_json(record, topic)
        channel_id = self._channels[topic]
        chunk = self._chunk
        if chunk.t0 is not None and log_time >= chunk.t0 + self._chunk_ns:
            self._close_chunk(self._sink)
            chunk = self._chunk
        if chunk.t0 is None:
            chunk.t0 = log_time
        message = _mcapio.encode_message(
            channel_id, self._sequence[channel_id], log_time, int(host), data
        )
        self._sequence[channel_id] += 1
        chunk.add(
            channel_id,
            message,
            np.array([log_time], dtype=np.int64),
            np.zeros(1, dtype=np.int64),
        )
        self._maybe_close_chunk()

    def _maybe_close_chunk(self) -> None:
        """Close the chunk when it is large, or has been open a chunk duration of wall time
        (a slow or stalled bench must not hold recorded messages back)."""
        chunk = self._chunk
        if chunk.count and (
            chunk.size >= MAX_CHUNK_BYTES or _wall_clock() - chunk.opened >= self.chunk_duration_s
        ):
            self._close_chunk(self._sink)

    def _close_chunk(self, sink: _mcapio.McapSink | None) -> None:
        chunk = self._chunk
        self._chunk = _Chunk()
        if sink is None or chunk.count == 0:
            return
        assert chunk.start_time is not None and chunk.end_time is not None
        indexes = {
            cid: (np.concatenate(chunk.times[cid]), np.concatenate(chunk.offsets[cid]))
            for cid in chunk.times
        }
        try:
            sink.write_chunk(
                b"".join(chunk.pieces),
                start_time=chunk.start_time,
                end_time=chunk.end_time,
                indexes=indexes,
            )
        except OSError as exc:
            raise RecordingError(
                f"cannot write to the run file: {exc.strerror}", file=self.path
            ) from None
        self.chunk_count += 1

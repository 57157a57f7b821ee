"""``RunWriter``: one MCAP file per bench run.

Channels (see ``schema``):

``/rig/samples``   every DAQ sample one ros2msg/CDR message (``rigctl_msgs/msg/Sample``);
                   log time = ``daq_time_ns`` on the file's time base (below), publish time =
                   host receive time, MCAP message sequence = the sample's ``seq``. Units in the
                   channel metadata (``units``).
``/rig/segments``  JSON: a ``phase="start"`` and a ``phase="end"`` marker per plan segment,
                   each with ``index`` and the segment's fields (``schema.SEGMENT_FIELDS``).
``/rig/events``    JSON: limits, faults, aborts, gaps, state changes, notes.
``/rig/commands``  JSON: what the host sent to the bench.
``/can/frames``    optional raw CAN frames (``write_frames``), log time = host time of the frame
                   on the DAQ clock.

Metadata records carry the rig, calibration, procedure (with its hash), software, conventions,
seed, ...; attachments carry the procedure and rig files. The writer itself adds two metadata
records: ``time_base`` with the first sample, and ``recording`` when it finishes (how the file
was closed, chunk length).

Time base (file layout 2, ``schema.time_base_offset_ns``): every log time is the message's DAQ
time plus one integer offset, ``log_time = daq_time_ns + offset_ns``, so the file sits on the
wall clock (UTC) and every DAQ interval stays exact to the nanosecond. The offset is fixed when
the first sample block comes: by default the host's system clock then, against that block's
latest sample (``utc_clock``: another clock, the UTC of the first sample when it is known, or
None for log time = DAQ time), and written as the ``time_base`` record before the first chunk.

Message order: every message is written in log-time order, across all channels (``mcap doctor
--strict-message-order`` is clean). The runner writes a block's segment markers, events and
commands after the block's samples, with DAQ times inside the block, so a chunk is written only
once the block after its end has come: the messages given so far wait in ``_Pending`` and a
chunk is built from those before its end time, sorted by log time (a record at a sample's time
after the sample). A message that comes later still than that (a sample older than a chunk
already written) is written with the latest log time in the file, never dropped: its own DAQ
time stays in its payload (``daq_time_ns``), which is what the reader uses.

Crash safety: messages are gathered into chunks of ``chunk_duration_s`` of DAQ time (at 2 kHz
one chunk is 2000 samples, about 240 kB before zstd). A complete chunk is compressed, written
with its message indexes and flushed to the operating system at once, so a writer killed at any
moment loses at most the chunk it was filling and the block after it (about one second);
``recover`` rebuilds the rest. Metadata and attachments are written and flushed when added.

Storage failures (disk full, the file or its folder removed, an I/O error) are faults like any
other. The first one raises ``StorageError`` (exit 3) from the write that met it, so the runner
makes the bench safe; from then on the writer keeps what it is given in memory, and ``finish``
writes as much as the storage takes: a write that failed half-way is cut back to the last
complete record (``McapSink.rollback``), then every record kept in memory, or failing that only
the segments, events and commands, is written with the summary and footer. What could not be
written, and whether the file still has its footer, is in ``outcome`` / ``outcome_text``. A file
removed while recording is noticed within ``STORAGE_CHECK_S`` (its inode has no link left, or
the path now names another file), finished in the still-open inode and copied back to its path
(the folder is made again if it went too).

Writing is vectorised: a block of samples becomes its MCAP message records with a handful of
numpy assignments into a structured array (``_mcapio.SAMPLE_RECORD_DTYPE``), never a Python loop
per sample; a chunk is rebased, ordered and joined with a few numpy operations and one join per
record that is not a sample. At 2 kHz and 50x real time the writer must take 100 000 samples a
second in stride.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import threading
import time
from collections import defaultdict
from collections.abc import Callable, Iterable, Iterator, Mapping
from contextlib import contextmanager, suppress
from pathlib import Path
from types import TracebackType
from typing import Any, BinaryIO

import numpy as np

from rigctl import __version__
from rigctl.errors import RecordingError, StorageError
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
    TIME_BASE_LAYOUT,
    TIME_BASE_METADATA,
    json_channel_schema,
    json_channel_units,
    utc_text,
)

#: a chunk is closed at this size even inside its time span (a 10 kHz DAQ gives 1.2 MB/s)
MAX_CHUNK_BYTES = 8 * 1024 * 1024
#: allowed chunk durations [s]: shorter chunks compress badly, longer ones lose more on a kill
CHUNK_DURATION_RANGE_S = (0.01, 60.0)
SIGN_CONVENTION = (
    "displacement, velocity and force positive in compression (strut shortening); "
    "displacement 0 at the charge position"
)
TIME_CONVENTION = (
    "log_time = daq_time_ns + time_base.offset_ns [ns] (UTC since 1970 when time_base.log_time "
    "is utc; DAQ intervals exact); publish_time = host receive time [ns]"
)
#: the channel metadata ``time`` of the JSON channels
RECORD_TIME_CONVENTION = "log_time = daq_time_ns of the record + time_base.offset_ns [ns]"
#: a DAQ time later than any run's [ns]
_END_OF_TIME = 2**63 - 1

#: wall clock for closing chunks a slow bench leaves open (not for any recorded time)
_wall_clock = time.monotonic
#: how often (wall clock) the writer checks that its file is still where it was made [s]
STORAGE_CHECK_S = 0.5

_FRAME_FIXED = "<I??xxI"  # arbitration_id, is_fd, is_rx, padding to 4, data length
_CLOSED_TEXT_MAX = 500  # characters of the exception kept in the "recording" metadata


#: compressed / raw size of a chunk of samples, an upper bound for the free-space check:
#: the sample runs of the realistic bench compress to 0.39 at zstd level -1 (noisy float64
#: readings; 0.40 for the 2 kHz damping envelope); 0.5 leaves room for noisier sensors
_SAMPLE_COMPRESSION_BOUND = 0.5
#: per-chunk bytes besides the messages (chunk header, index headers, chunk index) [B]
_CHUNK_OVERHEAD_BYTES = 400
#: the file's fixed part: header, schemas, channels, summary, footer [B]
_FILE_OVERHEAD_BYTES = 64 * 1024


def predicted_file_bytes(
    samples: int, *, other_bytes: int = 0, chunk_duration_s: float = 1.0, rate_hz: float
) -> int:
    """An upper estimate of a run file's size [B]: ``samples`` sample messages (each one
    compressed record and one uncompressed 16-byte index entry), one chunk per
    ``chunk_duration_s`` at ``rate_hz``, and ``other_bytes`` of metadata and attachments."""
    record = _mcapio.SAMPLE_RECORD_DTYPE.itemsize * _SAMPLE_COMPRESSION_BOUND
    chunks = samples / max(rate_hz * chunk_duration_s, 1.0) + 1
    return int(
        samples * (record + _mcapio.MESSAGE_INDEX_ENTRY_SIZE)
        + chunks * _CHUNK_OVERHEAD_BYTES
        + other_bytes
        + _FILE_OVERHEAD_BYTES
    )


#: space kept allocated beyond the end of the file for finishing it, at least [B]
_RESERVE_MIN_BYTES = 256 * 1024
#: summary bytes per chunk (its chunk index) [B], for the reserve
_SUMMARY_BYTES_PER_CHUNK = 160
_FALLOC_FL_KEEP_SIZE = 1  # linux/falloc.h


def _reserve(fd: int, offset: int, length: int) -> bool:
    """Allocate ``length`` bytes from ``offset`` without changing the file size (Linux
    ``fallocate(FALLOC_FL_KEEP_SIZE)``); False where the system or file system cannot, and
    ``OSError`` (ENOSPC) when the disk has not that much left."""
    global _fallocate
    if _fallocate is None:
        return False
    if _fallocate is _UNSET:
        try:
            import ctypes
            import sys

            if not sys.platform.startswith("linux"):
                raise OSError
            libc = ctypes.CDLL(None, use_errno=True)
            func = libc.fallocate
            func.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_int64, ctypes.c_int64]
            func.restype = ctypes.c_int
            _fallocate = func
        except (OSError, AttributeError):
            _fallocate = None
            return False
    import ctypes

    if _fallocate(fd, _FALLOC_FL_KEEP_SIZE, offset, length) == 0:  # type: ignore[operator]
        return True
    errno = ctypes.get_errno()
    import errno as _errno

    if errno in (_errno.ENOSPC, _errno.EDQUOT):
        raise OSError(errno, os.strerror(errno))
    return False  # EOPNOTSUPP and the like: no reserve on this file system


_UNSET: Any = object()
_fallocate: Any = _UNSET


def _os_text(exc: OSError) -> str:
    """``No space left on device (errno 28)``: what an operating-system error says."""
    text = exc.strerror or str(exc)
    return f"{text} (errno {exc.errno})" if exc.errno else text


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


#: a message that is not a sample, waiting for its chunk: (DAQ-clock time [ns], channel id,
#: sequence, publish time [ns], data)
_Other = tuple[int, int, int, int, bytes]


class _Pending:
    """Messages given to the writer and not yet in a chunk, on the DAQ clock (``log_time`` =
    DAQ time until ``_Chunk.build`` rebases it): the sample records in one buffer of
    ``SAMPLE_RECORD_DTYPE`` rows, the other messages one by one.

    The buffer is allocated with the fields every sample record shares (opcode, length,
    channel, CDR header) already set, and reused: a block only copies in its sample bytes, its
    ``seq``, DAQ and host times (a few strided copies, no structured-dtype conversion)."""

    def __init__(self, sample_channel: int = 0) -> None:
        self.sample_channel = sample_channel
        self._allocate(0)
        self.n = 0  # sample records held
        #: the records held are in DAQ-time order (then a cut is a binary search)
        self.ordered = True
        self.others: list[_Other] = []
        self.size = 0
        self.count = 0
        #: earliest DAQ time held (the chunk's start once it is written)
        self.t0: int | None = None
        self.opened = _wall_clock()

    def _allocate(self, capacity: int) -> None:
        buf = np.empty(capacity, dtype=_mcapio.SAMPLE_RECORD_DTYPE)
        buf["opcode"] = _mcapio.Opcode.MESSAGE
        buf["length"] = _mcapio.SAMPLE_RECORD_LENGTH
        buf["channel_id"] = self.sample_channel
        buf["cdr_header"] = _mcapio.CDR_HEADER_U32
        self._buf = buf
        self._rows = buf.view(_ROW_DTYPE)  # whole records as opaque bytes, for moving rows
        self._body = self._rows["body"]
        self._seq = buf["sequence"]
        self._log = buf["log_time"]
        self._pub = buf["publish_time"]

    def records(self) -> np.ndarray:
        """The sample records held (a view of the buffer)."""
        return self._buf[: self.n]

    def add_samples(self, block: np.ndarray, host: np.ndarray, low: int, ordered: bool) -> None:
        """Copy a block in; ``low``: its earliest DAQ time, ``ordered``: in DAQ-time order."""
        n = len(block)
        a, b = self.n, self.n + n
        if b > len(self._buf):
            rows = self._rows[:a].copy()
            self._allocate(max(b, 2 * len(self._buf), _SAMPLE_BUFFER_ROWS))
            self._rows[:a] = rows
        if not block.flags.c_contiguous:
            block = np.ascontiguousarray(block)
        times = block["daq_time_ns"]
        self._body[a:b] = block.view(self._body.dtype)
        self._seq[a:b] = block["seq"]
        self._log[a:b] = times
        self._pub[a:b] = host
        if self.ordered and (not ordered or (a and int(times[0]) < int(self._log[a - 1]))):
            self.ordered = False
        self.n = b
        self._seen(low, n, n * _mcapio.SAMPLE_RECORD_DTYPE.itemsize)

    def _seen(self, low: int, n: int, size: int) -> None:
        if self.count == 0:
            self.opened = _wall_clock()
        self.t0 = low if self.t0 is None else min(self.t0, low)
        self.count += n
        self.size += size

    def add_other(self, other: _Other) -> None:
        self.others.append(other)
        self._seen(other[0], 1, len(other[4]) + _OTHER_OVERHEAD)

    def split(self, cut: int | None) -> _Pending:
        """Take the messages before DAQ time ``cut`` (all when None) out of this one."""
        taken = _Pending(self.sample_channel)
        taken.opened = self.opened
        n = self.n
        log = self._log[:n]
        if cut is None:
            keep = np.zeros(n, bool) if not self.ordered else None
            k = n
        elif self.ordered:
            keep, k = None, int(np.searchsorted(log, cut, side="left"))
        else:
            keep = log >= cut
            k = n - int(np.count_nonzero(keep))
        if keep is None:
            taken._adopt(self._buf[:k].copy(), ordered=True)
            rest = self._rows[k:n].copy() if k < n else None
        else:
            taken._adopt(self._buf[:n][~keep], ordered=False)
            rest = self._rows[:n][keep] if k < n else None
        self.n = 0 if rest is None else len(rest)
        if rest is not None:
            self._rows[: self.n] = rest
            times = self._log[: self.n]
            self.ordered = self.n < 2 or bool((times[1:] >= times[:-1]).all())
        else:
            self.ordered = True
        if cut is None:
            taken.others, self.others = self.others, []
        else:
            taken.others = [o for o in self.others if o[0] < cut]
            self.others = [o for o in self.others if o[0] >= cut]
        for pending in (taken, self):
            pending.count = pending.n + len(pending.others)
            pending.size = pending.n * _mcapio.SAMPLE_RECORD_DTYPE.itemsize + sum(
                len(o[4]) + _OTHER_OVERHEAD for o in pending.others
            )
            lows = [int(pending._log[: pending.n].min())] if pending.n else []
            lows += [o[0] for o in pending.others]
            pending.t0 = min(lows) if lows else None
        self.opened = _wall_clock()
        return taken

    def _adopt(self, records: np.ndarray, *, ordered: bool) -> None:
        """Hold exactly ``records`` (a chunk's samples, owned)."""
        self._buf = records
        self._log = records["log_time"]
        self.n = len(records)
        self.ordered = ordered or self.n < 2 or bool((self._log[1:] >= self._log[:-1]).all())


#: sample records the buffer starts with (about 4 s at 2 kHz)
_SAMPLE_BUFFER_ROWS = 8192
#: a sample record as its header and its CDR body, both opaque bytes
_HEAD_BYTES = _mcapio.SAMPLE_RECORD_DTYPE.itemsize - SAMPLE_DTYPE.itemsize
_ROW_DTYPE = np.dtype(
    {
        "names": ["head", "body"],
        "formats": [f"V{_HEAD_BYTES}", f"V{SAMPLE_DTYPE.itemsize}"],
        "offsets": [0, _HEAD_BYTES],
        "itemsize": _mcapio.SAMPLE_RECORD_DTYPE.itemsize,
    }
)


#: bytes of a message record besides its data (prefix and message header)
_OTHER_OVERHEAD = _mcapio.RECORD_PREFIX.size + _mcapio.MESSAGE_HEADER.size


class _Chunk:
    """One chunk's records, built in log-time order, with its message indexes.

    ``build`` rebases the DAQ-clock times on the file's time base (``log_time = DAQ time +
    offset``, exact integers), raises any time below ``floor`` (the latest log time already in
    the file) to it, so that the file's messages never go back in time, and interleaves the
    other messages with the sample records by log time (a record at the time of a sample comes
    after it)."""

    def __init__(
        self,
        data: bytes,
        indexes: dict[int, tuple[np.ndarray, np.ndarray]],
        start_time: int,
        end_time: int,
        samples: int,
        others: list[tuple[int, int, bytes]],
    ) -> None:
        self.data = data
        self.indexes = indexes
        self.start_time = start_time
        self.end_time = end_time
        self.sample_messages = samples
        #: the other messages' (channel id, log time, record bytes), in order
        self.others = others
        self.count = samples + len(others)

    @classmethod
    def build(
        cls, pending: _Pending, offset_ns: int, floor: int, sample_channel: int
    ) -> _Chunk | None:
        records = pending.records()  # owned by ``pending`` (``_Pending.split``)
        n = len(records)
        if n == 0 and not pending.others:
            return None
        times = records["log_time"]
        if not pending.ordered:
            records = records[np.argsort(times, kind="stable")]
            times = records["log_time"]
        times += offset_ns
        np.maximum(times, floor, out=times)
        others = sorted(pending.others, key=lambda o: o[0])
        item = records.itemsize
        body = records.tobytes()
        if not others:
            offsets = np.arange(n, dtype=np.int64) * item
            start = int(times[0])
            end = int(times[-1])
            indexes = {sample_channel: (times.copy(), offsets)}
            return cls(body, indexes, start, end, n, [])
        other_times = [max(t + offset_ns, floor) for t, *_ in others]
        encoded = [
            _mcapio.encode_message(cid, seq, log, publish, data)
            for log, (_, cid, seq, publish, data) in zip(other_times, others, strict=True)
        ]
        at = np.searchsorted(times, np.asarray(other_times, dtype=np.int64), side="right")
        lengths = np.fromiter((len(e) for e in encoded), np.int64, len(encoded))
        before = np.concatenate(([0], np.cumsum(lengths)))  # other bytes before other j
        # each sample moves by the bytes of the other messages placed before it
        shift = before[np.searchsorted(at, np.arange(n), side="right")]
        sample_offsets = np.arange(n, dtype=np.int64) * item + shift
        other_offsets = at * item + before[:-1]
        pieces: list[bytes] = []
        previous = 0
        for j, k in enumerate(at.tolist()):
            if k > previous:
                pieces.append(body[previous * item : k * item])
                previous = k
            pieces.append(encoded[j])
        pieces.append(body[previous * item :])
        grouped: dict[int, tuple[list[int], list[int]]] = {}
        for j, (_, cid, *_rest) in enumerate(others):
            entry = grouped.setdefault(cid, ([], []))
            entry[0].append(other_times[j])
            entry[1].append(int(other_offsets[j]))
        indexes = {
            cid: (np.asarray(t, np.int64), np.asarray(o, np.int64))
            for cid, (t, o) in grouped.items()
        }
        if n:
            indexes[sample_channel] = (times.copy(), sample_offsets)
        lows = [other_times[0]] + ([int(times[0])] if n else [])
        highs = [other_times[-1]] + ([int(times[-1])] if n else [])
        kept = [(others[j][1], other_times[j], encoded[j]) for j in range(len(others))]
        return cls(b"".join(pieces), indexes, min(lows), max(highs), n, kept)

    def messages(self, channel_id: int) -> int:
        index = self.indexes.get(channel_id)
        return 0 if index is None else len(index[0])

    def without(self, channel_id: int) -> _Chunk | None:
        """The same chunk without the messages of one channel (samples are never among the
        others), or None when nothing is left."""
        kept = [o for o in self.others if o[0] != channel_id]
        if not kept:
            return None
        grouped: dict[int, tuple[list[int], list[int]]] = {}
        pieces: list[bytes] = []
        size = 0
        for cid, log, record in kept:
            entry = grouped.setdefault(cid, ([], []))
            entry[0].append(log)
            entry[1].append(size)
            pieces.append(record)
            size += len(record)
        indexes = {
            cid: (np.asarray(t, np.int64), np.asarray(o, np.int64))
            for cid, (t, o) in grouped.items()
        }
        return _Chunk(b"".join(pieces), indexes, kept[0][1], kept[-1][1], 0, kept)


class RunWriter:
    """Writes one run to one MCAP file.

    State machine: ``start()`` (or entering the ``with`` block) opens the file; then
    ``add_metadata``, ``add_attachment``, ``write_samples``, ``write_segment``, ``write_event``,
    ``write_command`` and ``write_frames`` in any order; ``finish()`` writes the summary and
    footer. Used as a context manager it finishes the file on any way out, exceptions included,
    so nothing already recorded is lost. Calls out of order raise ``RecordingError``.

    ``chunk_duration_s``: DAQ time per chunk [s], the most a killed writer loses.
    ``overwrite``: replace an existing file (by default an existing file is never touched).
    ``utc_clock``: where the file's time base comes from (module docstring): a function giving
    UTC now [ns] (the system clock by default, read when the first sample block comes), the
    UTC of the first sample [ns] when it is known (an imported run), or None (no wall clock:
    log time = DAQ time; the ``time_base`` record says so).
    """

    def __init__(
        self,
        path: str | Path,
        *,
        chunk_duration_s: float = 1.0,
        overwrite: bool = False,
        utc_clock: Callable[[], int] | int | None = time.time_ns,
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
        self._pending = _Pending()
        self._channels: dict[str, int] = {}
        self._sequence: dict[int, int] = defaultdict(int)
        self._last_daq_ns = 0
        #: host - DAQ time of the latest sample [ns]; None before the first sample
        self._host_offset_ns: int | None = None
        self._pending_frames: list[tuple[int, int, bytes, bool, bool]] = []
        if not (utc_clock is None or callable(utc_clock)) and (
            isinstance(utc_clock, bool) or not isinstance(utc_clock, int) or utc_clock < 0
        ):
            raise RecordingError(
                "the UTC of the first sample must be a non-negative integer [ns]",
                field="utc_clock",
                value=utc_clock,
            )
        self._utc_clock = utc_clock
        #: log_time - DAQ time [ns], the file's time base (None until the first sample)
        self._offset_ns: int | None = None
        #: DAQ time before which every message has been given (the latest block's first)
        self._settled_ns: int | None = None
        #: the latest log time in the file: no message is written with an earlier one
        self._floor_ns = 0
        #: wall clock when the latest sample block came
        self._samples_wall = _wall_clock()
        self.sample_count = 0
        self.chunk_count = 0
        #: the first storage failure, in words (None while the storage is fine)
        self.failure: str | None = None
        self._failure_to_raise: StorageError | None = None
        #: complete chunks and metadata the storage did not take, for ``finish`` to retry
        self._unwritten: list[_Chunk] = []
        self._unwritten_metadata: list[tuple[str, dict[str, str]]] = []
        self._vanished = False
        #: keep space allocated past the end of the file for finishing it (see ``_keep_reserve``)
        self._reserving = True
        self._largest_chunk = 0
        self._inode: tuple[int, int] | None = None
        self._checked = _wall_clock()
        #: after ``finish``: "complete" (footer, nothing lost), "partial" (footer, some samples
        #: lost to the storage), "unfinished" (no footer: ``rigctl recover`` rebuilds it),
        #: "none" (no file: nothing could be written) or "" before
        self.outcome = ""
        #: the outcome in words, for the operator
        self.outcome_text = ""
        #: samples given to the writer that are not in the file
        self.samples_lost = 0
        #: where the file is after ``finish`` (a removed file is copied back; see the module)
        self.final_path: Path | None = None

    # --- state machine -------------------------------------------------------------------------

    @property
    def state(self) -> str:
        """``new``, ``recording`` or ``finished``."""
        return self._state

    @property
    def log_time_offset_ns(self) -> int | None:
        """The file's ``log_time - DAQ time`` [ns] (its ``time_base`` record), None until the
        first sample fixed it: what a live view uses to give its messages the file's times."""
        return self._offset_ns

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
            # unbuffered: every write reaches the operating system at once, and a failed one
            # leaves nothing behind in a buffer to fail again at close
            self._file = open(self.path, "w+b" if self._overwrite else "x+b", buffering=0)  # noqa: SIM115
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
        try:
            self._start(self._file)
        except OSError as exc:
            # not even the file's header fits: there is nothing to keep
            self._file.close()
            self._file, self._sink = None, None
            self.path.unlink(missing_ok=True)
            self._state = "finished"
            self.failure = _os_text(exc)
            self.outcome = "none"
            self.outcome_text = f"no file written: the storage failed at the start ({self.failure})"
            raise StorageError(
                f"cannot start the run file: {self.failure}",
                file=self.path,
                hint="free space on the disk, or choose another --out folder",
            ) from None
        stat = os.fstat(self._file.fileno())
        self._inode = (stat.st_dev, stat.st_ino)
        self._state = "recording"
        self._keep_reserve()
        self._raise_failure()
        return self

    def _start(self, stream: BinaryIO) -> None:
        import mcap

        sink = _mcapio.McapSink(stream)
        self._sink = sink
        sink.start(profile="", library=f"rigctl {__version__}; mcap {mcap.__version__}")
        sample_schema = sink.add_schema(SAMPLE_SCHEMA_NAME, "ros2msg", SAMPLE_SCHEMA_TEXT.encode())
        self._channels[SAMPLES_TOPIC] = self._pending.sample_channel = sink.add_channel(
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
                    "time": RECORD_TIME_CONVENTION,
                },
            )
        sink.flush()

    def finish(self, *, closed: str = "normally") -> None:
        """Write the last chunk, the summary and the footer, and close the file. Idempotent.

        Never raises for the storage: what it could write is in ``outcome`` (see ``__init__``),
        ``outcome_text`` and ``samples_lost``."""
        if self._state != "recording" or self._sink is None or self._file is None:
            self._state = "finished"
            return
        self._state = "finished"
        stream = self._file
        with _sigint_deferred():
            try:
                self._check_storage(force=True)
                self._finish_file(closed)
                if self._vanished:
                    self._rescue(stream)
            finally:
                with suppress(OSError):
                    stream.close()

    def _finish_file(self, closed: str) -> None:
        sink = self._sink
        assert sink is not None
        self._flush_frames(self._host_offset_ns or 0)
        self._settled_ns = _END_OF_TIME  # nothing more comes: every chunk is complete
        self._close_full_chunks()
        self._close_chunk(sink, self._pending.split(None))
        pending, self._unwritten = self._unwritten, []
        sample_id = self._channels[SAMPLES_TOPIC]
        attempts = [pending]
        if any(c.messages(sample_id) for c in pending):
            # if the samples do not fit, the segments, events and commands (a few kB) may
            attempts.append([k for c in pending if (k := c.without(sample_id)) is not None])
        if self.failure is not None:
            with suppress(OSError):
                sink.rollback()
        mark = sink.mark()
        for chunks in attempts:
            lost = sum(c.messages(sample_id) for c in pending) - sum(
                c.messages(sample_id) for c in chunks
            )
            try:
                if self.failure is not None:
                    sink.reset(mark)
                for name, data in self._unwritten_metadata:
                    sink.add_metadata(name, data)
                for chunk in chunks:
                    self._write_chunk(sink, chunk)
                record = {
                    "closed": closed,
                    "chunk_duration_s": repr(self.chunk_duration_s),
                    "samples": str(self.sample_count - lost),
                    "writer": f"rigctl {__version__}",
                }
                if self.failure is not None:
                    record["storage_failure"] = self.failure
                    record["samples_lost"] = str(lost)
                sink.add_metadata("recording", record)
                sink.finish()
                sink.rollback()  # frees the reserve past the end (a no-op cut otherwise)
            except OSError as exc:
                self._note_failure(exc)
                continue
            self._unwritten_metadata = []
            self.samples_lost = lost
            self.outcome = "partial" if lost else "complete"
            self.outcome_text = (
                "the file is finished and readable: everything recorded up to the safe state "
                "is in it"
                if not lost
                else f"the file is finished and readable, but the storage took only part of "
                f"it: the last {lost} samples are not in it ({self.failure})"
            )
            self.final_path = self.path
            return
        with suppress(OSError):
            sink.reset(mark)
        self.samples_lost = sum(c.messages(sample_id) for c in pending)
        self.outcome = "unfinished"
        self.outcome_text = (
            f"the file has no footer ({self.failure}): its first "
            f"{self.sample_count - self.samples_lost} samples are in it; "
            f"`rigctl recover {self.path}` rebuilds it once there is space"
        )
        self.final_path = self.path

    def _rescue(self, stream: BinaryIO) -> None:
        """The file was removed while recording: copy the finished inode (still open) back to
        its path, or beside it if something else is there now."""
        target = self.path
        if target.exists():
            target = target.with_name(target.name.removesuffix(".mcap") + ".rescued.mcap")
        try:
            target.parent.mkdir(parents=True, exist_ok=True)
            stream.seek(0)
            with open(target, "xb") as out:
                shutil.copyfileobj(stream, out)
        except OSError as exc:
            self.outcome = "none"
            self.final_path = None
            self.outcome_text = (
                f"the run file was removed while recording and could not be written back "
                f"to {target}: {_os_text(exc)}"
            )
            return
        self.final_path = target
        self.outcome_text = (
            f"the run file was removed while recording; it was finished and written back "
            f"to {target}"
            + (f" without its last {self.samples_lost} samples" if self.samples_lost else "")
            + ("" if self.outcome != "unfinished" else " (no footer: run `rigctl recover`)")
        )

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
        self._add_metadata(sink, name, dict(data))
        self._raise_failure()

    def _add_metadata(self, sink: _mcapio.McapSink, name: str, data: dict[str, str]) -> None:
        """Write a metadata record, or keep it for ``finish`` after a storage failure."""
        if self.failure is not None:
            self._unwritten_metadata.append((name, data))
            return
        try:
            sink.add_metadata(name, data)
        except OSError as exc:
            self._note_failure(exc)
            self._unwritten_metadata.append((name, data))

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
        if self.failure is not None:
            return  # the attachments are copies of input files the operator still has
        try:
            sink.add_attachment(
                name,
                media_type,
                bytes(data),
                log_time=self._log_time_now(),
                create_time=time.time_ns(),
            )
        except OSError as exc:
            self._note_failure(exc)
        self._raise_failure()

    def _log_time_now(self) -> int:
        """The log time of "now" for an attachment: the latest sample's, rebased, once the
        time base is known; before it the wall clock (or the DAQ time without one)."""
        if self._offset_ns is not None:
            return max(0, self._last_daq_ns + self._offset_ns)
        if callable(self._utc_clock):
            return int(self._utc_clock())
        return self._last_daq_ns if self._utc_clock is None else self._utc_clock

    def _set_time_base(self, *, first_daq_ns: int, latest_daq_ns: int) -> None:
        """Fix ``log_time = DAQ time + offset`` and write it as the ``time_base`` metadata
        record, before any chunk that uses it (the reader tells the file layouts apart by
        this record; see ``schema.time_base_offset_ns``)."""
        clock = self._utc_clock
        if clock is None:
            offset, kind = 0, "daq"
            source = "none given: log_time is the DAQ time"
        elif callable(clock):
            # the block just received: its latest sample is "now" to within the bench's
            # block latency (10-50 ms), and one offset for the whole file keeps every DAQ
            # interval exact
            offset, kind = int(clock()) - latest_daq_ns, "utc"
            source = (
                "the host's system clock (UTC) when the first sample block reached the "
                "writer, taken as the time of its latest sample"
            )
        else:
            offset, kind = clock - first_daq_ns, "utc"
            source = "given with the recording: the UTC of the first sample"
        self._offset_ns = offset
        first_log = max(0, first_daq_ns + offset)
        record = {
            "layout": TIME_BASE_LAYOUT,
            "log_time": kind,
            "offset_ns": str(offset),
            "first_daq_time_ns": str(first_daq_ns),
            "first_log_time_ns": str(first_log),
            "source": source,
        }
        if kind == "utc":
            record["first_utc"] = utc_text(first_log)
        assert self._sink is not None
        self._add_metadata(self._sink, TIME_BASE_METADATA, record)

    def write_samples(self, block: np.ndarray, host_time_ns: np.ndarray) -> None:
        """Record a block of samples (``SAMPLE_DTYPE``) with the host receive time of each
        [ns]. Samples normally come in DAQ-time order; a late one is sorted into place in its
        chunk, or, older than a chunk already written, written at the file's latest log time
        (the reader sorts by DAQ time): never dropped. The segment markers, events and commands
        of a block come after its samples (see the module docstring)."""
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
        times = block["daq_time_ns"]
        ordered = n < 2 or bool((times[1:] >= times[:-1]).all())
        low, last = int(times[0]), int(times[-1])
        high = last
        if not ordered:
            low, high = int(times.min()), int(times.max())
        if low < 0 or int(host.min()) < 0:
            raise RecordingError(
                "sample times must not be negative (MCAP times are unsigned nanoseconds)",
                field="daq_time_ns",
                value=min(low, int(host.min())),
            )
        if self._offset_ns is None:
            self._set_time_base(first_daq_ns=low, latest_daq_ns=high)
        # every message before this block is complete now: write the chunks that are full
        self._settled_ns = low if self._settled_ns is None else max(self._settled_ns, low)
        self._close_full_chunks()
        self._pending.add_samples(block, host, low, ordered)
        self._samples_wall = _wall_clock()
        self.sample_count += n
        self._last_daq_ns = last
        self._host_offset_ns = int(host[-1]) - last
        if self._pending_frames:
            self._flush_frames(self._host_offset_ns)
        self._maybe_close_chunk()
        self._raise_failure()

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
        self._raise_failure()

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
                    "time on the DAQ clock (offset from the latest sample) + time_base.offset_ns"
                },
            )
            self._channels[FRAMES_TOPIC] = channel_id
        fixed = struct.Struct(_FRAME_FIXED)
        sequence = self._sequence[channel_id]
        pending = self._pending
        for host_time_ns, arbitration_id, payload, is_fd, is_rx in frames:
            body = CDR_HEADER + fixed.pack(arbitration_id, is_fd, is_rx, len(payload)) + payload
            daq_time = max(0, host_time_ns - offset_ns)
            pending.add_other((daq_time, channel_id, sequence, host_time_ns, body))
            sequence += 1
        self._sequence[channel_id] = sequence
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
        daq_time = int(daq_time)
        host = record.get("host_time_ns", daq_time)
        if daq_time < 0 or not isinstance(host, (int, np.integer)) or host < 0:
            raise RecordingError(
                f"{topic} record times must be non-negative integers [ns]",
                field="daq_time_ns",
                value=(daq_time, host),
            )
        data = encode_json(record, topic)
        channel_id = self._channels[topic]
        self._pending.add_other((daq_time, channel_id, self._sequence[channel_id], int(host), data))
        self._sequence[channel_id] += 1
        self._maybe_close_chunk()
        self._raise_failure()

    def _close_full_chunks(self) -> None:
        """Write every chunk whose time span is complete: the messages of one chunk duration
        from the earliest one held, once a sample block at or past its end has come (the
        records of a block are written after its samples, so a chunk is complete only when
        the next block starts)."""
        pending = self._pending
        settled = self._settled_ns
        while settled is not None and pending.t0 is not None:
            if settled - pending.t0 < self._chunk_ns:
                if pending.size < MAX_CHUNK_BYTES:
                    return
                cut = settled  # a large chunk: everything before the latest block
            else:
                cut = pending.t0 + self._chunk_ns
            taken = pending.split(cut)
            if taken.count == 0:
                return
            self._close_chunk(self._sink, taken)

    def _maybe_close_chunk(self) -> None:
        """Close the chunk when it is large, or has been open a chunk duration of wall time
        (a slow or stalled bench must not hold recorded messages back): up to the latest
        sample block while blocks keep coming, everything once none came for a chunk
        duration (wall time)."""
        pending = self._pending
        if pending.count:
            now = _wall_clock()
            if pending.size >= MAX_CHUNK_BYTES:
                self._close_full_chunks()
            elif now - pending.opened >= self.chunk_duration_s:
                stalled = now - self._samples_wall >= self.chunk_duration_s
                cut = None if stalled or self._settled_ns is None else self._settled_ns
                taken = pending.split(cut)
                if taken.count:
                    self._close_chunk(self._sink, taken)
        self._check_storage()

    def _close_chunk(self, sink: _mcapio.McapSink | None, taken: _Pending) -> None:
        """Build a chunk of ``taken`` and write it; after a storage failure keep it for
        ``finish``."""
        if sink is None or taken.count == 0:
            return
        if self._offset_ns is None:  # records and no sample: the time base from the records
            daq = [o[0] for o in taken.others]
            self._set_time_base(first_daq_ns=min(daq), latest_daq_ns=max(daq))
        assert self._offset_ns is not None
        chunk = _Chunk.build(taken, self._offset_ns, self._floor_ns, self._channels[SAMPLES_TOPIC])
        if chunk is None:
            return
        self._floor_ns = max(self._floor_ns, chunk.end_time)
        if self.failure is not None:
            self._unwritten.append(chunk)
            return
        try:
            self._write_chunk(sink, chunk)
        except OSError as exc:
            self._note_failure(exc)
            self._unwritten.append(chunk)

    def _write_chunk(self, sink: _mcapio.McapSink, chunk: _Chunk) -> None:
        if chunk.count == 0:
            return
        before = sink.position
        sink.write_chunk(
            chunk.data,
            start_time=chunk.start_time,
            end_time=chunk.end_time,
            indexes=chunk.indexes,
        )
        self.chunk_count += 1
        self._largest_chunk = max(self._largest_chunk, sink.position - before)
        if self._state == "recording" and self.failure is None:
            self._keep_reserve()

    def _keep_reserve(self) -> None:
        """Keep room past the end of the file for two more of the largest chunks and the
        summary. When the disk cannot give that any more, that is the storage failure: the
        run stops while the reserve still holds what ``finish`` needs, so a full disk ends
        in a finished file rather than one without a footer."""
        if not self._reserving or self._file is None or self._sink is None:
            return
        need = max(
            _RESERVE_MIN_BYTES,
            2 * self._largest_chunk + _SUMMARY_BYTES_PER_CHUNK * (self.chunk_count + 1) + 64 * 1024,
        )
        try:
            self._reserving = _reserve(self._file.fileno(), self._sink.position, need)
        except OSError as exc:
            self._note_failure(
                f"the disk is full: less than {need / 1e3:.0f} kB left "
                f"({_os_text(exc)}); stopped with that space kept to finish the file"
            )

    # --- storage failures ----------------------------------------------------------------------

    def _note_failure(self, exc: OSError | str) -> None:
        """Remember the first storage failure and arrange for it to be raised once."""
        if self.failure is not None:
            return
        self.failure = exc if isinstance(exc, str) else _os_text(exc)
        if self._sink is not None and not self._vanished:
            with suppress(OSError):
                self._sink.rollback()  # no half-written record stays in the file
        self._failure_to_raise = StorageError(
            f"the run file cannot be written: {self.failure}",
            file=self.path,
            hint="what was recorded is written back to this path as the run ends"
            if self._vanished
            else "free space on the disk, or choose another --out folder, then run again",
        )

    def _raise_failure(self) -> None:
        error, self._failure_to_raise = self._failure_to_raise, None
        if error is not None:
            raise error

    def _check_storage(self, *, force: bool = False) -> None:
        """Is the file still where it was made? Checked every ``STORAGE_CHECK_S`` of wall
        time: a removed file (or folder) leaves an inode with no link, a replaced one another
        inode at the path."""
        now = _wall_clock()
        if (
            self._vanished
            or self._file is None
            or (not force and now - self._checked < STORAGE_CHECK_S)
        ):
            return
        self._checked = now
        try:
            linked = os.fstat(self._file.fileno()).st_nlink > 0
            stat = os.stat(self.path)
            same = (stat.st_dev, stat.st_ino) == self._inode
        except OSError:
            linked = same = False
        if linked and same:
            return
        self._vanished = True
        what = "folder" if not self.path.parent.exists() else "file"
        self._note_failure(f"the run {what} was removed while recording")

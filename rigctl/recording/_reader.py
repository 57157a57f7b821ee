"""``load_run``: a run file into pandas DataFrames, fast.

The file is memory-mapped. The summary's chunk index says where each chunk and its message
indexes are: only the records between chunks (header, schemas, channels, metadata,
attachments) are walked, a chunk's header is read when the chunk is, and its sample message
index when its count or times are asked, so a window of a long run touches little beyond its
own chunks. A file without a chunk index, or one whose index does not tile the data section,
is walked record by record instead. Each chunk is decompressed and its records split by
``_mcapio.split_chunk``: runs of sample messages, which all have the same length, are viewed as
one numpy structured array each and validated vectorially (opcode, length, channel, CDR header);
the few other records (segments, events, commands, frames) are decoded one by one. Sample fields
are copied straight from those views into preallocated columns (the count comes from the
summary's statistics), and the DataFrame is built on the columns without another copy.

When every chunk's message index says how many samples it holds (rigctl's files), each chunk's
rows are known in advance and worker threads decompress, split and copy a few chunks a job
(zstd and numpy release the GIL); otherwise chunks are decompressed ahead in threads and copied
in order. Decompression is most of the cost, which is why the writer uses zstd's fast level.

A file is read only if it is complete (footer present): a file whose writer was killed is
refused with a pointer to ``rigctl recover``.
"""

from __future__ import annotations

import contextlib
import functools
import itertools
import json
import math
import mmap
import re
import struct
import sys
import zlib
from collections import defaultdict
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from rigctl.errors import RecordingError
from rigctl.recording import _mcapio
from rigctl.recording._mcapio import Opcode
from rigctl.recording.schema import (
    COMMANDS_TOPIC,
    CONDITIONS_TOPIC,
    EVENTS_TOPIC,
    FRAMES_TOPIC,
    SAMPLE_DTYPE,
    SAMPLE_FIELDS,
    SAMPLE_SCHEMA_NAME,
    SAMPLE_UNITS,
    SAMPLES_TOPIC,
    SEGMENTS_TOPIC,
    time_base_offset_ns,
)

if TYPE_CHECKING:
    import pandas as pd

_NS = 1e-9  # ns -> s
_SHOWN_BYTES = 60  # of a broken message, in an error
_HOST = "host_time_ns"
#: (uncompressed chunk, sample channel id, first row, row after the last) -> (rows written, the
#: other records) or None: ``_unpack.fill_chunk`` bound to a run's columns
_Filler = Callable[
    [bytes | memoryview, int, int, int], "tuple[int, list[_mcapio.RawRecord]] | None"
]
COLUMN_NAMES: tuple[str, ...] = (*SAMPLE_DTYPE.names, _HOST)  # type: ignore[misc]
_SCHEMA_LINE = re.compile(r"^\s*([A-Za-z0-9_/\[\]]+)\s+([A-Za-z_][A-Za-z0-9_]*)")


@dataclass(frozen=True)
class ChannelInfo:
    """One channel of a run file."""

    id: int
    topic: str
    message_encoding: str
    schema_name: str
    schema_encoding: str
    metadata: dict[str, str]
    message_count: int

    @property
    def units(self) -> dict[str, str]:
        """field -> unit, from the channel's ``units`` metadata (empty when absent)."""
        try:
            units = json.loads(self.metadata.get("units", "{}"))
        except json.JSONDecodeError:
            return {}
        return {str(k): str(v) for k, v in units.items()} if isinstance(units, dict) else {}


@dataclass(repr=False)
class Run:
    """A recorded run. Times: ``time_s`` / ``t_s`` / ``t_start_s`` count from the DAQ time of
    the first sample (``t0_ns``); raw DAQ and host times stay available in nanoseconds."""

    path: Path
    #: one row per sample: every SAMPLE field, ``time_s`` [s] and ``host_time_ns`` [ns]
    samples: pd.DataFrame
    #: one row per segment index: ``index``, ``t_start_s``, ``t_end_s`` [s] (NaN when a marker
    #: is missing, e.g. an aborted segment) and the segment's fields
    segments: pd.DataFrame
    #: one row per event: ``daq_time_ns``, ``t_s`` and the event's fields
    events: pd.DataFrame
    #: one row per command: ``daq_time_ns``, ``t_s`` and the command's fields
    commands: pd.DataFrame
    #: raw CAN frames if they were logged: ``t_s``, ``host_time_ns``, ``daq_time_ns`` (host
    #: time on the DAQ clock), ``arbitration_id``, ``is_fd``, ``direction``, ``data`` (bytes)
    frames: pd.DataFrame
    metadata: dict[str, dict[str, str]]
    attachments: dict[str, bytes]
    attachment_media_types: dict[str, str]
    #: jumps of the sample ``seq`` counter: ``after_seq`` (last seq before the jump),
    #: ``missing`` (samples lost; negative for a step back: repeated or reordered samples),
    #: ``t_s`` (time of the last sample before the jump), ``t_resume_s``
    gaps: pd.DataFrame
    channels: dict[str, ChannelInfo]
    t0_ns: int
    chunk_count: int
    library: str = ""
    file_size: int = 0
    warnings: list[str] = field(default_factory=list)
    #: slow test conditions (``/rig/conditions``: ``t_s``, ``temperature_K``, ...); empty when
    #: the run has none
    conditions: pd.DataFrame | None = None
    #: ``log_time - DAQ time`` of the file's messages [ns] (``schema.time_base_offset_ns``):
    #: UTC since 1970 minus DAQ time for layout 2, 0 for layout 1 (log time = DAQ time)
    log_time_offset_ns: int = 0

    def __repr__(self) -> str:
        return (
            f"<Run {self.path.name}: {self.sample_count} samples, {self.duration_s:.3f} s at "
            f"{self.sample_rate_hz:.1f} Hz, {len(self.segments)} segments, "
            f"{len(self.events)} events, {len(self.gaps)} gaps, "
            f"metadata {sorted(self.metadata)}, attachments {sorted(self.attachments)}>"
        )

    @property
    def units(self) -> dict[str, str]:
        """Unit of each sample field (from the samples channel's metadata)."""
        info = self.channels.get(SAMPLES_TOPIC)
        return (info.units if info else {}) or dict(SAMPLE_UNITS)

    @property
    def sample_count(self) -> int:
        return len(self.samples)

    @property
    def duration_s(self) -> float:
        """DAQ time from the first to the last sample [s]."""
        if len(self.samples) < 2:
            return 0.0
        t = self.samples["daq_time_ns"].to_numpy()
        return float(t[-1] - t[0]) * _NS

    @property
    def sample_rate_hz(self) -> float:
        """Measured DAQ rate [Hz]: the inverse of the median sample interval (robust to gaps)."""
        if len(self.samples) < 2:
            return float("nan")
        dt = np.diff(self.samples["daq_time_ns"].to_numpy())
        dt = dt[dt > 0]
        return float(1e9 / np.median(dt)) if len(dt) else float("nan")


#: samples from which a read loads the compiled chunk filler (``_unpack``) when numba is not
#: imported yet: numba's import and the filler's cache cost about 0.5 s, the filler saves about
#: 0.05-0.1 s of CPU per 10^6 samples (one copy pass instead of fifteen) and copies on both cores
_COMPILE_FROM_SAMPLES = 5_000_000


def _use_compiled(samples: int) -> bool:
    """Whether a read of ``samples`` samples fills its columns with the compiled filler."""
    return "numba" in sys.modules or samples >= _COMPILE_FROM_SAMPLES


# --- the sample columns ---------------------------------------------------------------------------


class SampleColumns:
    """Sample fields gathered from record runs: into preallocated columns when the count is
    known, else kept as views and concatenated at the end."""

    def __init__(
        self, capacity: int | None, *, keep: bool = True, fields: tuple[str, ...] | None = None
    ) -> None:
        self.count = 0
        self._keep = keep
        #: the sample fields kept (all by default) and whether the host time is
        self.fields: tuple[str, ...] = tuple(
            name for name in SAMPLE_DTYPE.names or () if fields is None or name in fields
        )
        self.host = fields is None or _HOST in fields
        self._runs: list[np.ndarray] = []
        self._columns: dict[str, np.ndarray] | None = None
        if capacity:
            self._columns = {name: np.empty(capacity, SAMPLE_DTYPE[name]) for name in self.fields}
            if self.host:
                self._columns[_HOST] = np.empty(capacity, np.int64)

    def add(self, records: np.ndarray) -> None:
        k = len(records)
        if not self._keep:
            self.count += k
            return
        columns = self._columns
        if columns is not None and self.count + k > (self.preallocated or 0):
            # more samples than the summary said: fall back to keeping views
            self._runs = [self._as_records(columns, self.count)]
            self._columns = columns = None
        if columns is None:
            self._runs.append(records)
        else:
            self._copy(columns, self.count, records)
        self.count += k

    def _copy(self, columns: dict[str, np.ndarray], i: int, records: np.ndarray) -> None:
        k = len(records)
        sample = records["sample"]
        for name in self.fields:
            columns[name][i : i + k] = sample[name]
        if self.host:
            columns[_HOST][i : i + k] = records["publish_time"]

    def put(self, start: int, runs: list[tuple[int, np.ndarray]]) -> int:
        """Copy runs into the preallocated columns from row ``start`` (callers give disjoint
        ranges, so threads may fill different chunks at once); returns the rows written."""
        columns = self._columns
        assert columns is not None
        i = start
        for _, records in runs:
            self._copy(columns, i, records)
            i += len(records)
        return i - start

    def filler(self, samples: int) -> _Filler | None:
        """The compiled chunk filler (``_unpack.fill_chunk`` bound to these columns) when it
        pays for a read of ``samples`` samples into preallocated columns, else None."""
        columns = self._columns
        if columns is None or not self._keep:
            return None
        if not _use_compiled(samples):
            return None
        from rigctl.recording import _unpack

        return functools.partial(_unpack.fill_chunk, columns=columns)

    @property
    def preallocated(self) -> int | None:
        """Rows preallocated (None when gathering views)."""
        if self._columns is None:
            return None
        return len(next(iter(self._columns.values()))) if self._columns else 0

    def _as_records(self, columns: dict[str, np.ndarray], n: int) -> np.ndarray:
        records = np.zeros(n, _mcapio.SAMPLE_RECORD_DTYPE)  # fields not kept stay 0, unread
        for name in self.fields:
            records["sample"][name] = columns[name][:n]
        if self.host:
            records["publish_time"] = columns[_HOST][:n]
        return records

    def finish(self) -> dict[str, np.ndarray]:
        if self._columns is not None:
            return {name: column[: self.count] for name, column in self._columns.items()}
        out: dict[str, np.ndarray] = {}
        for name in self.fields:
            out[name] = (
                np.concatenate([run["sample"][name] for run in self._runs])
                if self._runs
                else np.empty(0, SAMPLE_DTYPE[name])
            )
        if self.host:
            out[_HOST] = (
                np.concatenate([run["publish_time"] for run in self._runs])
                if self._runs
                else np.empty(0, np.int64)
            )
        return out


def _schema_fields(text: str) -> list[tuple[str, str]]:
    """(type, name) of each field line of a ros2msg schema, comments ignored."""
    fields = []
    for line in text.splitlines():
        line = line.split("#", 1)[0]
        match = _SCHEMA_LINE.match(line)
        if match:
            fields.append((match.group(1), match.group(2)))
    return fields


_EXPECTED_SAMPLE_FIELDS = [
    ({"<i8": "int64", "<f8": "float64", "<u4": "uint32", "u1": "uint8"}[kind], name)
    for name, kind, _, _ in SAMPLE_FIELDS
]


# --- the scan -------------------------------------------------------------------------------------


@dataclass
class Contents:
    """What a scan of a file's data section found."""

    header_library: str = ""
    schemas: dict[int, Any] = field(default_factory=dict)
    channels: dict[int, Any] = field(default_factory=dict)
    metadata: list[tuple[str, dict[str, str]]] = field(default_factory=list)
    attachments: list[Any] = field(default_factory=list)
    messages: dict[int, list[tuple[int, int, int, bytes]]] = field(
        default_factory=lambda: defaultdict(list)
    )
    chunk_count: int = 0
    sample_channel_id: int | None = None

    def log_offset_ns(self, path: Path) -> int:
        """``log_time - DAQ time`` [ns] from the ``time_base`` record (0 without one: layout
        1); ``RecordingError`` for a record that does not say it."""
        try:
            return time_base_offset_ns(dict(self.metadata))
        except ValueError as exc:
            raise RecordingError(f"malformed run metadata: {exc}", file=path) from None


class Scanner:
    """Reads records into ``Contents``; the reader and recovery both drive it."""

    def __init__(
        self,
        path: Path,
        capacity: int | None,
        *,
        validate_crc: bool,
        keep_samples: bool = True,
    ) -> None:
        self.path = path
        self.contents = Contents()
        self.samples = SampleColumns(capacity, keep=keep_samples)
        self.validate_crc = validate_crc

    def _malformed(self, what: str, offset: int) -> RecordingError:
        return RecordingError(f"malformed MCAP: {what} (at byte {offset})", file=self.path)

    def record(self, record: _mcapio.RawRecord, buf: memoryview) -> None:
        """Take one top-level record of the file ``buf``; ``ValueError`` if it is malformed."""
        from mcap.records import Attachment, Channel, Header, Metadata, Schema

        op = record.opcode
        c = self.contents
        if op == _mcapio.INVALID_OPCODE:
            raise ValueError("invalid record opcode 0x00")
        if op == Opcode.CHUNK:
            self.chunk(_mcapio.parse_chunk(record.content))
        elif op == Opcode.MESSAGE:
            self.message(record, buf)
        elif op == Opcode.SCHEMA:
            schema = _mcapio.read_record(Schema, record.content)
            c.schemas[schema.id] = schema  # type: ignore[attr-defined]
        elif op == Opcode.CHANNEL:
            self.channel(_mcapio.read_record(Channel, record.content))
        elif op == Opcode.METADATA:
            meta = _mcapio.read_record(Metadata, record.content)
            c.metadata.append((meta.name, dict(meta.metadata)))  # type: ignore[attr-defined]
        elif op == Opcode.ATTACHMENT:
            c.attachments.append(_mcapio.read_record(Attachment, record.content))
        elif op == Opcode.HEADER:
            header = _mcapio.read_record(Header, record.content)
            c.header_library = header.library  # type: ignore[attr-defined]
        # message indexes and unknown records carry nothing the reader needs

    def channel(self, channel: Any) -> None:
        c = self.contents
        c.channels[channel.id] = channel
        if channel.topic == SAMPLES_TOPIC:
            schema = c.schemas.get(channel.schema_id)
            if schema is None or schema.name != SAMPLE_SCHEMA_NAME:
                raise ValueError(
                    f"{SAMPLES_TOPIC} has schema {getattr(schema, 'name', None)!r}, "
                    f"expected {SAMPLE_SCHEMA_NAME!r}"
                )
            if channel.message_encoding != "cdr" or schema.encoding != "ros2msg":
                raise ValueError(f"{SAMPLES_TOPIC} is not ros2msg/cdr")
            fields = _schema_fields(bytes(schema.data).decode(errors="replace"))
            if fields != _EXPECTED_SAMPLE_FIELDS:
                raise ValueError(
                    f"{SAMPLES_TOPIC} sample layout differs from this rigctl's "
                    f"({len(fields)} fields, expected {len(_EXPECTED_SAMPLE_FIELDS)})"
                )
            c.sample_channel_id = channel.id

    def chunk(self, chunk: _mcapio.ChunkRecord) -> int:
        """Take one chunk; returns the number of messages in it."""
        data = _mcapio.decompress_chunk(chunk, validate_crc=self.validate_crc)
        return self.chunk_data(data, *_mcapio.split_chunk(data, self.contents.sample_channel_id))

    def chunk_data(
        self,
        data: bytes,
        runs: list[tuple[int, np.ndarray]],
        others: list[_mcapio.RawRecord],
    ) -> int:
        """Take one chunk's decompressed records, already split by ``split_chunk`` (which must
        have known the sample channel); returns the number of messages."""
        count = 0
        for _, run in runs:
            self.samples.add(run)
            count += len(run)
        from mcap.records import Channel, Schema

        for record in others:
            if record.opcode == Opcode.MESSAGE:
                self.message(record, data)
                count += 1
            elif record.opcode == Opcode.SCHEMA:
                schema = _mcapio.read_record(Schema, record.content)
                self.contents.schemas[schema.id] = schema  # type: ignore[attr-defined]
            elif record.opcode == Opcode.CHANNEL:
                self.channel(_mcapio.read_record(Channel, record.content))
        self.contents.chunk_count += 1
        return count

    def check_sample_message(self, record: _mcapio.RawRecord) -> None:
        """``ValueError`` if a message on the samples channel does not have the sample layout."""
        channel_id, _, _, _, data = _mcapio.parse_message(record.content)
        if channel_id != self.contents.sample_channel_id:
            return
        if record.length != _mcapio.SAMPLE_RECORD_LENGTH:
            raise ValueError(
                f"sample message of {len(data)} bytes; the sample layout has "
                f"{_mcapio.SAMPLE_RECORD_LENGTH - _mcapio.MESSAGE_HEADER.size}"
            )
        if data[:4] != _mcapio.CDR_HEADER_U32.to_bytes(4, "little"):
            raise ValueError("sample message is not little-endian plain CDR")

    def message(self, record: _mcapio.RawRecord, container: bytes | memoryview) -> None:
        """One message record outside a sample run (``container`` holds the record)."""
        channel_id, sequence, log_time, publish_time, data = _mcapio.parse_message(record.content)
        if channel_id == self.contents.sample_channel_id:
            self.check_sample_message(record)
            one = np.frombuffer(
                container, _mcapio.SAMPLE_RECORD_DTYPE, count=1, offset=record.offset
            )
            self.samples.add(one.copy())
        elif channel_id not in self.contents.channels:
            raise ValueError(f"message on unknown channel {channel_id}")
        else:
            self.contents.messages[channel_id].append((sequence, log_time, publish_time, data))


def check_magic(path: Path, buf: memoryview) -> None:
    """``RecordingError`` unless ``buf`` starts like an MCAP file."""
    if len(buf) == 0:
        raise RecordingError("empty file (0 bytes), not an MCAP run", file=path)
    if bytes(buf[: len(_mcapio.MAGIC)]) != _mcapio.MAGIC:
        raise RecordingError(
            "not an MCAP file (no MCAP magic at the start)",
            file=path,
            value=bytes(buf[:8]),
        )


#: a read keeps numpy's huge-page hint only when the kernel has this many times the bytes it
#: may allocate free in blocks of 2 MB or more (``/proc/buddyinfo``): a huge-page fault then
#: takes a free block and compacts nothing
HUGE_PAGE_MARGIN = 4
#: a transparent huge page [bytes] (x86-64 and arm64 with 4 kB pages)
_HUGE_PAGE = 2 << 20


def free_huge_bytes(text: str | None = None, page: int = mmap.PAGESIZE) -> int:
    """Free memory in blocks of at least a huge page (the buddy allocator's free lists,
    ``/proc/buddyinfo``, or ``text`` in its format: per zone, the free blocks of 2^k pages of
    ``page`` bytes); 0 where it cannot be read."""
    if text is None:
        try:
            text = Path("/proc/buddyinfo").read_text()
        except OSError:
            return 0
    total = 0
    for line in text.splitlines():
        counts = line.split()[4:]  # "Node 0, zone Normal" then the counts from order 0
        for order, count in enumerate(counts):
            if count.isdigit() and page << order >= _HUGE_PAGE:
                total += int(count) * (page << order)
    return total


@contextlib.contextmanager
def small_pages(needed_bytes: int | None = None) -> Iterator[None]:
    """Arrays allocated meanwhile on ordinary 4 kB pages, as without numpy's hint, unless the
    kernel has ``HUGE_PAGE_MARGIN`` times ``needed_bytes`` free in huge-page blocks.

    numpy advises the kernel to back every allocation of 4 MB or more with transparent huge
    pages (``madvise(MADV_HUGEPAGE)``; ``NUMPY_MADVISE_HUGEPAGE`` in numpy's documentation).
    Where the kernel's THP ``defrag`` setting is ``madvise`` (the default of many
    distributions), a fault that finds no free 2 MB block compacts memory synchronously:
    filling the 750 MB of columns of a one-hour run took 0.8-1.3 s of system time that way on
    a machine whose memory was fragmented, and 0.26 s on 4 kB pages (a 2-core VM). Where the
    blocks are free, the huge pages are the cheaper ones: one fault per 2 MB instead of 512
    (the same read: 0.44-0.51 s of system time against 0.84-0.90 s on 4 kB pages, with 3.5 GB
    free in such blocks). The hint is process-wide; it is set back when the block ends.
    """
    if needed_bytes is not None and free_huge_bytes() >= HUGE_PAGE_MARGIN * needed_bytes:
        yield
        return
    setter = None
    for module in ("numpy._core.multiarray", "numpy.core.multiarray"):
        with contextlib.suppress(ImportError):
            setter = getattr(__import__(module, fromlist=["_"]), "_set_madvise_hugepage", None)
            break
    if setter is None:
        yield
        return
    before = setter(False)
    try:
        yield
    finally:
        setter(before)


def open_mapped(path: Path) -> tuple[Any, memoryview]:
    """(file, read-only memory view of it); ``RecordingError`` for a missing or unreadable file."""
    path = Path(path)
    if not path.exists():
        raise RecordingError("no such file", file=path)
    if not path.is_file():
        raise RecordingError("not a file", file=path)
    try:
        handle = open(path, "rb")  # noqa: SIM115 - closed by the caller
    except OSError as exc:
        raise RecordingError(f"cannot open: {exc.strerror}", file=path) from None
    size = path.stat().st_size
    if size == 0:
        handle.close()
        return None, memoryview(b"")
    mapped = mmap.mmap(handle.fileno(), 0, access=mmap.ACCESS_READ)
    handle.close()
    return mapped, memoryview(mapped)


def _read_summary(
    path: Path, buf: memoryview
) -> tuple[int, dict[int, int], dict[int, Any], list[memoryview]]:
    """(end of the data section, message count per channel, summary channels, the contents of
    the chunk index records) of a complete file; ``RecordingError`` for a truncated or
    malformed one. The counts and chunk indexes are left out when the summary's CRC does not
    match."""
    from mcap.records import Channel, Footer, Statistics

    size = len(buf)
    truncated = RecordingError(
        "truncated MCAP: no footer (the writer did not finish)",
        file=path,
        hint=f"run `rigctl recover {path}` to rebuild it from its complete chunks",
    )
    if size < len(_mcapio.MAGIC) + _mcapio.TRAILER_SIZE:
        raise truncated
    if bytes(buf[size - len(_mcapio.MAGIC) :]) != _mcapio.MAGIC:
        raise truncated
    footer_at = size - _mcapio.TRAILER_SIZE
    opcode, length = _mcapio.RECORD_PREFIX.unpack_from(buf, footer_at)
    if opcode != Opcode.FOOTER or length != _mcapio.FOOTER_CONTENT_SIZE:
        raise RecordingError("malformed MCAP: bad footer record", file=path)
    content_at = footer_at + _mcapio.RECORD_PREFIX.size
    footer = _mcapio.read_record(Footer, buf[content_at : content_at + _mcapio.FOOTER_CONTENT_SIZE])
    summary_start = footer.summary_start  # type: ignore[attr-defined]
    if not (0 <= summary_start <= footer_at):
        raise RecordingError("malformed MCAP: footer points outside the file", file=path)
    counts: dict[int, int] = {}
    channels: dict[int, Any] = {}
    chunk_indexes: list[memoryview] = []
    if summary_start == 0:
        return footer_at, counts, channels, chunk_indexes
    # the chunk index and the message counts (the columns' size) are trusted only if the
    # summary is as written: its CRC (over the summary and the footer up to the CRC) matches,
    # when the writer gave one
    crc = footer.summary_crc  # type: ignore[attr-defined]
    crc_end = content_at + _mcapio.FOOTER_CONTENT_SIZE - 4
    intact = crc == 0 or zlib.crc32(buf[summary_start:crc_end]) == crc
    try:
        for record in _mcapio.iter_records(buf, summary_start, footer_at):
            if record.opcode == Opcode.CHUNK_INDEX:
                if intact:
                    chunk_indexes.append(record.content)
            elif record.opcode == Opcode.STATISTICS and intact:
                stats = _mcapio.read_record(Statistics, record.content)
                counts = dict(stats.channel_message_counts)  # type: ignore[attr-defined]
            elif record.opcode == Opcode.CHANNEL:
                channel = _mcapio.read_record(Channel, record.content)
                channels[channel.id] = channel  # type: ignore[attr-defined]
    except (_mcapio.ScanError, ValueError) as exc:
        raise RecordingError(f"malformed MCAP summary: {exc}", file=path) from None
    return summary_start, counts, channels, chunk_indexes


def load_run(
    path: str | Path,
    *,
    columns: Sequence[str] | None = None,
    start_s: float | None = None,
    end_s: float | None = None,
    validate_crc: bool = False,
) -> Run:
    """Load a complete run file. ``validate_crc`` also checks each chunk's CRC-32 (zstd's own
    frame checksum is always checked).

    ``columns`` (names of ``COLUMN_NAMES``) and a window ``start_s <= time_s < end_s`` [s, from
    the first sample, as ``time_s``] read only what is asked: only the chunks whose time span
    (chunk header, the same as the summary's chunk index) meets the window are decompressed,
    and only the asked sample fields are copied out of them. ``samples`` then holds ``time_s``,
    ``daq_time_ns`` (always: it is the time base) and the asked columns; segment markers,
    events, commands and frames are those whose time is in the window; ``gaps`` and the
    warnings are those of the window. Each row equals the same row of the whole read.
    With neither, the whole file is read (every column, every record).

    ``RecordingError`` (with the file and what is wrong) for a missing, empty, non-MCAP,
    truncated or malformed file, one without the ``/rig/samples`` channel, an unknown column
    or a window that ends before it starts.
    """
    path = Path(path)
    wanted = _check_columns(path, columns)
    window = _check_window(path, start_s, end_s)
    mapped, buf = open_mapped(path)
    try:
        # the columns take about 1.5 times the file's compressed bytes (every column read)
        with small_pages(2 * len(buf)):
            if wanted is None and window is None:
                run = _load_whole(path, buf, validate_crc=validate_crc, mapped=mapped)
            else:
                plan = _walk(path, buf, capacity=None, sample_times=True, mapped=mapped)
                run = _load_window(plan, buf, wanted, window, validate_crc=validate_crc)
    finally:
        del buf
        close_mapped(mapped)
    return run


@dataclass(frozen=True)
class SampleBlock:
    """One block of ``iter_samples``: the samples with ``start_s <= time_s < end_s`` [s], and
    ``overlap_s`` more on each side when asked."""

    start_s: float
    end_s: float
    #: as ``Run.samples`` of ``load_run(path, columns=..., start_s=..., end_s=...)`` over the
    #: block and its overlaps
    samples: pd.DataFrame
    #: the sample counter's jumps inside ``samples`` (``Run.gaps``)
    gaps: pd.DataFrame
    warnings: list[str]
    #: the rows of ``samples`` inside the block itself (all of them without an overlap)
    core: slice = field(default_factory=lambda: slice(None))


def iter_samples(
    path: str | Path,
    *,
    columns: Sequence[str] | None = None,
    block_s: float = 60.0,
    start_s: float | None = None,
    end_s: float | None = None,
    validate_crc: bool = False,
    cuts_s: Sequence[float] | None = None,
    overlap_s: float = 0.0,
) -> Iterator[SampleBlock]:
    """The samples of a run in consecutive blocks of ``block_s`` seconds of ``time_s``, so that
    a run of any length is processed in bounded memory: the file's data section is walked
    once, then each block decompresses only the chunks that meet it (a chunk across a block
    boundary is read for both blocks) and copies only the asked ``columns``.

    ``cuts_s`` [s] puts the block boundaries there instead (e.g. at segment starts; those
    outside the window are ignored). ``overlap_s`` [s] adds that much of the neighbouring
    samples on each side (for filters that need them); ``SampleBlock.core`` says which rows are
    the block's own.

    The blocks cover ``[start_s, end_s)`` (default: the whole run) up to the last sample;
    concatenated, their cores equal ``load_run(path, columns=..., start_s=..., end_s=...)``
    row for row. A file whose chunks have no sample message index (not rigctl's) comes as one
    block. ``RecordingError`` as ``load_run``, and for a block length that is not positive, a
    cut that is not a number or an overlap that is negative.
    """
    path = Path(path)
    wanted = _check_columns(path, columns)
    if not (isinstance(block_s, (int, float)) and math.isfinite(block_s) and block_s > 0):
        raise RecordingError(
            "block length must be positive",
            file=path,
            field="block_s",
            value=block_s,
            allowed="> 0 [s]",
        )
    if not (isinstance(overlap_s, (int, float)) and math.isfinite(overlap_s) and overlap_s >= 0):
        raise RecordingError(
            "block overlap must be zero or positive",
            file=path,
            field="overlap_s",
            value=overlap_s,
            allowed=">= 0 [s]",
        )
    cuts = None
    if cuts_s is not None:
        cuts = sorted(set(_check_cuts(path, cuts_s)))
    window = _check_window(path, start_s, end_s) or (-math.inf, math.inf)
    mapped, buf = open_mapped(path)
    try:
        plan = _walk(path, buf, capacity=None, sample_times=True, mapped=mapped)
        drop_pages(mapped)  # the walk read every chunk's header and index (and pages around)
        t0 = plan.t0_ns
        last = plan.last_sample_ns
        if t0 is None or last is None:
            run = _load_window(plan, buf, wanted, window, validate_crc=validate_crc)
            yield SampleBlock(window[0], window[1], run.samples, run.gaps, run.warnings)
            return
        last_s = (last - t0) * _NS
        lo = max(window[0], 0.0)  # t0 is the first sample: none has a negative time
        for block_lo, block_hi in _block_bounds(lo, window[1], last_s, block_s, cuts):
            read = (max(block_lo - overlap_s, window[0]), min(block_hi + overlap_s, window[1]))
            with small_pages():
                run = _load_window(plan, buf, wanted, read, validate_crc=validate_crc)
            core = slice(None)
            if overlap_s:
                t = run.samples["time_s"].to_numpy()
                core = slice(
                    int(np.searchsorted(t, block_lo, "left")),
                    int(np.searchsorted(t, block_hi, "left")),
                )
            block = SampleBlock(block_lo, block_hi, run.samples, run.gaps, run.warnings, core)
            del run
            drop_pages(mapped)  # the block's chunks are read: their file pages can go
            yield block
            del block
    finally:
        del buf
        close_mapped(mapped)


def _check_cuts(path: Path, cuts_s: Sequence[float]) -> list[float]:
    out = []
    for value in cuts_s:
        if not isinstance(value, (int, float, np.floating, np.integer)) or not math.isfinite(
            float(value)
        ):
            raise RecordingError(
                "block boundary is not a finite number", file=path, field="cuts_s", value=value
            )
        out.append(float(value))
    return out


def _block_bounds(
    lo: float, hi: float, last_s: float, block_s: float, cuts: list[float] | None
) -> Iterator[tuple[float, float]]:
    """(start, end) [s] of each block of ``[lo, hi)`` up to the last sample (``last_s``): at
    ``cuts`` when given, else every ``block_s``."""
    if cuts is not None:
        if lo <= last_s and lo < hi:
            inside = [c for c in cuts if lo < c < hi and c <= last_s]
            yield from itertools.pairwise([lo, *inside, hi])
        return
    k = 0
    while True:
        block_lo = lo + k * block_s
        if block_lo > last_s or block_lo >= hi:
            return
        yield block_lo, min(lo + (k + 1) * block_s, hi)
        k += 1


@dataclass(repr=False)
class RunRecords:
    """A run file's records without its samples (``load_records``): what a pass over a long
    run in blocks needs to plan them. Times count from ``t0_ns``, as in ``Run``."""

    path: Path
    segments: pd.DataFrame
    events: pd.DataFrame
    commands: pd.DataFrame
    conditions: pd.DataFrame
    frames: pd.DataFrame
    metadata: dict[str, dict[str, str]]
    attachments: dict[str, bytes]
    attachment_media_types: dict[str, str]
    channels: dict[str, ChannelInfo]
    #: DAQ time of the first sample [ns]
    t0_ns: int
    #: messages on the samples channel (a sample the file holds twice counts twice)
    sample_messages: int
    #: ``time_s`` of the last sample [s] (NaN without samples)
    last_sample_s: float
    chunk_count: int
    library: str
    file_size: int
    log_time_offset_ns: int

    def __repr__(self) -> str:
        return (
            f"<RunRecords {self.path.name}: {self.sample_messages} sample messages to "
            f"{self.last_sample_s:.3f} s, {len(self.segments)} segments, {len(self.events)} "
            f"events, metadata {sorted(self.metadata)}>"
        )


def load_records(path: str | Path, *, validate_crc: bool = False) -> RunRecords:
    """Every record of a complete run file but its samples: the tables of ``load_run`` besides
    ``samples`` and ``gaps``, equal to those of the whole read, in memory that does not grow
    with the run's length (every chunk is decompressed, its samples only counted).

    A file whose chunks have no sample message index (not rigctl's) has its DAQ times read to
    find the first and last sample. ``RecordingError`` as ``load_run``.
    """
    path = Path(path)
    mapped, buf = open_mapped(path)
    try:
        plan = _walk(path, buf, capacity=None, sample_times=True, mapped=mapped)
        drop_pages(mapped)  # the walk read every chunk's header and index (and pages around)
        t0 = plan.t0_ns
        if t0 is None:
            run = _load_window(plan, buf, (), None, validate_crc=validate_crc)
            t = run.samples["time_s"].to_numpy()
            return RunRecords(
                path=path,
                segments=run.segments,
                events=run.events,
                commands=run.commands,
                conditions=run.conditions if run.conditions is not None else _timed([], 0),
                frames=run.frames,
                metadata=run.metadata,
                attachments=run.attachments,
                attachment_media_types=run.attachment_media_types,
                channels=run.channels,
                t0_ns=run.t0_ns,
                sample_messages=len(t),
                last_sample_s=float(t[-1]) if len(t) else math.nan,
                chunk_count=run.chunk_count,
                library=run.library,
                file_size=len(buf),
                log_time_offset_ns=run.log_time_offset_ns,
            )
        counts: list[int | None] = [None] * len(plan.chunk_offsets)  # counted, not copied
        scanner = _window_scanner(plan, (), counts)
        scanner.samples = SampleColumns(None, keep=False)
        chunks = plan.chunks
        for first in range(0, len(chunks), _CHUNKS_PER_DROP):
            part = slice(first, first + _CHUNKS_PER_DROP)
            _decode(plan, scanner, chunks[part], counts[part], validate_crc=validate_crc)
            drop_pages(mapped)
        c = scanner.contents
        if c.sample_channel_id is None:
            raise RecordingError(
                f"not a rigctl run: no {SAMPLES_TOPIC} channel",
                file=path,
                hint="topics in the file: "
                + (", ".join(ch.topic for ch in c.channels.values()) or "none"),
            )
        tables = _record_tables(path, c, t0, plan.log_offset_ns, scanner.samples.count)
        last = plan.last_sample_ns
        return RunRecords(
            path=path,
            segments=tables.segments,
            events=tables.events,
            commands=tables.commands,
            conditions=tables.conditions,
            frames=tables.frames,
            metadata=tables.metadata,
            attachments=tables.attachments,
            attachment_media_types=tables.attachment_media_types,
            channels=tables.channels,
            t0_ns=t0,
            sample_messages=scanner.samples.count,
            last_sample_s=(last - t0) * _NS if last is not None else math.nan,
            chunk_count=c.chunk_count,
            library=c.header_library,
            file_size=len(buf),
            log_time_offset_ns=plan.log_offset_ns,
        )
    finally:
        del buf
        close_mapped(mapped)


@dataclass
class _Plan:
    """A walk of a file's data section: every record outside chunks taken by ``scanner``, the
    chunks found (their headers read when asked: ``chunk``) and, per chunk, what its sample
    message index says."""

    path: Path
    scanner: Scanner
    #: per chunk: offset of its record, length of its content, and its first and last message
    #: log time (chunk header or chunk index)
    chunk_offsets: list[int]
    chunk_lengths: list[int]
    spans: list[tuple[int, int]]
    #: per chunk: where its sample message index record starts (None: it has none) and where
    #: its message indexes end; the index is read when asked (``samples_in``, ``sample_span``)
    index_at: list[int | None]
    index_end: list[int]
    buf: memoryview
    #: ``log_time - DAQ time`` [ns] (``Contents.log_offset_ns``)
    log_offset_ns: int = 0
    #: the file's mapping, whose pages the passes over chunks let go as they go (``drop_pages``)
    mapped: Any = None
    parsed: dict[int, _mcapio.ChunkRecord] = field(default_factory=dict)
    #: what the chunks hold uncompressed, together [bytes]
    uncompressed_bytes: int = 0
    #: per chunk read so far: sample count and the index's (log time, offset) u64 entries
    indexes: dict[int, tuple[int, memoryview]] = field(default_factory=dict)
    _headers_read: int = 0
    _spans: dict[int, tuple[int, int] | None] = field(default_factory=dict)

    def _index(self, i: int) -> tuple[int, memoryview] | None:
        """(samples, entries) of chunk ``i``'s sample message index (None without one);
        ``RecordingError`` if the record there is not one."""
        at = self.index_at[i]
        if at is None:
            return None
        known = self.indexes.get(i)
        if known is None:
            header = _INDEX_PREFIX.size - _mcapio.RECORD_PREFIX.size
            bad = at + _INDEX_PREFIX.size > self.index_end[i]
            if not bad:
                opcode, size, channel_id, length = _INDEX_PREFIX.unpack_from(self.buf, at)
                bad = (
                    opcode != Opcode.MESSAGE_INDEX
                    or channel_id != self.scanner.contents.sample_channel_id
                    or length > size - header
                    or at + _mcapio.RECORD_PREFIX.size + size > self.index_end[i]
                )
            if bad:
                raise RecordingError(
                    f"malformed MCAP: the chunk index points at byte {at}, where no message "
                    "index of the samples channel is",
                    file=self.path,
                )
            n = length // _mcapio.MESSAGE_INDEX_ENTRY_SIZE
            first = at + _INDEX_PREFIX.size
            known = self.indexes[i] = (
                n,
                self.buf[first : first + n * _mcapio.MESSAGE_INDEX_ENTRY_SIZE],
            )
            self._read_since_drop()
        return known

    def _read_since_drop(self) -> None:
        """Count one more chunk header or message index read: each faults in the pages around
        it (the kernel reads ahead), over every chunk of a long run most of the file (1.7 GB
        of an 8-hour run's 4 GB), held until let go; every ``_CHUNKS_PER_DROP`` they are."""
        self._headers_read += 1
        if self._headers_read % _CHUNKS_PER_DROP == 0:
            drop_pages(self.mapped)

    def samples_in(self, indices: Sequence[int]) -> list[int | None]:
        """Samples each of the chunks ``indices`` holds by its message index (None: none)."""
        return [None if (index := self._index(i)) is None else index[0] for i in indices]

    @property
    def chunk_samples(self) -> list[int | None]:
        return self.samples_in(range(len(self.chunk_offsets)))

    def chunk(self, i: int) -> _mcapio.ChunkRecord:
        """Chunk ``i``'s header (its data not read); ``RecordingError`` if it is malformed or
        is not what the chunk index says."""
        record = self.parsed.get(i)
        if record is None:
            at, length = self.chunk_offsets[i], self.chunk_lengths[i]
            prefix = _mcapio.RECORD_PREFIX
            opcode, size = prefix.unpack_from(self.buf, at)
            if opcode != Opcode.CHUNK or size != length:
                raise RecordingError(
                    f"malformed MCAP: the chunk index points at byte {at}, where no chunk of "
                    f"{length} bytes starts",
                    file=self.path,
                )
            content = self.buf[at + prefix.size : at + prefix.size + length]
            try:
                record = _mcapio.parse_chunk(content)
            except ValueError as exc:
                raise RecordingError(
                    f"malformed MCAP: {exc} (record at byte {at})", file=self.path
                ) from None
            if (record.message_start_time, record.message_end_time) != self.spans[i]:
                raise RecordingError(
                    f"malformed MCAP: the chunk at byte {at} holds messages from "
                    f"{record.message_start_time} to {record.message_end_time} ns, its chunk "
                    f"index says {self.spans[i][0]} to {self.spans[i][1]} ns",
                    file=self.path,
                )
            self.parsed[i] = record
            self._read_since_drop()
        return record

    def pick(self, indices: Sequence[int]) -> list[tuple[int, _mcapio.ChunkRecord]]:
        """(offset, header) of the chunks ``indices``."""
        return [(self.chunk_offsets[i], self.chunk(i)) for i in indices]

    @property
    def chunks(self) -> list[tuple[int, _mcapio.ChunkRecord]]:
        return self.pick(range(len(self.chunk_offsets)))

    def sample_span(self, i: int) -> tuple[int, int] | None:
        """First and last sample DAQ time [ns] of chunk ``i`` by its message index (None
        without one or without samples)."""
        if i not in self._spans:
            index = self._index(i)
            span = None
            if index is not None and index[0]:
                times = np.frombuffer(index[1], "<u8")[::2]
                span = (
                    int(times.min()) - self.log_offset_ns,
                    int(times.max()) - self.log_offset_ns,
                )
            self._spans[i] = span
        return self._spans[i]

    def _indexed(self) -> bool:
        """Every chunk has a sample index and no sample is outside chunks (rigctl's files)."""
        return self.scanner.samples.count == 0 and all(at is not None for at in self.index_at)

    @property
    def t0_ns(self) -> int | None:
        """DAQ time of the first sample (that of the whole read), from the message indexes
        alone; None when a chunk has no sample index (then only reading it would tell).

        Chunks are visited from the earliest message start time (chunk header), and the visit
        stops at one that starts after the earliest sample found: none of its messages, nor
        those of the chunks after it, can be earlier. In a file in log-time order that is the
        first chunk with samples."""
        if not self._indexed():
            return None
        best: int | None = None
        order = sorted(range(len(self.spans)), key=lambda i: self.spans[i][0])
        for i in order:
            start = self.spans[i][0] - self.log_offset_ns
            if best is not None and start > best:
                break
            span = self.sample_span(i)
            if span is not None and (best is None or span[0] < best):
                best = span[0]
        return best

    @property
    def last_sample_ns(self) -> int | None:
        """DAQ time of the last sample, as ``t0_ns`` (from the latest message end time)."""
        if not self._indexed():
            return None
        best: int | None = None
        order = sorted(range(len(self.spans)), key=lambda i: -self.spans[i][1])
        for i in order:
            end = self.spans[i][1] - self.log_offset_ns
            if best is not None and end < best:
                break
            span = self.sample_span(i)
            if span is not None and (best is None or span[1] > best):
                best = span[1]
        return best


#: a MessageIndex record's prefix and header in one: opcode, length, channel_id, entries length
_INDEX_PREFIX = struct.Struct("<BQHI")


def _walk(
    path: Path,
    buf: memoryview,
    *,
    capacity: int | None,
    sample_times: bool,
    mapped: Any = None,
) -> _Plan:
    """Walk the data section of a complete file: records outside chunks into a scanner, chunk
    headers and their sample message indexes collected. ``sample_times``: the columns are not
    sized from the summary (a part of the file is read). ``RecordingError`` for a truncated or
    malformed file.

    With a chunk index in the summary (rigctl's files), only the records between chunks are
    read, and a chunk's header only when it is decompressed (``_Plan.chunk``): a window of a
    long run reads the pages of its own chunks and few others. Without one, or when it does
    not match the data section, every record is walked (``_walk_records``)."""
    check_magic(path, buf)
    data_end, counts, summary_channels, chunk_indexes = _read_summary(path, buf)
    if capacity is None and not sample_times:
        for cid, channel in summary_channels.items():
            if channel.topic == SAMPLES_TOPIC:
                capacity = counts.get(cid)
    plan = None
    if chunk_indexes:
        plan = _walk_by_index(path, buf, data_end, chunk_indexes, None, mapped)
    if plan is None:
        plan = _walk_records(path, buf, data_end, None, mapped)
        plan.uncompressed_bytes = sum(chunk.uncompressed_size for chunk in plan.parsed.values())
    # the summary's sample count sizes the columns, unless the chunks cannot hold that many
    room = plan.uncompressed_bytes // _mcapio.SAMPLE_RECORD_DTYPE.itemsize
    if capacity and capacity <= room and plan.scanner.samples.count == 0:
        plan.scanner.samples = SampleColumns(capacity)
    # the message indexes hold log times: on the DAQ clock by the file's time base
    plan.log_offset_ns = plan.scanner.contents.log_offset_ns(path)
    return plan


#: a ChunkIndex record's fixed start: message start and end time, chunk offset and length
_CHUNK_INDEX_FIXED = struct.Struct("<QQQQ")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
_INDEX_OFFSET = struct.Struct("<HQ")  # one entry of a chunk index's message index offsets


class _NotIndexed(Exception):
    """The chunk index does not describe the data section: walk every record instead."""


def _parse_chunk_index(
    content: memoryview,
) -> tuple[int, int, int, int, dict[int, int], int, int]:
    """(message start time, end time, chunk offset, chunk record length, message index offset
    per channel, message index length, uncompressed size) of a ChunkIndex record's content."""
    try:
        start, end, at, length = _CHUNK_INDEX_FIXED.unpack_from(content, 0)
        pos = _CHUNK_INDEX_FIXED.size
        (map_length,) = _U32.unpack_from(content, pos)
        pos += 4
        offsets = dict(_INDEX_OFFSET.iter_unpack(content[pos : pos + map_length]))
        pos += map_length
        (index_length,) = _U64.unpack_from(content, pos)
        pos += 8
        (name_length,) = _U32.unpack_from(content, pos)
        pos += 4 + name_length + 8  # the compression's name, the compressed size
        (uncompressed,) = _U64.unpack_from(content, pos)
    except struct.error:
        raise _NotIndexed from None
    return start, end, at, length, offsets, index_length, uncompressed


def _walk_by_index(
    path: Path,
    buf: memoryview,
    data_end: int,
    chunk_indexes: list[memoryview],
    capacity: int | None,
    mapped: Any,
) -> _Plan | None:
    """The walk from the summary's chunk index: the records between the chunks (and their
    message indexes) are walked, the chunks themselves skipped; None when the index does not
    tile the data section (chunks out of order, overlapping or past its end, a chunk or a
    message index between them), so that every record is walked instead."""
    scanner = Scanner(path, capacity, validate_crc=False)
    try:
        entries = [_parse_chunk_index(content) for content in chunk_indexes]
        pos = len(_mcapio.MAGIC)
        for start, end, at, length, _, index_length, _ in entries:
            if at < pos or length < _mcapio.RECORD_PREFIX.size or end < start:
                return None
            if at > pos:  # most chunks follow the previous one's indexes directly
                _walk_between(path, buf, scanner, pos, at, last=False)
            pos = at + length + index_length
        if pos > data_end:
            return None
        _walk_between(path, buf, scanner, pos, data_end, last=True)
    except _NotIndexed:
        return None
    sample_id = scanner.contents.sample_channel_id
    index_at: list[int | None] = []
    index_end: list[int] = []
    for _, _, at, length, offsets, index_length, _ in entries:
        first, last = at + length, at + length + index_length
        where = offsets.get(sample_id) if sample_id is not None else None
        if where is not None and not first <= where < last:
            return None
        index_at.append(where)
        index_end.append(last)
    return _Plan(
        path,
        scanner,
        chunk_offsets=[e[2] for e in entries],
        chunk_lengths=[e[3] - _mcapio.RECORD_PREFIX.size for e in entries],
        spans=[(e[0], e[1]) for e in entries],
        index_at=index_at,
        index_end=index_end,
        buf=buf,
        mapped=mapped,
        uncompressed_bytes=sum(e[6] for e in entries),
    )


def _walk_between(
    path: Path, buf: memoryview, scanner: Scanner, start: int, end: int, *, last: bool
) -> None:
    """The records of ``buf[start:end]`` between two chunks into ``scanner``; ``_NotIndexed``
    at a chunk or a message index there (the chunk index left it out) and, for the ``last``
    stretch, without a data-end record."""
    at = start
    try:
        for record in _mcapio.iter_records(buf, start, end):
            at = record.offset
            if record.opcode in (Opcode.CHUNK, Opcode.MESSAGE_INDEX):
                raise _NotIndexed
            if record.opcode == Opcode.DATA_END:
                if not last:
                    raise _NotIndexed
                return
            scanner.record(record, buf)
    except _mcapio.ScanError:
        raise _NotIndexed from None  # walking every record says where and what
    except ValueError as exc:
        raise RecordingError(f"malformed MCAP: {exc} (record at byte {at})", file=path) from None
    if last:
        raise _NotIndexed


#: a MessageIndex record's prefix and header in one: opcode, length, channel_id, entries length
_INDEX_PREFIX = struct.Struct("<BQHI")


def _walk_records(
    path: Path, buf: memoryview, data_end: int, capacity: int | None, mapped: Any
) -> _Plan:
    """The walk of every record of the data section (files without a chunk index).

    With the file's ``mapped`` mapping, the pages read are let go every ``_CHUNKS_PER_DROP``
    chunks (``drop_pages``): reading a chunk's header and index maps the pages around them
    too, most of the file by the end of the walk."""
    scanner = Scanner(path, capacity, validate_crc=False)
    ended = False
    chunk_offsets: list[int] = []
    chunk_lengths: list[int] = []
    parsed: dict[int, _mcapio.ChunkRecord] = {}
    index_at: list[int | None] = []  # per chunk, its sample message index
    index_end: list[int] = []
    indexes: dict[int, tuple[int, memoryview]] = {}
    prefix = _mcapio.RECORD_PREFIX
    unpack_prefix = prefix.unpack_from
    unpack_index = _INDEX_PREFIX.unpack_from
    index_header = _INDEX_PREFIX.size
    entry_size = _mcapio.MESSAGE_INDEX_ENTRY_SIZE
    pos = at = len(_mcapio.MAGIC)
    try:
        # one chunk and its few message indexes per second of the run, the other records
        # (header, schemas, channels, metadata, attachments) few: a plain loop
        while pos < data_end:
            at = pos
            if data_end - pos < prefix.size:
                raise _mcapio.ScanError(
                    f"{data_end - pos} stray bytes at the end", pos, complete=False
                )
            opcode, length = unpack_prefix(buf, pos)
            if length > data_end - pos - prefix.size:
                raise _mcapio.ScanError(
                    f"record (opcode 0x{opcode:02x}) of {length} bytes runs past the end",
                    pos,
                    complete=False,
                )
            content_at = pos + prefix.size
            if opcode == Opcode.MESSAGE_INDEX and chunk_offsets:
                # the index after a chunk says how many samples it holds: with that,
                # each chunk's rows are known before it is decompressed
                if length < index_header - prefix.size:
                    raise ValueError(f"message index record of {length} bytes is too short")
                _, _, channel_id, entries = unpack_index(buf, pos)
                if entries > length - (index_header - prefix.size):
                    raise ValueError("message index entries run past the record")
                index_end[-1] = content_at + length
                if channel_id == scanner.contents.sample_channel_id:
                    n = entries // entry_size
                    index_at[-1] = pos
                    first = pos + index_header
                    indexes[len(index_at) - 1] = (n, buf[first : first + n * entry_size])
            elif opcode == Opcode.CHUNK:
                parsed[len(chunk_offsets)] = _mcapio.parse_chunk(
                    buf[content_at : content_at + length]
                )
                chunk_offsets.append(pos)
                chunk_lengths.append(length)
                if mapped is not None and len(chunk_offsets) % _CHUNKS_PER_DROP == 0:
                    drop_pages(mapped)
                index_at.append(None)
                index_end.append(content_at + length)
            elif opcode == Opcode.DATA_END:
                ended = True
                break
            elif opcode != Opcode.MESSAGE_INDEX:
                record = _mcapio.RawRecord(
                    opcode, pos, length, buf[content_at : content_at + length]
                )
                scanner.record(record, buf)
            pos = content_at + length
    except _mcapio.ScanError as exc:
        raise RecordingError(f"malformed MCAP: {exc} (at byte {exc.offset})", file=path) from None
    except (ValueError, struct.error) as exc:
        raise RecordingError(f"malformed MCAP: {exc} (record at byte {at})", file=path) from None
    if not ended:
        raise RecordingError("malformed MCAP: no data-end record", file=path)
    return _Plan(
        path,
        scanner,
        chunk_offsets=chunk_offsets,
        chunk_lengths=chunk_lengths,
        spans=[(parsed[i].message_start_time, parsed[i].message_end_time) for i in parsed],
        index_at=index_at,
        index_end=index_end,
        buf=buf,
        mapped=mapped,
        parsed=parsed,
        indexes=indexes,
    )


def _decode(
    plan: _Plan,
    scanner: Scanner,
    chunks: list[tuple[int, _mcapio.ChunkRecord]],
    chunk_samples: list[int | None],
    *,
    validate_crc: bool,
) -> None:
    """Decompress ``chunks`` into ``scanner`` (in threads when every count is known)."""
    path = plan.path
    sample_id = scanner.contents.sample_channel_id
    at = chunks[0][0] if chunks else 0
    try:
        if chunks and sample_id is None:
            # channels written inside chunks (not by rigctl): no look-ahead split
            for chunk_at, chunk in chunks:
                at = chunk_at
                scanner.chunk(chunk)
        elif _can_fill_in_parallel(scanner, chunk_samples, len(chunks)):
            _fill_in_parallel(
                scanner, chunks, chunk_samples, validate_crc=validate_crc, mapped=plan.mapped
            )
        else:
            for i, (chunk_at, (data, runs, others)) in enumerate(
                _mcapio.decompress_chunks(
                    chunks, validate_crc=validate_crc, sample_channel_id=sample_id
                )
            ):
                at = chunk_at
                scanner.chunk_data(data, runs, others)
                if plan.mapped is not None and i % _CHUNKS_PER_DROP == _CHUNKS_PER_DROP - 1:
                    drop_pages(plan.mapped)
    except _mcapio.ScanError as exc:
        raise RecordingError(f"malformed MCAP: {exc} (at byte {exc.offset})", file=path) from None
    except ValueError as exc:
        raise RecordingError(f"malformed MCAP: {exc} (record at byte {at})", file=path) from None


def _load_whole(path: Path, buf: memoryview, *, validate_crc: bool, mapped: Any = None) -> Run:
    plan = _walk(path, buf, capacity=None, sample_times=False, mapped=mapped)
    plan.scanner.validate_crc = validate_crc
    _decode(plan, plan.scanner, plan.chunks, plan.chunk_samples, validate_crc=validate_crc)
    drop_pages(mapped)
    return build_run(path, plan.scanner, file_size=len(buf))


#: margin [ns] around a window when choosing chunks (float seconds -> ns rounding)
_WINDOW_MARGIN_NS = 1_000


def _load_window(
    plan: _Plan,
    buf: memoryview,
    wanted: tuple[str, ...] | None,
    window: tuple[float, float] | None,
    *,
    validate_crc: bool,
) -> Run:
    """The ``Run`` of ``window`` (all of it when None) with the ``wanted`` columns (all when
    None): only the chunks meeting the window are decompressed."""
    t0 = plan.t0_ns
    if window is None or t0 is None:
        chunks, counts = plan.chunks, plan.chunk_samples
    else:
        # chunk headers hold log times: the window's DAQ times on the file's time base
        lo = t0 + plan.log_offset_ns + math.floor(max(window[0], -1e12) * 1e9) - _WINDOW_MARGIN_NS
        hi = t0 + plan.log_offset_ns + math.ceil(min(window[1], 1e12) * 1e9) + _WINDOW_MARGIN_NS
        picked = [i for i, (start, end) in enumerate(plan.spans) if end >= lo and start <= hi]
        chunks, counts = plan.pick(picked), plan.samples_in(picked)
    scanner = _window_scanner(plan, wanted, counts)
    _decode(plan, scanner, chunks, counts, validate_crc=validate_crc)
    return build_run(
        plan.path, scanner, file_size=len(buf), t0_ns=t0, window=window, columns_asked=wanted
    )


def _window_scanner(
    plan: _Plan, wanted: tuple[str, ...] | None, counts: list[int | None]
) -> Scanner:
    """A scanner that starts from what the walk found outside chunks and keeps the ``wanted``
    sample fields (with the DAQ time and ``seq``, which ordering, repeats and gaps need)."""
    walked = plan.scanner
    fields = None if wanted is None else (*wanted, "daq_time_ns", "seq")
    known = walked.samples.count == 0 and all(n is not None for n in counts)
    capacity = sum(n or 0 for n in counts) if known else None
    scanner = Scanner(plan.path, capacity, validate_crc=False)
    scanner.samples = SampleColumns(capacity, fields=fields)
    c, w = scanner.contents, walked.contents
    c.header_library = w.header_library
    c.schemas = dict(w.schemas)
    c.channels = dict(w.channels)
    c.metadata = list(w.metadata)
    c.attachments = list(w.attachments)
    c.sample_channel_id = w.sample_channel_id
    for channel_id, messages in w.messages.items():
        c.messages[channel_id] = list(messages)
    if walked.samples.count:  # samples outside chunks (not rigctl's files): taken again
        scanner.samples.add(_outside_samples(walked))
    return scanner


def _outside_samples(walked: Scanner) -> np.ndarray:
    columns = walked.samples.finish()
    n = walked.samples.count
    records = np.zeros(n, _mcapio.SAMPLE_RECORD_DTYPE)
    for name in SAMPLE_DTYPE.names or ():
        records["sample"][name] = columns[name][:n]
    records["publish_time"] = columns[_HOST][:n]
    return records


def _check_columns(path: Path, columns: Sequence[str] | None) -> tuple[str, ...] | None:
    """The asked sample columns, in the order asked (``time_s`` is always there)."""
    if columns is None:
        return None
    if isinstance(columns, str):
        columns = [columns]
    out: list[str] = []
    for name in columns:
        if name == "time_s":
            continue
        if name not in COLUMN_NAMES:
            raise RecordingError(
                "unknown sample column",
                file=path,
                field="columns",
                value=name,
                allowed=", ".join(("time_s", *COLUMN_NAMES)),
            )
        if name not in out:
            out.append(name)
    return tuple(out)


def _check_window(
    path: Path, start_s: float | None, end_s: float | None
) -> tuple[float, float] | None:
    """(start, end) [s] of a window, or None for the whole run."""
    if start_s is None and end_s is None:
        return None
    for name, value in (("start_s", start_s), ("end_s", end_s)):
        if value is not None and (not isinstance(value, (int, float)) or math.isnan(value)):
            raise RecordingError("window bound is not a number", file=path, field=name, value=value)
    lo = -math.inf if start_s is None else float(start_s)
    hi = math.inf if end_s is None else float(end_s)
    if hi < lo:
        raise RecordingError(
            "window ends before it starts",
            file=path,
            field="end_s",
            value=end_s,
            allowed=f">= start_s ({start_s})",
        )
    return lo, hi


def drop_pages(mapped: Any) -> None:
    """Let the kernel take back the pages of the mapped file read so far.

    Pages of a memory-mapped file that were read count in the process's resident set until the
    mapping is closed: a pass over a long run in blocks would otherwise hold the whole file
    (500 MB an hour at 2 kHz) by its end. ``MADV_DONTNEED`` unmaps them; they stay in the page
    cache, and a later read of the same bytes maps them again. Nothing where ``madvise`` is
    missing (not Linux or BSD).
    """
    if mapped is not None and hasattr(mmap, "MADV_DONTNEED"):
        with contextlib.suppress(OSError, ValueError):
            mapped.madvise(mmap.MADV_DONTNEED)


#: chunks decompressed between two ``drop_pages`` of a pass that keeps no samples (about 70 MB
#: of a 2 kHz run file)
_CHUNKS_PER_DROP = 512


def close_mapped(mapped: Any) -> None:
    """Close a mapping unless views of it are still alive (then garbage collection closes it)."""
    if mapped is not None:
        with contextlib.suppress(BufferError):
            mapped.close()


def _can_fill_in_parallel(scanner: Scanner, chunk_samples: list[int | None], n_chunks: int) -> bool:
    """Every chunk's sample count known from its message index, and they add up to the
    preallocated columns (no samples outside chunks)."""
    if n_chunks < 2 or scanner.samples.count or any(n is None for n in chunk_samples):
        return False
    return sum(n or 0 for n in chunk_samples) == scanner.samples.preallocated


#: uncompressed bytes of the chunks one worker job takes in a row (a few 1 s chunks at 2 kHz):
#: fewer, longer jobs hand the GIL over less often than one job per chunk
_JOB_BYTES = 1 << 20


def _fill_in_parallel(
    scanner: Scanner,
    chunks: list[tuple[int, _mcapio.ChunkRecord]],
    chunk_samples: list[int | None],
    *,
    validate_crc: bool,
    mapped: Any = None,
) -> None:
    """Decompress, split and copy every chunk into its own rows, in worker threads (a few
    consecutive chunks a job); the few other records are taken here, in file order (and the
    file's pages let go every ``_CHUNKS_PER_DROP`` chunks when ``mapped`` is given)."""
    sample_id = scanner.contents.sample_channel_id
    assert sample_id is not None  # _decode reads a file without one chunk by chunk
    starts = np.concatenate([[0], np.cumsum([n or 0 for n in chunk_samples])]).astype(np.int64)
    Job = list[tuple[int, _mcapio.ChunkRecord, int, int]]  # (offset, chunk, first row, rows)
    jobs: list[tuple[int, Job]] = []
    size = _JOB_BYTES
    for i, (at, chunk) in enumerate(chunks):
        if size >= _JOB_BYTES:
            jobs.append((at, []))
            size = 0
        jobs[-1][1].append((at, chunk, int(starts[i]), int(chunk_samples[i] or 0)))
        size += chunk.uncompressed_size
    columns = scanner.samples
    fill = columns.filler(int(starts[-1]))

    def one(
        chunk: _mcapio.ChunkRecord, start: int, expected: int
    ) -> tuple[bytes, list[_mcapio.RawRecord]]:
        data = _mcapio.decompress_chunk(chunk, validate_crc=validate_crc)
        if fill is not None:
            filled = fill(data, sample_id, start, start + expected)
            if filled is not None and filled[0] == expected:
                return data, filled[1]
        runs, others = _mcapio.split_chunk(data, sample_id)
        got = sum(len(run) for _, run in runs)
        if got != expected:
            for other in others:  # a sample message that is not well formed says why
                if other.opcode == Opcode.MESSAGE:
                    scanner.check_sample_message(other)
            raise ValueError(f"holds {got} samples, its message index lists {expected}")
        columns.put(start, runs)
        return data, others

    def work(job: Job) -> list[tuple[bytes, list[_mcapio.RawRecord]]]:
        out = []
        for at, chunk, start, expected in job:
            try:
                out.append(one(chunk, start, expected))
            except ValueError as exc:  # located at its own chunk, not the job's first
                raise _mcapio.ScanError(f"chunk: {exc}", at, complete=True) from None
        return out

    taken = 0
    for _, done in _mcapio.pipelined(jobs, work):
        for data, others in done:
            scanner.chunk_data(data, [], others)
            taken += 1
            if mapped is not None and taken % _CHUNKS_PER_DROP == 0:
                drop_pages(mapped)
    scanner.samples.count = int(starts[-1])


# --- DataFrames ----------------------------------------------------------------------------------


def build_run(
    path: Path,
    scanner: Scanner,
    *,
    file_size: int,
    t0_ns: int | None = None,
    window: tuple[float, float] | None = None,
    columns_asked: tuple[str, ...] | None = None,
) -> Run:
    """The ``Run`` of a finished scan. A ``window`` keeps the samples and records whose time
    from ``t0_ns`` (the whole run's first sample; from what was read when None) is in it;
    ``columns_asked``: the sample columns besides ``time_s`` and ``daq_time_ns`` (all when None)."""
    import pandas as pd

    c = scanner.contents
    if c.sample_channel_id is None:
        raise RecordingError(
            f"not a rigctl run: no {SAMPLES_TOPIC} channel",
            file=path,
            hint="topics in the file: "
            + (", ".join(ch.topic for ch in c.channels.values()) or "none"),
        )
    columns = scanner.samples.finish()
    offset = c.log_offset_ns(path)
    if window is not None:
        columns, t0_ns = _in_window(c, columns, window, t0_ns, offset)
    daq = columns["daq_time_ns"]
    warnings: list[str] = []
    if len(daq) > 1 and not bool(np.all(daq[1:] > daq[:-1])):
        ordered = bool(np.all(daq[1:] >= daq[:-1]))
        if not ordered:
            order = np.lexsort((columns["seq"], daq))  # stable: first in the file first
            columns = {name: column[order] for name, column in columns.items()}
            daq = columns["daq_time_ns"]
        seq = columns["seq"]
        repeat = np.zeros(len(daq), bool)
        # a sample is a repeat when one with its seq and DAQ time came before it (after the
        # sort, equal DAQ times are adjacent; equal seqs among them are, too)
        repeat[1:] = (daq[1:] == daq[:-1]) & (seq[1:] == seq[:-1])
        if repeat.any():
            keep = ~repeat
            columns = {name: column[keep] for name, column in columns.items()}
            daq = columns["daq_time_ns"]
            warnings.append(
                f"{int(repeat.sum())} samples repeated in the file (same seq and DAQ time as "
                "an earlier one, e.g. a chunk written twice) were dropped; the first of each "
                "is kept"
            )
        if not ordered:
            warnings.append("samples were not in DAQ-time order in the file; sorted")
    by_topic = {ch.topic: ch.id for ch in c.channels.values()}
    json_times = [
        log - offset
        for topic in (SEGMENTS_TOPIC, EVENTS_TOPIC, COMMANDS_TOPIC)
        for _, log, _, _ in c.messages.get(by_topic.get(topic, -1), [])
    ]
    if t0_ns is not None:
        t0 = t0_ns
    else:
        t0 = int(daq[0]) if len(daq) else min(json_times) if json_times else 0
    time_s = seconds_since(daq, t0)
    frame: dict[str, np.ndarray] = {"time_s": time_s}
    if columns_asked is None:
        frame.update(columns)
    else:
        frame["daq_time_ns"] = daq
        frame.update({name: columns[name] for name in columns_asked})
    samples = pd.DataFrame(frame, copy=False)

    tables = _record_tables(path, c, t0, offset, len(daq))
    return Run(
        path=path,
        samples=samples,
        segments=tables.segments,
        events=tables.events,
        commands=tables.commands,
        frames=tables.frames,
        metadata=tables.metadata,
        attachments=tables.attachments,
        attachment_media_types=tables.attachment_media_types,
        gaps=gaps_table(columns["seq"], time_s),
        channels=tables.channels,
        t0_ns=t0,
        chunk_count=c.chunk_count,
        library=c.header_library,
        file_size=file_size,
        warnings=warnings,
        conditions=tables.conditions,
        log_time_offset_ns=offset,
    )


@dataclass
class _Tables:
    segments: pd.DataFrame
    events: pd.DataFrame
    commands: pd.DataFrame
    conditions: pd.DataFrame
    frames: pd.DataFrame
    metadata: dict[str, dict[str, str]]
    attachments: dict[str, bytes]
    attachment_media_types: dict[str, str]
    channels: dict[str, ChannelInfo]


def _record_tables(path: Path, c: Contents, t0: int, offset: int, sample_count: int) -> _Tables:
    """The tables of a scan's records besides the samples (times from ``t0``)."""
    by_topic = {ch.topic: ch.id for ch in c.channels.values()}
    json_records: dict[str, list[dict[str, Any]]] = {}
    for topic in (SEGMENTS_TOPIC, EVENTS_TOPIC, COMMANDS_TOPIC, CONDITIONS_TOPIC):
        records = []
        for _, log_time, _publish_time, data in c.messages.get(by_topic.get(topic, -1), []):
            try:
                record = json.loads(data)
            except (json.JSONDecodeError, UnicodeDecodeError):
                raise RecordingError(
                    f"malformed MCAP: a {topic} message is not JSON",
                    file=path,
                    value=data[:_SHOWN_BYTES],
                ) from None
            if not isinstance(record, dict):
                raise RecordingError(
                    f"malformed MCAP: a {topic} message is not an object", file=path
                )
            record.setdefault("daq_time_ns", log_time - offset)
            records.append(record)
        json_records[topic] = records

    channels: dict[str, ChannelInfo] = {}
    for ch in c.channels.values():
        schema = c.schemas.get(ch.schema_id)
        count = sample_count if ch.id == c.sample_channel_id else len(c.messages.get(ch.id, ()))
        channels[ch.topic] = ChannelInfo(
            id=ch.id,
            topic=ch.topic,
            message_encoding=ch.message_encoding,
            schema_name=schema.name if schema else "",
            schema_encoding=schema.encoding if schema else "",
            metadata=dict(ch.metadata),
            message_count=count,
        )

    metadata: dict[str, dict[str, str]] = {}
    for name, values in c.metadata:
        metadata[name] = values
    return _Tables(
        segments=_segments(json_records[SEGMENTS_TOPIC], t0),
        events=_timed(json_records[EVENTS_TOPIC], t0),
        commands=_timed(json_records[COMMANDS_TOPIC], t0),
        conditions=_timed(json_records[CONDITIONS_TOPIC], t0),
        frames=_frames(c.messages.get(by_topic.get(FRAMES_TOPIC, -1), []), t0, offset),
        metadata=metadata,
        attachments={a.name: a.data for a in c.attachments},
        attachment_media_types={a.name: a.media_type for a in c.attachments},
        channels=channels,
    )


def _in_window(
    contents: Contents,
    columns: dict[str, np.ndarray],
    window: tuple[float, float],
    t0_ns: int | None,
    offset_ns: int,
) -> tuple[dict[str, np.ndarray], int]:
    """The samples and messages whose time from ``t0_ns`` [s] is in ``window`` (half open),
    computed as ``time_s`` is; and ``t0_ns`` (from what was read when None). Messages are
    placed by their log time on the DAQ clock (log time - ``offset_ns``)."""
    daq = columns["daq_time_ns"]
    if t0_ns is None:
        json_times = [
            log - offset_ns for msgs in contents.messages.values() for _, log, _, _ in msgs
        ]
        t0_ns = int(daq.min()) if len(daq) else min(json_times) if json_times else 0
    t = seconds_since(daq, t0_ns)
    inside = (t >= window[0]) & (t < window[1])
    if not inside.all():
        rows = np.flatnonzero(inside)
        if len(rows) and rows[-1] - rows[0] + 1 == len(rows):
            # the usual case (samples in order): one range, kept as views, not copied
            part = slice(int(rows[0]), int(rows[-1]) + 1)
            columns = {name: column[part] for name, column in columns.items()}
        else:
            columns = {name: column[inside] for name, column in columns.items()}
    origin = t0_ns + offset_ns
    for channel_id, messages in list(contents.messages.items()):
        contents.messages[channel_id] = [
            m for m in messages if window[0] <= (m[1] - origin) * _NS < window[1]
        ]
    return columns, t0_ns


def seconds_since(daq: np.ndarray, t0: int) -> np.ndarray:
    """``(daq - t0) * 1e-9`` [s], value for value, with one new array instead of two: the
    integer difference is cast to float64 as it is written, then scaled in place."""
    out = np.empty(len(daq), np.float64)
    np.subtract(daq, t0, out=out, casting="unsafe")
    out *= _NS
    return out


def gaps_table(seq: np.ndarray, time_s: np.ndarray) -> pd.DataFrame:
    """Jumps of the (wrapping uint32) sample counter."""
    import pandas as pd

    if len(seq) < 2:
        idx = np.zeros(0, dtype=np.int64)
        step = np.zeros(0, dtype=np.int64)
    else:
        # modulo 2**32: wrap-around is a step of 1 (seq is uint32 already: no copy)
        steps = (seq[1:] - seq[:-1]).astype(np.uint32, copy=False)
        idx = np.flatnonzero(steps != 1)
        step = steps[idx].astype(np.int64)
        step[step >= 2**31] -= 2**32  # a step back: repeated or reordered samples
    return pd.DataFrame(
        {
            "after_seq": seq[idx].astype(np.int64) if len(seq) else np.zeros(0, np.int64),
            "missing": step - 1,
            "t_s": time_s[idx] if len(seq) else np.zeros(0),
            "t_resume_s": time_s[idx + 1] if len(seq) else np.zeros(0),
        }
    )


def _timed(records: list[dict[str, Any]], t0: int) -> pd.DataFrame:
    import pandas as pd

    if not records:
        return pd.DataFrame({"daq_time_ns": np.zeros(0, np.int64), "t_s": np.zeros(0)})
    table = pd.DataFrame.from_records(records)
    table.insert(1, "t_s", (table["daq_time_ns"].astype(np.int64) - t0) * _NS)
    return table


def _segments(records: list[dict[str, Any]], t0: int) -> pd.DataFrame:
    """One row per segment index: start marker's fields, then fields only the end marker has."""
    import pandas as pd

    rows: dict[int, dict[str, Any]] = {}
    measured = ("t_start_s", "t_end_s")
    for record in records:
        # a record's own (planned) t_start_s / t_end_s must not hide the measured ones
        record = {f"planned_{k}" if k in measured else k: v for k, v in record.items()}
        index = int(record.get("index", -1))
        row = rows.setdefault(index, {"index": index, "t_start_s": np.nan, "t_end_s": np.nan})
        phase = record.get("phase", "start")
        t = (int(record["daq_time_ns"]) - t0) * _NS
        if phase == "end":
            row["t_end_s"] = t
            for key, value in record.items():
                if key not in ("phase", "daq_time_ns"):
                    row.setdefault(key, value)
        else:
            row["t_start_s"] = t
            for key, value in record.items():
                if key not in ("phase", "daq_time_ns"):
                    row[key] = value
    if not rows:
        return pd.DataFrame(
            {"index": np.zeros(0, np.int64), "t_start_s": np.zeros(0), "t_end_s": np.zeros(0)}
        )
    return pd.DataFrame.from_records([rows[i] for i in sorted(rows)])


def _frames(messages: list[tuple[int, int, int, bytes]], t0: int, offset: int) -> pd.DataFrame:
    """The frames' table; a frame's DAQ time is its log time on the DAQ clock."""
    import struct

    import pandas as pd

    fixed = struct.Struct("<I??xxI")
    rows = []
    for _, log_time, publish_time, data in messages:
        if len(data) < 4 + fixed.size:
            continue
        daq_time = log_time - offset
        arbitration_id, is_fd, is_rx, length = fixed.unpack_from(data, 4)
        payload = data[4 + fixed.size : 4 + fixed.size + length]
        rows.append(
            (
                (daq_time - t0) * _NS,
                publish_time,
                daq_time,
                arbitration_id,
                is_fd,
                "rx" if is_rx else "tx",
                payload,
            )
        )
    return pd.DataFrame(
        rows,
        columns=[
            "t_s",
            "host_time_ns",
            "daq_time_ns",
            "arbitration_id",
            "is_fd",
            "direction",
            "data",
        ],
    )

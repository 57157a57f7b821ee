"""Low-level MCAP I/O shared by the run writer, the reader and recovery.

The record layouts are those of the MCAP specification (https://mcap.dev/spec) as implemented by
the ``mcap`` package's ``records.py``; the few-per-file records (header, schema, channel,
metadata, attachment, indexes, statistics, footer) are written with those dataclasses. What this
module adds is the part the ``mcap`` writer cannot do cheaply: whole chunks built elsewhere from
numpy arrays (one record per sample, see ``SAMPLE_RECORD_DTYPE``), written with their message
indexes and flushed as soon as they are complete, and a record scanner over an in-memory buffer.
"""

from __future__ import annotations

import struct
import threading
import zlib
from collections import defaultdict
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import BinaryIO, TypeVar

import numpy as np
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    McapRecord,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

from rigctl.recording.schema import CDR_HEADER, SAMPLE_DTYPE

MAGIC = b"\x89MCAP0\r\n"
#: every record starts with its opcode (uint8) and the length of its content (uint64)
RECORD_PREFIX = struct.Struct("<BQ")
#: opcode 0x00 is reserved by the MCAP specification: no record has it
INVALID_OPCODE = 0x00
#: channel_id, sequence, log_time, publish_time; the message data follows
MESSAGE_HEADER = struct.Struct("<HIQQ")
#: a MessageIndex record's content: channel_id u16, then the byte length of its entries
MESSAGE_INDEX_HEADER = struct.Struct("<HI")
#: one MessageIndex entry: (log_time u64, offset u64)
MESSAGE_INDEX_ENTRY_SIZE = 16
#: message_start_time, message_end_time, uncompressed_size, uncompressed_crc
CHUNK_FIXED = struct.Struct("<QQQI")
#: the content of a footer record: summary_start, summary_offset_start, summary_crc
FOOTER_CONTENT_SIZE = 8 + 8 + 4
#: a footer record then the closing magic end every complete file
FOOTER_RECORD_SIZE = RECORD_PREFIX.size + FOOTER_CONTENT_SIZE
TRAILER_SIZE = FOOTER_RECORD_SIZE + len(MAGIC)

#: one sample message as a complete MCAP Message record: its bytes from the opcode to the end of
#: the CDR payload. All sample records have this length, so a run of them is a numpy array.
#: Offsets: opcode u8 @0, record length u64 @1, then the Message fields of the MCAP spec
#: (channel_id u16 @9, sequence u32 @11, log_time u64 @15, publish_time u64 @23), then the
#: data: the 4-byte CDR encapsulation header @31 and the sample row @35.
SAMPLE_RECORD_DTYPE = np.dtype(
    {
        "names": [
            "opcode",
            "length",
            "channel_id",
            "sequence",
            "log_time",
            "publish_time",
            "cdr_header",
            "sample",
        ],
        "formats": ["u1", "<u8", "<u2", "<u4", "<i8", "<i8", "<u4", SAMPLE_DTYPE],
        "offsets": [0, 1, 9, 11, 15, 23, 31, 35],
        "itemsize": 35 + SAMPLE_DTYPE.itemsize,
    }
)
#: the ``length`` field of a sample record (everything after the 9-byte prefix)
SAMPLE_RECORD_LENGTH = SAMPLE_RECORD_DTYPE.itemsize - RECORD_PREFIX.size
CDR_HEADER_U32 = int.from_bytes(CDR_HEADER, "little")

#: the constant bytes of a sample record as three little-endian words, to check a run of records
#: in three comparisons: bytes 0-7 (the opcode and the low 7 bytes of the length), bytes 7-10
#: (the length's top 2 bytes, zero, and the channel id), bytes 31-34 (the CDR header)
_SAMPLE_KEY_DTYPE = np.dtype(
    {
        "names": ["head", "channel", "cdr_header"],
        "formats": ["<u8", "<u4", "<u4"],
        "offsets": [0, 7, 31],
        "itemsize": SAMPLE_RECORD_DTYPE.itemsize,
    }
)
_SAMPLE_HEAD = Opcode.MESSAGE | (SAMPLE_RECORD_LENGTH << 8)

#: zstd's first "fast" level. Measured on noisy 2 kHz sample chunks against the default level 3:
#: chunks 4 % larger, compression 2.4x and decompression about 4x faster (it skips entropy
#: coding of the literals, which are mostly the random low bytes of float64 readings). The
#: reader's speed is bounded by decompression, so this is the level that pays.
ZSTD_LEVEL = -1


def encode_record(record: McapRecord) -> bytes:
    """The bytes of one record, written by the ``mcap`` dataclass itself."""
    builder = RecordBuilder()
    record.write(builder)
    return bytes(builder.end())


def encode_message(
    channel_id: int, sequence: int, log_time: int, publish_time: int, data: bytes
) -> bytes:
    """The bytes of one Message record."""
    return (
        RECORD_PREFIX.pack(Opcode.MESSAGE, MESSAGE_HEADER.size + len(data))
        + MESSAGE_HEADER.pack(channel_id, sequence & 0xFFFFFFFF, log_time, publish_time)
        + data
    )


def encode_message_index(channel_id: int, times: np.ndarray, offsets: np.ndarray) -> bytes:
    """A MessageIndex record for one channel of one chunk: (log time, offset) pairs."""
    pairs = np.empty((len(times), 2), dtype="<u8")
    pairs[:, 0] = times
    pairs[:, 1] = offsets
    body = MESSAGE_INDEX_HEADER.pack(channel_id, pairs.nbytes) + pairs.tobytes()
    return RECORD_PREFIX.pack(Opcode.MESSAGE_INDEX, len(body)) + body


#: what ``McapSink.mark`` returns: committed bytes, index counts, message counts and times
SinkMark = tuple[int, int, int, int, dict[int, int], int | None, int | None]


class McapSink:
    """Writes one MCAP file record by record and keeps what its summary section needs.

    The order of calls is the file's order: ``start``, then schemas, channels, metadata,
    attachments and chunks in any order, then ``finish``. Every call that completes a record
    group pushes it to the operating system (``flush``), so a process killed at any moment
    leaves a file whose complete chunks can be recovered.
    """

    def __init__(self, stream: BinaryIO) -> None:
        self._stream = stream
        self._pos = 0
        #: end of the last complete record group (the last ``flush``): what ``rollback``
        #: returns to after a failed write
        self.committed = 0
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.chunk_indexes: list[ChunkIndex] = []
        self.attachment_indexes: list[AttachmentIndex] = []
        self.metadata_indexes: list[MetadataIndex] = []
        self.message_counts: dict[int, int] = defaultdict(int)
        self.message_start_time: int | None = None
        self.message_end_time: int | None = None
        self._compressor = zstandard.ZstdCompressor(level=ZSTD_LEVEL, write_checksum=True)

    @property
    def position(self) -> int:
        """Bytes written so far."""
        return self._pos

    def _write(self, data: bytes | bytearray | memoryview) -> int:
        offset = self._pos
        view = memoryview(data).cast("B")
        while view:  # an unbuffered stream may take part of a write (a nearly full disk)
            n = self._stream.write(view)
            if n is None or n >= len(view):
                break
            view = view[n:]
        self._pos += len(data)
        return offset

    def flush(self) -> None:
        self._stream.flush()
        self.committed = self._pos

    def mark(self) -> SinkMark:
        """The file's committed state, to return to with ``reset``."""
        return (
            self.committed,
            len(self.chunk_indexes),
            len(self.attachment_indexes),
            len(self.metadata_indexes),
            dict(self.message_counts),
            self.message_start_time,
            self.message_end_time,
        )

    def reset(self, mark: SinkMark) -> None:
        """Forget everything written after ``mark`` and cut the file back to it."""
        committed, chunks, attachments, metadata, counts, start, end = mark
        del self.chunk_indexes[chunks:]
        del self.attachment_indexes[attachments:]
        del self.metadata_indexes[metadata:]
        self.message_counts = defaultdict(int, counts)
        self.message_start_time, self.message_end_time = start, end
        self.committed = committed
        self.rollback()

    def rollback(self) -> None:
        """Cut the file back to the end of the last complete record group, so that a write
        that failed half-way (disk full) leaves no partial record; ``OSError`` if even that
        is impossible."""
        self._stream.truncate(self.committed)
        self._stream.seek(self.committed)
        self._pos = self.committed

    def start(self, profile: str, library: str) -> None:
        self._write(MAGIC)
        self._write(encode_record(Header(profile=profile, library=library)))
        self.flush()

    def add_schema(
        self, name: str, encoding: str, data: bytes, schema_id: int | None = None
    ) -> int:
        """Write a schema; ids are assigned 1, 2, ... unless given (recovery keeps them)."""
        schema_id = len(self.schemas) + 1 if schema_id is None else schema_id
        schema = Schema(id=schema_id, name=name, encoding=encoding, data=data)
        self._write(encode_record(schema))
        self.schemas[schema.id] = schema
        return schema.id

    def add_channel(
        self,
        topic: str,
        message_encoding: str,
        schema_id: int,
        metadata: dict[str, str],
        channel_id: int | None = None,
    ) -> int:
        """Write a channel; ids are assigned 1, 2, ... unless given (recovery keeps them)."""
        channel = Channel(
            id=len(self.channels) + 1 if channel_id is None else channel_id,
            topic=topic,
            message_encoding=message_encoding,
            schema_id=schema_id,
            metadata=dict(metadata),
        )
        self._write(encode_record(channel))
        self.channels[channel.id] = channel
        return channel.id

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        record = encode_record(Metadata(name=name, metadata=dict(data)))
        offset = self._write(record)
        self.metadata_indexes.append(MetadataIndex(offset=offset, length=len(record), name=name))
        self.flush()

    def add_attachment(
        self, name: str, media_type: str, data: bytes, log_time: int, create_time: int
    ) -> None:
        attachment = Attachment(
            create_time=create_time,
            log_time=log_time,
            name=name,
            media_type=media_type,
            data=bytes(data),
        )
        record = encode_record(attachment)
        offset = self._write(record)
        self.attachment_indexes.append(
            AttachmentIndex(
                offset=offset,
                length=len(record),
                log_time=log_time,
                create_time=create_time,
                data_size=len(attachment.data),
                name=name,
                media_type=media_type,
            )
        )
        self.flush()

    def write_chunk(
        self,
        records: bytes,
        *,
        start_time: int,
        end_time: int,
        indexes: dict[int, tuple[np.ndarray, np.ndarray]],
        compressed: bytes | None = None,
    ) -> None:
        """Write one chunk (``records``: the uncompressed chunk content), its message indexes
        (channel id -> (log times, offsets into ``records``)), and flush.

        ``compressed`` may carry an already zstd-compressed copy of ``records`` (recovery)."""
        data = self._compressor.compress(records) if compressed is None else compressed
        compression = b"zstd"
        content_length = CHUNK_FIXED.size + 4 + len(compression) + 8 + len(data)
        chunk_start = self._write(
            RECORD_PREFIX.pack(Opcode.CHUNK, content_length)
            + CHUNK_FIXED.pack(start_time, end_time, len(records), zlib.crc32(records))
            + struct.pack("<I", len(compression))
            + compression
            + struct.pack("<Q", len(data))
        )
        self._write(data)
        index_start = self._pos
        offsets: dict[int, int] = {}
        for channel_id in sorted(indexes):
            times, positions = indexes[channel_id]
            order = np.argsort(times, kind="stable")
            offsets[channel_id] = self._write(
                encode_message_index(channel_id, times[order], positions[order])
            )
        self.flush()
        # the chunk is on its way to the disk: only now does the summary count it
        for channel_id in indexes:
            self.message_counts[channel_id] += len(indexes[channel_id][0])
        self.chunk_indexes.append(
            ChunkIndex(
                message_start_time=start_time,
                message_end_time=end_time,
                chunk_start_offset=chunk_start,
                chunk_length=index_start - chunk_start,
                message_index_offsets=offsets,
                message_index_length=self._pos - index_start,
                compression=compression.decode(),
                compressed_size=len(data),
                uncompressed_size=len(records),
            )
        )
        if self.message_start_time is None or start_time < self.message_start_time:
            self.message_start_time = start_time
        if self.message_end_time is None or end_time > self.message_end_time:
            self.message_end_time = end_time

    def finish(self) -> None:
        """Data end, the summary section (schemas, channels, statistics, indexes, offsets), the
        footer and the closing magic."""
        self._write(encode_record(DataEnd(data_section_crc=0)))
        summary_start = self._pos
        builder = RecordBuilder()
        groups: list[SummaryOffset] = []

        def group(opcode: Opcode, records: list[McapRecord]) -> None:
            if not records:
                return
            start = builder.count
            for record in records:
                record.write(builder)
            groups.append(
                SummaryOffset(
                    group_opcode=opcode,
                    group_start=summary_start + start,
                    group_length=builder.count - start,
                )
            )

        statistics = Statistics(
            message_count=sum(self.message_counts.values()),
            schema_count=len(self.schemas),
            channel_count=len(self.channels),
            attachment_count=len(self.attachment_indexes),
            metadata_count=len(self.metadata_indexes),
            chunk_count=len(self.chunk_indexes),
            message_start_time=self.message_start_time or 0,
            message_end_time=self.message_end_time or 0,
            channel_message_counts={cid: self.message_counts.get(cid, 0) for cid in self.channels},
        )
        group(Opcode.SCHEMA, list(self.schemas.values()))
        group(Opcode.CHANNEL, list(self.channels.values()))
        group(Opcode.STATISTICS, [statistics])
        group(Opcode.CHUNK_INDEX, list(self.chunk_indexes))
        group(Opcode.ATTACHMENT_INDEX, list(self.attachment_indexes))
        group(Opcode.METADATA_INDEX, list(self.metadata_indexes))
        summary_offset_start = summary_start + builder.count
        for offset in groups:
            offset.write(builder)
        summary = bytes(builder.end())
        self._write(summary)
        crc = zlib.crc32(
            struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4, summary_start, summary_offset_start),
            zlib.crc32(summary),
        )
        self._write(
            encode_record(
                Footer(
                    summary_start=summary_start,
                    summary_offset_start=summary_offset_start,
                    summary_crc=crc,
                )
            )
        )
        self._write(MAGIC)
        self.flush()


# --- reading ------------------------------------------------------------------------------------


class ScanError(Exception):
    """A record that cannot be read; ``offset`` is where it starts, ``complete`` is False when
    the data simply ends there (a truncated file) rather than being wrong."""

    def __init__(self, message: str, offset: int, *, complete: bool) -> None:
        super().__init__(message)
        self.offset = offset
        self.complete = complete


@dataclass(frozen=True)
class RawRecord:
    opcode: int
    offset: int  # of the opcode byte
    length: int  # of the content
    content: memoryview


def iter_records(buf: memoryview, start: int, end: int) -> Iterator[RawRecord]:
    """The records of ``buf[start:end]`` in order; ``ScanError`` at one that runs past ``end``."""
    pos = start
    prefix = RECORD_PREFIX.size
    while pos < end:
        if end - pos < prefix:
            raise ScanError(f"{end - pos} stray bytes at the end", pos, complete=False)
        opcode, length = RECORD_PREFIX.unpack_from(buf, pos)
        if length > end - pos - prefix:
            raise ScanError(
                f"record (opcode 0x{opcode:02x}) of {length} bytes runs past the end",
                pos,
                complete=False,
            )
        yield RawRecord(opcode, pos, length, buf[pos + prefix : pos + prefix + length])
        pos += prefix + length


@dataclass(frozen=True)
class ChunkRecord:
    message_start_time: int
    message_end_time: int
    uncompressed_size: int
    uncompressed_crc: int
    compression: str
    data: memoryview


def parse_chunk(content: memoryview) -> ChunkRecord:
    """The fields of a Chunk record's content (the compressed data is not copied)."""
    try:
        start, end, size, crc = CHUNK_FIXED.unpack_from(content, 0)
        pos = CHUNK_FIXED.size
        (name_length,) = struct.unpack_from("<I", content, pos)
        pos += 4
        compression = bytes(content[pos : pos + name_length]).decode()
        pos += name_length
        (data_length,) = struct.unpack_from("<Q", content, pos)
        pos += 8
    except (struct.error, UnicodeDecodeError) as exc:
        raise ValueError(f"malformed chunk header ({exc})") from None
    if pos + data_length > len(content):
        raise ValueError("chunk data runs past the chunk record")
    return ChunkRecord(start, end, size, crc, compression, content[pos : pos + data_length])


_local = threading.local()


def _zstd_decompressor() -> zstandard.ZstdDecompressor:
    """This thread's decompressor: making one allocates zstd's context and window buffers,
    which cost about a tenth of decompressing a 1 s chunk; one is not safe to share between
    threads."""
    decompressor: zstandard.ZstdDecompressor | None = getattr(_local, "zstd", None)
    if decompressor is None:
        decompressor = _local.zstd = zstandard.ZstdDecompressor()
    return decompressor


def decompress_chunk(chunk: ChunkRecord, *, validate_crc: bool) -> bytes:
    """The uncompressed records of a chunk; ``ValueError`` says what is wrong."""
    if chunk.compression == "zstd":
        try:
            data = _zstd_decompressor().decompress(
                chunk.data, max_output_size=chunk.uncompressed_size
            )
        except zstandard.ZstdError as exc:
            raise ValueError(f"zstd data is corrupt ({exc})") from None
    elif chunk.compression == "lz4":
        try:
            import lz4.frame
        except ImportError:
            raise ValueError("chunk is lz4-compressed and the lz4 package is missing") from None
        try:
            data = lz4.frame.decompress(bytes(chunk.data))
        except RuntimeError as exc:
            raise ValueError(f"lz4 data is corrupt ({exc})") from None
    elif chunk.compression == "":
        data = bytes(chunk.data)
    else:
        raise ValueError(f"unknown chunk compression {chunk.compression!r}")
    if len(data) != chunk.uncompressed_size:
        raise ValueError(
            f"chunk decompresses to {len(data)} bytes, its header says {chunk.uncompressed_size}"
        )
    if validate_crc and chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
        raise ValueError("chunk CRC mismatch")
    return data


#: threads that decompress chunks ahead of the parser
_DECOMPRESS_THREADS = 2
#: chunks decompressed ahead of the one being parsed (bounds memory: about 250 kB each at 2 kHz)
_DECOMPRESS_AHEAD = 8


_T = TypeVar("_T")
_R = TypeVar("_R")


def pipelined(items: list[tuple[int, _T]], work: Callable[[_T], _R]) -> Iterator[tuple[int, _R]]:
    """(offset, ``work(item)``) for each (offset, item), in order, computed a few items ahead
    in worker threads: zstd and numpy release the GIL, so chunks are decompressed and copied
    on both cores while the caller takes the previous one. A ``ValueError`` from ``work`` comes
    out as a ``ScanError`` at that item's offset."""
    from concurrent.futures import Future, ThreadPoolExecutor

    def located(offset: int, error: ValueError) -> ScanError:
        return ScanError(f"chunk: {error}", offset, complete=True)

    if len(items) < 2:
        for offset, item in items:
            try:
                result = work(item)
            except ValueError as exc:
                raise located(offset, exc) from None
            yield offset, result
        return
    with ThreadPoolExecutor(max_workers=_DECOMPRESS_THREADS) as pool:
        pending: list[tuple[int, Future[_R]]] = []
        ahead = iter(items)

        def submit() -> None:
            for offset, item in ahead:
                pending.append((offset, pool.submit(work, item)))
                return

        for _ in range(_DECOMPRESS_AHEAD):
            submit()
        try:
            while pending:
                offset, future = pending.pop(0)
                submit()
                try:
                    result = future.result()
                except ValueError as exc:
                    raise located(offset, exc) from None
                yield offset, result
        finally:
            for _, future in pending:
                future.cancel()


def decompress_chunks(
    chunks: list[tuple[int, ChunkRecord]], *, validate_crc: bool, sample_channel_id: int | None
) -> Iterator[tuple[int, tuple[bytes, list[tuple[int, np.ndarray]], list[RawRecord]]]]:
    """(offset, (uncompressed records, sample runs, other records)) of each chunk, in order
    (``decompress_chunk`` then ``split_chunk``, ``pipelined``)."""

    def work(chunk: ChunkRecord) -> tuple[bytes, list[tuple[int, np.ndarray]], list[RawRecord]]:
        data = decompress_chunk(chunk, validate_crc=validate_crc)
        return (data, *split_chunk(data, sample_channel_id))

    return pipelined(chunks, work)


#: how many sample records are checked at once when walking a chunk (a few hundred kB)
_RUN_WINDOW = 4096


def split_chunk(
    data: bytes | memoryview, sample_channel_id: int | None
) -> tuple[list[tuple[int, np.ndarray]], list[RawRecord]]:
    """Split a chunk's records into runs of sample records ((offset, numpy view of
    ``SAMPLE_RECORD_DTYPE`` over ``data``) pairs) and the other records, in file order.

    From a record boundary, the following records are viewed as sample records in one go and
    checked vectorially (opcode, length, channel, CDR header); the valid prefix is one run, and
    the first record that fails is handled on its own. ``ValueError`` on a broken record.
    """
    runs: list[tuple[int, np.ndarray]] = []
    others: list[RawRecord] = []
    view = memoryview(data)
    end = len(data)
    pos = 0
    item = SAMPLE_RECORD_DTYPE.itemsize
    prefix = RECORD_PREFIX.size
    while pos < end:
        if sample_channel_id is not None and end - pos >= item:
            count = min((end - pos) // item, _RUN_WINDOW)
            keys = np.frombuffer(data, dtype=_SAMPLE_KEY_DTYPE, count=count, offset=pos)
            ok = keys["head"] == _SAMPLE_HEAD
            ok &= keys["channel"] == sample_channel_id << 16
            ok &= keys["cdr_header"] == CDR_HEADER_U32
            good = count if ok.all() else int(np.argmin(ok))
            if good:
                recs = np.frombuffer(data, dtype=SAMPLE_RECORD_DTYPE, count=good, offset=pos)
                runs.append((pos, recs))
                pos += good * item
                continue
        if end - pos < prefix:
            raise ValueError(f"{end - pos} stray bytes at the end of a chunk")
        opcode, length = RECORD_PREFIX.unpack_from(view, pos)
        if length > end - pos - prefix:
            raise ValueError(f"record (opcode 0x{opcode:02x}) runs past the end of its chunk")
        record = RawRecord(opcode, pos, length, view[pos + prefix : pos + prefix + length])
        others.append(record)
        pos += prefix + length
    return runs, others


def parse_message(content: memoryview) -> tuple[int, int, int, int, bytes]:
    """(channel_id, sequence, log_time, publish_time, data) of a Message record's content."""
    if len(content) < MESSAGE_HEADER.size:
        raise ValueError("message record too short")
    channel_id, sequence, log_time, publish_time = MESSAGE_HEADER.unpack_from(content, 0)
    return channel_id, sequence, log_time, publish_time, bytes(content[MESSAGE_HEADER.size :])


def read_record(cls: type[McapRecord], content: memoryview) -> McapRecord:
    """Decode one record's content with its ``mcap`` dataclass; ``ValueError`` if malformed."""
    import io

    from mcap.data_stream import ReadDataStream
    from mcap.exceptions import EndOfFile

    try:
        record: McapRecord = cls.read(ReadDataStream(io.BytesIO(bytes(content))))  # type: ignore[attr-defined]
    except (EndOfFile, struct.error, UnicodeDecodeError) as exc:
        raise ValueError(f"malformed {cls.__name__} record ({exc or 'too short'})") from None
    return record

"""``recover``: rebuild a run file whose writer was killed.

A killed writer leaves the magic, the header, the schemas and channels, the metadata and
attachments written so far, every chunk it completed (each with its message indexes), and perhaps
the first part of one more record; no summary, no footer. Recovery walks the source from the
start, keeps every complete record, checks every chunk (it must decompress to its stated size and
match its CRC-32), and writes a new, complete file: the kept records in their order, fresh
message indexes, the summary and the footer, plus a ``recovery`` metadata record saying what was
done.

Damage in the middle (garbage, a zeroed range from a power cut or a bad block) does not end the
walk: from the first byte where no record can start, recovery looks for the next offset where a
chunk that decompresses and matches its CRC starts (found by its compression name at its fixed
place in the chunk header), or the writer's closing ``recording`` metadata, or data end, and
goes on from there; the bytes between are reported as a damaged range. Whether the source was
finished is read from its end (footer and closing magic), not from how far the walk got, so a
damaged middle is never reported as a missing footer. Samples that repeat an earlier one (same
``seq`` and DAQ time: a chunk written twice, a copied range) are dropped, the first kept; a
chunk that holds nothing but repeats is dropped whole; both are counted.

A recovery that keeps no sample (the writer was killed before it completed its first chunk) is
refused and writes nothing: a file of metadata alone is no run (analysis refuses it, the run
listings would show it), and the source still holds what there was.

The source is only read, never modified; the new file is written beside it under a temporary
name and renamed when complete.
"""

from __future__ import annotations

import datetime as _dt
import os
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from rigctl import __version__
from rigctl.errors import RecordingError
from rigctl.recording import _mcapio
from rigctl.recording._mcapio import Opcode
from rigctl.recording._reader import (
    Scanner,
    check_magic,
    close_mapped,
    gaps_table,
    open_mapped,
)
from rigctl.recording.schema import CDR_HEADER

if TYPE_CHECKING:
    import pandas as pd


@dataclass
class RecoveryReport:
    """What ``recover`` kept and lost. Times in seconds from the first kept sample."""

    source: Path
    destination: Path
    source_bytes: int
    destination_bytes: int
    #: the source already had its footer (it was finished properly)
    source_complete: bool
    samples_kept: int
    #: DAQ time of the first and last kept sample [ns] (None without samples)
    first_sample_ns: int | None
    last_sample_ns: int | None
    chunks_kept: int
    #: chunks that were complete but damaged (did not decompress or failed their CRC)
    chunks_damaged: int
    #: a last record (normally the chunk being written) cut off by the kill
    partial_record: bool
    #: bytes of the source not carried over (partial last record, damaged chunks)
    bytes_lost: int
    #: (start, end) log time of the partial chunk, when its header survived [ns]: its span
    #: is the DAQ time it covered
    partial_chunk_span_ns: tuple[int, int] | None
    messages_kept: dict[str, int]
    metadata_kept: list[str]
    attachments_kept: list[str]
    #: jumps of the sample counter in what was kept (``load_run``'s ``gaps`` columns)
    gaps: pd.DataFrame
    #: byte ranges in the middle of the source skipped to reach the next valid record
    #: (garbage, zeroed space): (start, end)
    damaged_ranges: list[tuple[int, int]] = field(default_factory=list)
    #: chunks dropped because every sample in them repeats an earlier one
    duplicate_chunks: int = 0
    #: samples dropped as repeats (same ``seq`` and DAQ time as an earlier one), in all
    duplicate_samples: int = 0
    problems: list[str] = field(default_factory=list)

    @property
    def span_s(self) -> float:
        """DAQ time from the first to the last kept sample [s]."""
        if self.first_sample_ns is None or self.last_sample_ns is None:
            return 0.0
        return (self.last_sample_ns - self.first_sample_ns) * 1e-9

    @property
    def partial_chunk_s(self) -> float | None:
        """DAQ time the lost partial chunk covered [s], when known."""
        if self.partial_chunk_span_ns is None:
            return None
        start, end = self.partial_chunk_span_ns
        return (end - start) * 1e-9

    def as_dict(self) -> dict[str, Any]:
        """Plain values for JSON output."""
        return {
            "source": str(self.source),
            "destination": str(self.destination),
            "source_bytes": self.source_bytes,
            "destination_bytes": self.destination_bytes,
            "source_complete": self.source_complete,
            "samples_kept": self.samples_kept,
            "span_s": self.span_s,
            "first_sample_ns": self.first_sample_ns,
            "last_sample_ns": self.last_sample_ns,
            "chunks_kept": self.chunks_kept,
            "chunks_damaged": self.chunks_damaged,
            "partial_record": self.partial_record,
            "bytes_lost": self.bytes_lost,
            "partial_chunk_s": self.partial_chunk_s,
            "messages_kept": dict(self.messages_kept),
            "metadata_kept": list(self.metadata_kept),
            "attachments_kept": list(self.attachments_kept),
            "gaps": self.gaps.to_dict(orient="records"),
            "damaged_ranges": [list(r) for r in self.damaged_ranges],
            "duplicate_chunks": self.duplicate_chunks,
            "duplicate_samples": self.duplicate_samples,
            "problems": list(self.problems),
        }


def default_destination(src: Path) -> Path:
    """``<name>.recovered.mcap`` beside the source."""
    name = src.name[: -len(".mcap")] if src.name.endswith(".mcap") else src.name
    return src.with_name(f"{name}.recovered.mcap")


def recover(
    src: str | Path, dst: str | Path | None = None, *, overwrite: bool = False
) -> RecoveryReport:
    """Rebuild ``src`` into ``dst`` (default ``<name>.recovered.mcap``), keeping every complete
    chunk and every complete record outside chunks. ``RecordingError`` if the source is not an
    MCAP file, or the destination exists (unless ``overwrite``) or is the source."""
    src = Path(src)
    dst = default_destination(src) if dst is None else Path(dst)
    if dst.exists() and dst.resolve() == src.resolve():
        raise RecordingError("recovery never writes over its source", file=dst)
    if dst.exists() and not overwrite:
        raise RecordingError(
            "destination exists; refusing to overwrite it", file=dst, hint="choose --out PATH"
        )
    mapped, buf = open_mapped(src)
    tmp = dst.with_name(dst.name + ".partial")
    try:
        check_magic(src, buf)
        try:
            stream = open(tmp, "wb")  # noqa: SIM115 - closed below
        except OSError as exc:
            raise RecordingError(f"cannot create: {exc.strerror}", file=tmp) from None
        try:
            report = _rebuild(src, dst, buf, stream)
        finally:
            stream.close()
        if report.samples_kept == 0:
            raise _nothing_recovered(report)
        os.replace(tmp, dst)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    finally:
        del buf
        close_mapped(mapped)
    report.destination_bytes = dst.stat().st_size
    return report


def _nothing_recovered(report: RecoveryReport) -> RecordingError:
    """The refusal of a recovery that kept no sample: such a file is no run (``analyze``
    refuses it, ``runs`` would list it), and the source, never modified, still holds what
    little there was."""
    kept = ", ".join(report.metadata_kept) or "none"
    tail = "".join(f"; {p}" for p in report.problems)
    return RecordingError(
        f"nothing to recover: no complete chunk of samples in the file (metadata records: "
        f"{kept}; {report.bytes_lost} of {report.source_bytes} bytes lost{tail}); no file "
        "written, the source is unchanged",
        file=report.source,
        hint="a writer killed before it completed its first chunk of samples (about 1 s) "
        "leaves none; the run must be recorded again",
    )


#: opcodes a data section holds (the summary's records come after data end)
_DATA_OPCODES = frozenset(
    {
        Opcode.HEADER,
        Opcode.SCHEMA,
        Opcode.CHANNEL,
        Opcode.MESSAGE,
        Opcode.CHUNK,
        Opcode.MESSAGE_INDEX,
        Opcode.ATTACHMENT,
        Opcode.METADATA,
        Opcode.DATA_END,
    }
)
#: where a chunk's compression name sits from the start of its record: prefix 9, times 16,
#: size 8, CRC 4, then the name's length (u32) and the name
_CHUNK_NAME_AT = _mcapio.RECORD_PREFIX.size + _mcapio.CHUNK_FIXED.size
#: byte patterns a walk can find its way back by after damage, and where each pattern sits in
#: its record: a chunk by its compression name, the writer's closing ``recording`` metadata,
#: the data-end record
_RESYNC_PATTERNS: tuple[tuple[bytes, int, int], ...] = (
    (b"\x04\x00\x00\x00zstd", _CHUNK_NAME_AT, Opcode.CHUNK),
    (b"\x03\x00\x00\x00lz4", _CHUNK_NAME_AT, Opcode.CHUNK),
    (b"\x09\x00\x00\x00recording", _mcapio.RECORD_PREFIX.size, Opcode.METADATA),
    (b"\x0f\x04\x00\x00\x00\x00\x00\x00\x00", 0, Opcode.DATA_END),
)


@dataclass
class _Walk:
    """What walking the source found besides its records."""

    #: byte ranges skipped to find the next valid record: (start, end)
    damaged: list[tuple[int, int]] = field(default_factory=list)
    #: the source ends in an incomplete or unreadable record at this offset (None: it does not)
    tail_at: int | None = None
    tail_problem: str = ""
    reached_data_end: bool = False


def _plausible_chunk(buf: memoryview, at: int) -> bool:
    """A complete chunk record starts at ``at`` and decompresses to its stated size and CRC."""
    try:
        opcode, length = _mcapio.RECORD_PREFIX.unpack_from(buf, at)
        if opcode != Opcode.CHUNK or length > len(buf) - at - _mcapio.RECORD_PREFIX.size:
            return False
        content = buf[at + _mcapio.RECORD_PREFIX.size : at + _mcapio.RECORD_PREFIX.size + length]
        _mcapio.decompress_chunk(_mcapio.parse_chunk(content), validate_crc=True)
    except ValueError:
        return False
    return True


def _plausible(buf: memoryview, at: int, opcode: int) -> bool:
    size = len(buf)
    if at < len(_mcapio.MAGIC) or size - at < _mcapio.RECORD_PREFIX.size:
        return False
    if opcode == Opcode.CHUNK:
        return _plausible_chunk(buf, at)
    op, length = _mcapio.RECORD_PREFIX.unpack_from(buf, at)
    if op != opcode or length > size - at - _mcapio.RECORD_PREFIX.size:
        return False
    if opcode == Opcode.METADATA:
        from mcap.records import Metadata

        content = buf[at + _mcapio.RECORD_PREFIX.size : at + _mcapio.RECORD_PREFIX.size + length]
        try:
            _mcapio.read_record(Metadata, content)
        except ValueError:
            return False
    return True


def _resync(buf: memoryview, start: int) -> int | None:
    """The offset of the next valid record at or after ``start`` (None: there is none)."""
    data: Any = buf.obj  # the mmap (or bytes) behind the view: both have a fast find
    best: int | None = None
    for pattern, at, opcode in _RESYNC_PATTERNS:
        find_from = start + at
        while True:
            hit = data.find(pattern, find_from)
            if hit < 0 or (best is not None and hit - at >= best):
                break
            if _plausible(buf, hit - at, opcode):
                best = hit - at
                break
            find_from = hit + 1
    return best


def _walk(buf: memoryview, walk: _Walk) -> Iterator[_mcapio.RawRecord]:
    """The records of the data section, in order, past any damage: where a record cannot be
    what it says (an opcode 0x00 of zeroed or never-written space, an unknown opcode, a record
    running past the end), the walk moves on to the next offset at which a valid chunk (or
    the closing metadata, or data end) starts, and records the bytes between as damaged. With
    nothing valid after it, the bad record is the tail. A chunk whose framing is sound but
    whose content is damaged is yielded (the caller drops it); the walk goes on after it."""
    size = len(buf)
    pos = len(_mcapio.MAGIC)
    prefix = _mcapio.RECORD_PREFIX.size
    while pos < size:
        problem = ""
        opcode = length = 0
        if size - pos < prefix:
            problem = f"{size - pos} stray bytes at the end"
        else:
            opcode, length = _mcapio.RECORD_PREFIX.unpack_from(buf, pos)
            if opcode == _mcapio.INVALID_OPCODE:
                problem = "zero bytes where a record should start"
            elif opcode not in _DATA_OPCODES:
                problem = f"no record starts here (opcode 0x{opcode:02x})"
            elif length > size - pos - prefix:
                problem = f"record (opcode 0x{opcode:02x}) of {length} bytes runs past the end"
        if not problem:
            yield _mcapio.RawRecord(opcode, pos, length, buf[pos + prefix : pos + prefix + length])
            pos += prefix + length
            if opcode == Opcode.DATA_END:
                walk.reached_data_end = True
                return
            continue
        nxt = _resync(buf, pos + 1)
        if nxt is None:
            walk.tail_at = pos
            walk.tail_problem = problem
            return
        walk.damaged.append((pos, nxt))
        pos = nxt


def _footer_intact(buf: memoryview) -> bool:
    """The file ends in a footer record and the closing magic (the writer finished it)."""
    size = len(buf)
    if size < len(_mcapio.MAGIC) + _mcapio.TRAILER_SIZE:
        return False
    if bytes(buf[size - len(_mcapio.MAGIC) :]) != _mcapio.MAGIC:
        return False
    opcode, length = _mcapio.RECORD_PREFIX.unpack_from(buf, size - _mcapio.TRAILER_SIZE)
    return opcode == Opcode.FOOTER and length == _mcapio.FOOTER_CONTENT_SIZE


def _duplicates(keys: list[np.ndarray]) -> list[np.ndarray]:
    """Per chunk, a mask of its samples that repeat an earlier one (same ``seq`` and DAQ
    time, the first in file order is kept). ``keys``: per chunk an (n, 2) int64 array."""
    if not keys:
        return []
    sizes = [len(k) for k in keys]
    allk = np.concatenate(keys) if sum(sizes) else np.zeros((0, 2), np.int64)
    dup = np.zeros(len(allk), bool)
    if len(allk) > 1:
        order = np.lexsort((np.arange(len(allk)), allk[:, 1], allk[:, 0]))
        sorted_keys = allk[order]
        same = np.all(sorted_keys[1:] == sorted_keys[:-1], axis=1)
        dup[order[1:][same]] = True
    return np.split(dup, np.cumsum(sizes)[:-1])


def _rebuild(src: Path, dst: Path, buf: memoryview, stream: Any) -> RecoveryReport:
    from mcap.records import Attachment, Channel, Header, Metadata, Schema

    size = len(buf)
    sink = _mcapio.McapSink(stream)
    problems: list[str] = []

    # pass 1: which samples of which chunk repeat earlier ones (a chunk written twice, a
    # copied range): the sample channel comes from the channel records met on the way
    probe = Scanner(src, None, validate_crc=True, keep_samples=False)
    keys: list[np.ndarray] = []
    for record in _walk(buf, _Walk()):
        try:
            if record.opcode == Opcode.SCHEMA:
                schema: Any = _mcapio.read_record(Schema, record.content)
                probe.contents.schemas[schema.id] = schema
            elif record.opcode == Opcode.CHANNEL:
                probe.channel(_mcapio.read_record(Channel, record.content))
        except ValueError:
            pass  # pass 2 reports it
        if record.opcode == Opcode.CHUNK:
            try:
                keys.append(_chunk_sample_keys(record, probe.contents.sample_channel_id))
            except ValueError:
                keys.append(np.zeros((0, 2), np.int64))
    dup_masks = iter(_duplicates(keys))

    scanner = Scanner(src, None, validate_crc=True, keep_samples=False)
    walk = _Walk()
    chunks_kept = chunks_damaged = duplicate_chunks = duplicate_samples = 0
    bytes_lost = 0
    header_written = False
    seqs: list[np.ndarray] = []
    times: list[np.ndarray] = []
    loose: list[tuple[int, bytes]] = []  # messages outside chunks: (log time, record bytes)
    metadata_kept: list[str] = []
    attachments_kept: list[str] = []
    seen_records: set[bytes] = set()  # metadata and attachments already kept (a copied range)

    def ensure_header(profile: str = "", library: str = "") -> None:
        nonlocal header_written
        if not header_written:
            sink.start(profile=profile, library=library or f"rigctl {__version__} (recovered)")
            header_written = True

    def flush_loose() -> None:
        """Messages found outside chunks go into one chunk of their own."""
        if not loose:
            return
        data = b"".join(record for _, record in loose)
        indexes: dict[int, tuple[list[int], list[int]]] = {}
        offset = 0
        for log_time, record in loose:
            channel_id, _, _, _ = _mcapio.MESSAGE_HEADER.unpack_from(
                record, _mcapio.RECORD_PREFIX.size
            )
            entry = indexes.setdefault(channel_id, ([], []))
            entry[0].append(log_time)
            entry[1].append(offset)
            offset += len(record)
        sink.write_chunk(
            data,
            start_time=min(t for t, _ in loose),
            end_time=max(t for t, _ in loose),
            indexes={
                cid: (np.asarray(t, np.int64), np.asarray(o, np.int64))
                for cid, (t, o) in indexes.items()
            },
        )
        loose.clear()

    for record in _walk(buf, walk):
        op = record.opcode
        if op != Opcode.MESSAGE:
            flush_loose()
        try:
            if op == Opcode.HEADER:
                header = _mcapio.read_record(Header, record.content)
                ensure_header(header.profile, header.library)  # type: ignore[attr-defined]
            elif op == Opcode.DATA_END:
                pass
            else:
                ensure_header()
            if op == Opcode.SCHEMA:
                schema = _mcapio.read_record(Schema, record.content)
                if schema.id not in sink.schemas:
                    scanner.contents.schemas[schema.id] = schema
                    sink.add_schema(schema.name, schema.encoding, schema.data, schema.id)
            elif op == Opcode.CHANNEL:
                channel: Any = _mcapio.read_record(Channel, record.content)
                if channel.id not in sink.channels:
                    scanner.channel(channel)
                    sink.add_channel(
                        channel.topic,
                        channel.message_encoding,
                        channel.schema_id,
                        channel.metadata,
                        channel.id,
                    )
            elif op in (Opcode.METADATA, Opcode.ATTACHMENT):
                raw = bytes(record.content)
                if raw in seen_records:
                    what = "metadata" if op == Opcode.METADATA else "attachment"
                    problems.append(f"repeated {what} at byte {record.offset} dropped")
                elif op == Opcode.METADATA:
                    meta: Any = _mcapio.read_record(Metadata, record.content)
                    sink.add_metadata(meta.name, meta.metadata)
                    metadata_kept.append(meta.name)
                else:
                    att: Any = _mcapio.read_record(Attachment, record.content)
                    sink.add_attachment(
                        att.name, att.media_type, att.data, att.log_time, att.create_time
                    )
                    attachments_kept.append(att.name)
                seen_records.add(raw)
            elif op == Opcode.MESSAGE:
                channel_id, _, log_time, _, _ = _mcapio.parse_message(record.content)
                raw = bytes(buf[record.offset : record.offset + 9 + record.length])
                scanner.message(record, buf)
                if channel_id == scanner.contents.sample_channel_id:
                    one = np.frombuffer(raw, _mcapio.SAMPLE_RECORD_DTYPE, count=1)
                    seqs.append(one["sequence"].copy())
                    times.append(one["sample"]["daq_time_ns"].copy())
                loose.append((log_time, raw))
            elif op == Opcode.CHUNK:
                dup = next(dup_masks, None)
                outcome = _keep_chunk(record, scanner, sink, seqs, times, problems, dup)
                if outcome == "kept":
                    chunks_kept += 1
                    duplicate_samples += int(dup.sum()) if dup is not None else 0
                elif outcome == "duplicate":
                    duplicate_chunks += 1
                    duplicate_samples += int(dup.sum()) if dup is not None else 0
                else:
                    chunks_damaged += 1
                    bytes_lost += 9 + record.length
            # message indexes are rebuilt; summary records (after data end) are not read
        except ValueError as exc:
            problems.append(f"record at byte {record.offset} skipped: {exc}")
            bytes_lost += 9 + record.length
    flush_loose()
    ensure_header()
    complete = _footer_intact(buf)
    partial = False
    partial_span: tuple[int, int] | None = None
    for start, end in walk.damaged:
        bytes_lost += end - start
        problems.append(
            f"damaged bytes {start}-{end} ({end - start} bytes) skipped; the records after "
            "them were kept"
        )
    if walk.tail_at is not None:
        bytes_lost += size - walk.tail_at
        if walk.tail_problem.startswith("zero bytes"):
            problems.append(f"no records from byte {walk.tail_at} on (zero bytes)")
        elif complete:
            problems.append(
                f"damaged from byte {walk.tail_at} to the summary ({walk.tail_problem}); "
                "the footer is intact"
            )
        else:
            partial = True
            partial_span = _partial_chunk_span(buf, walk.tail_at)
            problems.append(f"incomplete last record at byte {walk.tail_at}: {walk.tail_problem}")
    elif not walk.reached_data_end:
        problems.append("no data-end record: the writer stopped between records")
    if duplicate_chunks or duplicate_samples:
        problems.append(
            f"{duplicate_chunks} repeated chunk(s) and {duplicate_samples} repeated samples "
            "(same seq and DAQ time as an earlier one) dropped"
        )
    seq = np.concatenate(seqs) if seqs else np.zeros(0, np.uint32)
    daq = np.concatenate(times) if times else np.zeros(0, np.int64)
    if len(daq) > 1 and not bool(np.all(daq[1:] >= daq[:-1])):
        order = np.argsort(daq, kind="stable")
        seq, daq = seq[order], daq[order]
    first = int(daq[0]) if len(daq) else None
    last = int(daq[-1]) if len(daq) else None
    span = "" if first is None or last is None else f"{(last - first) * 1e-9:.3f}"
    sink.add_metadata(
        "recovery",
        {
            "source": src.name,
            "recovered_at": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
            "recovered_by": f"rigctl {__version__}",
            "source_complete": str(complete),
            "samples_kept": str(len(seq)),
            "span_s": span,
            "chunks_kept": str(chunks_kept),
            "chunks_damaged": str(chunks_damaged),
            "damaged_ranges": " ".join(f"{a}-{b}" for a, b in walk.damaged),
            "duplicate_chunks": str(duplicate_chunks),
            "duplicate_samples": str(duplicate_samples),
            "bytes_lost": str(bytes_lost),
        },
    )
    sink.finish()
    counts = {
        ch.topic: sink.message_counts.get(ch.id, 0) for ch in scanner.contents.channels.values()
    }
    return RecoveryReport(
        source=src,
        destination=dst,
        source_bytes=size,
        destination_bytes=0,
        source_complete=complete,
        samples_kept=len(seq),
        first_sample_ns=first,
        last_sample_ns=last,
        chunks_kept=chunks_kept,
        chunks_damaged=chunks_damaged,
        partial_record=partial,
        bytes_lost=bytes_lost,
        partial_chunk_span_ns=partial_span,
        messages_kept=counts,
        metadata_kept=metadata_kept,
        attachments_kept=attachments_kept,
        gaps=gaps_table(
            seq.astype(np.uint32), (daq - (first or 0)) * 1e-9 if len(daq) else np.zeros(0)
        ),
        damaged_ranges=list(walk.damaged),
        duplicate_chunks=duplicate_chunks,
        duplicate_samples=duplicate_samples,
        problems=problems,
    )


def _chunk_sample_keys(record: _mcapio.RawRecord, sample_id: int | None) -> np.ndarray:
    """(seq, DAQ time) of each sample of a chunk, in record order, as an (n, 2) int64 array."""
    chunk = _mcapio.parse_chunk(record.content)
    data = _mcapio.decompress_chunk(chunk, validate_crc=True)
    runs, others = _mcapio.split_chunk(data, sample_id)
    parts = [
        np.stack([r["sequence"].astype(np.int64), r["sample"]["daq_time_ns"]], axis=1)
        for _, r in runs
    ]
    for other in others:
        if other.opcode == Opcode.MESSAGE:
            channel_id, sequence, _, _, data = _mcapio.parse_message(other.content)
            if channel_id == sample_id:
                parts.append(np.array([[sequence, _payload_daq_time(data)]], np.int64))
    return np.concatenate(parts) if parts else np.zeros((0, 2), np.int64)


def _payload_daq_time(data: bytes) -> int:
    """The ``daq_time_ns`` of one sample message's data (after its CDR header): the sample's
    own DAQ time, whatever the file's time base."""
    if len(data) < len(CDR_HEADER) + 8:
        raise ValueError("sample message too short for its DAQ time")
    return int.from_bytes(data[len(CDR_HEADER) : len(CDR_HEADER) + 8], "little", signed=True)


def _keep_chunk(
    record: _mcapio.RawRecord,
    scanner: Scanner,
    sink: _mcapio.McapSink,
    seqs: list[np.ndarray],
    times: list[np.ndarray],
    problems: list[str],
    duplicate: np.ndarray | None,
) -> str:
    """Check one complete chunk and copy it with fresh message indexes, without the samples
    ``duplicate`` marks (in ``_chunk_sample_keys`` order). "kept", "duplicate" (every sample
    repeats earlier ones: the chunk is dropped) or "damaged"."""
    try:
        chunk: _mcapio.ChunkRecord | None = _mcapio.parse_chunk(record.content)
        assert chunk is not None
        data = _mcapio.decompress_chunk(chunk, validate_crc=True)
        sample_id = scanner.contents.sample_channel_id
        runs, others = _mcapio.split_chunk(data, sample_id)
        n_samples = sum(len(r) for _, r in runs) + sum(
            1
            for o in others
            if o.opcode == Opcode.MESSAGE
            and _mcapio.MESSAGE_HEADER.unpack_from(o.content)[0] == sample_id
        )
        if duplicate is not None and len(duplicate) != n_samples:
            duplicate = None  # not the chunk the first pass saw: keep it whole
        if duplicate is not None and n_samples and duplicate.all():
            problems.append(
                f"chunk at byte {record.offset} repeats {n_samples} earlier samples: dropped"
            )
            return "duplicate"
        if duplicate is not None and duplicate.any():
            data = _without_samples(data, runs, others, sample_id, duplicate)
            runs, others = _mcapio.split_chunk(data, sample_id)
            chunk = None  # rewritten: compressed again
        # decode it as the reader will, so a chunk the reader would refuse is not kept (this
        # also learns channels that other writers put inside chunks)
        scanner.chunk_data(data, runs, others)
        sample_id = scanner.contents.sample_channel_id  # it may have been inside the chunk
        indexes: dict[int, tuple[list[np.ndarray], list[np.ndarray]]] = {}
        item = _mcapio.SAMPLE_RECORD_DTYPE.itemsize
        log_times: list[int] = []
        for offset, run in runs:
            assert sample_id is not None
            entry = indexes.setdefault(sample_id, ([], []))
            entry[0].append(run["log_time"].astype(np.int64))
            entry[1].append(offset + np.arange(len(run), dtype=np.int64) * item)
            log_times += [int(run["log_time"].min()), int(run["log_time"].max())]
            seqs.append(run["sequence"].copy())
            times.append(run["sample"]["daq_time_ns"].astype(np.int64))
        for other in others:
            if other.opcode != Opcode.MESSAGE:
                continue
            channel_id, sequence, log_time, _, payload = _mcapio.parse_message(other.content)
            entry = indexes.setdefault(channel_id, ([], []))
            entry[0].append(np.array([log_time], np.int64))
            entry[1].append(np.array([other.offset], np.int64))
            log_times.append(log_time)
            if channel_id == sample_id:  # a sample outside a run (another writer's layout)
                seqs.append(np.array([sequence], np.uint32))
                times.append(np.array([_payload_daq_time(payload)], np.int64))
    except ValueError as exc:
        problems.append(f"damaged chunk at byte {record.offset} dropped: {exc}")
        return "damaged"
    # schemas and channels written inside chunks (other writers do) belong in the summary too
    contents = scanner.contents
    for schema_id, schema in contents.schemas.items():
        sink.schemas.setdefault(schema_id, schema)
    for channel_id, channel in contents.channels.items():
        sink.channels.setdefault(channel_id, channel)
    if not data:
        return "kept"  # an empty chunk carries nothing to keep
    sink.write_chunk(
        data,
        start_time=min(log_times, default=0),
        end_time=max(log_times, default=0),
        indexes={cid: (np.concatenate(t), np.concatenate(o)) for cid, (t, o) in indexes.items()},
        compressed=bytes(chunk.data) if chunk is not None and chunk.compression == "zstd" else None,
    )
    return "kept"


def _without_samples(
    data: bytes,
    runs: list[tuple[int, np.ndarray]],
    others: list[_mcapio.RawRecord],
    sample_id: int | None,
    drop: np.ndarray,
) -> bytes:
    """The chunk's records without the samples ``drop`` marks (runs first, then the sample
    messages outside runs, as ``_chunk_sample_keys`` orders them)."""
    item = _mcapio.SAMPLE_RECORD_DTYPE.itemsize
    spans: list[tuple[int, int, bool]] = []  # (offset, length, keep) of every record
    i = 0
    for offset, run in runs:
        for k in range(len(run)):
            spans.append((offset + k * item, item, not drop[i]))
            i += 1
    for other in others:
        length = _mcapio.RECORD_PREFIX.size + other.length
        is_sample = (
            other.opcode == Opcode.MESSAGE
            and _mcapio.MESSAGE_HEADER.unpack_from(other.content)[0] == sample_id
        )
        keep = True
        if is_sample:
            keep = not drop[i]
            i += 1
        spans.append((other.offset, length, keep))
    spans.sort()
    return b"".join(data[a : a + n] for a, n, keep in spans if keep)


def _partial_chunk_span(buf: memoryview, offset: int) -> tuple[int, int] | None:
    """(start, end) log time of a cut-off chunk whose header survived, else None."""
    head = _mcapio.RECORD_PREFIX.size + 16  # the chunk's message_start_time, message_end_time
    if len(buf) - offset < head:
        return None
    opcode, _ = _mcapio.RECORD_PREFIX.unpack_from(buf, offset)
    if opcode != Opcode.CHUNK:
        return None
    start, end = np.frombuffer(buf, "<u8", count=2, offset=offset + 9).tolist()
    return int(start), int(end)

"""``load_run`` against a plain decode of the same file with the mcap library's own reader.

The truth here shares no code with rigctl's reader: the mcap library's stream reader walks the
file record by record and decompresses each chunk (``breakup_chunk``), every sample message is
decoded on its own with ``np.frombuffer`` past its CDR header, and the table is made with
pandas as ``load_run``'s docstring says it is: rows in DAQ-time order (stable, so the first in
the file comes first), a sample with the seq and DAQ time of an earlier one dropped, ``time_s``
from the first sample, ``host_time_ns`` the message's publish time. The files are real ones:
written by ``RunWriter`` (with lost, repeated and late samples), abandoned by a writer that never
finished (then recovered), and the sample runs of the earlier file layout.
"""

from __future__ import annotations

import io
import json
import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import zstandard
from mcap.exceptions import McapError
from mcap.records import Channel, Chunk, Message, Metadata
from mcap.stream_reader import StreamReader, breakup_chunk

from rigctl.errors import RecordingError
from rigctl.recording import RunWriter, _reader, _unpack, load_run, recover
from rigctl.recording.schema import (
    CDR_HEADER,
    COMMANDS_TOPIC,
    EVENTS_TOPIC,
    SAMPLE_DTYPE,
    SAMPLES_TOPIC,
)
from tests.conftest import ROOT, run_cli
from tests.recording._samples import block, host_times

SAMPLE_RUNS = sorted((ROOT / "sample_runs").glob("*.mcap"))
_NS = 1e-9


@dataclass
class Truth:
    samples: pd.DataFrame  # every column, as the whole read
    events: list[dict]
    commands: list[dict]
    log_offset_ns: int


def _file_messages(path: Path) -> tuple[dict[int, Channel], list[Message], dict[str, dict]]:
    """Channels, messages in file order and metadata, by the mcap library's stream reader; a
    file that ends inside a record (a killed writer) gives what comes before it."""
    channels: dict[int, Channel] = {}
    messages: list[Message] = []
    metadata: dict[str, dict] = {}

    def take(record: object) -> None:
        if isinstance(record, Channel):
            channels[record.id] = record
        elif isinstance(record, Message):
            messages.append(record)
        elif isinstance(record, Metadata):
            metadata[record.name] = dict(record.metadata)

    stream = io.BytesIO(path.read_bytes())
    try:
        for record in StreamReader(stream, emit_chunks=True).records:
            if isinstance(record, Chunk):
                inside = list(breakup_chunk(record))  # a cut-off chunk raises: none of it kept
                for one in inside:
                    take(one)
            else:
                take(record)
    except (McapError, EOFError, ValueError, struct.error, zstandard.ZstdError):
        pass  # the end of a file whose writer did not finish
    return channels, messages, metadata


def truth(path: Path) -> Truth:
    channels, messages, metadata = _file_messages(path)
    topic = {cid: ch.topic for cid, ch in channels.items()}
    offset = int(metadata.get("time_base", {}).get("offset_ns", 0))
    rows, host, events, commands = [], [], [], []
    for m in messages:
        name = topic[m.channel_id]
        if name == SAMPLES_TOPIC:
            assert m.data[:4] == CDR_HEADER and len(m.data) == 4 + SAMPLE_DTYPE.itemsize
            rows.append(np.frombuffer(m.data, SAMPLE_DTYPE, count=1, offset=4)[0])
            host.append(m.publish_time)
        elif name in (EVENTS_TOPIC, COMMANDS_TOPIC):
            record = json.loads(m.data)
            record.setdefault("daq_time_ns", m.log_time - offset)
            (events if name == EVENTS_TOPIC else commands).append(record)
    table = pd.DataFrame(np.array(rows, SAMPLE_DTYPE) if rows else np.zeros(0, SAMPLE_DTYPE))
    table["host_time_ns"] = np.array(host, np.int64)
    table = table.drop_duplicates(["daq_time_ns", "seq"], keep="first")
    table = table.sort_values(["daq_time_ns", "seq"], kind="stable").reset_index(drop=True)
    daq = table["daq_time_ns"].to_numpy()
    table.insert(0, "time_s", (daq - daq[0]) * _NS if len(daq) else np.zeros(0))
    return Truth(table, events, commands, offset)


def truth_gaps(samples: pd.DataFrame) -> list[tuple[int, int, float, float]]:
    """(after_seq, missing, t_s, t_resume_s) of each jump of the wrapping uint32 counter."""
    seq = [int(s) for s in samples["seq"]]
    t = samples["time_s"].tolist()
    out = []
    for i in range(len(seq) - 1):
        step = (seq[i + 1] - seq[i]) % 2**32
        if step != 1:
            signed = step - 2**32 if step >= 2**31 else step
            out.append((seq[i], signed - 1, t[i], t[i + 1]))
    return out


def check(path: Path, expected: Truth, **kwargs: object) -> None:
    """``load_run(path, **kwargs)`` equals the truth cut to its window and columns."""
    run = load_run(path, **kwargs)  # type: ignore[arg-type]
    want = expected.samples
    start, end = kwargs.get("start_s"), kwargs.get("end_s")
    if start is not None or end is not None:
        t = want["time_s"].to_numpy()
        lo = -np.inf if start is None else start
        hi = np.inf if end is None else end
        want = want[(t >= lo) & (t < hi)].reset_index(drop=True)
    gaps = truth_gaps(want)  # of the window's samples, whichever columns are asked
    columns = kwargs.get("columns")
    if columns is not None:
        names = ["time_s", "daq_time_ns"]
        names += [c for c in columns if c not in names]  # type: ignore[union-attr]
        want = want[names]
    pd.testing.assert_frame_equal(run.samples, want, check_exact=True)
    assert run.samples.attrs == {}
    got_gaps = list(run.gaps.itertuples(index=False, name=None))
    assert got_gaps == gaps
    assert run.log_time_offset_ns == expected.log_offset_ns
    for name, records in (("events", expected.events), ("commands", expected.commands)):
        table = getattr(run, name)
        daq = [int(r["daq_time_ns"]) for r in records]
        if len(want):
            t0 = int(expected.samples["daq_time_ns"].iloc[0])
            inside = [d for d in daq if (start is None or (d - t0) * _NS >= start)]
            inside = [d for d in inside if end is None or (d - t0) * _NS < end]
        else:
            inside = daq if start is None and end is None else table["daq_time_ns"].tolist()
        assert table["daq_time_ns"].tolist() == inside, name
        kinds = [r.get("kind") for r in records if int(r["daq_time_ns"]) in set(inside)]
        if "kind" in table:
            assert table["kind"].tolist() == kinds, name


SELECTIONS = [
    {},
    {"columns": ["force", "displacement"]},
    {"columns": ["host_time_ns", "seq", "flags"]},
    {"start_s": 3.25, "end_s": 7.5},
    {"start_s": 0.0, "end_s": 0.4, "columns": ["p_strut"]},
    {"start_s": 11.0},
    {"end_s": 2.0},
]


def _write_troubled(path: Path) -> None:
    """12 s at 2 kHz, 100 samples a block, with what a real bench gives: blocks lost (a gap),
    a block handed over twice (repeats), a sample arriving after the next one, and segment
    markers, events and commands as a run writes them."""
    with RunWriter(path) as writer:
        writer.add_metadata("rig", {"name": "truth", "daq_rate_Hz": "2000"})
        for start in range(0, 24_000, 100):
            if 5_000 <= start < 5_300:
                continue  # 300 samples lost
            b = block(start, 100)
            if start == 9_000:
                b = b[[0, 1, 3, 2, *range(4, 100)]]  # sample 2 late
            writer.write_samples(b, host_times(b))
            if start == 14_000:
                writer.write_samples(b, host_times(b))  # handed over twice
            t = int(b["daq_time_ns"][0])
            if start % 2_000 == 0:
                index = start // 2_000
                if index:
                    writer.write_segment({"daq_time_ns": t, "index": index - 1, "phase": "end"})
                writer.write_segment(
                    {"daq_time_ns": t, "index": index, "phase": "start", "kind": "stroke"}
                )
                writer.write_command({"daq_time_ns": t, "kind": "submit", "index": index})
            if start % 700 == 0:
                writer.write_event({"daq_time_ns": t + 123, "kind": "note", "message": "x"})


@pytest.fixture(scope="module")
def troubled(tmp_path_factory) -> tuple[Path, Truth]:
    path = tmp_path_factory.mktemp("truth") / "troubled.mcap"
    _write_troubled(path)
    return path, truth(path)


def test_the_truth_sees_what_was_written(troubled):
    """The independent decode itself: 300 lost, 100 repeats dropped, the late one in place."""
    _, expected = troubled
    seq = expected.samples["seq"].to_numpy()
    assert len(seq) == 24_000 - 300
    assert np.array_equal(seq, np.r_[0:5_000, 5_300:24_000])
    assert truth_gaps(expected.samples)[0][:2] == (4_999, 300)


@pytest.fixture(params=["compiled", "numpy"])
def filler(request, monkeypatch) -> list[int]:
    """The chunks' samples copied by the compiled filler or by numpy (a short read in a
    process without numba); yields the compiled filler's calls, counted."""
    calls: list[int] = []
    compiled = request.param == "compiled"
    monkeypatch.setattr(_reader, "_use_compiled", lambda samples: compiled)
    fill_chunk = _unpack.fill_chunk

    def counted(*args, **kwargs):
        calls.append(1)
        return fill_chunk(*args, **kwargs)

    monkeypatch.setattr(_unpack, "fill_chunk", counted)
    return calls


@pytest.mark.parametrize("kwargs", SELECTIONS, ids=str)
def test_a_written_run_reads_as_the_mcap_librarys_decode(troubled, kwargs, filler, request):
    path, expected = troubled
    check(path, expected, **kwargs)
    if not kwargs:  # the whole read fills its columns in threads, by the filler asked for
        assert bool(filler) == (request.node.callspec.params["filler"] == "compiled")


def test_repeats_are_reported_as_the_truth_counts_them(troubled):
    path, _ = troubled
    run = load_run(path)
    assert any("100 samples repeated" in w for w in run.warnings), run.warnings


@pytest.mark.parametrize("path", SAMPLE_RUNS, ids=lambda p: p.name)
def test_the_earlier_layout_reads_as_the_mcap_librarys_decode(path):
    expected = truth(path)
    duration = float(expected.samples["time_s"].iloc[-1])
    for kwargs in (
        {},
        {"columns": ["force", "valve1"]},
        {"start_s": duration / 3, "end_s": duration / 2},
    ):
        check(path, expected, **kwargs)


def test_an_unfinished_file_is_refused_then_recovers_to_the_truth(tmp_path):
    """A writer that never finished (its process killed: the file as it was on disk): the
    reader refuses it and names ``rigctl recover``; the recovered file holds exactly what the
    mcap library reads from the unfinished one (its complete chunks)."""
    path = tmp_path / "unfinished.mcap"
    writer = RunWriter(path).start()
    writer.add_metadata("rig", {"name": "killed"})
    for start in range(0, 9_000, 100):
        if 2_000 <= start < 2_200:
            continue
        b = block(start, 100)
        writer.write_samples(b, host_times(b))
        if start % 1_000 == 0:
            writer.write_event({"daq_time_ns": int(b["daq_time_ns"][10]), "kind": "note"})
    assert writer._file is not None
    writer._file.close()  # no summary, no chunk index, no footer
    with pytest.raises(RecordingError, match="no footer") as raised:
        load_run(path)
    assert "rigctl recover" in str(raised.value.hint)
    expected = truth(path)
    assert 4_000 < len(expected.samples) < 8_800  # the chunk being filled is lost
    report = recover(path, tmp_path / "recovered.mcap")
    for kwargs in SELECTIONS:
        check(report.destination, expected, **kwargs)


def _chunk_index_records(data: bytes) -> list[int]:
    """Offsets of the ChunkIndex records in a complete file's summary (by the MCAP layout:
    the footer's summary start, then opcode u8 + length u64 records)."""
    footer_at = len(data) - 8 - (9 + 20)  # the closing magic, the footer record before it
    (summary_start,) = struct.unpack_from("<Q", data, footer_at + 9)
    out, pos = [], summary_start
    while pos < footer_at:
        opcode, length = struct.unpack_from("<BQ", data, pos)
        if opcode == 0x08:
            out.append(pos)
        pos += 9 + length
    return out


def test_a_chunk_left_out_of_the_chunk_index_is_still_read(troubled, tmp_path):
    """The summary describes the chunks; where it does not tile the data section (a chunk it
    does not list), every record is walked: nothing is lost."""
    path, expected = troubled
    data = bytearray(path.read_bytes())
    records = _chunk_index_records(bytes(data))
    assert len(records) > 5
    data[records[3]] = 0x80  # an unknown record type, which readers skip
    bad = tmp_path / "unlisted.mcap"
    bad.write_bytes(bytes(data))
    for kwargs in SELECTIONS[:4]:
        check(bad, expected, **kwargs)


def _with_index_field(
    path: Path, out: Path, chunk: int, field: int, delta: int, *, crc: bool = True
) -> Path:
    """A copy of ``path`` whose ``chunk``-th chunk index entry has the u64 at byte ``field``
    of its content moved by ``delta``; ``crc``: the footer's summary CRC made to match (as a
    writer that wrote a wrong index would), else left as it was (damage on disk)."""
    import zlib

    data = bytearray(path.read_bytes())
    at = _chunk_index_records(bytes(data))[chunk] + 9 + field
    (value,) = struct.unpack_from("<Q", data, at)
    struct.pack_into("<Q", data, at, value + delta)
    if crc:
        footer_at = len(data) - 8 - (9 + 20)
        (summary_start,) = struct.unpack_from("<Q", data, footer_at + 9)
        crc_at = footer_at + 9 + 16  # the CRC covers the summary and the footer up to it
        struct.pack_into("<I", data, crc_at, zlib.crc32(data[summary_start:crc_at]))
    out.write_bytes(bytes(data))
    return out


@pytest.mark.parametrize("field, delta", [(0, 10**17), (8, -600_000_000), (16, 1)])
def test_a_damaged_summary_does_not_hide_a_chunk(troubled, tmp_path, field, delta):
    """A chunk index entry changed on disk (its start time, its end time 0.6 s early, its
    offset) no longer matches the summary's CRC: the chunks are found by walking every
    record, and a window over the end of that chunk holds all its samples."""
    path, expected = troubled
    bad = _with_index_field(path, tmp_path / "damaged.mcap", 3, field, delta, crc=False)
    for kwargs in ({}, {"start_s": 2.0, "end_s": 5.0}, {"start_s": 3.5, "end_s": 4.0}):
        check(bad, expected, **kwargs)


def test_a_chunk_index_offset_that_is_off_falls_back_to_every_record(troubled, tmp_path):
    """An entry pointing a byte past its chunk (byte 16 of its content): the index does not
    tile the data section, so every record is walked and the read is the truth."""
    path, expected = troubled
    bad = _with_index_field(path, tmp_path / "off.mcap", 4, 16, 1)
    for kwargs in SELECTIONS[:4]:
        check(bad, expected, **kwargs)


def test_a_chunk_index_time_that_lies_is_refused_with_where(troubled, tmp_path):
    """An entry whose start time (byte 0) is not its chunk's: the read that needs the chunk
    says which chunk and both times, and the CLI prints it without a traceback."""
    path, _ = troubled
    bad = _with_index_field(path, tmp_path / "lying.mcap", 4, 0, 1)
    with pytest.raises(RecordingError, match="its chunk index says") as raised:
        load_run(bad)
    assert raised.value.file == bad
    result = run_cli("inspect", bad)
    assert result.returncode != 0 and "Traceback" not in result.stderr
    assert "its chunk index says" in result.stderr


@pytest.mark.parametrize("crc", [False, True], ids=["damaged", "written so"])
def test_a_sample_count_the_chunks_cannot_hold_is_not_allocated(troubled, tmp_path, crc):
    """The summary's per-channel message counts size the columns. Counts of 2**40 (damage on
    disk, or a writer that wrote them with a matching CRC) are not believed: more samples
    than the chunks' uncompressed bytes can hold. The read is the truth."""
    import zlib

    path, expected = troubled
    data = bytearray(path.read_bytes())
    footer_at = len(data) - 8 - (9 + 20)
    (pos,) = struct.unpack_from("<Q", data, footer_at + 9)
    while pos < footer_at:
        opcode, length = struct.unpack_from("<BQ", data, pos)
        if opcode == 0x0B:  # Statistics: the channel message counts map starts at byte 42
            (size,) = struct.unpack_from("<I", data, pos + 9 + 42)
            for entry in range(pos + 9 + 46, pos + 9 + 46 + size, 10):
                struct.pack_into("<Q", data, entry + 2, 2**40)
            break
        pos += 9 + length
    else:
        pytest.fail("no statistics record")
    if crc:
        (summary_start,) = struct.unpack_from("<Q", data, footer_at + 9)
        crc_at = footer_at + 9 + 16
        struct.pack_into("<I", data, crc_at, zlib.crc32(data[summary_start:crc_at]))
    bad = tmp_path / "counts.mcap"
    bad.write_bytes(bytes(data))
    check(bad, expected)

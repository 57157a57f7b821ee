"""A writer killed mid-run, files cut or damaged on disk, and what ``recover`` makes of them."""

from __future__ import annotations

import hashlib
import io
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import zstandard
from mcap.exceptions import McapError
from mcap.records import Chunk
from mcap.stream_reader import StreamReader

from rigctl.errors import RecordingError
from rigctl.recording import load_run, recover
from tests.conftest import ROOT
from tests.recording._samples import DT_NS, RATE_HZ, write_run

#: a writer that records 2 kHz samples as fast as it can, in 100-sample blocks (what the bench
#: hands over per poll), and after each block notes the last seq it handed to the writer
_CHILD = r"""
import os, sys, time
import numpy as np
from rigctl.recording import RunWriter
from rigctl.recording.schema import empty_samples

path, progress = sys.argv[1], sys.argv[2]
writer = RunWriter(path).start()
writer.add_metadata("rig", {"name": "killed"})
writer.add_attachment("rig.toml", b"name = 'killed'\n", "application/toml")
i = 0
while True:
    block = empty_samples(100)
    block["seq"] = np.arange(i, i + 100)
    block["daq_time_ns"] = block["seq"].astype(np.int64) * 500_000
    block["force"] = block["seq"] * 0.5
    writer.write_samples(block, block["daq_time_ns"] + 1000)
    if i % 2000 == 0:
        writer.write_segment({"daq_time_ns": int(block["daq_time_ns"][0]), "index": i // 2000,
                              "phase": "start", "kind": "stroke"})
    i += 100
    # atomic, so the test never reads a half-written progress file
    with open(progress + ".tmp", "w") as f:
        f.write(str(i - 1))
    os.replace(progress + ".tmp", progress)
    time.sleep(0.001)
"""


def complete_chunks(path: Path) -> tuple[int, int]:
    """(complete chunk records, messages in them), counted with the mcap library's own stream
    reader, which stops where the killed file ends."""
    chunks = messages = 0
    data = path.read_bytes()
    try:
        for record in StreamReader(io.BytesIO(data), emit_chunks=True).records:
            if isinstance(record, Chunk):
                in_chunk = sum(1 for _ in _chunk_messages(record))  # raises if cut off
                chunks += 1
                messages += in_chunk
    except (McapError, EOFError, ValueError, struct.error, zstandard.ZstdError):
        pass  # the cut-off end of the file: a short read of the last record
    return chunks, messages


def _chunk_messages(chunk: Chunk):
    from mcap.records import Message
    from mcap.stream_reader import breakup_chunk

    return (r for r in breakup_chunk(chunk) if isinstance(r, Message))


def sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_sigkill_of_a_writer_then_recover(tmp_path):
    path, progress = tmp_path / "killed.mcap", tmp_path / "progress"
    child = subprocess.Popen([sys.executable, "-c", _CHILD, str(path), str(progress)], cwd=ROOT)
    try:
        deadline = time.monotonic() + 60
        # let it record 12 s of DAQ time
        while time.monotonic() < deadline:
            text = progress.read_text() if progress.exists() else ""
            if text and int(text) >= 12 * RATE_HZ:
                break
            assert child.poll() is None, "the writer died on its own"
            time.sleep(0.02)
        child.send_signal(signal.SIGKILL)
    finally:
        child.kill()
        child.wait()
    last_handed = int(progress.read_text())  # the writer was given at least this much

    with pytest.raises(RecordingError, match="rigctl recover"):
        load_run(path)
    before = sha(path)
    chunks, messages = complete_chunks(path)
    report = recover(path)
    assert sha(path) == before  # the source is never modified
    assert report.destination == tmp_path / "killed.recovered.mcap"
    assert not report.source_complete
    assert report.chunks_kept == chunks >= 10  # every complete chunk kept
    assert report.chunks_damaged == 0
    assert sum(report.messages_kept.values()) == messages
    assert report.metadata_kept[:1] == ["rig"] and report.attachments_kept == ["rig.toml"]

    run = load_run(report.destination)
    seq = run.samples["seq"].to_numpy()
    assert np.array_equal(seq, np.arange(len(seq)))  # nothing kept out of order or invented
    assert run.samples["force"].to_numpy() == pytest.approx(seq * 0.5)
    assert report.samples_kept == len(seq)
    assert report.span_s == pytest.approx((len(seq) - 1) * DT_NS * 1e-9)
    # at most about one second lost: one chunk of 1 s plus the block being handed over
    lost_s = (last_handed - int(seq[-1])) / RATE_HZ
    assert 0 <= lost_s <= 1.0 + 100 / RATE_HZ
    assert run.metadata["recovery"]["samples_kept"] == str(len(seq))
    assert run.attachments["rig.toml"] == b"name = 'killed'\n"
    assert len(run.segments) >= 5


@pytest.fixture
def finished(tmp_path, monkeypatch) -> tuple[Path, np.ndarray]:
    """A complete 5 s run in exactly five 1 s chunks (the wall clock frozen, so a stalled test
    machine cannot close a chunk early)."""
    from rigctl.recording import _writer

    monkeypatch.setattr(_writer, "_wall_clock", lambda: 0.0)
    path = tmp_path / "run.mcap"
    return path, write_run(path, seconds=5.0)


def _chunk_offsets(path: Path) -> list[tuple[int, int]]:
    from mcap.reader import make_reader

    with open(path, "rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    return [(c.chunk_start_offset, c.chunk_length) for c in summary.chunk_indexes]


@pytest.mark.parametrize("cut_into", [0.5, 0.999])
def test_a_cut_inside_a_chunk_keeps_every_chunk_before_it(finished, tmp_path, cut_into):
    path, written = finished
    offsets = _chunk_offsets(path)
    start, length = offsets[3]  # chunks 0-2 complete, chunk 3 cut
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(path.read_bytes()[: start + int(length * cut_into)])
    report = recover(cut, tmp_path / "out.mcap")
    assert report.chunks_kept == 3
    assert report.partial_record
    assert report.partial_chunk_s == pytest.approx(1999 * DT_NS * 1e-9)  # its header survived
    assert report.bytes_lost == cut.stat().st_size - start
    run = load_run(report.destination)
    assert np.array_equal(run.samples["seq"].to_numpy(), written["seq"][:6000])
    assert np.array_equal(run.samples["force"].to_numpy(), written["force"][:6000], equal_nan=True)
    assert set(run.metadata) == {"rig", "procedure", "time_base", "recovery"}


def test_a_damaged_chunk_is_dropped_and_shows_as_a_gap(finished, tmp_path):
    path, written = finished
    start, length = _chunk_offsets(path)[1]
    data = bytearray(path.read_bytes())
    middle = start + length // 2
    data[middle : middle + 64] = bytes(64)  # bit rot inside the compressed data
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    with pytest.raises(RecordingError, match="malformed"):
        load_run(bad)
    report = recover(bad, tmp_path / "out.mcap")
    assert report.source_complete
    assert report.chunks_damaged == 1 and report.chunks_kept == 4
    assert report.bytes_lost == length
    assert list(report.gaps["missing"]) == [2000]  # the one second in chunk 1
    run = load_run(report.destination)
    assert len(run.samples) == len(written) - 2000


def test_recovering_a_complete_file_keeps_everything(finished, tmp_path):
    path, _ = finished
    report = recover(path, tmp_path / "copy.mcap")
    assert report.source_complete and report.bytes_lost == 0 and report.chunks_damaged == 0
    original, copy = load_run(path), load_run(report.destination)
    for name in original.samples.columns:
        assert np.array_equal(
            original.samples[name].to_numpy(), copy.samples[name].to_numpy(), equal_nan=True
        ), name
    assert original.segments.equals(copy.segments)
    assert original.attachments == copy.attachments


def test_recover_refuses_to_overwrite(finished, tmp_path):
    path, _ = finished
    with pytest.raises(RecordingError, match="never writes over its source"):
        recover(path, path)
    other = tmp_path / "other.mcap"
    other.write_bytes(b"keep me")
    with pytest.raises(RecordingError, match="refusing to overwrite"):
        recover(path, other)
    assert other.read_bytes() == b"keep me"
    with pytest.raises(RecordingError, match="not an MCAP"):
        recover(other, tmp_path / "x.mcap")
    assert not (tmp_path / "x.mcap").exists()


def test_a_cut_inside_the_message_index_keeps_the_chunk_before_it(finished, tmp_path):
    path, _ = finished
    start, length = _chunk_offsets(path)[3]
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(path.read_bytes()[: start + length + 20])  # chunk 3 whole, its index not
    report = recover(cut, tmp_path / "out.mcap")
    assert report.chunks_kept == 4
    assert report.partial_record and report.partial_chunk_s is None
    assert len(load_run(report.destination).samples) == 8000


def test_zeros_after_the_last_record_are_not_data(finished, tmp_path):
    """After a power cut a file can end in zeros the file system allocated; recovery stops
    there and load_run calls such a file malformed."""
    path, written = finished
    start, _ = _chunk_offsets(path)[2]
    data = path.read_bytes()
    zeroed = tmp_path / "zeroed.mcap"
    zeroed.write_bytes(data[:start] + bytes(100_000))
    report = recover(zeroed, tmp_path / "out.mcap")
    assert report.chunks_kept == 2 and report.bytes_lost == 100_000
    assert np.array_equal(load_run(report.destination).samples["seq"], written["seq"][:4000])
    padded = tmp_path / "padded.mcap"
    padded.write_bytes(data[:start] + bytes(64) + data[start:])
    with pytest.raises(RecordingError, match="opcode 0x00"):
        load_run(padded)


def test_a_killed_file_from_another_writer_is_recovered_for_the_mcap_library_too(tmp_path):
    """The mcap library's writer puts schemas and channels inside chunks; the rebuilt file
    lists them in its summary, so the library's own reader can use it."""
    from mcap.reader import make_reader
    from mcap.writer import Writer

    from rigctl.recording.schema import CDR_HEADER, SAMPLE_SCHEMA_NAME, SAMPLE_SCHEMA_TEXT
    from tests.recording._samples import block, host_times

    samples = block(0, 3000)
    host = host_times(samples)
    path = tmp_path / "other.mcap"
    stream = open(path, "wb")  # noqa: SIM115 - left unfinished on purpose
    writer = Writer(stream, chunk_size=50_000)
    writer.start()
    schema = writer.register_schema(SAMPLE_SCHEMA_NAME, "ros2msg", SAMPLE_SCHEMA_TEXT.encode())
    channel = writer.register_channel("/rig/samples", "cdr", schema)
    for i, row in enumerate(samples):
        writer.add_message(
            channel, int(row["daq_time_ns"]), CDR_HEADER + row.tobytes(), int(host[i])
        )
    stream.flush()  # killed here: complete chunks on disk, no summary, no footer
    on_disk, in_chunks = complete_chunks(path)
    stream.close()
    report = recover(path, tmp_path / "out.mcap")
    assert report.chunks_kept == on_disk > 3
    assert report.samples_kept == in_chunks
    with open(report.destination, "rb") as rebuilt:
        reader = make_reader(rebuilt)
        got = [m.log_time for _, _, m in reader.iter_messages(topics=["/rig/samples"])]
    assert got == samples["daq_time_ns"][:in_chunks].tolist()
    run = load_run(report.destination)
    assert np.array_equal(run.samples["force"], samples["force"][:in_chunks], equal_nan=True)

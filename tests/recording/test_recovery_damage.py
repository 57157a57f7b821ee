"""Recovery of files damaged in the middle (a zeroed range, garbage, a chunk written twice):
every intact chunk after the damage is kept, repeats are dropped and counted, and a damaged
middle is told from a missing footer. The damage is made with plain byte edits of a file
written by ``RunWriter``; the truth is the samples that were written."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rigctl.recording import RunWriter, load_run, recover
from tests.conftest import run_cli
from tests.recording._samples import block, host_times, write_run


@pytest.fixture
def finished(tmp_path, monkeypatch) -> tuple[Path, np.ndarray, list[tuple[int, int]]]:
    """A complete 5 s run in five 1 s chunks, and (offset, length) of each chunk."""
    from mcap.reader import make_reader

    from rigctl.recording import _writer

    monkeypatch.setattr(_writer, "_wall_clock", lambda: 0.0)
    path = tmp_path / "run.mcap"
    written = write_run(path, seconds=5.0)
    with open(path, "rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    chunks = [(c.chunk_start_offset, c.chunk_length) for c in summary.chunk_indexes]
    assert len(chunks) == 5
    return path, written, chunks


def _damaged(path: Path, edit) -> Path:
    data = bytearray(path.read_bytes())
    edit(data)
    out = path.with_name("damaged.mcap")
    out.write_bytes(bytes(data))
    return out


def test_a_zeroed_range_in_the_middle_keeps_every_chunk_after_it(finished, tmp_path):
    path, written, chunks = finished
    start, length = chunks[1]
    at = start + length // 3

    def zero(data: bytearray) -> None:
        data[at : at + 14_000] = bytes(14_000)  # a bad block, or a power cut's unwritten pages

    bad = _damaged(path, zero)
    report = recover(bad, tmp_path / "out.mcap")
    assert report.source_complete  # the footer is intact: not "no footer"
    assert report.chunks_kept == 4 and report.chunks_damaged == 1
    assert report.samples_kept == 8000
    run = load_run(report.destination)
    expected = np.concatenate([written["seq"][:2000], written["seq"][4000:]])
    np.testing.assert_array_equal(run.samples["seq"].to_numpy(), expected)
    assert list(report.gaps["missing"]) == [2000]


def test_garbage_over_a_chunk_header_is_skipped_to_the_next_chunk(finished, tmp_path):
    path, written, chunks = finished
    start, _ = chunks[2]
    noise = np.random.default_rng(7).integers(0, 256, 5000, dtype=np.uint8).tobytes()

    def garble(data: bytearray) -> None:
        data[start - 100 : start - 100 + len(noise)] = noise  # chunk 1's index, chunk 2's head

    report = recover(_damaged(path, garble), tmp_path / "out.mcap")
    assert report.source_complete
    assert len(report.damaged_ranges) == 1
    (a, b) = report.damaged_ranges[0]
    assert a < start and b == chunks[3][0]  # resumed exactly at the next intact chunk
    seq = load_run(report.destination).samples["seq"].to_numpy()
    np.testing.assert_array_equal(
        seq, np.concatenate([written["seq"][:4000], written["seq"][6000:]])
    )


def test_a_cut_file_is_a_missing_footer_not_a_damaged_middle(finished, tmp_path):
    path, _, chunks = finished
    start, length = chunks[4]
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(path.read_bytes()[: start + length // 2])
    report = recover(cut, tmp_path / "out.mcap")
    assert not report.source_complete and report.partial_record
    assert report.damaged_ranges == []
    assert report.samples_kept == 8000


def test_a_chunk_written_twice_is_dropped_and_reported(finished, tmp_path):
    path, written, chunks = finished
    start, _ = chunks[1]
    end = chunks[2][0]  # chunk 1 with its message indexes

    def repeat(data: bytearray) -> None:
        copy = bytes(data[start:end])
        at = chunks[3][0]
        data[at:at] = copy

    bad = _damaged(path, repeat)
    report = recover(bad, tmp_path / "out.mcap")
    assert report.duplicate_chunks == 1 and report.duplicate_samples == 2000
    assert report.chunks_kept == 5
    assert len(report.gaps) == 0  # repeats are not reported as gaps
    run = load_run(report.destination)
    np.testing.assert_array_equal(run.samples["seq"].to_numpy(), written["seq"])
    proc = run_cli("recover", bad, "--out", tmp_path / "cli.mcap")
    assert proc.returncode == 0, proc.stderr
    text = " ".join(proc.stdout.split())
    assert "1 chunk(s), 2000 samples" in text and "yes (footer intact)" in text


def test_repeated_samples_are_never_returned_by_load_run(tmp_path, monkeypatch):
    """A bench that sends a block twice: the file holds both, load_run keeps the first and
    says so, inspect says so, recover drops them from the rebuilt file."""
    from rigctl.recording import _writer

    monkeypatch.setattr(_writer, "_wall_clock", lambda: 0.0)
    path = tmp_path / "twice.mcap"
    with RunWriter(path) as writer:
        for start in (0, 1000, 2000, 1500, 3000):  # 1500-1999 and 2000-2499 come twice
            b = block(start, 1000)
            writer.write_samples(b, host_times(b))
    run = load_run(path)
    np.testing.assert_array_equal(run.samples["seq"].to_numpy(), np.arange(4000))
    assert any("1000 samples repeated" in w for w in run.warnings)
    proc = run_cli("inspect", path)
    assert proc.returncode == 0, proc.stderr
    assert "1000 samples repeated" in " ".join(proc.stderr.split())
    report = recover(path, tmp_path / "out.mcap")
    assert report.duplicate_samples == 1000 and report.duplicate_chunks == 0
    rebuilt = load_run(report.destination)
    assert rebuilt.warnings == []
    np.testing.assert_array_equal(rebuilt.samples["seq"].to_numpy(), np.arange(4000))

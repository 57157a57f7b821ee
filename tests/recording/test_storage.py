"""Storage faults while recording, on a real small file system (a tmpfs): disk full at the
start and in the middle, the file or its folder removed. The file is finished as far as the
storage allows, and says so; the samples read back are the ones written."""

from __future__ import annotations

import contextlib
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from rigctl.errors import StorageError
from rigctl.recording import RunWriter, load_run, recover
from rigctl.recording import _writer as writer_module
from tests.recording._samples import block, host_times


@contextlib.contextmanager
def _tmpfs(where: Path, size: str):
    where.mkdir()
    done = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(where)],
        capture_output=True,
    )
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.decode().strip()}")
    try:
        yield where
    finally:
        subprocess.run(["umount", "-l", str(where)], check=False)


@pytest.fixture
def small_disk(tmp_path):
    with _tmpfs(tmp_path / "disk", "2m") as disk:
        yield disk


def _fill(disk: Path, leave: int = 0) -> None:
    """Take the free space of ``disk`` but ``leave`` bytes, as another program would."""
    free = shutil.disk_usage(disk).free - leave
    with open(disk / "filler", "wb") as f, contextlib.suppress(OSError):
        f.write(b"\0" * max(free, 0))


def _record_until_failure(writer: RunWriter, *, fill_after: int, disk: Path) -> np.ndarray:
    """Samples in 100-sample blocks; the disk is filled after ``fill_after`` samples; returns
    every sample handed to the writer (up to and including the block the failure met)."""
    given = []
    failures = 0
    for i in range(0, 40_000, 100):
        b = block(i, 100)
        given.append(b)
        if i == fill_after:
            _fill(disk)
        try:
            writer.write_samples(b, host_times(b))
            writer.write_event({"daq_time_ns": int(b["daq_time_ns"][-1]), "kind": "note"})
        except StorageError:
            failures += 1
            break
    assert failures == 1, "the storage failure must be raised by the write that met it"
    # the runner records the safe state after it; the writer keeps it in memory
    for j in range(i + 100, i + 500, 100):
        b = block(j, 100)
        given.append(b)
        writer.write_samples(b, host_times(b))
    writer.write_event({"daq_time_ns": int(b["daq_time_ns"][-1]), "kind": "abort"})
    return np.concatenate(given)


def test_disk_full_mid_run_ends_in_a_finished_file_with_every_sample(small_disk):
    path = small_disk / "run.mcap"
    writer = RunWriter(path).start()
    given = _record_until_failure(writer, fill_after=4000, disk=small_disk)
    assert "disk is full" in (writer.failure or "")
    writer.finish(closed="run aborted: disk full")
    assert writer.outcome == "complete", writer.outcome_text
    run = load_run(path)
    np.testing.assert_array_equal(run.samples["seq"].to_numpy(), given["seq"])
    assert list(run.events["kind"])[-1] == "abort"
    assert run.metadata["recording"]["storage_failure"].startswith("the disk is full")


def test_without_a_reserve_a_full_disk_leaves_a_recoverable_file_and_says_so(
    small_disk, tmp_path, monkeypatch
):
    monkeypatch.setattr(writer_module, "_fallocate", None)  # a file system without fallocate
    path = small_disk / "run.mcap"
    writer = RunWriter(path).start()
    given = _record_until_failure(writer, fill_after=4000, disk=small_disk)
    assert "No space left on device" in (writer.failure or "")
    writer.finish()
    assert writer.outcome in ("partial", "unfinished")
    assert writer.samples_lost > 0
    if writer.outcome == "partial":
        assert f"the last {writer.samples_lost} samples are not in it" in writer.outcome_text
        kept = load_run(path).samples["seq"].to_numpy()
    else:
        assert f"`rigctl recover {path}` rebuilds it" in writer.outcome_text
        report = recover(path, tmp_path / "recovered.mcap")
        kept = load_run(report.destination).samples["seq"].to_numpy()
    # what is in the file is exactly the first samples given, none invented, none twice
    assert len(kept) == len(given) - writer.samples_lost
    np.testing.assert_array_equal(kept, given["seq"][: len(kept)])


def test_disk_full_at_the_start_leaves_no_file_and_says_so(small_disk):
    _fill(small_disk, leave=100)
    path = small_disk / "run.mcap"
    writer = RunWriter(path)
    with pytest.raises(StorageError, match=r"No space left|disk is full"):
        writer.start()
    writer.finish()
    assert writer.outcome == "none"
    assert writer.final_path is None
    assert not path.exists() or load_run(path).sample_count == 0


@pytest.mark.parametrize("remove", ["file", "folder"])
def test_a_removed_file_or_folder_is_noticed_at_once_and_the_file_written_back(
    tmp_path, monkeypatch, remove
):
    now = [0.0]
    monkeypatch.setattr(writer_module, "_wall_clock", lambda: now[0])
    folder = tmp_path / "runs"
    folder.mkdir()
    path = folder / "run.mcap"
    writer = RunWriter(path).start()
    given = [block(0, 2000)]
    writer.write_samples(given[0], host_times(given[0]))
    if remove == "file":
        os.unlink(path)
    else:
        shutil.rmtree(folder)
    now[0] += writer_module.STORAGE_CHECK_S  # the next write is one check period later
    b = block(2000, 100)
    given.append(b)
    with pytest.raises(StorageError, match=f"run {remove} was removed"):
        writer.write_samples(b, host_times(b))
    writer.finish()
    assert writer.final_path == path
    assert "written back" in writer.outcome_text
    seq = load_run(path).samples["seq"].to_numpy()
    np.testing.assert_array_equal(seq, np.concatenate(given)["seq"])

"""`rigctl run` against storage faults and storms of signals, as a user meets them: a real
subprocess at wall-clock pace, real signals, a real small file system (tmpfs), the MCAP file
read back."""

from __future__ import annotations

import shutil
import signal
import subprocess
import sys
import threading
import time
from datetime import UTC, datetime
from pathlib import Path

import pytest

from rigctl.recording import load_run
from tests.conftest import ROOT, run_cli
from tests.recording.test_storage import _fill, _tmpfs
from tests.test_run_cli import LONG_HOLD, _env, _runs, _wait_for_samples


def _start(tmp_path: Path, out: Path) -> subprocess.Popen[str]:
    hold = tmp_path / "hold.toml"
    hold.write_text(LONG_HOLD)
    return subprocess.Popen(
        [sys.executable, "-m", "rigctl", "run", str(hold), "--out", str(out), "--realtime"],
        cwd=ROOT,
        env=_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _finish(p: subprocess.Popen[str]) -> str:
    """stderr of the ended process, its lines joined (rich wraps long ones)."""
    try:
        _, stderr = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
    return " ".join(stderr.split())


@pytest.mark.parametrize(
    "signals",
    [
        [signal.SIGINT] * 6,
        [signal.SIGTERM, signal.SIGTERM, signal.SIGHUP, signal.SIGINT],
    ],
    ids=["six-SIGINT", "TERM-TERM-HUP-INT"],
)
def test_any_number_of_signals_end_in_exit_130_with_the_file_finished(tmp_path, signals):
    out = tmp_path / "runs"
    p = _start(tmp_path, out)
    path = _wait_for_samples(out, p, 1)
    time.sleep(1.0)
    sent = 0
    for sig in signals:  # 0.4 s apart: the later ones land while finishing and exiting
        if p.poll() is not None:
            break
        p.send_signal(sig)
        sent += 1
        time.sleep(0.4)
    stderr = _finish(p)
    assert sent >= 2
    assert p.returncode == 130, stderr
    run = load_run(path)
    assert run.metadata["recording"]["closed"].startswith("run aborted")
    assert (run.events["kind"] == "abort").any()


def test_run_folder_removed_mid_run_aborts_and_writes_the_file_back(tmp_path):
    out = tmp_path / "runs"
    p = _start(tmp_path, out)
    path = _wait_for_samples(out, p, 1)
    time.sleep(1.0)
    shutil.rmtree(out)
    removed = time.monotonic()
    stderr = _finish(p)
    assert p.returncode == 3, stderr
    assert "folder was removed while recording" in stderr
    assert "Traceback" not in stderr
    run = load_run(path)  # written back where it was, with its footer
    abort = run.events[run.events["kind"] == "abort"]
    assert "removed while recording" in abort["message"].iloc[0]
    # noticed within a second: few samples after the removal (2 kHz)
    t_abort = abort["t_s"].iloc[0]
    assert run.samples["time_s"].iloc[-1] - t_abort < 0.5
    assert time.monotonic() - removed < 30


def test_disk_full_mid_run_is_exit_3_with_a_finished_file(tmp_path):
    with _tmpfs(tmp_path / "disk", "6m") as disk:  # room for the 30 s hold
        p = _start(tmp_path, disk)
        path = _wait_for_samples(disk, p, 1)
        time.sleep(1.5)
        _fill(disk)
        stderr = _finish(p)
        assert p.returncode == 3, stderr
        assert "disk is full" in stderr and "Traceback" not in stderr
        assert "the file is finished and readable" in stderr
        run = load_run(path)
        assert (run.events["kind"] == "abort").any()
        assert "disk is full" in run.metadata["recording"]["storage_failure"]
        assert run.sample_count > 2000  # more than a second of samples kept


def test_a_run_that_would_not_fit_is_refused_with_the_numbers(tmp_path):
    with _tmpfs(tmp_path / "disk", "1m") as disk:
        proc = run_cli("run", ROOT / "procedures" / "smoke.toml", "--out", disk)
        assert proc.returncode == 2, proc.stderr
        assert "not enough free space" in proc.stderr
        # wherever a long temporary path makes rich wrap the line
        assert "MB free, the run needs up to" in " ".join(proc.stderr.split())
        assert not _runs(disk)


def test_runs_started_in_the_same_second_never_share_a_file(tmp_path):
    from rigctl.cli.run import _start_writer

    when = datetime(2026, 12, 16, 12, 0, 0, tzinfo=UTC)
    writers = []
    lock = threading.Lock()

    def start() -> None:
        w = _start_writer(tmp_path, "smoke", when)
        with lock:
            writers.append(w)

    threads = [threading.Thread(target=start) for _ in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    names = {w.path.name for w in writers}
    base = "20261216T120000Z-smoke"
    assert names == {f"{base}.mcap"} | {f"{base}-{n}.mcap" for n in range(2, 9)}
    for w in writers:
        w.finish()
        assert w.final_path == w.path

"""Where `rigctl run` writes, and what it does when it cannot: a real subprocess each time."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta
from pathlib import Path

import pytest

from rigctl.recording import load_run
from tests.conftest import ROOT, run_cli

SMOKE = ROOT / "procedures" / "smoke.toml"


def _hold(tmp_path: Path, name: str) -> Path:
    proc = tmp_path / "hold.toml"
    proc.write_text(
        f'name = "{name}"\n[[step]]\nkind = "hold"\nduration_s = 0.2\n', encoding="utf-8"
    )
    return proc


@pytest.mark.parametrize(
    ("make_out", "message"),
    [
        (lambda d: d / "afile", "it is a file, not a folder"),
        (lambda d: d / "afile" / "runs", "is a file, not a folder"),
        (lambda d: Path("/proc/rigctl-no-such-dir"), "cannot write the run file there"),
    ],
    ids=["out-is-a-file", "out-under-a-file", "out-not-creatable"],
)
def test_an_unusable_out_folder_is_an_error_before_anything_moves(tmp_path, make_out, message):
    (tmp_path / "afile").write_text("not a folder")
    out = make_out(tmp_path)
    proc = run_cli("run", SMOKE, "--out", out, "--no-progress", cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    assert "--out" in proc.stderr and message in proc.stderr
    assert len(proc.stderr.strip().splitlines()) <= 3  # one error line and its hint
    assert (tmp_path / "afile").read_text() == "not a folder"


@pytest.mark.parametrize(
    ("name", "expected"),
    [
        ("../../etc/passwd x*?", "etc-passwd-x"),
        ("Dämpfer Prüfung", "Dampfer-Prufung"),
        ("...", "run"),
        ("a" * 300, "a" * 80),
    ],
    ids=["path-parts", "accents", "only-dots", "very-long"],
)
def test_odd_procedure_names_give_a_plain_file_in_out(tmp_path, name, expected):
    out = tmp_path / "runs"
    proc = run_cli("run", _hold(tmp_path, name), "--out", out, "--no-progress", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    files = list(out.iterdir())
    assert len(files) == 1
    assert files[0].name.endswith(f"Z-{expected}.mcap")
    assert load_run(files[0]).sample_count > 0


def test_a_second_run_in_the_same_second_gets_its_own_file(tmp_path):
    out = tmp_path / "runs"
    out.mkdir()
    # the names the next run could take, already taken: the run must not be refused
    now = datetime.now(UTC)
    taken = []
    for s in range(-1, 30):
        stamp = (now + timedelta(seconds=s)).strftime("%Y%m%dT%H%M%SZ")
        path = out / f"{stamp}-same.mcap"
        path.write_bytes(b"an earlier run")
        taken.append(path)
    proc = run_cli("run", _hold(tmp_path, "same"), "--out", out, "--no-progress", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    new = [p for p in out.iterdir() if p not in taken]
    assert len(new) == 1 and new[0].name.endswith("-same-2.mcap"), new
    assert all(p.read_bytes() == b"an earlier run" for p in taken)  # nothing overwritten


def test_inspect_on_a_narrow_terminal_keeps_one_line_per_segment(tmp_path):
    out = tmp_path / "runs"
    proc = run_cli("run", SMOKE, "--out", out, "--no-progress", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    (path,) = out.iterdir()
    wide = run_cli("inspect", path, columns=160)
    assert "approach to -30 mm" in wide.stdout  # the labels, where they fit
    narrow = run_cli("inspect", path, columns=80)
    assert narrow.returncode == 0
    lines = narrow.stdout.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("segments ("))
    body = [line for line in lines[start:] if line.startswith("│")]
    body = body[: body.index(next(b for b in body if b.split("│")[1].strip() == "17")) + 1]
    assert len(body) == 18  # segments 0..17, one line each
    assert max(len(line) for line in lines) <= 80


def test_ctrl_c_while_the_plan_is_checked_says_so_and_writes_nothing(tmp_path):
    import io
    import os
    import sys

    import pexpect

    out = tmp_path / "runs"
    # a 2-hour hold: the reference-model prediction over it takes long enough to interrupt
    hold = tmp_path / "long.toml"
    hold.write_text('name = "long"\n[[step]]\nkind = "hold"\nduration_s = 7200\n')
    # at a terminal, where the operator sees that the plan is being checked and presses Ctrl-C
    child = pexpect.spawn(
        sys.executable,
        ["-m", "rigctl", "run", str(hold), "--out", str(out), "--no-progress"],
        cwd=str(ROOT),
        env=dict(os.environ, COLUMNS="160", NO_COLOR="1", TERM="xterm"),
        encoding="utf-8",
        dimensions=(50, 160),
        timeout=60,
    )
    child.logfile_read = io.StringIO()  # everything the operator saw
    try:
        child.expect_exact("checking the plan against the rig's envelope and limits")
        child.sendintr()
        child.expect(pexpect.EOF)
        child.wait()
    finally:
        child.close(force=True)
    screen = child.logfile_read.getvalue()
    assert child.exitstatus == 130, (child.exitstatus, child.signalstatus, screen)
    assert "Traceback" not in screen
    assert "interrupted" in screen
    assert not out.exists() or not list(out.iterdir())


def test_the_progress_display_ends_where_the_run_ended(tmp_path):
    # faster than real time the display is throttled; its last frame must still be the
    # abort's, not a report from the start (it showed "segment 0/18, 0.0 s elapsed")
    out = tmp_path / "runs"
    proc = run_cli(
        "run", SMOKE, "--out", out, "--fault", "over-pressure:peak_MPa=40,at_s=3", cwd=tmp_path
    )
    assert proc.returncode == 4, proc.stderr
    frame = proc.stderr[: proc.stderr.index("run aborted")]
    # the first stroke, where the limit tripped: #1 in the plan table, the 2nd of 18 segments;
    # the bench is in its safe state by the last frame, and it says so (its CVV 0 A and valve
    # state are the hold's, not the segment's)
    assert "safe state after #1 (2/18)" in frame, frame
    assert "0.0 s elapsed" not in frame

"""`rigctl analyze` / `rigctl compare` leave a complete analysis folder or none: written into a
temporary folder and renamed when complete, never over another run's analysis without --force,
never into a folder rigctl did not write; a full disk or a read-only folder is one line and
exit 3 / exit 2; Ctrl-C leaves nothing that looks complete. (After a killed run, analyze says
how many planned segments never ran: ``tests/recording/test_bad_files.py``, on the killed run
that `rigctl recover` rebuilds there.)

Real MCAP files; the CLI as a user runs it (a subprocess), in-process with typer's runner where
a fault is injected into the writing; a real tmpfs for the full and read-only disks.
"""

from __future__ import annotations

import json
import os
import subprocess
from contextlib import contextmanager
from pathlib import Path

import pytest
from typer.testing import CliRunner

from rigctl.analysis.output import MANIFEST
from tests.conftest import run_cli

from . import _synth as S


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    return S.two_runs(tmp_path_factory.mktemp("output"))


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def _leftovers(parent: Path) -> list[str]:
    return [p.name for p in parent.iterdir() if ".partial-" in p.name or ".replaced-" in p.name]


def test_another_runs_analysis_is_replaced_only_with_force(two_runs):
    d, a, b = two_runs
    out = d / "shared.analysis"
    res = run_cli("analyze", a, "--out", out, "--no-model")
    assert res.returncode == 0, res.stderr
    manifest = json.loads((out / MANIFEST).read_text())
    assert manifest["complete"] is True and manifest["runs"][0]["name"] == "a.mcap"
    assert set(manifest["files"]) <= {p.name for p in out.iterdir()}
    before = _snapshot(out)

    res = run_cli("analyze", b, "--out", out, "--no-model")
    assert res.returncode == 2
    assert res.stderr.startswith("error:") and "a.mcap" in res.stderr and "--force" in res.stderr
    assert _snapshot(out) == before  # untouched

    # (without figures from here: a's analysis above has them; what is replaced is the folder)
    res = run_cli("analyze", b, "--out", out, "--no-model", "--force", "--no-figures")
    assert res.returncode == 0, res.stderr
    assert json.loads((out / MANIFEST).read_text())["runs"][0]["name"] == "b.mcap"
    # the same run again: its earlier analysis is simply replaced
    res = run_cli("analyze", b, "--out", out, "--no-model", "--no-figures")
    assert res.returncode == 0, res.stderr
    assert _leftovers(d) == []


def test_a_folder_rigctl_did_not_write_is_never_replaced(two_runs, tmp_path):
    _, a, _ = two_runs
    out = tmp_path / "thesis"
    out.mkdir()
    (out / "chapter3.tex").write_text("keep me\n")
    res = run_cli("analyze", a, "--out", out, "--no-model", "--force")
    assert res.returncode == 2
    assert "not a folder rigctl wrote" in res.stderr
    assert [p.name for p in out.iterdir()] == ["chapter3.tex"]
    assert (out / "chapter3.tex").read_text() == "keep me\n"


def _invoke(args: list[str]):
    """``rigctl ARGS`` in this process (so a fault can be injected), on a wide terminal."""
    from rigctl.cli import app, err_console

    wrap = err_console.soft_wrap
    err_console.soft_wrap = True  # a line is a line, as on a terminal wider than the message
    try:
        return CliRunner().invoke(app, [str(a) for a in args])
    finally:
        err_console.soft_wrap = wrap


def test_ctrl_c_while_writing_leaves_nothing_that_looks_complete(two_runs, tmp_path, monkeypatch):
    _, a, _ = two_runs
    import rigctl.analysis.plots.analysis as plots

    def interrupted(*_args, **_kw):
        raise KeyboardInterrupt

    monkeypatch.setattr(plots, "loops", interrupted)
    out = tmp_path / "a.analysis"
    res = _invoke(["analyze", a, "--out", out, "--no-model"])
    assert res.exit_code == 130
    assert not out.exists()
    assert _leftovers(tmp_path) == []


def test_ctrl_c_while_replacing_keeps_the_earlier_analysis(two_runs, tmp_path, monkeypatch):
    _, a, _ = two_runs
    out = tmp_path / "a.analysis"
    # without figures: what is kept or replaced is the folder, whatever files it holds (the
    # figures are interrupted in the test above)
    assert _invoke(["analyze", a, "--out", out, "--no-model", "--no-figures"]).exit_code == 0
    before = _snapshot(out)
    import rigctl.analysis.report as report

    def interrupted(*_args, **_kw):
        raise KeyboardInterrupt

    monkeypatch.setattr(report, "write_report", interrupted)
    res = _invoke(["analyze", a, "--out", out, "--no-model", "--no-figures"])
    assert res.exit_code == 130
    assert _snapshot(out) == before
    assert _leftovers(tmp_path) == []


@pytest.mark.parametrize(("errno_name", "code"), [("ENOSPC", 3), ("EROFS", 2), ("EACCES", 2)])
def test_a_write_error_is_one_line_and_keeps_nothing(
    two_runs, tmp_path, monkeypatch, errno_name, code
):
    import errno

    _, a, _ = two_runs
    import rigctl.analysis.report as report

    def failing(*_args, **_kw):
        number = getattr(errno, errno_name)
        raise OSError(number, os.strerror(number), str(tmp_path / "x.csv"))

    monkeypatch.setattr(report, "write_tables", failing)
    out = tmp_path / "a.analysis"
    res = _invoke(["analyze", a, "--out", out, "--no-model"])
    assert res.exit_code == code, res.output
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:"), res.output
    assert os.strerror(getattr(errno, errno_name)) in lines[0]
    assert not out.exists() and _leftovers(tmp_path) == []


@contextmanager
def _tmpfs(path: Path, *options: str):
    """A small tmpfs at ``path`` (skipped where mounting is not allowed)."""
    path.mkdir()
    opts = ",".join(options)
    res = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", opts, "tmpfs", str(path)], capture_output=True
    )
    if res.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {res.stderr.decode().strip()}")
    try:
        yield path
    finally:
        subprocess.run(["umount", str(path)], capture_output=True)


def test_a_full_disk_is_exit_3_in_one_line(two_runs, tmp_path):
    _, a, _ = two_runs
    with _tmpfs(tmp_path / "small", "size=256k") as disk:
        out = disk / "a.analysis"
        res = run_cli("analyze", a, "--out", out, "--no-model", columns=400)
        assert res.returncode == 3, res.stderr
        lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
        assert len(lines) == 1 and "No space left on device" in lines[0], res.stderr
        assert "Traceback" not in res.stderr
        assert list(disk.iterdir()) == []  # nothing half-written left on the disk


def test_compare_into_a_read_only_folder_is_exit_2_in_one_line(two_runs, tmp_path):
    _, a, b = two_runs
    with _tmpfs(tmp_path / "ro", "size=1m", "ro") as disk:
        res = run_cli("compare", a, b, "--out", disk / "cmp", columns=400)
        assert res.returncode == 2, res.stderr
        lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
        assert len(lines) == 1 and "Read-only file system" in lines[0], res.stderr
        assert ".partial" not in lines[0]  # the folder the user named, not the temporary one
        assert "Traceback" not in res.stderr

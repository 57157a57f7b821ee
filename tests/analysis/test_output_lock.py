"""One analysis folder, one writer: while a rigctl writes an ``--out`` folder (or identify's
parameter file), a second one is refused at once, naming the folder, and nothing of the first
is lost or mixed (``rigctl.analysis.output.claim``).

The first writer is a real process holding the folder's lock (as ``rigctl analyze`` does from
its start until the folder is in place); the second is the CLI as a user runs it.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from rigctl.analysis.output import MANIFEST, RunIdentity, write_folder
from rigctl.errors import AnalysisError
from tests.conftest import run_cli

from . import _synth as S

#: a process that holds ``claim(OUT)`` until its stdin closes
_HOLDER = """
import sys
from pathlib import Path
from rigctl.analysis.output import claim
with claim(Path(sys.argv[1])):
    print("held", flush=True)
    sys.stdin.read()
"""


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    return S.two_runs(tmp_path_factory.mktemp("lock"))


def _hold(out: Path) -> subprocess.Popen[str]:
    p = subprocess.Popen(
        [sys.executable, "-c", _HOLDER, str(out)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        cwd=Path(__file__).resolve().parents[2],
    )
    assert p.stdout is not None and p.stdout.readline().strip() == "held"
    return p


def _release(p: subprocess.Popen[str]) -> None:
    p.communicate(timeout=30)


def test_a_second_writer_is_refused_while_the_first_writes(two_runs, tmp_path):
    _, a, b = two_runs
    out = tmp_path / "shared"
    holder = _hold(out)
    try:
        for cmd in (
            ("analyze", b, "--out", out, "--no-model", "--no-figures"),
            ("compare", a, b, "--out", out, "--no-model", "--no-figures"),
        ):
            res = run_cli(*cmd, columns=400)
            assert res.returncode == 2, res.stderr
            (line,) = res.stderr.strip().splitlines()  # one line, no traceback
            assert str(out) in line and "another rigctl (process" in line
            assert "nothing was written" in line and "wait until it has finished" in line
            assert not out.exists()
    finally:
        _release(holder)
    # released (and its lock file gone): the folder is free again
    assert not any(p.name.endswith(".lock") for p in tmp_path.iterdir())
    res = run_cli("analyze", b, "--out", out, "--no-model", "--no-figures")
    assert res.returncode == 0, res.stderr
    assert not any(p.name.endswith(".lock") for p in tmp_path.iterdir())


def test_identify_into_a_parameter_file_being_written_is_refused(two_runs, tmp_path):
    _, a, _ = two_runs
    out = tmp_path / "strut.toml"
    holder = _hold(out)
    try:
        res = run_cli("identify", a, "--out", out, columns=400)
    finally:
        _release(holder)
    assert res.returncode == 2, res.stderr
    assert str(out) in res.stderr and "another rigctl (process" in res.stderr
    assert "strut.identify/" in res.stderr
    assert not out.exists()


def test_a_folder_filled_after_the_check_is_not_replaced(two_runs, tmp_path):
    # the second half of the race: a writer that passed check_destination before another
    # filled the folder checks again under the lock when it writes
    _, a, b = two_runs
    out = tmp_path / "shared"
    res = run_cli("analyze", a, "--out", out, "--no-model", "--no-figures")
    assert res.returncode == 0, res.stderr
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def write(tmp: Path) -> dict[str, Path]:
        (tmp / "x.csv").write_text("b\n")
        return {"x": tmp / "x.csv"}

    with pytest.raises(AnalysisError, match=r"holds the analysis of a\.mcap"):
        write_folder(out, [RunIdentity.of(b)], "analysis", write)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert json.loads((out / MANIFEST).read_text())["runs"][0]["name"] == "a.mcap"

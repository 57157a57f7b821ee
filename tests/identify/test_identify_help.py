"""`rigctl identify --help` names its run arguments as the other commands do: RUN.mcap, a
path each, never the Python annotation (``<list[Path]>``)."""

from __future__ import annotations

from tests.conftest import run_cli


def test_help_names_the_runs_like_the_other_commands():
    result = run_cli("identify", "--help", columns=100)
    assert result.returncode == 0, result.stderr
    text = result.stdout
    assert "list[" not in text and "Path]" not in text
    assert "identify [OPTIONS] {RUN.mcap}..." in text
    row = next(line for line in text.splitlines() if "Recorded runs (.mcap)" in line)
    assert row.split()[1:4] == ["*", "RUN.mcap", "<path>..."], row
    # a single run argument elsewhere reads the same: a metavar, then <path>
    simulate = run_cli("model", "simulate", "--help", columns=100).stdout
    assert any(line.split()[1:4] == ["*", "INPUT.csv", "<path>"] for line in simulate.splitlines())


def test_missing_runs_are_named_by_the_metavar(tmp_path):
    result = run_cli("identify", "--out", tmp_path / "p.toml")
    assert result.returncode == 2
    assert "Missing argument 'RUN.mcap'" in result.stderr

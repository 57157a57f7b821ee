"""`rigctl analyze --read blocks|whole|auto`: a run read in blocks gives, byte for byte, the
tables and the report of the same run read whole (the truth: the whole read, as `rigctl
analyze` has always done it), a read in blocks is said with its reason, and what a run read in
blocks cannot give is refused or said."""

from __future__ import annotations

import filecmp
import re
from pathlib import Path

import pytest

from tests.conftest import run_cli

SAMPLE_RUNS = Path(__file__).resolve().parents[2] / "sample_runs"
RUNS = sorted(SAMPLE_RUNS.glob("*.mcap"))


def _report_text(path: Path) -> str:
    """report.html without the time it was written."""
    return re.sub(r"written \d{4}-\d\d-\d\d \d\d:\d\d UTC", "", path.read_text())


@pytest.mark.parametrize("run", RUNS, ids=lambda p: p.stem)
def test_a_run_read_in_blocks_gives_the_tables_and_report_of_the_whole_read(run, tmp_path):
    whole = run_cli("analyze", run, "--out", tmp_path / "whole", "--no-figures", "--read", "whole")
    assert whole.returncode == 0, whole.stderr
    blocks = run_cli(
        "analyze", run, "--out", tmp_path / "blocks", "--no-figures", "--read", "blocks"
    )
    assert blocks.returncode == 0, blocks.stderr
    assert "read in blocks" not in whole.stderr
    assert f"{run.name}: read in blocks (--read blocks;" in " ".join(blocks.stderr.split())
    tables = sorted(p.name for p in (tmp_path / "whole").glob("*.csv"))
    assert "spring.csv" in tables and "findings.csv" in tables
    assert sorted(p.name for p in (tmp_path / "blocks").glob("*.csv")) == tables
    _same, mismatch, errors = filecmp.cmpfiles(
        tmp_path / "whole", tmp_path / "blocks", tables, shallow=False
    )
    assert not mismatch and not errors
    assert _report_text(tmp_path / "blocks" / "report.html") == _report_text(
        tmp_path / "whole" / "report.html"
    )
    # the terminal summary too, up to the folder it names
    assert blocks.stdout.split("wrote ")[0] == whole.stdout.split("wrote ")[0]


def test_auto_reads_in_blocks_over_the_budget_and_says_why(tmp_path):
    run = SAMPLE_RUNS / "20261216T190053Z-spring-short.mcap"
    need_gb = run.stat().st_size * 5.5 / 1e9  # --help: about 5.5x the file's size
    assert 0.001 < need_gb < 2
    out = run_cli("analyze", run, "--out", tmp_path / "a", "--no-figures",
                  "--memory-budget-gb", "0.001")  # fmt: skip
    assert out.returncode == 0, out.stderr
    said = " ".join(out.stderr.split())
    assert f"read in blocks (held whole it needs about {need_gb:.3g} GB" in said
    assert "over the 0.001 GB budget" in said
    out = run_cli("analyze", run, "--out", tmp_path / "b", "--no-figures")
    assert out.returncode == 0, out.stderr
    assert "read in blocks" not in out.stderr  # within the 2 GB budget: whole, as before


def test_mat_of_a_run_read_in_blocks_is_refused_with_what_to_do(tmp_path):
    run = SAMPLE_RUNS / "20261216T190053Z-spring-short.mcap"
    out = run_cli("analyze", run, "--out", tmp_path / "m", "--read", "blocks", "--mat")
    assert out.returncode == 2
    said = " ".join(out.stderr.split())
    assert "--mat" in said and "cannot be appended to block by block" in said
    assert "rigctl export RUN --to mat" in said and "Traceback" not in said
    assert not (tmp_path / "m").exists()


@pytest.mark.parametrize("budget", ["0", "-1", "nan"])
def test_a_budget_that_is_not_positive_is_refused(tmp_path, budget):
    run = SAMPLE_RUNS / "20261216T190053Z-spring-short.mcap"
    out = run_cli("analyze", run, "--out", tmp_path / "x", "--memory-budget-gb", budget)
    assert out.returncode == 2
    assert "--memory-budget-gb" in out.stderr and "Traceback" not in out.stderr


def test_the_figures_of_a_run_read_in_blocks_say_the_loops_figure_is_left_out(tmp_path):
    run = SAMPLE_RUNS / "20261216T190120Z-damping-short.mcap"
    out = run_cli("analyze", run, "--out", tmp_path / "f", "--read", "blocks")
    assert out.returncode == 0, out.stderr
    drawn = {p.stem for p in (tmp_path / "f").glob("*.png")}
    assert {"overview", "fv_envelope", "spring", "residuals"} <= drawn
    assert "loops" not in drawn
    findings = (tmp_path / "f" / "findings.csv").read_text()
    assert "no force–displacement loops figure: the run was read in blocks" in findings

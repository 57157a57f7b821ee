"""`rigctl analyze --no-figures`: the same tables and report, without the figures, and said.

The truth is `rigctl analyze` of the same run with its figures: every table must be byte for
byte the same, the report the same sections, and only the figures missing; the report's title
and the last line of the output say the figures were left out.
"""

from __future__ import annotations

import re

import pytest

from tests.conftest import run_cli

from . import _synth as S


@pytest.fixture(scope="module")
def both(tmp_path_factory):
    d = tmp_path_factory.mktemp("figures")
    samples, segments = S.make_run([0.05, 0.3], stroke=0.04)
    run = S.write_mcap(samples, segments, d / "run.mcap")
    drawn = run_cli("analyze", run, "--out", d / "drawn", "--no-model")
    assert drawn.returncode == 0, drawn.stderr
    bare = run_cli("analyze", run, "--out", d / "bare", "--no-model", "--no-figures")
    assert bare.returncode == 0, bare.stderr
    return d / "drawn", d / "bare", drawn, bare


def test_the_tables_are_the_same_and_only_the_figures_are_missing(both):
    drawn, bare, _, _ = both
    figures = sorted(p.name for p in drawn.glob("*.png"))
    assert len(figures) >= 5
    assert not list(bare.glob("*.png")) and not list(bare.glob("*.svg"))
    csvs = sorted(p.name for p in drawn.glob("*.csv"))
    assert csvs and csvs == sorted(p.name for p in bare.glob("*.csv"))
    for name in csvs:
        assert (bare / name).read_bytes() == (drawn / name).read_bytes(), name
    assert sorted(p.name for p in bare.iterdir()) == sorted(
        p.name for p in drawn.iterdir() if p.name not in figures
    )


def test_the_report_and_the_output_say_the_figures_were_left_out(both):
    drawn, bare, with_figures, without = both
    page, full = (bare / "report.html").read_text(), (drawn / "report.html").read_text()
    assert "data:image/png;base64," in full and "data:image/" not in page
    assert "(figures left out)" in page and "(figures left out)" not in full
    # the same sections, in the same order
    headings = re.compile(r"<h2[^>]*>(.*?)</h2>")
    assert headings.findall(page) == headings.findall(full)
    assert " ".join(without.stdout.split()).endswith("; figures left out (--no-figures)")
    assert "left out" not in with_figures.stdout
    # the same summary tables, up to the line that names the folder
    assert without.stdout.split("wrote ")[0] == with_figures.stdout.split("wrote ")[0]

"""`rigctl compare --no-figures`: the same tables and report, without the figures, and said.

As for `rigctl analyze --no-figures`, the truth is `rigctl compare` of the same runs with its
figures: every table byte for byte the same, the report the same sections, only the figures
missing; the report's title and the last line of the output say they were left out.
"""

from __future__ import annotations

import re

import pytest

from tests.conftest import run_cli

from . import _synth as S

META = {"rig": {"daq_rate_Hz": f"{S.RATE_HZ:g}", "piston_area_m2": f"{S.AREA_M2:.9g}"}}


@pytest.fixture(scope="module")
def both(tmp_path_factory):
    d = tmp_path_factory.mktemp("compare_figures")
    a_s, seg = S.make_run([0.05, 0.3], stroke=0.04, seed=1)
    b_s, _ = S.make_run([0.05, 0.3], stroke=0.04, seed=2)
    a = S.write_mcap(a_s, seg, d / "a.mcap", META)
    b = S.write_mcap(b_s, seg, d / "b.mcap", META)
    drawn = run_cli("compare", a, b, "--out", d / "drawn")
    assert drawn.returncode == 0, drawn.stderr
    bare = run_cli("compare", a, b, "--out", d / "bare", "--no-figures")
    assert bare.returncode == 0, bare.stderr
    return d / "drawn", d / "bare", drawn, bare


def test_the_tables_are_the_same_and_only_the_figures_are_missing(both):
    drawn, bare, _, _ = both
    figures = sorted(p.name for p in drawn.glob("*.png"))
    assert figures == [
        "compare_fv.png", "compare_fv_diff.png", "compare_spring.png", "compare_spring_diff.png"
    ]  # fmt: skip
    assert not list(bare.glob("*.png")) and not list(bare.glob("*.svg"))
    csvs = sorted(p.name for p in drawn.glob("*.csv"))
    assert "compare_fv.csv" in csvs and csvs == sorted(p.name for p in bare.glob("*.csv"))
    for name in csvs:
        assert (bare / name).read_bytes() == (drawn / name).read_bytes(), name
    assert sorted(p.name for p in bare.iterdir()) == sorted(
        p.name for p in drawn.iterdir() if p.name not in figures
    )


def test_the_report_and_the_output_say_the_figures_were_left_out(both):
    drawn, bare, with_figures, without = both
    page, full = (bare / "compare.html").read_text(), (drawn / "compare.html").read_text()
    assert "data:image/png;base64," in full and "data:image/" not in page
    assert "<h1>Comparison of runs (figures left out)</h1>" in page
    assert "<title>rigctl compare (figures left out)</title>" in page
    assert "(figures left out)" not in full
    headings = re.compile(r"<h2[^>]*>(.*?)</h2>")
    assert headings.findall(page) == headings.findall(full)
    assert " ".join(without.stdout.split()).endswith("; figures left out (--no-figures)")
    assert "left out (--no-figures)" not in with_figures.stdout
    # the same terminal tables, up to the line that names the folder
    assert without.stdout.split("wrote ")[0] == with_figures.stdout.split("wrote ")[0]


def test_the_option_reads_as_in_analyze():
    """The same option and the same --no-figures meaning; only what the figures cost differs
    (most of an analysis, about a quarter of a comparison)."""

    def option_help(command: str) -> str:
        out = run_cli(command, "--help", columns=200).stdout
        text = " ".join(out.replace("│", " ").split())  # the table's borders out
        start = text.index("--figures --no-figures")
        return text[text.index("--no-figures:", start) : text.index("left out.", start)]

    assert option_help("compare") == option_help("analyze")
    assert "tables and the report only" in option_help("compare")

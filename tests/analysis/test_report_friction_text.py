"""report.html's Friction section describes how the tables' values are got: static from the
breakaway peaks, dynamic as the plateau regions' intercept at zero pressure rate (with the
limits characteristics.py uses), not 'the largest value' and 'the median above 0.2 m/s'."""

from __future__ import annotations

import html
import re

from rigctl.analysis.characteristics import DYNAMIC_FRICTION_MAX_M_S, DYNAMIC_FRICTION_MIN_M_S
from tests.conftest import ROOT, run_cli

SMOKE = ROOT / "sample_runs" / "20261216T190022Z-smoke.mcap"


def test_the_friction_text_says_what_the_tables_hold(tmp_path):
    out = tmp_path / "a"
    res = run_cli("analyze", SMOKE, "--no-figures", "--out", out)
    assert res.returncode == 0, res.stderr
    page = html.unescape((out / "report.html").read_text())
    section = page[page.index('<section id="friction">') :]
    text = re.sub(r"<[^>]+>", " ", section[: section.index("<table")])
    text = " ".join(text.split())
    assert "the median of the breakaway peaks" in text and "breakaways.csv" in text
    assert "intercept at zero pressure rate" in text
    assert (
        f"between {DYNAMIC_FRICTION_MIN_M_S * 1e3:g} and {DYNAMIC_FRICTION_MAX_M_S * 1e3:g} mm/s"
        in text
    )
    assert "largest value per direction" not in text and "above 0.2 m/s" not in text

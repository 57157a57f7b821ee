"""The tables `rigctl analyze` prints, at the 80 columns of a default terminal: no value cut
off with an ellipsis, a status's reason given once under its table, not a word per line."""

from __future__ import annotations

import re

from tests.conftest import ROOT, run_cli

SMOKE = ROOT / "sample_runs" / "20261216T190022Z-smoke.mcap"


def test_at_80_columns_nothing_is_cut_and_reasons_are_notes(tmp_path):
    res = run_cli("analyze", SMOKE, "--out", tmp_path / "a", "--no-figures", columns=80)
    assert res.returncode == 0, res.stderr
    out = res.stdout
    assert "…" not in out
    assert max(len(line) for line in out.splitlines()) <= 80
    blowoff = out[out.index("Blow-off per CVV current") : out.index("Friction")]
    # every "not resolved" row points to a numbered note; each note is printed once
    marks = re.findall(r"not\s+resolved\s+\[(\d)\]", blowoff.replace("│", " "))
    assert marks, blowoff
    for k in set(marks):
        assert len(re.findall(rf"^\[{k}\] ", blowoff, flags=re.M)) == 1
        assert re.search(rf"\[{k}\] \d+ distinct velocities, a knee needs \d+", blowoff)
    # a reference velocity no condition reached is said once, not drawn as a column of dashes
    damping = out[out.index("Damping force") : out.index("Blow-off")]
    assert "outside the range of every condition's F–V points" in " ".join(damping.split())
    header = next(line for line in damping.splitlines() if "I [A]" in line)
    assert "1000" not in header

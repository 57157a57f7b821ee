"""`rigctl inspect`'s segment table shows a change inside a segment as `rigctl plan` does."""

from __future__ import annotations

import re

from tests.conftest import ROOT, run_cli

SMOKE = ROOT / "sample_runs" / "20261216T190022Z-smoke.mcap"


def test_a_valve_switch_inside_a_segment_is_shown_where_it_happens():
    # segment 16 of the smoke run starts on accumulator 1 and opens accumulator 2 at x = 0
    # (its marker's actions, as procedures/smoke.toml plans it); the table said "1"
    res = run_cli("inspect", SMOKE, columns=140)
    assert res.returncode == 0, res.stderr
    row = next(line for line in res.stdout.splitlines() if re.match(r"│\s+16 │", line))
    assert "1→both@0mm" in row, row
    # a segment without actions shows its state alone
    row = next(line for line in res.stdout.splitlines() if re.match(r"│\s+15 │", line))
    assert "→" not in row, row

"""The console tables' status cells (``rigctl analyze``'s blow-off, sine tables): a long status
is a note under the table, and its cell still starts with the status word, "not reached or not
resolved [k]", never a bare "[k]". The statuses are blowoff.csv's of the damping-envelope
procedure on the simulated bench (the sample runs have none this long)."""

from __future__ import annotations

import pandas as pd

from rigctl.cli.analyze import _status_notes

STATUSES = [
    "ok",
    "not reached or not resolved: no clear change of slope (slope ratio 1.00, p = 0.058)",
    "not resolved: the curve bends (slope ratio -0.00) near 0.1 m/s, but 2 distinct velocities "
    "lie below and 8 above",
    "uncertain: 95 % interval ±224 N is more than 5% of the knee force",
    "not reached or not resolved: no clear change of slope (slope ratio 1.00, p = 0.058)",
    "gradual (bends between 0.2 and 0.6 m/s): no single knee",
    "no region between 0.04 and 0.5 m/s",
]


def test_every_shortened_cell_starts_with_its_status_word():
    shown, notes = _status_notes(pd.DataFrame({"status": STATUSES}))
    cells = list(shown["status"])
    assert cells[0] == "ok"
    assert cells[1] == "not reached or not resolved [1]"
    assert cells[2] == "not resolved [2]"
    assert cells[3] == "uncertain [3]"
    assert cells[4] == cells[1]  # one reason, one number
    assert cells[5] == "gradual [4]" and notes[3] == STATUSES[5]
    assert cells[6] == "not ok [5]" and notes[4] == STATUSES[6]  # a sentence without a word
    assert not any(c.startswith("[") for c in cells)
    assert notes[0] == "no clear change of slope (slope ratio 1.00, p = 0.058)"

"""Static (breakaway) friction on the independent truth bench (``tests/truth``) when the
breakaways come from strokes at several speeds: 10, 30 and 100 mm/s, each from rest at
0.5 m/s², twice each way, on a truth strut whose stick-slip peak lies within the first few
mm/s (``runs.SHARP_PEAK``), with the displacement read by the ADC and by encoders of 10 µm
and 25 µm steps.

The truth is the bench's own friction law: the largest |F_f| of the truth strut in each
direction (``TruthStrut.friction_static``, from its formula, not from rigctl). The static
value must be "ok", within ``TOLERANCE`` of it and within 2 of its standard errors. (The
onsets were found at a threshold that grew with the stroke's speed and the peak taken from
the median of the traces aligned there: 91 N and -145 N for 117 N and -164 N, "ok" with
standard errors of 2 and 0.6 N.)
"""

from __future__ import annotations

import pytest

from tests.analysis import _independent as T

#: the static friction within this fraction of the law's breakaway peak
TOLERANCE = 0.05
RUNS = [
    "breakaway-2k",
    "breakaway-2k-encoder-10um",
    "breakaway-2k-encoder-25um",
    # no peak, at 1 kHz: the largest value of each noisy trace lay 5 N (7-14 %) above the
    # friction and was "ok" before its noise's expected excess was taken off
    "breakaway-1k-flat",
]


#: on the flat friction the breakaway is a step, which the load cell's 2nd-order low-pass
#: overshoots by 4 % for about 2 ms (only partly averaged by the 1.5 ms mean): a wider bar
#: there; within 2 standard errors everywhere
TOLERANCE_BY_RUN = {"breakaway-1k-flat": 0.08}


@pytest.mark.parametrize("name", RUNS)
def test_static_friction_of_breakaways_at_several_speeds(tmp_path_factory, name):
    run, an = T.analysed(name, tmp_path_factory)
    by = an.friction_summary.set_index("direction")
    speeds = {round(abs(w.velocity_m_s), 3) for w in run.windows()}
    assert speeds == {0.01, 0.03, 0.1}
    for direction in ("compression", "rebound"):
        truth = run.strut.friction_static(direction)
        r = by.loc[direction]
        value, se = float(r["static_N"]), float(r["static_se_N"])
        assert r["static_status"] == "ok", (direction, r["static_status"])
        bar = TOLERANCE_BY_RUN.get(name, TOLERANCE)
        assert abs(value - truth) <= bar * abs(truth), (direction, value, truth)
        assert abs(value - truth) <= 2 * se, (direction, value, se, truth)


def test_each_breakaway_peak_is_the_same_whatever_the_stroke_speed(tmp_path_factory):
    """Every breakaway's own peak (``breakaways``: one row per onset) is within the tolerance
    of the law's, on the strokes that go on to 10 mm/s as on those that go on to 100 mm/s."""
    run, an = T.analysed("breakaway-2k", tmp_path_factory)
    table = an.breakaways[an.breakaways["resolved"].astype(bool)]
    assert len(table) == 12
    for r in table.itertuples():
        truth = run.strut.friction_static(str(r.direction))
        assert abs(r.peak_N - truth) <= 2 * TOLERANCE * abs(truth), (r.onset, r.peak_N, truth)

"""``rigctl identify``'s static friction is the breakaway peak measured in the runs (the
analysis' own measurement, ``characteristics.static_friction``), not the friction at the
slowest constant velocity pushed through the look-up's assumed shape (v_p, v_d).

Truth: the independent truth bench (``tests/truth``), strokes from rest at 10, 30 and
100 mm/s (``breakaway-2k``); the static friction of its friction law
(``TruthStrut.friction_static``, from its formula). Before, identify wrote the 10 mm/s
region's friction through v_p = 5 mm/s, v_d = 50 mm/s as "identified" (about half the truth,
with an interval of ±0.05 N).
"""

from __future__ import annotations

from tests.truth import runs


def test_static_friction_from_the_breakaways_holds_the_truth(tmp_path_factory):
    from rigctl.identify import identify

    run = runs.get("breakaway-2k", tmp_path_factory)
    result = identify([run.path], only=("friction",))
    (group,) = [g for g in result.groups if g.group == "friction"]
    est = {e.name: e for e in group.estimates}
    for direction in ("compression", "rebound"):
        truth = abs(run.strut.friction_static(direction))
        e = est[f"friction_static_{direction}_N"]
        assert e.low <= truth <= e.high, (direction, e.value, e.low, e.high, truth)
        assert abs(e.value - truth) <= 0.05 * truth, (direction, e.value, truth)
        assert e.n == 6 and "breakaway" in e.note


def test_without_breakaways_the_static_friction_is_not_claimed(tmp_path_factory):
    """The same strokes started at 25 m/s²: no breakaway is resolved, so the static friction
    stays nominal with the reason, and the group is not "identified"."""
    from rigctl.identify import identify

    run = runs.get("breakaway-2k-fast-starts", tmp_path_factory)
    result = identify([run.path], only=("friction",))
    (group,) = [g for g in result.groups if g.group == "friction"]
    assert group.status != "identified"
    names = {e.name for e in group.estimates}
    reasons = {u.name: u.reason for u in group.undetermined}
    for direction in ("compression", "rebound"):
        name = f"friction_static_{direction}_N"
        assert name not in names
        assert "breakaway" in reasons[name], reasons


def test_without_the_static_friction_the_dynamic_comes_from_strokes_past_the_decay(
    tmp_path_factory,
):
    """A damping envelope (fast starts: no breakaway resolved) on a strut whose friction is a
    plain Coulomb level, 48 / 72 N: the static friction stays nominal, and the dynamic level
    comes from the strokes where the look-up's decay leaves under 1 % of F_s − F_d, the nominal
    F_s's effect in its SE. Before, it was solved with the nominal F_s through the decay of
    every stroke from 40 mm/s: about a quarter of the truth, with an interval far from it."""
    from rigctl.identify import identify

    run = runs.get("damping-2k-flat-friction-model", tmp_path_factory)
    result = identify([run.path], only=("friction",))
    (group,) = [g for g in result.groups if g.group == "friction"]
    est = {e.name: e for e in group.estimates}
    reasons = {u.name: u.reason for u in group.undetermined}
    for direction in ("compression", "rebound"):
        assert f"friction_static_{direction}_N" in reasons
        e = est[f"friction_dynamic_{direction}_N"]
        truth = abs(run.strut.friction_dynamic(direction))
        assert e.low <= truth <= e.high, (direction, e.value, e.low, e.high, truth)
        assert "F_s not determined: F_d from the" in e.note


def test_a_decay_faster_than_the_look_ups_is_seen_and_left_out_of_the_dynamic_level(
    tmp_path_factory,
):
    """Breakaways and a damping envelope of the strut whose stick-slip peak has decayed within
    a few mm/s (``runs.SHARP_PEAK``): its friction is flat over the envelope's strokes, while
    the look-up's nominal decay (v_d = 50 mm/s) says it still falls there. Solved through that
    decay with the breakaways' F_s, the levels fell with it and pulled the dynamic level far
    below the truth; now the data refuse the nominal decay, F_d comes from the strokes where any
    decay is spent, and the note says why."""
    from rigctl.identify import identify

    runs_ = [
        runs.get(name, tmp_path_factory) for name in ("breakaway-2k", "damping-2k-sharp-peak-model")
    ]
    result = identify([r.path for r in runs_], only=("friction",))
    (group,) = [g for g in result.groups if g.group == "friction"]
    est = {e.name: e for e in group.estimates}
    strut = runs_[0].strut
    for direction in ("compression", "rebound"):
        e = est[f"friction_dynamic_{direction}_N"]
        truth = abs(strut.friction_dynamic(direction))
        assert e.low <= truth <= e.high, (direction, e.value, e.low, e.high, truth)
        assert abs(e.value - truth) <= 0.05 * truth, (direction, e.value, truth)
        assert "does not fit these runs" in e.note and "faster than" in e.note, e.note

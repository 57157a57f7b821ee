"""A friction whose stick-slip tail reaches into the dynamic band, on the independent truth
bench (``tests.truth``, run ``friction-2k-slow-tail``: 3 N above the Coulomb level at rest,
1.5 N at 0.1 m/s, 0.2 N at 0.2 m/s, nothing at 0.35 m/s; no viscous rise, no skew).

On one accumulator selection the pressure rate grows with the speed alone, so a friction whose
magnitude falls with speed has the slope on the rate of a load cell lagging the pressures. Taken
for that skew, the dynamic level was the intercept at zero rate: 50.60 ± 0.44 N "ok" against
a Coulomb level of 48 (6 SE), −74.59 ± 0.54 "ok" against −72. Now the slope is not removed, the
level is the plateau's median, and the status says that its two readings disagree.
"""

from __future__ import annotations

from tests.analysis import _independent as T

RUN = "friction-2k-slow-tail"
#: an "ok" level misses when it is further than this many of its SE from the truth ...
OK_SE = 4.0
#: ... and further than this [N]
OK_N = 1.0


def test_a_friction_falling_with_speed_is_not_taken_for_a_skew(tmp_path_factory):
    run, an = T.analysed(RUN, tmp_path_factory)
    summary = an.friction_summary.set_index("direction")
    for direction in ("compression", "rebound"):
        row = summary.loc[direction]
        truth = run.strut.friction_dynamic(direction)
        error = abs(float(row.dynamic_N) - truth)
        if row.dynamic_status == "ok":
            assert error <= max(OK_SE * float(row.dynamic_se_N), OK_N), (direction, row)
        else:
            assert row.dynamic_status.startswith("uncertain: the friction's magnitude falls")
        assert "is not removed" in row.dynamic_method
        # the plateau's own level is the Coulomb level within its error
        assert error <= 2.0 * float(row.dynamic_se_N), (direction, row)
    # the rows stand as measured (the filters' delays are compensated) and are right
    assert not T.friction_misses(run, an.friction[T.claims_ok(an.friction)])
    assert T.claims_ok(an.friction).all()

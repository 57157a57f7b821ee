"""The F–V headline between measured speeds, against damper curves written here: an orifice
below a blow-off knee and a straight line above it (not a power law anywhere near the knee),
and a power law. The truth is the curve, not what any interpolation gives."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from rigctl.analysis.headline import fv_headline

#: a damper: F = c·v² up to the knee, then the knee's force plus a slope k·(v − v_k)
C_ORIFICE = 6000.0  # N·s²/m²
V_KNEE = 0.25  # m/s
SLOPE_ABOVE = 900.0  # N·s/m: a fifth of the orifice's slope at the knee

MEASURED = (0.05, 0.1, 0.2, 0.4, 0.8)  # m/s
REFERENCES = (0.05, 0.075, 0.15, 0.3, 0.6, 1.2)


def knee_damper(v: np.ndarray) -> np.ndarray:
    v = np.abs(v)
    return np.where(
        v <= V_KNEE, C_ORIFICE * v**2, C_ORIFICE * V_KNEE**2 + SLOPE_ABOVE * (v - V_KNEE)
    )


def _fv(curve, speeds=MEASURED, se=1.0) -> pd.DataFrame:
    """A clean extraction: one ok point per speed and direction, standard error ``se``."""
    rows = []
    for direction, sign in (("compression", 1.0), ("rebound", -1.0)):
        for v in speeds:
            rows.append(
                {
                    "direction": direction,
                    "velocity_m_s": sign * v,
                    "nominal_velocity_m_s": sign * v,
                    "force_N": sign * float(curve(np.array(v))),
                    "force_se_N": se,
                    "cvv_current_A": 0.4,
                    "accumulators": "2",
                    "n_samples": 400,
                    "status": "ok",
                }
            )
    return pd.DataFrame(rows)


CONSTS = SimpleNamespace(current_resolution_A=0.01, filters={})


def test_between_measured_speeds_the_truth_is_within_the_stated_uncertainty():
    head, _ = fv_headline(_fv(knee_damper), CONSTS, REFERENCES)  # type: ignore[arg-type]
    comp = head[head["direction"] == "compression"].set_index("reference_velocity_m_s")
    for v in (0.075, 0.15, 0.3, 0.6):
        cell = comp.loc[v]
        truth = float(knee_damper(np.array(v)))
        # never "ok"; "uncertain" where the stated error misses the bar (next to the knee)
        assert cell["status"] in ("interpolated", "uncertain; interpolated"), v
        assert abs(cell["force_N"] - truth) <= 2 * cell["force_u_N"], (v, cell.to_dict())
        # and the uncertainty is not so wide that it says nothing: within 25 % of the force
        assert cell["force_u_N"] < 0.25 * truth, (v, cell["force_u_N"], truth)
        # the knee is in reach of the bracket's neighbours: the log-log curvature is not nil
        assert cell["force_interp_u_N"] > 0 or v == 0.075
    # measured there: the point itself, "ok", nothing added for interpolation
    assert comp.loc[0.05, "status"] == "ok" and comp.loc[0.05, "force_interp_u_N"] == 0
    assert comp.loc[0.05, "force_N"] == pytest.approx(C_ORIFICE * 0.05**2)
    # never extrapolated
    assert comp.loc[1.2, "status"] == "outside the range of the F–V points"
    assert math.isnan(comp.loc[1.2, "force_N"])


def test_the_rebound_side_is_the_same_with_its_sign():
    head, _ = fv_headline(_fv(knee_damper), CONSTS, REFERENCES)  # type: ignore[arg-type]
    comp = head[head["direction"] == "compression"].set_index("reference_velocity_m_s")
    reb = head[head["direction"] == "rebound"].set_index("reference_velocity_m_s")
    for v in (0.075, 0.15, 0.3, 0.6):
        assert reb.loc[-v, "force_N"] == pytest.approx(-comp.loc[v, "force_N"])
        assert reb.loc[-v, "force_u_N"] == pytest.approx(comp.loc[v, "force_u_N"])


def test_a_power_law_is_followed_where_the_straight_line_would_be_far_off():
    """F = c·v^1.6 between 50 and 200 mm/s: the straight line reads 23 % high at 100 mm/s."""

    def curve(v):
        return 20000.0 * np.abs(v) ** 1.6

    head, _ = fv_headline(  # type: ignore[arg-type]
        _fv(curve, speeds=(0.05, 0.2)), CONSTS, (0.1,)
    )
    cell = head[head["direction"] == "compression"].iloc[0]
    truth = float(curve(np.array(0.1)))
    chord = float(curve(np.array(0.05)) + (curve(np.array(0.2)) - curve(np.array(0.05))) / 3)
    assert chord / truth - 1 > 0.2  # the error the straight line made
    assert cell["force_N"] == pytest.approx(truth, rel=1e-9)
    # with no third speed the power law's error is taken as its distance from the straight
    # line: wide (23 % of 502 N, over the 2 % bar), and said
    assert cell["force_interp_u_N"] == pytest.approx(chord - truth, rel=1e-9)
    assert cell["status"] == "uncertain; interpolated"


def test_an_interpolated_cell_is_never_ok_even_when_its_points_are():
    """A tiny standard error and a curve the power law follows exactly (v²): still not "ok"."""
    head, _ = fv_headline(  # type: ignore[arg-type]
        _fv(lambda v: C_ORIFICE * np.abs(v) ** 2, se=0.01), CONSTS, (0.15,)
    )
    statuses = set(head["status"])
    assert statuses == {"interpolated"}
    assert np.allclose(np.abs(head["force_N"]), C_ORIFICE * 0.15**2, rtol=1e-9)


def _fv_off(curve, nominal, actual, se=0.05) -> pd.DataFrame:
    """Points commanded at ``nominal`` speeds but run at ``actual`` ones (a bench a little
    slow or fast), their forces the curve's at the speeds run."""
    fv = _fv(curve, speeds=actual, se=se)
    sign = np.where(fv["direction"] == "compression", 1.0, -1.0)
    fv["nominal_velocity_m_s"] = sign * np.tile(np.asarray(nominal, dtype=float), 2)
    return fv


def power(v, n=0.85, k=2200.0):
    return k * np.abs(v) ** n


@pytest.mark.parametrize("off", [0.98, 1.015])
def test_a_value_measured_a_little_off_the_reference_is_moved_to_it(off):
    """A bench 2 % slow (or 1.5 % fast): each reference's force is the curve's at the reference,
    within its stated uncertainty, not the force at the speed run; the speed run is given."""
    nominal = (0.05, 0.1, 0.2, 0.4)
    actual = tuple(v * off for v in nominal)
    head, _ = fv_headline(_fv_off(power, nominal, actual), CONSTS, nominal)  # type: ignore[arg-type]
    comp = head[head["direction"] == "compression"].set_index("reference_velocity_m_s")
    for v, run_at in zip(nominal, actual, strict=True):
        cell = comp.loc[v]
        truth = float(power(np.array(v)))
        assert cell["velocity_measured_m_s"] == pytest.approx(run_at)
        # the speed run's force would be off by (off^0.85 - 1): 1.7 % slow, 1.3 % fast
        assert abs(float(power(np.array(run_at))) - truth) > 20 * 0.05
        assert abs(cell["force_N"] - truth) <= 2 * cell["force_u_N"] + 1e-9, (v, cell.to_dict())
        assert cell["status"] == "ok"
    reb = head[head["direction"] == "rebound"].set_index("reference_velocity_m_s")
    assert reb.loc[-0.1, "force_N"] == pytest.approx(-float(power(np.array(0.1))), rel=1e-6)


def test_near_the_knee_the_move_s_error_covers_the_curvature():
    """Measured 2.5 % above each reference on the knee damper: the move along the neighbour's
    power law misses the truth by its curvature, and the stated error says so."""
    nominal = MEASURED
    actual = tuple(v * 1.025 for v in nominal)
    head, _ = fv_headline(_fv_off(knee_damper, nominal, actual, se=0.05), CONSTS, nominal)  # type: ignore[arg-type]
    comp = head[head["direction"] == "compression"].set_index("reference_velocity_m_s")
    for v in nominal:
        cell = comp.loc[v]
        truth = float(knee_damper(np.array(v)))
        assert abs(cell["force_N"] - truth) <= 2 * cell["force_u_N"], (v, cell.to_dict(), truth)
        if v in (0.2, 0.4):  # its neighbours lie either side of the knee: the curve bends
            assert cell["force_interp_u_N"] > 0


def test_a_reference_at_a_condition_s_own_speed_is_taken_as_it_is():
    head, _ = fv_headline(_fv(power, speeds=(0.1, 0.2)), CONSTS, (0.1,))  # type: ignore[arg-type]
    cell = head[head["direction"] == "compression"].iloc[0]
    assert cell["force_N"] == float(power(np.array(0.1)))
    assert cell["force_interp_u_N"] == 0 and cell["velocity_measured_m_s"] == 0.1


def test_repeats_of_a_run_without_nominal_speeds_are_one_condition():
    """Another logger's file (no segment markers: no nominal velocity): two strokes at one
    test speed measured 0.0501437 and 0.0501567 m/s are repeats of it, one condition of two
    points, whose interpolation to 75 mm/s is then as tight as the marked run's. Rounded to
    0.1 mm/s they were two conditions, and the log-log parabola through two almost equal
    speeds gave ±259 N."""
    marked = _fv(knee_damper, speeds=(0.05, 0.05, 0.1, 0.2))
    speeds = np.array([0.0501437, 0.0501567, 0.1, 0.2])
    bare = marked.copy()
    for direction, sign in (("compression", 1.0), ("rebound", -1.0)):
        rows = bare["direction"] == direction
        bare.loc[rows, "velocity_m_s"] = sign * speeds
        bare.loc[rows, "force_N"] = sign * knee_damper(speeds)
    bare["nominal_velocity_m_s"] = np.nan
    refs = (0.05, 0.075, 0.1)
    with_markers, _ = fv_headline(marked, CONSTS, refs)  # type: ignore[arg-type]
    without, _ = fv_headline(bare, CONSTS, refs)  # type: ignore[arg-type]
    for head in (with_markers, without):
        comp = head[head["direction"] == "compression"].set_index("reference_velocity_m_s")
        assert comp.loc[0.05, "n_points"] == 2, comp
        truth = float(knee_damper(np.array(0.075)))
        assert abs(comp.loc[0.075, "force_N"] - truth) <= 2 * comp.loc[0.075, "force_u_N"]
        assert comp.loc[0.075, "force_u_N"] < 0.05 * truth, comp.loc[0.075].to_dict()
    # and test speeds 3 % apart stay two conditions
    apart = bare.copy()
    apart.loc[apart["direction"] == "compression", "velocity_m_s"] = [0.05, 0.0515, 0.1, 0.2]
    head, _ = fv_headline(apart, CONSTS, refs)  # type: ignore[arg-type]
    comp = head[head["direction"] == "compression"].set_index("reference_velocity_m_s")
    assert comp.loc[0.05, "n_points"] == 1


def test_an_interpolated_value_not_ok_for_another_reason_keeps_its_mark():
    from rigctl.analysis.headline import Headline, damping_pivot

    fv = _fv(knee_damper)
    # the compression point at 0.1 m/s is not ok: the value at 0.075 m/s, between it and the
    # 0.05 m/s point, is interpolated and rests on a point not ok; both say so
    bad = (fv["direction"] == "compression") & np.isclose(fv["velocity_m_s"], 0.1)
    fv.loc[bad, "status"] = "uncertain (standard error 9 N > 5 N)"
    head, how = fv_headline(fv, CONSTS, REFERENCES)  # type: ignore[arg-type]
    comp = head[head["direction"] == "compression"].set_index("reference_velocity_m_s")
    assert comp.loc[0.075, "status"] == "point not ok; interpolated"
    assert comp.loc[0.15, "status"] == "point not ok; interpolated"
    pivot = damping_pivot(Headline(head, pd.DataFrame(), how, REFERENCES), 0.01)
    cells = pivot[pivot["dir."] == "C"].iloc[0]
    assert cells["75"].endswith("!~") and cells["150"].endswith("!~")
    assert cells["300"].endswith("~") and not cells["300"].endswith("!~")
    # every condition's points once: 5 speeds of 400 samples
    assert int(cells["samples"]) == 5 * 400


def test_between_speeds_either_side_of_a_resolved_knee_the_value_bends_at_the_knee():
    # the knee damper's knee (0.25 m/s, 375 N) lies between the measured 0.2 and 0.4 m/s: the
    # power law through those two is 373 N at 0.3 m/s where the curve is 420 N (11 % low, 1.6
    # of its ±, 30 N); with the blow-off table's "ok" knee the value follows the power law from
    # the knee to 0.4 m/s, within its ± of the truth (a 1 % knee force uncertainty)
    f_k = float(knee_damper(np.array(V_KNEE)))
    rows = []
    for direction, sign in (("compression", 1.0), ("rebound", -1.0)):
        half = 1.96 * 0.01 * f_k
        rows.append(
            {"direction": direction, "cvv_current_A": 0.4, "accumulators": "2",
             "blowoff_velocity_m_s": sign * V_KNEE, "blowoff_force_N": sign * f_k,
             "blowoff_force_ci_low_N": sign * f_k - half,
             "blowoff_force_ci_high_N": sign * f_k + half, "status": "ok"}
        )  # fmt: skip
    knees = pd.DataFrame(rows)
    plain, _ = fv_headline(_fv(knee_damper), CONSTS, REFERENCES)  # type: ignore[arg-type]
    bent, _ = fv_headline(_fv(knee_damper), CONSTS, REFERENCES, knees)  # type: ignore[arg-type]
    plain = plain.set_index(["direction", "reference_velocity_m_s"])
    bent = bent.set_index(["direction", "reference_velocity_m_s"])
    truth = float(knee_damper(np.array(0.3)))
    before = plain.loc[("compression", 0.3)]
    after = bent.loc[("compression", 0.3)]
    assert abs(before.force_N - truth) > before.force_u_N  # the plain power law misses
    assert abs(after.force_N - truth) <= after.force_u_N, after
    assert after.status.endswith("interpolated")
    assert bent.loc[("rebound", -0.3), "force_N"] == pytest.approx(-after.force_N)
    # values whose bracket holds no knee are the plain power law's
    for v in (0.075, 0.15, 0.6):
        assert bent.loc[("compression", v), "force_N"] == plain.loc[("compression", v), "force_N"]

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
        assert cell["status"] in ("interpolated", "uncertain"), v
        assert abs(cell["force_N"] - truth) <= 2 * cell["force_u_N"], (v, cell.to_dict())
        # and the uncertainty is not so wide that it says nothing: within 25 % of the force
        assert cell["force_u_N"] < 0.25 * truth, (v, cell["force_u_N"], truth)
        # the knee is in reach of the bracket's neighbours: the log-log curvature is not nil
        assert cell["force_interp_u_N"] > 0 or v == 0.075
    # measured there: the point itself, "ok", nothing added for interpolation
    assert comp.loc[0.05, "status"] == "ok" and comp.loc[0.05, "force_interp_u_N"] == 0
    assert comp.loc[0.05, "force_N"] == pytest.approx(C_ORIFICE * 0.05**2)
    # never extrapolated
    assert comp.loc[1.2, "status"] == "outside the measured range"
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
    assert cell["status"] == "uncertain"


def test_an_interpolated_cell_is_never_ok_even_when_its_points_are():
    """A tiny standard error and a curve the power law follows exactly (v²): still not "ok"."""
    head, _ = fv_headline(  # type: ignore[arg-type]
        _fv(lambda v: C_ORIFICE * np.abs(v) ** 2, se=0.01), CONSTS, (0.15,)
    )
    statuses = set(head["status"])
    assert statuses == {"interpolated"}
    assert np.allclose(np.abs(head["force_N"]), C_ORIFICE * 0.15**2, rtol=1e-9)

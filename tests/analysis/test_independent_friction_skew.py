"""Per-region friction when the load cell and the strut pressure are not aligned in time, on
runs of the independent truth strut (``tests/truth``).

Friction is load cell − p_strut·A; a time shift δ between the two channels moves a region's
value by δ·A·dp_strut/dt, which grows with the region's pressure rate. The runs use
``runs.FLAT_FRICTION``, a Coulomb level with no Stribeck peak and no viscous rise (48 N
compression, 72 N rebound from rest), so the truth of every region is that level and the whole
rise with the rate is the skew:

* ``friction-2k-flat-skew``: the filters recorded, but the pressures read 0.6 ms late
  (``Artefacts.pressure_skew_s``), which no record states;
* ``friction-2k-flat-no-calibration``: no filters recorded; the pressures' 4th-order 200 Hz
  filter lags the load cell's 2nd-order 350 Hz one by 2.08 − 0.64 = 1.44 ms
  (``bench.butterworth_delay_s``);
* ``damping-2k-flat-two-speeds-no-calibration``: the same bench, two strokes each way: too few
  regions for a fit on the pressure rate.

Before the rows were judged by the summary's pressure-rate fit, the first run had every row
"ok", those at 0.05-0.35 m/s 1.1-8.9 N (8-23 SE) off; the second its rows up to 0.1 m/s (5.6 N,
29 SE off at 0.1 m/s: the 1 ms lag then assumed moved them by under 5 N); the third its
0.1 m/s rows (3.7 N, 9.5 SE off).
"""

from __future__ import annotations

import re

import numpy as np
import pandas as pd
import pytest

from rigctl.analysis.characteristics import (
    UNALIGNED_LAG_BOUND_S,
    friction_skew,
)
from tests.analysis import _independent as T
from tests.analysis._friction_rows import friction_table
from tests.truth import bench as B
from tests.truth import runs

#: the relative lag of the pressures behind the load cell when no filter is compensated [s]
UNCOMPENSATED_S = B.butterworth_delay_s(*B.FILTERS["p_strut"]) - B.butterworth_delay_s(
    *B.FILTERS["force"]
)
#: run -> the skew [s] the pressure-rate fit must find
SKEWED = {
    "friction-2k-flat-skew": runs.PRESSURE_SKEW_S,
    "friction-2k-flat-no-calibration": UNCOMPENSATED_S,
}
ALL = [*SKEWED, "damping-2k-flat-two-speeds-no-calibration"]
#: an "ok" row misses when it is further than this many of its SE from the truth ...
OK_SE = 4.0
#: ... and further than this [N] (the truth's own Coulomb level is exact)
OK_N = 0.5


def _truth(run, table: pd.DataFrame) -> np.ndarray:
    return np.asarray(run.strut.friction(table["velocity_m_s"].to_numpy(dtype=float)))


@pytest.mark.parametrize("name", ALL)
def test_no_region_row_is_ok_that_the_skew_moves_off_its_se(tmp_path_factory, name):
    run, an = T.analysed(name, tmp_path_factory)
    table = an.friction
    assert len(table) >= 4
    ok = T.claims_ok(table)
    err = table["friction_N"].to_numpy(dtype=float) - _truth(run, table)
    se = table["friction_se_N"].to_numpy(dtype=float)
    misses = [
        f"{v * 1e3:+.0f} mm/s: {e:+.2f} N ({e / s:+.1f} SE), ok"
        for v, e, s in zip(table["velocity_m_s"], err[ok], se[ok], strict=False)
        if abs(e) > OK_SE * s and abs(e) > OK_N
    ]
    assert not misses, misses
    # the premise: the skew moves the fast rows far beyond their SE
    fast = np.abs(table["velocity_m_s"].to_numpy(dtype=float)) >= 0.09
    assert (np.abs(err[fast]) > 8 * se[fast]).all()
    assert not ok[fast].any()


@pytest.mark.parametrize("name", list(SKEWED))
def test_rows_carry_their_value_at_zero_pressure_rate(tmp_path_factory, name):
    """Every row's ``friction_zero_rate_N`` holds the truth within 3 of its SE, and agrees with
    the summary's dynamic level (the intercept of the same fit); the demoted rows' statuses give
    the skew, which holds the bench's within 3 of its SE."""
    run, an = T.analysed(name, tmp_path_factory)
    table = an.friction
    zero = table["friction_zero_rate_N"].to_numpy(dtype=float)
    zero_se = table["friction_zero_rate_se_N"].to_numpy(dtype=float)
    assert np.isfinite(zero).all() and (zero_se > 0).all()
    z = (zero - _truth(run, table)) / zero_se
    assert (np.abs(z) <= 3.0).all(), z
    # what the skew moves each row by is the row less its zero-rate value
    moved = table["rate_error_N"].to_numpy(dtype=float)
    np.testing.assert_allclose(table["friction_N"].to_numpy(dtype=float) - moved, zero)
    summary = an.friction_summary.set_index("direction")
    for direction in ("compression", "rebound"):
        row = summary.loc[direction]
        assert row["dynamic_status"] == "ok"
        mine = table[table["direction"] == direction]
        fast = np.abs(mine["velocity_m_s"].to_numpy(dtype=float)) >= 0.04
        gap = mine["friction_zero_rate_N"].to_numpy(dtype=float)[fast] - row["dynamic_N"]
        allowed = 3 * np.hypot(
            mine["friction_zero_rate_se_N"].to_numpy(dtype=float)[fast], row["dynamic_se_N"]
        )
        assert (np.abs(gap) <= allowed).all(), (direction, gap, allowed)
        demoted = mine[~T.claims_ok(mine)]
        assert len(demoted) >= 4
        for status in demoted["status"]:
            m = re.search(r"timing skew of (-?\d+) ± (\d+) µs", str(status))
            assert m, status
            skew_us, se_us = float(m.group(1)), float(m.group(2))
            assert abs(skew_us - SKEWED[name] * 1e6) <= 3 * se_us, status
            assert "at zero pressure rate" in status
    said = [f.message for f in an.findings if f.topic == "friction"]
    assert any("finds a load-cell/pressure timing skew" in m for m in said), said


def test_unknown_delays_and_no_fit_assume_a_bound_and_say_so(tmp_path_factory):
    """Two strokes each way, no filters recorded: the fit on the rate is not determined, and
    the rows whose rate times ``UNALIGNED_LAG_BOUND_S`` exceeds their SE are not "ok"; the
    status names the assumed bound. The bench's own lag (1.44 ms) lies within it."""
    assert UNCOMPENSATED_S < UNALIGNED_LAG_BOUND_S
    _, an = T.analysed("damping-2k-flat-two-speeds-no-calibration", tmp_path_factory)
    table = an.friction
    assert len(table) == 4
    for status in table["status"]:
        assert status.startswith("uncertain: filter delays not compensated"), status
        assert f"up to {UNALIGNED_LAG_BOUND_S * 1e3:g} ms (assumed" in status
    assert table["friction_zero_rate_N"].isna().all()  # no fit: no value at zero rate


def _table(rates: np.ndarray, friction: np.ndarray, se: float) -> pd.DataFrame:
    v = np.linspace(0.1, 0.4, rates.size)
    return friction_table("compression", v, friction, rates, se_N=se)


def test_no_skew_found_with_delays_compensated_leaves_the_rows_ok():
    # 45 N flat, ±0.3 N of scatter written here, no skew: the slope is not significant and the
    # compensated run's rows keep their "ok" (and carry their zero-rate value all the same)
    rates = np.array([1e3, 6e3, 11e3, 16e3, 21e3])
    friction = 45.0 + np.array([0.3, -0.2, 0.1, -0.3, 0.2])
    out, findings = friction_skew(_table(rates, friction, 0.3), delays_compensated=True)
    assert (out["status"] == "ok").all()
    assert not findings
    assert np.isfinite(out["friction_zero_rate_N"]).all()
    # the same rows with no filters recorded: the fit bounds the skew to what the scatter
    # leaves possible (a few tens of µs), which moves the 21 kN/s row by more than its SE,
    # not the 1 kN/s one
    out, _ = friction_skew(_table(rates, friction, 0.3), delays_compensated=False)
    assert out["status"].iat[0] == "ok"
    last = out["status"].iat[-1]
    assert last.startswith("uncertain: filter delays not compensated; the pressure-rate fit")


@pytest.mark.parametrize("name", list(SKEWED))
def test_a_static_friction_a_lag_may_move_off_its_se_is_not_ok(tmp_path_factory, name):
    """A breakaway peak is load cell − p_strut·A where the damper's drop builds: a lag of the
    pressure moves it by δ·A·dp/dt at the peak (``breakaways.csv`` ``pressure_rate_N_s``).
    Without filters recorded (the 1.44 ms of the bench's filters not compensated) a static value
    the lag still possible may move by more than its SE is not "ok"; the level from rest is the
    Coulomb level (no Stribeck peak), and an "ok" static value lies within 3 SE of it."""
    run, an = T.analysed(name, tmp_path_factory)
    peaks = an.breakaways[an.breakaways["resolved"].astype(bool)]
    assert np.isfinite(peaks["pressure_rate_N_s"].to_numpy(dtype=float)).all()
    for r in an.friction_summary.itertuples():
        truth = float(
            run.strut.friction(np.array([1e-3 if r.direction == "compression" else -1e-3]))[0]
        )
        if r.static_status == "ok":
            assert abs(r.static_N - truth) <= 3 * r.static_se_N, (r.direction, r.static_N, truth)
        elif name == "friction-2k-flat-no-calibration":
            assert r.static_status.startswith("uncertain: filter delays not compensated"), r
    if name == "friction-2k-flat-no-calibration":
        lagged = an.friction_summary.set_index("direction").loc["rebound", "static_status"]
        m = re.search(r"may move the breakaway peaks by up to ([\d.]+) N", lagged)
        assert m is not None, lagged
        assert any(
            "static friction (breakaway peaks) is not 'ok'" in f.message for f in an.findings
        )
    else:  # the filters recorded: the rows' skew rule, not this one
        assert not any("breakaway peaks) is not 'ok'" in f.message for f in an.findings)

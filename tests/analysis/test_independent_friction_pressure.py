"""Seal friction that grows with the strut pressure, against a timing skew of the load cell
and the pressure, on runs of the independent truth strut (``tests/truth``).

Friction is load cell − p_strut·A. Across a sweep, a friction F0 + k·p_strut and a skew δ
(an error δ·A·dp_strut/dt) both rise with speed in compression; at one speed, the three CVV
currents of a damping sweep give three damping pressures at about one pressure rate, which
tells them apart. The runs (``runs.PRESSURE_FRICTION_VELOCITIES`` at 0, 0.75 and 1.5 A, on
accumulator 1, flat Coulomb friction 48 / 72 N):

* ``damping-2k-pressure-friction``: the friction grows by 4 N/MPa (compression) and 6 N/MPa
  (rebound) with p_strut (``runs.FRICTION_PRESSURE_N_PA``), no skew. Read as a skew before
  this fit, its rows lost their "ok" and their zero-rate values removed a real friction;
* ``damping-2k-flat-skew``: no pressure dependence, the pressures read 0.6 ms late (a pure
  skew), which must still be found and removed.

The single-current ``friction-2k-flat-skew`` run (rates and pressures rise together, one
current) is in ``test_independent_friction_skew.py``: there the rebound's slope, of the same
sign and size as the compression's, decides for the skew.
"""

from __future__ import annotations

import re
from typing import Any

import numpy as np
import pandas as pd
import pytest

from tests.analysis import _independent as T
from tests.analysis._friction_rows import friction_table
from tests.truth import runs

#: an "ok" row misses when it is further than this many of its SE from the truth ...
OK_SE = 4.0
#: ... and further than this [N]
OK_N = 0.5
#: a fitted value holds its truth within this many of its standard errors
WITHIN_SE = 3.0


def _truth(run, an) -> tuple[np.ndarray, np.ndarray]:
    """(true friction [N], true p_strut [Pa]) of every friction row over its region."""
    regions = an.regions.set_index("region") if "region" in an.regions.columns else an.regions
    out_f, out_p = [], []
    for r in an.friction.itertuples(index=False):
        reg = regions.loc[int(r.region)]
        f, p = run.friction_truth(float(reg["t_start_s"]), float(reg["t_end_s"]))
        out_f.append(f)
        out_p.append(p)
    return np.asarray(out_f), np.asarray(out_p)


def _misses(table: pd.DataFrame, truth: np.ndarray) -> list[str]:
    ok = T.claims_ok(table)
    err = table["friction_N"].to_numpy(dtype=float) - truth
    se = table["friction_se_N"].to_numpy(dtype=float)
    return [
        f"{v * 1e3:+.0f} mm/s {c:.2f} A: {e:+.2f} N ({e / s:+.1f} SE)"
        for v, c, e, s, o in zip(
            table["velocity_m_s"], table["cvv_current_A"], err, se, ok, strict=True
        )
        if o and abs(e) > OK_SE * s and abs(e) > OK_N
    ]


def _band_rows_ok_and_right(name: str, tmp_path_factory) -> tuple[Any, Any, np.ndarray]:
    """(run, analysis, the rows in the dynamic band) of a pressure-friction run whose every
    "ok" row is right and every row in the band keeps its "ok" (none taken for a skew)."""
    run, an = T.analysed(name, tmp_path_factory)
    table = an.friction
    truth, _ = _truth(run, an)
    assert not _misses(table, truth)
    speed = np.abs(table["velocity_m_s"].to_numpy(dtype=float))
    band = (speed >= 0.04) & (speed <= 0.5)
    ok = T.claims_ok(table)
    assert ok[band].all(), table.loc[band & ~ok, "status"].tolist()
    return run, an, band


def test_pressure_friction_rows_stay_ok_and_right(tmp_path_factory):
    run, an, band = _band_rows_ok_and_right("damping-2k-pressure-friction", tmp_path_factory)
    table = an.friction
    truth, _ = _truth(run, an)
    assert band.sum() >= 40
    # the premise: the friction really grows with the pressure (8-20 N over the sweep)
    for direction in ("compression", "rebound"):
        mine = truth[(table["direction"] == direction).to_numpy() & band]
        assert np.ptp(mine) > 5.0
    # no row's zero-rate value removes the friction: it stays within its ± of the truth
    zero = table["friction_zero_rate_N"].to_numpy(dtype=float)
    zero_se = table["friction_zero_rate_se_N"].to_numpy(dtype=float)
    z = (zero[band] - truth[band]) / np.hypot(zero_se[band], 0.5)
    assert (np.abs(z) <= OK_SE).all(), z


def test_a_friction_growing_with_pressure_and_falling_with_speed_is_not_taken_for_a_skew(
    tmp_path_factory,
):
    """The same sweep on a strut whose friction also still falls with speed through the band
    (``SLOW_TAIL``: 1.5 N at 0.1 m/s, 0.2 N at 0.2 m/s above its Coulomb level): less its
    pressure dependence, its magnitude falls as the pressure rate grows, on rates that grow with
    the speed alone. Taken for a skew (an independent bench: −148 ± 38 µs), it took the "ok"
    from right rows; now the rows stand as measured and stay right."""
    _, an, _ = _band_rows_ok_and_right("damping-2k-pressure-friction-slow-tail", tmp_path_factory)
    assert not any("timing skew of" in f.message and "finds" in f.message for f in an.findings)


def test_pressure_dependence_is_found_with_the_true_slope(tmp_path_factory):
    run, an = T.analysed("damping-2k-pressure-friction", tmp_path_factory)
    summary = an.friction_summary.set_index("direction")
    said = [f.message for f in an.findings if f.topic == "friction"]
    for direction, k_true in zip(
        ("compression", "rebound"), runs.FRICTION_PRESSURE_N_PA, strict=True
    ):
        row = summary.loc[direction]
        k, k_se = float(row["pressure_slope_N_Pa"]), float(row["pressure_slope_se_N_Pa"])
        assert abs(k - k_true) <= WITHIN_SE * k_se, (direction, k, k_se)
        assert k_se < 0.25 * k_true
        # the finding states it in N/MPa with its ±, which hold the truth
        m = [
            re.search(r"grows with the strut pressure, (-?[\d.]+) ± ([\d.]+) N/MPa", s)
            for s in said
            if s.startswith(f"{direction}: the seal friction grows")
        ]
        assert m and m[0], said
        value, pm = float(m[0].group(1)), float(m[0].group(2))
        assert abs(value - k_true * 1e6) <= WITHIN_SE * pm
        # the dynamic level is stated at a pressure, and holds the truth there
        p_ref = float(row["dynamic_pressure_Pa"])
        sign = 1.0 if direction == "compression" else -1.0
        branch = run.strut.friction_compression if sign > 0 else run.strut.friction_rebound
        level = sign * (branch.coulomb_N + k_true * p_ref)
        assert row["dynamic_status"] == "ok"
        assert abs(float(row["dynamic_N"]) - level) <= WITHIN_SE * float(row["dynamic_se_N"]) + 0.5
        assert f"{p_ref / 1e6:.3g} MPa" in str(row["dynamic_method"])
    assert not any("finds a load-cell/pressure timing skew" in s for s in said), said


def test_a_pure_skew_on_the_same_sweep_is_still_a_skew(tmp_path_factory):
    """Three currents, flat friction, pressures 0.6 ms late: no pressure dependence is found,
    the skew is, within 3 of its SE, and the rows' zero-rate values hold the truth."""
    run, an = T.analysed("damping-2k-flat-skew", tmp_path_factory)
    table = an.friction
    truth, _ = _truth(run, an)
    assert not _misses(table, truth)
    summary = an.friction_summary.set_index("direction")
    assert summary["pressure_slope_N_Pa"].isna().all()
    said = [f.message for f in an.findings if f.topic == "friction"]
    assert not any("grows with the strut pressure" in s for s in said), said
    skews = [
        re.search(r"timing skew of (-?\d+) ± (\d+) µs", s)
        for s in said
        if "finds a load-cell/pressure timing skew" in s
    ]
    assert len(skews) == 2, said
    for m in skews:
        assert m
        assert abs(float(m.group(1)) - runs.PRESSURE_SKEW_S * 1e6) <= WITHIN_SE * float(m.group(2))
    speed = np.abs(table["velocity_m_s"].to_numpy(dtype=float))
    band = (speed >= 0.04) & (speed <= 0.5)
    zero = table["friction_zero_rate_N"].to_numpy(dtype=float)[band]
    zero_se = table["friction_zero_rate_se_N"].to_numpy(dtype=float)[band]
    assert (np.abs(zero - truth[band]) <= OK_SE * zero_se + OK_N).all()
    for direction in ("compression", "rebound"):
        assert summary.loc[direction, "dynamic_status"] == "ok"


@pytest.mark.parametrize("name", ["damping-2k-pressure-friction", "damping-2k-flat-skew"])
def test_truth_traces_are_those_of_the_run(tmp_path_factory, name):
    """The truth the tests take: the mean friction over a region is the strut's at the true
    pressure (a check of the truth traces, not of the analysis)."""
    run = runs.get(name, tmp_path_factory)
    w = run.windows()[3]
    f, p = run.friction_truth(w.t_start_s, w.t_end_s)
    sign = 1.0 if w.direction == "compression" else -1.0
    k = run.strut.friction_pressure_N_Pa[0 if sign > 0 else 1]
    flat = run.strut.friction_compression if sign > 0 else run.strut.friction_rebound
    assert f == pytest.approx(sign * (flat.coulomb_N + k * p), abs=0.05)


def _one_current_table(direction: str, friction: np.ndarray, rates: np.ndarray, p: np.ndarray):
    sign = 1.0 if direction == "compression" else -1.0
    v = sign * np.linspace(0.05, 0.45, rates.size)
    return friction_table(
        direction, v, sign * friction, sign * rates, n_used=800, p_strut_mean_Pa=p
    )


def test_one_current_one_direction_says_confounded_and_removes_nothing():
    """Compression alone, one current: the pressure rises in proportion to the rate
    (p = 5 MPa + 200 Pa per N/s), and the friction 40 N + 5 N/MPa·p (written here) is as
    well a 1 ms skew on a 65 N level. Nothing tells them apart: the rows a skew would move
    lose their "ok" with a status that says so, no zero-rate value is offered, no skew or
    pressure dependence is claimed, and the level at zero rate is stated at 5 MPa."""
    from rigctl.analysis.characteristics import (
        breakaway_table,
        friction_skew,
        friction_summary,
    )

    rates = np.linspace(1e3, 16e3, 8)
    p = 5e6 + 200.0 * rates
    friction = 40.0 + 5e-6 * p + np.array([0.05, -0.05, 0.0, 0.05, -0.05, 0.0, 0.05, -0.05])
    table = _one_current_table("compression", friction, rates, p)
    out, findings = friction_skew(table, delays_compensated=True)
    statuses = out["status"].tolist()
    assert all(s.startswith("uncertain: a timing skew would move") for s in statuses[1:])
    assert "cannot tell them apart" in statuses[-1]
    assert out["friction_zero_rate_N"].isna().all()
    said = [f.message for f in findings]
    assert len(said) == 1 and "cannot tell them apart" in said[0]
    assert "nothing is removed" in said[0]
    summary, _ = friction_summary(table, breakaway_table(None), True, True)
    row = summary.set_index("direction").loc["compression"]
    assert np.isnan(row["pressure_slope_N_Pa"])
    assert row["dynamic_pressure_Pa"] == pytest.approx(5e6, rel=1e-3)
    # the friction at 5 MPa, whichever explanation: 40 + 25 N
    assert row["dynamic_N"] == pytest.approx(65.0, abs=0.2)
    assert "whichever explains the slope" in str(row["dynamic_method"])

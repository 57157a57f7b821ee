"""`rigctl analyze`'s dynamic friction is the level at zero pressure rate.

Friction is the load cell less p_strut·A_piston; the two channels come through different
filters, and what their delay compensation leaves is a small time shift δ, with it an error
δ·A·dp_strut/dt of every region's friction. On the simulated bench it is +3 N (the sign of the
rate) at the ~100 kN/s of a fast stroke on the small accumulator 2, well under 1 N on
accumulator 1. The analysis regresses the plateau's regions on their pressure rate and takes
the intercept at zero rate.

The truth is the simulated strut's: the rig file's [sim.truth] sets F_d = 34 N compression,
74 N rebound, and the run's own ``sim_truth`` record says the bench simulated it. The look-up
it simulates (rigctl.model.friction, thesis fig. 4.11) is F_d + (F_s − F_d)·exp(−(|v| − v_p)/v_d)
above v_p; the strokes run at 350-500 mm/s, where what is left of the stick-slip peak is
written out below by hand (under 0.1 N), so the dynamic level there is F_d itself.

Before this fix the analysis took the median of the plateau: on this run 36.5 ± 0.19 N
compression (13 SE off the truth) and −76.9 ± 0.69 N rebound (4 SE off).
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from rigctl.analysis.characteristics import (
    MIN_RATE_FIT_REGIONS,
    PressureRateFit,
    pressure_rate_fit,
)
from rigctl.analysis.model_comparison import params_from_record
from rigctl.recording import load_run
from tests.analysis._rigfile import rig_file_with_truth, rig_file_without
from tests.conftest import run_cli

pytestmark = pytest.mark.slow

TRUTH = {
    "friction_static_compression_N": 112.0,
    "friction_static_rebound_N": 140.0,
    "friction_dynamic_compression_N": 34.0,
    "friction_dynamic_rebound_N": 74.0,
}

#: fast strokes, most of them on accumulator 2 (a large pressure rate: a large error to
#: remove), three on accumulator 1 (a small one: the rates' spread that fixes the intercept)
PROCEDURE = """
name = "dynamic-friction"
description = "Strokes at 350-500 mm/s, CVV open, mostly on accumulator 2"
start_mm = 0
[defaults]
accel_m_s2 = 25.0
dwell_s = 0.3
cvv_current_A = 1.5
[[step]]
kind = "sweep"
label = "accumulator 2"
between_mm = [-20, 20]
velocity_mm_s = [350, 400, 450, 500]
accumulators = "2"
repeat = 2
[[step]]
kind = "sweep"
label = "accumulator 1"
between_mm = [-20, 20]
velocity_mm_s = [350, 425, 500]
accumulators = "1"
"""


def _rig_file(path: Path) -> Path:
    return rig_file_with_truth(path, TRUTH)


def _summary(folder: Path) -> dict[str, dict[str, str]]:
    with (folder / "friction_summary.csv").open() as fh:
        return {r["direction"]: r for r in csv.DictReader(fh)}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The run and its analysis (``rigctl run``, ``rigctl analyze`` as a user types them), and
    the same run with the strut pressure lost."""
    tmp = tmp_path_factory.mktemp("friction-rate")
    rig = _rig_file(tmp / "rig.toml")
    proc = tmp / "dynamic-friction.toml"
    proc.write_text(PROCEDURE)
    out = {}
    for name, faults in (("run", ()), ("no-p-strut", ("--fault", "dropout:channel=p_strut"))):
        r = run_cli(
            "run", proc, "--rig", rig, "--out", tmp / name, "--seed", "7", "--no-progress",
            *faults,
        )  # fmt: skip
        assert r.returncode == 0, r.stderr
        path = sorted((tmp / name).glob("*.mcap"))[-1]
        a = run_cli("analyze", path, "--out", tmp / f"{name}.analysis", "--no-figures")
        assert a.returncode == 0, a.stderr + a.stdout
        out[name] = (path, tmp / f"{name}.analysis", a.stdout + a.stderr)
    return out


def test_dynamic_friction_within_2_se_of_the_simulated_truth(runs):
    path, folder, stdout = runs["run"]
    truth = params_from_record(load_run(path).metadata["sim_truth"])
    summary = _summary(folder)
    v_p, v_d = truth.friction_peak_velocity_m_s, truth.friction_decay_velocity_m_s
    for direction, sign in (("compression", 1.0), ("rebound", -1.0)):
        f_d = getattr(truth, f"friction_dynamic_{direction}_N")
        assert f_d == TRUTH[f"friction_dynamic_{direction}_N"]  # the bench simulated our truth
        row = summary[direction]
        # what is left of the stick-slip peak at the slowest plateau speed: negligible
        v = float(row["dynamic_min_speed_m_s"])
        assert v >= 0.34
        f_s = getattr(truth, f"friction_static_{direction}_N")
        assert (f_s - f_d) * math.exp(-(v - v_p) / v_d) < 0.1
        value, se = float(row["dynamic_N"]), float(row["dynamic_se_N"])
        # a standard error small enough to tell a 3 N rate error: the bar below is not loose
        assert 0 < se < 1.0
        assert abs(value - sign * f_d) <= 2 * se, (direction, value, se)
        assert abs(value - sign * f_d) <= 10.0
        n = int(row["dynamic_n_regions"])
        assert n >= 6
        method = row["dynamic_method"]
        assert method.startswith(f"intercept at zero pressure rate of {n} regions"), method
        assert row["dynamic_status"] == "ok"
    assert "at zero pressure rate" in stdout  # the terminal says it too


def test_the_regions_carry_the_rate_error_the_fit_removes(runs):
    # the premise, from the friction table: the regions on accumulator 2 (large pressure
    # rate) lie above the truth by more than those on accumulator 1, in both directions
    _, folder, _ = runs["run"]
    with (folder / "friction.csv").open() as fh:
        rows = [r for r in csv.DictReader(fh) if abs(float(r["velocity_m_s"])) >= 0.34]
    for direction, f_d in (("compression", 34.0), ("rebound", -74.0)):
        err = {
            acc: np.mean(
                [
                    (float(r["friction_N"]) - f_d) * np.sign(f_d)
                    for r in rows
                    if r["direction"] == direction and r["accumulators"] == acc
                ]
            )
            for acc in ("1", "2")
        }
        rate = {
            acc: np.mean(
                [
                    abs(float(r["pressure_rate_N_s"]))
                    for r in rows
                    if r["direction"] == direction and r["accumulators"] == acc
                ]
            )
            for acc in ("1", "2")
        }
        assert rate["2"] > 4 * rate["1"]
        assert err["2"] > 2.0 > 1.0 > err["1"], err


def test_without_strut_pressure_the_status_names_the_sensor(runs):
    _, folder, output = runs["no-p-strut"]
    summary = _summary(folder)
    for row in summary.values():
        assert row["dynamic_N"] == ""  # NaN: no value made up
        for column in ("static_status", "dynamic_status", "status"):
            assert row[column].startswith(
                "no strut pressure sensor reading (p_strut: no valid sample in the run)"
            ), row
            assert "region" not in row[column]
        assert "strut pressure sensor" in row["dynamic_method"]
    # the warning and the terminal's friction table say so (rich wraps lines: joined)
    said = " ".join(output.replace("│", " ").split())
    assert "no friction values: no strut pressure sensor" in said
    # the table's four rows point to one note under it, which gives the reason in full
    reason = "no strut pressure sensor reading (p_strut: no valid sample in the run)"
    table = said[said.index("Friction") :]
    assert table.count("[1]") >= 5 and f"[1] {reason}" in table


def test_pressure_rate_fit_against_the_textbook_intercept():
    # levels = 30 N + 25 µs·rate plus known residuals; least squares by hand: the intercept
    # b0 = ȳ − b1·x̄, b1 = Sxy/Sxx, SE(b0) = s·√(1/n + x̄²/Sxx) (simple linear regression)
    rates = np.array([10e3, 20e3, 60e3, 100e3, 120e3])
    noise = np.array([0.3, -0.2, 0.1, -0.4, 0.2])
    levels = 30.0 + 25e-6 * rates + noise
    n, xm, ym = rates.size, rates.mean(), levels.mean()
    sxx = float(((rates - xm) ** 2).sum())
    b1 = float(((rates - xm) * (levels - ym)).sum()) / sxx
    b0 = ym - b1 * xm
    s = math.sqrt(float(((levels - b0 - b1 * rates) ** 2).sum()) / (n - 2))
    fit = pressure_rate_fit(levels, rates)
    assert isinstance(fit, PressureRateFit)
    assert fit.value == pytest.approx(b0, rel=1e-9)
    assert fit.slope == pytest.approx(b1, rel=1e-9)
    assert fit.se == pytest.approx(s * math.sqrt(1 / n + xm**2 / sxx), rel=1e-9)
    assert fit.n == 5
    # rebound: friction and rate both negative, the same fit mirrored
    mirrored = pressure_rate_fit(-levels, -rates)
    assert isinstance(mirrored, PressureRateFit)
    assert mirrored.value == pytest.approx(-b0, rel=1e-9)
    assert mirrored.slope == pytest.approx(b1, rel=1e-9)
    # the regions' own errors carried through the fit set a floor: here 1 N each, so the SE
    # is √Σw_i² (w the intercept's weights: b0 = Σ w_i·y_i, Σw_i² = 1/n + x̄²/Sxx)
    floored = pressure_rate_fit(levels, rates, np.ones(n))
    assert isinstance(floored, PressureRateFit)
    assert floored.se == pytest.approx(math.sqrt(1 / n + xm**2 / sxx), rel=1e-9)


def test_pressure_rate_fit_says_why_it_cannot_fit():
    few = pressure_rate_fit(np.array([30.0, 31.0]), np.array([10e3, 50e3]))
    assert few == f"2 region(s), the fit on the pressure rate needs {MIN_RATE_FIT_REGIONS}"
    flat = pressure_rate_fit(np.array([30.0, 31.0, 30.5]), np.array([50e3, 60e3, 70e3]))
    assert isinstance(flat, str) and flat.startswith("too little spread of rates")
    assert "50-70 kN/s" in flat
    unknown = pressure_rate_fit(np.array([30.0, 31.0, 30.5]), np.array([10e3, np.nan, 70e3]))
    assert unknown == "a region's pressure rate is not known"


def test_the_plateau_keeps_the_regions_the_rate_error_lifts():
    # rebound strokes as a friction run makes them: fast ones on accumulator 2 (90-120 kN/s)
    # and a few on accumulator 1 (14-20 kN/s); friction −74 N exactly, plus the rate error of
    # a 30 µs skew (−2.7 to −3.6 N on accumulator 2) and ±0.2 N of scatter, all written here
    from rigctl.analysis.characteristics import (
        FRICTION_COLUMNS,
        _friction_plateau,
        breakaway_table,
        friction_summary,
    )

    speed = np.array([0.35, 0.35, 0.40, 0.40, 0.45, 0.50, 0.50, 0.425, 0.375, 0.50])
    acc = ["2"] * 7 + ["1"] * 3
    rate = -np.array([90e3, 92e3, 100e3, 101e3, 110e3, 120e3, 119e3, 17e3, 14e3, 20e3])
    scatter = np.array([0.2, -0.1, 0.0, 0.1, -0.2, 0.1, -0.1, 0.0, 0.2, -0.2])
    friction = -74.0 + 30e-6 * rate + scatter
    table = pd.DataFrame(
        {
            "direction": "rebound",
            "velocity_m_s": -speed,
            "friction_N": friction,
            "friction_std_N": 3.0,
            "friction_se_N": 0.3,
            "n_used": 800,
            "n_rejected": 0,
            "cvv_current_A": 1.5,
            "accumulators": acc,
            "region": np.arange(speed.size),
            "t_start_s": np.arange(speed.size, dtype=float),
            "status": "ok",
            "pressure_rate_N_s": rate,
        },
        columns=FRICTION_COLUMNS,
    )
    # judged on the raw values, the plateau is two accumulator-1 regions (the speed groups of
    # accumulator 2 lie 2.7-3.6 N further out): too few for a fit on the rate
    plain = _friction_plateau(speed, friction, np.ones(speed.size, dtype=bool))
    assert list(np.nonzero(plain)[0]) == [7, 8]
    summary, _ = friction_summary(table, breakaway_table(None), True, True)
    row = summary.set_index("direction").loc["rebound"]
    assert row["dynamic_n_regions"] == speed.size
    assert str(row["dynamic_method"]).startswith("intercept at zero pressure rate of 10 regions")
    assert abs(row["dynamic_N"] - -74.0) <= 2 * row["dynamic_se_N"]
    assert row["dynamic_se_N"] < 0.5


def test_a_strut_pressure_sensor_not_fitted_is_said_not_fitted(tmp_path):
    """A rig whose strut pressure sensor is declared not fitted (``present = false``): the
    friction statuses say it is not fitted, not that its readings were all invalid."""
    rig = rig_file_without(tmp_path / "rig.toml", "p_strut")
    proc = tmp_path / "two.toml"
    proc.write_text(
        'name = "two-strokes"\n[defaults]\naccel_m_s2 = 5.0\ndwell_s = 0.2\n'
        'cvv_current_A = 0.6\naccumulators = "1"\n'
        '[[step]]\nkind = "sweep"\nbetween_mm = [-10, 10]\nvelocity_mm_s = [50, 100]\n'
    )
    res = run_cli("run", proc, "--rig", rig, "--out", tmp_path / "run", "--no-progress")
    assert res.returncode == 0, res.stderr
    (path,) = (tmp_path / "run").glob("*.mcap")
    a = run_cli("analyze", path, "--out", tmp_path / "a", "--no-figures", "--no-model")
    assert a.returncode == 0, a.stderr + a.stdout
    for row in _summary(tmp_path / "a").values():
        assert row["status"].startswith(
            "no strut pressure sensor fitted (p_strut: not among the run's fitted sensors)"
        ), row

"""The gas spring on the truth bench's thermal gas (``tests.truth.bench.thermal_gas``: an ideal
gas with Newtonian heat exchange, τ = 2 s, and optionally a leak): each spring rate states its
stroke speed and thermal state, strokes at different speeds are not pooled, a leak through the
run is reported with its rate, a tight accumulator is not called leaking, and ``rigctl compare``
refuses to difference spring curves stroked at different speeds."""

from __future__ import annotations

import math

import pandas as pd
import pytest

from tests.analysis._independent import analysed
from tests.conftest import run_cli
from tests.truth.bench import GAMMA_IDEAL
from tests.truth.runs import LEAK_PER_S, THERMAL_TAU_S

pytestmark = pytest.mark.slow


def _rates(name, tmp_path_factory):
    run, an = analysed(name, tmp_path_factory)
    s = run.strut
    p0 = s.charge_pressure_Pa + s.atmospheric_Pa
    iso = s.area_m2**2 * p0 / s.acc1_volume_m3 * 1e-3  # N/mm at x = 0, t = 0
    return run, an, an.headline.spring.set_index("speed_m_s"), iso


def test_one_spring_rate_per_stroke_speed_between_isothermal_and_adiabatic(tmp_path_factory):
    _, an, rates, iso = _rates("thermal-spring-1k", tmp_path_factory)
    assert sorted(rates.index) == [0.003, 0.02]
    slow, fast = rates.loc[0.003], rates.loc[0.02]
    # the truth's bounds: isothermal A²p/V and adiabatic γ times it
    assert iso * 0.99 < slow.rate_N_mm < fast.rate_N_mm < GAMMA_IDEAL * iso * 1.01
    assert fast.rate_N_mm > 1.1 * slow.rate_N_mm  # not one rate: the fast one is stiffer
    # the table never pooled the speeds into one bin
    assert set(an.spring["speed_m_s"].round(6)) == {0.003, 0.02}
    # τ is not known to the analysis (no model record): said so, not assumed
    assert rates["thermal_state"].str.startswith("unknown").all()
    assert rates["thermal_time_constant_source"].str.contains("unknown").all()
    assert math.isclose(slow.stroke_time_s, 0.03 / 0.003, rel_tol=0.15)
    said = [f.message for f in an.findings if f.topic == "spring" and f.severity == "warning"]
    assert any("depends on the stroke speed" in m and "3 mm/s" in m for m in said), said


def test_tight_accumulator_gives_no_leak_warning(tmp_path_factory):
    _, an, rates, _ = _rates("thermal-spring-1k", tmp_path_factory)
    charge = [f for f in an.findings if f.topic == "charge" and "accumulator 1" in f.message]
    assert charge and all(f.severity == "info" for f in charge), charge
    assert "holds" in charge[0].message
    assert not rates["status"].str.contains("drifting").any()


def test_leak_through_the_run_is_reported_with_its_rate(tmp_path_factory):
    _, an, rates, _ = _rates("thermal-leak-1k", tmp_path_factory)
    warn = [f for f in an.findings if f.topic == "charge" and f.severity == "warning"]
    assert len(warn) == 1 and "falls: a leak" in warn[0].message
    pct_h = float(warn[0].message.split("kPa/min (")[1].split(" %/h")[0])
    assert pct_h == pytest.approx(-LEAK_PER_S * 100 * 3600, rel=0.2)
    tau = float(warn[0].message.split("τ = ")[1].split(" ")[0])
    assert tau == pytest.approx(THERMAL_TAU_S, rel=0.3)
    # every spring result on the leaking charge says so, none is "ok"
    assert rates["status"].str.startswith("gas charge drifting").all()
    assert not (an.spring["status"] == "ok").any()


def test_compare_refuses_spring_curves_of_different_speeds(tmp_path_factory):
    slow, _ = analysed("thermal-slow-1k", tmp_path_factory)
    fast, _ = analysed("thermal-fast-1k", tmp_path_factory)
    out = tmp_path_factory.mktemp("cmp") / "cmp"
    res = run_cli("compare", slow.path, fast.path, "--out", out, "--no-figures")
    assert res.returncode == 0, res.stderr
    text = " ".join(res.stderr.split())
    assert "spring curves not comparable" in text and "3 mm/s in run A, 20 mm/s in run B" in text
    table = pd.read_csv(out / "compare_spring.csv")
    assert table["diff[B]"].isna().all()  # nothing differenced across speeds
    # the same speed is compared: a run against itself differences every bin, by 0
    same = tmp_path_factory.mktemp("cmp") / "same"
    res = run_cli("compare", fast.path, fast.path, "--out", same, "--no-figures")
    assert res.returncode == 0 and "not comparable" not in res.stderr
    again = pd.read_csv(same / "compare_spring.csv")
    assert again["diff[B]"].notna().any() and (again["diff[B]"].dropna().abs() < 1e-9).all()

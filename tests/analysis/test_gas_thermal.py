"""The gas spring on the truth bench's thermal gas (``tests.truth.bench.thermal_gas``: an ideal
gas with Newtonian heat exchange, τ = 2 s, and optionally a leak): each spring rate states its
stroke speed and thermal state, strokes at different speeds are not pooled, a leak through the
run is reported with its rate, a tight accumulator is not called leaking, and ``rigctl compare``
refuses to difference spring curves stroked at different speeds."""

from __future__ import annotations

import math
import re

import numpy as np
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
    return run, an, an.headline.spring.set_index(["speed_m_s", "direction"]), iso


#: the time step [s] the true gas state is followed on for ``_true_rates`` (τ / 16000: the
#: stepping's error of order (Δt/τ)² is nil)
TRUE_STEP_S = 1.25e-4
#: the true rate at the charge position is the slope of the true spring force over this
#: half-width of x = 0 [m] (the force's curvature moves a slope over ±0.5 mm by 1e-6 of it)
TRUE_SLOPE_HALF_M = 0.5e-3
#: each direction's rate within 2 of its standard uncertainties of the truth, and this
#: fraction of it besides: the pressure transducer's filter (4th order, 200 Hz: 2.1 ms) and the
#: displacement's (3rd order, 300 Hz) lag the strut by different times, which moves the two
#: branches' slopes by (curvature · speed · lag) ≈ 0.05 % at 20 mm/s, and the 2 mm bins and
#: the cubic over ±10 mm follow a curve that is not a cubic (the heat exchange) to 0.1-0.2 %
RATE_TOL_REL = 0.005


def _true_stroke_slopes(run) -> list[tuple[float, str, float]]:
    """(speed, direction, true rate [N/mm] at x = 0) of each stroke, as the truth bench's gas
    state gives it along the strut's true motion (``bench._setpoint`` of the plan, the servo's
    lag, ``bench.thermal_gas``: the energy equation of the ideal gas with Newton's cooling):
    the slope of A·p_gauge against x within ``TRUE_SLOPE_HALF_M`` of 0."""
    from tests.truth import bench

    s, plan = run.strut, run.plan
    t = np.arange(0.0, plan.end_s, TRUE_STEP_S)
    x, _, _, idx = bench._setpoint(plan, t - bench.SERVO_LAG_S)
    x[t < bench.SERVO_LAG_S] = 0.0
    p, _, _ = bench.thermal_gas(
        s, x, np.zeros(t.size, int), t, run.artefacts.gas_time_constant_s, 0.0, 1
    )
    force = s.area_m2 * (p - s.atmospheric_Pa)
    out = []
    for k, seg in enumerate(plan.segments):
        if seg.kind != "stroke":
            continue
        near = (idx == k) & (np.abs(x) <= TRUE_SLOPE_HALF_M)
        direction = "compression" if seg.target_m > seg.start_m else "rebound"
        slope = float(np.polyfit(x[near], force[near], 1)[0]) * 1e-3
        out.append((round(seg.speed_m_s, 6), direction, slope))
    return out


def _true_rates(run) -> dict[tuple[float, str], float]:
    """(speed, direction) -> the true spring rate [N/mm] at x = 0: the mean over the strokes of
    one speed and direction of ``_true_stroke_slopes``."""
    slopes: dict[tuple[float, str], list[float]] = {}
    for speed, direction, slope in _true_stroke_slopes(run):
        slopes.setdefault((speed, direction), []).append(slope)
    return {key: float(np.mean(v)) for key, v in slopes.items()}


def test_one_spring_rate_per_stroke_speed_between_isothermal_and_adiabatic(tmp_path_factory):
    _, an, rates, iso = _rates("thermal-spring-1k", tmp_path_factory)
    assert sorted(rates.index) == [
        (0.003, "compression"),
        (0.003, "rebound"),
        (0.02, "compression"),
        (0.02, "rebound"),
    ]
    for direction in ("compression", "rebound"):
        slow, fast = rates.loc[(0.003, direction)], rates.loc[(0.02, direction)]
        # the truth's bounds: isothermal A²p/V and adiabatic γ times it
        assert iso * 0.99 < slow.rate_N_mm < fast.rate_N_mm < GAMMA_IDEAL * iso * 1.01
        assert fast.rate_N_mm > 1.1 * slow.rate_N_mm  # not one rate: the fast one is stiffer
        assert math.isclose(slow.stroke_time_s, 0.03 / 0.003, rel_tol=0.15)
    # the table never pooled the speeds into one bin
    assert set(an.spring["speed_m_s"].round(6)) == {0.003, 0.02}
    # τ is not known to the analysis (no model record): said so, not assumed
    assert rates["thermal_state"].str.startswith("unknown").all()
    assert rates["thermal_time_constant_source"].str.contains("unknown").all()
    said = [f.message for f in an.findings if f.topic == "spring" and f.severity == "warning"]
    assert any("spring rates at 2 stroke speeds" in m and "3 mm/s" in m for m in said), said


def test_each_directions_rate_holds_its_own_truth_and_their_difference_is_said(
    tmp_path_factory,
):
    """Between isothermal and adiabatic the gas is warmer than the wall on the way in and
    cooler on the way out, and by more the smaller its volume: at x = 0 the compression branch
    is 6 % stiffer than the rebound one at 3 mm/s (stroke 5 τ), and 2.4 % softer at 20 mm/s
    (0.75 τ: the rebound starts from a gas still warm from the compression). One slope shared
    by both directions read 36.4 ± 1.1 and 45.9 ± 0.7 N/mm there: between the branches, its ±
    the misfit of two curves to one slope, the difference not said."""
    run, an, rates, _ = _rates("thermal-spring-1k", tmp_path_factory)
    truth = _true_rates(run)
    assert set(truth) == set(rates.index)
    for key, true_rate in truth.items():
        r = rates.loc[key]
        assert r.status == "ok", (key, r.status)
        assert abs(r.rate_N_mm - true_rate) <= 2 * r.rate_u_N_mm + RATE_TOL_REL * true_rate, (
            key,
            r.rate_N_mm,
            r.rate_u_N_mm,
            true_rate,
        )
    said = [f.message for f in an.findings if "differs from the rebound rate" in f.message]
    assert len(said) == 2, said
    for speed in (0.003, 0.02):
        d_true = truth[(speed, "compression")] - truth[(speed, "rebound")]
        assert abs(d_true) > 0.02 * truth[(speed, "rebound")]  # the truth's own hysteresis
        m = next(m for m in said if f"at {speed * 1e3:g} mm/s" in m)
        found = re.search(r"by ([+-][\d.]+) ± ([\d.]+) N/mm", m)
        assert found is not None, m
        d, u = float(found.group(1)), float(found.group(2))
        assert abs(d - d_true) <= 2 * u + RATE_TOL_REL * abs(truth[(speed, "rebound")]), m


def _true_stroke_rates(run) -> dict[str, list[float]]:
    """direction -> each stroke's true rate [N/mm] at x = 0 (``_true_stroke_slopes``)."""
    out: dict[str, list[float]] = {}
    for _, direction, slope in _true_stroke_slopes(run):
        out.setdefault(direction, []).append(slope)
    return out


@pytest.mark.parametrize("name", ["thermal-repeat-2k", "thermal-repeat-5k"])
def test_repeated_strokes_offset_by_their_thermal_history_each_give_the_rate(
    tmp_path_factory, name
):
    """Two repeats of one 20 mm/s cycle, the first from a gas rested 4 s (2 τ), the second
    right after a rebound: at every displacement they differ by tens of N, so every spring bin
    that pools them is "too few samples" (one offset per stroke), and the rate (fitted stroke
    by stroke) must still be there, at the charge position, in both directions, at 2 kHz as at
    5 kHz, within 2 of its ± of the truth's mean over the strokes; the ± covers the strokes'
    own spread of slopes (their thermal history changes the slope too)."""
    run, an, rates, _ = _rates(name, tmp_path_factory)
    truth = _true_rates(run)
    per_stroke = _true_stroke_rates(run)
    inner = an.spring[np.abs(an.spring["displacement_m"]) <= 0.01]
    assert not (inner["status"] == "ok").all()  # the pooled bins are not all determined
    for direction in ("compression", "rebound"):
        r = rates.loc[(0.02, direction)]
        true_rate = truth[(0.02, direction)]
        assert r.status == "ok" and r.at_displacement_m == 0.0, (direction, r.status)
        assert r.n_strokes == 2, r
        assert abs(r.rate_N_mm - true_rate) <= 2 * r.rate_u_N_mm + RATE_TOL_REL * true_rate, (
            direction,
            r.rate_N_mm,
            r.rate_u_N_mm,
            true_rate,
        )
        # the two strokes' true slopes differ; the ± is not below their standard error
        spread = float(np.std(per_stroke[direction], ddof=1))
        assert spread > 0.005 * true_rate, per_stroke
        assert r.rate_u_N_mm >= 0.5 * spread / math.sqrt(2), (r.rate_u_N_mm, spread)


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
    assert rates["status"].str.startswith("gas charge drifting; the fit alone: ").all()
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


def test_opposite_drifts_of_the_two_accumulators_point_at_a_closed_valve_that_leaks():
    """Oil passing a closed SV10 from one accumulator to the other lowers one settled gas
    pressure and raises the other's with no gas lost; two gas leaks lower both. Only the
    first names the valve, and each drift names both of its possible causes."""
    from rigctl.analysis.rest import ChargeDrift, drift_findings

    def drift(acc: int, rate: float) -> ChargeDrift:
        return ChargeDrift(acc, rate, 1e-6, 3.0, 0.2, 6.5e6, 12, 300.0, True, "")

    opposite = drift_findings([drift(1, 8e-5), drift(2, -3e-4)])
    said = [f.message for f in opposite if f.severity == "warning"]
    assert any("oil leaving it past a closed valve" in m for m in said if "accumulator 2:" in m)
    assert any("oil entering it past a closed valve" in m for m in said if "accumulator 1:" in m)
    assert sum("through a closed SV10 valve" in m for m in said) == 1, said
    both_fall = drift_findings([drift(1, -8e-5), drift(2, -3e-4)])
    assert not any("through a closed SV10 valve" in f.message for f in both_fall)


def test_rates_of_two_speeds_at_two_places_are_not_blamed_on_the_speed_alone():
    # an independent bench without markers: 20 mm/s approach moves give a rate at −22 mm, the
    # 15 mm/s strokes one at 0 mm; an isothermal gas stiffens as it is compressed (its rate
    # A²·p0·V0/(V0 − A·x)² is 15 % lower at −22 mm for these volumes), so the two differ by
    # their place as much as by their speed
    from rigctl.analysis.headline import spring_rate_findings

    def rates(x20: float) -> pd.DataFrame:
        rows = [
            (0.015, 35.27, 0.0),
            (0.02, 30.57, x20),
        ]
        return pd.DataFrame(
            [
                {"accumulators": "1", "direction": "compression", "rate_N_mm": r,
                 "rate_u_N_mm": 0.05, "speed_m_s": v, "at_displacement_m": x,
                 "thermal_time_constant_s": 4.0, "thermal_time_constant_source": "run record",
                 "thermal_state": "between isothermal and adiabatic", "stroke_time_s": 3.0,
                 "stroke_time_over_tau": 0.75, "status": "ok"}
                for v, r, x in rows
            ]
        )  # fmt: skip

    (apart,) = [f.message for f in spring_rate_findings(rates(-0.022)) if f.severity == "warning"]
    assert "spring rates at 2 stroke speeds" in apart and "different displacements" in apart
    assert "(at -22.0 mm)" in apart and "(at +0.0 mm)" in apart
    (same,) = [f.message for f in spring_rate_findings(rates(0.0)) if f.severity == "warning"]
    assert "different displacements" not in same and "(at " not in same

"""Blow-off fit, friction, spring and loop tables against hand calculations and the thesis."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from rigctl.analysis import characteristics as C
from rigctl.analysis.conditioning import kinematics
from rigctl.analysis.pipeline import valve_open_states
from rigctl.analysis.regions import find_regions, match_segments
from rigctl.model.damping import damping_force
from rigctl.model.params import StrutParams

from . import _synth as S

#: thesis eq. 4.4 by hand: P_vfc = K·preload/A_m = 21.99 N/mm · 0.60 mm / 3 mm² = 4.398 MPa,
#: times the 32 mm piston (804.25 mm²) = 3537 N in compression; 0.50 mm preload: 2948 N rebound
BLOWOFF_COMPRESSION_N = 21.99e3 * 0.60e-3 / 3e-6 * math.pi / 4 * 0.032**2
BLOWOFF_REBOUND_N = 21.99e3 * 0.50e-3 / 3e-6 * math.pi / 4 * 0.032**2
SPEEDS = np.array([0.02, 0.05, 0.1, 0.2, 0.3, 0.5, 0.8, 1.0])
#: an envelope with three velocities below the 0 A knees (about 0.1 m/s)
KNEE_SPEEDS = np.array([0.02, 0.04, 0.06, 0.08, 0.15, 0.2, 0.3, 0.5, 0.8, 1.0])


def test_hand_numbers():
    assert pytest.approx(3537.1, abs=0.1) == BLOWOFF_COMPRESSION_N
    assert pytest.approx(2947.6, abs=0.1) == BLOWOFF_REBOUND_N


@pytest.mark.parametrize("current", [0.0, 0.3])
def test_blowoff_force_from_noisy_points(current):
    p = StrutParams()
    rng = np.random.default_rng(int(current * 10))
    for sign, expected in ((1.0, BLOWOFF_COMPRESSION_N), (-1.0, BLOWOFF_REBOUND_N)):
        force = sign * damping_force(sign * KNEE_SPEEDS, current, p)
        noisy = force * (1 + rng.normal(0, 0.01, force.size))
        fit = C.fit_blowoff(KNEE_SPEEDS, noisy)
        assert fit.status == "ok"
        assert fit.force_N == pytest.approx(expected, rel=0.03)
        assert fit.force_ci_N[0] <= fit.force_N <= fit.force_ci_N[1]


@pytest.mark.parametrize("current", [0.6, 1.0, 1.5])
def test_blowoff_not_reached_is_not_invented(current):
    # at 0.6 and 1.0 A two points at most are past the knee, at 1.5 A none: never "ok"
    p = StrutParams()
    force = damping_force(SPEEDS, current, p)
    assert C.fit_blowoff(SPEEDS, force).status != "ok"


def test_blowoff_table_signs_and_flutter():
    p = StrutParams()
    area = p.piston_area_m2
    rows = []
    for sign, direction in ((1.0, "compression"), (-1.0, "rebound")):
        for v in KNEE_SPEEDS:
            f = float(damping_force(sign * v, 0.0, p))
            # 50 kPa of fluctuation near the knee, 5 kPa elsewhere
            near = abs(abs(f) - (BLOWOFF_COMPRESSION_N if sign > 0 else BLOWOFF_REBOUND_N)) < 400
            rows.append(
                {
                    "direction": direction,
                    "cvv_current_A": 0.0,
                    "accumulators": "1",
                    "velocity_m_s": sign * v,
                    "force_N": f,
                    "p_strut_fluctuation_Pa": 5e4 if near else 5e3,
                }
            )
    table, _ = C.blowoff_table(pd.DataFrame(rows), area)
    comp = table[table.direction == "compression"].iloc[0]
    reb = table[table.direction == "rebound"].iloc[0]
    assert comp.blowoff_force_N == pytest.approx(BLOWOFF_COMPRESSION_N, rel=0.001)
    assert reb.blowoff_force_N == pytest.approx(-BLOWOFF_REBOUND_N, rel=0.003)
    assert comp.flutter_N == pytest.approx(5e4 * area)
    assert comp.flutter_ratio == pytest.approx(10.0)
    assert comp.blowoff_velocity_m_s > 0 > reb.blowoff_velocity_m_s


#: a rebound valve with hysteresis, stated in closed form (magnitudes): the closed branch
#: F = a·v + b·v² (a CVV orifice and a laminar passage) until the force reaches the opening
#: force; a stroke that opened the valve runs on the open branch, a line from the reseat force
#: (where the closed branch reaches it) with a small slope. Steady strokes at one speed each:
#: closed while F_closed(v) < opening, open from there on
HYST_A, HYST_B = 3000.0, 1.5e5  # N·s/m, N·s²/m²
HYST_OPEN_N, HYST_RESEAT_N = 2200.0, 1800.0
HYST_OPEN_SLOPE = 600.0  # N·s/m
HYST_SPEEDS = np.array(
    [0.015, 0.04, 0.06, 0.08, 0.1, 0.104, 0.108, 0.112, 0.12, 0.14, 0.2, 0.3, 0.4, 0.5, 0.6, 0.85]
)
HYST_SE_N = 0.2


def _hysteretic_rebound(opening_N: float, seed: int) -> pd.DataFrame:
    closed = HYST_A * HYST_SPEEDS + HYST_B * HYST_SPEEDS**2
    v_reseat = (-HYST_A + math.sqrt(HYST_A**2 + 4 * HYST_B * HYST_RESEAT_N)) / (2 * HYST_B)
    opened = HYST_RESEAT_N + HYST_OPEN_SLOPE * (HYST_SPEEDS - v_reseat)
    force = np.where(closed < opening_N, closed, opened)
    force = force + np.random.default_rng(seed).normal(0.0, HYST_SE_N, force.size)
    return pd.DataFrame(
        {
            "direction": "rebound",
            "cvv_current_A": 0.4,
            "accumulators": "1",
            "velocity_m_s": -HYST_SPEEDS,
            "force_N": -force,
            "force_se_N": HYST_SE_N,
            "status": "ok",
            "p_strut_fluctuation_Pa": 5e3,
        }
    )


def test_a_force_that_falls_with_speed_is_no_knee_and_bounds_the_opening_force():
    """Hysteresis: the closed valve carries 2073.6 N at 108 mm/s (its highest point below the
    2200 N opening), the strokes from 112 mm/s on run open at 1807 N and up. A knee fitted
    through both branches is the reseat point, below a force the closed valve carried; the
    row is not "ok", says where the force fell and gives 2073.6 N as the least opening force."""
    closed_top = HYST_A * 0.108 + HYST_B * 0.108**2
    assert closed_top == pytest.approx(2073.6)
    table, findings = C.blowoff_table(_hysteretic_rebound(HYST_OPEN_N, 1), 1e-3)
    row = table.iloc[0]
    assert row.status.startswith("not single-valued: the force falls with speed, from 2073")
    assert "at 0.108 m/s to 1807" in row.status and "hysteresis" in row.status
    assert math.isnan(row.blowoff_force_N)
    assert row.opening_force_at_least_N == pytest.approx(-closed_top, abs=4 * HYST_SE_N)
    assert row.opening_force_at_least_N >= -HYST_OPEN_N
    # the F–V force accuracy (2 %/√3) is in its ±
    accuracy = 0.02 / math.sqrt(3) * closed_top
    assert row.opening_force_at_least_se_N == pytest.approx(accuracy, rel=0.01)
    assert row.opening_force_at_least_velocity_m_s == pytest.approx(-0.108)
    assert row.opening_force_at_least_n_points == 1
    assert [f.topic for f in findings] == ["blowoff"]
    assert "2073" in findings[0].message and "rebound 0.40 A" in findings[0].message


def test_the_same_valve_without_hysteresis_keeps_its_knee():
    """Control: opening at the reseat force, the curve has one knee at 1800 N (0.1 m/s)."""
    table, findings = C.blowoff_table(_hysteretic_rebound(HYST_RESEAT_N, 1), 1e-3)
    row = table.iloc[0]
    assert row.status == "ok"
    assert row.blowoff_force_N == pytest.approx(-HYST_RESEAT_N, rel=0.005)
    assert math.isnan(row.opening_force_at_least_N)
    assert findings == []


@pytest.fixture(scope="module")
def synth():
    samples, segments = S.make_run([0.01, 0.05, 0.2, 0.5], stroke=0.08)
    samples = valve_open_states(samples, {})[0]
    kin = kinematics(samples, S.RATE_HZ, 50.0)
    regions, _ = match_segments(find_regions(samples, kin), segments)
    return samples, segments, regions, kin


def test_friction_static_and_dynamic(synth):
    samples, _, regions, kin = synth
    table, summary, findings = C.friction_tables(
        samples, regions, S.AREA_M2, kin.velocity, delays_compensated=True
    )
    assert not findings
    by = summary.set_index("direction")
    # Coulomb friction by construction: 30 N compression, -80 N rebound at every speed
    assert by.loc["compression", "dynamic_N"] == pytest.approx(S.FRICTION_C_N, abs=2)
    assert by.loc["rebound", "dynamic_N"] == pytest.approx(-S.FRICTION_R_N, abs=2)
    assert C.dynamic_friction(summary)["rebound"] == pytest.approx(-S.FRICTION_R_N, abs=2)
    assert len(table) == len(regions)
    # the strokes start at 30 m/s² (not recorded in these markers): only the 10 mm/s strokes,
    # which cruise within the 20 ms the acceleration is estimated over, pass as gentle; one
    # breakaway each way is too few for a static value
    assert list(by["static_n_breakaways"]) == [1, 1]
    assert (by["static_status"] != "ok").all()
    # Coulomb friction is flat: the plateau spans 0.05, 0.2 and 0.5 m/s, one region each
    assert list(by["dynamic_n_regions"]) == [3, 3]
    assert (by["dynamic_se_N"] > 0).all()
    assert (by["dynamic_status"] == "ok").all()
    assert (by["status"] != "ok").all()


def test_friction_without_fast_regions_says_so(synth):
    samples, _, regions, kin = synth
    slowest = regions[np.abs(regions.velocity_m_s) < 0.02]
    _, summary, _ = C.friction_tables(
        samples, slowest, S.AREA_M2, kin.velocity, delays_compensated=True
    )
    assert summary["dynamic_N"].isna().all()
    assert summary["dynamic_status"].str.contains("no region between 0.04 and 0.5").all()
    assert (summary["status"] != "ok").all()


def test_spring_table_matches_the_gas_law(synth):
    samples, _, regions, _ = synth
    table, _ = C.spring_table(samples, regions, S.AREA_M2)
    assert set(table["accumulators"]) == {"2"}
    expected = S.spring_pressure(table["displacement_m"].to_numpy()) * S.AREA_M2
    # bin mean of a convex curve vs the curve at the bin's mean displacement: well under 1 %
    np.testing.assert_allclose(table["spring_force_N"], expected, rtol=0.005)
    # the load cell sits above the spring in compression (friction + damping), below in rebound
    comp = table[table.direction == "compression"]
    reb = table[table.direction == "rebound"]
    assert (comp.loadcell_force_N > comp.spring_force_N).all()
    assert (reb.loadcell_force_N < reb.spring_force_N).all()


def test_loop_energy_is_friction_plus_damping_work(synth):
    samples, segments, _, _ = synth
    table, findings = C.loop_table(samples, segments)
    assert not findings
    assert list(table["status"]) == ["ok"] * 4
    # hand calculation for the 0.01 m/s cycle over 80 mm: friction (30 + 80) N × 0.08 m = 8.8 J;
    # damping C·v²·stroke·2 = 4000 · 1e-4 · 0.16 = 0.064 J (the ramps change it by < 1 %)
    slow = table[table.speed_m_s == 0.01].iloc[0]
    assert slow.energy_J == pytest.approx(8.8 + 0.064, rel=0.01)
    # 0.5 m/s: the cruise carries C v² = 1000 N both ways over 80 mm less the two 4.2 mm ramps
    fast = table[table.speed_m_s == 0.5].iloc[0]
    assert fast.energy_J > 8.8 + 2 * 1000 * 0.07


def test_loop_with_a_gap_has_no_energy(synth):
    samples, segments, _, _ = synth
    s = samples.drop(index=range(5000, 5010)).reset_index(drop=True)
    table, findings = C.loop_table(s, segments)
    assert "gap" in table.loc[0, "status"]
    assert math.isnan(table.loc[0, "energy_J"])
    assert any("cycle 0" in f.message for f in findings)


# --- Stribeck friction, spikes, blow-off of other shapes ----------------------------------------

#: a Stribeck law unlike the reference model's look-up: |F| = tanh(|v|/V_EPS) ·
#: (F_D + (F_S - F_D)·exp(-|v|/V_S)) [N]
STRIBECK = {"compression": (110.0, 35.0), "rebound": (160.0, 75.0)}  # (F_S, F_D)
V_S = 0.03
V_EPS = 1e-3


def stribeck(v: np.ndarray) -> np.ndarray:
    fs = np.where(v >= 0, STRIBECK["compression"][0], STRIBECK["rebound"][0])
    fd = np.where(v >= 0, STRIBECK["compression"][1], STRIBECK["rebound"][1])
    return np.sign(v) * np.tanh(np.abs(v) / V_EPS) * (fd + (fs - fd) * np.exp(-np.abs(v) / V_S))


def stribeck_peak(direction: str) -> float:
    """The largest |F| of the law, on a fine grid of the formula (the breakaway truth)."""
    v = np.linspace(1e-5, 0.05, 200_001) * (1 if direction == "compression" else -1)
    return float(np.max(np.abs(stribeck(v))))


@pytest.fixture(scope="module")
def stribeck_run():
    """_synth's strut with the Stribeck law instead of Coulomb friction, strokes from rest at
    0.5 m/s² (a friction procedure's gentle start), two cycles per speed."""
    samples, segments = S.make_run([0.05, 0.1, 0.15, 0.05, 0.1, 0.15], stroke=0.06, accel=0.5)
    x = samples["setpoint"].to_numpy()
    v = np.concatenate(([0.0], np.diff(x) * S.RATE_HZ))
    force = samples["force"].to_numpy() - S.friction(v) + stribeck(v)
    samples = valve_open_states(samples.assign(force=force), {})[0]
    kin = kinematics(samples, S.RATE_HZ, 50.0)
    regions, _ = match_segments(find_regions(samples, kin), segments)
    return samples, regions, kin


def test_static_friction_is_the_breakaway_peak(stribeck_run):
    samples, regions, kin = stribeck_run
    _, summary, _ = C.friction_tables(
        samples, regions, S.AREA_M2, kin.velocity, delays_compensated=True
    )
    by = summary.set_index("direction")
    for direction, sign in (("compression", 1), ("rebound", -1)):
        assert by.loc[direction, "static_N"] == pytest.approx(
            sign * stribeck_peak(direction), abs=10
        )
        # dynamic: the plateau of the law over the tested 0.05, 0.1, 0.15 m/s is at 0.15 m/s
        # (0.1 m/s is 2.2 N above it, outside the 2 N plateau); the exp term is e^-5 there
        f_d = STRIBECK[direction][1] + (STRIBECK[direction][0] - STRIBECK[direction][1]) * (
            math.exp(-0.15 / V_S)
        )
        assert by.loc[direction, "dynamic_N"] == pytest.approx(sign * f_d, abs=3)
        assert by.loc[direction, "static_n_breakaways"] == 6
        assert by.loc[direction, "static_status"] == "ok"


def test_a_load_cell_spike_moves_friction_by_a_few_newton(stribeck_run):
    samples, regions, kin = stribeck_run
    table0, summary0, _ = C.friction_tables(
        samples, regions, S.AREA_M2, kin.velocity, delays_compensated=True
    )
    force = samples["force"].to_numpy().copy()
    # one 4 kN spike inside the first region, one inside the first breakaway window
    r = regions.iloc[0]
    force[(int(r.start) + int(r.stop)) // 2] += 4000.0
    force[int(r.start) - 30] += 4000.0
    spiked = samples.assign(force=force)
    table1, summary1, _ = C.friction_tables(
        spiked, regions, S.AREA_M2, kin.velocity, delays_compensated=True
    )
    assert table1["friction_N"].iat[0] == pytest.approx(table0["friction_N"].iat[0], abs=1.0)
    assert table1["n_rejected"].iat[0] >= table0["n_rejected"].iat[0] + 1
    for col in ("static_N", "dynamic_N"):
        np.testing.assert_allclose(summary1[col], summary0[col], atol=2.0)


def orifice_free_curve(v: np.ndarray, f_b: float, v_b: float) -> np.ndarray:
    """A damper that is not of the orifice shape: laminar + turbulent passage below the knee,
    a softening valve above (its slope falls with opening)."""
    k1, k2 = 0.6 * f_b / v_b, 0.4 * f_b / v_b**2
    above = f_b + 0.3 * f_b / v_b * (v - v_b) - 0.05 * f_b / v_b**2 * (v - v_b) ** 2
    return np.where(v <= v_b, k1 * v + k2 * v * v, above)


ENVELOPE_SPEEDS = np.array([0.02, 0.04, 0.06, 0.08, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5, 0.6, 0.8, 1.0])


@pytest.mark.parametrize(("f_b", "v_b"), [(1170.0, 0.12), (2000.0, 0.25), (3090.0, 0.45)])
def test_blowoff_of_a_curve_that_is_not_orifice_shaped(f_b, v_b):
    rng = np.random.default_rng(int(f_b))
    force = orifice_free_curve(ENVELOPE_SPEEDS, f_b, v_b)
    noisy = force + rng.normal(0, 2.0, force.size)
    fit = C.fit_blowoff(ENVELOPE_SPEEDS, noisy)
    # the softening branch's slope 0.3·f_b/v_b - 0.1·f_b/v_b²·(v - v_b) turns negative past
    # v = 4·v_b: the 1170 N curve falls from 0.48 m/s on (to 598 N at 1 m/s), no damper's
    # steady force; its knee is still the rising part's, but not "ok"
    if ENVELOPE_SPEEDS[-1] > 4 * v_b:
        assert fit.status.startswith("not single-valued above the knee"), fit.status
        assert "the knee is fitted on the 10 test speeds up to 0.5 m/s" in fit.status
    else:
        assert fit.status == "ok", fit.status
    assert fit.force_N == pytest.approx(f_b, rel=0.03)
    assert fit.velocity_m_s == pytest.approx(v_b, rel=0.05)
    assert fit.force_ci_N[1] - fit.force_ci_N[0] <= 2 * C.KNEE_CI_FRACTION * fit.force_N


def test_spring_run_points_give_no_blowoff():
    # four points at 5 and 20 mm/s (a spring run): two velocities cannot show a knee
    v = np.array([0.005, 0.005, 0.02, 0.02])
    f = np.array([0.3, 0.25, 1.1, 1.2])
    fit = C.fit_blowoff(v, f)
    assert fit.status != "ok"
    assert "distinct velocities" in fit.status


def test_blowoff_on_a_straight_line_is_not_claimed():
    # a linear damper: no knee anywhere
    fit = C.fit_blowoff(ENVELOPE_SPEEDS, 3000.0 * ENVELOPE_SPEEDS)
    assert fit.status != "ok"


def test_blowoff_table_leaves_out_points_that_are_not_ok():
    rows = []
    for v in ENVELOPE_SPEEDS:
        rows.append(
            {
                "direction": "compression",
                "cvv_current_A": 0.6,
                "accumulators": "1",
                "velocity_m_s": v,
                "force_N": float(orifice_free_curve(np.array([v]), 2000.0, 0.25)[0]),
                "p_strut_fluctuation_Pa": 5e3,
                "status": "ok",
            }
        )
    # an aborted stroke's wild point, marked as not a measurement
    rows.append({**rows[-1], "velocity_m_s": 1.2, "force_N": 28600.0, "status": "no value"})
    table, _ = C.blowoff_table(pd.DataFrame(rows), S.AREA_M2)
    row = table.iloc[0]
    assert row.n_points == len(ENVELOPE_SPEEDS)
    assert row.blowoff_force_N == pytest.approx(2000.0, rel=0.03)
    assert row.status == "ok"
    assert row.blowoff_force_ci_low_N <= row.blowoff_force_N <= row.blowoff_force_ci_high_N


def test_spring_bins_reject_a_pressure_spike_and_carry_their_error(synth):
    samples, _, regions, _ = synth
    table0, _ = C.spring_table(samples, regions, S.AREA_M2)
    slow = regions[np.abs(regions.velocity_m_s) <= C.SPRING_MAX_SPEED_M_S].iloc[0]
    k = (int(slow.start) + int(slow.stop)) // 2
    p = samples["p_acc2_oil"].to_numpy().copy()
    p[k] += 5e6  # 5 MPa glitch on the accumulator transducer: 4 kN as a spring force
    table1, _ = C.spring_table(samples.assign(p_acc2_oil=p), regions, S.AREA_M2)
    np.testing.assert_allclose(table1["spring_force_N"], table0["spring_force_N"], atol=0.5)
    assert table1["n_rejected"].sum() == table0["n_rejected"].sum() + 1
    # white noise of 4 kPa on p_acc2_oil: σ·A/√n per bin (±25 % for a residual-based estimate)
    # where the gas spring is nearly straight over a 2 mm bin; never below it (where it curves,
    # the residuals about the bin's line grow and the error with them)
    expected = 4e3 * S.AREA_M2 / np.sqrt(table0["n_used"].to_numpy())
    se = table0["spring_force_se_N"].to_numpy()
    straight = table0["displacement_m"].to_numpy() < 0.008
    np.testing.assert_allclose(se[straight], expected[straight], rtol=0.25)
    assert (se >= 0.75 * expected).all()
    assert (table0["status"] == "ok").all()


@pytest.mark.parametrize("n", [3, 5, 9])
def test_the_median_s_standard_error_of_a_few_values_covers_the_truth(n):
    """Breakaway peaks are few (a friction procedure starts two or three strokes each way from
    rest): their median's ±2 SE must hold the true centre about as often as a t interval of so
    few values does (82 % for three, 88 % for five), not 65 % (the MAD of three values is the
    smaller distance from the middle one). Truth: draws of N(0, 3 N), seed fixed."""
    from rigctl.analysis.characteristics import _median_se

    rng = np.random.default_rng(7)
    draws = 4000
    held = 0
    for _ in range(draws):
        median, se, count = _median_se(rng.normal(0.0, 3.0, n))
        assert count == n
        held += abs(median) <= 2 * se
    assert held / draws >= 0.85


def power_knee(v: np.ndarray, k=3200.0, n=0.85, v_b=0.28, ratio=0.3) -> np.ndarray:
    """F = k·v^n up to a sharp knee at v_b, then a straight line of ``ratio`` times the slope
    below it: a damper of another shape than the fit's, with its knee between two test
    speeds."""
    f_b = k * v_b**n
    return np.where(v <= v_b, k * v**n, f_b + ratio * n * k * v_b ** (n - 1) * (v - v_b))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_knee_whose_velocity_the_speeds_do_not_pin_down_is_not_ok(seed):
    """Speeds 0.2 and 0.3 m/s either side of a knee at 0.28 m/s: the fit puts the knee about
    8 % high in velocity and 2-3 % high in force (the power law is not the fit's shape); with
    the shape across the gap the force interval is ±7-8 %, beyond the 5 % of an "ok" knee. Not
    "ok", and both intervals hold the truth."""
    speeds = np.array([0.01, 0.05, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5, 0.6])
    rng = np.random.default_rng(seed)
    fit = C.fit_blowoff(speeds, power_knee(speeds) + rng.normal(0.0, 0.5, speeds.size))
    assert fit.status.startswith("uncertain: 95 % interval"), fit.status
    assert fit.velocity_ci_m_s[0] <= 0.28 <= fit.velocity_ci_m_s[1]
    f_true = float(power_knee(np.array([0.28]))[0])
    assert fit.force_ci_N[0] <= f_true <= fit.force_ci_N[1]


def test_strokes_commanded_at_the_quasi_static_limit_count_whichever_side_they_measure():
    """Strokes at 20 mm/s measure 0.0200001 m/s one run and 0.0199999 m/s the next: both are
    quasi-static (the 1 % tolerance); 20.5 mm/s and 40 mm/s are not. The regions let in above
    the limit are named in a finding."""
    regions = pd.DataFrame({"velocity_m_s": [0.0200001195, -0.0200002777, 0.0199999, 0.0205, 0.04]})
    slow = C.spring_regions(regions)
    assert list(slow.index) == [0, 1, 2]
    n_over, fastest = C.spring_over_limit(slow)
    assert n_over == 2 and fastest == pytest.approx(0.0200002777)
    (finding,) = C.spring_tolerance_findings(n_over, fastest)
    assert "2 region(s)" in finding.message and "20.2 mm/s" in finding.message


def test_a_knee_beyond_the_searchable_speeds_of_exact_points_is_not_resolved():
    # an independent bench's 20 kHz run, rebound at 1.1 A: its F–V points as measured (|v| m/s,
    # |F| N), scatter about 0.2 N; its valve's knee is at 0.4377 m/s, 2352.7 N, so only two
    # speeds lie above it and a parabola there needs three: the fit's best break sits at the
    # end of the speeds it may search, the 0.42 m/s point below the knee. With points this
    # exact no other velocity was inside the fit's interval, and the knee came out "ok" at
    # that point's force, 2170.4 N [2121, 2219], 180 N off (at 2.5 kHz the same speeds give
    # "not resolved")
    speeds = np.array([0.0400011, 0.0800032, 0.1300110, 0.2000235, 0.3000548, 0.4201116,
                       0.6002574, 0.8506838])  # fmt: skip
    force = np.array([29.10546, 95.50912, 231.17555, 519.32751, 1129.73390, 2170.49225,
                      2432.14618, 2552.95783])  # fmt: skip
    fit = C.fit_blowoff(speeds, force, np.full(speeds.size, 0.2))
    assert fit.status.startswith("not resolved"), (fit.status, fit.force_N)

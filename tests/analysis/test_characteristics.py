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


def test_hand_numbers():
    assert pytest.approx(3537.1, abs=0.1) == BLOWOFF_COMPRESSION_N
    assert pytest.approx(2947.6, abs=0.1) == BLOWOFF_REBOUND_N


@pytest.mark.parametrize("current", [0.0, 0.3, 0.6])
def test_blowoff_force_from_noisy_points(current):
    p = StrutParams()
    rng = np.random.default_rng(int(current * 10))
    for sign, expected in ((1.0, BLOWOFF_COMPRESSION_N), (-1.0, BLOWOFF_REBOUND_N)):
        force = sign * damping_force(sign * SPEEDS, current, p)
        noisy = force * (1 + rng.normal(0, 0.01, force.size))
        fit = C.fit_blowoff(SPEEDS, noisy)
        assert fit is not None
        assert fit.force_N == pytest.approx(expected, rel=0.03)


@pytest.mark.parametrize("current", [1.0, 1.5])
def test_blowoff_not_reached_is_not_invented(current):
    # at 1.0 A only the 1 m/s point is (just) past the knee, at 1.5 A none: no blow-off number
    p = StrutParams()
    force = damping_force(SPEEDS, current, p)
    assert C.fit_blowoff(SPEEDS, force) is None


def test_blowoff_table_signs_and_flutter():
    p = StrutParams()
    area = p.piston_area_m2
    rows = []
    for sign, direction in ((1.0, "compression"), (-1.0, "rebound")):
        for v in SPEEDS:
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


@pytest.fixture(scope="module")
def synth():
    samples, segments = S.make_run([0.01, 0.05, 0.2, 0.5], stroke=0.08)
    samples = valve_open_states(samples, {})[0]
    kin = kinematics(samples, S.RATE_HZ, 50.0)
    regions, _ = match_segments(find_regions(samples, kin), segments)
    return samples, segments, regions


def test_friction_static_and_dynamic(synth):
    samples, _, regions = synth
    table, summary, findings = C.friction_tables(samples, regions, S.AREA_M2)
    assert not findings
    by = summary.set_index("direction")
    # Coulomb friction by construction: 30 N compression, -80 N rebound at every speed
    assert by.loc["compression", "dynamic_N"] == pytest.approx(S.FRICTION_C_N, abs=2)
    assert by.loc["rebound", "dynamic_N"] == pytest.approx(-S.FRICTION_R_N, abs=2)
    assert by.loc["compression", "static_N"] == pytest.approx(S.FRICTION_C_N, abs=3)
    assert C.dynamic_friction(summary)["rebound"] == pytest.approx(-S.FRICTION_R_N, abs=2)
    assert len(table) == len(regions)


def test_friction_without_fast_regions_says_so(synth):
    samples, _, regions = synth
    slow = regions[np.abs(regions.velocity_m_s) < 0.1]
    _, summary, _ = C.friction_tables(samples, slow, S.AREA_M2)
    assert summary["dynamic_N"].isna().all()
    assert summary["status"].str.contains("dynamic value unknown").all()


def test_spring_table_matches_the_gas_law(synth):
    samples, _, regions = synth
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
    samples, segments, _ = synth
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
    samples, segments, _ = synth
    s = samples.drop(index=range(5000, 5010)).reset_index(drop=True)
    table, findings = C.loop_table(s, segments)
    assert "gap" in table.loc[0, "status"]
    assert math.isnan(table.loc[0, "energy_J"])
    assert any("cycle 0" in f.message for f in findings)

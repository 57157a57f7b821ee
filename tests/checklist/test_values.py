"""The computed values of the checklist against the thesis, hand calculations and CoolProp."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rigctl.checklist import (
    charge_stroke_m,
    compute,
    equivalent_gauge_pressure_Pa,
    gas_mass_kg,
    gauge_pressure_Pa,
    static_force_N,
)
from rigctl.rig.config import default_rig_path, load_rig
from tests.helpers.coolprop import PropsSI

P_ATM = 101_325.0
T_REF = 293.15


def _values(rig=None, answers=None):
    rig = rig or load_rig(None)
    return compute(rig.model, rig.limits, answers or {})


def test_strokes_from_the_prototype_rig_file_are_the_thesis_strokes():
    # thesis 3.4.1 steps 6 and 7: 34.31 mm (0.04 l) and 137.27 mm (0.16 l)
    values = _values(load_rig(default_rig_path()))
    assert values.quantities["acc2_stroke"].value * 1e3 == pytest.approx(34.31, abs=0.01)
    assert values.quantities["acc1_stroke"].value * 1e3 == pytest.approx(137.27, abs=0.01)


def test_strokes_follow_the_rig_file_not_constants(tmp_path: Path):
    # hand calculation: A = pi/4 * 0.032^2 = 804.248 mm^2;
    # acc 2: (67.594 - 40) ml / 804.248 mm^2 = 34.311 mm; acc 1: (300 - 160) ml -> 174.076 mm
    text = (
        default_rig_path()
        .read_text(encoding="utf-8")
        .replace("[model]\n", "[model]\nacc2_volume_m3 = 67.594e-6\nacc1_volume_m3 = 300.0e-6\n", 1)
    )
    rig_file = tmp_path / "rig.toml"
    rig_file.write_text(text, encoding="utf-8")
    values = _values(load_rig(rig_file))
    assert values.quantities["acc2_stroke"].value * 1e3 == pytest.approx(34.311, abs=0.001)
    assert values.quantities["acc1_stroke"].value * 1e3 == pytest.approx(174.076, abs=0.001)


def test_static_force_of_the_charge():
    # 6.5 MPa * pi/4 * (0.032 m)^2 = 5227.6 N ("a static force of 5 kN", thesis 3.4.1)
    values = _values()
    assert values.quantities["acc2_static_force"].value == pytest.approx(5227.6, abs=0.5)
    assert static_force_N(6.5e6, math.pi / 4 * 0.032**2) == pytest.approx(5227.6, abs=0.5)


def test_stroke_needs_a_gas_volume_inside_the_accumulator():
    with pytest.raises(ValueError):
        charge_stroke_m(40e-6, 50e-6, 8e-4)
    with pytest.raises(ValueError):
        charge_stroke_m(60e-6, 40e-6, 0.0)


@pytest.mark.parametrize(
    ("gauge_Pa", "T_K"),
    [(6.6e6, 297.15), (6.5e6, 313.15), (6.5e6, 278.15), (6.45e6, 293.15)],
)
def test_charge_at_another_temperature_matches_coolprop(gauge_Pa: float, T_K: float):
    # independent: CoolProp's reference EOS for nitrogen (Span et al. 2000), isochoric from
    # the measured state to the reference temperature (closed accumulator: same mass, volume)
    density = PropsSI("D", "P", gauge_Pa + P_ATM, "T", T_K, "Nitrogen")
    ref = PropsSI("P", "D", density, "T", T_REF, "Nitrogen") - P_ATM
    got = equivalent_gauge_pressure_Pa(gauge_Pa, T_K, T_REF, P_ATM)
    assert got == pytest.approx(ref, rel=1e-3)
    # the correction itself (tens to hundreds of kPa) within 2 % of CoolProp's
    if abs(ref - gauge_Pa) > 1e3:
        assert got - gauge_Pa == pytest.approx(ref - gauge_Pa, rel=0.02)


def test_gas_mass_and_compression_match_coolprop():
    # 6.5 MPa gauge in 40 ml at 20 °C
    density = PropsSI("D", "P", 6.5e6 + P_ATM, "T", T_REF, "Nitrogen")
    assert gas_mass_kg(6.5e6, 40e-6, T_REF, P_ATM) == pytest.approx(density * 40e-6, rel=3e-3)
    # pre-charge 1.5 MPa in 67.594 ml compressed isothermally to 40 ml
    m = PropsSI("D", "P", 1.5e6 + P_ATM, "T", T_REF, "Nitrogen") * 67.594e-6
    expected = PropsSI("P", "D", m / 40e-6, "T", T_REF, "Nitrogen") - P_ATM
    m_bwr = gas_mass_kg(1.5e6, 67.594e-6, T_REF, P_ATM)
    assert gauge_pressure_Pa(m_bwr, 40e-6, T_REF, P_ATM) == pytest.approx(expected, rel=3e-3)


def test_shown_values_for_a_charge_made_warm():
    answers = {
        "acc2_stroke": {"stroke_mm": 0.0343},
        "acc2_charge": {"gas_temperature_C": 297.15, "pressure_MPa": 6.6e6},
    }
    values = _values(answers=answers)
    q = values.quantities
    # both the reading and its equivalent at the reference temperature
    assert q["acc2_charge_pressure_measured"].value == 6.6e6
    assert q["acc2_charge_pressure_ref"].value < 6.6e6
    # gas volume set by the stroke made: 67.594 ml - 34.30 mm * 804.248 mm^2 = 40.008 ml
    assert q["acc2_gas_volume_actual"].value == pytest.approx(40.008e-6, abs=0.002e-6)
    over = values.model_overrides()
    assert over["acc2_charge_pressure_Pa"] == q["acc2_charge_pressure_ref"].value
    assert over["acc2_gas_volume_m3"] == q["acc2_gas_volume_actual"].value
    assert over["charge_temperature_K"] == T_REF
    assert "acc1_charge_pressure_Pa" not in over


def test_aim_at_a_warm_gas_gives_the_target_at_the_reference_temperature():
    values = _values(answers={"acc1_charge": {"gas_temperature_C": 303.15}})
    aim = values.quantities["acc1_charge_target_at_T"].value
    assert aim > 6.5e6
    assert equivalent_gauge_pressure_Pa(aim, 303.15, T_REF, P_ATM) == pytest.approx(6.5e6, rel=1e-9)


@settings(max_examples=40, deadline=None)
@given(
    gauge=st.floats(min_value=0.5e6, max_value=20e6),
    t=st.floats(min_value=263.15, max_value=353.15),
)
def test_temperature_conversion_round_trips_and_is_monotonic(gauge: float, t: float):
    there = equivalent_gauge_pressure_Pa(gauge, t, T_REF, P_ATM)
    back = equivalent_gauge_pressure_Pa(there, T_REF, t, P_ATM)
    assert back == pytest.approx(gauge, rel=1e-7)
    # a closed charge read warmer than the reference is lower at the reference, and vice versa
    if t > T_REF + 0.01:
        assert there < gauge
    elif t < T_REF - 0.01:
        assert there > gauge


def test_physics_docstring_examples():
    import doctest

    from rigctl.checklist import _physics

    result = doctest.testmod(_physics)
    assert result.attempted >= 2
    assert result.failed == 0

from __future__ import annotations

import math

import pytest

from rigctl.errors import ConfigError
from rigctl.rig.config import default_rig_path, load_rig

#: every channel declared: three sensors fitted, the accumulators' pressures not
SENSORS = """
[sensors.displacement]
range_mm = [-125, 125]
filter_Hz = 400
filter_order = 2
[sensors.force]
range_N = [-49000, 49000]
filter_Hz = 400
filter_order = 2
[sensors.p_strut]
range_MPa = [0, 50]
filter_Hz = 256
filter_order = 2
[sensors.p_acc1_oil]
present = false
[sensors.p_acc1_gas]
present = false
[sensors.p_acc2_oil]
present = false
[sensors.p_acc2_gas]
present = false
"""
#: lines the sensor block adds before the rest of MINIMAL
_S = SENSORS.count("\n") - 1

MINIMAL = (
    """
name = "minimal"
"""
    + SENSORS[1:]
    + """[actuator]
stroke_min_mm = -100
stroke_max_mm = 100
velocity_max_mm_s = 1000
accel_max_mm_s2 = 10000
force_max_kN = 25
[daq]
rate_Hz = 2000
[limits]
force_max_kN = 20
displacement_min_mm = -90
displacement_max_mm = 90
pressure_max_MPa = 30
velocity_max_mm_s = 1000
"""
)


def test_default_rig_is_the_thesis_prototype():
    rig = load_rig()
    assert rig.daq_rate_hz == 2000.0
    assert rig.actuator.force_max_N == 25e3  # 25 kN Schenck hydropulse, thesis 3.1
    assert math.isclose(rig.model.piston_diameter_m, 0.032)
    # the simulated strut differs from the nominal model
    assert rig.sim_truth.acc1_charge_pressure_Pa != rig.model.acc1_charge_pressure_Pa
    assert rig.sensors["p_strut"].filter_hz == 256.0  # thesis 3.2
    assert rig.sensors["force"].filter_hz == 400.0
    assert default_rig_path().is_file()


def test_units_are_converted_once(tmp_path):
    path = tmp_path / "rig.toml"
    path.write_text(MINIMAL)
    rig = load_rig(path)
    assert rig.limits.displacement_max_m == pytest.approx(0.09)
    assert rig.limits.pressure_max_Pa == pytest.approx(30e6)
    assert rig.limits.force_max_N == pytest.approx(20e3)
    assert not rig.sensors["p_acc2_gas"].present  # declared present = false


@pytest.mark.parametrize(
    ("extra", "field", "line"),
    [
        ("velocty_max_mm_s = 3\n", "limits.velocty_max_mm_s", 17),
        ("cvv_current_max_A = 2.0\n", "limits.cvv_current_max_A", 17),
    ],
)
def test_bad_keys_name_file_line_and_field(tmp_path, extra, field, line):
    path = tmp_path / "rig.toml"
    path.write_text(MINIMAL + extra)
    with pytest.raises(ConfigError) as info:
        load_rig(path)
    assert info.value.field == field
    assert info.value.line == line + _S
    assert str(path) in str(info.value)


def test_limit_beyond_actuator_envelope_is_refused(tmp_path):
    path = tmp_path / "rig.toml"
    path.write_text(MINIMAL.replace("force_max_kN = 20", "force_max_kN = 30"))
    with pytest.raises(ConfigError) as info:
        load_rig(path)
    assert info.value.field == "limits.force_max_kN"
    assert info.value.value == 30


def test_a_unit_not_accepted_says_which_are(tmp_path):
    path = tmp_path / "rig.toml"
    path.write_text(MINIMAL.replace("pressure_max_MPa = 30", "pressure_max_psi = 4000"))
    with pytest.raises(ConfigError) as info:
        load_rig(path)
    assert info.value.field == "limits.pressure_max_psi"
    assert info.value.line == 15 + _S
    assert info.value.allowed == "pressure_max_MPa | pressure_max_bar | pressure_max_Pa"


def test_a_misspelt_required_key_is_reported_where_it_is(tmp_path):
    path = tmp_path / "rig.toml"
    path.write_text(MINIMAL.replace("velocity_max_mm_s", "velocty_max_mm_s", 1))
    with pytest.raises(ConfigError) as info:
        load_rig(path)
    assert info.value.field == "actuator.velocty_max_mm_s"
    assert info.value.line == 6 + _S
    assert info.value.hint == "did you mean 'velocity_max_mm_s'?"

"""Every channel's sensor is declared in the rig file: fitted (range, filter cut-off and order)
or not (``present = false``). A section that is just missing is an error, never "not fitted"."""

from __future__ import annotations

import math
import re

import pytest

from rigctl.errors import ConfigError
from rigctl.rig.config import default_rig_path, load_rig

PROTOTYPE = default_rig_path().read_text(encoding="utf-8")


def _without_section(text: str, name: str) -> str:
    """``text`` with the ``[sensors.<name>]`` section (header and keys) cut out."""
    return re.sub(rf"\[sensors\.{name}\]\n(?:[^\[\n].*\n)*\n?", "", text)


def test_a_missing_sensor_section_names_the_file_and_the_section(tmp_path):
    path = tmp_path / "rig.toml"
    path.write_text(_without_section(PROTOTYPE, "p_strut"))
    with pytest.raises(ConfigError) as info:
        load_rig(path)
    err = info.value
    assert err.file == path
    assert err.field == "sensors.p_strut"
    assert "[sensors.p_strut] is missing" in err.message
    assert "present = false" in (err.hint or "")


def test_a_rig_file_without_sensors_is_refused(tmp_path):
    path = tmp_path / "rig.toml"
    head, _, tail = PROTOTYPE.partition("[sensors.displacement]")
    path.write_text(head + "[can]" + tail.partition("[can]")[2])
    with pytest.raises(ConfigError) as info:
        load_rig(path)
    assert "[sensors] is missing" in info.value.message


def test_a_sensor_declared_absent_needs_no_range_or_filter(tmp_path):
    path = tmp_path / "rig.toml"
    text = _without_section(PROTOTYPE, "p_strut").replace(
        "[can]", "[sensors.p_strut]\npresent = false\n\n[can]"
    )
    path.write_text(text)
    rig = load_rig(path)
    assert not rig.sensors["p_strut"].present
    assert "p_strut" not in rig.present_sensors()
    cal = rig.calibration_metadata()
    # nothing is recorded for a sensor that is not there but the fact itself
    assert cal["p_strut.present"] == "false"
    assert not any(k.startswith("p_strut.") and k != "p_strut.present" for k in cal)
    assert "p_strut" not in rig.metadata()["sensors_present"].split(",")


@pytest.mark.parametrize("key", ["filter_Hz", "filter_order", "range_MPa"])
def test_a_fitted_sensor_states_its_range_and_filter(tmp_path, key):
    path = tmp_path / "rig.toml"
    section = PROTOTYPE.index("[sensors.p_acc1_oil]")
    line_start = PROTOTYPE.index(f"\n{key} =", section) + 1
    line_end = PROTOTYPE.index("\n", line_start) + 1
    path.write_text(PROTOTYPE[:line_start] + PROTOTYPE[line_end:])
    with pytest.raises(ConfigError) as info:
        load_rig(path)
    assert info.value.field == f"sensors.p_acc1_oil.{key}"
    assert "present = false" in (info.value.hint or "")


def test_the_prototype_records_every_filter_for_the_analysis():
    cal = load_rig().calibration_metadata()
    # thesis 3.2: displacement and force low-passed at 400 Hz, the pressures at 256 Hz
    assert float(cal["force.filter_Hz"]) == 400.0
    assert float(cal["p_strut.filter_Hz"]) == 256.0
    for name in ("displacement", "force", "p_strut", "p_acc1_oil", "p_acc2_gas"):
        assert cal[f"{name}.present"] == "true"
        assert int(cal[f"{name}.filter_order"]) >= 1
        assert math.isfinite(float(cal[f"{name}.range_max"]))

"""The rig file's [sim.*] and [plausibility] sections: what they switch, and bad input."""

from __future__ import annotations

import numpy as np
import pytest

from rigctl.errors import ConfigError
from rigctl.rig.base import TrajectorySegment
from rigctl.rig.config import load_rig
from rigctl.rig.sim import SimRig
from tests.conftest import run_cli

BASE = load_rig().source_text


def _rig(tmp_path, text):
    path = tmp_path / "rig.toml"
    path.write_text(text)
    return path


def test_packaged_rig_has_every_effect_on_and_says_so():
    rig = load_rig()
    md = rig.sim_effects.metadata()
    for name in ("coil", "cvv", "blowoff", "valve_block", "actuator"):
        assert md[f"{name}.enabled"] == "true"
    info = SimRig(rig).info()
    assert info["sim.blowoff.mass_kg"] == "0.012"
    assert "BenchStrut" in info["strut_model"]
    assert rig.plausibility.source == "rig file"


def test_a_section_switched_off_records_the_command_exactly(tmp_path):
    text = BASE.replace("[sim.coil]\n", "[sim.coil]\nenabled = false\n")
    rig = load_rig(_rig(tmp_path, text))
    assert rig.sim_effects.coil is None and rig.sim_effects.cvv is not None
    b = SimRig(rig)
    b.open()
    b.arm()
    b.submit(TrajectorySegment(0, 0.0, 0.0, 5.0, 0.1, 0.7, True, False))
    s = b.poll(0.05).samples
    assert np.all(s["cvv_current"][s["daq_time_ns"] > 0] == 0.7)


@pytest.mark.parametrize(
    ("old", "new", "field", "message"),
    [
        ("resistance_ohm = 7.2\n", "", "sim.coil.resistance_ohm", "missing"),
        ("mass_g = 12.0", "mass_g = 0.01", "sim.blowoff.mass_g", "out of range"),
        ("stop_mm = 0.5", "stop_mm = 0.1", "sim.blowoff.stop_mm", "travel stop"),
        ("area_gain = 0.98", "area_gain = 0.98\nareagain = 1", "sim.cvv.areagain", "unknown key"),
        (
            "integral_time_ms = 200.0",
            "integral_time_Hz = 5",
            "sim.actuator.integral_time_Hz",
            "unit",
        ),
        ("frozen_ms = 50.0", "frozen_ms = -1", "plausibility.frozen_ms", "out of range"),
    ],
)
def test_bad_sections_name_file_field_and_line(tmp_path, old, new, field, message):
    assert old in BASE
    path = _rig(tmp_path, BASE.replace(old, new, 1))
    with pytest.raises(ConfigError, match=message) as err:
        load_rig(path)
    assert err.value.field == field
    assert str(path) in str(err.value.file)


def test_bad_section_is_exit_2_without_a_traceback(tmp_path):
    path = _rig(tmp_path, BASE.replace("supply_V = 12.0", 'supply_V = "twelve"'))
    r = run_cli("plan", "procedures/smoke.toml", "--rig", path)
    assert r.returncode == 2
    assert "sim.coil.supply_V" in r.stderr and "Traceback" not in r.stderr

"""A parameter file's ``[standard_error]`` table: read apart from the values, checked strictly."""

from __future__ import annotations

from pathlib import Path

import pytest

from rigctl.errors import ParameterError
from rigctl.model.params import StrutParams, read_param_file, read_standard_errors

TEXT = """# an identified strut
friction_peak_velocity_m_s = 0.004
thermal_time_constant_s = 5.9

[standard_error]
friction_peak_velocity_m_s = 0.001   # read off the figure to about 1 mm/s
thermal_time_constant_s = 0.3
"""


def _toml(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "strut.toml"
    path.write_text(text, encoding="utf-8")
    return path


def test_the_table_states_uncertainties_and_is_not_a_value(tmp_path: Path) -> None:
    path = _toml(tmp_path, TEXT)
    assert read_standard_errors(path) == {
        "friction_peak_velocity_m_s": 0.001,
        "thermal_time_constant_s": 0.3,
    }
    values, _ = read_param_file(path)
    assert values == {"friction_peak_velocity_m_s": 0.004, "thermal_time_constant_s": 5.9}
    p = StrutParams.from_toml(path)
    assert p.friction_peak_velocity_m_s == 0.004 and p.thermal_time_constant_s == 5.9


def test_the_model_table_form_takes_it_too(tmp_path: Path) -> None:
    path = _toml(
        tmp_path, "[model]\noil_volume_m3 = 3.1e-4\n[standard_error]\noil_volume_m3 = 2e-5\n"
    )
    assert read_standard_errors(path) == {"oil_volume_m3": 2e-5}
    assert StrutParams.from_toml(path).oil_volume_m3 == 3.1e-4


def test_a_file_without_the_table_states_none(tmp_path: Path) -> None:
    assert read_standard_errors(_toml(tmp_path, "oil_volume_m3 = 3.1e-4\n")) == {}


@pytest.mark.parametrize(
    ("line", "message", "value"),
    [
        ("friction_decay_velocity_m_s = -0.01", "finite and not negative", -0.01),
        ("friction_decay_velocity_m_s = nan", "finite and not negative", None),
        ("friction_decay_velocity_m_s = 'x'", "must be a number", "x"),
        ("friction_decay_velocity_m_s = false", "must be a number", False),
        ("friction_decay_velocty_m_s = 0.01", "unknown model parameter", 0.01),
        ("friction_enabled = 0.01", "a switch", 0.01),
    ],
)
def test_bad_entries_name_file_line_field_and_value(
    tmp_path: Path, line: str, message: str, value: object
) -> None:
    path = _toml(tmp_path, TEXT + line + "\n")
    for read in (read_standard_errors, read_param_file, StrutParams.from_toml):
        with pytest.raises(ParameterError) as exc:
            read(path)
        err = exc.value
        assert message in err.message
        assert err.file == path and err.line == 8
        assert err.field == "standard_error." + line.split(" =")[0]
        if value is not None:
            assert err.value == value


def test_a_table_is_needed(tmp_path: Path) -> None:
    with pytest.raises(ParameterError) as exc:
        read_standard_errors(_toml(tmp_path, "standard_error = 0.1\n"))
    assert exc.value.field == "standard_error" and exc.value.line == 1

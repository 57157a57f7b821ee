"""A parameter file (``--params``) or ``--fix`` with a value in the wrong unit is refused with
the file, line, field, value, the plausible range and the reading(s) in other units of the
field's unit that would be plausible: ``6.4`` Pa "did you mean 6.4 MPa = 6.4e6 Pa?"."""

from __future__ import annotations

import pytest

from tests.conftest import ROOT, run_cli

SMOKE = ROOT / "sample_runs" / "20261216T190022Z-smoke.mcap"


def _said(res) -> str:
    return " ".join((res.stdout + res.stderr).split())


def test_charge_pressure_in_mpa_is_refused_with_the_reading_in_pa(tmp_path):
    path = tmp_path / "strut.toml"
    path.write_text("thermal_time_constant_s = 5.0\nacc1_charge_pressure_Pa = 6.4\n")
    for command in (("params",), ("damping", "--current", "0.6")):
        res = run_cli("model", *command, "--params", path, columns=200)
        assert res.returncode == 2, res.stdout + res.stderr
        said = _said(res)
        assert f"{path}:2: acc1_charge_pressure_Pa:" in said
        assert "(got 6.4;" in said
        assert "allowed 100000 <= acc1_charge_pressure_Pa <= 5e7 [Pa]" in said
        # 1 MPa = 1e6 Pa, 1 bar = 1e5 Pa: both readings are plausible charges
        assert "did you mean 6.4 MPa = 6.4e6 Pa or 6.4 bar = 640000 Pa?" in said
        assert "Traceback" not in said


@pytest.mark.parametrize(
    ("line", "meant"),
    [
        # the thesis prototype's values, each written in the unit of its source
        ("piston_diameter_m = 32", "32 mm = 0.032 m"),
        ("acc2_gas_volume_m3 = 40", "40 cm3 = 4e-5 m3"),
        ("acc1_gas_volume_m3 = 0.16", "0.16 l = 0.00016 m3"),
        ("acc2_charge_pressure_Pa = 65", "65 bar = 6.5e6 Pa"),
        ("oil_bulk_modulus_Pa = 1500", "1500 MPa = 1.5e9 Pa"),
        ("blowoff_seat_area_m2 = 3", "3 mm2 = 3e-6 m2"),
        ("blowoff_spring_rate_N_m = 21.99", "21.99 N/mm = 21990 N/m"),
        ("blowoff_preload_compression_m = 0.6", "0.6 mm = 0.0006 m"),
        ("friction_peak_velocity_m_s = 5", "5 mm/s = 0.005 m/s"),
        ("sv10_delay_c0_s = 41.908", "41.908 ms = 0.041908 s"),
        ("oil_density_kg_m3 = 0.87", "0.87 g/cm3 = 870 kg/m3"),
        # outside the physical range already: 20 °C = 293.15 K
        ("charge_temperature_K = 20", "20 °C = 293.15 K"),
    ],
)
def test_each_unit_gets_its_own_readings(tmp_path, line, meant):
    path = tmp_path / "p.toml"
    path.write_text(line + "\n")
    res = run_cli("model", "params", "--params", path, columns=200)
    assert res.returncode == 2, res.stdout
    said = _said(res)
    assert f"{path}:1: {line.split()[0]}:" in said
    # the first reading offered (others may follow: 0.6 mm or 0.6 cm are both plausible)
    assert f"did you mean {meant}" in said


def test_no_hint_when_no_other_unit_reads_plausibly(tmp_path):
    path = tmp_path / "p.toml"
    path.write_text("acc1_charge_pressure_Pa = 60e6\n")  # above the 50 MPa transducers
    res = run_cli("model", "params", "--params", path, columns=200)
    assert res.returncode == 2
    assert "physical range" in _said(res) and "did you mean" not in _said(res)


def test_a_plausible_other_strut_is_accepted(tmp_path):
    path = tmp_path / "p.toml"
    path.write_text("acc1_charge_pressure_Pa = 2.0e6\npiston_diameter_m = 0.05\n")
    res = run_cli("model", "params", "--params", path, columns=200)
    assert res.returncode == 0, res.stderr


def test_identify_fix_in_the_wrong_unit_is_refused_before_reading_runs(tmp_path):
    res = run_cli(
        "identify", SMOKE, "--out", tmp_path / "s.toml", "--fix", "acc2_charge_pressure_Pa=6.5",
        columns=200,
    )  # fmt: skip
    assert res.returncode == 2
    said = _said(res)
    assert "--fix acc2_charge_pressure_Pa:" in said
    assert "did you mean 6.5 MPa = 6.5e6 Pa" in said


def test_model_params_lists_the_range_a_file_may_give(tmp_path):
    res = run_cli("model", "params", columns=200)
    assert res.returncode == 0, res.stderr
    row = next(ln for ln in res.stdout.splitlines() if "acc1_charge_pressure_Pa" in ln)
    assert "100000 <= x <= 5e+07" in row

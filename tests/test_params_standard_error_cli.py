"""A ``[standard_error]`` entry of a ``--params`` file needs its value in the same file (else
the value used is the nominal one, which the SE is not of), except the friction look-up's
shape, whose SE of the nominal value identify carries; refused by every command that reads it,
naming the file, line and key."""

from __future__ import annotations

from tests.conftest import ROOT, run_cli

SMOKE = ROOT / "sample_runs" / "20261216T190022Z-smoke.mcap"


def _said(res) -> str:
    return " ".join((res.stdout + res.stderr).split())


def test_a_standard_error_without_its_value_is_refused(tmp_path):
    path = tmp_path / "p_seonly.toml"
    path.write_text("[standard_error]\nfriction_dynamic_compression_N = 1\n")
    for cmd in (
        ("model", "damping", "--current", "0.5", "--params", path),
        ("analyze", SMOKE, "--params", path, "--no-figures", "--out", tmp_path / "a"),
    ):
        res = run_cli(*cmd, columns=400)
        assert res.returncode == 2, res.stdout + res.stderr
        said = _said(res)
        assert f"{path}:2: standard_error.friction_dynamic_compression_N: a standard error of a " \
            "value the file does not give" in said  # fmt: skip
        assert "the value used would be the nominal one" in said
        assert "standard errors: 1 read" not in said and "Traceback" not in said
    assert not (tmp_path / "a").exists()


def test_the_look_ups_shape_takes_an_se_of_its_nominal_value(tmp_path):
    path = tmp_path / "shape.toml"
    path.write_text("[standard_error]\nfriction_peak_velocity_m_s = 0.001\n")
    res = run_cli("model", "damping", "--current", "0.5", "--params", path, columns=400)
    assert res.returncode == 0, res.stderr

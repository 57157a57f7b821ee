"""The values a ``--params`` file does not give are said to be nominal, by name, by the
commands that take --params (analyze, model)."""

from __future__ import annotations

from tests.conftest import ROOT, run_cli

SMOKE = ROOT / "sample_runs" / "20261216T190022Z-smoke.mcap"


def _said(res) -> str:
    return " ".join((res.stdout + res.stderr).split())


def test_the_values_a_file_does_not_give_are_said_to_be_nominal(tmp_path):
    path = tmp_path / "p_missing.toml"
    path.write_text("friction_dynamic_compression_N = 34.0\n")
    res = run_cli("model", "damping", "--current", "0.5", "--params", path, columns=2000)
    assert res.returncode == 0, res.stderr
    said = _said(res)
    assert (
        f"nominal, because {path} does not give them: 45 value(s) from the thesis prototype: "
        "piston_diameter_m, acc1_gas_volume_m3," in said
    )
    nominal = said.split("does not give them:")[1]
    assert "friction_dynamic_rebound_N" in nominal
    assert "friction_dynamic_compression_N" not in nominal

    res = run_cli(
        "analyze", SMOKE, "--params", path, "--no-figures", "--out", tmp_path / "a", columns=2000
    )
    assert res.returncode == 0, res.stderr
    said = _said(res)
    assert (
        f"nominal, because {path} does not give them: 45 value(s) from run metadata "
        "'model_nominal'" in said
    )

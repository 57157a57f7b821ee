"""A NAME=VALUE option (or a one-value option) given twice with different values: refused,
naming both values, before anything is read or run; click alone would keep the last."""

from __future__ import annotations

from tests.conftest import ROOT, run_cli

SMOKE = ROOT / "sample_runs" / "20261216T190022Z-smoke.mcap"


def _said(res) -> str:
    return " ".join((res.stdout + res.stderr).split())


def test_identify_fix_twice_with_different_values_names_both(tmp_path):
    out = tmp_path / "strut.toml"
    res = run_cli(
        "identify", SMOKE, "--out", out,
        "--fix", "thermal_time_constant_s=6.5", "--fix", "thermal_time_constant_s=3.2",
    )  # fmt: skip
    assert res.returncode == 2, res.stdout + res.stderr
    said = _said(res)
    assert "--fix thermal_time_constant_s: given twice, as 6.5 and 3.2" in said
    assert "Traceback" not in said
    assert not out.exists()


def test_export_to_twice_with_different_formats_names_both(tmp_path):
    res = run_cli("export", SMOKE, "--to", "csv", "--to", "mat", "--out", tmp_path / "x")
    assert res.returncode == 2, res.stdout + res.stderr
    assert "--to: given 2 times with different formats: csv, mat" in _said(res)
    assert not (tmp_path / "x").exists()


def test_export_to_once_still_exports(tmp_path):
    res = run_cli("export", SMOKE, "--to", "mat", "--out", tmp_path / "x.mat")
    assert res.returncode == 0, res.stdout + res.stderr
    assert (tmp_path / "x.mat").is_file()


def test_backend_option_twice_names_both_values(tmp_path):
    res = run_cli(
        "run", ROOT / "procedures" / "smoke.toml", "--out", tmp_path,
        "--backend-option", "k=1", "--backend-option", "k=2",
    )  # fmt: skip
    assert res.returncode == 2, res.stdout + res.stderr
    assert "backend option 'k' given twice, as '1' and '2'" in _said(res)
    assert not list(tmp_path.glob("*.mcap"))

"""`rigctl model damping --help` says the force is the pressure drop times the piston area of
the parameters used (32 mm nominal), as the command computes it: with --params giving another
diameter, force / pressure drop is that piston's area."""

from __future__ import annotations

import csv
import io
import math

import pytest

from tests.conftest import run_cli


def test_help_names_the_parameters_piston_area(tmp_path):
    res = run_cli("model", "damping", "--help", columns=200)
    assert res.returncode == 0
    said = " ".join(res.stdout.split())
    assert "the 32 mm piston area" not in said
    assert "times the piston area of the parameters (piston_diameter_m: 32 mm nominal" in said

    params = tmp_path / "d36.toml"
    params.write_text("piston_diameter_m = 0.036\n")
    res = run_cli("model", "damping", "--current", "0.5", "--params", params, "--csv", "-")
    assert res.returncode == 0, res.stderr
    rows = [r for r in csv.DictReader(io.StringIO(res.stdout)) if float(r["delta_p_Pa"]) != 0]
    area = math.pi / 4 * 0.036**2
    for r in rows[:5]:
        assert float(r["force_N"]) / float(r["delta_p_Pa"]) == pytest.approx(area)

"""A constant the run's records do not hold is never taken for the run's: the model record's
missing entries are the thesis prototype's, and no result that needs them passes them off as
measured. Runs of the independent truth bench (tests/truth: a 36 mm plunger, incompressible
oil, a pilot valve with a closed-form knee), the CLI as a user runs it.

* no piston area anywhere (no rig record, a model record without ``piston_diameter_m``):
  ``analyze`` and ``identify`` refuse (exit 2), naming the file, the keys and ``--rig FILE``,
  instead of analysing every force with the thesis' 32 mm;
* a model record without the oil volume and the friction look-up: the oil-compliance
  correction and the friction removal are left out (the truth strut's oil is incompressible:
  the valve-flow velocity is the piston velocity), not applied with the thesis' 0.3 l;
* a model record without the blow-off spring rate and seat area: ``identify`` reports the
  opening pressure (what the knee determines, with its interval) and the preload as derived
  from the thesis' spring and seat, without an SE or interval of its own.
"""

from __future__ import annotations

import csv
import math

import pandas as pd
import pytest

from tests.conftest import run_cli
from tests.truth import plan as P
from tests.truth.bench import Artefacts, generate
from tests.truth.strut import TRUTH

#: one current, so that both knees of a direction are the same knee (the truth's knee force
#: falls with the current; the model's opening pressure does not)
CURRENT_A = 0.75


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    d = tmp_path_factory.mktemp("constants-missing")
    plan = P.damping_plan(currents=(CURRENT_A,))
    no_area = Artefacts(
        rig_record=False, model_record=True, model_record_omit=("piston_diameter_m",)
    )
    return {
        "no_area": generate(d / "no-area.mcap", plan, 2000.0, no_area, seed=41),
        # the rig record (the truth's area) and the truth bench's model record: geometry and
        # charges only, no oil, friction or blow-off valve
        "model": generate(d / "model.mcap", plan, 2000.0, Artefacts(model_record=True), seed=42),
    }


def _rows(path) -> dict[str, dict[str, str]]:
    with open(path, newline="", encoding="utf-8") as fh:
        return {r.get("name") or r["parameter"]: r for r in csv.DictReader(fh)}


def test_analyze_refuses_a_run_that_gives_no_piston_area(runs, tmp_path):
    run = runs["no_area"]
    res = run_cli("analyze", run.path, "--out", tmp_path / "out", "--no-figures", "--no-model")
    assert res.returncode == 2, res.stdout + res.stderr
    text = " ".join(res.stderr.split())
    assert run.path.name in text
    assert "piston_area_m2" in text and "piston_diameter_m" in text
    assert "--rig FILE" in text
    assert "Traceback" not in text
    assert not (tmp_path / "out" / "constants.csv").exists()


def test_identify_refuses_a_run_that_gives_no_piston_area(runs, tmp_path):
    run = runs["no_area"]
    res = run_cli("identify", run.path, "--only", "blowoff", "--out", tmp_path / "s.toml")
    assert res.returncode == 2, res.stdout + res.stderr
    text = " ".join(res.stderr.split())
    assert run.path.name in text and "piston_area_m2" in text and "piston_diameter_m" in text
    assert not (tmp_path / "s.toml").exists()


def test_missing_oil_and_friction_constants_leave_their_corrections_out(runs, tmp_path):
    out = tmp_path / "out"
    res = run_cli("analyze", runs["model"].path, "--out", out, "--no-figures", "--no-model")
    assert res.returncode == 0, res.stdout + res.stderr
    consts = _rows(out / "constants.csv")
    # the area is the rig record's (the truth's), said so
    assert float(consts["piston_area"]["value"]) == pytest.approx(TRUTH.area_m2, rel=1e-9)
    assert consts["piston_area"]["source"] == "run metadata 'rig'"
    for name in ("oil_volume_m3", "friction_static_compression_N"):
        assert consts[name]["source"].startswith("thesis prototype value"), consts[name]
        assert consts[name]["used_for"] == "not used", consts[name]
    findings = pd.read_csv(out / "findings.csv")
    skipped = [m for m in findings["message"].astype(str) if "is not assumed" in m]
    assert any("valve-flow velocity" in m and "oil_volume_m3" in m for m in skipped), skipped
    assert any("keeps the friction" in m and "friction_enabled" in m for m in skipped), skipped
    # incompressible oil: every point's valve-flow velocity is its piston velocity (the
    # thesis' 0.3 l / 1.5 GPa would move it by the pressure rate times the compliance)
    fv = pd.read_csv(out / "fv.csv")
    if "valve_velocity_m_s" in fv.columns:
        vv = fv["valve_velocity_m_s"].to_numpy(float)
        v = fv["velocity_m_s"].to_numpy(float)
        ok = ~pd.isna(vv)
        assert ok.any()
        assert (abs(vv[ok] - v[ok]) <= 1e-12 + 1e-9 * abs(v[ok])).all()


def test_identify_gives_the_opening_pressure_and_the_preload_as_derived(runs, tmp_path):
    run = runs["model"]
    out = tmp_path / "strut.toml"
    res = run_cli("identify", run.path, "--only", "blowoff", "--out", out, columns=100)
    assert res.returncode == 0, res.stdout + res.stderr
    rows = _rows(tmp_path / "strut.identify" / "parameters.csv")
    for direction in ("compression", "rebound"):
        # what the knee determines: its pressure, with an interval that holds the truth
        f_knee, _ = TRUTH.knee(direction, CURRENT_A)
        truth = abs(f_knee) / TRUTH.area_m2
        p = rows[f"blowoff_opening_{direction}_Pa"]
        assert p["status"] == "identified"
        assert float(p["ci95_low"]) <= truth <= float(p["ci95_high"]), (p, truth)
        # what it rests on: the thesis' spring rate and seat area (not in the run's record)
        pre = rows[f"blowoff_preload_{direction}_m"]
        assert pre["status"] == "derived", pre
        assert math.isnan(float(pre["se"])) and math.isnan(float(pre["ci95_low"]))
        assert "blowoff_spring_rate_N_m" in pre["note"] and "thesis prototype" in pre["note"]
    console = " ".join(res.stdout.split())
    assert "derived (1)" in console
    assert "derived, not measured" in console and "blowoff_seat_area_m2" in console
    assert "blowoff: partial" in console
    # the parameter file still gives the model the measured opening pressure, but states no
    # standard error for a preload nobody measured
    text = out.read_text()
    assert "blowoff_preload_compression_m = " in text
    table = text.split("[standard_error]")[-1] if "[standard_error]" in text else ""
    assert "blowoff_preload" not in table

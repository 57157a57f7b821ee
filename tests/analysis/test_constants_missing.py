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
import tempfile
from pathlib import Path

import numpy as np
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


def test_a_rig_file_whose_sensors_differ_from_the_runs_records_is_said_to() -> None:
    """``--rig FILE`` wins over the run's records, and every difference is a warning: a sensor
    the run's calibration record declares not fitted would otherwise read as a lost channel."""
    import re

    from rigctl.analysis.constants import RigFile, resolve_constants
    from rigctl.model.params import StrutParams
    from rigctl.rig.config import default_rig_path, load_rig

    text = default_rig_path().read_text(encoding="utf-8")
    rig = load_rig(default_rig_path())
    # the run's record: accumulator 2 without sensors, the strut pressure behind a 100 Hz filter
    run_text = re.sub(
        r"\[sensors\.(p_acc2_oil|p_acc2_gas)\]\n(?:[^\[\n].*\n)*",
        lambda m: f"[sensors.{m[1]}]\npresent = false\n",
        text,
    )
    path = Path(tempfile.mkdtemp()) / "run-rig.toml"
    path.write_text(run_text, encoding="utf-8")
    run_cal = dict(load_rig(path).calibration_metadata())
    run_cal["p_strut.filter_Hz"] = "100"
    metadata = {"rig": dict(rig.metadata()), "calibration": run_cal}
    given = RigFile("lab.toml", rig.metadata(), rig.calibration_metadata(), StrutParams())
    time_ns = np.arange(1000, dtype=np.int64) * 500_000
    consts = resolve_constants(metadata, time_ns, rig_file=given, model=False)
    texts = [f.message for f in consts.findings if f.topic == "constants"]
    fitted = [t for t in texts if t.startswith("sensors fitted")]
    assert len(fitted) == 1
    assert "p_acc2_oil, p_acc2_gas fitted by the rig file and not by the run's records" in fitted[0]
    cutoff = [t for t in texts if t.startswith("p_strut filter cut-off")]
    assert cutoff == [
        "p_strut filter cut-off: the run's calibration record gives 100 Hz, --rig lab.toml gives "
        f"{float(rig.calibration_metadata()['p_strut.filter_Hz']):g} Hz; the rig file's value is "
        "used"
    ]
    # the same records with the same rig file: nothing to say
    same = resolve_constants(
        {"rig": dict(rig.metadata()), "calibration": dict(rig.calibration_metadata())},
        time_ns,
        rig_file=given,
        model=False,
    )
    assert not [f for f in same.findings if f.topic == "constants"]

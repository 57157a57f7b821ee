"""`rigctl checklist gas-charge --answers FILE.toml`: unattended runs and bad answers files,
through the CLI as a user runs it."""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path

import pytest

from rigctl import __version__
from rigctl.model.params import StrutParams
from rigctl.rig.config import default_rig_path
from tests.checklist._answers_data import full, write_answers
from tests.checklist._cli import run_inprocess
from tests.conftest import run_cli
from tests.helpers.coolprop import PropsSI


def _run(tmp_path: Path, answers: dict, *extra: str, operator: str | None = "A. Tester"):
    """Bad-input cases run the command in-process (same code path, faster)."""
    file = write_answers(tmp_path / "answers.toml", answers, operator=operator)
    out = tmp_path / "charge.json"
    result = run_inprocess("checklist", "gas-charge", "--answers", file, "--out", out, *extra)
    return result, file, out


def _line_of(file: Path, pattern: str, after: str | None = None) -> int:
    lines = file.read_text(encoding="utf-8").splitlines()
    start = 0
    if after is not None:
        start = next(i for i, ln in enumerate(lines) if ln.strip() == after)
    return next(i for i in range(start, len(lines)) if re.match(pattern, lines[i])) + 1


def test_unattended_full_charge_writes_a_complete_record(tmp_path: Path):
    # the whole command as a user runs it: a subprocess
    answers = full()
    answers["acc1_stroke"]["note"] = "floating piston squeaked near the end"
    file = write_answers(tmp_path / "answers.toml", answers)
    out = tmp_path / "charge.json"
    result = run_cli("checklist", "gas-charge", "--answers", file, "--out", out)
    assert result.returncode == 0, result.stderr
    assert str(out) in result.stdout
    record = json.loads(out.read_text(encoding="utf-8"))
    assert record["format"] == "rigctl.gas-charge-record"
    assert record["version"] == 1
    assert record["status"] == "complete"
    assert record["first_unfinished_step"] is None
    assert record["operator"] == "A. Tester"
    assert record["software"]["rigctl"] == __version__
    rig_bytes = default_rig_path().read_bytes()
    assert record["rig"]["sha256"] == hashlib.sha256(rig_bytes).hexdigest()
    assert record["started_utc"] <= record["ended_utc"]
    ids = [s["id"] for s in record["steps"]]
    assert ids[:4] == ["piston_top", "gas_vacuum", "oil_fill", "sensors_valves"]
    assert ids.index("acc2_charge") < ids.index("acc1_precharge")  # 0.04 l first, as the thesis
    for step in record["steps"]:
        assert step["status"] == "done"
        if step["action"] is not None:  # no bench: every action was done by hand
            assert step["action"]["executed_by"] == "operator"
        assert step["started_utc"] <= step["finished_utc"]
    steps = {s["id"]: s for s in record["steps"]}
    vac = steps["gas_vacuum"]["answers"]["vacuum_mbar"]
    assert (vac["value"], vac["unit"], vac["raw"]) == (18000.0, "Pa", "180.0")
    assert [p["answers"]["bubbles"]["value"] for p in steps["oil_fill"]["passes"]] == [
        True,
        True,
        False,
    ]
    assert steps["acc2_stroke"]["computed"]["acc2_stroke"]["unit"] == "m"
    assert [n["text"] for n in steps["acc1_stroke"]["notes"]] == [
        "floating piston squeaked near the end"
    ]
    assert record["computed"]["acc1_stroke"]["value"] == pytest.approx(0.13727, abs=1e-5)
    # the actual charge for the model: 6.6 MPa read at 24 °C, at the reference 20 °C
    over = record["model_overrides"]
    density = PropsSI("D", "P", 6.6e6 + 101325, "T", 297.15, "Nitrogen")
    ref = PropsSI("P", "D", density, "T", 293.15, "Nitrogen") - 101325
    assert over["acc2_charge_pressure_Pa"] == pytest.approx(ref, rel=1e-3)
    assert over["charge_temperature_K"] == 293.15
    # 137.2 mm made instead of 137.27 mm: 0.07 mm * 804.25 mm^2 = 0.056 ml more gas
    assert over["acc1_gas_volume_m3"] == pytest.approx(160.056e-6, abs=0.001e-6)
    assert set(over) == {
        "acc1_charge_pressure_Pa",
        "acc2_charge_pressure_Pa",
        "acc1_gas_volume_m3",
        "acc2_gas_volume_m3",
        "charge_temperature_K",
    }
    assert record["overrides"] == []
    # what `rigctl run/analyze --charge-record` do with it: a valid set of model parameters
    params = StrutParams().replace(over)
    assert params.acc2_charge_pressure_Pa == over["acc2_charge_pressure_Pa"]


def test_unknown_key_is_an_error_with_its_line(tmp_path: Path):
    answers = full()
    answers["acc2_charge"]["presure_MPa"] = 6.5
    result, file, out = _run(tmp_path, answers)
    assert result.returncode == 2
    line = _line_of(file, r"presure_MPa", after="[acc2_charge]")
    assert f"{file}:{line}" in result.stderr
    assert "unknown key" in result.stderr
    assert "pressure_MPa" in result.stderr  # the suggestion
    assert "Traceback" not in result.stderr
    assert not out.exists()


def test_unknown_step_is_an_error_with_its_line(tmp_path: Path):
    answers = full()
    answers["acc3_charge"] = {"pressure_MPa": 6.5}
    result, file, _ = _run(tmp_path, answers)
    assert result.returncode == 2
    line = _line_of(file, r"\[acc3_charge\]")
    assert f"{file}:{line}" in result.stderr
    assert "unknown step" in result.stderr
    assert "acc2_charge" in result.stderr


def test_out_of_range_answer_without_override_fails_before_anything_is_written(tmp_path: Path):
    answers = full()
    answers["acc2_charge"]["pressure_MPa"] = 6.9
    result, file, out = _run(tmp_path, answers)
    assert result.returncode == 2
    err = result.stderr
    line = _line_of(file, r"pressure_MPa", after="[acc2_charge]")
    assert f"{file}:{line}" in err
    assert "acc2_charge.pressure_MPa" in err
    assert "6.9 MPa" in err
    # accepted band: the aim at 24 °C (6.604 MPa by BWR) +- 0.1 MPa
    assert re.search(r"allowed 6\.50\d to 6\.70\d MPa", err), err
    assert "override" in err
    assert not out.exists()


def test_override_with_reason_is_recorded(tmp_path: Path):
    answers = full()
    answers["acc2_charge"]["pressure_MPa"] = 6.9
    reason = "overshot; accepted, the model uses the actual charge"
    answers["acc2_charge"]["override"] = {"pressure_MPa": reason}
    result, _, out = _run(tmp_path, answers)
    assert result.returncode == 0, result.stderr
    record = json.loads(out.read_text(encoding="utf-8"))
    steps = {s["id"]: s for s in record["steps"]}
    (ov,) = steps["acc2_charge"]["overrides"]
    assert ov["input"] == "pressure_MPa"
    assert ov["value"] == 6.9
    assert ov["reason"] == reason
    assert record["overrides"] == [{"step": "acc2_charge", **ov}]
    # the override is the actual charge: it reaches the model
    assert record["model_overrides"]["acc2_charge_pressure_Pa"] > 6.7e6


def test_impossible_reading_is_refused_even_with_an_override(tmp_path: Path):
    answers = full()
    answers["acc1_precharge"]["pressure_MPa"] = 65.0  # beyond the 50 MPa transducers
    answers["acc1_precharge"]["override"] = {"pressure_MPa": "trust me"}
    result, _, out = _run(tmp_path, answers)
    assert result.returncode == 2
    assert "acc1_precharge.pressure_MPa" in result.stderr
    assert "cannot be a reading" in result.stderr
    assert not out.exists()


def test_missing_answer_names_the_step_and_input(tmp_path: Path):
    answers = full()
    del answers["acc1_stroke"]["stroke_mm"]
    result, file, _ = _run(tmp_path, answers)
    assert result.returncode == 2
    assert "acc1_stroke.stroke_mm" in result.stderr
    line = _line_of(file, r"\[acc1_stroke\]")
    assert f"{file}:{line}" in result.stderr


def test_oil_fill_answers_must_end_the_loop(tmp_path: Path):
    answers = full()
    answers["oil_fill"]["bubbles"] = [True, True]
    result, _, _ = _run(tmp_path, answers)
    assert result.returncode == 2
    assert "oil_fill.bubbles[2]" in result.stderr
    assert "run out" in result.stderr


def test_wrong_types_are_errors(tmp_path: Path):
    answers = full()
    answers["piston_top"]["done"] = "yes"
    result, file, _ = _run(tmp_path, answers)
    assert result.returncode == 2
    line = _line_of(file, r"done", after="[piston_top]")
    assert f"{file}:{line}" in result.stderr
    assert "true or false" in result.stderr


def test_a_confirmation_must_be_yes(tmp_path: Path):
    answers = full()
    answers["sensors_valves"]["done"] = False
    result, _, _ = _run(tmp_path, answers)
    assert result.returncode == 2
    assert "sensors_valves.done" in result.stderr


def test_operator_is_required_unattended(tmp_path: Path):
    result, _, _ = _run(tmp_path, full(), operator=None)
    assert result.returncode == 2
    assert "--operator" in result.stderr


def test_an_existing_record_is_never_overwritten(tmp_path: Path):
    out = tmp_path / "charge.json"
    out.write_text("{}", encoding="utf-8")
    result, _, _ = _run(tmp_path, full())
    assert result.returncode == 2
    assert "--resume" in result.stderr
    assert out.read_text(encoding="utf-8") == "{}"


def test_help_states_the_units(tmp_path: Path):
    result = run_cli("checklist", "gas-charge", "--help")
    assert result.returncode == 0
    for unit in ("mbar", "mm", "MPa", "°C"):
        assert unit in result.stdout


def test_resume_refuses_another_rig_file(tmp_path: Path):
    from rigctl.checklist import STEPS, ChargeRecord
    from rigctl.rig.config import load_rig

    # a record left after its first step, started with the packaged rig file
    out = tmp_path / "charge.json"
    record = ChargeRecord.new(out, load_rig(None), STEPS, "A. Tester")
    record.step("piston_top")["status"] = "done"
    record.save()
    other = tmp_path / "other.toml"
    other.write_text(
        default_rig_path().read_text(encoding="utf-8").replace("seed = 1", "seed = 2"),
        encoding="utf-8",
    )
    before = out.read_text(encoding="utf-8")
    result = run_inprocess("checklist", "gas-charge", "--resume", out, "--rig", other)
    assert result.returncode == 2
    assert "not the one this record was started with" in result.stderr
    assert out.read_text(encoding="utf-8") == before


def test_resume_of_something_else_is_an_error(tmp_path: Path):
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "rigctl.gas-charge-record",\n "version": 1,\n', encoding="utf-8")
    result = run_inprocess("checklist", "gas-charge", "--resume", bad)
    assert result.returncode == 2
    assert f"{bad}:3" in result.stderr
    assert "not valid JSON" in result.stderr
    other = tmp_path / "other.json"
    other.write_text('{"format": "something"}', encoding="utf-8")
    result = run_inprocess("checklist", "gas-charge", "--resume", other)
    assert result.returncode == 2
    assert "not a gas-charge record" in result.stderr


def test_an_unknown_key_lists_every_key_its_step_accepts(tmp_path: Path):
    """A stroke answered in inches: the allowed list names ``stroke_mm``, the key to write,
    though the file does not give it (the list named only the keys the file had)."""
    answers = full()
    answers["acc1_stroke"].pop("stroke_mm", None)
    answers["acc1_stroke"]["stroke_in"] = 1.35
    result, _, out = _run(tmp_path, answers)
    assert result.returncode == 2 and "unknown key" in result.stderr
    allowed = " ".join(result.stderr.split())
    assert "stroke_mm" in allowed[allowed.index("allowed") :], result.stderr
    assert not out.exists()

"""The gas-charge record as `rigctl run --charge-record` reads it: a record the checklist wrote
and left incomplete is refused unless the user accepts it, and the run says which charge values
it stands for. The records are written by the checklist itself (not by hand), the runs are real
MCAP files read back."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from rigctl.checklist import new_record
from rigctl.errors import ChecklistError
from rigctl.recording import load_run
from rigctl.rig.config import load_rig
from tests.checklist._answers_data import full, write_answers
from tests.checklist._cli import run_inprocess
from tests.conftest import run_cli

#: a run that takes no time: the bench holds for 0.2 s
SHORT = """
name = "short-hold"
[[step]]
kind = "hold"
label = "hold"
duration_s = 0.2
cvv_current_A = 0.0
accumulators = "1"
"""

#: the charge the thesis prototype is built with (thesis 3.4.1, 4.2: 6.5 MPa in 0.16 l and
#: 0.04 l at 20 °C), which the packaged rig file declares as its nominal model
THESIS_NOMINAL = {
    "acc1_charge_pressure_Pa": 6.5e6,
    "acc1_gas_volume_m3": 0.16e-3,
    "acc2_charge_pressure_Pa": 6.5e6,
    "acc2_gas_volume_m3": 0.04e-3,
    "charge_temperature_K": 293.15,
}


@pytest.fixture
def procedure(tmp_path: Path) -> Path:
    path = tmp_path / "short.toml"
    path.write_text(SHORT)
    return path


def _untouched_record(path: Path) -> Path:
    """A record as the checklist leaves it after the operator's name: nothing charged yet."""
    record = new_record(path, load_rig(None), "A. N.")
    record.save()
    return path


@pytest.fixture(scope="module")
def complete_record(tmp_path_factory) -> Path:
    """A whole unattended charge of the prototype (the answers an operator would give)."""
    folder = tmp_path_factory.mktemp("charge")
    answers = write_answers(folder / "answers.toml", full())
    out = folder / "charge.json"
    result = run_inprocess("checklist", "gas-charge", "--answers", answers, "--out", out)
    assert result.returncode == 0, result.stderr
    return out


def test_an_incomplete_record_is_refused_saying_what_it_lacks(tmp_path, procedure):
    record = _untouched_record(tmp_path / "charge.json")
    out = tmp_path / "runs"
    result = run_inprocess("run", procedure, "--out", out, "--charge-record", record)
    assert result.returncode == 2
    assert "the gas-charge record is not complete" in result.stderr
    assert "status 'incomplete'" in result.stderr
    assert "first unfinished step 'piston_top'" in result.stderr
    assert "model_overrides empty" in result.stderr
    assert "--allow-incomplete-charge" in result.stderr
    assert not out.exists()


def test_a_half_done_charge_names_the_missing_values(tmp_path, procedure, complete_record):
    data = json.loads(complete_record.read_text())
    data["status"] = "incomplete"
    data["first_unfinished_step"] = "acc1_precharge"
    for name in ("acc1_charge_pressure_Pa", "acc1_gas_volume_m3"):
        del data["model_overrides"][name]
    half = tmp_path / "half.json"
    half.write_text(json.dumps(data))
    result = run_inprocess("run", procedure, "--out", tmp_path / "runs", "--charge-record", half)
    assert result.returncode == 2
    assert "model_overrides lacks acc1_charge_pressure_Pa, acc1_gas_volume_m3" in result.stderr
    assert "first unfinished step 'acc1_precharge'" in result.stderr


def test_accepted_incomplete_record_states_each_charge_value_and_its_source(tmp_path, procedure):
    record = _untouched_record(tmp_path / "charge.json")
    out = tmp_path / "runs"
    proc = run_cli(
        "run", procedure, "--out", out, "--charge-record", record, "--allow-incomplete-charge",
        "--no-progress",
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "gas-charge record not complete" in " ".join(proc.stderr.split())
    (run_file,) = out.glob("*.mcap")
    meta = load_run(run_file).metadata["gas_charge"]
    assert meta["json"] == record.read_text()  # still stored whole
    assert meta["status"] == "incomplete"
    assert meta["complete"] == "false"
    assert "first unfinished step 'piston_top'" in meta["incomplete"]
    for name, value in THESIS_NOMINAL.items():
        assert float(meta[name]) == pytest.approx(value, rel=1e-12), name
        assert meta[f"{name}.source"].startswith("rig file (nominal"), name


def test_complete_record_values_are_the_runs_charge(tmp_path, procedure, complete_record):
    out = tmp_path / "runs"
    proc = run_cli(
        "run", procedure, "--out", out, "--charge-record", complete_record, "--no-progress"
    )
    assert proc.returncode == 0, proc.stderr
    assert "not complete" not in proc.stderr
    meta = load_run(next(out.glob("*.mcap"))).metadata["gas_charge"]
    overrides = json.loads(complete_record.read_text())["model_overrides"]
    assert set(overrides) == set(THESIS_NOMINAL)
    assert (meta["status"], meta["complete"], meta["incomplete"]) == ("complete", "true", "")
    for name, value in overrides.items():
        assert float(meta[name]) == value  # repr round trip: exactly the record's number
        assert meta[f"{name}.source"] == "gas-charge record (model_overrides)"


@pytest.mark.parametrize(
    ("record", "message"),
    [
        ({"format": "rigctl.answers"}, "not a gas-charge record"),
        ({"version": 7, "status": "complete"}, "record version not supported"),
        ({"status": "halfway"}, "unknown record status"),
        ({"status": "complete", "model_overrides": {"acc1_charge_pressure_Pa": "high"}},
         "model_overrides must map parameter names to numbers"),
        ({"status": "complete", "model_overrides": {"acc1_charge_pressure_Pa": -1.0}},
         "model_overrides.acc1_charge_pressure_Pa"),
        ({"status": "complete", "model_overrides": {"acc3_charge_pressure_Pa": 6e6}},
         "model_overrides.acc3_charge_pressure_Pa"),
    ],
)  # fmt: skip
def test_one_reading_of_the_record_for_the_run_and_the_analysis(
    tmp_path, procedure, record, message
):
    """The same bad record is the same error (ChecklistError, exit 2) whether the run or the
    analysis reads it."""
    import numpy as np

    from rigctl.analysis.constants import resolve_constants
    from tests.analysis._rigfile import prototype_rig_file

    path = tmp_path / "charge.json"
    path.write_text(json.dumps(record))
    result = run_inprocess("run", procedure, "--out", tmp_path / "runs", "--charge-record", path)
    assert result.returncode == 2
    assert message in result.stderr
    assert not (tmp_path / "runs").exists()
    with pytest.raises(ChecklistError) as err:
        resolve_constants(
            {},
            np.arange(10) * 500_000,
            rig_file=prototype_rig_file(),
            charge_record=path.read_text(),
            charge_source=str(path),
        )
    assert message in str(err.value)

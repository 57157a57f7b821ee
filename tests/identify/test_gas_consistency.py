"""The gas group from several runs: a run the model cannot follow is left out and said to be.

Two runs of the packaged rig's simulated bench, every bench effect on (its [sim.*] sections),
made by `rigctl run` as a user does: short spring strokes with holds (the model follows the gas
pressures there to the transducer noise) and the packaged damping envelope's first two minutes
(its velocity sweeps at the first six currents, 0-0.45 A), whose fast strokes through the valve
block the model does not follow (the bench keeps the oil's compression in a 120 ml chamber
between piston and valve block, the model takes all of it from the valve-block flow): over
them the measured gas pressures fall further and further below the model's, ~150 kPa by the
end. Fitted together without the check, the envelope pulled the charge of accumulator 1 far
outside its interval. Both runs on the packaged rig with its DAQ at 1 kHz
(``sample_runs/rig-1kHz.toml``): the gas fit runs the model over every sample of both runs
dozens of times, and neither the misfit nor the spring run's values depend on the rate. The
truth is the run's own ``sim_truth`` record (the packaged rig's [sim.truth]), never an earlier
output of identify; the tolerances are those of issue 11 (charge ±0.5 %, τ ±10 %).
"""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from rigctl.analysis.model_comparison import params_from_record
from rigctl.recording import load_run
from tests.conftest import ROOT, run_cli
from tests.identify._procedures import SPRING_STROKES

pytestmark = pytest.mark.slow

SPRING = (
    """
name = "gas-strokes"
description = "Spring strokes at two speeds with holds, each accumulator"
start_mm = 0
"""
    + SPRING_STROKES
)

GAS = ("acc1_charge_pressure_Pa", "acc2_charge_pressure_Pa", "thermal_time_constant_s")
TOLERANCE = {
    "acc1_charge_pressure_Pa": 0.005,
    "acc2_charge_pressure_Pa": 0.005,
    "thermal_time_constant_s": 0.10,
}


#: the packaged rig with the DAQ at 1 kHz, nothing else changed
RIG = ROOT / "sample_runs" / "rig-1kHz.toml"
#: the currents of the packaged damping envelope's first two minutes (its first six)
ENVELOPE_CURRENTS_A = "cvv_current_A = [0.0, 0.15, 0.3, 0.35, 0.4, 0.45]"


def _envelope() -> str:
    """procedures/damping-envelope.toml with its sweep cut to its first six currents."""
    text = (ROOT / "procedures" / "damping-envelope.toml").read_text()
    text = text.replace(
        "CVV 0-1.5 A (0.3-1 A in 0.05 A steps)", "CVV 0-0.45 A (its first two minutes)", 1
    )
    head, rest = text.split("cvv_current_A = [", 1)
    _, tail = rest.split("]", 1)
    return head + ENVELOPE_CURRENTS_A + tail


def _run(tmp: Path, name: str, procedure: Path, seed: int) -> Path:
    r = run_cli(
        "run", procedure, "--rig", RIG, "--out", tmp / name, "--seed", str(seed),
        "--no-progress",
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    return sorted((tmp / name).glob("*.mcap"))[-1]


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("gas-consistency")
    spring = tmp / "spring.toml"
    spring.write_text(SPRING)
    envelope = tmp / "damping-envelope.toml"
    envelope.write_text(_envelope())
    return {
        "spring": _run(tmp, "spring", spring, 11),
        "envelope": _run(tmp, "envelope", envelope, 12),
    }


@pytest.fixture(scope="module")
def identified(two_runs, tmp_path_factory):
    out = tmp_path_factory.mktemp("gas-consistency-out") / "strut.toml"
    res = run_cli(
        "identify", two_runs["spring"], two_runs["envelope"], "--only", "gas", "--out", out
    )
    assert res.returncode == 0, res.stderr + res.stdout
    with (out.parent / "strut.identify" / "parameters.csv").open() as fh:
        rows = {r["parameter"]: r for r in csv.DictReader(fh)}
    return out, rows, res.stdout


def test_the_run_the_model_cannot_follow_is_left_out_and_said_to_be(two_runs, identified):
    out, rows, stdout = identified
    envelope = two_runs["envelope"].name
    words = " ".join(stdout.split())
    # the terminal: the status line, the reason with the RMS against the stated noise, and
    # the run's own estimates in the table
    assert f"left out {envelope}: the model cannot follow its gas pressures" in words
    assert "its transducer's stated noise 4 kPa (calibration record)" in words
    assert f"left out of the gas fit: {envelope} (alone)" in words
    alone = words.split(f"left out of the gas fit: {envelope} (alone)", 1)[1]
    assert alone.split()[:3] == ["parameter", "value", "SE"]
    assert "acc1_charge_pressure_Pa" in alone.split("gas: ")[0]
    # the parameter file and the report say it too
    text = out.read_text()
    assert f"# left out of the gas fit: {envelope}: the model cannot follow" in text
    assert "the run alone gives acc1_charge_pressure_Pa" in text
    report = (out.parent / "strut.identify" / "report.html").read_text()
    assert "Runs left out of the fit" in report and envelope in report
    assert "gas pressure (left out of the fit)" in report
    # and the values come from the spring run only
    for name in GAS:
        assert rows[name]["runs"] == two_runs["spring"].name


def test_values_hold_the_truth_with_the_envelope_given(two_runs, identified):
    _, rows, _ = identified
    truth = params_from_record(load_run(two_runs["spring"]).metadata["sim_truth"])
    for name in GAS:
        row, true = rows[name], float(getattr(truth, name))
        assert row["status"] == "identified", row
        assert float(row["value"]) == pytest.approx(true, rel=TOLERANCE[name]), row
        assert float(row["ci95_low"]) <= true <= float(row["ci95_high"]), row


def test_runs_that_disagree_are_not_identified(two_runs, monkeypatch):
    # with the residual check off, the envelope stays in; with two runs neither can be left
    # out for its estimates, and they disagree beyond their SEs: the joint fit, pulled by the
    # envelope's samples, lies more than MAX_SCALE (3) of its SEs from the runs' weighted mean
    from rigctl.identify import _gas
    from rigctl.identify._runs import load_runs

    monkeypatch.setattr(_gas, "MAX_NOISE_RATIO", float("inf"))
    runs, _ = load_runs([two_runs["spring"], two_runs["envelope"]])
    gas = _gas.identify_gas(runs, {})
    assert gas.status == "inconsistent", gas.message
    assert "INCONSISTENT" in gas.message and not gas.left_out
    assert "acc1_charge_pressure_Pa: 2 runs, chi-square" in gas.message
    # the SE carries the scatter of the runs (the PDG scale factor) and says so
    acc1 = next(e for e in gas.estimates if e.name == "acc1_charge_pressure_Pa")
    assert "SE scaled by" in acc1.note

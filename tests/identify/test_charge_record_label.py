"""`rigctl identify` labels a value it does not identify by where it comes from: a charge
pressure the run's gas-charge record gives is "(charge record)", with the record named under
the table, not "(nominal)"; a value of the nominal model stays "(nominal)"."""

from __future__ import annotations

from rigctl.rig.config import default_rig_path, load_rig
from tests.analysis import _synth as S
from tests.checklist._answers_data import full, write_answers
from tests.conftest import ROOT, run_cli

SMOKE = ROOT / "sample_runs" / "20261216T190022Z-smoke.mcap"


def test_charge_pressures_from_the_record_are_labelled_by_it(tmp_path):
    from rigctl.procedure.runner import charge_metadata
    from rigctl.recording import load_run

    write_answers(tmp_path / "answers.toml", full())
    charge = tmp_path / "charge.json"
    res = run_cli(
        "checklist", "gas-charge", "--answers", tmp_path / "answers.toml", "--out", charge
    )
    assert res.returncode == 0, res.stderr
    rig = load_rig(default_rig_path())
    smoke = load_run(SMOKE).metadata
    meta = {k: dict(smoke[k]) for k in ("rig", "conventions", "model_nominal")}
    meta["rig"]["daq_rate_Hz"] = f"{S.RATE_HZ:g}"
    meta["gas_charge"] = charge_metadata(charge.read_text(encoding="utf-8"), rig)
    samples, segments = S.make_run([0.1, 0.3], stroke=0.03)
    run = S.write_mcap(samples, segments, tmp_path / "charged.mcap", meta)

    out = tmp_path / "strut.toml"
    res = run_cli("identify", run, "--only", "gas", "--out", out, columns=120)
    said = res.stdout + res.stderr
    names = ("acc1_charge_pressure_Pa", "acc2_charge_pressure_Pa", "thermal_time_constant_s")
    rows: dict[str, str] = {}
    for line in res.stdout.splitlines():  # the table's row of each: the first line it starts
        if line.split()[:1] and line.split()[0] in names:
            rows.setdefault(line.split()[0], line)
    assert "(charge record)" in rows["acc1_charge_pressure_Pa"], said
    assert "(charge record)" in rows["acc2_charge_pressure_Pa"], said
    assert "(nominal)" in rows["thermal_time_constant_s"], said
    text = " ".join(said.split())
    assert (
        "(charge record) = not identified: the value of the gas-charge record (run metadata "
        "'gas_charge'" in text
    )

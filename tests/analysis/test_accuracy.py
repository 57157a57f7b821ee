"""Accuracy of `rigctl analyze` on runs of the simulated bench whose true strut we set.

The rig file's [sim.truth] makes the simulated strut differ from the nominal model (charge
pressures, blow-off orifice and preload, friction). Every number the analysis extracts is
compared with the TRUE model (the run's ``sim_truth`` record), never with the analysis' own
earlier output: F–V points within 2 % or 20 N (whichever is larger) at every velocity of
0.05 m/s and above, friction within 10 N, spring force within 1 %, blow-off force within 3 %.
Faults (lost samples, a dropped pressure channel, an aborted run) must give results with the
gaps stated.

The runs are short (a few velocities) and made once per session.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from rigctl.analysis.characteristics import valve_velocity
from rigctl.analysis.model_comparison import params_from_record
from rigctl.analysis.pipeline import AnalysisOptions, analyze_run
from rigctl.model.damping import blowoff_points, damping_force
from rigctl.model.friction import friction_force
from tests.analysis._rigfile import rig_file_with_truth
from tests.conftest import run_cli

pytestmark = pytest.mark.slow

#: the simulated strut: differs from the nominal prototype in charge, blow-off and friction
TRUTH = {
    "acc1_charge_pressure_Pa": 6.30e6,
    "acc2_charge_pressure_Pa": 6.60e6,
    "thermal_time_constant_s": 5.8,
    "blowoff_parallel_area_m2": 1.40e-6,
    "blowoff_preload_compression_m": 0.55e-3,
    "friction_static_compression_N": 110.0,
    "friction_dynamic_compression_N": 34.0,
    "friction_dynamic_rebound_N": 76.0,
}

FV_PROCEDURE = """
name = "acc-fv"
description = "F-V points at two CVV currents, both accumulators"
start_mm = 0
[defaults]
accel_m_s2 = 30.0
dwell_s = 0.2
accumulators = "both"
[[step]]
kind = "sweep"
label = "fv"
between_mm = [-45, 45]
velocity_mm_s = [30, 50, 70, 90, 150, 300, 450, 600, 800, 1000]
cvv_current_A = [0.0, 0.6]
order = ["accumulators", "cvv_current", "velocity"]
"""

SLOW_PROCEDURE = """
name = "acc-slow"
description = "Friction and spring: slow strokes, a fast cycle, accumulator 1 slowly"
start_mm = 0
[defaults]
accel_m_s2 = 0.5
dwell_s = 0.3
cvv_current_A = 1.5
accumulators = "2"
[[step]]
kind = "sweep"
label = "friction"
between_mm = [-20, 20]
velocity_mm_s = [5, 15, 50]
[[step]]
kind = "cycle"
label = "dynamic friction"
between_mm = [-20, 20]
velocity_mm_s = 300
accel_m_s2 = 25.0
[[step]]
kind = "cycle"
label = "spring on accumulator 1"
between_mm = [-20, 20]
velocity_mm_s = 15
accumulators = "1"
"""

FAULT_PROCEDURE = """
name = "acc-fault"
description = "Two velocities on accumulator 2 at 0.6 A"
start_mm = 0
[defaults]
accel_m_s2 = 30.0
dwell_s = 0.2
cvv_current_A = 0.6
accumulators = "2"
[[step]]
kind = "sweep"
label = "fv"
between_mm = [-30, 30]
velocity_mm_s = [60, 300]
"""


def _rig_file(path: Path) -> Path:
    return rig_file_with_truth(path, TRUTH)


def _run(tmp: Path, name: str, procedure: str, seed: int, *faults: str):
    """``rigctl run`` as a user types it (in this interpreter: tests/conftest.py run_cli)."""
    proc = tmp / f"{name}.toml"
    proc.write_text(procedure)
    args = [
        "run",
        proc,
        "--rig",
        tmp / "rig.toml",
        "--out",
        tmp / name,
        "--seed",
        str(seed),
        "--no-progress",
    ]
    for f in faults:
        args += ["--fault", f]
    return run_cli(*args)


@pytest.fixture(scope="session")
def sim_runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("sim")
    _rig_file(tmp / "rig.toml")
    # one after another in this process: the worker has numba and the bench loaded already,
    # and the other worker keeps the second core busy
    results = {
        "fv": _run(tmp, "fv", FV_PROCEDURE, 3),
        "slow": _run(tmp, "slow", SLOW_PROCEDURE, 4),
        "lossy": _run(
            tmp,
            "lossy",
            FAULT_PROCEDURE,
            5,
            "lost-samples:fraction=0.01",
            "dropout:channel=p_acc2_oil",
        ),
        "aborted": _run(
            tmp, "aborted", FAULT_PROCEDURE, 6, "dropout:channel=p_strut", "stall:at_s=2.5"
        ),
    }
    runs, codes = {}, {}
    for name, r in results.items():
        codes[name] = r.returncode
        files = sorted((tmp / name).glob("*.mcap"))
        assert files, r.stderr
        runs[name] = files[-1]
    assert codes["fv"] == codes["slow"] == codes["lossy"] == 0, codes
    assert codes["aborted"] != 0  # the lost link aborts the run; the file is finished anyway
    return runs


def _truth_options() -> AnalysisOptions:
    # the model of the comparison IS the true strut: its numbers are the reference
    record = json.dumps({"model_overrides": TRUTH})
    return AnalysisOptions(charge_record=record, charge_source="test truth")


@pytest.fixture(scope="session")
def analyses(sim_runs):
    return {name: analyze_run(path, _truth_options()) for name, path in sim_runs.items()}


def _truth(an):
    params = params_from_record(an.metadata["sim_truth"])
    for k, v in TRUTH.items():
        assert getattr(params, k) == pytest.approx(v)  # the run really simulated our truth
    return params


def _fv_tolerance(true_force):
    return np.maximum(0.02 * np.abs(true_force), 20.0)


def test_fv_points_match_the_true_model(analyses):
    an = analyses["fv"]
    truth = _truth(an)
    fv = an.fv
    assert len(fv) >= 38  # 10 velocities x 2 directions x 2 currents (no approach move)
    # points whose strut pressure clipped (cavitating rebound, next test) are flagged, not scored:
    # there the strut is outside what a valve characteristic describes
    clipped = fv["notes"].str.contains("clipped")
    assert clipped.sum() <= 2
    fast = fv[(np.abs(fv["velocity_m_s"]) >= 0.05) & ~clipped]
    assert len(fast) >= 30
    true = damping_force(valve_velocity(fast), fast["cvv_current_A"].to_numpy(), truth)
    err = np.abs(fast["force_N"].to_numpy() - true)
    assert np.all(err <= _fv_tolerance(true)), fast.assign(true=true, err=err).to_string()
    # the pressure-free load-cell value meets the same bound (nominal friction look-up removed)
    lc = np.abs(fast["force_loadcell_N"].to_numpy() - true)
    assert np.all(lc <= _fv_tolerance(true))


def test_cavitating_rebound_is_flagged_and_falls_back_to_the_load_cell(analyses):
    # 1 m/s rebound at 0 A asks for more pressure drop than the strut has: p_strut clips at 0
    an = analyses["fv"]
    fv = an.fv
    clipped = fv[fv["notes"].str.contains("clipped")]
    assert len(clipped) >= 1
    assert (clipped["force_source"] == "loadcell").all()
    assert any("p_strut" in f.message and "clipped" in f.message for f in an.warnings)


def test_blowoff_forces_match_eq_4_4(analyses):
    an = analyses["fv"]
    truth = _truth(an)
    table = an.blowoff[an.blowoff["status"] == "ok"]
    # both directions at 0 A and 0.6 A: three velocities on each side of every knee
    assert len(table) == 4, an.blowoff.to_string()
    for r in table.itertuples():
        comp, reb = blowoff_points(r.cvv_current_A, truth)
        expected = comp.force_N if r.direction == "compression" else reb.force_N
        assert r.blowoff_force_N == pytest.approx(expected, rel=0.03)
    # by hand, eq. 4.4 with the true 0.55 mm preload: 21.99 N/mm x 0.55 mm / 3 mm² x A_piston
    hand = 21.99e3 * 0.55e-3 / 3e-6 * math.pi / 4 * 0.032**2
    comp0 = table[(table.direction == "compression") & (table.cvv_current_A == 0.0)]
    assert comp0["blowoff_force_N"].iat[0] == pytest.approx(hand, rel=0.03)


def test_friction_matches_the_true_lookup(analyses):
    for name in ("fv", "slow"):
        an = analyses[name]
        truth = _truth(an)
        fr = an.friction
        assert len(fr) >= 10
        true = friction_force(fr["velocity_m_s"].to_numpy(), truth)
        assert np.all(np.abs(fr["friction_N"].to_numpy() - true) <= 10.0)
    # static peaks (the 5 mm/s strokes sit on the true peak velocity) and dynamic values
    by = analyses["slow"].friction_summary.set_index("direction")
    assert by.loc["compression", "static_N"] == pytest.approx(110.0, abs=10)
    assert by.loc["rebound", "static_N"] == pytest.approx(-150.0, abs=10)
    fast = analyses["fv"].friction_summary.set_index("direction")
    assert fast.loc["compression", "dynamic_N"] == pytest.approx(34.0, abs=10)
    assert fast.loc["rebound", "dynamic_N"] == pytest.approx(-76.0, abs=10)


def test_spring_force_matches_the_true_model(analyses):
    an = analyses["slow"]
    sp = an.spring
    assert set(sp["accumulators"]) == {"1", "2"}
    # model_energy_N: the true model (energy equation) driven by the measured displacement
    rel = sp["spring_force_N"] / sp["model_energy_N"] - 1.0
    assert np.all(np.abs(rel) < 0.01), sp.assign(rel=rel).to_string()
    iso = sp["model_isothermal_N"]
    assert iso.notna().all()


def test_charge_record_moves_the_model_onto_the_measurement(sim_runs, tmp_path):
    # the nominal 6.5 MPa model misses the true charge; the charge record's values fix it
    nominal = analyze_run(sim_runs["slow"])
    record = tmp_path / "charge.json"
    record.write_text(
        json.dumps(
            {
                "model_overrides": {
                    "acc1_charge_pressure_Pa": TRUTH["acc1_charge_pressure_Pa"],
                    "acc2_charge_pressure_Pa": TRUTH["acc2_charge_pressure_Pa"],
                }
            }
        )
    )
    charged = analyze_run(
        sim_runs["slow"],
        AnalysisOptions(charge_record=record.read_text(), charge_source=str(record)),
    )

    def spring_err(an):
        sp = an.spring
        return float(np.max(np.abs(sp["spring_force_N"] / sp["model_energy_N"] - 1)))

    assert spring_err(nominal) > 0.01
    assert spring_err(charged) < 0.01
    assert any(str(record) in f.message for f in charged.findings)


def test_lost_samples_and_a_dropped_channel_are_stated_not_hidden(analyses):
    an = analyses["lossy"]
    truth = _truth(an)
    messages = "\n".join(f.message for f in an.warnings)
    assert re.search(r"\d+ gap\(s\) in the sample sequence, \d+ samples lost", messages)
    assert "p_acc2_oil: missing for the whole run" in messages
    assert "p_acc2_oil missing: used p_acc2_gas" in messages
    fv = an.fv
    assert len(fv) >= 4
    true = damping_force(valve_velocity(fv), fv["cvv_current_A"].to_numpy(), truth)
    assert np.all(np.abs(fv["force_N"].to_numpy() - true) <= _fv_tolerance(true))
    # 1 % of the samples lost at random: every cycle has a gap, so no cycle gets an energy
    assert len(an.loops) >= 1
    assert an.loops["status"].str.contains("gap").all()
    assert an.loops["energy_J"].isna().all()


def test_aborted_run_without_strut_pressure(analyses):
    an = analyses["aborted"]
    truth = _truth(an)
    messages = "\n".join(f.message for f in an.warnings)
    assert "p_strut: missing for the whole run" in messages
    assert "unfinished" in messages or "abort" in messages
    fv = an.fv
    assert len(fv) >= 1
    assert (fv["force_source"] == "loadcell").all()
    assert fv["force_pressure_N"].isna().all()
    true = damping_force(valve_velocity(fv), fv["cvv_current_A"].to_numpy(), truth)
    assert np.all(np.abs(fv["force_N"].to_numpy() - true) <= _fv_tolerance(true))
    # friction needs the strut pressure: none is reported rather than a made-up one
    assert an.friction.empty
    assert any("no friction values" in f.message for f in an.warnings)


def test_true_model_reproduces_the_measured_force(analyses):
    # driven by the measured displacement, current and valves, the true strut must reproduce
    # the load cell to within its noise and the sensor chain's filters: RMS below 1 % of range
    cmp = analyses["fv"].comparison.set_index(["scope", "quantity", "segment_kind"])
    stroke = cmp.loc[("samples", "force", "stroke")]
    assert stroke["n"] > 10_000
    assert stroke["nrms"] < 0.01
    # compression: the cavitating rebound point (flagged above) is not a valve characteristic
    points = cmp.loc[("fv_points", "damping_force", "compression")]
    assert points["n"] >= 10 and points["nrms"] < 0.01
    # the nominal model is further off (the strut differs from it): the comparison can tell
    nominal = analyze_run(analyses["fv"].path).comparison.set_index(
        ["scope", "quantity", "segment_kind"]
    )
    assert nominal.loc[("samples", "force", "stroke"), "rms_N"] > stroke["rms_N"]

"""`rigctl analyze` takes every constant from the run's records or `--rig FILE` and says where
each came from; a result whose constant neither gives is refused (exit 2), a skippable
correction is left out and said so. Real MCAP files, the CLI as a user runs it.

The truth is the hand-built strut of ``_synth`` (quadratic damper, isothermal ideal-gas spring,
Coulomb friction): formulas written in that module, not in rigctl.
"""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pandas as pd
import pytest

from rigctl.model.params import StrutParams
from rigctl.rig.config import default_rig_path, load_rig
from tests.conftest import ROOT, run_cli

from . import _synth as S

PROTOTYPE = default_rig_path()
#: the velocities of the hand-built run [m/s]: a slow cycle for the spring, three F–V speeds
VELOCITIES = [0.01, 0.05, 0.2, 0.5]


def _calibration(**absent: bool) -> dict[str, str]:
    """The prototype's calibration record with the named channels declared not fitted."""
    text = PROTOTYPE.read_text(encoding="utf-8")
    for name in absent:
        text = re.sub(
            rf"\[sensors\.{name}\]\n(?:[^\[\n].*\n)*",
            f"[sensors.{name}]\npresent = false\n",
            text,
        )
    return load_rig_text(text).calibration_metadata()


def load_rig_text(text: str):
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "rig.toml"
        path.write_text(text, encoding="utf-8")
        return load_rig(path)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    d = tmp_path_factory.mktemp("constants")
    samples, segments = S.make_run(VELOCITIES, stroke=0.04)
    # a file that says nothing about its rig: no piston area, no sensors, no model
    bare = S.write_mcap(samples, segments, d / "bare.mcap", {"rig": {"daq_rate_Hz": "2000"}})
    # the same strut without a strut pressure sensor, declared so in the run's records
    no_p = samples.assign(p_strut=np.nan)
    model = {name: repr(value) for name, value, _ in StrutParams().items()}
    declared = S.write_mcap(
        no_p,
        segments,
        d / "no_strut_pressure.mcap",
        {
            "calibration": _calibration(p_strut=True, p_acc1_oil=True, p_acc1_gas=True),
            "model_nominal": model,
        },
    )
    # 0 A that reads as -1.1e-16 A (a current computed from a calibrated reading)
    zero, zseg = S.make_run([0.05, 0.2], stroke=0.04, current=0.0)
    zero["cvv_current"] = -1.11e-16
    zero_path = S.write_mcap(zero, zseg, d / "zero_current.mcap")
    return d, bare, declared, zero_path


def test_a_run_without_a_piston_area_is_refused_with_how_to_give_it(runs):
    d, bare, _, _ = runs
    out = d / "bare.out"
    res = run_cli("analyze", bare, "--out", out, "--no-model")
    assert res.returncode == 2, res.stderr
    assert res.stderr.startswith("error:")
    assert "piston_area_m2" in res.stderr and "--rig FILE" in res.stderr
    assert "Traceback" not in res.stderr
    assert not out.exists()  # refused before anything was written


def test_the_model_is_refused_without_the_struts_parameters(runs):
    d, _, _, zero = runs
    # the run records its rig (piston area) but no model; --rig FILE would give one
    res = run_cli("analyze", zero, "--out", d / "zero.model")
    assert res.returncode == 2
    assert "model_nominal" in res.stderr and "--no-model" in res.stderr


def test_rig_file_gives_the_constants_and_the_report_says_so(runs):
    d, bare, _, _ = runs
    out = d / "bare.rig"
    # (no figures: the bare run's are drawn with this rig file in the charge record's test)
    res = run_cli("analyze", bare, "--out", out, "--rig", PROTOTYPE, "--no-model", "--no-figures")
    assert res.returncode == 0, res.stderr
    consts = pd.read_csv(out / "constants.csv").set_index("name")
    # the rig file's [model] is empty: the 32 mm piston is the thesis value it stands for
    area = consts.loc["piston_area"]
    assert float(area["value"]) == pytest.approx(math.pi / 4 * 0.032**2, rel=1e-9)
    assert area["source"].startswith(f"--rig {PROTOTYPE}")
    assert "thesis prototype value" in area["source"]
    assert float(consts.loc["p_strut.filter_cutoff", "value"]) == 256.0  # thesis 3.2
    assert consts.loc["p_strut.filter_cutoff", "source"] == f"--rig {PROTOTYPE} [sensors]"
    page = (out / "report.html").read_text(encoding="utf-8")
    assert "Where each constant came from" in page and "thesis prototype value" in page
    # the forces against the hand-built damper F = C·v·|v| (within the accuracy bar)
    fv = pd.read_csv(out / "fv.csv")
    fast = fv[np.abs(fv["velocity_m_s"]) > 0.03]
    true = S.damping(fast["velocity_m_s"].to_numpy())
    assert np.all(np.abs(fast["force_N"] - true) < np.maximum(0.02 * np.abs(true), 20.0))
    _check_headline(out, res.stdout)


def _check_headline(out, stdout: str) -> None:
    """The headline against the hand-built strut: F = C·v·|v| where measured, the power law
    between two measured velocities where not, nothing beyond; the isothermal spring's rate."""
    head = pd.read_csv(out / "headline_fv.csv")
    comp = head[head["direction"] == "compression"].set_index("reference_velocity_m_s")
    reb = head[head["direction"] == "rebound"].set_index("reference_velocity_m_s")
    for v in (0.05, 0.5):  # measured there
        assert comp.loc[v, "force_N"] == pytest.approx(
            S.C_DAMP * v**2, abs=max(0.02 * S.C_DAMP * v**2, 20)
        )
        assert reb.loc[-v, "force_N"] == pytest.approx(
            -S.C_DAMP * v**2, abs=max(0.02 * S.C_DAMP * v**2, 20)
        )
        assert comp.loc[v, "status"] == "ok" and comp.loc[v, "force_u_N"] > 0
        assert comp.loc[v, "damping_Ns_m"] == pytest.approx(comp.loc[v, "force_N"] / v)
    # 0.3 m/s lies between the 0.2 and 0.5 m/s strokes: the power law through them is the
    # parabola itself (F ∝ v² is one), where the straight line would read 22 % high
    true = S.C_DAMP * 0.3**2
    cell = comp.loc[0.3]
    assert cell["force_N"] == pytest.approx(true, abs=0.02 * true)
    assert cell["status"] == "interpolated"
    # the stated error covers the truth, and the interpolation's part (the log-log curvature
    # through the neighbouring 0.05 m/s condition, nil for a power law) is small but stated
    assert abs(cell["force_N"] - true) <= 2 * cell["force_u_N"]
    assert 0 <= cell["force_interp_u_N"] < 0.02 * true
    assert comp.loc[1.0, "status"] == "outside the range of the F–V points"
    assert np.isnan(comp.loc[1.0, "force_N"])
    assert comp["n_samples"].loc[0.05] > 0
    rates = pd.read_csv(out / "spring_rate.csv", dtype={"accumulators": str})
    rates = rates[rates["accumulators"] == "2"].set_index("direction")
    assert sorted(rates.index) == ["compression", "rebound"]
    # p = p0·V0/(V0 - A·x): dF/dx at x = 0 is p0·A²/V0, in each direction (isothermal)
    true_rate = S.P0_PA * S.AREA_M2**2 / S.V0_M3 * 1e-3
    for rate in (rates.loc["compression"], rates.loc["rebound"]):
        assert rate["rate_N_mm"] == pytest.approx(true_rate, rel=0.01)
        assert rate["rate_u_N_mm"] < 0.01 * true_rate and rate["n_samples"] > 1000
        assert "Spring rate" in stdout and f"{rate['rate_N_mm']:.4g}"[:4] in stdout
    assert "Damping force [N] at velocity [mm/s]" in stdout


def test_without_a_calibration_record_the_filter_correction_is_left_out_and_said(runs):
    d, _, _, _ = runs
    out = d / "bare.nocal"
    model = {name: repr(v) for name, v, _ in StrutParams().items()}
    path = d / "nocal.mcap"
    samples, segments = S.make_run(VELOCITIES, stroke=0.04)
    S.write_mcap(samples, segments, path, {"model_nominal": model})
    # no figures: what is checked is the warning, the headline and the constants (the figures
    # of this strut are drawn for the bare run with a rig file, and are the same without one)
    res = run_cli("analyze", path, "--out", out, "--no-model", "--no-figures")
    assert res.returncode == 0, res.stderr
    assert "filter delays not compensated" in res.stderr
    page = (out / "report.html").read_text(encoding="utf-8")
    # the headline: the first section, above the gaps and warnings
    head = page[page.index('<section id="headline">') : page.index('<section id="findings">')]
    assert "Corrections left out" in head and "filter delays not compensated" in head
    consts = pd.read_csv(out / "constants.csv")
    assert not consts["name"].str.endswith("filter_cutoff").any()
    assert consts.set_index("name").loc["piston_area", "source"] == "run metadata 'rig'"


def test_no_strut_pressure_sensor_is_not_titled_pressure_drop(runs):
    d, _, declared, _ = runs
    out = d / "declared.out"
    res = run_cli("analyze", declared, "--out", out, "--no-model")
    assert res.returncode == 0, res.stderr
    assert "pressure drop" not in res.stdout
    assert "load cell" in res.stdout
    # a sensor declared absent is not a lost one
    assert "p_strut: missing for the whole run" not in res.stderr
    findings = pd.read_csv(out / "findings.csv")
    assert findings["message"].str.contains("p_strut: no sensor fitted").any()
    page = (out / "report.html").read_text(encoding="utf-8")
    assert "Force–velocity (fig. 4.7): pressure drop" not in page
    fv = pd.read_csv(out / "fv.csv")
    assert set(fv["force_source"]) == {"loadcell"}
    # the load-cell force: spring (p_acc2 · A) and the model's friction look-up removed; the
    # hand-built strut's friction is Coulomb (30 / 80 N), the look-up's dynamic level 30 / 80 N
    fast = fv[np.abs(fv["velocity_m_s"]) > 0.15]
    true = S.damping(fast["velocity_m_s"].to_numpy())
    assert np.all(np.abs(fast["force_N"] - true) < np.maximum(0.02 * np.abs(true), 20.0))


def test_zero_current_is_never_negative_zero(runs):
    d, _, _, zero = runs
    out = d / "zero.out"
    res = run_cli("analyze", zero, "--out", out, "--no-model", "--rig", PROTOTYPE)
    assert res.returncode == 0, res.stderr
    for name in ("fv.csv", "blowoff.csv", "headline_fv.csv"):
        written = pd.read_csv(out / name, dtype=str)  # as the file spells them
        assert len(written) and (written["cvv_current_A"] == "0").all(), name
    page = (out / "report.html").read_text(encoding="utf-8")
    assert "-0.00" not in page and "e-16" not in page and ">-0<" not in page
    assert "0.000" in res.stdout and "-0.000" not in res.stdout


def _record(tmp_path, status: str, overrides: dict[str, float]) -> str:
    path = tmp_path / f"charge-{status}.json"
    data = {"status": status, "first_unfinished_step": "acc2" if overrides else "oil"}
    path.write_text(json.dumps(data | {"model_overrides": overrides}), encoding="utf-8")
    return str(path)


def test_the_report_says_exactly_which_charge_values_were_used(runs, tmp_path):
    _, bare, _, _ = runs
    out = tmp_path / "partial"
    record = _record(tmp_path, "incomplete", {"acc1_charge_pressure_Pa": 6.4e6})
    res = run_cli("analyze", bare, "--out", out, "--rig", PROTOTYPE, "--charge-record", record)
    assert res.returncode == 0, res.stderr
    page = (out / "report.html").read_text(encoding="utf-8")
    # the headline: the first section, above the gaps and warnings
    head = page[page.index('<section id="headline">') : page.index('<section id="findings">')]
    assert "is incomplete" in head and "acc1_charge_pressure_Pa = 6.4 MPa" in head
    assert "nominal for acc1_gas_volume_m3" in head
    consts = pd.read_csv(out / "constants.csv").set_index("name")
    assert float(consts.loc["acc1_charge_pressure_Pa", "value"]) == 6.4e6
    assert consts.loc["acc1_charge_pressure_Pa", "source"] == f"charge record {record} (incomplete)"
    assert consts.loc["acc2_charge_pressure_Pa", "source"].startswith(f"--rig {PROTOTYPE}")
    assert "is incomplete" in res.stderr  # a warning in the terminal too
    # an incomplete record without values: the nominal charge, and the report says so
    empty = _record(tmp_path, "incomplete", {})
    out2 = tmp_path / "empty"
    res = run_cli(
        "analyze", bare, "--out", out2, "--rig", PROTOTYPE, "--charge-record", empty,
        "--no-figures",  # drawn for this run, rig file and model just above
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    page = (out2 / "report.html").read_text(encoding="utf-8")
    assert "holds no charge values; the model uses the nominal charge" in page
    assert "actual charge" not in page


def test_a_rig_file_missing_a_sensor_section_is_refused_before_any_work(runs, tmp_path):
    _, bare, _, _ = runs
    rig = tmp_path / "rig.toml"
    text = PROTOTYPE.read_text(encoding="utf-8")
    rig.write_text(re.sub(r"\[sensors\.p_strut\]\n(?:[^\[\n].*\n)*\n?", "", text))
    out = tmp_path / "o"
    res = run_cli("analyze", bare, "--out", out, "--rig", rig)
    assert res.returncode == 2
    assert res.stderr.startswith(f"error: {rig}: sensors.p_strut:")
    assert "[sensors.p_strut] is missing" in res.stderr and "present = false" in res.stderr
    assert not out.exists()


@pytest.mark.parametrize(
    ("option", "value"),
    [("--plot-currents", "0.5,abc"), ("--ref-velocities-mm-s", "-50"), ("--plot-currents", "")],
)
def test_bad_lists_name_the_option(runs, tmp_path, option, value):
    _, bare, _, _ = runs
    res = run_cli("analyze", bare, "--out", tmp_path / "o", "--rig", PROTOTYPE, option, value)
    assert res.returncode == 2
    assert res.stderr.startswith(f"error: {option}:"), res.stderr
    assert not (tmp_path / "o").exists()


# --- the DAQ rate is the run's own --------------------------------------------------------------

#: a sample run made at 1 kHz with sample_runs/rig-1kHz.toml (sample_runs/README.md): cycles at
#: 0.1, 0.3 and 0.6 m/s (sample_runs/damping-short.toml)
DAMPING_1K = ROOT / "sample_runs" / "20261216T190120Z-damping-short.mcap"
DAMPING_SPEEDS = (0.1, 0.3, 0.6)


def _rig_at(tmp_path, rate_hz: float):
    """The rig file the sample run was made with, its DAQ rate edited to ``rate_hz``."""
    text = (ROOT / "sample_runs" / "rig-1kHz.toml").read_text(encoding="utf-8")
    assert "\nrate_Hz = 1000.0\n" in text
    path = tmp_path / f"rig-{rate_hz:g}Hz.toml"
    path.write_text(text.replace("\nrate_Hz = 1000.0\n", f"\nrate_Hz = {rate_hz!r}\n"))
    return path


def test_a_rig_file_at_another_rate_is_reported_and_the_runs_rate_used(tmp_path):
    wrong = _rig_at(tmp_path, 2000.0)
    res = run_cli(
        "analyze", DAMPING_1K, "--rig", wrong, "--out", tmp_path / "wrong", "--no-model",
        "--no-figures",
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    said = " ".join(res.stderr.split())
    assert (
        f"DAQ rate: {wrong} gives [daq] rate_Hz = 2000 Hz, the run was recorded at 1000 Hz "
        "(run metadata 'rig'); the run's 1000 Hz is used" in said
    ), said
    consts = pd.read_csv(tmp_path / "wrong" / "constants.csv").set_index("name")
    assert float(consts.loc["daq_rate", "value"]) == 1000.0
    source = consts.loc["daq_rate", "source"]
    assert source.startswith("run metadata 'rig'") and f"--rig {wrong}'s 2000 Hz" in source
    findings = pd.read_csv(tmp_path / "wrong" / "findings.csv")
    assert findings["message"].str.contains(f"{wrong} gives \\[daq\\] rate_Hz = 2000 Hz").any()
    # at the run's rate the F–V points sit at the speeds the procedure commanded (at the rig
    # file's they would be twice those: before, no constant-velocity region was found at all)
    fv = pd.read_csv(tmp_path / "wrong" / "fv.csv")
    speeds = np.abs(fv["velocity_m_s"].to_numpy())
    assert len(fv) >= 8
    assert all(np.min(np.abs(speeds - v)) < 0.02 * v for v in DAMPING_SPEEDS)
    assert np.all(np.min(np.abs(speeds[:, None] - np.array(DAMPING_SPEEDS)), axis=1) < 0.03)
    # and equal to those with the rig file the run was made with
    right = run_cli(
        "analyze", DAMPING_1K, "--rig", _rig_at(tmp_path, 1000.0), "--out", tmp_path / "right",
        "--no-model", "--no-figures",
    )  # fmt: skip
    assert right.returncode == 0, right.stderr
    assert "DAQ rate" not in right.stderr
    pd.testing.assert_frame_equal(fv, pd.read_csv(tmp_path / "right" / "fv.csv"))


def test_without_a_recorded_rate_the_daq_times_win_over_a_contradicting_rig_file(tmp_path):
    # a run that records no rate: its samples step by 0.5 ms (2 kHz, _synth); the rig file
    # says 1 kHz
    samples, segments = S.make_run([0.05, 0.2], stroke=0.04)
    path = S.write_mcap(samples, segments, tmp_path / "no-rate.mcap", {"rig": {}})
    rig = tmp_path / "rig-1kHz.toml"
    text = PROTOTYPE.read_text(encoding="utf-8")
    assert "\nrate_Hz = 2000.0\n" in text
    rig.write_text(text.replace("\nrate_Hz = 2000.0\n", "\nrate_Hz = 1000.0\n"))
    res = run_cli(
        "analyze", path, "--rig", rig, "--out", tmp_path / "out", "--no-model", "--no-figures"
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    said = " ".join(res.stderr.split())
    assert (
        f"DAQ rate: {rig} gives [daq] rate_Hz = 1000 Hz, the run was recorded at 2000 Hz "
        "(mean step of the samples' DAQ times); the run's 2000 Hz is used" in said
    ), said
    consts = pd.read_csv(tmp_path / "out" / "constants.csv").set_index("name")
    assert float(consts.loc["daq_rate", "value"]) == pytest.approx(S.RATE_HZ, rel=1e-9)

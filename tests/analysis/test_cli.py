"""`rigctl analyze` / `rigctl compare` as a user runs them: real MCAP files, a subprocess."""

from __future__ import annotations

import re

import numpy as np
import pandas as pd
import pytest

from rigctl.rig.config import default_rig_path
from tests.conftest import run_cli

from . import _synth as S

#: the packaged rig file: the synthetic runs' 32 mm piston, and a [model] for the comparison
PROTOTYPE = default_rig_path()


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    d = tmp_path_factory.mktemp("runs")
    samples, segments = S.make_run([0.05, 0.2, 0.5], stroke=0.06)
    good = S.write_mcap(samples, segments, d / "good.mcap")
    # a second run: 20 samples lost mid-run, the strut pressure drops out for 0.2 s
    s2 = samples.drop(index=range(3000, 3020)).reset_index(drop=True)
    s2.loc[4000:4400, "p_strut"] = np.nan
    s2["force"] *= 1.03
    degraded = S.write_mcap(s2, segments, d / "degraded.mcap")
    return d, good, degraded, len(samples)


def test_analyze_writes_tables_plots_and_an_offline_report(runs):
    d, good, _, n = runs
    out = d / "good.out"
    res = run_cli("analyze", good, "--out", out, "--no-model", "--mat")
    assert res.returncode == 0, res.stderr
    assert str(out) in res.stdout
    for name in (
        "fv.csv",
        "friction.csv",
        "spring.csv",
        "loops.csv",
        "blowoff.csv",
        "fv_envelope.png",
        "report.html",
        "analysis.mat",
    ):
        assert (out / name).is_file(), name
    fv = pd.read_csv(out / "fv.csv")
    assert len(fv) == 6
    true = S.damping(fv["velocity_m_s"].to_numpy())
    assert np.all(np.abs(fv["force_N"] - true) < np.maximum(0.01 * np.abs(true), 5.0))
    page = (out / "report.html").read_text()
    assert "data:image/png;base64," in page
    assert not re.search(r"(src|href)=\"(https?:)?//", page)  # nothing fetched from a network
    from scipy.io import loadmat

    mat = loadmat(out / "analysis.mat")
    assert mat["samples"]["displacement"][0, 0].size == n
    assert "fv" in mat and "friction" in mat


def test_analyze_states_gaps_and_dropouts(runs):
    d, _, degraded, _ = runs
    out = d / "degraded.out"
    res = run_cli("analyze", degraded, "--out", out, "--no-model")
    assert res.returncode == 0, res.stderr
    assert "1 gap(s) in the sample sequence, 20 samples lost" in res.stderr
    assert "p_strut: 401 samples NaN" in res.stderr
    page = (out / "report.html").read_text()
    assert "20 samples lost" in page
    findings = pd.read_csv(out / "findings.csv")
    assert (findings["topic"] == "gap").any()


def test_compare_tabulates_differences(runs):
    d, good, degraded, _ = runs
    out = d / "cmp"
    res = run_cli("compare", good, degraded, "--out", out)
    assert res.returncode == 0, res.stderr
    table = pd.read_csv(out / "compare_fv.csv")
    assert len(table) >= 5
    assert (out / "compare.html").is_file()


def test_not_an_mcap_is_a_clear_error(tmp_path):
    bad = tmp_path / "notes.mcap"
    bad.write_text("this is not a recording\n")
    res = run_cli("analyze", bad, "--out", tmp_path / "o")
    assert res.returncode != 0
    assert "error:" in res.stderr and "notes.mcap" in res.stderr
    assert "Traceback" not in res.stderr


def test_truncated_mcap_is_a_clear_error(runs, tmp_path):
    _, good, _, _ = runs
    cut = tmp_path / "cut.mcap"
    data = good.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    res = run_cli("analyze", cut, "--out", tmp_path / "o")
    assert res.returncode != 0
    assert "error:" in res.stderr and "cut.mcap" in res.stderr
    assert "Traceback" not in res.stderr


def test_bad_charge_record_is_a_clear_error(runs, tmp_path):
    _, good, _, _ = runs
    record = tmp_path / "charge.json"
    record.write_text('{"model_overrides": {"acc1_charge_pressure_Pa": -5}}')
    res = run_cli(
        "analyze", good, "--out", tmp_path / "o", "--rig", PROTOTYPE, "--charge-record", record
    )
    assert res.returncode != 0
    assert "error:" in res.stderr and "acc1_charge_pressure_Pa" in res.stderr
    assert "Traceback" not in res.stderr


def test_errors_start_on_the_first_line_of_stderr(runs, tmp_path):
    # one missing run among two: the error is the first thing printed, no blank lines before it
    _, good, _, _ = runs
    res = run_cli("compare", good, tmp_path / "nope.mcap", "--out", tmp_path / "o")
    assert res.returncode == 2
    assert res.stderr.startswith("error:"), repr(res.stderr[:80])
    assert "nope.mcap" in res.stderr


@pytest.mark.parametrize("value", ["0", "-5", "nan", "900"])
def test_bad_velocity_bandwidth_names_the_option(runs, tmp_path, value):
    _, good, _, _ = runs
    res = run_cli(
        "analyze", good, "--out", tmp_path / "o", "--no-model", "--velocity-bandwidth-hz", value
    )
    assert res.returncode == 2
    assert res.stderr.startswith("error: --velocity-bandwidth-hz:"), res.stderr
    assert "bandwidth_hz" not in res.stderr
    assert not (tmp_path / "o").exists()  # refused before anything is written


def test_out_that_is_a_file_is_refused_as_a_file(runs, tmp_path):
    _, good, _, _ = runs
    afile = tmp_path / "afile"
    afile.write_text("keep me\n")
    res = run_cli("analyze", good, "--out", afile, "--no-model")
    assert res.returncode == 2
    assert res.stderr.startswith("error:")
    assert "afile" in res.stderr and "file, not a folder" in res.stderr
    assert afile.read_text() == "keep me\n"  # left untouched

"""The oil temperature of a run with a thermometer (``/rig/conditions``, a slow channel as an
imported logger's) on its F–V points, and `rigctl compare` saying when runs are not at one
temperature. Truth: the independent truth bench's thermometer (``Artefacts.oil_temperature_C``:
a linear warming, one mean a second), ``GeneratedRun.oil_temperature_K``."""

from __future__ import annotations

import re

import pandas as pd
import pytest

from tests.conftest import run_cli
from tests.truth import runs
from tests.truth.bench import OIL_READING_S


@pytest.fixture(scope="module")
def analysed(tmp_path_factory):
    out = {}
    for name in ("damping-2k-warming", "damping-2k-cool", "damping-2k"):
        run = runs.get(name, tmp_path_factory)
        folder = tmp_path_factory.mktemp("oil") / f"{name}.analysis"
        res = run_cli("analyze", run.path, "--no-model", "--no-figures", "--out", folder)
        assert res.returncode == 0, res.stderr
        out[name] = (run, folder)
    return out


def test_each_point_carries_the_oil_temperature_over_its_region(analysed):
    run, folder = analysed["damping-2k-warming"]
    fv = pd.read_csv(folder / "fv.csv")
    assert len(fv) > 10
    # the readings are means over 1 s: the region's mean of them is the truth at the region's
    # middle within the warming over half a reading
    slope = 40.0 / run.duration_s
    for r in fv.itertuples():
        truth = run.oil_temperature_K(0.5 * (r.t_start_s + r.t_end_s))
        assert abs(r.temperature_K - truth) <= slope * 0.5 * OIL_READING_S + 1e-6, r


def test_a_run_without_a_thermometer_has_no_temperature_column(analysed):
    _, folder = analysed["damping-2k"]
    assert "temperature_K" not in pd.read_csv(folder / "fv.csv").columns


def _compare(analysed, tmp_path, *names):
    res = run_cli(
        "compare", *(analysed[n][0].path for n in names), "--no-model", "--no-figures",
        "--out", tmp_path / "cmp",
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    return " ".join(res.stderr.split())


def test_compare_says_when_the_runs_oil_temperatures_differ(analysed, tmp_path):
    said = _compare(analysed, tmp_path, "damping-2k-cool", "damping-2k-warming")
    found = re.search(r"the runs' oil temperatures differ \(A: 30\.0 °C; B: ([\d.]+) °C", said)
    assert found and 40.0 < float(found.group(1)) < 60.0, said  # B's points warm 30 -> 70 °C


def test_compare_says_when_a_run_has_no_thermometer(analysed, tmp_path):
    said = _compare(analysed, tmp_path, "damping-2k-cool", "damping-2k")
    assert "run(s) B have no oil temperature" in said, said
    assert "oil temperatures differ" not in said

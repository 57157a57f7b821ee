"""`rigctl batch trends` as a user runs it, on runs of one simulated strut whose accumulator 1
loses gas from run to run (a leaking seal) and whose accumulator 2 is once charged low.

Six short runs of the simulated bench, each with its own ``[sim.truth]`` charges (the rig file
the bench runs; each run records them in its ``sim_truth`` metadata record, read back here with
the mcap library), analysed by `rigctl batch analyze --no-figures` (no figure of a run's own
analysis is checked here, only the trends' figures) on a running Dask cluster (``--scheduler``:
one worker thread in this interpreter, ``tests/helpers/cluster.py``; the batch's own local
cluster of worker processes is tested in ``tests/test_batch_cli.py``). The truth is
those recorded charges: the rest pressure of each run must read them, accumulator 1's series
must fall, the one low accumulator 2 run must be flagged and nothing else.
"""

from __future__ import annotations

import re
import time

import pandas as pd
import pytest
from mcap.reader import make_reader

from tests.conftest import ROOT, run_cli
from tests.helpers.cluster import thread_cluster
from tests.helpers.procedures import short_cycle

pytestmark = pytest.mark.slow

PROCEDURE = short_cycle("leak-check", half_stroke_mm=10)
#: [sim.truth] charges [MPa] of the runs, in the order they are made
ACC1_MPA = (6.50, 6.47, 6.44, 6.41, 6.38, 6.35)
ACC2_MPA = (6.55, 6.55, 6.55, 6.55, 6.20, 6.55)
#: the gas sensors' noise is 4 kPa rms (the rig file), averaged over the 50 ms at rest
REST_TOL_MPA = 0.003


def _rig_file(acc1: float, acc2: float) -> str:
    text = (ROOT / "sample_runs" / "rig-1kHz.toml").read_text()
    text = re.sub(
        r"(?m)^acc1_charge_pressure_Pa = .*$", f"acc1_charge_pressure_Pa = {acc1}e6", text
    )
    return re.sub(
        r"(?m)^acc2_charge_pressure_Pa = .*$", f"acc2_charge_pressure_Pa = {acc2}e6", text
    )


def _sim_truth(path) -> dict[str, float]:
    with path.open("rb") as stream:
        meta = {m.name: dict(m.metadata) for m in make_reader(stream).iter_metadata()}
    truth = meta["sim_truth"]
    return {k: float(truth[f"acc{k}_charge_pressure_Pa"]) * 1e-6 for k in (1, 2)}


def _next_second() -> None:
    """Wait for the clock's next second. A run records its start to the second; on an idle
    machine one short run takes less than that, and runs that start in the same second have no
    order in time (the trends then say so instead of judging them)."""
    time.sleep(1.0 - time.time() % 1.0 + 0.01)


@pytest.fixture(scope="module")
def leak(tmp_path_factory):
    """(folder, truth charges [MPa] by run id, trends command result)."""
    root = tmp_path_factory.mktemp("leak")
    (root / "leak-check.toml").write_text(PROCEDURE)
    for i, (a1, a2) in enumerate(zip(ACC1_MPA, ACC2_MPA, strict=True)):
        if i:
            _next_second()
        (root / f"rig{i}.toml").write_text(_rig_file(a1, a2))
        r = run_cli(
            "run", "leak-check.toml", "--rig", f"rig{i}.toml", "--seed", "1", "--out", "runs",
            "--no-progress", cwd=root,
        )  # fmt: skip
        assert r.returncode == 0, r.stderr
    files = sorted((root / "runs").glob("*.mcap"))
    assert len(files) == len(ACC1_MPA)
    truth = {p.stem: _sim_truth(p) for p in files}
    with thread_cluster() as address:
        r = run_cli(
            "batch", "analyze", root / "runs", "--out", root / "results", "--scheduler", address,
            "--no-model", "--no-figures",
        )  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "6 analysed, 0 up to date (skipped), 0 failed" in " ".join(r.stdout.split())
    trends = run_cli("batch", "trends", root / "results")
    assert trends.returncode == 0, trends.stderr
    return root, truth, trends


def _rest(root) -> pd.DataFrame:
    points = pd.read_csv(root / "results" / "trends" / "trends.csv")
    return points[points["group"] == "gas pressure at rest (charge position)"]


def test_the_rest_pressure_reads_each_runs_charge(leak):
    root, truth, _ = leak
    rest = _rest(root)
    for k in (1, 2):
        series = rest[rest["series"].str.endswith(f"accumulator {k}")]
        assert sorted(series["run_id"]) == sorted(truth)
        for row in series.itertuples():
            assert abs(row.value - truth[row.run_id][k]) < REST_TOL_MPA, (k, row.run_id)
            assert 0 < row.u < REST_TOL_MPA and row.n_samples >= 20


def test_a_leaking_accumulator_shows_as_a_falling_trend(leak):
    root, truth, trends = leak
    series = pd.read_csv(root / "results" / "trends" / "trend_series.csv")
    acc1 = series[series["series"].str.endswith("accumulator 1")].iloc[0]
    assert acc1["trend"] == "falling" and acc1["n_runs"] == len(truth)
    assert acc1["slope_high_per_day"] < 0
    assert acc1["n_flagged"] == 0
    # nothing else of this strut changed: no other series rises or falls
    moving = series[series["trend"].str.startswith(("rising", "falling"))]
    assert list(moving["series"]) == [acc1["series"]], moving[["series", "trend"]]
    text = " ".join(trends.stdout.split())
    assert "falling" in text and "accumulator 1" in text


def test_the_one_low_charge_is_flagged_and_nothing_else(leak):
    root, truth, trends = leak
    points = pd.read_csv(root / "results" / "trends" / "trends.csv")
    flagged = points[points["flagged"]]
    low = [run for run, t in truth.items() if t[2] < 6.4]
    assert len(low) == 1
    assert list(flagged["run_id"]) == low
    assert flagged["series"].iloc[0].endswith("accumulator 2")
    assert abs(flagged["z"].iloc[0]) > 3.5
    assert f"run {low[0]}" in " ".join(trends.stdout.split())
    series = pd.read_csv(root / "results" / "trends" / "trend_series.csv")
    acc2 = series[series["series"].str.endswith("accumulator 2")].iloc[0]
    assert acc2["judgement"].startswith("1 of 6 runs outside the spread")
    assert acc2["trend"].startswith("no trend")  # one low run is not a trend (Theil–Sen)


def test_every_headline_group_has_a_figure_and_the_page_states_the_rule(leak):
    root, _, _ = leak
    out = root / "results" / "trends"
    page = (out / "trends.html").read_text()
    assert "|z| &gt; 3.5" in page and "fewer than 5 runs" in page
    groups = set(pd.read_csv(out / "trend_series.csv")["group"])
    assert {
        "force at reference velocity",
        "dynamic friction",
        "gas pressure at rest (charge position)",
    } <= groups
    pngs = sorted(out.glob("*.png"))
    assert len(pngs) == len(groups)
    assert page.count("data:image/png;base64,") == len(groups)


def test_fewer_than_five_runs_are_not_judged(leak, tmp_path):
    import pyarrow as pa
    import pyarrow.dataset as ds

    root, truth, _ = leak
    data = pd.read_parquet(root / "results" / "characteristics")
    low = next(run for run, t in truth.items() if t[2] < 6.4)
    keep = sorted(truth)[2:5]  # three runs, the low one among them
    assert low in keep
    part = data[data["run_id"].isin(keep)]
    ds.write_dataset(
        pa.Table.from_pandas(part, preserve_index=False),
        tmp_path / "characteristics",
        format="parquet",
        partitioning=["rig", "procedure"],
        partitioning_flavor="hive",
    )
    r = run_cli("batch", "trends", tmp_path)
    assert r.returncode == 0, r.stderr
    series = pd.read_csv(tmp_path / "trends" / "trend_series.csv")
    points = pd.read_csv(tmp_path / "trends" / "trends.csv")
    # every series of the three runs: its ok values counted (a value not ok is shown, not
    # judged, and named in the judgement), never enough to judge
    for s in series.to_dict("records"):
        shown = points[(points["rig"] == s["rig"]) & (points["series"] == s["series"])]
        assert s["n_runs"] == shown["ok"].sum() and s["n_not_ok"] == (~shown["ok"]).sum()
        assert s["n_runs"] + s["n_not_ok"] <= 3
        assert s["judgement"].startswith(
            f"not enough runs to judge: {s['n_runs']} run(s), 5 needed"
        ), s
    assert (series["n_runs"] == 3).any()
    assert series["trend"].str.startswith("not enough runs").all()
    assert not points["flagged"].any() and points["z"].isna().all()
    assert "outside the spread" not in r.stdout


def test_bad_input_is_a_clear_error(tmp_path):
    results = [run_cli("batch", "trends", tmp_path / "missing")]
    assert results[-1].returncode == 2 and "does not exist" in results[-1].stderr
    results.append(run_cli("batch", "trends", tmp_path))
    assert results[-1].returncode == 2 and "no characteristics dataset" in results[-1].stderr
    (tmp_path / "characteristics").mkdir()
    (tmp_path / "characteristics" / "part-0.parquet").write_bytes(b"not parquet at all")
    results.append(run_cli("batch", "trends", tmp_path))
    assert results[-1].returncode == 2
    assert "cannot read the characteristics dataset" in results[-1].stderr
    (tmp_path / "file.txt").write_text("x")
    results.append(run_cli("batch", "trends", tmp_path, "--out", tmp_path / "file.txt"))
    assert results[-1].returncode == 2 and "not a folder" in results[-1].stderr
    assert not any("Traceback" in r.stderr for r in results)

"""`rigctl batch analyze` as a user runs it, on a real 2-worker Dask LocalCluster on loopback.

Three runs: two sample runs (a damping and a spring procedure, in two folders) and a truncated
file. The truth for each good run is `rigctl analyze` on it, run separately: every table the
batch writes must be byte for byte the same, and the Parquet dataset must hold the same values.
The batch runs from the console script (as installed: its own folder first on the path, not
the working directory) in a working directory that holds an older checkout of rigctl, one whose
default velocity bandwidth is 40 Hz instead of 50 Hz: its workers must not run that one.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from tests.conftest import ROOT, run_cli
from tests.helpers.cli import console_script, start_cli_process
from tests.helpers.cluster import thread_cluster

pytestmark = pytest.mark.slow

SAMPLES = ROOT / "sample_runs"
RUNS = {
    "a/damping-short": SAMPLES / "20261216T190120Z-damping-short.mcap",
    "b/spring-short": SAMPLES / "20261216T190053Z-spring-short.mcap",
}
TABLES = ("fv", "friction_summary", "spring", "blowoff", "headline_fv", "spring_rate")
#: the line of the older checkout that makes its numbers differ (its velocity bandwidth)
CURRENT_BANDWIDTH = "DEFAULT_VELOCITY_BANDWIDTH_HZ = 50.0"
OLDER_BANDWIDTH = "DEFAULT_VELOCITY_BANDWIDTH_HZ = 40.0"


def _older_checkout(folder: Path) -> Path:
    """A checkout of rigctl in ``folder`` (its ``rigctl/`` package) that computes other numbers:
    this rigctl with the default velocity bandwidth of 40 Hz."""
    import rigctl

    package = folder / "rigctl"
    shutil.copytree(
        Path(rigctl.__file__).parent, package, ignore=shutil.ignore_patterns("__pycache__")
    )
    conditioning = package / "analysis" / "conditioning.py"
    text = conditioning.read_text()
    assert text.count(CURRENT_BANDWIDTH) == 1
    conditioning.write_text(text.replace(CURRENT_BANDWIDTH, OLDER_BANDWIDTH))
    return folder


@pytest.fixture(scope="module")
def batch(tmp_path_factory):
    """(folder, first batch, `rigctl analyze` folder per run id)."""
    root = tmp_path_factory.mktemp("batch")
    for run_id, source in RUNS.items():
        (root / "runs" / run_id).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(source, root / "runs" / f"{run_id}.mcap")
    smoke = (SAMPLES / "20261216T190022Z-smoke.mcap").read_bytes()
    (root / "runs" / "b" / "broken.mcap").write_bytes(smoke[: len(smoke) // 2])
    # a real process: the batch starts its cluster's worker processes, as for a user, from
    # the installed program, in a folder that holds an older checkout
    batch = start_cli_process(
        "batch", "analyze", root / "runs" / "**" / "*.mcap", "--out", root / "results",
        "--workers", "2", "--no-model",
        cwd=_older_checkout(root / "older"), script=console_script(root / "bin"),
    )  # fmt: skip
    with batch:
        try:
            # the truth, while the batch runs (it waits for its cluster's processes to start):
            # `rigctl analyze` on each good run (in this interpreter, run_cli), into a folder
            # of its own
            for run_id in RUNS:
                single = run_cli(
                    "analyze", root / "runs" / f"{run_id}.mcap", "--out",
                    root / "single" / run_id, "--no-model",
                )  # fmt: skip
                assert single.returncode == 0, (run_id, single.stderr)
            stdout, stderr = batch.communicate(timeout=300)
        finally:
            if batch.poll() is None:
                batch.kill()
    first = subprocess.CompletedProcess(batch.args, batch.returncode, stdout, stderr)
    return root, first, {run_id: root / "single" / run_id for run_id in RUNS}


def test_a_bad_file_is_one_line_and_the_others_are_analysed(batch):
    root, first, _ = batch
    assert first.returncode == 2, first.stderr
    failed = [line for line in first.stderr.splitlines() if line.startswith("failed")]
    assert len(failed) == 1
    assert "broken.mcap" in failed[0] and "truncated MCAP" in failed[0]
    assert "2 analysed, 0 up to date (skipped), 1 failed" in " ".join(first.stdout.split())
    assert "Traceback" not in first.stderr
    outcomes = pd.read_csv(root / "results" / "batch.csv")
    assert dict(zip(outcomes["run_id"], outcomes["status"], strict=True)) == {
        "a/damping-short": "analysed",
        "b/broken": "failed",
        "b/spring-short": "analysed",
    }


def test_each_run_has_exactly_the_tables_of_rigctl_analyze(batch):
    root, _, singles = batch
    for run_id, single in singles.items():
        folder = root / "results" / f"{run_id}.analysis"
        csvs = sorted(p.name for p in single.glob("*.csv"))
        assert csvs and csvs == sorted(p.name for p in folder.glob("*.csv"))
        for name in csvs:
            assert (folder / name).read_bytes() == (single / name).read_bytes(), (run_id, name)
        assert sorted(p.name for p in single.iterdir()) == sorted(
            p.name
            for p in folder.iterdir()
            if p.name not in ("batch.json", "characteristics.parquet")
        )


def test_the_workers_ran_the_rigctl_of_the_batch_not_the_one_in_its_working_directory(batch):
    from rigctl.cli._batch import code_sha256, package_sha256

    root, _, singles = batch
    # the tables are those of `rigctl analyze` (the test above); the manifest names the code
    assert package_sha256(root / "older" / "rigctl") != code_sha256()
    for run_id in singles:
        folder = root / "results" / f"{run_id}.analysis"
        manifest = json.loads((folder / "batch.json").read_text())
        assert manifest["rigctl_code_sha256"] == code_sha256(), run_id


def test_a_worker_with_other_rigctl_code_fails_the_run_and_writes_nothing(tmp_path):
    from rigctl.cli._batch import Job, RigctlCode, analyze_one, code_sha256, options_dict

    job = Job(str(RUNS["a/damping-short"]), str(tmp_path / "run.analysis"), "run")
    starter = RigctlCode(str(tmp_path / "elsewhere" / "rigctl"), "0" * 64)
    options = options_dict(fmt="png", model=False, mat=False, bandwidth_hz=None)
    outcome = analyze_one(job, options, starter)
    assert outcome.status == "failed"
    message = outcome.message
    assert str(tmp_path / "elsewhere" / "rigctl") in message and "code 000000000000" in message
    assert f"code {code_sha256()[:12]}" in message
    assert not (tmp_path / "run.analysis").exists()


def test_a_results_folder_accumulates_the_runs_of_every_batch(batch, tmp_path):
    from rigctl.cli._batch import CHARACTERISTICS_LAYOUT

    root, _, singles = batch
    results = tmp_path / "results"
    shutil.copytree(root / "results", results)  # the first batch's, left as it is
    (tmp_path / "more").mkdir()
    smoke = tmp_path / "more" / "smoke.mcap"
    shutil.copy(SAMPLES / "20261216T190220Z-smoke.mcap", smoke)
    runs = {*singles, "smoke"}

    def dataset() -> pd.DataFrame:
        return pd.read_parquet(results / "characteristics")

    with thread_cluster() as address:

        def batch_of(folder: Path) -> tuple[int, str]:
            r = run_cli(
                "batch", "analyze", folder, "--out", results, "--scheduler", address,
                "--no-model", "--no-figures",
            )  # fmt: skip
            assert "Traceback" not in r.stderr
            return r.returncode, " ".join(r.stdout.split())

        # another run, another day, into the same results folder
        code, said = batch_of(tmp_path / "more")
        assert code == 0, said
        assert (
            "1 analysed, 0 up to date (skipped), 0 failed; characteristics of 3 run(s) (1 of "
            "this batch, 2 from earlier batches)" in said
        )
        assert set(dataset()["run_id"]) == runs
        # since then: the smoke run's file moved away; an older rigctl's analysis (layout 3)
        # of the damping run and an older analysis of the spring run under another run id
        # were put into the results folder
        smoke.rename(tmp_path / "moved.mcap")
        for source, copy, change in (
            ("a/damping-short", "old/damping-short", {"characteristics_layout": 3}),
            ("b/spring-short", "c/spring-short", {"analysed_utc": "2026-01-01T00:00:00+00:00"}),
        ):
            shutil.copytree(results / f"{source}.analysis", results / f"{copy}.analysis")
            manifest = results / f"{copy}.analysis" / "batch.json"
            manifest.write_text(json.dumps(json.loads(manifest.read_text()) | change))
        code, said = batch_of(root / "runs")
    assert code == 2, said  # the broken file fails again
    assert (
        "0 analysed, 2 up to date (skipped), 1 failed; characteristics of 3 run(s) (2 of this "
        "batch, 1 from earlier batches)" in said
    )
    assert (
        "dataset: kept 1 run(s) whose file is no longer at the path it was analysed from "
        "(their analysis folders remain): smoke.analysis" in said
    )
    assert (
        "dataset: left out 1 run folder(s) of another characteristics layout (3; this rigctl "
        f"writes {CHARACTERISTICS_LAYOUT}): old/damping-short.analysis; analyse their runs again"
        in said
    )
    assert (
        "dataset: left out 1 older analysis folder(s) of a file whose newest analysis is in the "
        "dataset (the same SHA-256): c/spring-short.analysis" in said
    )
    table = dataset()
    assert set(table["run_id"]) == runs
    for run_id in runs:
        own = pd.read_parquet(results / f"{run_id}.analysis" / "characteristics.parquet")
        rows = table[table["run_id"] == run_id]
        assert len(rows) == len(own) > 0, run_id
        assert set(rows["file"]) == set(own["file"]), run_id
    assert set(table.loc[table["run_id"] == "smoke", "file"]) == {str(smoke)}
    trends = run_cli("batch", "trends", results)
    assert trends.returncode == 0, trends.stderr
    assert " ".join(trends.stdout.split()).startswith("3 run(s), ")


def test_the_dataset_holds_every_runs_characteristics_by_rig_and_procedure(batch):
    root, _, singles = batch
    dataset = root / "results" / "characteristics"
    parts = sorted(p.relative_to(dataset).parts[1] for p in dataset.rglob("*.parquet"))
    assert parts == ["procedure=damping-short", "procedure=spring-short"]
    table = pd.read_parquet(dataset)
    assert sorted(table["run_id"].unique()) == sorted(singles)
    for run_id, single in singles.items():
        rows = table[table["run_id"] == run_id]
        metadata = json.loads((root / "results" / f"{run_id}.analysis" / "batch.json").read_text())
        assert metadata["file"].endswith(f"{run_id}.mcap")
        assert set(rows["procedure"].astype(str)) == {run_id.split("/")[1]}
        assert rows["rig"].astype(str).str.startswith("4S4-CVD prototype").all()
        assert rows["started_utc"].notna().all()
        for name in TABLES:
            csv = pd.read_csv(single / f"{name}.csv")
            part = rows[rows["characteristic"] == name].reset_index(drop=True)
            assert len(part) == len(csv), (run_id, name)
            for column in csv.columns:
                got, want = part[column], csv[column]
                if pd.api.types.is_numeric_dtype(want) and pd.api.types.is_numeric_dtype(got):
                    np.testing.assert_allclose(got, want, rtol=1e-8, err_msg=f"{name}.{column}")
                else:
                    assert _text(got) == _text(want), (name, column)


def _text(values: pd.Series) -> list[str]:
    """Values as the CSV writes them: an empty text and a missing value are both ""."""
    return ["" if pd.isna(v) else str(v) for v in values]


def test_a_second_batch_skips_the_runs_that_are_up_to_date(batch):
    root, _, _ = batch
    folder = root / "results" / "a" / "damping-short.analysis"
    before = {p.name: p.stat().st_mtime_ns for p in folder.iterdir()}
    # on a running cluster of one worker (--scheduler): the first batch ran on a local cluster
    # of two; what is up to date depends neither on how many workers nor on whose cluster
    with thread_cluster() as address:
        again = run_cli(
            "batch", "analyze", root / "runs", "--out", root / "results", "--scheduler",
            address, "--no-model",
        )  # fmt: skip
    assert again.returncode == 2, again.stderr  # the broken file still fails, and says so
    assert f"3 run(s) on a scheduler {address} (1 workers)" in again.stderr
    failed = [line for line in again.stderr.splitlines() if line.startswith("failed")]
    assert len(failed) == 1 and "broken.mcap" in failed[0] and "truncated MCAP" in failed[0]
    assert "0 analysed, 2 up to date (skipped), 1 failed" in " ".join(again.stdout.split())
    assert {p.name: p.stat().st_mtime_ns for p in folder.iterdir()} == before


def test_up_to_date_needs_the_same_file_rigctl_libraries_and_options(batch):
    from rigctl.cli._batch import Job, file_sha256, is_up_to_date, options_dict

    root, _, _ = batch
    path = root / "runs" / "a" / "damping-short.mcap"
    job = Job(str(path), str(root / "results" / "a" / "damping-short.analysis"), "a/damping-short")
    manifest = json.loads(
        (root / "results" / "a" / "damping-short.analysis" / "batch.json").read_text()
    )
    options = options_dict(fmt="png", model=False, mat=False, bandwidth_hz=None)
    sha = file_sha256(path)
    assert manifest["sha256"] == sha and is_up_to_date(job, sha, options)
    assert not is_up_to_date(job, sha, options | {"velocity_bandwidth_hz": 40.0})
    assert not is_up_to_date(job, sha, options | {"model": True})
    assert not is_up_to_date(job, "0" * 64, options)
    # a folder with figures serves a batch without them; one without, never a batch with
    assert manifest["options"]["figures"] is True
    assert is_up_to_date(job, sha, options | {"figures": False})
    bare = root / "bare"
    shutil.copytree(Path(job.out_dir), bare)
    bare_job = Job(job.path, str(bare), job.run_id)
    no_figures = manifest | {"options": manifest["options"] | {"figures": False}}
    (bare / "batch.json").write_text(json.dumps(no_figures))
    assert is_up_to_date(bare_job, sha, options | {"figures": False})
    assert not is_up_to_date(bare_job, sha, options)
    unsaid = {k: v for k, v in manifest["options"].items() if k != "figures"}
    (bare / "batch.json").write_text(json.dumps(manifest | {"options": unsaid}))
    assert not is_up_to_date(bare_job, sha, options | {"figures": False})
    older = root / "older-layout"
    shutil.copytree(Path(job.out_dir), older)
    (older / "batch.json").write_text(json.dumps(manifest | {"characteristics_layout": 1}))
    assert not is_up_to_date(Job(job.path, str(older), job.run_id), sha, options)
    # the same rigctl version from other code (another checkout): not up to date
    other = root / "other-code"
    shutil.copytree(Path(job.out_dir), other)
    (other / "batch.json").write_text(json.dumps(manifest | {"rigctl_code_sha256": "0" * 64}))
    assert manifest["rigctl"] == json.loads((other / "batch.json").read_text())["rigctl"]
    assert not is_up_to_date(Job(job.path, str(other), job.run_id), sha, options)
    unnamed = {k: v for k, v in manifest.items() if k != "rigctl_code_sha256"}
    (other / "batch.json").write_text(json.dumps(unnamed))
    assert not is_up_to_date(Job(job.path, str(other), job.run_id), sha, options)
    # the same code under another numpy (an upgrade between two batches): not up to date
    from importlib.metadata import version

    assert manifest["libraries"]["numpy"] == version("numpy")
    assert set(manifest["libraries"]) == {"numpy", "scipy", "pandas", "numba"}
    libs = root / "other-libraries"
    shutil.copytree(Path(job.out_dir), libs)
    upgraded = manifest | {"libraries": manifest["libraries"] | {"numpy": "0.0.1"}}
    (libs / "batch.json").write_text(json.dumps(upgraded))
    assert not is_up_to_date(Job(job.path, str(libs), job.run_id), sha, options)
    (libs / "batch.json").write_text(
        json.dumps({k: v for k, v in manifest.items() if k != "libraries"})
    )
    assert not is_up_to_date(Job(job.path, str(libs), job.run_id), sha, options)


def _figures(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.suffix in (".png", ".svg"))


def _title(folder: Path) -> str:
    page = (folder / "report.html").read_text()
    return page[page.index("<title>") + len("<title>") : page.index("</title>")]


def test_no_figures_leaves_them_out_and_a_batch_with_figures_draws_them(tmp_path):
    (tmp_path / "runs").mkdir()
    shutil.copy(RUNS["a/damping-short"], tmp_path / "runs" / "damping-short.mcap")
    folder = tmp_path / "results" / "damping-short.analysis"
    dataset = tmp_path / "results" / "characteristics"

    def batch(*options: str) -> tuple[str, dict[str, bytes]]:
        r = run_cli(
            "batch", "analyze", tmp_path / "runs", "--out", tmp_path / "results", "--scheduler",
            address, "--no-model", *options,
        )  # fmt: skip
        assert r.returncode == 0, r.stderr
        tables = {p.name: p.read_bytes() for p in folder.glob("*.csv")}
        tables |= {str(p.relative_to(dataset)): p.read_bytes() for p in dataset.rglob("*.parquet")}
        return " ".join(r.stdout.split()), tables

    with thread_cluster() as address:
        bare, bare_tables = batch("--no-figures")
        assert "1 analysed, 0 up to date" in bare and "figures left out (--no-figures)" in bare
        assert _figures(folder) == [] and _title(folder).endswith("(figures left out)")
        assert json.loads((folder / "batch.json").read_text())["options"]["figures"] is False
        # a figure-less folder is not up to date for a batch that asks for figures
        drawn, drawn_tables = batch()
        assert "1 analysed, 0 up to date" in drawn and "figures left out" not in drawn
        assert _figures(folder) and "figures left out" not in _title(folder)
        # the other way round, the figures there serve a batch without them, and are kept
        figures = _figures(folder)
        again, _ = batch("--no-figures")
        assert "0 analysed, 1 up to date" in again and _figures(folder) == figures
    assert any(name.endswith(".parquet") for name in bare_tables)
    assert sorted(bare_tables) == sorted(drawn_tables)
    for name, data in bare_tables.items():
        assert data == drawn_tables[name], name


def test_the_dataset_holds_each_accumulators_pressure_at_rest(batch):
    from mcap.reader import make_reader

    root, _, singles = batch
    table = pd.read_parquet(root / "results" / "characteristics")
    for run_id in singles:
        rest = table[(table["run_id"] == run_id) & (table["characteristic"] == "rest_pressure")]
        with (root / "runs" / f"{run_id}.mcap").open("rb") as stream:
            meta = {m.name: dict(m.metadata) for m in make_reader(stream).iter_metadata()}
        for k in (1, 2):
            row = rest[rest["accumulator"] == k].iloc[0]
            charge = float(meta["sim_truth"][f"acc{k}_charge_pressure_Pa"])
            assert row["status"] == "ok"
            # 4 kPa sensor noise over the 50 ms at rest before the first motion
            assert abs(row["pressure_Pa"] - charge) < 3e3, (run_id, k)
            assert 0 < row["pressure_u_Pa"] < 2e3 and row["n_samples"] >= 20


def test_bad_input_is_refused_before_any_work(tmp_path):
    none = run_cli("batch", "analyze", tmp_path / "*.mcap", "--out", tmp_path / "out")
    assert none.returncode == 2 and "no run file matches" in none.stderr
    both = run_cli(
        "batch", "analyze", tmp_path, "--out", tmp_path / "out", "--scheduler",
        "tcp://127.0.0.1:8786", "--workers", "2",
    )  # fmt: skip
    assert both.returncode == 2 and "--workers" in both.stderr
    (tmp_path / "file").write_text("x")
    clash = run_cli("batch", "analyze", tmp_path, "--out", tmp_path / "file")
    assert clash.returncode == 2 and "not a folder" in clash.stderr


def test_without_dask_the_message_says_what_to_install(tmp_path):
    shutil.copy(RUNS["a/damping-short"], tmp_path / "run.mcap")
    blocker = tmp_path / "no_dask" / "dask"
    blocker.mkdir(parents=True)
    (blocker / "__init__.py").write_text("raise ImportError('dask hidden for this test')\n")
    env = dict(os.environ, PYTHONPATH=str(blocker.parent), NO_COLOR="1")
    proc = subprocess.run(
        [sys.executable, "-m", "rigctl", "batch", "analyze", tmp_path / "run.mcap", "--out",
         tmp_path / "out"],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 2
    assert "install rigctl[batch]" in " ".join(proc.stderr.split())
    assert not (tmp_path / "out").exists()

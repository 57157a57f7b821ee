"""The work of ``rigctl batch analyze``: one task per run, and the characteristics dataset.

``analyze_one`` is what a ``dask.distributed`` worker runs for one run file: it is the same
analysis as ``rigctl analyze`` (``AnalysisOptions`` → ``analyze_run`` → ``write_analysis``,
the functions that command calls) into the run's own analysis folder, followed by the run's
characteristics as ``characteristics.parquet`` and a manifest, ``batch.json``, all written
into a temporary folder that is renamed into place when complete (``write_folder``):

    {"file": ..., "sha256": ..., "rigctl": ..., "characteristics_layout": 4,
     "options": {...}, "analysed_utc": ...}

A run is up to date, and skipped, when its manifest has the file's SHA-256, this rigctl's
version, the same characteristics layout and the same options, and its characteristics file is
there; for the figures, a folder with figures serves a batch without them, never the reverse.
A run whose analysis fails or is killed half-way leaves its earlier folder as it was.
A task never raises: a bad file comes back as a ``failed`` outcome with the reason in one line.

``write_dataset`` gathers every run's characteristics into one Parquet dataset, partitioned by
rig and procedure (hive layout ``rig=.../procedure=...``, readable by pandas, Dask, DuckDB and
Spark): one row per F–V point, friction summary direction, spring point, blow-off result,
headline force at a reference velocity, spring rate and accumulator rest pressure (the
``characteristic`` column names the table), with the run's id, file, rig, procedure and start
time. It is derived data, rebuilt whole
from the per-run files each time.
"""

from __future__ import annotations

import hashlib
import json
import shutil
from dataclasses import asdict, dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rigctl import __version__

if TYPE_CHECKING:
    import pandas as pd

MANIFEST = "batch.json"
CHARACTERISTICS = "characteristics.parquet"
DATASET = "characteristics"
#: the tables of an analysis that go into the dataset, as ``Analysis.tables()`` names them
CHARACTERISTIC_TABLES = (
    "fv",
    "friction_summary",
    "spring",
    "blowoff",
    "headline_fv",
    "spring_rate",
    "rest_pressure",
)
#: the one table that is not a CSV of ``rigctl analyze``: each accumulator's gas pressure at
#: rest at the charge position before the first motion (``rigctl.analysis.rest``)
REST_TABLE = "rest_pressure"
#: the layout of ``characteristics.parquet`` (which tables it holds); a run analysed for an
#: older layout is not up to date. 2: headline F–V, spring rates and rest pressures added;
#: 3: spring table and rates per stroke speed (``speed_m_s``), the rates' thermal state;
#: 4: blow-off knees with the fit's own interval beside the whole one (``blowoff_force_fit_ci_*``),
#: F–V points with the oil temperature where a run has a thermometer (``temperature_K``)
CHARACTERISTICS_LAYOUT = 4
#: columns that identify the run on every row of the dataset
ID_COLUMNS = ("run_id", "file", "rig", "procedure", "started_utc", "characteristic")
_HASH_BLOCK = 1 << 20
#: the option (a key of the manifest's options) that says whether the figures were drawn
FIGURES = "figures"


@dataclass(frozen=True)
class Job:
    """One run to analyse: its file, its analysis folder and its id (the file's path relative
    to the batch's root, without ``.mcap``)."""

    path: str
    out_dir: str
    run_id: str


@dataclass(frozen=True)
class Outcome:
    """What became of one run: ``analysed``, ``skipped`` (up to date) or ``failed``."""

    run_id: str
    path: str
    status: str
    message: str = ""
    seconds: float = 0.0


#: Dask settings of the local cluster. Measured on 2 cores (benchmarks/batch_speed.py): the
#: worker's statistical profiler (a stack sample of the task thread every 10 ms) cost the
#: workers 40 % more CPU than the task itself; nothing here reads its profiles. The event
#: loop's health tick and the system monitor (dashboard plots, no dashboard here) wake less
#: often. Workers are forked from a forkserver that has imported the analysis once
#: (``rigctl.cli._batch_preload``) instead of each importing it (about 10 s of CPU each).
LOCAL_CLUSTER_CONFIG: dict[str, Any] = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "500ms",
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.worker.multiprocessing-method": "forkserver",
}
#: what the forkserver imports before it forks a worker
FORKSERVER_PRELOAD = ("distributed", "rigctl.cli._batch_preload")


def local_cluster(n_workers: int) -> Any:
    """A ``LocalCluster`` of ``n_workers`` single-threaded worker processes on loopback, set
    up for the batch (``LOCAL_CLUSTER_CONFIG``); no dashboard. The caller closes it."""
    import logging

    import dask
    from dask.distributed import LocalCluster
    from distributed.utils import get_mp_context

    with dask.config.set(LOCAL_CLUSTER_CONFIG):
        # dask sets its own preload list on first use of the forkserver context; ours replaces
        # it (set before the forkserver starts: it starts with the first worker)
        get_mp_context().set_forkserver_preload(list(FORKSERVER_PRELOAD))
        return LocalCluster(
            n_workers=n_workers,
            threads_per_worker=1,  # the analysis is CPU-bound Python: one process per core
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
            # a worker stopping with the cluster can log a heartbeat traceback at ERROR; a
            # task's own failure still comes back through its future, one line per run
            silence_logs=logging.CRITICAL,
        )


def file_sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as stream:
        while block := stream.read(_HASH_BLOCK):
            digest.update(block)
    return digest.hexdigest()


def _manifest_of(job: Job, sha256: str, options: dict[str, Any]) -> dict[str, Any]:
    return {
        "file": job.path,
        "sha256": sha256,
        "rigctl": __version__,
        "characteristics_layout": CHARACTERISTICS_LAYOUT,
        "options": options,
    }


def is_up_to_date(job: Job, sha256: str, options: dict[str, Any]) -> bool:
    """The manifest in the run's analysis folder matches the file, rigctl and the options.

    The figures option matches when the folder has at least what is asked: a folder with
    figures is up to date for a batch without (the tables are the same either way), a folder
    without figures never for a batch with; a manifest that does not say is not up to date."""
    out = Path(job.out_dir)
    try:
        manifest = json.loads((out / MANIFEST).read_text())
    except (OSError, ValueError):
        return False
    wanted = _manifest_of(job, sha256, options)
    keys = ("sha256", "rigctl", "characteristics_layout")
    same = all(manifest.get(key) == wanted[key] for key in keys)
    had = manifest.get("options")
    if not isinstance(had, dict) or not isinstance(had.get(FIGURES), bool):
        return False
    rest = {k: v for k, v in options.items() if k != FIGURES}
    same = same and {k: v for k, v in had.items() if k != FIGURES} == rest
    figures = had[FIGURES] or not options[FIGURES]
    return same and figures and (out / CHARACTERISTICS).is_file()


def analyze_one(job: Job, options: dict[str, Any], force: bool = False) -> Outcome:
    """Analyse one run as ``rigctl analyze`` does, unless it is up to date; never raises."""
    import time

    start = time.perf_counter()
    try:
        sha256 = file_sha256(Path(job.path))
        if not force and is_up_to_date(job, sha256, options):
            return Outcome(job.run_id, job.path, "skipped")
        _analyze(job, sha256, options)
    except Exception as exc:  # a bad file (or anything else) never stops the batch
        from rigctl.errors import RigctlError

        message = str(exc) if isinstance(exc, RigctlError) else f"{type(exc).__name__}: {exc}"
        message = message.removeprefix(f"{job.path}: ")  # the outcome names the file
        return Outcome(job.run_id, job.path, "failed", " ".join(message.split()))
    return Outcome(job.run_id, job.path, "analysed", seconds=time.perf_counter() - start)


def _analyze(job: Job, sha256: str, options: dict[str, Any]) -> None:
    """What ``rigctl analyze RUN --out FOLDER`` does with the batch's options (the same
    options, the same ``write_folder``), with the characteristics and the batch manifest
    written into the same temporary folder, so that the folder is swapped in whole."""
    from rigctl.analysis.conditioning import DEFAULT_VELOCITY_BANDWIDTH_HZ
    from rigctl.analysis.output import RunIdentity, check_destination, write_folder
    from rigctl.analysis.pipeline import AnalysisOptions, analyze_run
    from rigctl.analysis.report import write_analysis

    run, out = Path(job.path), Path(job.out_dir)
    identity = [RunIdentity.of(run)]
    check_destination(out, identity, "analysis", force=False)
    bandwidth = options["velocity_bandwidth_hz"]
    an = analyze_run(
        run,
        AnalysisOptions(
            bandwidth_hz=DEFAULT_VELOCITY_BANDWIDTH_HZ if bandwidth is None else bandwidth,
            bandwidth_source="rigctl default" if bandwidth is None else "--velocity-bandwidth-hz",
            model=options["model"],
        ),
    )

    rest = _rest_pressure(run, an)

    def write(tmp: Path) -> dict[str, Path]:
        files = write_analysis(an, tmp, options["format"], options["mat"], figures=options[FIGURES])
        table = characteristics(an.tables() | {REST_TABLE: rest}, an.metadata, job)
        table.to_parquet(tmp / CHARACTERISTICS, index=False)
        manifest = _manifest_of(job, sha256, options)
        manifest["analysed_utc"] = datetime.now(UTC).isoformat(timespec="seconds")
        (tmp / MANIFEST).write_text(json.dumps(manifest, indent=2) + "\n")
        return {**files, "characteristics": tmp / CHARACTERISTICS, "batch": tmp / MANIFEST}

    write_folder(out, identity, "analysis", write)


def _rest_pressure(run: Path, an: Any) -> pd.DataFrame:
    """The run's ``rest_pressure`` table, from the samples before its first motion only."""
    from rigctl.analysis.rest import COLUMNS, first_motion_s, rest_pressures
    from rigctl.recording import load_run

    start = first_motion_s(an.segments)
    if start is None:
        return rest_pressures(an.samples.iloc[:0], None, an.metadata)
    window = load_run(run, columns=list(COLUMNS), start_s=0.0, end_s=start)
    return rest_pressures(window.samples, start, an.metadata)


def run_identity(metadata: dict[str, dict[str, str]]) -> dict[str, str]:
    """Rig, procedure and start time from a run's metadata records (empty when absent)."""
    return {
        "rig": metadata.get("rig", {}).get("name", ""),
        "procedure": metadata.get("procedure", {}).get("name", ""),
        "started_utc": metadata.get("run", {}).get("started_utc", ""),
    }


def characteristics(
    tables: dict[str, pd.DataFrame], metadata: dict[str, dict[str, str]], job: Job
) -> pd.DataFrame:
    """One long table of a run's characteristics: the rows of each table of
    ``CHARACTERISTIC_TABLES`` under ``characteristic`` = its name, the run's identity on each
    row, columns a table lacks left empty. Values are those of the analysis' CSV files."""
    import pandas as pd

    identity: dict[str, Any] = {"run_id": job.run_id, "file": job.path}
    identity.update(run_identity(metadata))
    # a time stamp (UTC), so that the dataset can be queried by date; missing: NaT
    started = str(identity["started_utc"])
    identity["started_utc"] = pd.to_datetime(started, utc=True) if started else pd.NaT
    parts = []
    for name in CHARACTERISTIC_TABLES:
        table = tables.get(name)
        if table is None or table.empty:
            continue
        part = table.copy()
        for column in reversed(ID_COLUMNS):
            value = name if column == "characteristic" else identity[column]
            if column in part.columns:
                part = part.rename(columns={column: f"{name}_{column}"})
            part.insert(0, column, value)
        parts.append(part)
    if not parts:
        return pd.DataFrame({column: pd.Series(dtype="object") for column in ID_COLUMNS})
    return pd.concat(parts, ignore_index=True, sort=False)


def write_dataset(out: Path, run_dirs: list[Path]) -> tuple[Path, int]:
    """(dataset folder, rows): the characteristics of ``run_dirs`` as one Parquet dataset
    under ``out``, partitioned by rig and procedure; the previous dataset is replaced."""
    import pyarrow as pa
    import pyarrow.dataset as ds
    import pyarrow.parquet as pq

    tables = [
        pq.read_table(d / CHARACTERISTICS) for d in run_dirs if (d / CHARACTERISTICS).is_file()
    ]
    tables = [t for t in tables if t.num_rows]
    target = out / DATASET
    staging = out / (DATASET + ".new")
    shutil.rmtree(staging, ignore_errors=True)
    rows = 0
    if tables:
        table = pa.concat_tables(tables, promote_options="permissive")
        rows = table.num_rows
        ds.write_dataset(
            table,
            staging,
            format="parquet",
            partitioning=["rig", "procedure"],
            partitioning_flavor="hive",
            basename_template="part-{i}.parquet",
        )
    else:
        staging.mkdir(parents=True)
    shutil.rmtree(target, ignore_errors=True)
    staging.replace(target)
    return target, rows


def options_dict(
    *, fmt: str, model: bool, mat: bool, bandwidth_hz: float | None, figures: bool = True
) -> dict[str, Any]:
    """The options that change an analysis' results, as the manifest keeps them
    (``figures``: as ``write_analysis`` takes it, figures drawn unless ``False``)."""
    return {
        "format": fmt,
        "model": model,
        "mat": mat,
        "velocity_bandwidth_hz": bandwidth_hz,
        FIGURES: figures,
    }


def outcome_dict(outcome: Outcome) -> dict[str, Any]:
    return asdict(outcome)

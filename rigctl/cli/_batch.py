"""The work of ``rigctl batch analyze``: one task per run, and the characteristics dataset.

``analyze_one`` is what a ``dask.distributed`` worker runs for one run file: it is the same
analysis as ``rigctl analyze`` (``AnalysisOptions`` → ``analyze_run`` → ``write_analysis``,
the functions that command calls) into the run's own analysis folder, followed by the run's
characteristics as ``characteristics.parquet`` and a manifest, ``batch.json``, all written
into a temporary folder that is renamed into place when complete (``write_folder``):

    {"file": ..., "sha256": ..., "rigctl": ..., "rigctl_code_sha256": ...,
     "libraries": {"numpy": ..., ...}, "characteristics_layout": 6, "options": {...},
     "analysed_utc": ...}

``rigctl_code_sha256`` is a hash of the rigctl package's own files (``code_sha256``): two
checkouts of one version (the same ``rigctl`` version string) that compute different numbers
have different hashes. ``libraries`` are the versions of the numerical libraries the analysis
computes with (``NUMERIC_LIBRARIES``: their filters, fits, medians and compiled loops are part
of every number). A run is up to date, and skipped, when its manifest has the file's
SHA-256, this rigctl's version and code hash, the same library versions, the same
characteristics layout and the same options, and its characteristics file is there; for the
figures, a folder with figures serves a batch without them, never the reverse.

A task runs only on the rigctl that started the batch: the batch hands each task its own code
hash (``RigctlCode``), and a worker whose imported rigctl hashes otherwise (another checkout
first on its ``sys.path``, another install on a cluster's machine) fails the run with both
packages' folders named, instead of analysing it with other code. The local cluster's worker
processes are started with the batch's own ``sys.path`` and without the working directory in
front of it (``local_cluster``): a Python started with ``-c``, as the forkserver is, puts the
working directory first, and a ``rigctl/`` folder there (an older checkout) won over the
installed package.
A run whose analysis fails or is killed half-way leaves its earlier folder as it was.
A task never raises: a bad file comes back as a ``failed`` outcome with the reason in one line.

``write_dataset`` gathers every run's characteristics into one Parquet dataset, partitioned by
rig and procedure (hive layout ``rig=.../procedure=...``, readable by pandas, Dask, DuckDB and
Spark): one row per F–V point, friction summary direction, spring point, blow-off result,
headline force at a reference velocity, spring rate and accumulator rest pressure (the
``characteristic`` column names the table), with the run's id, file, rig, procedure and start
time. It is derived data, rebuilt whole each time from every run folder in the results folder
(``gather_runs``), those of this batch and those of earlier batches into the same folder: a
results folder accumulates. An earlier run is kept when its file has gone from its path since
(its analysis is all the dataset needs; the summary says how many); a folder of another
characteristics layout is left out and named (its columns differ; re-analyse its run to bring it
back), and of two folders that analysed the same file (the same SHA-256, e.g. under two run ids)
only the newest analysis is in the dataset, so that no run is counted twice in the trends.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import shutil
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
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
#: F–V points with the oil temperature where a run has a thermometer (``temperature_K``);
#: 5: spring rates per direction (``direction``: compression and rebound fitted apart);
#: 6: spring rates fitted stroke by stroke (``n_strokes``, ``rate_spread_N_mm``);
#: 7: F–V points with both accumulators' split bound (``downstream_split_bound_N``), blow-off
#: rows with the lower bound of a valve that is not single-valued (``opening_force_at_least_*``)
CHARACTERISTICS_LAYOUT = 7
#: columns that identify the run on every row of the dataset
ID_COLUMNS = ("run_id", "file", "rig", "procedure", "started_utc", "characteristic")
_HASH_BLOCK = 1 << 20
#: the option (a key of the manifest's options) that says whether the figures were drawn
FIGURES = "figures"
#: what is not the package's code in its folder: Python's and numba's caches, derived from the
#: sources and written by whoever imports them (they differ between two copies of one code)
_CACHE_DIR = "__pycache__"
_CACHE_SUFFIXES = (".pyc", ".pyo", ".nbi", ".nbc")
#: the distributions whose numerics are in every number an analysis writes (numpy's and scipy's
#: filters, fits and linear algebra, pandas' group statistics, numba's compiled loops); a run
#: analysed under another version of any of them is not up to date: an upgrade that changes a
#: median's tie rule or a filter's edge handling changes the results, and a batch re-analyses
#: the runs rather than mix two versions' numbers in one dataset
NUMERIC_LIBRARIES = ("numpy", "scipy", "pandas", "numba")


def code_sha256() -> str:
    """SHA-256 of the rigctl package this process imported (``package_sha256``)."""
    import rigctl

    return package_sha256(Path(rigctl.__file__).resolve().parent)


@functools.cache
def library_versions() -> dict[str, str]:
    """The installed version of each of ``NUMERIC_LIBRARIES`` (distribution metadata, as pip
    reports it), in that order."""
    from importlib.metadata import version

    return {name: version(name) for name in NUMERIC_LIBRARIES}


@functools.cache
def package_sha256(root: Path) -> str:
    """SHA-256 of a package folder: every file in it (sources, the packaged rig file and DBC)
    but the caches, each as its path in the package, its size and its bytes, in path order.
    Computed once per process and folder (rigctl: about 2.5 MB, a few ms)."""
    digest = hashlib.sha256()
    files = (
        p
        for p in root.rglob("*")
        if p.is_file() and _CACHE_DIR not in p.parts and p.suffix not in _CACHE_SUFFIXES
    )
    for path in sorted(files, key=lambda p: p.relative_to(root).as_posix()):
        data = path.read_bytes()
        digest.update(f"{path.relative_to(root).as_posix()}\0{len(data)}\0".encode())
        digest.update(data)
    return digest.hexdigest()


@dataclass(frozen=True)
class RigctlCode:
    """The rigctl of the process that starts a batch: its package folder and code hash."""

    package: str
    sha256: str

    @classmethod
    def of_this_process(cls) -> RigctlCode:
        import rigctl

        return cls(str(Path(rigctl.__file__).resolve().parent), code_sha256())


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


@contextmanager
def _imports_as_this_process() -> Iterator[None]:
    """The environment of a Python started now imports what this process imports: its
    ``sys.path`` (the working directory for an empty entry, as ``multiprocessing.spawn`` does)
    as ``PYTHONPATH`` and ``PYTHONSAFEPATH`` set, so that nothing goes in front of it.

    The forkserver of the local cluster is such a Python (``python -c``), and Python 3.11's
    forkserver does not take the parent's path it is handed: without this it imported rigctl
    (its preload, ``FORKSERVER_PRELOAD``) from a ``rigctl/`` folder in the working directory,
    and every worker forked from it ran that code. Put back as it was on leaving."""
    names = ("PYTHONPATH", "PYTHONSAFEPATH")
    saved = {name: os.environ.get(name) for name in names}
    path = [entry or os.getcwd() for entry in sys.path]
    os.environ["PYTHONPATH"] = os.pathsep.join(path)
    os.environ["PYTHONSAFEPATH"] = "1"
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


def local_cluster(n_workers: int) -> Any:
    """A ``LocalCluster`` of ``n_workers`` single-threaded worker processes on loopback, set
    up for the batch (``LOCAL_CLUSTER_CONFIG``); no dashboard. The caller closes it.

    Its processes import the rigctl of this process, not one in the working directory
    (``_imports_as_this_process``; each task checks it too, ``analyze_one``)."""
    import logging

    import dask
    from dask.distributed import LocalCluster
    from distributed.utils import get_mp_context

    with dask.config.set(LOCAL_CLUSTER_CONFIG), _imports_as_this_process():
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
        "rigctl_code_sha256": code_sha256(),
        "libraries": library_versions(),
        "characteristics_layout": CHARACTERISTICS_LAYOUT,
        "options": options,
    }


def is_up_to_date(job: Job, sha256: str, options: dict[str, Any]) -> bool:
    """The manifest in the run's analysis folder matches the file, rigctl (its version and its
    code hash), the numerical libraries' versions and the options.

    The figures option matches when the folder has at least what is asked: a folder with
    figures is up to date for a batch without (the tables are the same either way), a folder
    without figures never for a batch with; a manifest that does not say is not up to date."""
    out = Path(job.out_dir)
    try:
        manifest = json.loads((out / MANIFEST).read_text())
    except (OSError, ValueError):
        return False
    wanted = _manifest_of(job, sha256, options)
    keys = ("sha256", "rigctl", "rigctl_code_sha256", "libraries", "characteristics_layout")
    same = all(manifest.get(key) == wanted[key] for key in keys)
    had = manifest.get("options")
    if not isinstance(had, dict) or not isinstance(had.get(FIGURES), bool):
        return False
    rest = {k: v for k, v in options.items() if k != FIGURES}
    same = same and {k: v for k, v in had.items() if k != FIGURES} == rest
    figures = had[FIGURES] or not options[FIGURES]
    return same and figures and (out / CHARACTERISTICS).is_file()


def analyze_one(
    job: Job, options: dict[str, Any], code: RigctlCode, force: bool = False
) -> Outcome:
    """Analyse one run as ``rigctl analyze`` does, unless it is up to date; never raises.

    ``code`` is the rigctl of the process that started the batch: a worker that imported other
    rigctl code fails the run (nothing written) and says which two packages differ."""
    import time

    start = time.perf_counter()
    try:
        here = RigctlCode.of_this_process()
        if here.sha256 != code.sha256:
            return Outcome(
                job.run_id,
                job.path,
                "failed",
                f"this worker's rigctl ({here.package}, code {here.sha256[:12]}) is not the "
                f"rigctl that started the batch ({code.package}, code {code.sha256[:12]}); "
                "give the workers the same rigctl (a rigctl/ folder in a worker's working "
                "directory comes first on its path)",
            )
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
    from rigctl.analysis.pipeline import DEFAULT_BANDWIDTH_SOURCE, AnalysisOptions, analyze_run
    from rigctl.analysis.report import write_analysis

    run, out = Path(job.path), Path(job.out_dir)
    identity = [RunIdentity.of(run)]
    check_destination(out, identity, "analysis", force=False)
    bandwidth = options["velocity_bandwidth_hz"]
    an = analyze_run(
        run,
        AnalysisOptions(
            bandwidth_hz=DEFAULT_VELOCITY_BANDWIDTH_HZ if bandwidth is None else bandwidth,
            bandwidth_source=(
                DEFAULT_BANDWIDTH_SOURCE if bandwidth is None else "--velocity-bandwidth-hz"
            ),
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


#: the suffix of a run's analysis folder in a results folder (``out/<run id>.analysis``)
RUN_FOLDER_SUFFIX = ".analysis"


@dataclass(frozen=True)
class Gathered:
    """The run folders of a results folder: those whose characteristics go into the dataset,
    and those left out, each with why (``gather_runs``)."""

    #: into the dataset: every run folder of the current layout, one per run file
    folders: list[Path]
    #: of ``folders``, those neither analysed nor found up to date by this batch
    earlier: list[Path] = field(default_factory=list)
    #: of ``folders``, those whose run file is not at the path its manifest names any more
    file_gone: list[Path] = field(default_factory=list)
    #: left out: (folder, its layout) of another characteristics layout
    other_layout: list[tuple[Path, Any]] = field(default_factory=list)
    #: left out: an older analysis of a file whose newest analysis is in another folder
    same_file: list[Path] = field(default_factory=list)
    #: left out: no readable manifest or no characteristics file
    unreadable: list[Path] = field(default_factory=list)


def _manifest(folder: Path) -> dict[str, Any] | None:
    try:
        manifest = json.loads((folder / MANIFEST).read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(manifest, dict) or not (folder / CHARACTERISTICS).is_file():
        return None
    return manifest


def gather_runs(out: Path, this_batch: list[Path]) -> Gathered:
    """Every run folder below ``out`` (``<run id>.analysis`` with a manifest), sorted into those
    that go into the dataset and those left out (``Gathered``). ``this_batch``: the folders this
    batch analysed or found up to date; the others are from earlier batches.

    Of two folders with the same file SHA-256 the one analysed last stays (this batch's first):
    a run analysed under two run ids (two batches given different roots) is one run."""
    mine = {folder.resolve() for folder in this_batch}
    folders = sorted(
        path.parent
        for path in out.rglob(MANIFEST)
        if path.parent.name.endswith(RUN_FOLDER_SUFFIX)
        and not path.parent.name.startswith(".")  # a write_folder temporary folder
    )
    kept: dict[str, tuple[Path, tuple[bool, str]]] = {}
    gathered = Gathered(folders=[])
    for folder in folders:
        manifest = _manifest(folder)
        if manifest is None:
            gathered.unreadable.append(folder)
            continue
        layout = manifest.get("characteristics_layout")
        if layout != CHARACTERISTICS_LAYOUT:
            gathered.other_layout.append((folder, layout))
            continue
        rank = (folder.resolve() in mine, str(manifest.get("analysed_utc", "")))
        key = str(manifest.get("sha256") or folder)
        if key in kept:
            older, newer = sorted([kept[key], (folder, rank)], key=lambda item: item[1])
            gathered.same_file.append(older[0])
            kept[key] = newer
        else:
            kept[key] = (folder, rank)
    for folder, (in_this_batch, _) in sorted(kept.values()):
        gathered.folders.append(folder)
        if not in_this_batch:
            gathered.earlier.append(folder)
        file = (_manifest(folder) or {}).get("file")
        if not isinstance(file, str) or not Path(file).is_file():
            gathered.file_gone.append(folder)
    gathered.same_file.sort()
    return gathered


def write_dataset(out: Path, this_batch: list[Path]) -> tuple[Path, int, Gathered]:
    """(dataset folder, rows, the run folders in it and left out): the characteristics of every
    run folder in ``out`` (``gather_runs``: this batch's and earlier batches') as one Parquet
    dataset under ``out``, partitioned by rig and procedure; the previous dataset is replaced."""
    import pyarrow as pa
    import pyarrow.dataset as ds
    import pyarrow.parquet as pq

    gathered = gather_runs(out, this_batch)
    tables = [pq.read_table(d / CHARACTERISTICS) for d in gathered.folders]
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
    return target, rows, gathered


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

"""`rigctl batch analyze`: the analysis of `rigctl analyze` on many runs, on a Dask cluster.

typer + rich here; each run is one task (``rigctl.cli._batch.analyze_one``) on a
``dask.distributed`` cluster: a ``LocalCluster`` of worker processes on loopback, one per core
unless ``--workers`` says otherwise, or the scheduler given with ``--scheduler``. The workers of
a cluster given must see the run files and ``--out`` at the same paths (a shared file system)
and have the same rigctl installed.
"""

from __future__ import annotations

import glob
import os
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from rigctl.cli import console, err_console
from rigctl.cli.analyze import PlotFormat, _check_bandwidth
from rigctl.errors import AnalysisError, RigctlError

if TYPE_CHECKING:
    from rigctl.cli._batch import Gathered, Job, Outcome

_GLOB_CHARS = set("*?[")
#: how long to wait for the scheduler given with --scheduler [s]
CONNECT_TIMEOUT_S = 10
#: the help panel of the figure options of `batch analyze`: beside the others, the column of
#: --no-figures would narrow the option names' column until 80-column help cuts them
_FIGURES_PANEL = "Figures"


def _missing_dask() -> RigctlError:
    return RigctlError(
        "batch needs dask.distributed, which is not installed",
        hint="install rigctl[batch]: pip install 'rigctl[batch]'",
    )


def _root_of(pattern: str) -> Path:
    """The folder part of a pattern before its first wildcard (run ids are relative to it)."""
    parts = Path(pattern).parts
    fixed = []
    for part in parts:
        if _GLOB_CHARS & set(part):
            break
        fixed.append(part)
    else:  # no wildcard: a file (its folder) or a folder
        root = Path(pattern)
        return root if root.is_dir() else root.parent
    return Path(*fixed) if fixed else Path(".")


def find_runs(patterns: list[str], out: Path) -> list[Job]:
    """Every ``.mcap`` file the patterns match (a folder: the files in it and below), each
    with its analysis folder ``out/<run id>.analysis``; ``AnalysisError`` when none match."""
    from rigctl.cli._batch import RUN_FOLDER_SUFFIX, Job

    jobs: dict[Path, Job] = {}
    for pattern in patterns:
        root = _root_of(pattern)
        if Path(pattern).is_dir():
            matches = sorted(glob.glob(os.path.join(pattern, "**", "*.mcap"), recursive=True))
        else:
            matches = sorted(glob.glob(pattern, recursive=True))
        for match in matches:
            path = Path(match)
            if not path.is_file() or path.resolve() in jobs:
                continue
            relative = path.relative_to(root) if path.is_relative_to(root) else Path(path.name)
            run_id = relative.with_suffix("").as_posix()
            # the manifest and the dataset name the file by its absolute path: a later batch
            # (from another folder) or a worker elsewhere finds it there, or knows it has gone
            jobs[path.resolve()] = Job(
                str(path.absolute()), str(out / f"{run_id}{RUN_FOLDER_SUFFIX}"), run_id
            )
    if not jobs:
        raise AnalysisError(
            "no run file matches",
            value=" ".join(patterns),
            hint='quote the pattern so that rigctl expands it: "runs/**/*.mcap"',
        )
    ids = [job.run_id for job in jobs.values()]
    if len(set(ids)) < len(ids):
        twice = sorted({i for i in ids if ids.count(i) > 1})
        raise AnalysisError(
            "two run files would share one analysis folder",
            value=twice[0],
            hint="give one pattern per folder tree, or patterns with distinct roots",
        )
    return sorted(jobs.values(), key=lambda job: job.run_id)


def _client(scheduler: str | None, workers: int | None) -> tuple[Any, Any, str]:
    """(client, local cluster or None, what it is, in words)."""
    try:
        from dask.distributed import Client
    except ImportError:
        raise _missing_dask() from None
    if scheduler is not None:
        try:
            client = Client(scheduler, timeout=f"{CONNECT_TIMEOUT_S}s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise RigctlError(
                f"cannot reach the Dask scheduler ({' '.join(str(exc).split())[:200]})",
                field="--scheduler",
                value=scheduler,
                allowed="the address of a running scheduler, e.g. tcp://HOST:8786",
            ) from None
        n = len(client.scheduler_info().get("workers", {}))
        return client, None, f"scheduler {scheduler} ({n} workers)"
    from rigctl.cli._batch import local_cluster

    n = workers or os.cpu_count() or 1
    cluster = local_cluster(n)
    return Client(cluster), cluster, f"local cluster of {n} worker processes on 127.0.0.1"


def _run_all(client: Any, jobs: list[Job], options: dict[str, Any], force: bool) -> list[Outcome]:
    from dask.distributed import as_completed
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    from rigctl.cli._batch import Outcome, RigctlCode, analyze_one

    code = RigctlCode.of_this_process()  # each task checks that its worker runs this code
    futures = {
        client.submit(analyze_one, job, options, code, force, pure=False, key=f"analyze-{i}"): job
        for i, job in enumerate(jobs)
    }
    outcomes: list[Outcome] = []
    with Progress(
        TextColumn("runs"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.description}"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=err_console,
        refresh_per_second=2,  # runs take seconds each; a redraw every 0.5 s is enough
        disable=not err_console.is_terminal,
    ) as progress:
        task = progress.add_task("", total=len(jobs))
        for future in as_completed(futures):
            job = futures[future]
            try:
                outcome = future.result()
            except Exception as exc:  # the worker itself failed (killed, out of memory)
                outcome = Outcome(job.run_id, job.path, "failed", f"{type(exc).__name__}: {exc}")
            outcomes.append(outcome)
            if outcome.status == "failed":
                progress.console.print(
                    f"[bold red]failed[/] {outcome.path}: {outcome.message}",
                    highlight=False,
                    markup=True,
                    soft_wrap=True,
                )
            failed = sum(o.status == "failed" for o in outcomes)
            progress.update(task, advance=1, description=f"{failed} failed" if failed else "")
    return sorted(outcomes, key=lambda o: o.run_id)


def analyze(
    patterns: Annotated[
        list[str],
        typer.Argument(
            help='Run files: glob patterns (quoted, ** for folders below: "runs/**/*.mcap") or '
            "folders (every .mcap below)."
        ),
    ],
    out: Annotated[
        Path,
        typer.Option(
            "--out", help="Results folder: <run id>.analysis/ per run and characteristics/."
        ),
    ],
    scheduler: Annotated[
        str | None,
        typer.Option(
            "--scheduler",
            help="Address of a running Dask scheduler (tcp://HOST:8786). Default: a local "
            "cluster on this machine.",
        ),
    ] = None,
    workers: Annotated[
        int | None,
        typer.Option(
            "--workers", help="Worker processes of the local cluster (>= 1). Default: one per core."
        ),
    ] = None,
    fmt: Annotated[
        PlotFormat,
        typer.Option(
            "--format", help="Figure file format (png or svg).", rich_help_panel=_FIGURES_PANEL
        ),
    ] = PlotFormat.png,
    no_model: Annotated[
        bool, typer.Option("--no-model", help="Skip the reference-model comparison.")
    ] = False,
    mat: Annotated[
        bool,
        typer.Option(
            "--mat",
            help="Also write analysis.mat: samples (the channels as recorded, "
            "not delay-aligned; valve1/valve2 = coil commands), conditioned (what the "
            "analysis used; acc1/acc2_connected), every table, units (SI).",
        ),
    ] = False,
    bandwidth: Annotated[
        float | None,
        typer.Option(
            "--velocity-bandwidth-hz",
            help="Bandwidth of the velocity differentiation [Hz] (default as analyze: 50, a "
            "tenth of the DAQ rate at 200 Hz or less).",
        ),
    ] = None,
    force: Annotated[
        bool, typer.Option("--force", help="Analyse every run again, even when up to date.")
    ] = False,
    figures: Annotated[
        bool,
        typer.Option(
            "--figures/--no-figures",
            help="Draw each run's figures (most of the time an analysis takes). --no-figures: "
            "the tables and the report only; the report's title says the figures were left "
            "out. A run analysed without figures is analysed again by a batch with them; one "
            "with figures is up to date for a batch without (and keeps them).",
            rich_help_panel=_FIGURES_PANEL,
        ),
    ] = True,
) -> None:
    """The analysis of `rigctl analyze` on every run, as tasks on a Dask cluster.

    Each run gets its analysis folder as `rigctl analyze --out` writes it (tables, figures
    unless --no-figures, report.html), plus characteristics.parquet and a manifest (batch.json:
    file SHA-256, rigctl version and a hash of its code, the numpy, scipy, pandas and numba
    versions, options). A run whose manifest matches
    is up to date and skipped. A run that fails is reported in one line and the batch goes on.
    Then the F–V points, friction, spring and blow-off results of every run analysed into --out,
    by this batch and by earlier ones, go into one Parquet dataset (the characteristics folder
    in --out), partitioned by rig and procedure, with the run's id, file, rig, procedure and
    start time: a results folder accumulates runs. A run whose file has gone since stays in it;
    a folder of an older characteristics layout is left out and named (analyse its run again).
    batch.csv lists the outcomes of this batch.

    Exit 0 when every run is analysed or up to date, 2 when a run failed or the input is bad.
    """
    from rigctl.cli._batch import options_dict, write_dataset

    if scheduler is not None and workers is not None:
        raise RigctlError(
            "--workers sizes the local cluster; a cluster given with --scheduler has its own",
            field="--workers",
            value=workers,
        )
    if workers is not None and workers < 1:
        raise RigctlError(
            "a local cluster needs at least one worker",
            field="--workers",
            value=workers,
            allowed=">= 1",
        )
    if out.exists() and not out.is_dir():
        raise AnalysisError(
            "is an existing file, not a folder; give a folder (created when missing)",
            file=out,
            field="--out",
        )
    if bandwidth is not None:
        _check_bandwidth(bandwidth)
    jobs = find_runs(patterns, out)
    options = options_dict(
        fmt=fmt.value, model=not no_model, mat=mat, bandwidth_hz=bandwidth, figures=figures
    )
    client, cluster, where = _client(scheduler, workers)
    try:
        err_console.print(f"{len(jobs)} run(s) on a {where}", highlight=False)
        outcomes = _run_all(client, jobs, options, force)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    by_id = {job.run_id: job for job in jobs}
    folder_of = {o.run_id: Path(by_id[o.run_id].out_dir) for o in outcomes}
    done = [folder_of[o.run_id] for o in outcomes if o.status != "failed"]
    failed = {folder_of[o.run_id].resolve() for o in outcomes if o.status == "failed"}
    dataset, rows, gathered = write_dataset(out, done)
    _write_outcomes(out, outcomes)
    counts = {s: sum(o.status == s for o in outcomes) for s in ("analysed", "skipped", "failed")}
    left_out = "" if figures else "; figures left out (--no-figures)"
    console.print(
        f"{counts['analysed']} analysed, {counts['skipped']} up to date (skipped), "
        f"{counts['failed']} failed; characteristics of {len(gathered.folders)} run(s) "
        f"({len(gathered.folders) - len(gathered.earlier)} of this batch, "
        f"{len(gathered.earlier)} from earlier batches): {rows} rows in "
        f"{dataset}/ (partitioned by rig, procedure); outcomes of this batch in "
        f"{out / 'batch.csv'}{left_out}",
        highlight=False,
    )
    _say_what_the_dataset_kept(out, gathered, failed)
    if counts["failed"]:
        raise typer.Exit(2)


#: how many folders a note on the dataset names before it says "and N more"
_NAMED_FOLDERS = 3


def _folders(out: Path, folders: list[Path]) -> str:
    names = [folder.relative_to(out).as_posix() for folder in folders]
    more = len(names) - _NAMED_FOLDERS
    return ", ".join(names[:_NAMED_FOLDERS]) + (f" and {more} more" if more > 0 else "")


def _say_what_the_dataset_kept(out: Path, gathered: Gathered, failed: set[Path]) -> None:
    """One line for each kind of run folder the dataset kept from before or left out."""
    from rigctl.cli._batch import CHARACTERISTICS, CHARACTERISTICS_LAYOUT, MANIFEST

    notes = []
    failed_kept = [f for f in gathered.earlier if f.resolve() in failed]
    if failed_kept:
        notes.append(
            f"kept the earlier analysis of {len(failed_kept)} run(s) that failed in this "
            f"batch: {_folders(out, failed_kept)}"
        )
    if gathered.file_gone:
        notes.append(
            f"kept {len(gathered.file_gone)} run(s) whose file is no longer at the path "
            f"it was analysed from (their analysis folders remain): "
            f"{_folders(out, gathered.file_gone)}"
        )
    if gathered.other_layout:
        layouts = sorted({str(layout) for _, layout in gathered.other_layout})
        notes.append(
            f"left out {len(gathered.other_layout)} run folder(s) of another characteristics "
            f"layout ({', '.join(layouts)}; this rigctl writes {CHARACTERISTICS_LAYOUT}): "
            f"{_folders(out, [f for f, _ in gathered.other_layout])}; analyse their runs "
            "again into this folder to bring them back"
        )
    if gathered.same_file:
        notes.append(
            f"left out {len(gathered.same_file)} older analysis folder(s) of a file whose "
            f"newest analysis is in the dataset (the same SHA-256): "
            f"{_folders(out, gathered.same_file)}"
        )
    if gathered.unreadable:
        notes.append(
            f"left out {len(gathered.unreadable)} run folder(s) without a readable "
            f"{MANIFEST} or {CHARACTERISTICS}: {_folders(out, gathered.unreadable)}"
        )
    for note in notes:
        console.print(f"dataset: {note}", highlight=False, soft_wrap=True)


def _write_outcomes(out: Path, outcomes: list[Outcome]) -> None:
    import pandas as pd

    from rigctl.cli._batch import outcome_dict

    pd.DataFrame([outcome_dict(o) for o in outcomes]).to_csv(out / "batch.csv", index=False)


def trends(
    results: Annotated[
        Path,
        typer.Argument(
            help="Results folder of `rigctl batch analyze` (--out), or its "
            "characteristics/ dataset."
        ),
    ],
    out: Annotated[
        Path | None,
        typer.Option(
            "--out",
            help="Folder for trends.html, the CSV files and figures. Default: RESULTS/trends/.",
        ),
    ] = None,
    fmt: Annotated[
        PlotFormat, typer.Option("--format", help="Figure file format (png or svg).")
    ] = PlotFormat.png,
) -> None:
    """Each headline value of each rig over the runs' start times, from the characteristics
    dataset of `rigctl batch analyze`: force at the reference velocities per current, static
    and dynamic friction, blow-off per direction, spring rate per accumulator selection, stroke
    speed and direction and each accumulator's gas pressure at rest at the charge position,
    each with its uncertainty.

    A run is flagged outside the spread when |z| > 3.5, z = (x - median) / sqrt((1.4826 MAD)^2
    + u^2) over the series' runs; a series of fewer than 5 runs is "not enough runs to judge"
    and never flagged. Only values whose status is "ok" are judged or used to judge: the others
    are shown, marked not ok with their status, outside the median, spread, flags and trend.
    A trend (Theil-Sen slope) is rising or falling when its 95 % interval
    excludes 0: a leaking accumulator seal shows as a falling rest pressure. For negative
    (rebound) values it says what the magnitude does: "rising in magnitude".

    Writes trends.html, trends.csv (every run's value, z and flag), trend_series.csv and one
    figure per rig and group. Exit 0, 2 for a missing or unreadable dataset.
    """
    from rigctl.analysis.trends import MIN_RUNS, Z_FLAG, write_trends
    from rigctl.cli._batch import DATASET

    if (results / DATASET).is_dir():
        dataset = results / DATASET
    elif results.is_dir() and next(results.glob("**/*.parquet"), None) is not None:
        dataset = results  # the dataset folder itself
    else:
        raise AnalysisError(
            "no characteristics dataset here" if results.exists() else "does not exist",
            file=results,
            hint="give the --out folder of `rigctl batch analyze`",
        )
    target = (
        out if out is not None else (results if dataset != results else dataset.parent) / "trends"
    )
    if target.exists() and not target.is_dir():
        raise AnalysisError("is an existing file, not a folder", file=target, field="--out")
    data = _read_dataset(dataset)
    files = write_trends(data, target, fmt.value, source=str(dataset))
    import pandas as pd

    series = pd.read_csv(files["trend_series"])
    points = pd.read_csv(files["trends"])
    judged = series[series["n_runs"] >= MIN_RUNS]
    console.print(
        f"{data['run_id'].nunique()} run(s), {len(series)} series of "
        f"{series['rig'].nunique()} rig(s); {len(judged)} with >= {MIN_RUNS} runs judged, "
        f"{len(series) - len(judged)} not enough runs to judge",
        highlight=False,
    )
    not_ok = points[~points["ok"].astype(bool)]
    if len(not_ok):
        console.print(
            f"{len(not_ok)} value(s) not ok (status in trends.csv) shown but left out of their "
            "series' median, spread, flags and trend",
            highlight=False,
        )
    for row in points[points["flagged"]].to_dict("records"):
        console.print(
            f"[bold red]outside the spread[/] {row['rig']} / {row['series']}: run "
            f"{row['run_id']} {row['value']:.6g} ± {row['u']:.2g} {row['unit']} "
            f"(|z| = {abs(row['z']):.1f} > {Z_FLAG:g})",
            highlight=False,
        )
    moving = series["trend"].astype(str).str.startswith(("rising", "falling"))
    for s in series[moving].to_dict("records"):
        console.print(
            f"[bold]{s['trend']}[/] {s['rig']} / {s['series']}: {s['change_over_span']:+.4g} "
            f"{s['unit']} over {s['n_runs']} runs ({s['slope_low_per_day']:.3g} to "
            f"{s['slope_high_per_day']:.3g} {s['unit']}/day, 95 %)",
            highlight=False,
        )
    console.print(f"trends in {files['html']}", highlight=False)


def _read_dataset(dataset: Path) -> Any:
    try:
        import pandas as pd

        data = pd.read_parquet(dataset)
    except ImportError:
        raise RigctlError(
            "batch trends reads Parquet with pyarrow, which is not installed",
            hint="install rigctl[batch]: pip install 'rigctl[batch]'",
        ) from None
    except Exception as exc:  # a damaged or foreign Parquet file
        raise AnalysisError(
            f"cannot read the characteristics dataset ({' '.join(str(exc).split())[:200]})",
            file=dataset,
        ) from None
    for column in ("run_id", "rig", "characteristic", "started_utc"):
        if column not in data.columns:
            raise AnalysisError(
                f"is not a characteristics dataset of rigctl batch analyze (no {column} column)",
                file=dataset,
            )
    return data


def register(app: typer.Typer) -> None:
    """Add the ``batch`` group to the top-level app."""
    from rigctl.cli._options import ListParamsCommand

    batch = typer.Typer(
        name="batch",
        no_args_is_help=True,
        help="Many runs at once, on a Dask cluster (needs the rigctl\\[batch] extra).",
    )
    batch.command("analyze", cls=ListParamsCommand)(analyze)
    batch.command("trends")(trends)
    app.add_typer(batch)

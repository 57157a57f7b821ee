"""`rigctl export`: a run file as Parquet, CSV, .mat, MDF4, or its CAN frames as BLF/ASC."""

from __future__ import annotations

from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape

from rigctl.cli import console, err_console
from rigctl.errors import ConfigError


class Format(StrEnum):
    parquet = "parquet"
    csv = "csv"
    mat = "mat"
    mf4 = "mf4"
    blf = "blf"
    asc = "asc"


def export(
    run_file: Annotated[Path, typer.Argument(help="Run file (.mcap) written by `rigctl run`.")],
    to: Annotated[
        list[Format],
        typer.Option(
            "--to",
            case_sensitive=False,
            metavar="|".join(Format),
            help="parquet or csv: a folder with one file per table (samples, segments, "
            "events, commands, frames) and a channels table of units; mat: one MATLAB file; "
            "mf4: ASAM MDF4 with units; blf or asc: the raw CAN frames (runs recorded with "
            "--log-frames). Once: two different formats are refused.",
        ),
    ],
    out: Annotated[
        Path | None,
        typer.Option(
            "--out",
            help="Where to write. Default: beside the run file, RUN_parquet/, RUN_csv/, "
            "RUN.mat, RUN.mf4, RUN.blf or RUN.asc.",
        ),
    ] = None,
    overwrite: Annotated[
        bool, typer.Option("--overwrite", help="Replace the --out file or folder if it exists.")
    ] = False,
) -> None:
    """Write a run file in the format of another tool, without changing it.

    Channel names are the MCAP message field names in every format (force, p_strut,
    cvv_current); times are daq_time_ns (int64, DAQ clock, ns) and t_s (s since the first
    sample) in every table; units are SI (docs/export.md). A failed export leaves no partial
    output.
    """
    from rigctl.recording import load_run
    from rigctl.recording.export import default_out, write_atomically
    from rigctl.recording.export import export as write

    formats = list(dict.fromkeys(f.value for f in to))
    if len(formats) > 1:
        # click keeps the last of a repeated option: which one was meant is not known
        raise ConfigError(
            f"given {len(formats)} times with different formats: {', '.join(formats)}",
            field="--to",
            hint="export one format per command",
        )
    fmt = formats[0]
    with err_console.status(f"reading {escape(str(run_file))}"):
        run = load_run(run_file)
    target = out if out is not None else default_out(run_file, fmt)
    with err_console.status(f"writing {escape(str(target))}"):
        if fmt in ("blf", "asc"):
            from rigctl.rig.can.canlog import write_can_log

            counted: list[int] = []
            write_atomically(
                target, overwrite, lambda tmp: counted.append(write_can_log(run.frames, tmp, fmt))
            )
            what = f"{counted[0]} CAN frames, sorted by host time"
            files = [target]
        else:
            files = write(run, fmt, target, overwrite=overwrite)
            what = (
                f"{run.sample_count} samples, {len(run.segments)} segments, "
                f"{len(run.events)} events"
            )
    for warning in run.warnings:
        err_console.print(f"[yellow]warning:[/] {escape(warning)}")
    console.print(f"written: {escape(str(target))} ({what})", highlight=False)
    if len(files) > 1:
        console.print("  " + ", ".join(escape(f.name) for f in files), highlight=False)


def register(app: typer.Typer) -> None:
    """Add this module's commands to the top-level app."""
    app.command("export")(export)

"""`rigctl import`: a CSV, MDF4 or another logger's MCAP file as a rigctl run file.

typer + rich only; the work is ``rigctl.importer`` (imported inside the command).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape

from rigctl.cli import console


def import_(
    source: Annotated[
        Path, typer.Argument(help="File to import: .csv, .mf4 (ASAM MDF4) or .mcap.")
    ],
    map_path: Annotated[
        Path,
        typer.Option(
            "--map",
            help="Import map (TOML): time base, source column, unit, scale and offset of each "
            "channel, test conditions. See docs/import-map.md.",
        ),
    ],
    rig: Annotated[
        Path,
        typer.Option(
            "--rig",
            help="Rig file of the bench the data came from: piston area, sensor filters and "
            "ranges, model parameters (recorded in the run with where each came from).",
        ),
    ],
    out: Annotated[
        Path, typer.Option("--out", help="Run file to write (.mcap); never overwritten.")
    ],
) -> None:
    """Import data from another bench into a run file that `rigctl analyze` reads.

    Every channel the map names is converted to SI; channels the source does not have are NaN
    and the analysis says what is unavailable without them. Unknown columns, numbers that do not
    parse, time that goes back or repeats and unit strings rigctl does not know are errors naming
    the line; the run file is written whole or not at all.
    """
    from rigctl.importer import import_run

    report = import_run(source, map_path, rig, out)
    console.print(
        f"imported {report.samples} rows ({report.duration_s:.6g} s at {report.rate_hz:.6g} Hz) "
        f"from {escape(str(report.source))} ({report.format})",
        highlight=False,
    )
    for name, where in report.channels.items():
        nan = report.nan_counts.get(name, 0)
        extra = f", {nan} empty" if nan else ""
        console.print(f"  {name:<13} ← {escape(where)}{extra}", highlight=False)
    if report.missing_channels:
        console.print(
            "  not in the source (NaN): " + ", ".join(report.missing_channels), highlight=False
        )
    for note in report.notes:
        console.print(f"  [yellow]note:[/] {escape(note)}", highlight=False)
    console.print(f"wrote {escape(str(report.out))}", highlight=False)


def register(app: typer.Typer) -> None:
    """Add ``import`` to the top-level app."""
    app.command("import")(import_)

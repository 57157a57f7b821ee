"""`rigctl identify`: the strut's own model parameters from its bench runs.

typer + rich only; the work is ``rigctl.identify`` (imported inside the command, with the
analysis, scipy and the compiled model, so that ``rigctl --help`` stays fast).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from rigctl.cli import console, err_console


def _g(value: float, unit: str = "", digits: int = 6) -> str:
    return "–" if not math.isfinite(value) else f"{value:.{digits}g} {unit}".strip()


def identify(
    runs: Annotated[
        list[Path], typer.Argument(help="Recorded runs (.mcap) of one strut on one rig.")
    ],
    out: Annotated[
        Path,
        typer.Option(
            "--out",
            help="Parameter file to write (TOML, the format --params reads). Its tables go "
            "beside it, in <out>.identify/.",
        ),
    ],
    fix: Annotated[
        list[str] | None,
        typer.Option(
            "--fix",
            metavar="NAME=VALUE",
            help="Hold a model parameter at VALUE (SI, names as `rigctl model params`); "
            "repeatable.",
        ),
    ] = None,
    only: Annotated[
        list[str] | None,
        typer.Option(
            "--only",
            metavar="GROUP",
            help="Identify only this group (gas, friction, blowoff, cvv, cvv_response, sv10, "
            "oil); repeatable.",
        ),
    ] = None,
) -> None:
    """Identify the strut's parameters (gas, friction, blow-off, CVV, SV10, oil) from its runs.

    Each group is identified from the runs that excite it; every value is written with its
    standard error, its 95 % interval, the runs it came from and the fit residual. A parameter
    the runs do not determine keeps its nominal value, and the output says so and why.
    """
    from rich.progress import Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

    from rigctl.identify import IdentifyError, parse_fix, write_results
    from rigctl.identify import identify as run_identify

    if out.exists() and out.is_dir():
        raise IdentifyError(
            "is a folder; give the parameter file to write", file=out, field="--out"
        )
    fixed = parse_fix(fix or [])
    with Progress(
        SpinnerColumn(),
        TextColumn("{task.description}"),
        TimeElapsedColumn(),
        console=err_console,
        transient=True,
        disable=not err_console.is_terminal,
    ) as progress:
        task = progress.add_task("loading", total=None)
        result = run_identify(
            runs,
            fix=fixed,
            only=only or (),
            progress=lambda s: progress.update(task, description=s),
        )
    for note in result.notes:
        err_console.print(f"[yellow]note:[/] {note}", highlight=False)
    table = Table(title=f"identified from {len(result.runs)} run(s)")
    table.add_column("parameter", no_wrap=True)
    for col in ("value", "SE", "95 % interval", "nominal"):
        table.add_column(col, justify="right")
    for g in result.groups:
        for e in g.estimates:
            table.add_row(
                e.name,
                _g(e.value, e.unit),
                _g(e.se, digits=2),
                f"{_g(e.low, digits=5)} … {_g(e.high, digits=5)}",
                _g(e.nominal, digits=4),
            )
        for u in g.undetermined:
            table.add_row(u.name, "(nominal)", "", "", _g(u.nominal, u.unit, 4))
    console.print(table)
    for g in result.groups:
        style = "green" if g.status == "identified" else "yellow"
        console.print(f"[{style}]{g.group}: {g.status}[/]. {g.message}", highlight=False)
        for u in g.undetermined:
            console.print(f"  {u.name} stays nominal: {u.reason}", highlight=False)
    files = write_results(result, out)
    console.print(f"wrote {files[0]} and {files[1].parent}/", highlight=False)
    if len(files) > 3:
        console.print(f"report: {files[3]}", highlight=False)


def register(app: typer.Typer) -> None:
    """Add ``identify`` to the top-level app."""
    app.command("identify")(identify)

"""`rigctl identify`: the strut's own model parameters from its bench runs.

typer + rich only; the work is ``rigctl.identify`` (imported inside the command, with the
analysis, scipy and the compiled model, so that ``rigctl --help`` stays fast).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated

import typer
from rich import box
from rich.markup import escape
from rich.table import Table

from rigctl.cli import console, err_console
from rigctl.cli._options import ListParamsCommand

#: the value column of a parameter these runs do not determine: the nominal model's value
_NOMINAL = "(nominal)"
#: ... or the gas-charge record's (a charge pressure of a charge record the run carries)
_CHARGED = "(charge record)"
#: how ``Constants.param_sources`` starts the source of a value the gas-charge record gives
_CHARGE_SOURCE = "charge record"


def _g(value: float, unit: str = "", digits: int = 6) -> str:
    return "–" if not math.isfinite(value) else f"{value:.{digits}g} {unit}".strip()


def _c(value: float, digits: int, strip: bool = False) -> str:
    """``value`` to ``digits`` significant digits, the exponent short (6.42e6, 9.5e-7);
    ``strip``: without trailing zeros (a nominal value, not a measured one)."""
    if math.isfinite(value) and value != 0 and not 1e-2 <= abs(value) < 1e5:
        text = f"{value:.{digits - 1}e}"
        if strip:
            mantissa, _, exponent = text.partition("e")
            text = f"{mantissa.rstrip('0').rstrip('.')}e{exponent}"
    else:
        text = _g(value, digits=digits)
    mantissa, e, exponent = text.partition("e")
    return f"{mantissa}e{int(exponent)}" if e else text


def _digits(value: float, se: float) -> int:
    """Significant digits that show ``value`` to the second digit of its standard error."""
    if not (math.isfinite(value) and math.isfinite(se)) or value == 0 or se <= 0:
        return 6
    return min(8, max(2, math.floor(math.log10(abs(value))) - math.floor(math.log10(se)) + 2))


def identify(
    ctx: typer.Context,
    runs: Annotated[
        list[Path],
        typer.Argument(metavar="RUN.mcap", help="Recorded runs (.mcap) of one strut on one rig."),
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
    params: Annotated[
        Path | None,
        typer.Option(
            "--params",
            help="Parameter file (as analyze --params) whose values the nominal model takes "
            "over the runs' model record; its \\[standard_error] table (name = SE) states "
            "uncertainties of nominal values: those of friction_peak_velocity_m_s and "
            "friction_decay_velocity_m_s are carried into the friction levels' SEs (F_s and "
            "F_d are solved together). `identify --out` writes such a table of its own SEs.",
        ),
    ] = None,
    force: Annotated[
        bool,
        typer.Option(
            "--force", help="Replace an existing parameter file (and its <out>.identify/ tables)."
        ),
    ] = False,
) -> None:
    """Identify the strut's parameters (gas, friction, blow-off, CVV, SV10, oil) from its runs.

    Each group is identified from the runs that excite it; every value is written with its
    standard error, its 95 % interval, the runs it came from and the fit residual. A parameter
    the runs do not determine keeps its nominal value, and the output says so and why.
    """
    from rich.progress import Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

    from rigctl.identify import N_OF_SHORT, IdentifyError, parse_fix, write_results
    from rigctl.identify import identify as run_identify

    if out.exists() and out.is_dir():
        raise IdentifyError(
            "is a folder; give the parameter file to write", file=out, field="--out"
        )
    _claim(ctx, out)
    if out.exists() and not force:
        # a second identification (say --only one group) would lose the other groups' values
        raise IdentifyError(
            "exists; refusing to replace a parameter file",
            file=out,
            field="--out",
            hint="give another --out, or --force to replace it",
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
            params=params,
        )
    for note in result.notes:
        err_console.print(f"[yellow]note:[/] {escape(note)}", highlight=False)
    # no vertical rules and numbers to the precision of their SE, so that the table fits a
    # terminal (or a log, 80 columns) without a number cut off; the files keep full precision
    # (each name ends in its unit, as in the parameter file)
    table = Table(
        title=f"identified from {len(result.runs)} run(s)",
        box=box.SIMPLE_HEAD,
        padding=(0, 0, 0, 1),
        pad_edge=False,
    )
    table.add_column("parameter", no_wrap=True)
    for col in ("value", "SE", "95 %", "nominal"):
        table.add_column(col, justify="right", overflow="fold", no_wrap=True)
    # the count and what it counts ("16630 rdg"): on a narrow terminal the one column that
    # wraps, at its space, so that no number is cut
    table.add_column("n", justify="right", overflow="fold")
    #: what derived values rest on -> its mark (values resting on the same share one)
    derived: dict[tuple[str, ...], int] = {}
    #: the first run's source of each nominal value: a value not identified that its gas-charge
    #: record gives is labelled as such, not as the model's nominal one
    first_run = result.loaded[0] if result.loaded else None
    charged: dict[str, list[str]] = {}
    #: the short forms of what the counts count (column n) -> the words, for the legend
    counted: dict[str, str] = {}
    for g in result.groups:
        for e in g.estimates:
            short = N_OF_SHORT.get(e.n_of, e.n_of)
            counted[short] = e.n_of
            n = f"{e.n} {short}"
            if e.rests_on:
                # a value converted with a thesis prototype constant: no SE or interval, a
                # mark that the lines under the table explain
                mark = derived.setdefault(e.rests_on, len(derived) + 1)
                table.add_row(
                    e.name,
                    _c(e.value, 5),
                    "–",
                    f"derived ({mark})",
                    _c(e.nominal, 4, strip=True),
                    n,
                )
                continue
            d = _digits(e.value, e.se)
            half = (e.high - e.low) / 2
            if math.isfinite(half) and math.isclose(e.low + half, e.value, rel_tol=1e-9):
                ci = f"±{_c(half, 2)}"
            else:
                ci = f"{_c(e.low, d)} … {_c(e.high, d)}"
            table.add_row(
                e.name,
                _c(e.value, d),
                _c(e.se, 2),
                ci,
                _c(e.nominal, 4, strip=True),
                n,
            )
        for u in g.undetermined:
            source = first_run.sources.get(u.name, "") if first_run is not None else ""
            label = _NOMINAL
            if source.startswith(_CHARGE_SOURCE):
                label = _CHARGED
                charged.setdefault(source, []).append(u.name)
            table.add_row(u.name, label, "", "", _c(u.nominal, 4, strip=True), "")
    console.print(table)
    for source, names in charged.items():
        console.print(
            escape(
                f"{_CHARGED} = not identified: the value of the gas-charge record "
                f"({source.removeprefix(_CHARGE_SOURCE).strip()}) for {', '.join(names)}"
            ),
            highlight=False,
        )
    legend = [f"{short} = {words}" for short, words in counted.items() if short != words]
    if legend:
        console.print(escape("n counts: " + ", ".join(legend)), highlight=False)
    for rests_on, mark in derived.items():
        names = [e.name for e in result.estimates if e.rests_on == rests_on]
        console.print(
            escape(
                f"({mark}) {' and '.join(names)}: derived, not measured; "
                f"{'it rests' if len(names) == 1 else 'they rest'} on "
                f"{'; '.join(rests_on)}. Written so that the model reproduces what was "
                "measured; no SE or interval: that constant's uncertainty is unknown"
            ),
            highlight=False,
        )
    for g in result.groups:
        for x in g.left_out:  # what a run left out of the fit gives alone, for comparison
            alone = Table(
                title=f"left out of the {g.group} fit: {x.run} (alone)",
                box=box.SIMPLE_HEAD,
                padding=(0, 0, 0, 1),
                pad_edge=False,
            )
            alone.add_column("parameter", no_wrap=True)
            for col in ("value", "SE"):
                alone.add_column(col, justify="right", overflow="fold")
            for name, value, se, _unit in x.estimates:
                alone.add_row(name, _c(value, _digits(value, se)), _c(se, 2))
            if x.estimates:
                console.print(alone)
    for name, value in fixed.items():
        console.print(f"{name} = {value:g}: fixed by --fix (not identified)", highlight=False)
    for g in result.groups:
        style = "green" if g.status == "identified" else "yellow"
        first, *more = _clauses(g.message)
        console.print(f"[{style}]{g.group}: {g.status}[/]. {escape(first)}", highlight=False)
        for clause in more:  # a long message, one clause a line (the report has it whole)
            console.print(escape(f"  · {clause}"), highlight=False)
        for u in g.undetermined:
            console.print(escape(f"  {u.name} stays nominal: {u.reason}"), highlight=False)
        for x in g.left_out:
            console.print(escape(f"  left out {x.run}: {x.reason}; {x.rms}"), highlight=False)
    files = write_results(result, out)
    console.print(f"wrote {files[0]} and {files[1].parent}/", highlight=False)
    if len(files) > 3:
        console.print(f"report: {files[3]}", highlight=False)


def _clauses(message: str) -> list[str]:
    """``message`` split at its "; " outside parentheses: the clauses a group's message is
    made of (its summary, each run's own estimates, what was left out and why)."""
    parts, depth, start = [], 0, 0
    for i, ch in enumerate(message):
        if ch in "([":
            depth += 1
        elif ch in ")]":
            depth = max(0, depth - 1)
        elif depth == 0 and message.startswith("; ", i):
            parts.append(message[start:i])
            start = i + 2
    parts.append(message[start:])
    return [p for p in parts if p]


def _claim(ctx: typer.Context, out: Path) -> None:
    """Hold the lock of ``out`` until the command ends (``rigctl.analysis.output.claim``): two
    identifications into one parameter file would mix its companion tables."""
    from rigctl.analysis.output import claim

    what = f"this parameter file (and {out.stem}.identify/)"
    ctx.with_resource(claim(out, what=what))


def register(app: typer.Typer) -> None:
    """Add ``identify`` to the top-level app."""
    app.command("identify", cls=ListParamsCommand)(identify)

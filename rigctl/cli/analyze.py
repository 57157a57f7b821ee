"""`rigctl analyze` and `rigctl compare`: a recorded run turned into the characteristics a
suspension engineer reads, and several runs side by side.

typer + rich only; the work is ``rigctl.analysis`` (imported inside the commands, with pandas,
the compiled model and matplotlib, so that ``rigctl --help`` stays fast).
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer
from rich.table import Table

from rigctl.cli import console, err_console
from rigctl.errors import AnalysisError

if TYPE_CHECKING:
    from rigctl.analysis.pipeline import Analysis


class PlotFormat(StrEnum):
    png = "png"
    svg = "svg"


#: the terminal summary lists at most this many F–V conditions (fv.csv has every point)
MAX_SUMMARY_ROWS = 40


def _default_out(run: Path) -> Path:
    return run.with_name(run.stem + ".analysis")


#: the option that sets ``AnalysisOptions.bandwidth_hz``; errors name what the user typed
_BANDWIDTH_OPTION = "--velocity-bandwidth-hz"


def _check_out_dir(out: Path) -> None:
    """Refuse an ``--out`` that exists and is not a folder, before any work is done."""
    if out.exists() and not out.is_dir():
        raise AnalysisError(
            "is an existing file, not a folder; give a folder (created when missing)",
            file=out,
            field="--out",
        )


def _check_bandwidth(bandwidth_hz: float) -> None:
    """Refuse a non-positive or non-finite bandwidth before the run is loaded.

    The upper bound (a quarter of the DAQ rate) needs the run; ``_option_error`` renames it.
    """
    if not (math.isfinite(bandwidth_hz) and bandwidth_hz > 0):
        raise AnalysisError(
            "velocity bandwidth must be positive and below a quarter of the DAQ rate",
            field=_BANDWIDTH_OPTION,
            value=bandwidth_hz,
            allowed="0 < bandwidth < DAQ rate / 4 [Hz]",
        )


def _option_error(exc: AnalysisError) -> AnalysisError:
    """``exc`` with the library field ``bandwidth_hz`` renamed to the CLI option."""
    if exc.field != "bandwidth_hz":
        return exc
    allowed = exc.allowed.replace("bandwidth_hz", "bandwidth") if exc.allowed else None
    return dataclasses.replace(exc, field=_BANDWIDTH_OPTION, allowed=allowed)


def _read_charge(path: Path | None) -> tuple[str | None, str]:
    if path is None:
        return None, ""
    from rigctl._charge_record import read_text

    return read_text(path), str(path)


def _analyse_with_progress(run: Path, options: Any) -> Analysis:
    from rich.progress import Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

    from rigctl.analysis.pipeline import analyze_run

    with Progress(
        SpinnerColumn(),
        TextColumn("{task.description}"),
        TimeElapsedColumn(),
        console=err_console,
        transient=True,
        # a spinner on a pipe or a file only leaves an empty line before the output
        disable=not err_console.is_terminal,
    ) as progress:
        task = progress.add_task(f"{run.name}: loading", total=None)

        def step(name: str) -> None:
            progress.update(task, description=f"{run.name}: {name}")

        return analyze_run(run, options, step)


def _f(value: Any, scale: float = 1.0, digits: int = 1) -> str:
    return "–" if not math.isfinite(value) else f"{value * scale:.{digits}f}"


def _summary(an: Analysis) -> None:
    from rigctl.analysis.findings import iter_rows

    warnings = an.warnings
    if warnings:
        err_console.print(f"[bold yellow]{len(warnings)} warning(s):[/]")
        for w in warnings[:20]:
            err_console.print(f"  [yellow]{w.topic}[/]: {w.message}", highlight=False)
        if len(warnings) > 20:
            err_console.print(f"  ... {len(warnings) - 20} more in findings.csv / report.html")
    table = Table(title="Force–velocity points (force: pressure drop × piston area)")
    for col in (
        "dir.",
        "current [A]",
        "acc.",
        "velocity [mm/s]",
        "n",
        "force [N]",
        "± std [N]",
        "load cell [N]",
        "model [N]",
    ):
        table.add_column(col, justify="right")
    fv = an.fv.assign(
        model=an.model_fv if an.model_fv is not None else math.nan,
        key_v=an.fv["nominal_velocity_m_s"].fillna(an.fv["velocity_m_s"]).round(4),
        key_i=an.fv["cvv_current_A"].round(2),
    )
    # one row per condition (repeats averaged): an hour-long run has thousands of points
    grouped = (
        fv.groupby(["direction", "key_i", "accumulators", "key_v"], sort=True)
        .agg(
            velocity=("velocity_m_s", "mean"),
            n=("velocity_m_s", "size"),
            force=("force_N", "mean"),
            std=("force_pressure_std_N", "mean"),
            loadcell=("force_loadcell_N", "mean"),
            model=("model", "mean"),
        )
        .reset_index()
    )
    for r in iter_rows(grouped.head(MAX_SUMMARY_ROWS)):
        table.add_row(
            "C" if r.direction == "compression" else "R",
            f"{r.key_i:.2f}",
            str(r.accumulators),
            _f(r.velocity, 1e3),
            str(r.n),
            _f(r.force, 1, 0),
            _f(r.std, 1, 0),
            _f(r.loadcell, 1, 0),
            _f(r.model, 1, 0),
        )
    if len(grouped) > MAX_SUMMARY_ROWS:
        table.caption = f"{len(grouped) - MAX_SUMMARY_ROWS} more conditions in fv.csv"
    console.print(table)
    small = Table(title="Blow-off, friction")
    for col in ("quantity", "direction", "current [A]", "acc.", "value [N]", "note"):
        small.add_column(col, justify="right")
    for r in iter_rows(an.blowoff):
        small.add_row(
            "blow-off",
            str(r.direction),
            f"{r.cvv_current_A:.2f}",
            str(r.accumulators),
            _f(r.blowoff_force_N, 1, 0),
            str(r.status),
        )
    for r in iter_rows(an.friction_summary):
        small.add_row(
            "friction static",
            str(r.direction),
            "",
            "",
            _f(r.static_N, 1, 1),
            f"at {_f(r.static_velocity_m_s, 1e3)} mm/s",
        )
        small.add_row(
            "friction dynamic", str(r.direction), "", "", _f(r.dynamic_N, 1, 1), str(r.status)
        )
    console.print(small)
    if an.comparison is not None and len(an.comparison):
        cmp = Table(title="Model comparison (measured - model)")
        for col in ("scope", "quantity", "segments", "n", "RMS [N]", "NRMS", "max [N]"):
            cmp.add_column(col, justify="right")
        for r in iter_rows(an.comparison):
            cmp.add_row(
                str(r.scope),
                str(r.quantity),
                str(r.segment_kind),
                str(r.n),
                _f(r.rms_N, 1, 1),
                _f(r.nrms, 100, 2) + " %",
                _f(r.max_abs_N, 1, 0),
            )
        console.print(cmp)


def analyze(
    run: Annotated[Path | None, typer.Argument(help="Recorded run (.mcap) to analyse.")] = None,
    last: Annotated[
        bool,
        typer.Option(
            "--last",
            help="The newest run of the run folder (rigctl.toml's out, else runs/) instead of RUN.",
        ),
    ] = False,
    out: Annotated[
        Path | None,
        typer.Option("--out", help="Output folder. Default: next to the run, <run>.analysis/."),
    ] = None,
    fmt: Annotated[
        PlotFormat, typer.Option("--format", help="Figure file format (png or svg).")
    ] = PlotFormat.png,
    no_model: Annotated[
        bool, typer.Option("--no-model", help="Skip the reference-model comparison.")
    ] = False,
    charge_record: Annotated[
        Path | None,
        typer.Option(
            "--charge-record",
            help="Gas-charge record (JSON from `rigctl checklist gas-charge`): its actual charge "
            "(model_overrides, SI: Pa, K, m3) replaces the nominal one in the model. Default: "
            "rigctl.toml's charge_record, else the run's own gas_charge record when it has one.",
        ),
    ] = None,
    mat: Annotated[
        bool,
        typer.Option("--mat", help="Also write analysis.mat (raw channels + tables, SI units)."),
    ] = False,
    bandwidth: Annotated[
        float,
        typer.Option(
            "--velocity-bandwidth-hz",
            help="Bandwidth of the velocity "
            "differentiation [Hz] (default 50: below the 400 Hz LVDT filter).",
        ),
    ] = 50.0,
) -> None:
    """Characteristics of a recorded run (F–V, blow-off, friction, spring, loops) vs the model.

    Writes CSV tables (SI: m, m/s, N, Pa, A, J), figures and one self-contained report.html, and
    prints a summary. Warnings (gaps, missing channels, an aborted run, disagreements with the
    segment markers) are stated, never hidden.
    """
    from rich.markup import escape

    from rigctl.analysis.pipeline import AnalysisOptions
    from rigctl.analysis.report import write_analysis
    from rigctl.cli._defaults import resolve
    from rigctl.cli._runs import choose

    run = choose(run, last)
    out_dir = out or _default_out(run)
    _check_out_dir(out_dir)
    _check_bandwidth(bandwidth)
    # said only when one is given (option or rigctl.toml); without, the analysis reports
    # the run's own record as the source of the charge
    setting = resolve("charge_record", charge_record)
    if setting is not None:
        err_console.print(escape(setting.describe("gas-charge record")), highlight=False)
        charge_record = Path(setting.value)
    text, source = _read_charge(charge_record)
    options = AnalysisOptions(
        bandwidth_hz=bandwidth, model=not no_model, charge_record=text, charge_source=source
    )
    try:
        an = _analyse_with_progress(run, options)
    except AnalysisError as exc:
        raise _option_error(exc) from None
    writing = (
        err_console.status("writing tables, figures and the report")
        if err_console.is_terminal
        else contextlib.nullcontext()  # a spinner on a pipe only leaves an empty line
    )
    with writing:
        files = write_analysis(an, out_dir, fmt.value, mat)
    _summary(an)
    console.print(
        f"wrote {len(files)} files to {out_dir}/ (report: {files['report']})", highlight=False
    )


def compare(
    runs: Annotated[
        list[Path],
        typer.Argument(help="Two or more recorded runs (.mcap); the first is the reference."),
    ],
    out: Annotated[
        Path | None,
        typer.Option(
            "--out", help="Output folder. Default: compare.analysis/ next to the first run."
        ),
    ] = None,
    fmt: Annotated[
        PlotFormat, typer.Option("--format", help="Figure file format (png or svg).")
    ] = PlotFormat.png,
    model: Annotated[
        bool,
        typer.Option(
            "--model/--no-model",
            help="Also drive the reference model for each run "
            "(slower; the comparison itself does not need it).",
        ),
    ] = False,
) -> None:
    """Overlay the characteristics of several runs and tabulate their differences.

    Differences are to the first run: F–V force at matching direction, CVV current,
    accumulators and velocity (within 5 %); blow-off force; dynamic friction; spring force per
    2 mm bin. Forces in N.
    """
    from rigctl.analysis.compare_runs import write_compare
    from rigctl.analysis.findings import iter_rows
    from rigctl.analysis.pipeline import AnalysisOptions

    if len(runs) < 2:
        raise AnalysisError("compare needs at least two runs", value=len(runs), allowed=">= 2")
    out_dir = out or runs[0].with_name("compare.analysis")
    _check_out_dir(out_dir)
    options = AnalysisOptions(model=model)
    analyses = [_analyse_with_progress(r, options) for r in runs]
    names = [r.stem for r in runs]
    if len(set(names)) < len(names):
        names = [f"{i}:{n}" for i, n in enumerate(names)]
    files = write_compare(analyses, names, out_dir, fmt.value)
    diff = files["compare_fv"]
    import pandas as pd

    table = pd.read_csv(diff)
    t = Table(title=f"F–V force differences to {names[0]} [N]")
    cols = ["direction", "cvv_current_A", "accumulators", "velocity_m_s"] + [
        c for c in table.columns if c.startswith(("force_N[", "diff_N["))
    ]
    for c in cols:
        t.add_column(c, justify="right")
    for row in iter_rows(table[cols].head(MAX_SUMMARY_ROWS)):
        t.add_row(*[f"{v:.4g}" if isinstance(v, float) else str(v) for v in row])
    if len(table) > MAX_SUMMARY_ROWS:
        t.caption = f"{len(table) - MAX_SUMMARY_ROWS} more rows in {diff.name}"
    console.print(t)
    for an, name in zip(analyses, names, strict=True):
        if an.warnings:
            err_console.print(f"[yellow]{name}: {len(an.warnings)} warning(s), see the report[/]")
    console.print(
        f"wrote {len(files)} files to {out_dir}/ (report: {files['report']})", highlight=False
    )


def register(app: typer.Typer) -> None:
    """Add ``analyze`` and ``compare`` to the top-level app."""
    app.command("analyze")(analyze)
    app.command("compare")(compare)

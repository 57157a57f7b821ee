"""`rigctl analyze` and `rigctl compare`: a recorded run turned into the characteristics a
suspension engineer reads, and several runs side by side.

typer + rich only; the work is ``rigctl.analysis`` (imported inside the commands, with pandas,
the compiled model and matplotlib, so that ``rigctl --help`` stays fast).
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
import re
from collections.abc import Sequence
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer
from rich.markup import escape
from rich.table import Table

from rigctl.cli import console, err_console
from rigctl.errors import AnalysisError

if TYPE_CHECKING:
    from rigctl.analysis.compare_runs import RunInfo
    from rigctl.analysis.constants import RigFile
    from rigctl.analysis.pipeline import Analysis


class PlotFormat(StrEnum):
    png = "png"
    svg = "svg"


class ReadMode(StrEnum):
    auto = "auto"
    whole = "whole"
    blocks = "blocks"


#: peak memory of an analysis that holds the whole run, per byte of its file: 2.65 GB for the
#: 0.50 GB of an hour at 2 kHz (`rigctl analyze --read whole` of benchmarks/analyze_memory.py's
#: one-hour run, figures and report included), rounded up
WHOLE_RUN_MEMORY_PER_FILE_BYTE = 5.5
#: the least memory ``--read auto`` lets a whole read take [GB]: by default it may take half
#: the memory available when the analysis starts, but never less than this (an analysis in
#: blocks takes under 2 GB at any length: issue 15, 8 hours at 2 kHz)
MEMORY_BUDGET_GB = 2.0
#: ... the share of the available memory it may take
MEMORY_BUDGET_SHARE = 0.5


def available_memory_gb() -> float | None:
    """The memory this process may still take now [GB], or None when unknown: the machine's
    (Linux: ``MemAvailable``, which counts the page cache that can be dropped; elsewhere the
    free pages), less where a container's memory limit (cgroup v2 ``memory.max``) or this
    process' address-space limit (``RLIMIT_AS``) leaves less."""
    found: list[float] = []
    machine = _meminfo_available()
    if machine is None:
        with contextlib.suppress(AttributeError, ValueError, OSError):
            machine = float(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    if machine is not None:
        found.append(machine)
    with contextlib.suppress(OSError, ValueError):
        cgroup = Path("/sys/fs/cgroup")
        limit = (cgroup / "memory.max").read_text().strip()
        if limit != "max":
            found.append(int(limit) - int((cgroup / "memory.current").read_text()))
    with contextlib.suppress(ImportError, OSError, ValueError):
        import resource

        soft, _ = resource.getrlimit(resource.RLIMIT_AS)
        if soft != resource.RLIM_INFINITY:
            with open("/proc/self/statm", encoding="ascii") as statm:
                used = int(statm.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")
            found.append(soft - used)
    return max(0.0, min(found)) / 1e9 if found else None


def _meminfo_available() -> float | None:
    """``MemAvailable`` of /proc/meminfo [bytes], or None."""
    with (
        contextlib.suppress(OSError, ValueError, IndexError),
        open("/proc/meminfo", encoding="ascii") as meminfo,
    ):
        for line in meminfo:
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024.0
    return None


def default_budget() -> tuple[float, str]:
    """(``--memory-budget-gb``'s default [GB], where it comes from, in words)."""
    available = available_memory_gb()
    if available is None:
        return MEMORY_BUDGET_GB, "the least budget: the available memory is unknown here"
    share = MEMORY_BUDGET_SHARE * available
    if share < MEMORY_BUDGET_GB:
        return MEMORY_BUDGET_GB, f"the least budget; half the {available:.3g} GB available is less"
    return share, f"half the {available:.3g} GB of memory available"


#: the terminal summary lists at most this many F–V conditions (fv.csv has every point)
MAX_SUMMARY_ROWS = 40
#: a width no terminal has: a table measured within it is measured at its natural width
UNBOUNDED_WIDTH = 1_000_000


def _claim(ctx: typer.Context, out_dir: Path) -> None:
    """Hold ``out_dir``'s lock until the command ends (``rigctl.analysis.output.claim``): a
    second rigctl writing the same folder is refused before it analyses anything."""
    from rigctl.analysis.output import claim

    ctx.with_resource(claim(out_dir))


def _default_out(run: Path) -> Path:
    return run.with_name(run.stem + ".analysis")


#: the option that sets ``AnalysisOptions.bandwidth_hz``; errors name what the user typed
_BANDWIDTH_OPTION = "--velocity-bandwidth-hz"


def read_rig_file(path: Path | None) -> RigFile | None:
    """``--rig FILE`` read as the run would have recorded it (``rigctl.analysis.constants``)."""
    if path is None:
        return None
    import tomllib

    from rigctl.analysis.constants import RigFile
    from rigctl.rig.config import load_rig

    rig = load_rig(path)
    model = tomllib.loads(rig.source_text).get("model", {})
    return RigFile(
        str(path),
        rig.metadata(),
        rig.calibration_metadata(),
        rig.model,
        frozenset(model) if isinstance(model, dict) else frozenset(),
    )


def _numbers(text: str | None, option: str, unit: str, scale: float) -> tuple[float, ...] | None:
    """A comma-separated list of non-negative numbers given to ``option``, times ``scale``."""
    if text is None:
        return None
    try:
        values = tuple(float(v) * scale for v in text.split(",") if v.strip())
    except ValueError:
        values = ()
    if not values or not all(math.isfinite(v) and v >= 0 for v in values):
        raise AnalysisError(
            "must be a comma-separated list of numbers >= 0",
            field=option,
            value=text,
            allowed=f"e.g. 0,0.5,1.5 [{unit}]",
        )
    return values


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


def _read_mode(run: Path, mode: ReadMode, budget: float | None, mat: bool) -> bool:
    """Whether to read ``run`` in blocks; when it is, why, printed (stderr). ``budget`` [GB]:
    ``--memory-budget-gb``, None for ``default_budget``."""
    if budget is None:
        budget_gb, source = default_budget()
    else:
        budget_gb, source = budget, "--memory-budget-gb"
    if not (math.isfinite(budget_gb) and budget_gb > 0):
        raise AnalysisError(
            "must be a positive number", field="--memory-budget-gb", value=budget_gb,
            allowed="> 0 [GB]",
        )  # fmt: skip
    try:
        size = run.stat().st_size
    except OSError:
        return mode is ReadMode.blocks  # no file to size: the analysis says what is wrong
    need_gb = size * WHOLE_RUN_MEMORY_PER_FILE_BYTE / 1e9
    estimate = (
        f"held whole it needs about {need_gb:.3g} GB ({size / 1e9:.3g} GB file × "
        f"{WHOLE_RUN_MEMORY_PER_FILE_BYTE:g})"
    )
    if mode is ReadMode.auto:
        blocks = need_gb > budget_gb
        why = (
            f"{estimate}, {'over' if blocks else 'within'} the {budget_gb:.3g} GB budget ({source})"
        )
    else:
        blocks = mode is ReadMode.blocks
        why = f"--read {mode.value}; {estimate}"
    if blocks and mat:
        raise AnalysisError(
            "--mat writes every sample, and a run read in blocks does not hold them (the MAT "
            "writer writes each variable whole: it cannot be appended to block by block); "
            f"{estimate}",
            file=run,
            field="--mat",
            hint="leave out --mat and export the samples with `rigctl export RUN --to mat`, "
            "or read the run whole (--read whole, or a --memory-budget-gb above the estimate)",
        )
    if blocks:  # a whole read is said by nothing, as before there were blocks
        err_console.print(escape(f"{run.name}: read in blocks ({why})"), highlight=False)
    return blocks


def _saying(what: str) -> contextlib.AbstractContextManager[object]:
    """``what`` on the terminal while the block runs, gone after it; nothing on a pipe (a
    spinner there only leaves an empty line). Drawn once, not refreshed by a thread: the
    figures are drawn in a forked child only when this process runs no other thread."""
    if not err_console.is_terminal:
        return contextlib.nullcontext()
    from rich.live import Live
    from rich.text import Text

    return Live(Text(f"{what} …"), console=err_console, auto_refresh=False, transient=True)


def _analyse_with_progress(run: Path, options: Any, in_blocks: bool = False) -> Analysis:
    from rich.progress import Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

    from rigctl.analysis.pipeline import analyze_in_blocks, analyze_run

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

        if in_blocks:
            return analyze_in_blocks(run, options, step)
        return analyze_run(run, options, step)


def _f(value: Any, scale: float = 1.0, digits: int = 1) -> str:
    return "–" if not math.isfinite(value) else f"{value * scale:.{digits}f}"


#: a cell of a number column: digits, signs, ±, the marks of a headline value (~ ? !), a dash
#: for none, a percent sign
_NUMBER_CELL = re.compile(r"[0-9.,+\-−–±~?!% e]*")


def _frame_table(df: Any, title: str, caption: str | None = None) -> Table:
    """A rich table of a frame of display strings (``rigctl.analysis.headline``)."""
    from rich.markup import escape

    df, notes = _status_notes(df)
    if notes:
        text = "\n".join(f"[{k}] {reason}" for k, reason in enumerate(notes, 1))
        caption = f"{caption}\n{text}" if caption else text
    table = Table(
        title=escape(title),
        caption=escape(caption) if caption else None,
        title_justify="left",
        caption_justify="left",
    )
    for col in df.columns:
        if all(_NUMBER_CELL.fullmatch(str(v)) for v in df[col]):
            table.add_column(escape(str(col)), justify="right", overflow="fold")
        else:  # words: left-aligned, a word longer than the column folded, never cut off
            table.add_column(escape(str(col)), justify="left", overflow="fold")
    for row in df.itertuples(index=False):
        table.add_row(*[escape(str(v)) for v in row])
    return table


#: a status longer than this is a sentence: printed under the table
_SHORT_STATUS = 24
#: the status word of a long status that has none before its reason (a sentence such as "no
#: region between 0.04 and 0.5 m/s"): whatever is not "ok" is not ok
_NOT_OK = "not ok"
#: the longest status word a cell shows before its note's number ("not reached or not
#: resolved" is one); a longer head is cut to its first words
_STATUS_WORD = 28


def _status_word(text: str) -> str:
    """The status word a cell starts with: ``text`` up to its first parenthesis, comma or
    colon, cut to whole words within ``_STATUS_WORD`` characters (one word at least)."""
    head = re.split(r"[(,:]", text, maxsplit=1)[0].strip()
    words = head.split()
    kept = words[:1]
    for word in words[1:]:
        if len(" ".join([*kept, word])) > _STATUS_WORD:
            break
        kept.append(word)
    return " ".join(kept)


def _status_notes(df: Any) -> tuple[Any, list[str]]:
    """``df`` with each "status: reason" of its status column shortened to "status [k]", and
    the reasons, numbered (one number for one reason however many rows give it): a reason is
    a sentence, under the table it reads as one instead of a word per line in a column. Every
    shortened cell starts with its status word (``_status_word``), a long one too; a sentence
    without one reads "not ok [k]"."""
    if "status" not in df.columns:
        return df, []
    notes: list[str] = []
    shown = []
    for value in df["status"].astype(str):
        head, sep, reason = value.partition(": ")
        if not sep and len(value) <= _SHORT_STATUS:
            shown.append(value)
            continue
        if not sep:
            head, reason = _NOT_OK, value  # a sentence without a status word: the note
        elif "(" in head or len(head) > _STATUS_WORD:
            head, reason = _status_word(value), value  # the whole status is the note
        if reason not in notes:
            notes.append(reason)
        shown.append(f"{head} [{notes.index(reason) + 1}]".strip())
    return df.assign(status=shown), notes


def _stated_standard_errors(an: Analysis) -> None:
    """Say which standard errors the --params file's [standard_error] table states: analyze
    reads them (a bad table is refused) but carries none into its results."""
    from rigctl.model.params import read_standard_errors

    use = an.constants.params_file
    if use is None:
        return
    stated = read_standard_errors(use.file)
    if stated:
        console.print(
            escape(
                f"standard errors: {len(stated)} read from {use.file} [standard_error] "
                f"({', '.join(stated)}); analyze does not carry them into its results"
            ),
            highlight=False,
        )


def _summary(an: Analysis) -> None:
    from rigctl.analysis.headline import (
        blowoff_rows,
        damping_pivot,
        force_title,
        friction_rows,
        params_file_text,
        spring_rows,
    )

    res = an.constants.current_resolution_A
    if (given := params_file_text(an.constants)) is not None:
        console.print(escape(given), highlight=False)
        use = an.constants.params_file
        if use is not None and use.others is not None:
            from rigctl.cli._params import nominal_text

            console.print(escape(nominal_text(use.file, use.names, use.others)), highlight=False)
        _stated_standard_errors(an)
    warnings = an.warnings
    if warnings:
        err_console.print(f"[bold yellow]{len(warnings)} warning(s):[/]")
        for w in warnings[:20]:
            err_console.print(
                f"  [yellow]{escape(w.topic)}[/]: {escape(w.message)}", highlight=False
            )
        if len(warnings) > 20:
            err_console.print(f"  ... {len(warnings) - 20} more in findings.csv / report.html")
    pivot = damping_pivot(an.headline, res)
    if len(pivot):
        # a reference velocity no condition reaches: one line under the table, not a column
        # of dashes (the terminal is narrow; the report and headline_fv.csv keep the column)
        refs = [f"{v * 1e3:g}" for v in an.headline.reference_velocities_m_s]
        empty = [c for c in refs if c in pivot.columns and (pivot[c] == "–").all()]
        pivot = pivot.drop(columns=empty)
        more = (
            f"; {', '.join(empty)} mm/s: outside the range of every condition's F–V points"
            if empty
            else ""
        )
        if len(pivot) > MAX_SUMMARY_ROWS:
            more += f"; {len(pivot) - MAX_SUMMARY_ROWS} more rows in headline_fv.csv"
            pivot = pivot.head(MAX_SUMMARY_ROWS)
        console.print(
            _frame_table(
                pivot,
                "Damping force [N] at velocity [mm/s]: " + force_title(an.fv),
                f"± standard uncertainty ({an.headline.uncertainty_method}); ~ interpolated "
                "(power law between the measured speeds, its error in the ±), ? uncertain, "
                "! from a point not ok; c = F/v at the lowest velocity; C compression, "
                f"R rebound; I as measured{more}",
            )
        )
    else:
        console.print("no F–V point: no damping table", highlight=False)
    for df, title in (
        (
            blowoff_rows(an.blowoff, res),
            "Blow-off per CVV current (± half its 95 % interval, not a standard uncertainty)",
        ),
        (friction_rows(an.friction_summary), "Friction"),
        (spring_rows(an.headline.spring), "Spring rate at the charge position"),
    ):
        if len(df):
            console.print(_frame_table(df, title))
    if an.sine is not None and len(an.sine.points):
        _sine_summary(an)
    if an.comparison is not None and len(an.comparison):
        cmp = Table(
            title="Model comparison (measured - model)",
            caption="n: samples, or F–V points where the scope is fv_points",
            title_justify="left",
            caption_justify="left",
        )
        for col in ("scope", "quantity", "segments"):
            cmp.add_column(col, justify="left", overflow="fold")
        for col in ("n", "RMS [N]", "NRMS", "max [N]"):
            cmp.add_column(col, justify="right", overflow="fold")
        for r in an.comparison.itertuples(index=False):
            cmp.add_row(
                str(r.scope),
                str(r.quantity).replace("_", " "),  # comparison.csv has the name
                str(r.segment_kind),
                str(r.n),
                _f(r.rms_N, 1, 1),
                _f(r.nrms, 100, 2) + " %",
                _f(r.max_abs_N, 1, 0),
            )
        console.print(cmp)


def _sine_summary(an: Analysis) -> None:
    """The peak-velocity F–V points of the sine tests (every column is in sine_fv.csv)."""
    from rigctl.analysis.findings import iter_rows

    assert an.sine is not None
    from rigctl.analysis.sine import METHOD_PRESSURE, METHOD_REST

    pts, notes = _status_notes(an.sine.points)
    methods = set(pts["gas_force_method"])
    table = Table(
        title="Sine tests: force at peak velocity"
        + (
            " (gas force measured at each peak: accumulator pressure × area)"
            if methods == {METHOD_PRESSURE}
            else " (rest force removed, crank-dyno: no accumulator pressure; gas force left in "
            "in the ±)"
            if methods == {METHOD_REST}
            else " (gas force: see the gas column and sine_fv.csv gas_force_method)"
        )
    )
    for col in ("dir.", "current [A]", "acc.", "f [Hz]", "velocity [mm/s]", "n", "force [N]",
                "± SE [N]", "gas [N]", "energy [J]", "status"):  # fmt: skip
        table.add_column(col, justify="right")
    for r in iter_rows(pts.head(MAX_SUMMARY_ROWS)):
        table.add_row(
            "C" if r.direction == "compression" else "R",
            _f(r.cvv_current_A, 1, 2),
            str(r.accumulators),
            _f(r.frequency_Hz, 1, 3),
            _f(r.velocity_m_s, 1e3),
            str(r.cycles),
            _f(r.force_N, 1, 0),
            _f(r.force_sem_N, 1, 1),
            (
                f"{_f(r.gas_force_N, 1, 0)} (p·A)"
                if r.gas_force_method == METHOD_PRESSURE
                else f"{_f(r.gas_force_N, 1, 0)} (rest)"
                if r.gas_force_method == METHOD_REST
                else "not removed"
            ),
            _f(r.energy_per_cycle_J, 1, 2),
            str(r.status),
        )
    if len(pts) > MAX_SUMMARY_ROWS:
        table.caption = f"{len(pts) - MAX_SUMMARY_ROWS} more points in sine_fv.csv"
    console.print(table)
    for k, note in enumerate(notes, 1):
        console.print(f"  [{k}] {escape(note)}", highlight=False)


def analyze(
    ctx: typer.Context,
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
    rig: Annotated[
        Path | None,
        typer.Option(
            "--rig",
            help="Rig file the run was made on: its piston area, sensors (which are fitted, "
            "filters, ranges) and \\[model] replace the run's own records. Needed for a run "
            "that records none.",
        ),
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
    params: Annotated[
        Path | None,
        typer.Option(
            "--params",
            help="Parameter file (flat `name = value`, SI; e.g. from `rigctl identify`): its "
            "values replace those of the run's model (and of --rig, --charge-record) in the "
            "comparison; constants.csv says which came from it.",
        ),
    ] = None,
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
            help="Bandwidth of the velocity "
            "differentiation [Hz], below a quarter of the DAQ rate (default 50: below the "
            "400 Hz LVDT filter; a tenth of the rate for a run of 200 Hz or less, said in the "
            "findings).",
        ),
    ] = None,
    ref_velocities: Annotated[
        str | None,
        typer.Option(
            "--ref-velocities-mm-s",
            help="Reference velocities of the headline table \\[mm/s], comma-separated "
            "(default 50,100,300,500,1000).",
        ),
    ] = None,
    plot_currents: Annotated[
        str | None,
        typer.Option(
            "--plot-currents",
            help="CVV currents [A] the F–V figure shows, comma-separated (the nearest measured "
            "level of each). Default: every current. The tables always hold every current.",
        ),
    ] = None,
    force: Annotated[
        bool,
        typer.Option(
            "--force", help="Replace an analysis of another run that is in the --out folder."
        ),
    ] = False,
    figures: Annotated[
        bool,
        typer.Option(
            "--figures/--no-figures",
            help="Draw the figures (most of the time an analysis takes). --no-figures: the "
            "tables and the report only; the report's title says the figures were left out.",
        ),
    ] = True,
    read: Annotated[
        ReadMode,
        typer.Option(
            "--read",
            case_sensitive=False,
            metavar="<mode>",
            help="How the run is read: whole (every sample held: about "
            f"{WHOLE_RUN_MEMORY_PER_FILE_BYTE:g}× the file's size in memory), blocks (one "
            "block of samples at a time: the same tables, findings and report, without the "
            "force–displacement loops figure; not with --mat or sine segments), or auto: whole "
            "when that fits --memory-budget-gb, else blocks. A read in blocks is said, with why.",
        ),
    ] = ReadMode.auto,
    budget: Annotated[
        float | None,
        typer.Option(
            "--memory-budget-gb",
            help="Memory [GB] --read auto lets a whole read take (default: half the memory "
            f"available when the analysis starts, at least {MEMORY_BUDGET_GB:g}).",
            show_default=False,
        ),
    ] = None,
) -> None:
    """Characteristics of a recorded run (F–V, blow-off, friction, spring, loops) vs the model.

    Writes CSV tables (SI: m, m/s, N, Pa, A, J), figures and one self-contained report.html, and
    prints the headline numbers. Every constant used (piston area, filters, sensor ranges, oil
    compliance, charge) comes from the run's records or --rig FILE; constants.csv and the
    report say which. A result whose constant neither gives is refused (exit 2). Warnings
    (gaps, missing channels, an aborted run, corrections left out) are stated, never hidden.

    The folder is written complete or not at all (a temporary folder renamed when done); an
    earlier analysis of the same run is replaced, one of another run only with --force. A
    folder another rigctl is writing at the same time is refused at once (exit 2).
    """
    from rich.markup import escape

    from rigctl.analysis.conditioning import DEFAULT_VELOCITY_BANDWIDTH_HZ
    from rigctl.analysis.output import RunIdentity, check_destination, write_folder
    from rigctl.analysis.pipeline import DEFAULT_BANDWIDTH_SOURCE, AnalysisOptions
    from rigctl.analysis.report import write_analysis
    from rigctl.cli._defaults import resolve
    from rigctl.cli._runs import choose

    run = choose(run, last)
    out_dir = out or _default_out(run)
    identity = [RunIdentity.of(run)]
    _claim(ctx, out_dir)
    check_destination(out_dir, identity, "analysis", force=force)
    if bandwidth is not None:
        _check_bandwidth(bandwidth)
    refs = _numbers(ref_velocities, "--ref-velocities-mm-s", "mm/s", 1e-3)
    currents = _numbers(plot_currents, "--plot-currents", "A", 1.0)
    # said only when one is given (option or rigctl.toml); without, the analysis reports
    # the run's own record as the source of the charge
    setting = resolve("charge_record", charge_record)
    if setting is not None:
        err_console.print(escape(setting.describe("gas-charge record")), highlight=False)
        charge_record = Path(setting.value)
    text, source = _read_charge(charge_record)
    options = AnalysisOptions(
        bandwidth_hz=DEFAULT_VELOCITY_BANDWIDTH_HZ if bandwidth is None else bandwidth,
        bandwidth_source=(
            DEFAULT_BANDWIDTH_SOURCE if bandwidth is None else "--velocity-bandwidth-hz"
        ),
        model=not no_model,
        charge_record=text,
        charge_source=source,
        rig_file=read_rig_file(rig),
        plot_currents_A=currents,
        params_file=None if params is None else str(params),
    )
    if refs is not None:
        options.reference_velocities_m_s = tuple(v for v in refs if v > 0)
        options.reference_source = "--ref-velocities-mm-s"
    in_blocks = _read_mode(run, read, budget, mat)
    try:
        an = _analyse_with_progress(run, options, in_blocks)
    except AnalysisError as exc:
        if in_blocks and read is ReadMode.auto and exc.hint is None:
            exc = dataclasses.replace(
                exc,
                hint="the run was read in blocks because held whole it would exceed "
                "--memory-budget-gb; --read whole analyses it whole if the memory is there",
            )
        raise _option_error(exc) from None
    if in_blocks and figures:
        from rigctl.analysis.findings import Finding

        an.findings.append(
            Finding(
                "info",
                "figures",
                "no force–displacement loops figure: the run was read in blocks, which keeps "
                "no samples to draw the cycles from (loops.csv has every cycle; --read whole "
                "draws it)",
            )
        )
    with _saying(
        "writing tables, figures and the report" if figures else "writing tables and the report"
    ):
        files = write_folder(
            out_dir,
            identity,
            "analysis",
            lambda tmp: write_analysis(an, tmp, fmt.value, mat, figures=figures, processes=2),
            force=force,
        )
    _summary(an)
    left_out = "" if figures else "; figures left out (--no-figures)"
    console.print(
        f"wrote {len(files)} files to {out_dir}/ (report: {files['report']}){left_out}",
        highlight=False,
    )


def compare(
    ctx: typer.Context,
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
    label: Annotated[
        list[str] | None,
        typer.Option(
            "--label",
            help="A run's label in legends and the report, once per run in the order of the "
            "runs. Default: the procedure and start time the file records (else its name).",
        ),
    ] = None,
    rig: Annotated[
        Path | None,
        typer.Option(
            "--rig", help="Rig file for runs that record no rig, calibration or model record."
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
    force: Annotated[
        bool,
        typer.Option("--force", help="Replace a comparison of other runs in the --out folder."),
    ] = False,
    figures: Annotated[
        bool,
        typer.Option(
            "--figures/--no-figures",
            help="Draw the overlay figures (about a quarter of the time a comparison takes). "
            "--no-figures: the tables and the report only; the report's title says the figures "
            "were left out.",
        ),
    ] = True,
) -> None:
    """Overlay the characteristics of several runs and tabulate their differences.

    Runs are keyed A (the reference), B, C, ... in every table, figure and header;
    compare_runs.csv is the legend. Differences are to run A: F–V force at matching direction,
    CVV current, accumulators and velocity (within 5 %); blow-off force; dynamic friction;
    spring force per 2 mm bin and stroke speed; each ± its standard uncertainty, each value with
    its status and each difference with its own (a difference of values that are not both ok is
    not a significant one, whatever its size). Forces in N. A
    warning says when the runs come from different rigs, or when a file does not say, and when
    their spring strokes were at different speeds (not comparable: a gas spring is stiffer when
    stroked faster). The folder is written
    complete or not at all.
    """
    from rigctl.analysis.compare_runs import (
        check_labels,
        constant_warnings,
        rig_warnings,
        run_infos,
        spring_warnings,
        temperature_warnings,
        write_compare,
    )
    from rigctl.analysis.output import RunIdentity, check_destination, write_folder
    from rigctl.analysis.pipeline import AnalysisOptions

    if len(runs) < 2:
        raise AnalysisError("compare needs at least two runs", value=len(runs), allowed=">= 2")
    labels = check_labels(label, len(runs))
    out_dir = out or runs[0].with_name("compare.analysis")
    identity = [RunIdentity.of(r) for r in runs]
    _claim(ctx, out_dir)
    check_destination(out_dir, identity, "comparison", force=force)
    options = AnalysisOptions(model=model, rig_file=read_rig_file(rig))
    analyses = [_analyse_with_progress(r, options) for r in runs]
    infos = run_infos(analyses, runs, labels)
    files = write_folder(
        out_dir,
        identity,
        "comparison",
        lambda tmp: write_compare(analyses, infos, tmp, fmt.value, figures=figures),
        force=force,
    )
    for text in (
        rig_warnings(infos)
        + constant_warnings(analyses, infos)
        + temperature_warnings(analyses, infos)
        + spring_warnings(analyses, infos)
    ):
        err_console.print(f"[bold yellow]warning:[/] {escape(text)}", highlight=False)
    _compare_summary(files["compare_fv"], infos)
    for name, what in (
        ("compare_friction", "dynamic friction"),
        ("compare_blowoff", "blow-off force"),
    ):
        _keyed_summary(files[name], what, infos)
    for an, info in zip(analyses, infos, strict=True):
        if an.warnings:
            err_console.print(
                f"[yellow]run {info.key}: {len(an.warnings)} warning(s), see the report[/]",
                highlight=False,
            )
    left_out = "" if figures else "; figures left out (--no-figures)"
    console.print(
        f"wrote {len(files)} files to {out_dir}/ (report: {files['report']}){left_out}",
        highlight=False,
    )


def _compare_summary(diff_csv: Path, infos: Sequence[RunInfo]) -> None:
    """The runs' legend and the F–V differences as a terminal table with short headers (the
    run keys); columns that do not fit the terminal are left to the CSV file, and the caption
    says which."""
    import pandas as pd
    from rich.measure import Measurement

    legend = Table(box=None, show_header=False, pad_edge=False)
    legend.add_column(style="bold", no_wrap=True)
    legend.add_column(overflow="fold")
    for i, r in enumerate(infos):
        ref = " (reference)" if i == 0 else ""
        legend.add_row(r.key, escape(f"{r.label}{ref}  ({Path(r.file).name})"))
    console.print(legend, highlight=False)
    table = pd.read_csv(diff_csv)
    ref = infos[0].key
    others = [r.key for r in infos[1:]]
    table["velocity_mm_s"] = table["velocity_m_s"] * 1e3  # as analyze prints speeds
    for k in others:  # a difference beyond _sigmas() of its uncertainty is marked
        d, u = table[f"diff_N[{k}]"], table[f"diff_u_N[{k}]"]
        ok = table[f"diff_status[{k}]"].astype(str) == "ok"
        table[f"diff_N[{k}]"] = [
            _difference(a, b, good)
            for a, b, good in zip(d.astype(float), u.astype(float), ok, strict=True)
        ]
    cond = [
        ("direction", "direction"),
        ("cvv_current_A", "I [A]"),
        ("accumulators", "acc."),
        ("velocity_mm_s", "v [mm/s]"),
    ]
    forces = [(f"force_N[{k}]", f"F {k} [N]") for k in (ref, *others)]
    diffs = [(f"diff_N[{k}]", f"ΔF {k} [N]") for k in others]
    uncert = [(f"diff_u_N[{k}]", f"±u(ΔF {k})") for k in others]
    # the widest layout that fits: everything, then without the uncertainties, then the
    # reference's force and the differences only
    layouts = [
        (cond + forces + [c for pair in zip(diffs, uncert, strict=True) for c in pair], ""),
        (cond + forces + diffs, "±u"),
        (cond + forces[:1] + diffs, f"±u and the forces of {', '.join(others)}"),
    ]
    cols, left_out = layouts[-1]
    for cols, left_out in layouts:  # noqa: B007 (the layout that fits is used after the loop)
        t = _fv_table(table, cols, ref)
        # measured unbounded (the console's own measure caps at its width)
        wide = Measurement.get(console, console.options.update_width(UNBOUNDED_WIDTH), t)
        if wide.maximum <= console.width:
            break
    t.caption = (
        f"ΔF: run − run {ref}, ± the standard uncertainty of the difference; "
        f"* beyond {_sigmas():g} of it; ? a point not ok (diff_status in "
        f"{diff_csv.name}): not judged"
    )
    if left_out:
        t.caption += f"; {left_out} left out to fit the terminal: all in {diff_csv.name}"
    if len(table) > MAX_SUMMARY_ROWS:
        more = f"{len(table) - MAX_SUMMARY_ROWS} more rows in {diff_csv.name}"
        t.caption = f"{t.caption}; {more}" if t.caption else more
    console.print(t)


def _fv_table(table: Any, cols: Sequence[tuple[str, str]], ref: str) -> Table:
    from rigctl.analysis.findings import iter_rows

    t = Table(title=f"F–V force differences to run {ref} [N]")
    for _, header in cols:
        t.add_column(escape(header), justify="right", no_wrap=True)
    for row in iter_rows(table[[c for c, _ in cols]].head(MAX_SUMMARY_ROWS)):
        t.add_row(*[_cell(v) for v in row])
    return t


def _sigmas() -> float:
    """The bar beyond which a difference of two ok values is significant, in its standard
    uncertainties (``compare_runs.SIGNIFICANT_SIGMAS``; imported when a comparison is printed,
    not with the command line)."""
    from rigctl.analysis.compare_runs import SIGNIFICANT_SIGMAS

    return SIGNIFICANT_SIGMAS


def _difference(diff: float, u: float, ok: bool = True) -> str:
    """A difference of two runs [N] to 0.01 N (never ``-0.00``), marked ``*`` beyond
    ``_sigmas()`` of its uncertainty ``u`` when both values are ok (``ok``), ``?`` when
    they are not: not judged, whatever its size."""
    if not math.isfinite(diff):
        return "–"
    text = f"{diff:.2f}"
    if float(text) == 0:
        text = "0.00"
    if not ok:
        return text + " ?"
    return text + (" *" if math.isfinite(u) and abs(diff) > _sigmas() * u else "")


def _keyed_summary(csv: Path, what: str, infos: Sequence[RunInfo]) -> None:
    """The differences of a keyed table (``compare_friction.csv``, ``compare_blowoff.csv``) to
    run A on the terminal: each significant one (both values ok, beyond ``_sigmas()`` of
    its uncertainty) and each of values not both ok, with its σ and why; how many are within
    the bar and how many conditions have no difference (with their reasons)."""
    import pandas as pd

    table = pd.read_csv(csv)
    ref = infos[0].key
    fixed = [c for c in table.columns if "[" not in c]
    lines: list[str] = []
    for info in infos[1:]:
        k = info.key
        if table.empty or f"diff_status[{k}]" not in table.columns:
            continue
        within = 0
        missing: dict[str, int] = {}
        for row in table.to_dict("records"):
            status = str(row[f"diff_status[{k}]"])
            cond = ", ".join(_cell(row[c]) for c in fixed)
            d, u, z = (float(row[f"{c}[{k}]"]) for c in ("diff", "diff_u", "diff_z"))
            if status.startswith("no difference"):
                reason = status.removeprefix("no difference: ")
                missing[reason] = missing.get(reason, 0) + 1
                continue
            sized = f"{k} − {ref} = {d:+.2f} ± {u:.2f} N ({abs(z):.1f} σ)"
            if status != "ok":
                lines.append(f"  {cond}: {sized}: [yellow]{escape(status)}[/]")
            elif math.isfinite(z) and abs(z) > _sigmas():
                lines.append(f"  {cond}: {sized}: [bold]significant[/] (> {_sigmas():g} σ)")
            else:
                within += 1
        if within:
            lines.append(f"  {within} difference(s) of {k} within {_sigmas():g} σ")
        for reason, count in missing.items():
            lines.append(f"  {count} condition(s) without a difference: {escape(reason)}")
    if not lines:
        return
    console.print(f"{what} differences to run {ref}:", highlight=False)
    for line in lines:
        console.print(line, highlight=False)


def _cell(value: Any) -> str:
    """A table cell: a float to 4 significant digits, never ``-0``."""
    if isinstance(value, float):
        if not math.isfinite(value):
            return "–"
        text = f"{value:.4g}"
        return "0" if float(text) == 0 else text
    return str(value)


def register(app: typer.Typer) -> None:
    """Add ``analyze`` and ``compare`` to the top-level app."""
    from rigctl.cli._options import ListParamsCommand

    app.command("analyze")(analyze)
    app.command("compare", cls=ListParamsCommand)(compare)

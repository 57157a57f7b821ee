"""The runs in the run folder: `rigctl runs`, and the newest one for `--last`.

The run folder is ``--out`` of ``rigctl run``: given with ``--dir``, else rigctl.toml's ``out``,
else ``runs/`` in the working folder (``rigctl.cli._defaults``). Listing reads only each file's
summary section and metadata records (never the samples), so it stays fast for long runs.
"""

from __future__ import annotations

import json
import re
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.markup import escape

from rigctl.cli import console, err_console
from rigctl.errors import ConfigError, RecordingError

#: the name rigctl run gives a file: <UTC time>-<procedure>.mcap
_STAMP = re.compile(r"^(\d{8}T\d{6}Z)-")


#: what a command without an option for the run folder can do instead (``--last``)
_NO_FOLDER_OPTION = 'set out = "..." in rigctl.toml, or name the run file instead of --last'


def run_folder(given: Path | None, option: str | None = None) -> Path:
    """The run folder, saying where it came from: ``given`` is the value of the command's
    ``option`` (``--dir``, or ``FOLDER`` for an argument), None when not given."""
    from rigctl.cli._defaults import Setting, resolve

    setting = resolve("out", given, default=Path("runs"), default_source="built-in default")
    assert setting is not None
    if given is not None and option is not None:
        setting = Setting(given, option)
    err_console.print(escape(setting.describe("run folder")), highlight=False)
    return Path(setting.value)


def _files(folder: Path, option: str | None = None) -> list[Path]:
    """The run files of ``folder``; a folder missing says how the command's ``option`` (None:
    the command has none, only ``--last``) or rigctl.toml gives another."""
    if not folder.is_dir():
        if option is None:
            hint = _NO_FOLDER_OPTION
        elif option.startswith("-"):
            hint = f'give it with {option}, or set out = "..." in rigctl.toml'
        else:
            hint = f'give it as the {option} argument, or set out = "..." in rigctl.toml'
        raise ConfigError(
            "the run folder does not exist" if not folder.exists() else "is not a folder",
            file=folder,
            hint=hint,
        )
    return [p for p in folder.glob("*.mcap") if p.is_file()]


def _newest_key(path: Path) -> tuple[str, float]:
    match = _STAMP.match(path.name)
    return (match.group(1) if match else "", path.stat().st_mtime)


def newest(folder: Path) -> Path:
    """The newest run file of ``folder``: latest UTC time in its name, then modification time."""
    files = _files(folder)
    if not files:
        raise ConfigError("no run files (*.mcap) in the run folder", file=folder)
    return max(files, key=_newest_key)


def choose(run: Path | None, last: bool, *, folder: Path | None = None) -> Path:
    """RUN as given, or with ``--last`` the newest run of the run folder; not both, not none."""
    if run is not None and last:
        raise ConfigError("give a run file or --last, not both", field="--last", value=str(run))
    if run is not None:
        return run
    if not last:
        raise ConfigError("no run file given", hint="name a .mcap file, or --last for the newest")
    path = newest(run_folder(folder))
    err_console.print(f"newest run: {escape(str(path))}", highlight=False)
    return path


@dataclass
class RunEntry:
    file: str
    procedure: str
    started_utc: str
    duration_s: float | None
    samples: int | None
    result: str


def entry(path: Path) -> RunEntry:
    """What the listing shows of one file, from its summary and metadata only."""
    from rigctl.recording.catalogue import read_header, result_of, samples_of

    head = read_header(path)
    if head.problem:
        return RunEntry(path.name, "", "", None, None, head.problem)
    metadata = head.metadata
    return RunEntry(
        path.name,
        metadata.get("procedure", {}).get("name", ""),
        metadata.get("run", {}).get("started_utc", ""),
        head.duration_s,
        samples_of(metadata),
        result_of(metadata),
    )


def runs(
    ctx: typer.Context,
    folder: Annotated[
        Path | None,
        typer.Option("--dir", help="Run folder. Default: rigctl.toml's out, else runs/ here."),
    ] = None,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print the list as JSON on stdout (durations in s).")
    ] = False,
) -> None:
    """List the runs of the run folder, oldest first: procedure, UTC start, duration in s
    (first to last message, DAQ time), samples and result (completed, aborted and why, or
    unfinished). Reads only each file's summary and metadata, never the samples. A folder
    without run files is not an error: it says so, exit 0.

    `rigctl runs index FOLDER` writes a catalogue of every run below a folder (Parquet) and
    `rigctl runs list` queries it by procedure, date, rig, result and operator."""
    if ctx.invoked_subcommand is not None:
        if folder is not None or as_json:
            raise ConfigError(
                f"--dir and --json of `rigctl runs` list the run folder; give the options of "
                f"`rigctl runs {ctx.invoked_subcommand}` after it",
                field="--dir" if folder is not None else "--json",
            )
        return
    from rich.table import Table

    path = run_folder(folder, "--dir")
    entries = [entry(p) for p in sorted(_files(path, "--dir"), key=_newest_key)]
    if as_json:
        typer.echo(json.dumps([asdict(e) for e in entries], indent=2))
        return
    if not entries:
        console.print(f"no run files (*.mcap) in {escape(str(path))}", highlight=False)
        return
    table = Table(title=f"runs in {escape(str(path))} ({len(entries)})", title_justify="left")
    for name, justify in (
        ("file", "left"),
        ("procedure", "left"),
        ("started (UTC)", "left"),
        ("duration [s]", "right"),
        ("samples", "right"),
        ("result", "left"),
    ):
        table.add_column(escape(name), justify=justify, overflow="fold")  # type: ignore[arg-type]
    for e in entries:
        table.add_row(
            escape(e.file),
            escape(e.procedure),
            escape(e.started_utc),
            "" if e.duration_s is None else f"{e.duration_s:.3f}",
            "" if e.samples is None else str(e.samples),
            escape(e.result),
        )
    console.print(table)


def _catalogue_path(folder: Path, catalogue: Path | None) -> Path:
    from rigctl.recording.catalogue import CATALOGUE

    return catalogue if catalogue is not None else folder / CATALOGUE


def index(
    folder: Annotated[
        Path | None,
        typer.Argument(
            help="Folder of run files (every .mcap in it and below). Default: the run folder "
            "(rigctl.toml's out, else runs/ here)."
        ),
    ] = None,
    catalogue: Annotated[
        Path | None,
        typer.Option("--catalogue", help="Catalogue file. Default: FOLDER/catalogue.parquet."),
    ] = None,
    rebuild: Annotated[
        bool, typer.Option("--rebuild", help="Read every file again, even when unchanged.")
    ] = False,
) -> None:
    """Write the run catalogue of a folder: one row per run file (procedure, rig, UTC start,
    duration, samples, result, operator, charge operator, backend, seed, DAQ rate, rigctl
    version) from each file's summary and metadata records only, never its samples. Files
    unchanged since the last index (same size and modification time) are not read again.
    Query it with `rigctl runs list`; it is Parquet, for pandas, DuckDB or Spark too.

    A folder without run files is not an error (exit 0, as `rigctl runs` of an empty run
    folder): it says that no run files were found there and writes an empty catalogue."""
    from rigctl.recording import catalogue as cat

    path = run_folder(None) if folder is None else folder
    _files(path, "FOLDER")  # the folder must exist and be a folder
    target = _catalogue_path(path, catalogue)
    if target.is_dir():
        raise ConfigError("is a folder; give a file for the catalogue", file=target,
                          field="--catalogue")  # fmt: skip
    previous = None
    if target.is_file() and not rebuild:
        try:
            previous = cat.read(target)
        except Exception:  # damaged or foreign: rebuilt whole
            err_console.print(
                f"{escape(str(target))} is not a readable catalogue: reading every file",
                highlight=False,
            )
    table, counts = cat.index(path, previous)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        cat.write(table, target)
    except OSError as exc:
        raise ConfigError(f"cannot write the catalogue ({exc.strerror or exc})", file=target) \
            from None  # fmt: skip
    if table.empty:
        console.print(
            f"no run files (*.mcap) found in {escape(str(path))} or below: the catalogue "
            f"{escape(str(target))} lists no runs",
            highlight=False,
        )
        return
    bad = int(table["result"].str.startswith("unfinished").sum())
    console.print(
        f"{len(table)} run(s) in {escape(str(target))}: {counts.read} read, {counts.kept} "
        f"unchanged, {counts.dropped} gone since the last index"
        + (f"; {bad} unfinished or unreadable (rigctl recover)" if bad else ""),
        highlight=False,
    )


#: what --since / --until take: a date year first (YYYY-MM-DD), optionally a time after T or
#: a space; pandas would also read 25.12.2026 and 12/26/2026, whose day and month order a
#: reader cannot tell
_ISO_DATE = re.compile(r"^\d{4}-\d{2}-\d{2}(?:[T ]\S.*)?$")


def _since(text: str | None, option: str, end_of_day: bool = False) -> Any:
    """A UTC time stamp from YYYY-MM-DD or an ISO 8601 time (UTC unless it says otherwise)."""
    import pandas as pd

    if text is None:
        return None
    stamp = None
    year_first = _ISO_DATE.match(text.strip()) is not None
    if year_first:
        try:
            stamp = pd.Timestamp(text)
        except ValueError:
            stamp = None
    if stamp is None or pd.isna(stamp):
        raise ConfigError(
            "is not a date written year first (a day and month in another order, 25.12.2026 "
            "or 12/26/2026, is ambiguous)"
            if not year_first and re.search(r"\d", text)
            else "is not a date",
            field=option, value=text,
            allowed="YYYY-MM-DD or an ISO 8601 time, e.g. 2026-12-01 or 2026-12-01T14:30Z",
        )  # fmt: skip
    stamp = stamp.tz_localize("UTC") if stamp.tzinfo is None else stamp.tz_convert("UTC")
    if end_of_day and len(text.strip()) == 10:  # a date: to the end of that day
        stamp = stamp + pd.Timedelta(days=1)
    return stamp


def _matches(values: Any, pattern: str | None) -> Any:
    """Case-insensitive shell-style match (``*``, ``?``, ``[...]``), whole text."""
    import fnmatch

    if pattern is None:
        return True
    rx = re.compile(fnmatch.translate(pattern.lower()))
    return values.astype(str).str.lower().map(lambda v: rx.fullmatch(v) is not None)


RESULTS = ("completed", "aborted", "unfinished", "recovered")
#: how many near procedure names a --procedure that matches none is shown
_SUGGESTIONS = 3


def _suggest_procedure(pattern: str, procedures: Any, catalogue: Path) -> None:
    """On stderr, when ``--procedure`` matches no procedure of the catalogue (a typo, most
    likely): the nearest names it holds (difflib), else every name it holds."""
    import difflib

    if _matches(procedures, pattern).any():
        return
    known = sorted({str(p) for p in procedures if str(p)})
    by_lower = {name.lower(): name for name in known}
    close = difflib.get_close_matches(pattern.lower(), by_lower, n=_SUGGESTIONS, cutoff=0.6)
    if close:
        hint = "did you mean " + " or ".join(repr(by_lower[c]) for c in close) + "?"
    elif known:
        hint = "the procedures it holds: " + ", ".join(known)
    else:
        hint = "it holds no run with a procedure name"
    err_console.print(
        f"--procedure {escape(repr(pattern))}: no run in {escape(str(catalogue))} has this "
        f"procedure; {escape(hint)}",
        highlight=False,
    )


def list_runs(
    folder: Annotated[
        Path | None,
        typer.Argument(
            help="Indexed folder, or a catalogue file. Default: the run folder's catalogue."
        ),
    ] = None,
    procedure: Annotated[
        str | None,
        typer.Option(
            "--procedure",
            help="Procedure name (wildcards * ? allowed); a name no run of the catalogue has "
            "gets the nearest names it holds suggested.",
        ),
    ] = None,
    since: Annotated[
        str | None, typer.Option("--since", help="Runs started on or after this UTC date/time.")
    ] = None,
    until: Annotated[
        str | None,
        typer.Option("--until", help="Runs started before this UTC time (a date: to its end)."),
    ] = None,
    rig: Annotated[
        str | None, typer.Option("--rig", help='Rig name (wildcards allowed: "4S4*").')
    ] = None,
    result: Annotated[
        str | None,
        typer.Option("--result", help="completed, aborted, unfinished or recovered."),
    ] = None,
    operator: Annotated[
        str | None,
        typer.Option(
            "--operator",
            help="Who ran it (rigctl.toml's operator) or did its gas charge (wildcards allowed).",
        ),
    ] = None,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print the runs as JSON on stdout.")
    ] = False,
) -> None:
    """The runs of a catalogue (`rigctl runs index`) that match every filter given, oldest
    first. Reads only the catalogue. No run matching (or none in the catalogue) is not an
    error: it says so, exit 0 (as `rigctl runs` and `rigctl runs index` of an empty folder)."""
    import pandas as pd
    from rich.table import Table

    from rigctl.recording import catalogue as cat

    if result is not None and result.lower() not in RESULTS:
        raise ConfigError("unknown result", field="--result", value=result,
                          allowed=", ".join(RESULTS))  # fmt: skip
    start, end = _since(since, "--since"), _since(until, "--until", end_of_day=True)
    if start is not None and end is not None and end <= start:
        raise ConfigError("ends before it starts", field="--until", value=until,
                          allowed=f"after --since {since}")  # fmt: skip
    if folder is not None and folder.suffix == ".parquet":
        path = folder
    else:
        path = _catalogue_path(run_folder(None) if folder is None else folder, None)
    if not path.is_file():
        raise ConfigError(
            "no run catalogue" if not path.exists() else "is not a file",
            file=path,
            hint=f"write it with `rigctl runs index {escape(str(path.parent))}`",
        )
    try:
        table = cat.read(path)
    except RecordingError:
        raise  # says what to install
    except Exception as exc:
        raise ConfigError(f"cannot read the run catalogue ({' '.join(str(exc).split())[:160]})",
                          file=path, hint="write it again with `rigctl runs index --rebuild`") \
            from None  # fmt: skip
    keep = pd.Series(True, index=table.index)
    keep &= _matches(table["procedure"], procedure)
    keep &= _matches(table["rig"], rig)
    if operator is not None:
        keep &= _matches(table["operator"], operator) | _matches(table["charge_operator"], operator)
    if result is not None:
        keep &= table["result"].str.lower().str.startswith(result.lower())
    started = pd.to_datetime(table["started_utc"], utc=True)
    if start is not None:
        keep &= started.notna() & (started >= start)
    if end is not None:
        keep &= started.notna() & (started < end)
    hits = table[keep.to_numpy(dtype=bool)]
    if procedure is not None:
        _suggest_procedure(procedure, table["procedure"], path)
    if as_json:
        out = hits.assign(
            started_utc=[None if pd.isna(t) else t.isoformat() for t in hits["started_utc"]]
        )
        typer.echo(out.to_json(orient="records", indent=2))
        return
    if hits.empty:
        console.print(
            f"no runs in {escape(str(path))} (it lists none; `rigctl runs index` finds them)"
            if table.empty
            else f"no run of the {len(table)} in {escape(str(path))} matches the filters",
            highlight=False,
        )
        return
    shown = Table(
        title=f"{len(hits)} of {len(table)} run(s) in {escape(str(path))}", title_justify="left"
    )
    for name, justify in (
        ("file", "left"),
        ("procedure", "left"),
        ("rig", "left"),
        ("started (UTC)", "left"),
        ("duration [s]", "right"),
        ("samples", "right"),
        ("result", "left"),
        ("operator", "left"),
    ):
        shown.add_column(escape(name), justify=justify, overflow="fold")  # type: ignore[arg-type]
    for r in hits.itertuples():
        shown.add_row(
            escape(str(r.file)),
            escape(str(r.procedure)),
            escape(str(r.rig)),
            "" if pd.isna(r.started_utc) else f"{r.started_utc:%Y-%m-%d %H:%M:%S}",
            "" if pd.isna(r.duration_s) else f"{r.duration_s:.3f}",
            "" if pd.isna(r.samples) else str(r.samples),
            escape(str(r.result)),
            escape(str(r.operator or r.charge_operator)),
        )
    console.print(shown)


def register(app: typer.Typer) -> None:
    """Add this module's commands to the top-level app: ``runs`` (the run folder's listing)
    with ``runs index`` and ``runs list`` (the catalogue)."""
    group = typer.Typer(
        name="runs",
        invoke_without_command=True,
        help="The runs of the run folder; with index/list, a run catalogue.",
    )
    group.callback()(runs)
    group.command("index")(index)
    group.command("list")(list_runs)
    app.add_typer(group)

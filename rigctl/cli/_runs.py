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
from typing import Annotated

import typer
from rich.markup import escape

from rigctl.cli import console, err_console
from rigctl.errors import ConfigError

#: the name rigctl run gives a file: <UTC time>-<procedure>.mcap
_STAMP = re.compile(r"^(\d{8}T\d{6}Z)-")


def run_folder(given: Path | None) -> Path:
    """The run folder, saying where it came from."""
    from rigctl.cli._defaults import resolve

    setting = resolve("out", given, default=Path("runs"), default_source="built-in default")
    assert setting is not None
    err_console.print(escape(setting.describe("run folder")), highlight=False)
    return Path(setting.value)


def _files(folder: Path) -> list[Path]:
    if not folder.is_dir():
        raise ConfigError(
            "the run folder does not exist" if not folder.exists() else "is not a folder",
            file=folder,
            hint='give it with --dir, or set out = "..." in rigctl.toml',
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
    from mcap.reader import make_reader

    try:
        with path.open("rb") as stream:
            reader = make_reader(stream)
            summary = reader.get_summary()
            metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    except Exception:  # no summary: a file whose writer was killed, or not MCAP at all
        return RunEntry(path.name, "", "", None, None, "unfinished or unreadable (rigctl recover)")
    stats = summary.statistics if summary is not None else None
    duration = samples = None
    if stats is not None and stats.message_count:
        duration = (stats.message_end_time - stats.message_start_time) * 1e-9
    recording = metadata.get("recording", {})
    if "samples" in recording and recording["samples"].isdigit():
        samples = int(recording["samples"])
    closed = recording.get("closed")
    if closed is None:
        result = "unfinished (rigctl recover)"
    elif closed == "normally":
        result = "completed"
    else:
        result = closed.replace("run aborted:", "aborted:", 1)
    return RunEntry(
        path.name,
        metadata.get("procedure", {}).get("name", ""),
        metadata.get("run", {}).get("started_utc", ""),
        duration,
        samples,
        result,
    )


def runs(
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
    unfinished). Reads only each file's summary and metadata, never the samples."""
    from rich.table import Table

    path = run_folder(folder)
    entries = [entry(p) for p in sorted(_files(path), key=_newest_key)]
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


def register(app: typer.Typer) -> None:
    """Add this module's commands to the top-level app."""
    app.command("runs")(runs)

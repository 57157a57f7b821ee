"""`rigctl inspect` and `rigctl recover`: look into a run file, rebuild a killed one."""

from __future__ import annotations

import contextlib
import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer
from rich.markup import escape

from rigctl.cli import console, err_console

if TYPE_CHECKING:
    import pandas as pd

    from rigctl.recording import RecoveryReport, Run

#: metadata keys shown first in the summary (the rest is counted)
_KEY_HINTS = ("name", "procedure", "sha", "hash", "seed", "version", "rigctl", "backend", "started")
_KEYS_SHOWN = 4
_VALUE_WIDTH = 48
#: terminal columns from which `inspect` shows the segment labels (as `rigctl plan` does)
_WIDTH_FOR_FULL_LABEL = 110


def _plain(value: Any) -> Any:
    """A JSON-safe plain value (numpy scalars, NaN -> None, bytes -> length)."""
    if hasattr(value, "item") and not isinstance(value, (list, dict, str, bytes)):
        with contextlib.suppress(ValueError, AttributeError):
            value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, bytes):
        return f"<{len(value)} bytes>"
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def _records(table: pd.DataFrame) -> list[dict[str, Any]]:
    return [_plain(row) for row in table.to_dict(orient="records")]


def _num(value: Any, fmt: str, scale: float = 1.0) -> str:
    """A number for a table cell; blank when missing."""
    try:
        x = float(value) * scale
    except (TypeError, ValueError):
        return ""
    return "" if not math.isfinite(x) else format(x, fmt)


def _valves(row: dict[str, Any]) -> str:
    if isinstance(row.get("accumulators"), str):
        return row["accumulators"]
    v1, v2 = row.get("valve1"), row.get("valve2")
    if v1 is None and v2 is None:
        return ""
    return f"{'1' if v1 else '-'}{'2' if v2 else '-'}"


def _changes(row: dict[str, Any]) -> tuple[str, str]:
    """(CVV, valves) changes inside a segment at a position, as ``rigctl plan`` shows them
    (``→1.20@0mm``, ``→both@0mm``), from the marker's recorded ``actions``."""
    from rigctl.procedure import accumulators_of

    cvv, acc = "", ""
    state = (row.get("cvv_current_A"), _valves(row))
    actions = row.get("actions")
    for a in actions if isinstance(actions, list | tuple) else ():
        if not isinstance(a, dict):
            continue
        where = f"@{_num(a.get('at_position_m'), 'g', 1e3)}mm"
        current = a.get("cvv_current_A", state[0])
        valves = (
            accumulators_of(bool(a["valve1"]), bool(a["valve2"]))
            if "valve1" in a and "valve2" in a
            else state[1]
        )
        if current != state[0] and _num(current, ".3f"):
            cvv += f"→{_num(current, '.3f')}{where}"
        if valves != state[1]:
            acc += f"→{valves}{where}"
        state = (current, valves)
    return cvv, acc


def _key_fields(values: dict[str, str]) -> str:
    """The few telling key=value pairs of a metadata record."""
    keys = sorted(values, key=lambda k: (not any(h in k.lower() for h in _KEY_HINTS), k))
    shown = []
    for key in keys[:_KEYS_SHOWN]:
        value = values[key].replace("\n", " ")
        if len(value) > _VALUE_WIDTH:
            value = value[: _VALUE_WIDTH - 1] + "…"
        shown.append(f"{key}={value}")
    extra = len(values) - len(shown)
    return ", ".join(shown) + (f" (+{extra} more)" if extra > 0 else "")


def _summary(run: Run) -> dict[str, Any]:
    """Everything `inspect` shows, as plain values (the --json output)."""
    gaps = run.gaps
    lost = int(gaps["missing"].clip(lower=0).sum()) if len(gaps) else 0
    return {
        "file": str(run.path),
        "file_bytes": run.file_size,
        "library": run.library,
        "chunks": run.chunk_count,
        "samples": run.sample_count,
        "duration_s": run.duration_s,
        "sample_rate_Hz": _plain(run.sample_rate_hz),
        "t0_ns": run.t0_ns,
        "log_time": _log_time(run),
        "channels": [
            {
                "topic": c.topic,
                "schema": c.schema_name,
                "schema_encoding": c.schema_encoding,
                "message_encoding": c.message_encoding,
                "messages": c.message_count,
                "units": c.units,
            }
            for c in run.channels.values()
        ],
        "units": run.units,
        "segments": _records(run.segments),
        "events": _records(run.events),
        "gaps": {"count": len(gaps), "samples_missing": lost, "table": _records(gaps)},
        "metadata": run.metadata,
        "attachments": [
            {
                "name": name,
                "media_type": run.attachment_media_types.get(name, ""),
                "bytes": len(data),
            }
            for name, data in run.attachments.items()
        ],
        "warnings": list(run.warnings),
    }


def _log_time(run: Run) -> str:
    """What the file's MCAP log times are (``docs/architecture.md``, run file layout)."""
    base = run.metadata.get("time_base")
    if base is None:
        return "DAQ time (file layout 1: no time_base record)"
    if base.get("log_time") == "daq":
        return "DAQ time (no wall clock: " + base.get("source", "") + ")"
    return f"UTC, first sample at {base.get('first_utc', '?')} ({base.get('source', '')})"


def _add(table: Any, *cells: str) -> None:
    """A table row of plain text (labels and messages may contain [brackets])."""
    table.add_row(*(escape(cell) for cell in cells))


def _limited(rows: list[dict[str, Any]], max_rows: int) -> tuple[list[dict[str, Any]], int]:
    if max_rows <= 0 or len(rows) <= max_rows:
        return rows, 0
    return rows[:max_rows], len(rows) - max_rows


def _print_run(run: Run, max_rows: int) -> None:
    from rich.table import Table

    info = _summary(run)
    rate = info["sample_rate_Hz"]
    size_mb = run.file_size / 1e6
    console.print(f"[bold]{escape(str(run.path))}[/]  ({size_mb:.2f} MB, {run.chunk_count} chunks)")
    console.print(
        f"samples: {run.sample_count}   duration: {run.duration_s:.3f} s   "
        f"rate: {'n/a' if rate is None else f'{rate:.1f} Hz'} (measured)   "
        f"written by: {escape(run.library)}"
    )
    console.print(escape(f"log time: {info['log_time']}"), highlight=False)

    channels = Table(title="channels", title_justify="left")
    for name in ("topic", "schema", "encoding", "messages"):
        channels.add_column(name, justify="right" if name == "messages" else "left")
    for c in info["channels"]:
        _add(
            channels,
            c["topic"],
            c["schema"],
            f"{c['schema_encoding']} / {c['message_encoding']}",
            str(c["messages"]),
        )
    console.print(channels)
    console.print(
        escape("units: " + ", ".join(f"{k} [{v}]" for k, v in run.units.items() if v)),
        highlight=False,
    )

    segments = Table(title=f"segments ({len(run.segments)})", title_justify="left")
    # on a narrow terminal a wrapped label turns each segment into five lines; the kind alone
    # fits (the label's CVV and valve parts have their own columns), as in `rigctl plan`
    narrow = console.width < _WIDTH_FOR_FULL_LABEL
    for name, justify in (
        ("index", "right"),
        ("kind" if narrow else "kind / label", "left"),
        ("velocity [mm/s]", "right"),
        ("CVV [A]", "right"),
        ("valves", "left"),
        ("start [s]", "right"),
        ("end [s]", "right"),
    ):
        segments.add_column(escape(name), justify=justify)  # type: ignore[arg-type]
    rows, more = _limited(info["segments"], max_rows)
    for row in rows:
        shown = ("kind",) if narrow else ("kind", "label")
        label = " / ".join(str(row[k]) for k in shown if row.get(k))
        velocity = row.get("velocity_m_s", row.get("nominal_velocity_m_s"))
        cvv_change, valve_change = _changes(row)
        _add(
            segments,
            str(row.get("index", "")),
            label,
            _num(velocity, "+.1f", 1e3),
            _num(row.get("cvv_current_A"), ".3f") + cvv_change,
            _valves(row) + valve_change,
            _num(row.get("t_start_s"), ".3f"),
            _num(row.get("t_end_s"), ".3f"),
        )
    if rows:
        console.print(segments)
    else:
        console.print("segments: none")
    if more:
        console.print(f"  … {more} more segments (--max-rows 0 shows all)")

    if info["events"]:
        events = Table(title=f"events ({len(info['events'])})", title_justify="left")
        for name in ("t [s]", "kind", "severity", "message"):
            events.add_column(escape(name), justify="right" if name == "t [s]" else "left")
        rows, more = _limited(info["events"], max_rows)
        for row in rows:
            _add(
                events,
                _num(row.get("t_s"), ".3f"),
                str(row.get("kind", "")),
                str(row.get("severity", "")),
                str(row.get("message", "")),
            )
        console.print(events)
        if more:
            console.print(f"  … {more} more events (--max-rows 0 shows all)")
    else:
        console.print("events: none")

    gaps = info["gaps"]
    if gaps["count"]:
        table = Table(
            title=f"gaps ({gaps['count']}, {gaps['samples_missing']} samples missing)",
            title_justify="left",
        )
        for name in ("after seq", "missing", "t [s]", "resumes [s]"):
            table.add_column(escape(name), justify="right")
        rows, more = _limited(gaps["table"], max_rows)
        for row in rows:
            _add(
                table,
                str(row["after_seq"]),
                str(row["missing"]),
                _num(row["t_s"], ".4f"),
                _num(row["t_resume_s"], ".4f"),
            )
        console.print(table)
        if more:
            console.print(f"  … {more} more gaps (--max-rows 0 shows all)")
    else:
        console.print("gaps: none (sample counter continuous)")

    metadata = Table(title=f"metadata ({len(run.metadata)} records)", title_justify="left")
    metadata.add_column("name")
    metadata.add_column("keys", justify="right")
    metadata.add_column("key fields", overflow="fold")
    for name, values in run.metadata.items():
        _add(metadata, name, str(len(values)), _key_fields(values))
    console.print(metadata)
    if info["attachments"]:
        console.print(
            "attachments: "
            + ", ".join(
                f"{a['name']} ({a['media_type']}, {a['bytes']} bytes)" for a in info["attachments"]
            ),
            highlight=False,
        )
    for warning in run.warnings:
        err_console.print(f"[yellow]warning:[/] {escape(warning)}")


def inspect(
    run_file: Annotated[
        Path | None, typer.Argument(help="Run file (.mcap) written by `rigctl run`.")
    ] = None,
    last: Annotated[
        bool,
        typer.Option(
            "--last",
            help="The newest run of the run folder (rigctl.toml's out, else runs/) instead of "
            "RUN_FILE.",
        ),
    ] = False,
    as_json: Annotated[
        bool,
        typer.Option(
            "--json",
            help="Print everything as one JSON object (times in s and ns, SI units) on stdout.",
        ),
    ] = False,
    max_rows: Annotated[
        int,
        typer.Option(
            "--max-rows", min=0, help="Rows shown per table (segments, events, gaps); 0 = all."
        ),
    ] = 50,
) -> None:
    """Show what a run file holds, without changing it.

    Channels (topic, schema, encoding, message count), units, duration in s, sample count and
    measured DAQ rate in Hz, the segments (index, kind/label, nominal velocity in mm/s with +
    in compression, CVV current in A, accumulators connected, start and end in s from the
    first sample), events, gaps in the sample counter, metadata records and attachments.

    A file that is not MCAP, truncated (its writer was killed: use `rigctl recover`) or
    malformed is an error with a non-zero exit.
    """
    from rigctl.cli._runs import choose
    from rigctl.recording import load_run

    run_file = choose(run_file, last)
    with err_console.status(f"reading {escape(str(run_file))}"):
        run = load_run(run_file)
    if as_json:
        typer.echo(json.dumps(_plain(_summary(run)), indent=2, allow_nan=False))
    else:
        _print_run(run, max_rows)


def _print_report(report: RecoveryReport) -> None:
    from rich.table import Table

    table = Table(title="recovery", title_justify="left", show_header=False)
    table.add_column("what")
    table.add_column("value", overflow="fold")
    partial = report.partial_chunk_s
    rows = [
        ("source", f"{report.source} ({report.source_bytes} bytes)"),
        (
            "source was complete",
            "yes (footer intact)" if report.source_complete else "no (no footer)",
        ),
        (
            "damaged in the middle",
            "no"
            if not report.damaged_ranges
            else f"{len(report.damaged_ranges)} range(s), "
            + ", ".join(f"bytes {a}-{b}" for a, b in report.damaged_ranges)
            + "; the records after each were kept",
        ),
        (
            "repeats dropped",
            f"{report.duplicate_chunks} chunk(s), {report.duplicate_samples} samples (same seq "
            "and DAQ time as an earlier one)"
            if report.duplicate_chunks or report.duplicate_samples
            else "none",
        ),
        ("samples kept", str(report.samples_kept)),
        ("time span kept [s]", f"{report.span_s:.3f}"),
        ("chunks kept", str(report.chunks_kept)),
        ("chunks damaged (dropped)", str(report.chunks_damaged)),
        (
            "cut-off last record",
            ("yes" if report.partial_record else "no")
            + ("" if partial is None else f" (a chunk covering {partial:.3f} s)"),
        ),
        ("bytes lost", str(report.bytes_lost)),
        (
            "messages kept",
            ", ".join(f"{topic}: {count}" for topic, count in report.messages_kept.items()),
        ),
        ("metadata kept", ", ".join(report.metadata_kept) or "none"),
        ("attachments kept", ", ".join(report.attachments_kept) or "none"),
        (
            "sample-counter gaps",
            f"{len(report.gaps)} ({int(report.gaps['missing'].clip(lower=0).sum())} samples)"
            if len(report.gaps)
            else "none",
        ),
    ]
    for what, value in rows:
        _add(table, what, value)
    console.print(table)
    for problem in report.problems:
        console.print(f"  note: {escape(problem)}", highlight=False)
    if not report.source_complete:
        console.print(
            "samples the writer held in memory when it was killed (at most one chunk, about "
            "1 s) are not in the source and cannot be recovered.",
            highlight=False,
        )
    console.print(f"written: {report.destination} ({report.destination_bytes} bytes)")


def recover(
    run_file: Annotated[Path, typer.Argument(help="Run file (.mcap) whose writer was killed.")],
    out: Annotated[
        Path | None,
        typer.Option(
            "--out", help="Where to write the rebuilt file. Default: NAME.recovered.mcap."
        ),
    ] = None,
    overwrite: Annotated[
        bool, typer.Option("--overwrite", help="Replace the --out file if it exists.")
    ] = False,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print the report as JSON (times in s) on stdout.")
    ] = False,
) -> None:
    """Rebuild a run file whose writer was killed, keeping every complete chunk.

    Every complete chunk, metadata record and attachment of the source (no footer, maybe a
    cut-off last chunk) goes into a new complete file; the source is never modified. What was
    kept and lost is reported: samples, time span in s, chunks, bytes, gaps in the sample
    counter. A file without one complete chunk of samples has nothing to recover: it is said,
    nothing is written, exit 2.
    """
    from rigctl.recording import recover as do_recover

    with err_console.status(f"recovering {escape(str(run_file))}"):
        report = do_recover(run_file, out, overwrite=overwrite)
    if as_json:
        typer.echo(json.dumps(_plain(report.as_dict()), indent=2, allow_nan=False))
    else:
        _print_report(report)


def register(app: typer.Typer) -> None:
    """Add this module's commands to the top-level app."""
    app.command("inspect")(inspect)
    app.command("recover")(recover)

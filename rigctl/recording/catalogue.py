"""The run catalogue: one row per run file, from the file's summary and metadata records only.

A run file's summary section (statistics: first and last message time, message counts) and
its metadata records (rig, procedure, run, recording, settings, gas charge) are found through
the footer and the summary's metadata index, so a row costs a few small reads at the end of
the file and never touches the sample chunks: indexing a year of runs reads kilobytes per
file, however long the runs are. A file without a summary (its writer was killed: ``rigctl
recover`` finishes it) or not MCAP at all gets a row saying so, read no further.

The catalogue is a Parquet file (``CATALOGUE`` in the indexed folder by default), readable by
pandas, DuckDB and Spark. ``index`` keeps the rows of files whose size and modification time
are unchanged since the last index, reads the new and changed ones, and drops the files that
are gone.

Columns (``COLUMNS``): ``file`` (path relative to the indexed folder), ``size_bytes``,
``modified_ns``, ``procedure``, ``rig``, ``started_utc`` (UTC time stamp), ``duration_s``
(first to last message, DAQ time), ``samples``, ``result`` (completed; aborted: why;
unfinished), ``operator`` (the run's ``settings`` record: rigctl.toml's operator),
``charge_operator`` (who did the gas charge, from the run's charge record), ``backend``,
``seed``, ``daq_rate_Hz``, ``rigctl`` (the version that recorded it).
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rigctl.errors import RecordingError

if TYPE_CHECKING:
    import pandas as pd

#: the catalogue's file name in the indexed folder
CATALOGUE = "catalogue.parquet"

COLUMNS = [
    "file",
    "size_bytes",
    "modified_ns",
    "procedure",
    "rig",
    "started_utc",
    "duration_s",
    "samples",
    "result",
    "operator",
    "charge_operator",
    "backend",
    "seed",
    "daq_rate_Hz",
    "rigctl",
]
#: ``settings`` values are recorded as ``what: value (from source)``
_SETTING = re.compile(r"^[^:]*:\s*(?P<value>.*?)\s*\(from [^()]*\)$")
UNFINISHED = "unfinished (rigctl recover)"


@dataclass
class Header:
    """What a run file says of itself without its samples; ``problem`` when unreadable."""

    metadata: dict[str, dict[str, str]]
    duration_s: float | None
    problem: str = ""


def read_header(path: Path) -> Header:
    """The file's metadata records and duration from its summary section only.

    Never scans the file: a file without a summary comes back with ``problem`` set."""
    from mcap.reader import make_reader

    try:
        with path.open("rb") as stream:
            reader = make_reader(stream)
            summary = reader.get_summary()
            if summary is None:
                return Header({}, None, UNFINISHED)
            metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    except Exception:  # no footer or summary: a file whose writer was killed, or not MCAP
        return Header({}, None, "unfinished or unreadable (rigctl recover)")
    stats = summary.statistics
    duration = None
    if stats is not None and stats.message_count:
        duration = (stats.message_end_time - stats.message_start_time) * 1e-9
    return Header(metadata, duration)


def result_of(metadata: dict[str, dict[str, str]]) -> str:
    """completed, aborted: why, or unfinished, from the ``recording`` record; a file written
    by ``rigctl recover`` from one whose writer never finished: "recovered: ..." with the span
    and samples it kept (its ``recovery`` record)."""
    closed = metadata.get("recording", {}).get("closed")
    recovery = metadata.get("recovery", {})
    if closed is None and recovery:
        kept = recovery.get("samples_kept", "?")
        span = recovery.get("span_s", "?")
        return f"recovered: writer killed, {span} s and {kept} samples kept"
    if closed is None:
        return UNFINISHED
    if closed == "normally":
        return "completed"
    return closed.replace("run aborted:", "aborted:", 1)


def samples_of(metadata: dict[str, dict[str, str]]) -> int | None:
    text = metadata.get("recording", {}).get("samples", "") or metadata.get("recovery", {}).get(
        "samples_kept", ""
    )
    return int(text) if text.isdigit() else None


def _setting(metadata: dict[str, dict[str, str]], key: str) -> str:
    text = metadata.get("settings", {}).get(key, "")
    match = _SETTING.match(text)
    return match.group("value") if match else text


def _charge_operator(metadata: dict[str, dict[str, str]]) -> str:
    text = metadata.get("gas_charge", {}).get("json", "")
    try:
        record = json.loads(text) if text else {}
    except ValueError:
        return ""
    return str(record.get("operator", "")) if isinstance(record, dict) else ""


def _number(text: str) -> float | None:
    try:
        return float(text)
    except ValueError:
        return None


def row(path: Path, root: Path) -> dict[str, Any]:
    """The catalogue row of one file (``COLUMNS``)."""
    stat = path.stat()
    head = read_header(path)
    meta = head.metadata
    run = meta.get("run", {})
    seed = _number(run.get("seed", ""))
    return {
        "file": path.relative_to(root).as_posix(),
        "size_bytes": stat.st_size,
        "modified_ns": stat.st_mtime_ns,
        "procedure": meta.get("procedure", {}).get("name", ""),
        "rig": meta.get("rig", {}).get("name", ""),
        "started_utc": run.get("started_utc", ""),
        "duration_s": head.duration_s,
        "samples": samples_of(meta),
        "result": head.problem or result_of(meta),
        "operator": _setting(meta, "operator"),
        "charge_operator": _charge_operator(meta),
        "backend": run.get("backend", ""),
        "seed": None if seed is None else int(seed),
        "daq_rate_Hz": _number(run.get("daq_rate_Hz", "")),
        "rigctl": meta.get("software", {}).get("rigctl", ""),
    }


def run_files(folder: Path) -> list[Path]:
    """Every ``.mcap`` file in ``folder`` and below, sorted by path."""
    return sorted(p for p in folder.rglob("*.mcap") if p.is_file())


@dataclass
class IndexCounts:
    read: int
    kept: int
    dropped: int


def index(folder: Path, previous: pd.DataFrame | None = None) -> tuple[pd.DataFrame, IndexCounts]:
    """(catalogue, counts) of every run file below ``folder``; rows of ``previous`` whose
    file has the same size and modification time are kept as they are."""
    import pandas as pd

    old: dict[str, dict[str, Any]] = {}
    if previous is not None and not previous.empty:
        old = {
            str(r["file"]): {str(k): v for k, v in r.items()} for r in previous.to_dict("records")
        }
    rows, read = [], 0
    seen = set()
    for path in run_files(folder):
        rel = path.relative_to(folder).as_posix()
        seen.add(rel)
        stat = path.stat()
        before = old.get(rel)
        if (
            before is not None
            and int(before["size_bytes"]) == stat.st_size
            and int(before["modified_ns"]) == stat.st_mtime_ns
        ):
            rows.append(before)
            continue
        rows.append(row(path, folder))
        read += 1
    table = _frame(pd.DataFrame(rows, columns=COLUMNS))
    counts = IndexCounts(read, len(rows) - read, len(set(old) - seen))
    return table, counts


def _frame(table: pd.DataFrame) -> pd.DataFrame:
    import pandas as pd

    out = table.copy()
    stamps = out["started_utc"].astype("string").fillna("")
    out["started_utc"] = pd.to_datetime(stamps.where(stamps != "", None), utc=True, errors="coerce")
    for column in ("size_bytes", "modified_ns", "samples", "seed"):
        out[column] = pd.to_numeric(out[column], errors="coerce").astype("Int64")
    for column in ("duration_s", "daq_rate_Hz"):
        out[column] = pd.to_numeric(out[column], errors="coerce").astype(float)
    for column in ("file", "procedure", "rig", "result", "operator", "charge_operator",
                   "backend", "rigctl"):  # fmt: skip
        out[column] = out[column].fillna("").astype(str)
    return out.sort_values(["started_utc", "file"], na_position="last", ignore_index=True)


def _require_parquet(path: Path) -> None:
    """``RecordingError`` saying what to install where pandas has no Parquet engine (pyarrow
    is an optional part of rigctl: ``rigctl[parquet]``)."""
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        raise RecordingError(
            "the run catalogue is a Parquet file, and Parquet needs the pyarrow package, an "
            "optional part of rigctl",
            file=path,
            hint="pip install 'rigctl[parquet]' (or 'rigctl[batch]', which includes it)",
        ) from None


def write(table: pd.DataFrame, path: Path) -> None:
    """Write the catalogue whole, through a temporary file (a reader never sees half of it)."""
    _require_parquet(path)
    tmp = path.with_name(path.name + ".tmp")
    table.to_parquet(tmp, index=False)
    os.replace(tmp, path)


def read(path: Path) -> pd.DataFrame:
    """A catalogue written by ``write``."""
    import pandas as pd

    _require_parquet(path)
    table = pd.read_parquet(path)
    missing = [c for c in COLUMNS if c not in table.columns]
    if missing:
        raise ValueError(f"not a run catalogue: no column {missing[0]}")
    return table

"""Reading the columns an import map names from a CSV, an MDF4 or another logger's MCAP file.

Each reader returns a ``SourceTable``: the named columns as numpy arrays (numbers as float64;
text, such as ISO 8601 timestamps, as objects) and a way to name row ``i`` in an error the way
the user finds it in the file (``line 1234`` of a CSV, ``message 17 on /dyno`` of an MCAP,
``sample 5`` of an MDF4 signal). A column the map names but the file lacks is an error naming the
map line and listing the file's columns.

* CSV: ``pandas.read_csv`` (its C parser) on the mapped columns only; a column with a cell that
  is not a number is found with one vectorised ``to_numeric`` and reported by its line. An empty
  cell is a missing reading (NaN), counted in the import record.
* MCAP: the messages of one topic, decoded by the ``mcap`` reader with Foxglove's ROS 2 decoder
  (``ros2msg``/``cdr``) or as JSON; fields by name (``a.b`` for nested fields), and the message
  ``log_time`` / ``publish_time`` [ns] as time columns.
* MDF4: ``asammdf`` (optional dependency ``rigctl[mdf]``); signals by name, the master channel
  as time; every mapped signal must share the time base of the first.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rigctl.errors import ConfigError, SourceDataError
from rigctl.importer._map import ImportMap

#: shown of a cell that is not a number
_CELL_SHOWN = 40
#: source columns listed in an error
_LISTED = 30
MCAP_TIME_COLUMNS = ("log_time", "publish_time")


@dataclass
class SourceTable:
    """The mapped columns of a source file."""

    path: Path
    format: str
    columns: dict[str, np.ndarray]
    n: int
    row_name: Callable[[int], str]
    #: facts for the import record (reader, versions, topic, ...)
    facts: dict[str, str] = field(default_factory=dict)


def wanted_columns(mp: ImportMap) -> list[str]:
    names = [ch.column for ch in mp.channels.values()]
    if mp.time.column is not None:
        names.insert(0, mp.time.column)
    return list(dict.fromkeys(names))


def _missing_column(mp: ImportMap, path: Path, column: str, available: list[str]) -> ConfigError:
    """The error for a map column the source does not have, at the map line that names it."""
    line = next(
        (ch.line for ch in mp.channels.values() if ch.column == column),
        mp.time.line,
    )
    shown = ", ".join(repr(c) for c in available[:_LISTED])
    if len(available) > _LISTED:
        shown += f", ... ({len(available)} in all)"
    import difflib

    close = difflib.get_close_matches(column, available, n=1, cutoff=0.6)
    return ConfigError(
        f"column {column!r} is not in {path.name}",
        file=mp.path,
        line=line,
        allowed=shown or "none",
        hint=f"did you mean {close[0]!r}?" if close else None,
    )


def read_source(path: Path, mp: ImportMap) -> SourceTable:
    fmt = mp.source_format(path)
    if not path.exists():
        raise SourceDataError("file not found", file=path)
    if path.is_dir():
        raise SourceDataError("is a folder, not a file", file=path)
    if fmt == "csv":
        return read_csv(path, mp)
    if fmt == "mcap":
        return read_mcap(path, mp)
    return read_mdf(path, mp)


# --- CSV -----------------------------------------------------------------------------------------


def read_csv(path: Path, mp: ImportMap) -> SourceTable:
    import pandas as pd

    header_index = mp.header_line - 1
    skip = list(range(mp.header_line, mp.header_line + mp.skip_lines))
    options: dict[str, Any] = {
        "sep": mp.delimiter,
        "decimal": mp.decimal,
        "header": 0,
        "skiprows": list(range(header_index)) + skip,
        "skip_blank_lines": False,
        "engine": "c",
    }
    try:
        header = pd.read_csv(path, nrows=0, **options)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise SourceDataError(
            f"cannot read the CSV header: {exc}", file=path, line=mp.header_line
        ) from None
    except OSError as exc:
        raise SourceDataError(f"cannot read the file: {exc.strerror}", file=path) from None
    available = [str(c) for c in header.columns]
    names = wanted_columns(mp)
    for name in names:
        if name not in available:
            raise _missing_column(mp, path, name, available)
    text_columns = {mp.time.column} if mp.time.iso8601 else set()
    try:
        frame = pd.read_csv(
            path,
            usecols=names,
            dtype={c: "string" for c in text_columns} or None,
            **options,
        )
    except (pd.errors.ParserError, UnicodeDecodeError, ValueError) as exc:
        raise SourceDataError(f"cannot parse the CSV: {exc}", file=path) from None
    first_line = mp.header_line + mp.skip_lines + 1

    def row_name(i: int) -> str:
        return f"line {first_line + i}"

    # trailing empty lines are not rows
    n = len(frame)
    while n and frame.iloc[n - 1].isna().all():
        n -= 1
    frame = frame.iloc[:n]
    columns: dict[str, np.ndarray] = {}
    for name in names:
        col = frame[name]
        if name in text_columns:
            columns[name] = col.to_numpy(dtype=object)
            continue
        if col.dtype.kind in "fiu":
            columns[name] = col.to_numpy(dtype=float)
            continue
        values = pd.to_numeric(col, errors="coerce").to_numpy(dtype=float)
        bad = np.isnan(values) & col.notna().to_numpy()
        if bad.any():
            i = int(np.argmax(bad))
            cell = str(col.iloc[i])[:_CELL_SHOWN]
            raise SourceDataError(
                f"column {name!r}: not a number",
                file=path,
                line=first_line + i,
                value=cell,
                hint=(
                    f"the map reads decimals as {mp.decimal!r} and columns separated by "
                    f"{mp.delimiter!r} ([source] decimal / delimiter)"
                ),
            )
        columns[name] = values
    return SourceTable(
        path, "csv", columns, n, row_name, {"reader": f"pandas {pd.__version__} read_csv"}
    )


# --- MCAP ----------------------------------------------------------------------------------------


def _field(message: Any, path: list[str]) -> Any:
    value = message
    for part in path:
        value = value[part] if isinstance(value, dict) else getattr(value, part)
    return value


def read_mcap(path: Path, mp: ImportMap) -> SourceTable:
    import json

    from mcap.exceptions import McapError
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    if mp.topic is None:
        raise ConfigError(
            "an MCAP source needs the topic whose messages hold the mapped fields",
            file=mp.path,
            field="source.topic",
            hint='add [source] topic = "/your/topic"',
        )
    names = wanted_columns(mp)
    ros2 = DecoderFactory()
    try:
        with open(path, "rb") as stream:
            reader = make_reader(stream, decoder_factories=[ros2])
            summary = reader.get_summary()
            channels = summary.channels if summary is not None else {}
            schemas = summary.schemas if summary is not None else {}
            topics = sorted({c.topic for c in channels.values()})
            chosen = [c for c in channels.values() if c.topic == mp.topic]
            if not chosen:
                raise ConfigError(
                    f"topic {mp.topic!r} is not in {path.name}",
                    file=mp.path,
                    field="source.topic",
                    allowed=", ".join(topics) or "none",
                )
            channel = chosen[0]
            schema = schemas.get(channel.schema_id)
            encoding = channel.message_encoding
            if encoding not in ("cdr", "json"):
                raise SourceDataError(
                    f"messages on {mp.topic} are {encoding!r}; rigctl reads ros2msg/cdr and json",
                    file=path,
                )
            paths = {n: n.split(".") for n in names if n not in MCAP_TIME_COLUMNS}
            values: dict[str, list[Any]] = {n: [] for n in names}
            count = 0
            if encoding == "json":
                messages = (
                    (json.loads(m.data), m.log_time, m.publish_time)
                    for _, _, m in reader.iter_messages(topics=[mp.topic])
                )
            else:
                messages = (
                    (d, m.log_time, m.publish_time)
                    for _, _, m, d in reader.iter_decoded_messages(topics=[mp.topic])
                )
            for decoded, log_time, publish_time in messages:
                for name, parts in paths.items():
                    try:
                        values[name].append(_field(decoded, parts))
                    except (KeyError, AttributeError, TypeError):
                        if count == 0:
                            available = (
                                list(decoded)
                                if isinstance(decoded, dict)
                                else list(getattr(decoded, "__slots__", []))
                            )
                            raise _missing_column(mp, path, name, available) from None
                        raise SourceDataError(
                            f"field {name!r} missing from message {count} on {mp.topic}",
                            file=path,
                        ) from None
                if "log_time" in values:
                    values["log_time"].append(log_time)
                if "publish_time" in values:
                    values["publish_time"].append(publish_time)
                count += 1
    except McapError as exc:
        raise SourceDataError(f"not a readable MCAP file: {exc}", file=path) from None
    except (OSError, ValueError, json.JSONDecodeError) as exc:
        raise SourceDataError(f"cannot read the MCAP messages: {exc}", file=path) from None

    def row_name(i: int) -> str:
        return f"message {i} on {mp.topic}"

    columns: dict[str, np.ndarray] = {}
    for name, vals in values.items():
        if name == mp.time.column and (mp.time.iso8601 or name in MCAP_TIME_COLUMNS):
            columns[name] = (
                np.asarray(vals, dtype=object) if mp.time.iso8601 else np.asarray(vals, np.int64)
            )
            continue
        columns[name] = _numbers(vals, name, path, row_name)
    import mcap

    facts = {
        "reader": f"mcap {mcap.__version__}",
        "topic": mp.topic,
        "schema": schema.name if schema is not None else "",
        "message_encoding": encoding,
    }
    return SourceTable(path, "mcap", columns, count, row_name, facts)


def _numbers(vals: list[Any], name: str, path: Path, row_name: Callable[[int], str]) -> np.ndarray:
    try:
        return np.asarray(vals, dtype=float)
    except (TypeError, ValueError):
        for i, v in enumerate(vals):
            try:
                float(v)
            except (TypeError, ValueError):
                raise SourceDataError(
                    f"field {name!r} is not a number at {row_name(i)}",
                    file=path,
                    value=str(v)[:_CELL_SHOWN],
                ) from None
        raise


# --- MDF4 ----------------------------------------------------------------------------------------


def read_mdf(path: Path, mp: ImportMap) -> SourceTable:
    try:
        import asammdf
    except ImportError:
        raise SourceDataError(
            "reading MDF4 files needs the optional package asammdf",
            file=path,
            hint="install rigctl[mdf]  (pip install 'rigctl[mdf]')",
        ) from None
    names = wanted_columns(mp)
    try:
        mdf = asammdf.MDF(path)
    except Exception as exc:  # asammdf raises many kinds for a file that is not MDF
        raise SourceDataError(f"not a readable MDF file: {exc}", file=path) from None
    try:
        available = list(mdf.channels_db)
        signals = {}
        for name in names:
            if name not in mdf.channels_db:
                raise _missing_column(mp, path, name, available)
            try:
                signals[name] = mdf.get(name, raw=False)
            except Exception as exc:
                raise SourceDataError(
                    f"cannot read signal {name!r}: {exc}",
                    file=path,
                    hint="a name in several channel groups is ambiguous: rename it in the file",
                ) from None
    finally:
        mdf.close()
    first = signals[next(iter(mp.channels.values())).column]
    stamps = np.asarray(first.timestamps, dtype=float)
    columns: dict[str, np.ndarray] = {}
    for name, sig in signals.items():
        t = np.asarray(sig.timestamps, dtype=float)
        if t.shape != stamps.shape or not np.array_equal(t, stamps):
            raise SourceDataError(
                f"signal {name!r} is not sampled at the times of {first.name!r} "
                f"({t.size} and {stamps.size} samples)",
                file=path,
                hint="resample the file onto one time base first (asammdf: MDF.resample)",
            )
        samples = np.asarray(sig.samples)
        if samples.dtype.kind not in "fiub":
            raise SourceDataError(
                f"signal {name!r} is not numeric", file=path, value=str(samples.dtype)
            )
        columns[name] = samples.astype(float)

    def row_name(i: int) -> str:
        return f"sample {i} (t = {stamps[i]:.6g} s)"

    return SourceTable(
        path, "mdf", columns, stamps.size, row_name, {"reader": f"asammdf {asammdf.__version__}"}
    )

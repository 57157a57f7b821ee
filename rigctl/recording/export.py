"""A run file in the formats of other tools: Parquet, CSV, MATLAB .mat and ASAM MDF4.

One naming for every format (docs/export.md):

* a **table** per MCAP channel, named by the last part of its topic: ``samples``
  (``/rig/samples``), ``segments``, ``events``, ``commands``, ``frames`` (``/can/frames``);
* a **column** per message field, named as in the MCAP message (``force``, ``p_strut``,
  ``cvv_current_A``): the name Foxglove shows as ``/rig/samples.force``;
* in every table ``daq_time_ns`` (int64, the DAQ clock in ns, exact) and ``t_s`` (float64,
  seconds since the first sample's DAQ time: ``t_s = (daq_time_ns - t0_ns) * 1e-9``); the
  samples add ``host_time_ns`` (int64, host wall clock in ns since 1970-01-01 UTC);
* units SI, in the place each format has for them (Parquet field metadata, MDF4 channel unit,
  a ``units`` struct in .mat, a ``channels`` table in CSV and Parquet).

Segment and event fields that hold a mapping or a list (an event's ``data``) are written as
JSON text. CAN frames as BLF/ASC are written by ``rigctl.rig.can.canlog`` (python-can is
imported only there).
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from rigctl.errors import RecordingError
from rigctl.recording.schema import (
    COMMANDS_TOPIC,
    EVENTS_TOPIC,
    SAMPLE_FIELDS,
    SEGMENTS_TOPIC,
    json_channel_units,
)

if TYPE_CHECKING:
    import pandas as pd

    from rigctl.recording._reader import Run

#: formats this module writes (``blf`` and ``asc`` are written by rigctl.rig.can.canlog)
FORMATS = ("parquet", "csv", "mat", "mf4")
#: formats written as a folder of one file per table
FOLDER_FORMATS = ("parquet", "csv")

TABLES = ("samples", "segments", "events", "commands", "frames")

_TIME_UNITS = {"daq_time_ns": "ns", "host_time_ns": "ns", "t_s": "s"}
_TIME_DESCRIPTIONS = {
    "daq_time_ns": "DAQ clock time",
    "host_time_ns": "host wall-clock time, ns since 1970-01-01 UTC (a simulated bench's run: "
    "its simulated host clock, from 0 at the start; an imported run: the DAQ time)",
    "t_s": "time since the first sample's DAQ time",
}
_FRAME_FIELDS = {
    "arbitration_id": ("", "CAN identifier"),
    "is_fd": ("", "CAN FD frame"),
    "direction": ("", "rx: received from the bench; tx: sent by the host"),
    "dlc": ("", "payload length in bytes"),
    "data": ("", "payload, hex"),
}
_SAMPLE_INFO = {name: (unit, desc) for name, _, unit, desc in SAMPLE_FIELDS}
_TOPIC_UNITS = {
    "segments": json_channel_units(SEGMENTS_TOPIC),
    "events": json_channel_units(EVENTS_TOPIC),
    "commands": json_channel_units(COMMANDS_TOPIC),
}
#: unit of a JSON key by its suffix (longest suffixes first)
_KEY_SUFFIX_UNITS = (
    ("_m_s2", "m/s^2"),
    ("_m_s", "m/s"),
    ("_mm_s", "mm/s"),
    ("_mm", "mm"),
    ("_ns", "ns"),
    ("_Pa", "Pa"),
    ("_Hz", "Hz"),
    ("_pct", "%"),
    ("_m", "m"),
    ("_s", "s"),
    ("_A", "A"),
    ("_N", "N"),
    ("_K", "K"),
    ("_J", "J"),
)
_MISSING_EXTRA = (
    "{fmt} export needs the {package} package, which is an optional part of rigctl: "
    "pip install 'rigctl[{extra}]'"
)
#: MDF4 value-to-text conversions of the coded sample channels
_MDF_TEXT = {
    "valve1": {0: "de-energised", 1: "energised"},
    "valve2": {0: "de-energised", 1: "energised"},
}


def tables(run: Run) -> dict[str, pd.DataFrame]:
    """The run's tables under their export names, with the export columns (module docstring).

    ``frames`` is present only when the run recorded raw CAN frames (``--log-frames``).
    """
    samples = run.samples.rename(columns={"time_s": "t_s"})
    first = ["daq_time_ns", "t_s", "host_time_ns"]
    samples = samples[first + [c for c in samples.columns if c not in first]]
    out = {
        "samples": samples,
        "segments": _segments(run),
        "events": _plain_columns(run.events),
        "commands": _plain_columns(run.commands),
    }
    if len(run.frames):
        frames = run.frames[["daq_time_ns", "t_s", "host_time_ns"]].copy()
        frames["arbitration_id"] = run.frames["arbitration_id"].astype(np.int64)
        frames["is_fd"] = run.frames["is_fd"].astype(bool)
        frames["direction"] = run.frames["direction"].astype(str)
        frames["dlc"] = run.frames["data"].map(len).astype(np.int64)
        frames["data"] = run.frames["data"].map(bytes.hex)
        out["frames"] = frames
    return out


def _segments(run: Run) -> pd.DataFrame:
    """Segments with their start marker's DAQ time as ``daq_time_ns`` (the reader keeps the
    measured start and end in s)."""
    table = _plain_columns(run.segments)
    start_ns = np.round(table["t_start_s"].to_numpy(float) * 1e9) + run.t0_ns
    table.insert(0, "t_s", table["t_start_s"])
    table.insert(0, "daq_time_ns", _nullable_int(start_ns))
    return table


def _nullable_int(values: np.ndarray) -> Any:
    import pandas as pd

    series = pd.Series(values)
    return series.astype("Int64") if series.isna().any() else series.astype(np.int64)


def _plain_columns(table: pd.DataFrame) -> pd.DataFrame:
    """Object columns as one plain type each: text, numbers or JSON text (mappings, lists)."""
    import pandas as pd

    table = table.copy()
    for name in table.columns:
        column = table[name]
        if column.dtype != object:
            continue
        present = [v for v in column if not _missing(v)]
        if all(isinstance(v, str) for v in present):
            table[name] = column.astype("string")
        elif all(isinstance(v, bool) for v in present):
            table[name] = column.astype("boolean")
        elif all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in present):
            table[name] = pd.to_numeric(column, errors="coerce").astype(float)
        else:
            table[name] = pd.Series(
                [None if _missing(v) else json.dumps(v, default=str) for v in column],
                index=column.index,
                dtype="string",
            )
    return table


def _missing(value: Any) -> bool:
    return value is None or (isinstance(value, float) and math.isnan(value))


def unit_of(table: str, column: str) -> str:
    """The SI unit of an export column ('' for counts, codes and text)."""
    if column in _TIME_UNITS:
        return _TIME_UNITS[column]
    if table == "samples":
        return _SAMPLE_INFO.get(column, ("", ""))[0]
    if table == "frames":
        return _FRAME_FIELDS.get(column, ("", ""))[0]
    if table == "segments" and column in ("t_start_s", "t_end_s"):
        return "s"
    known = _TOPIC_UNITS.get(table, {}).get(column)
    if known is not None:
        return known
    # the project's convention for JSON keys: a physical quantity ends in its unit
    return next((unit for suffix, unit in _KEY_SUFFIX_UNITS if column.endswith(suffix)), "")


def description_of(table: str, column: str) -> str:
    if column in _TIME_DESCRIPTIONS:
        return _TIME_DESCRIPTIONS[column]
    if table == "samples":
        return _SAMPLE_INFO.get(column, ("", ""))[1]
    if table == "frames":
        return _FRAME_FIELDS.get(column, ("", ""))[1]
    if table == "segments" and column in ("t_start_s", "t_end_s"):
        return f"measured segment {column[2:-2]}, since the first sample"
    if table == "segments" and column in ("valve1", "valve2"):
        # not the samples' coil command of the same name (valve 1 is normally open)
        return (
            f"accumulator {column[-1]} connected in the plan (True = open): not "
            f"samples.{column}, the coil command (1 = energised)"
        )
    return ""


def channels_table(content: dict[str, pd.DataFrame]) -> pd.DataFrame:
    """One row per exported column: ``table``, ``channel``, ``unit``, ``dtype``, ``description``."""
    import pandas as pd

    rows = [
        (
            name,
            column,
            unit_of(name, column),
            str(frame[column].dtype),
            description_of(name, column),
        )
        for name, frame in content.items()
        for column in frame.columns
    ]
    return pd.DataFrame(rows, columns=["table", "channel", "unit", "dtype", "description"])


def default_out(run_path: Path, fmt: str) -> Path:
    """``RUN_parquet/`` / ``RUN_csv/`` beside the run file; ``RUN.mat`` / ``RUN.mf4`` / ... for
    the one-file formats."""
    if fmt in FOLDER_FORMATS:
        return run_path.with_name(f"{run_path.stem}_{fmt}")
    return run_path.with_suffix(f".{fmt}")


def write_atomically(out: Path, overwrite: bool, write: Callable[[Path], None]) -> None:
    """Write to a temporary sibling, then move it into place: a failed export leaves no half
    file and never destroys an earlier one."""
    if out.exists() and not overwrite:
        raise RecordingError(
            "the output exists; choose another --out or pass --overwrite", file=out
        )
    if not out.parent.is_dir():
        raise RecordingError("the folder of --out does not exist", file=out.parent)
    # the same suffix: asammdf adds .mf4 to a name that lacks it
    tmp = out.with_name(f".{out.stem}.part{out.suffix}")
    _remove(tmp)
    try:
        write(tmp)
        _remove(out)
        os.replace(tmp, out)
    finally:
        _remove(tmp)


def _remove(path: Path) -> None:
    if path.is_dir():
        shutil.rmtree(path)
    elif path.exists():
        path.unlink()


def export(run: Run, fmt: str, out: Path, *, overwrite: bool = False) -> list[Path]:
    """Write ``run`` as ``fmt`` to ``out``; returns the files written."""
    writers: dict[str, Callable[[Run, Path], None]] = {
        "parquet": _write_parquet,
        "csv": _write_csv,
        "mat": _write_mat,
        "mf4": _write_mf4,
    }
    if fmt not in writers:
        raise RecordingError(
            "unknown export format", field="--to", value=fmt, allowed=", ".join(FORMATS)
        )
    write_atomically(out, overwrite, lambda tmp: writers[fmt](run, tmp))
    return sorted(out.iterdir()) if out.is_dir() else [out]


def _metadata_json(run: Run) -> str:
    return json.dumps(run.metadata, sort_keys=True)


# --- Parquet --------------------------------------------------------------------------------------


def _write_parquet(run: Run, folder: Path) -> None:
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise RecordingError(
            _MISSING_EXTRA.format(fmt="Parquet", package="pyarrow", extra="parquet")
        ) from None
    folder.mkdir()
    content = tables(run)
    for name, frame in {**content, "channels": channels_table(content)}.items():
        table = pa.Table.from_pandas(frame, preserve_index=False)
        fields = [
            f.with_metadata(
                {"unit": unit_of(name, f.name), "description": description_of(name, f.name)}
            )
            for f in table.schema
        ]
        schema = pa.schema(fields, metadata={**(table.schema.metadata or {})})
        schema = schema.with_metadata(
            {
                **(schema.metadata or {}),
                b"rigctl.table": name.encode(),
                b"rigctl.source": run.path.name.encode(),
                b"rigctl.metadata": _metadata_json(run).encode(),
            }
        )
        pq.write_table(table.cast(schema), folder / f"{name}.parquet")


# --- CSV ------------------------------------------------------------------------------------------


def _write_csv(run: Run, folder: Path) -> None:
    folder.mkdir()
    content = tables(run)
    for name, frame in {**content, "channels": channels_table(content)}.items():
        # full precision: a float written with repr() reads back to the same bits
        frame.to_csv(folder / f"{name}.csv", index=False, float_format=None)
    (folder / "metadata.json").write_text(
        json.dumps(run.metadata, indent=2, sort_keys=True) + "\n", encoding="utf-8"
    )


# --- MATLAB .mat ----------------------------------------------------------------------------------

_MAT_NAME = re.compile(r"[^A-Za-z0-9_]")


def mat_name(name: str) -> str:
    """A MATLAB identifier for a key: other characters become ``_``, a leading digit gets
    ``x``. Export names are identifiers already; this guards metadata keys.

    >>> mat_name("daq_rate_Hz"), mat_name("2nd-stage")
    ('daq_rate_Hz', 'x2nd_stage')
    """
    out = _MAT_NAME.sub("_", name)
    return f"x{out}" if not out or out[0].isdigit() or out[0] == "_" else out


def _mat_column(column: pd.Series) -> np.ndarray:
    if column.dtype.kind in "iufb":
        return column.to_numpy()
    if str(column.dtype) == "Int64":
        return column.astype(float).to_numpy()
    if str(column.dtype) == "boolean":
        return column.astype(float).to_numpy()
    values = np.empty(len(column), dtype=object)
    for i, v in enumerate(column):
        values[i] = "" if _missing(v) or v is column.dtype.na_value else str(v)  # type: ignore[union-attr]
    return values


def _write_mat(run: Run, path: Path) -> None:
    from scipy.io import savemat

    content = tables(run)
    mat: dict[str, Any] = {}
    units: dict[str, Any] = {}
    for name, frame in content.items():
        mat[name] = {mat_name(c): _mat_column(frame[c]) for c in frame.columns}
        units[name] = {mat_name(c): unit_of(name, c) for c in frame.columns}
    mat["units"] = units
    mat["metadata"] = {
        mat_name(record): {mat_name(k): v for k, v in values.items()}
        for record, values in run.metadata.items()
    }
    mat["source"] = run.path.name
    with path.open("wb") as f:
        savemat(f, mat, do_compression=True, long_field_names=True, oned_as="column")


# --- ASAM MDF4 ------------------------------------------------------------------------------------


def _write_mf4(run: Run, path: Path) -> None:
    try:
        from asammdf import MDF, Signal
    except ImportError:
        raise RecordingError(
            _MISSING_EXTRA.format(fmt="MDF4", package="asammdf", extra="mdf")
        ) from None
    content = tables(run)
    mdf = MDF(version="4.10")
    started = start_time(run)
    if started is not None:
        mdf.header.start_time = started
    mdf.header.comment = f"rigctl export of {run.path.name}"
    for name in ("samples", "segments", "events", "commands"):
        frame = content[name]
        if not len(frame):
            continue
        t = frame["t_s"].to_numpy(float)
        keep = np.isfinite(t)
        signals = []
        for column in frame.columns:
            if column == "t_s":
                continue
            values = _mdf_values(frame[column])
            if values is None:
                continue
            signals.append(
                Signal(
                    values[keep],
                    t[keep],
                    name=column,
                    unit=unit_of(name, column),
                    comment=description_of(name, column),
                    conversion=_mdf_conversion(name, column),
                    encoding="utf-8" if values.dtype.kind == "S" else None,
                )
            )
        if signals:
            mdf.append(signals, comment=name, acq_name=name)
    mdf.save(path, overwrite=True)
    mdf.close()


def start_time(run: Run) -> Any:
    """The wall-clock start of the run (``run.started_utc`` of the metadata), or None."""
    from datetime import datetime

    text = run.metadata.get("run", {}).get("started_utc")
    if not text:
        return None
    try:
        return datetime.fromisoformat(text.replace("Z", "+00:00"))
    except ValueError:
        return None


def _mdf_values(column: pd.Series) -> np.ndarray | None:
    if column.dtype.kind in "iuf":
        return column.to_numpy()
    if column.dtype.kind == "b" or str(column.dtype) == "boolean":
        return column.astype(float).fillna(np.nan).to_numpy(float)
    if str(column.dtype) == "Int64":
        return column.astype(float).to_numpy(float)
    text = ["" if _missing(v) or v is column.dtype.na_value else str(v) for v in column]  # type: ignore[union-attr]
    return np.array([s.encode("utf-8") for s in text], dtype=bytes)


def _mdf_conversion(table: str, column: str) -> dict[str, Any] | None:
    if table != "samples" or column not in _MDF_TEXT:
        return None
    conversion: dict[str, Any] = {}
    for i, (value, text) in enumerate(_MDF_TEXT[column].items()):
        conversion[f"val_{i}"] = value
        conversion[f"text_{i}"] = text.encode()
    return conversion

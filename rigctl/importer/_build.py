"""A source table and its map into a rigctl run file, vectorised, all or nothing.

Order: the time base (checked: finite, strictly increasing: a step back or a repeated time is an
error naming its row), every mapped channel converted to SI in one numpy expression each, the
blocks of ``SAMPLE_DTYPE`` written through ``RunWriter.write_samples``, and the metadata a run
made on the bench has (rig, calibration, conventions, software, model, run) plus an ``import``
record (source file and its sha256, the map and its sha256, what each channel came from, where
each constant came from). The file is written under a temporary name beside ``out`` and renamed
when complete, so a failure at any point leaves no half file behind (and never touches an
existing ``out``).

Samples: ``daq_time_ns`` counts from the first source row (the source's own time of that row is
in the import record); ``seq`` counts the logger's samples: where every time step is a whole
number of the median interval, rows that are missing are skipped in the count (the analysis
then reports them as lost samples, the import record how many), else it is the row number;
``host_time_ns`` equals ``daq_time_ns`` (an imported run has no host clock; the record says
so); ``flags`` are 0. Channels the source does
not have are NaN. Without valve columns or ``[conditions] accumulators`` the sample valve fields
are 0 (both coils de-energised) and the import record says the valve state is unknown; without a
CVV current the current is NaN.

Temperature is not a sample field: it goes to ``/rig/conditions`` as means over
``TEMPERATURE_WINDOW_S`` windows (a strut's oil temperature changes over seconds).
"""

from __future__ import annotations

import hashlib
import math
import os
import platform
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from rigctl import __version__
from rigctl.errors import RecordingError, SourceDataError
from rigctl.importer._map import ACCUMULATORS, ImportMap, load_map
from rigctl.importer._sources import SourceTable, read_source
from rigctl.procedure.runner import SIGN_CONVENTIONS
from rigctl.recording import RunWriter
from rigctl.recording.schema import empty_samples
from rigctl.rig.config import RigConfig, load_rig

#: samples per write_samples call (about 10 MB of records)
BLOCK_SAMPLES = 100_000
#: temperature averaging window [s]
TEMPERATURE_WINDOW_S = 0.1
#: a sample interval this far off the median counts as irregular (reported, not refused)
_JITTER_FRACTION = 0.25
_NS_PER_S = 1_000_000_000


@dataclass
class ImportReport:
    """What ``import_run`` wrote."""

    out: Path
    source: Path
    format: str
    samples: int
    duration_s: float
    rate_hz: float
    channels: dict[str, str]
    missing_channels: list[str]
    nan_counts: dict[str, int]
    notes: list[str] = field(default_factory=list)


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _time_ns(src: SourceTable, mp: ImportMap) -> tuple[np.ndarray, str]:
    """DAQ times [ns] from the first row, and the source time of that row (text)."""
    n = src.n
    tm = mp.time
    if tm.rate_hz is not None:
        return np.round(np.arange(n) * (1e9 / tm.rate_hz)).astype(np.int64), "row 0"
    assert tm.column is not None
    raw = src.columns[tm.column]
    where = f"[time] column {tm.column!r}"
    if tm.iso8601:
        import pandas as pd

        try:
            stamps = pd.to_datetime(pd.Series(raw), format="ISO8601", utc=True)
        except (ValueError, TypeError):
            stamps = pd.to_datetime(pd.Series(raw), format="ISO8601", utc=True, errors="coerce")
        bad = stamps.isna().to_numpy()
        if bad.any():
            i = int(np.argmax(bad))
            raise SourceDataError(
                f"{where}: not an ISO 8601 timestamp at {src.row_name(i)}",
                file=src.path,
                value=raw[i],
            )
        ns = stamps.dt.as_unit("ns").astype("int64").to_numpy()
        first = stamps.iloc[0].isoformat()
    elif raw.dtype == np.int64:  # MCAP log/publish time: already ns
        ns = raw
        first = f"{int(raw[0])} ns"
    else:
        assert tm.unit is not None
        bad = ~np.isfinite(raw)
        if bad.any():
            i = int(np.argmax(bad))
            raise SourceDataError(
                f"{where}: no time at {src.row_name(i)}", file=src.path, value=str(raw[i])
            )
        if tm.wrap is not None and raw.size > 1:
            # a counter that wraps: each fall by more than half the wrap is one wrap
            wraps = np.concatenate(([0.0], np.cumsum(np.diff(raw) < -0.5 * tm.wrap)))
            raw = raw + tm.wrap * wraps
        ns = np.round((raw - raw[0]) * (tm.unit.factor * 1e9)).astype(np.int64)
        first = f"{raw[0]:.9g} {tm.unit.name}"
    ns = ns - ns[0]
    step = np.diff(ns)
    if step.size and (step <= 0).any():
        i = int(np.argmax(step <= 0)) + 1
        what = "repeats the previous row's time" if step[i - 1] == 0 else "goes back in time"
        raise SourceDataError(
            f"{where}: {src.row_name(i)} {what}",
            file=src.path,
            value=f"{src.row_name(i - 1)}: {raw[i - 1]}, {src.row_name(i)}: {raw[i]}",
            hint="time must increase strictly from row to row"
            + (
                "; a counter that wraps (a 16-bit ms counter at 65536) is read with "
                "[time] wrap = its wrap value"
                if step[i - 1] < 0 and tm.wrap is None and tm.unit is not None
                else ""
            ),
        )
    return ns, first


def _condition_flags(mp: ImportMap) -> tuple[str, str]:
    if {"valve1", "valve2"} <= mp.channels.keys():
        valves = "from " + ", ".join(mp.channels[v].describe() for v in ("valve1", "valve2"))
    elif mp.accumulators is not None:
        valves = f"constant from the map: accumulators {mp.accumulators!r}"
    else:
        valves = "unknown (not in the map); samples hold coil 0 (valve 1 open, valve 2 closed)"
    if "cvv_current" in mp.channels:
        current = "from " + mp.channels["cvv_current"].describe()
    elif mp.cvv_current_A is not None:
        current = f"constant from the map: {mp.cvv_current_A:g} A"
    else:
        current = "unknown (not in the map): NaN"
    return valves, current


def sample_counts(step: np.ndarray, median: float) -> np.ndarray | None:
    """How many sample intervals each time step spans, where every step is within
    ``_JITTER_FRACTION`` of a whole number of the median interval (a fixed-rate logger that
    lost rows: their count is the step less one); None where some step is not (an irregular
    time base: then the row number is the sample number)."""
    k = np.rint(step / median)
    if k.size == 0 or k.min() < 1 or (np.abs(step - k * median) > _JITTER_FRACTION * median).any():
        return None
    return k.astype(np.int64)


def build_samples(
    src: SourceTable, mp: ImportMap, t_ns: np.ndarray
) -> tuple[np.ndarray, dict[str, int], np.ndarray | None]:
    """The sample block (SAMPLE_DTYPE), NaN counts per mapped channel, temperature [K]."""
    n = src.n
    block = empty_samples(n)
    block["daq_time_ns"] = t_ns
    block["seq"] = np.arange(n, dtype=np.uint64).astype(np.uint32)
    nan_counts: dict[str, int] = {}
    temperature = None
    for name, ch in mp.channels.items():
        raw = src.columns[ch.column]
        if ch.unit is None:  # a valve: 1 = open or energised
            finite = np.isfinite(raw)
            if not finite.all():
                i = int(np.argmax(~finite))
                raise SourceDataError(
                    f"{name} column {ch.column!r}: no state at {src.row_name(i)}",
                    file=src.path,
                    hint="a valve state must be 0 or 1 on every row",
                )
            on = raw != 0
            # open -> coil: valve 1 is normally open (open = de-energised), valve 2 normally closed
            coil = ~on if ch.states == "open" and name == "valve1" else on
            block[name] = coil.astype(np.uint8)
            continue
        si = (raw * ch.scale + ch.offset) * ch.unit.factor + ch.unit.offset
        nan_counts[name] = int(np.count_nonzero(~np.isfinite(si)))
        if name == "temperature":
            temperature = si
        else:
            block[name] = si
    if mp.cvv_current_A is not None:
        block["cvv_current"] = mp.cvv_current_A
    if mp.accumulators is not None:
        open1, open2 = ACCUMULATORS[mp.accumulators]
        block["valve1"] = 0 if open1 else 1
        block["valve2"] = 1 if open2 else 0
    return block, nan_counts, temperature


def _temperature_records(t_ns: np.ndarray, temp: np.ndarray, rate: float) -> list[dict[str, Any]]:
    """Means of temperature over windows of ``TEMPERATURE_WINDOW_S`` [K]."""
    per = max(1, round(TEMPERATURE_WINDOW_S * rate))
    n = temp.size
    starts = np.arange(0, n, per)
    ok = np.isfinite(temp)
    sums = np.add.reduceat(np.where(ok, temp, 0.0), starts)
    counts = np.add.reduceat(ok.astype(np.int64), starts)
    out = []
    for s, total, k in zip(starts, sums, counts, strict=True):
        if k:
            out.append(
                {
                    "daq_time_ns": int(t_ns[s]),
                    "window_s": per / rate,
                    "samples": int(k),
                    "temperature_K": float(total / k),
                }
            )
    return out


def _rig_records(
    rig: RigConfig, mp: ImportMap, rate: float, present: list[str]
) -> dict[str, dict[str, str]]:
    """rig / calibration / model records: the rig file's constants, the source's rate and
    channels."""
    rig_record = rig.metadata()
    rig_record["rig_file_daq_rate_Hz"] = rig_record["daq_rate_Hz"]
    rig_record["daq_rate_Hz"] = f"{rate:.9g}"
    rig_record["sensors_present"] = ",".join(present)
    calibration: dict[str, str] = {}
    for name, s in rig.sensors.items():
        prefix = f"{name}."
        if name not in present:  # no filter to compensate, no range to clip at
            calibration[prefix + "present"] = "false"
            continue
        calibration |= {
            prefix + "present": "true",
            prefix + "unit": s.unit,
            prefix + "range_min": f"{s.range_min:g}",
            prefix + "range_max": f"{s.range_max:g}",
            prefix + "filter_Hz": f"{s.filter_hz:g}",
            prefix + "filter_order": str(s.filter_order),
            prefix + "source": f"rig file {rig.source_path}",
        }
    return {
        "rig": rig_record,
        "calibration": calibration,
        "model_nominal": rig.model_record(),
    }


def import_run(
    source: str | Path,
    map_path: str | Path,
    rig_path: str | Path,
    out: str | Path,
) -> ImportReport:
    """Import ``source`` as ``map_path`` says, with the rig file's constants, into ``out``."""
    source, out = Path(source), Path(out)
    mp = load_map(map_path)
    rig = load_rig(rig_path)
    if out.exists():
        raise RecordingError(
            "file exists; refusing to overwrite a run",
            file=out,
            hint="choose another --out or remove the file",
        )
    if not out.parent.is_dir():
        raise RecordingError("the folder for --out does not exist", file=out.parent)
    src = read_source(source, mp)
    if src.n < 2:
        raise SourceDataError("fewer than two rows of data", file=source, value=src.n)
    t_ns, first_time = _time_ns(src, mp)
    block, nan_counts, temperature = build_samples(src, mp, t_ns)
    step = np.diff(t_ns)
    median = float(np.median(step))
    rate = _NS_PER_S / median
    counts = sample_counts(step, median)
    notes = []
    if counts is not None:
        block["seq"] = np.concatenate([[0], np.cumsum(counts)]).astype(np.uint64).astype(np.uint32)
        lost = int(np.sum(counts - 1))
        if lost:
            notes.append(
                f"{lost} rows missing in {int(np.count_nonzero(counts > 1))} gap(s): the time "
                f"steps there are whole multiples of the median interval {median * 1e-6:.6g} "
                "ms, so the samples are numbered as the logger's counter would have them and "
                "the analysis counts the missing ones as lost samples"
            )
        step = step / counts  # a gap of whole intervals is no irregular interval
    irregular = int(np.count_nonzero(np.abs(step - median) > _JITTER_FRACTION * median))
    if irregular:
        notes.append(
            f"{irregular} sample intervals differ from the median {median * 1e-6:.6g} ms by more "
            "than 25 %: the analysis treats them as breaks"
            + (
                f"; if the logger samples at a fixed rate and only its time stamps jitter, map "
                f"[time] rate_Hz = {rate:.6g} instead of the time column"
                if irregular > 0.01 * step.size
                else ""
            )
        )
    present = [name for name in mp.channels if name in rig.sensors]
    missing = [name for name in rig.sensors if name not in mp.channels]
    valves, current = _condition_flags(mp)

    records = _rig_records(rig, mp, rate, present)
    conventions = dict(SIGN_CONVENTIONS)
    conventions["time"] = (
        "log_time = time of the source row from the first row [ns]; publish_time = log_time "
        "(an imported run has no host clock)"
    )
    import_record = {
        "source": str(source),
        "source_name": source.name,
        "source_sha256": _sha256(source),
        "source_format": src.format,
        "source_rows": str(src.n),
        "source_first_time": first_time,
        "map": str(mp.path),
        "map_sha256": mp.sha256,
        "rig_file": rig.source_path,
        "rig_sha256": rig.sha256,
        "time": mp.time.describe(),
        "valves": valves,
        "cvv_current": current,
        "channels_missing": ",".join(missing),
        "piston_area_m2": f"rig file {rig.source_path} ([model] piston diameter)",
        "filters_and_ranges": f"rig file {rig.source_path} ([sensors])",
        "model_parameters": f"rig file {rig.source_path} ([model])",
        "imported_utc": datetime.now(UTC).isoformat(timespec="seconds"),
        **{f"channel.{name}": ch.describe() for name, ch in mp.channels.items()},
        **{f"nan.{name}": str(k) for name, k in nan_counts.items() if k},
        **{f"source.{k}": v for k, v in src.facts.items()},
    }
    if notes:
        import_record["notes"] = " | ".join(notes)
    import numpy
    import pandas
    import scipy

    records |= {
        "software": {
            "rigctl": __version__,
            "python": platform.python_version(),
            "numpy": numpy.__version__,
            "scipy": scipy.__version__,
            "pandas": pandas.__version__,
            "platform": platform.platform(),
        },
        "conventions": conventions,
        "run": {
            "started_utc": first_time if mp.time.iso8601 else "",
            "backend": "import",
            "seed": "",
            "daq_rate_Hz": f"{rate:.9g}",
            "duration_s": f"{t_ns[-1] * 1e-9:.9g}",
        },
        "import": import_record,
    }

    part = out.with_name(f".{out.name}.{os.getpid()}.part")
    try:
        # an ISO 8601 time column says when the run was recorded: log times on that clock;
        # other time bases say nothing of the date, and the log time stays the DAQ time
        utc = int(pandas.Timestamp(first_time).value) if mp.time.iso8601 else None
        with RunWriter(part, overwrite=True, utc_clock=utc) as writer:
            for name, data in records.items():
                writer.add_metadata(name, data)
            writer.add_attachment(mp.path.name, mp.text.encode(), "application/toml")
            writer.add_attachment(
                Path(rig.source_path).name or "rig.toml",
                rig.source_text.encode(),
                "application/toml",
            )
            conditions = (
                [] if temperature is None else _temperature_records(t_ns, temperature, rate)
            )
            for i in range(0, src.n, BLOCK_SAMPLES):
                part_block = block[i : i + BLOCK_SAMPLES]
                writer.write_samples(part_block, part_block["daq_time_ns"])
                # each block's conditions after its samples: the file stays in time order
                end = int(part_block["daq_time_ns"][-1])
                while conditions and conditions[0]["daq_time_ns"] <= end:
                    writer.write_condition(conditions.pop(0))
        os.replace(part, out)
    except BaseException:
        part.unlink(missing_ok=True)
        raise
    return ImportReport(
        out=out,
        source=source,
        format=src.format,
        samples=src.n,
        duration_s=t_ns[-1] * 1e-9,
        rate_hz=rate,
        channels={name: ch.describe() for name, ch in mp.channels.items()},
        missing_channels=missing,
        nan_counts=nan_counts,
        notes=notes + ([] if math.isfinite(rate) else ["rate unknown"]),
    )

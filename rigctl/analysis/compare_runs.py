"""Several analysed runs side by side (``rigctl compare``): the same characteristics, and their
differences against the first run (the reference, e.g. "before" a change).

Each run has a short key (``A`` for the reference, ``B``, ``C``, ...) used in every column name,
figure legend and terminal header, and a label: ``--label`` as given, or the procedure name and
the UTC start from the file's ``procedure`` and ``run`` records, or the file name when the file
records neither. ``compare_runs.csv`` is the legend (key, label, where the label came from,
file, procedure, start, rig).

F–V points are matched by direction, CVV current (to 10 mA), accumulator selection and velocity
(within ``VELOCITY_MATCH_REL`` of each other, the nominal velocity when recorded); spring bins by
accumulator selection, direction, stroke speed and displacement bin (a gas spring stroked at
another speed gives another curve: slow strokes are near isothermal, fast ones stiffer by up to
γ = 1.4, a difference a change of charge would also make, so bins of different speeds are
never differenced and ``spring_warnings`` says the runs' spring curves are not comparable);
blow-off and friction by their keys. A
point of one run with no partner in another is listed with an empty partner, not dropped.
Repeated strokes at one condition are averaged: the mean of the k points, its standard
uncertainty u = sqrt(sum u_i²) / k from each point's standard error (the within-region noise;
stroke-to-stroke scatter is not in it) and the samples used, summed. A difference d = F_X - F_A
carries u_d = sqrt(u_A² + u_X²) (GUM, uncorrelated inputs) and d / u_d (``diff_z[X]``).

Every value carries its status (``status[X]``: the analysis' own, ``dynamic_status`` for
dynamic friction; the status of repeated strokes averaged into one value is "ok" only when
every one of them is) and every difference one (``diff_status[X]``): "ok" when both values are
there and ok; "not ok: …" naming the side that is not, with its status, when either is not:
such a difference is not a significant difference whatever its size in u_d (a value that rests
on too few regions, say, has a ± that does not hold what it may be off by); "no difference: …"
when a side has no value (its status says why) or no row at that condition. Only an "ok"
difference beyond ``SIGNIFICANT_SIGMAS`` of its u_d is significant.

The runs' rigs are compared by the ``rig`` record's ``name`` and ``sha256`` (the rig file's
hash): runs of different rigs, or of one rig name with different rig files, give a warning; a
file that records neither cannot be placed, and the warning says so.
"""

from __future__ import annotations

import datetime as _dt
import html
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from rigctl.analysis.characteristics import KNEE_COVERAGE
from rigctl.analysis.findings import iter_rows
from rigctl.analysis.report import (
    embed,
    findings_html,
    html_table,
    page_html,
    section,
    write_tables,
)
from rigctl.errors import AnalysisError

#: two F–V points are "the same velocity" within this fraction
VELOCITY_MATCH_REL = 0.05
#: spring forces are compared in displacement bins of this width [m]
SPRING_BIN_M = 2e-3
#: a label given with --label is at most this long (it heads legends and tables)
MAX_LABEL_CHARS = 60
#: a difference of two ok values is significant beyond this many of its standard uncertainties
#: (for normal errors about 0.3 % of the differences of two runs of one strut pass it by chance)
SIGNIFICANT_SIGMAS = 3.0
#: the status of a value whose table has no status for it (nothing earned its "ok")
NO_STATUS = "no status recorded"
#: the status of a value, or of a difference, that is good to use
OK = "ok"


@dataclass(frozen=True)
class RunInfo:
    """One compared run: its key in column names and legends, its label, and what its file says
    about where it was recorded."""

    key: str
    label: str
    #: "--label", "procedure + start (file metadata)" or "file name (...)"
    label_source: str
    file: str
    procedure: str | None
    started_utc: str | None
    rig_name: str | None
    rig_sha256: str | None
    #: the file's whole rig record (its items, sorted); empty without one
    rig_record: tuple[tuple[str, str], ...] = ()

    @property
    def legend(self) -> str:
        """``A: label`` as in the figures' legends."""
        return f"{self.key}: {self.label}"


def run_key(i: int) -> str:
    """The key of the ``i``-th run (from 0): A … Z, then AA, AB, … (as spreadsheet columns)."""
    key = ""
    i += 1
    while i:
        i, r = divmod(i - 1, 26)
        key = chr(ord("A") + r) + key
    return key


def _record(metadata: dict[str, dict[str, str]], record: str, field: str) -> str | None:
    value = (metadata.get(record) or {}).get(field, "").strip()
    return value or None


def _start_text(started_utc: str) -> str:
    """``2026-12-16T19:01:20+00:00`` as ``2026-12-16 19:01:20 UTC`` (as written when it does
    not parse)."""
    try:
        t = _dt.datetime.fromisoformat(started_utc)
    except ValueError:
        return started_utc
    if t.tzinfo is not None:
        t = t.astimezone(_dt.UTC)
    return t.strftime("%Y-%m-%d %H:%M:%S") + (" UTC" if t.tzinfo is not None else "")


def check_labels(labels: Sequence[str] | None, n_runs: int) -> list[str] | None:
    """``--label`` values, once per run, distinct and not empty; None when none was given."""
    if not labels:
        return None
    if len(labels) != n_runs:
        raise AnalysisError(
            f"given {len(labels)} time(s) for {n_runs} runs",
            field="--label",
            value=len(labels),
            allowed=f"once per run, in the order of the runs ({n_runs} times), or not at all",
        )
    clean = [lab.strip() for lab in labels]
    for lab in clean:
        if not lab or len(lab) > MAX_LABEL_CHARS or not lab.isprintable():
            raise AnalysisError(
                "a label must be printable text",
                field="--label",
                value=lab,
                allowed=f"1 to {MAX_LABEL_CHARS} printable characters",
            )
    seen = {lab for lab in clean if clean.count(lab) > 1}
    if seen:
        raise AnalysisError(
            "two runs with one label cannot be told apart",
            field="--label",
            value=sorted(seen)[0],
            allowed="a different label per run",
        )
    return clean


def run_infos(
    analyses: Sequence[Any], files: Sequence[str | Path], labels: Sequence[str] | None = None
) -> list[RunInfo]:
    """The key, label and rig identity of each run (``labels``: ``check_labels``'s)."""
    out = []
    for i, (an, file) in enumerate(zip(analyses, files, strict=True)):
        meta = an.metadata
        procedure = _record(meta, "procedure", "name")
        started = _record(meta, "run", "started_utc")
        if labels is not None:
            label, source = labels[i], "--label"
        elif procedure and started:
            label = f"{procedure} {_start_text(started)}"
            source = "procedure + start (file metadata)"
        else:
            lacks = " and ".join(
                w for w, v in (("procedure name", procedure), ("start time", started)) if not v
            )
            label, source = Path(file).stem, f"file name (the file records no {lacks})"
        out.append(
            RunInfo(
                run_key(i),
                label,
                source,
                str(file),
                procedure,
                started,
                _record(meta, "rig", "name"),
                _record(meta, "rig", "sha256"),
                tuple(sorted((str(k), str(v)) for k, v in (meta.get("rig") or {}).items())),
            )
        )
    # two derived labels alike (one file given twice, two runs started in one second)
    labs = [r.label for r in out]
    return [
        r if labs.count(r.label) == 1 else replace(r, label=f"{r.label} ({r.key})") for r in out
    ]


def legend_table(infos: Sequence[RunInfo]) -> pd.DataFrame:
    """``compare_runs.csv``: which run each key stands for."""
    return pd.DataFrame(
        [
            {
                "key": r.key,
                "label": r.label,
                "label_source": r.label_source,
                "reference": i == 0,
                "file": r.file,
                "procedure": r.procedure or "(not recorded)",
                "started_utc": r.started_utc or "(not recorded)",
                "rig_name": r.rig_name or "(not recorded)",
                "rig_sha256": r.rig_sha256 or "(not recorded)",
            }
            for i, r in enumerate(infos)
        ]
    )


def _short_hash(sha: str | None) -> str:
    return f"sha256 {sha[:12]}…" if sha else "no sha256"


def rig_warnings(infos: Sequence[RunInfo]) -> list[str]:
    """Why the runs may not be comparable as recorded on one rig: runs of different rig names
    or rig files (``rig`` record ``name``/``sha256``), and runs whose file does not say (unless
    every run's whole rig record is the same: one rig as recorded, whether or not a hash of its
    file is among it)."""
    out = []
    records = {r.rig_record for r in infos}
    same_record = len(records) == 1 and bool(next(iter(records)))
    unknown = [r for r in infos if not (r.rig_name and r.rig_sha256) and not same_record]
    for r in unknown:
        lacks = " or ".join(
            w for w, v in (("rig name", r.rig_name), ("rig file hash", r.rig_sha256)) if not v
        )
        out.append(
            f"cannot tell whether run {r.key} ({Path(r.file).name}) comes from the same rig as "
            f"the others: its file records no {lacks} (metadata 'rig')"
        )
    groups: dict[tuple[str, str], list[str]] = {}
    for r in infos:
        if r.rig_name and r.rig_sha256:
            groups.setdefault((r.rig_name, r.rig_sha256), []).append(r.key)
    if len(groups) > 1:
        names = {name for name, _ in groups}
        what = "different rig files of the rig" if len(names) == 1 else "different rigs"
        parts = "; ".join(
            f"{', '.join(keys)}: '{name}' ({_short_hash(sha)})"
            for (name, sha), keys in groups.items()
        )
        hint = (
            " (calibration, limits, sensors or model may differ between them)"
            if len(names) == 1
            else ""
        )
        out.append(f"the runs come from {what}{hint}: {parts}")
    return out


def constant_warnings(analyses: Sequence[Any], infos: Sequence[RunInfo]) -> list[str]:
    """Why the runs' forces may not be on one scale: runs whose piston areas differ (every
    force from a pressure is that area times a pressure, so the differences of the forces are
    partly the areas')."""
    areas = [(r.key, an.piston_area_m2, an.constants.source_of("piston_area")) for an, r in
             zip(analyses, infos, strict=True)]  # fmt: skip
    first = areas[0][1]
    if all(math.isclose(a, first, rel_tol=1e-6) for _, a, _ in areas):
        return []
    parts = "; ".join(f"{key}: {a * 1e6:.1f} mm² ({source})" for key, a, source in areas)
    return [
        f"the runs' piston areas differ ({parts}): their forces from the pressures are on "
        "different scales, and their differences are partly the areas'. Check that the runs "
        "are of the struts their rig records say"
    ]


#: runs whose oil temperatures over their F–V points differ by more than this [K] are said not
#: to be at one condition (a damper's force falls by a few tenths of a per cent per kelvin
#: as the oil thins: 5 K is a per cent or two)
TEMPERATURE_TOLERANCE_K = 5.0


def temperature_warnings(analyses: Sequence[Any], infos: Sequence[RunInfo]) -> list[str]:
    """Why the runs' F–V points may not be at one oil temperature: their median temperatures
    (``fv.temperature_K``, from each run's temperature channel) differ by more than
    ``TEMPERATURE_TOLERANCE_K``, or some runs have a temperature channel and others not."""
    temps = []
    for an, info in zip(analyses, infos, strict=True):
        fv = an.fv
        values = (
            pd.to_numeric(fv["temperature_K"], errors="coerce").dropna()
            if len(fv) and "temperature_K" in fv.columns
            else pd.Series(dtype=float)
        )
        temps.append((info.key, float(values.median()) if len(values) else math.nan))
    known = [(k, t) for k, t in temps if math.isfinite(t)]
    if not known:
        return []
    unknown = [k for k, t in temps if not math.isfinite(t)]
    out = []
    if unknown:
        out.append(
            f"run(s) {', '.join(unknown)} have no oil temperature (no temperature channel), "
            f"the others do: whether their F–V points are at one temperature is not known"
        )
    values = [t for _, t in known]
    if max(values) - min(values) > TEMPERATURE_TOLERANCE_K:
        parts = "; ".join(f"{k}: {t - 273.15:.1f} °C" for k, t in known)
        out.append(
            f"the runs' oil temperatures differ ({parts}, the median over their F–V points), "
            f"by more than {TEMPERATURE_TOLERANCE_K:g} K: a damper's force falls as the oil "
            "warms, so their F–V differences are partly the temperature's"
        )
    return out


def _spring_speeds(an: Any) -> dict[str, list[float]]:
    """accumulators -> the stroke speeds [m/s] of a run's spring table (sorted)."""
    sp = an.spring
    if not len(sp) or "speed_m_s" not in sp.columns:
        return {}
    out: dict[str, list[float]] = {}
    for accs, g in sp.groupby("accumulators", sort=True):
        speeds = pd.to_numeric(g["speed_m_s"], errors="coerce").dropna()
        out[str(accs)] = sorted(set(speeds.round(9).tolist()))
    return out


def _mm_s(speeds: Sequence[float]) -> str:
    return ", ".join(f"{v * 1e3:g}" for v in speeds) + " mm/s"


def spring_warnings(analyses: Sequence[Any], infos: Sequence[RunInfo]) -> list[str]:
    """Why the runs' spring curves are not comparable: an accumulator selection whose spring
    strokes were at speeds in one run that the reference run has not (the gas' heat exchange
    makes the curve depend on the speed; those bins are not differenced)."""
    out = []
    ref = _spring_speeds(analyses[0])
    for an, info in zip(analyses[1:], infos[1:], strict=True):
        other = _spring_speeds(an)
        for accs in sorted(set(ref) & set(other)):
            a, b = ref[accs], other[accs]
            if a == b:
                continue
            common = sorted(set(a) & set(b))
            tail = (
                f"only the bins at {_mm_s(common)} are differenced"
                if common
                else "no spring bin is differenced"
            )
            out.append(
                f"spring curves not comparable: accumulators {accs} stroked at {_mm_s(a)} in "
                f"run {infos[0].key}, {_mm_s(b)} in run {info.key}; a gas spring's force "
                "depends on the stroke speed (heat exchange: slow strokes near isothermal, fast "
                f"ones up to 1.4 times stiffer), so a difference there is not a change of charge; "
                f"{tail}"
            )
    return out


def _joint_status(statuses: pd.Series) -> str:
    """The status of one condition's value from its rows' (repeated strokes averaged into one):
    "ok" when every row is, else their distinct reasons, joined."""
    texts = [s if isinstance(s, str) else NO_STATUS for s in statuses]
    bad = list(dict.fromkeys(s for s in texts if s != OK))
    return "; ".join(bad) if bad else OK


def _statuses(table: pd.DataFrame, column: str) -> pd.Series:
    """``table``'s status column as text (``NO_STATUS`` where it has none)."""
    if column not in table.columns:
        return pd.Series(NO_STATUS, index=table.index, dtype=object)
    return table[column].where(table[column].notna(), NO_STATUS).astype(str)


def difference_status(
    key_a: str, value_a: float, status_a: Any, key_x: str, value_x: float, status_x: Any
) -> str:
    """The status of the difference X − A of two runs' values (module docstring): ``status_*``
    the values' statuses, not text (NaN) where the run has no row at that condition."""

    def side(key: str, value: float, status: Any) -> tuple[str, str]:
        if not isinstance(status, str):
            return "missing", f"run {key} has no row at this condition"
        if not math.isfinite(float(value)):
            return "missing", f"run {key} has no value ({status})"
        if status != OK:
            return "not ok", f"run {key} is not ok ({status})"
        return OK, ""

    sides = [side(key_a, value_a, status_a), side(key_x, value_x, status_x)]
    missing = [text for kind, text in sides if kind == "missing"]
    if missing:
        return "no difference: " + "; ".join(missing)
    not_ok = [text for kind, text in sides if kind == "not ok"]
    if not_ok:
        return "not ok: " + "; ".join(not_ok) + ": not a significant difference, whatever its size"
    return OK


def _z(diff: Any, u: Any) -> Any:
    """diff / u, NaN where u is not a positive number."""
    d, uu = np.asarray(diff, dtype=float), np.asarray(u, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(uu > 0, d / uu, np.nan)


def _fv_key(fv: pd.DataFrame) -> pd.DataFrame:
    v = fv["nominal_velocity_m_s"].where(
        np.isfinite(fv["nominal_velocity_m_s"]), fv["velocity_m_s"]
    )
    out = pd.DataFrame(
        {
            "direction": fv["direction"],
            "cvv_current_A": fv["cvv_current_A"].round(2),
            "accumulators": fv["accumulators"],
            "velocity_key_m_s": v,
            "velocity_m_s": fv["velocity_m_s"],
            "force_N": fv["force_N"],
            "force_var": fv["force_se_N"].astype(float) ** 2,
            "n_used": fv["n_used"],
            "status": _statuses(fv, "status"),
        }
    )
    # repeated strokes at one condition: their mean, u = sqrt(sum u_i^2) / k
    g = (
        out.groupby(["direction", "cvv_current_A", "accumulators", "velocity_key_m_s"])
        .agg(
            velocity_m_s=("velocity_m_s", "mean"),
            force_N=("force_N", "mean"),
            force_var=("force_var", "sum"),
            n_used=("n_used", "sum"),
            k=("force_N", "size"),
            status=("status", _joint_status),
        )
        .reset_index()
    )
    g["force_u_N"] = np.sqrt(g["force_var"]) / g["k"]
    return g.drop(columns=["force_var"])


def fv_differences(analyses: Sequence[Any], keys: Sequence[str]) -> pd.DataFrame:
    """One row per F–V condition of the reference run (first) and of the others' unmatched ones:
    per run X its force ``force_N[X]``, standard uncertainty ``force_u_N[X]``, samples used
    ``n[X]`` and status ``status[X]``; per run X after the first its difference to the
    reference ``diff_N[X]``, the difference's uncertainty ``diff_u_N[X]``, ``diff_z[X]`` =
    diff / u, its status ``diff_status[X]`` (``difference_status``) and ``diff_pct[X]`` =
    100·(F_X - F_A)/F_A (+5 %: 5 % more force than A in that direction, compression or
    rebound)."""
    tables = [_fv_key(an.fv) for an in analyses]
    ref = tables[0]
    rows = []
    used: list[set[int]] = [set() for _ in analyses]

    def point(row: dict[str, Any], key: str, r: Any | None) -> None:
        row[f"force_N[{key}]"] = r.force_N if r is not None else math.nan
        row[f"force_u_N[{key}]"] = r.force_u_N if r is not None else math.nan
        row[f"n[{key}]"] = int(r.n_used) if r is not None else 0
        row[f"status[{key}]"] = r.status if r is not None else math.nan

    for i, r in enumerate(iter_rows(ref)):
        row: dict[str, Any] = {
            "direction": r.direction,
            "cvv_current_A": r.cvv_current_A,
            "accumulators": r.accumulators,
            "velocity_m_s": r.velocity_m_s,
        }
        point(row, keys[0], r)
        used[0].add(i)
        for k in range(1, len(analyses)):
            j = _match(tables[k], r, used[k])
            other = next(iter_rows(tables[k].iloc[[j]])) if j is not None else None
            point(row, keys[k], other)
            f = row[f"force_N[{keys[k]}]"]
            row[f"diff_N[{keys[k]}]"] = f - r.force_N
            row[f"diff_u_N[{keys[k]}]"] = math.hypot(r.force_u_N, row[f"force_u_N[{keys[k]}]"])
            row[f"diff_z[{keys[k]}]"] = float(
                _z(row[f"diff_N[{keys[k]}]"], row[f"diff_u_N[{keys[k]}]"])
            )
            row[f"diff_status[{keys[k]}]"] = difference_status(
                keys[0], r.force_N, r.status, keys[k], f, row[f"status[{keys[k]}]"]
            )
            row[f"diff_pct[{keys[k]}]"] = (
                100.0 * (f - r.force_N) / r.force_N if r.force_N else math.nan
            )
        rows.append(row)
    for k in range(1, len(analyses)):
        for j, r in enumerate(iter_rows(tables[k])):
            if j in used[k]:
                continue
            row = {
                "direction": r.direction,
                "cvv_current_A": r.cvv_current_A,
                "accumulators": r.accumulators,
                "velocity_m_s": r.velocity_m_s,
            }
            for m in range(len(analyses)):
                point(row, keys[m], r if m == k else None)
            rows.append(row)
    return _order_columns(pd.DataFrame(rows), keys, 4)


def _order_columns(df: pd.DataFrame, keys: Sequence[str], n_fixed: int) -> pd.DataFrame:
    """The key columns, then every run's values, then the differences, run by run."""
    fixed = list(df.columns[:n_fixed])
    values = [c for k in keys for c in df.columns if c.endswith(f"[{k}]") and "diff" not in c]
    diffs = [c for k in keys[1:] for c in df.columns if c.endswith(f"[{k}]") and "diff" in c]
    return df.reindex(columns=fixed + values + diffs)


def _match(table: pd.DataFrame, r: Any, used: set[int]) -> int | None:
    """Position of the unused row of ``table`` at r's condition and nearest velocity (within
    VELOCITY_MATCH_REL), or None."""
    same = (
        (table["direction"] == r.direction).to_numpy()
        & (table["cvv_current_A"] == r.cvv_current_A).to_numpy()
        & (table["accumulators"] == r.accumulators).to_numpy()
    )
    key = table["velocity_key_m_s"].to_numpy(dtype=float)
    rel = np.abs(key - r.velocity_key_m_s) / max(abs(r.velocity_key_m_s), 1e-9)
    ok = same & (rel <= VELOCITY_MATCH_REL)
    ok[list(used)] = False
    if not ok.any():
        return None
    j = int(np.argmin(np.where(ok, rel, np.inf)))
    used.add(j)
    return j


def keyed_differences(
    tables: Sequence[pd.DataFrame],
    keys: Sequence[str],
    by: list[str],
    value: str,
    u: str | None = None,
    n: str | None = None,
    status: str | None = None,
) -> pd.DataFrame:
    """Outer join of ``value`` by the columns ``by`` over the runs: ``value[X]`` (the mean of
    the rows at one key), with its uncertainty ``u[X]`` (column ``u``, as for F–V points; NaN
    where no row states one), count ``n[X]`` (column ``n``, summed) and status ``status[X]``
    (column ``status``, ``_joint_status`` of the rows; ``NO_STATUS`` in a table without it)
    where asked, and per run after the first ``diff[X]`` = X - A with ``diff_u[X]``,
    ``diff_z[X]`` = diff / diff_u and, with ``status``, ``diff_status[X]``
    (``difference_status``)."""
    merged: Any = None
    for t, key in zip(tables, keys, strict=True):
        cols = (
            [f"{value}[{key}]"]
            + ([f"u[{key}]"] if u else [])
            + ([f"n[{key}]"] if n else [])
            + ([f"status[{key}]"] if status else [])
        )
        if len(t) == 0 or value not in t.columns:
            part = pd.DataFrame(columns=[*by, *cols])
        else:
            part = t[by].copy()
            for k in by:
                if part[k].dtype.kind == "f":
                    part[k] = part[k].round(4)
            part["_v"] = t[value].astype(float)
            part["_var"] = t[u].astype(float) ** 2 if u and u in t.columns else math.nan
            part["_n"] = t[n] if n and n in t.columns else 0
            part["_s"] = _statuses(t, status) if status else NO_STATUS
            # a sum of no variance is none (NaN), not 0: a value without an uncertainty (a
            # blow-off without a knee) must not read as exact
            g = part.groupby(by, as_index=False, dropna=False).agg(
                _v=("_v", "mean"),
                _var=("_var", lambda x: x.sum(min_count=1)),
                _k=("_v", "size"),
                _n=("_n", "sum"),
                _s=("_s", _joint_status),
            )
            g = g.rename(columns={"_v": f"{value}[{key}]"})
            if u:
                g[f"u[{key}]"] = np.sqrt(g["_var"]) / g["_k"]
            if n:
                g[f"n[{key}]"] = g["_n"]
            if status:
                g[f"status[{key}]"] = g["_s"]
            part = g[[*by, *cols]]
        merged = part if merged is None else merged.merge(part, on=by, how="outer")
    assert merged is not None
    ref = f"{value}[{keys[0]}]"
    for key in keys[1:]:
        # as floats: a table no run has rows in is all object columns
        merged[f"diff[{key}]"] = merged[f"{value}[{key}]"].astype(float) - merged[ref].astype(float)
        if u:
            merged[f"diff_u[{key}]"] = np.hypot(
                merged[f"u[{keys[0]}]"].astype(float), merged[f"u[{key}]"].astype(float)
            )
            merged[f"diff_z[{key}]"] = _z(merged[f"diff[{key}]"], merged[f"diff_u[{key}]"])
        if status:
            merged[f"diff_status[{key}]"] = [
                difference_status(keys[0], va, sa, key, vx, sx)
                for va, sa, vx, sx in zip(
                    merged[ref].astype(float),
                    merged[f"status[{keys[0]}]"],
                    merged[f"{value}[{key}]"].astype(float),
                    merged[f"status[{key}]"],
                    strict=True,
                )
            ]
    return _order_columns(merged, keys, len(by))


def _blowoff_u(t: pd.DataFrame) -> pd.DataFrame:
    """Blow-off with a standard uncertainty: the knee fit's own 95 % interval (the scatter;
    the F–V accuracy in the knee's whole interval is common to runs of one bench, see
    ``characteristics.fit_blowoff``), or the whole interval in a table without it, as half its
    width over the coverage factor it was built with (``characteristics.KNEE_COVERAGE``, 1.96:
    the other tables' u are standard uncertainties, and the 3σ bar is one bar for all)."""
    if len(t) == 0:
        return t
    for lo, hi in (
        ("blowoff_force_fit_ci_low_N", "blowoff_force_fit_ci_high_N"),
        ("blowoff_force_ci_low_N", "blowoff_force_ci_high_N"),
    ):
        if lo in t.columns and hi in t.columns:
            return t.assign(blowoff_force_u_N=(t[hi] - t[lo]) / 2.0 / KNEE_COVERAGE)
    return t


def compare_tables(analyses: Sequence[Any], keys: Sequence[str]) -> dict[str, pd.DataFrame]:
    if len(analyses) < 2:
        raise AnalysisError("compare needs at least two runs", value=len(analyses), allowed=">= 2")
    spring = []
    for an in analyses:
        sp = an.spring.copy()
        if len(sp):
            sp["bin_m"] = (sp["displacement_m"] / SPRING_BIN_M).round() * SPRING_BIN_M
        else:
            sp["bin_m"] = []
        if "speed_m_s" not in sp.columns:  # an analysis from before the speed was kept
            sp["speed_m_s"] = math.nan
        spring.append(sp)
    return {
        "compare_fv": fv_differences(analyses, keys),
        "compare_blowoff": keyed_differences(
            [_blowoff_u(an.blowoff) for an in analyses],
            keys,
            ["direction", "cvv_current_A", "accumulators"],
            "blowoff_force_N",
            u="blowoff_force_u_N",
            n="n_points",
            status="status",
        ),
        "compare_friction": keyed_differences(
            [an.friction_summary for an in analyses],
            keys,
            ["direction"],
            "dynamic_N",
            u="dynamic_se_N",
            n="dynamic_n_regions",
            status="dynamic_status",
        ),
        "compare_spring": keyed_differences(
            spring,
            keys,
            ["accumulators", "direction", "speed_m_s", "bin_m"],
            "spring_force_N",
            u="spring_force_se_N",
            n="n_used",
            status="status",
        ),
    }


def _legend_html(infos: Sequence[RunInfo]) -> str:
    rows = "".join(
        f'<tr><td class="t"><b>{html.escape(r.key)}</b>{" (reference)" if i == 0 else ""}</td>'
        f'<td class="t">{html.escape(r.label)}</td><td class="t">{html.escape(r.label_source)}'
        f'</td><td class="t wrap">{html.escape(r.file)}</td>'
        f'<td class="t">{html.escape(r.rig_name or "(not recorded)")}</td>'
        f'<td class="t">{html.escape(_short_hash(r.rig_sha256))}</td></tr>'
        for i, r in enumerate(infos)
    )
    return (
        '<div class="scroll"><table><tr><th>key</th><th>label</th><th>label from</th>'
        f"<th>file</th><th>rig</th><th>rig file</th></tr>{rows}</table></div>"
    )


def write_compare(
    analyses: Sequence[Any],
    infos: Sequence[RunInfo],
    out_dir: Path,
    fmt: str = "png",
    figures: bool = True,
) -> dict[str, Path]:
    """Tables (``compare_*.csv``, the legend ``compare_runs.csv``), overlay and difference
    figures and ``compare.html`` into ``out_dir``.

    ``figures=False``: the tables and the report without figures (the report's title says so).
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    keys = [r.key for r in infos]
    tables = compare_tables(analyses, keys)
    # each run's constants and their sources, side by side (the runs may differ in them)
    tables["compare_constants"] = pd.concat(
        [an.tables()["constants"].assign(run=key) for an, key in zip(analyses, keys, strict=True)],
        ignore_index=True,
    )
    tables["compare_runs"] = legend_table(infos)
    files = dict(write_tables(tables, out_dir))
    figs = _draw(analyses, infos, tables, out_dir, fmt) if figures else {}
    files.update({f"plot:{k}": v for k, v in figs.items()})
    rig = (
        rig_warnings(infos)
        + constant_warnings(analyses, infos)
        + temperature_warnings(analyses, infos)
    )
    springs = spring_warnings(analyses, infos)
    ref = infos[0]
    title = "Comparison of runs" + ("" if figures else " (figures left out)")
    head = [
        f"<h1>{title}</h1>",
        f'<p class="small">Reference: run {html.escape(ref.key)} ({html.escape(ref.label)}); '
        "every difference is that run's value less the reference's, ± its standard "
        "uncertainty. Column names carry the run's key, e.g. force_N[B]. SI units.</p>",
    ]
    if rig:
        items = "".join(f"<li>{html.escape(w)}</li>" for w in rig)
        head.append(f'<div class="warn"><b>Rigs</b><ul>{items}</ul></div>')
    else:
        head.append(
            f'<div class="ok">All {len(infos)} runs record one rig: '
            f"'{html.escape(ref.rig_name or '')}' ({html.escape(_short_hash(ref.rig_sha256))})."
            "</div>"
        )
    if springs:
        items = "".join(f"<li>{html.escape(w)}</li>" for w in springs)
        head.append(f'<div class="warn"><b>Spring</b><ul>{items}</ul></div>')
    sections = [
        section("runs", "Runs", _legend_html(infos)),
        section(
            "fv",
            "F–V points",
            '<p class="small">Overlay: one colour per CVV current, one marker per run, a panel '
            "per direction (and per accumulator selection). Differences: F_X − F_A at matching "
            "direction, current, accumulators and velocity (within "
            f"{VELOCITY_MATCH_REL:.0%}), error bars ± u_d.</p>",
            *(embed(figs[k]) for k in ("compare_fv", "compare_fv_diff") if k in figs),
            html_table(tables["compare_fv"]),
        ),
        section("blowoff", "Blow-off", html_table(tables["compare_blowoff"])),
        section("friction", "Dynamic friction", html_table(tables["compare_friction"])),
        section(
            "spring",
            "Spring",
            f'<p class="small">Spring force per {SPRING_BIN_M * 1e3:g} mm displacement bin '
            "and stroke speed (bins of different speeds are not differenced).</p>",
            *(embed(figs[k]) for k in ("compare_spring", "compare_spring_diff") if k in figs),
            html_table(tables["compare_spring"]),
        ),
    ]
    for an, r in zip(analyses, infos, strict=True):
        sections.append(
            section(
                f"run-{r.key}",
                f"Run {r.key}: findings and constants",
                f"<p>{html.escape(r.label)}</p>",
                findings_html(an.findings),
                html_table(an.tables()["constants"], title="where each constant came from"),
            )
        )
    path = out_dir / "compare.html"
    page_title = "rigctl compare" + ("" if figures else " (figures left out)")
    path.write_text(page_html(page_title, head, sections), encoding="utf-8")
    files["report"] = path
    return files


def _draw(
    analyses: Sequence[Any],
    infos: Sequence[RunInfo],
    tables: dict[str, pd.DataFrame],
    out_dir: Path,
    fmt: str,
) -> dict[str, Path]:
    """The overlay and difference figures of a comparison."""
    from rigctl.analysis.plots.analysis import (
        compare_fv,
        compare_fv_diff,
        compare_spring,
        compare_spring_diff,
    )

    return {
        "compare_fv": compare_fv(analyses, infos, out_dir / f"compare_fv.{fmt}"),
        "compare_fv_diff": compare_fv_diff(
            tables["compare_fv"], infos, out_dir / f"compare_fv_diff.{fmt}"
        ),
        "compare_spring": compare_spring(analyses, infos, out_dir / f"compare_spring.{fmt}"),
        "compare_spring_diff": compare_spring_diff(
            tables["compare_spring"], infos, out_dir / f"compare_spring_diff.{fmt}"
        ),
    }

"""Headline values across runs: each one over time, per rig, with the runs outside the spread.

Input: the characteristics dataset ``rigctl batch analyze`` writes (one long table, the
``characteristic`` column naming the analysis table a row came from). A *series* is one
headline value of one rig, followed over the runs by their start time (``started_utc``):

* force at each reference velocity, per direction, CVV current and accumulator selection
  (``headline_fv``: force_N ± force_u_N, the standard uncertainty carried through the
  interpolation);
* static and dynamic friction per direction (``friction_summary``: ± their standard errors);
* blow-off force per direction, CVV current and selection (``blowoff``: the knee force; its
  table gives a 95 % interval, taken here as ±1.96 standard uncertainties, u = half-width/1.96);
* spring rate per accumulator selection, stroke speed and direction (``spring_rate``: ± the
  fit's standard uncertainty; compression and rebound are fitted apart, the gas' thermal
  hysteresis makes them differ);
* each accumulator's gas pressure at rest at the charge position (``rest_pressure``, the
  charge pressure at the gas' rest temperature).

Every finite value is a point of its series, with its uncertainty, its sample count and its own
status: the status column of that value (``static_status`` for static friction,
``dynamic_status`` for dynamic friction, ``status`` for the other tables; a friction row's
``status`` joins both, and a dynamic value is not made "not ok" by its static neighbour or the
reverse). Only a value whose status is ``ok`` enters its series' median, spread, outlier flags
and trend (``ok`` True in ``trends.csv``): a value the analysis did not call ok (too few
regions, interpolated, uncertain, ...) is shown, marked not ok with its status, and never
judged nor used to judge the others. A dataset without a status column for a value (a
hand-made table) has nothing that earned the "ok": its values are not ok.

**Outside the spread** (the modified z-score of Iglewicz and Hoaglin, *How to Detect and Handle
Outliers*, ASQC 1993, with the point's own uncertainty added): over the n runs of a series with
median x̃ and median absolute deviation MAD,

    z_i = (x_i − x̃) / √((1.4826·MAD)² + u_i²),   flagged when |z_i| > Z_FLAG = 3.5

(1.4826·MAD estimates the standard deviation of normal scatter; u_i keeps a series of nearly
equal values from flagging a run by less than its own uncertainty). With n < MIN_RUNS the
series is "not enough runs to judge" and no run is flagged.

**Trend** (Theil–Sen: the median of the pairwise slopes, robust to the runs flagged above;
Sen 1968, scipy.stats.theilslopes, with its 95 % interval): the change over the runs' time
span is slope · span; rising or falling when n >= MIN_RUNS, the 95 % interval of the slope
excludes 0, and both that change and the range of the values exceed the 95 % half-width of
one run's value (1.96 · the median u: a drift smaller than what one run resolves is not called
a trend, nor a slope extrapolated from runs close together in time). A leaking accumulator
seal shows as a falling rest pressure. Rebound values are negative (the sign convention): for a
series of negative values the words say what the magnitude does ("rising in magnitude" for a
negative slope: a rebound friction going from -70 to -91 N), the slope columns keep the sign.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

#: a series needs at least this many runs with a value before any run is judged
MIN_RUNS = 5
#: a run is outside the spread when |z| exceeds this (Iglewicz and Hoaglin's 3.5)
Z_FLAG = 3.5
#: the standard deviation of normal scatter is 1.4826 MAD
MAD_TO_SIGMA = 1.4826
#: a 95 % interval is ±1.96 standard uncertainties
Z95 = 1.959964
_DAY_S = 86400.0

#: one row per run and series
POINT_COLUMNS = [
    "rig",
    "group",
    "series",
    "unit",
    "run_id",
    "file",
    "procedure",
    "started_utc",
    "value",
    "u",
    "n_samples",
    "run_status",
    "ok",
    "z",
    "flagged",
]
#: one row per series
SERIES_COLUMNS = [
    "rig",
    "group",
    "series",
    "unit",
    "n_runs",
    "n_not_ok",
    "median",
    "spread",
    "n_flagged",
    "flagged_runs",
    "judgement",
    "slope_per_day",
    "slope_low_per_day",
    "slope_high_per_day",
    "change_over_span",
    "span_days",
    "trend",
]


@dataclass(frozen=True)
class Group:
    """A headline value as the dataset holds it: which rows, which columns."""

    name: str
    characteristic: str
    value: str
    unit: str
    #: column -> its uncertainty, as a function of the rows
    uncertainty: Callable[[pd.DataFrame], pd.Series]
    count: str
    #: the columns that tell series apart, and how each reads in the series' name
    keys: tuple[tuple[str, str], ...]
    scale: float = 1.0
    #: the column holding this value's own status (a friction row holds two values, each with
    #: its status, and a ``status`` joining both); ``status`` when the table has no such column
    status: str = "status"


def _col(name: str, scale: float = 1.0) -> Callable[[pd.DataFrame], pd.Series]:
    def get(rows: pd.DataFrame) -> pd.Series:
        if name not in rows.columns:
            return pd.Series(np.nan, index=rows.index)
        return pd.to_numeric(rows[name], errors="coerce") * scale

    return get


def _half_ci(low: str, high: str) -> Callable[[pd.DataFrame], pd.Series]:
    def get(rows: pd.DataFrame) -> pd.Series:
        lo, hi = _col(low)(rows), _col(high)(rows)
        return (hi - lo).abs() / 2.0 / Z95

    return get


_DIR = ("direction", "{}")
_CUR = ("cvv_current_A", "{:g} A")
_ACC = ("accumulators", "accumulators {}")

GROUPS: tuple[Group, ...] = (
    Group(
        "force at reference velocity",
        "headline_fv",
        "force_N",
        "N",
        _col("force_u_N"),
        "n_samples",
        (("reference_velocity_m_s", "{:g} m/s"), _DIR, _CUR, _ACC),
    ),
    Group(
        "static friction",
        "friction_summary",
        "static_N",
        "N",
        _col("static_se_N"),
        "static_n_breakaways",
        (_DIR,),
        status="static_status",
    ),
    Group(
        "dynamic friction",
        "friction_summary",
        "dynamic_N",
        "N",
        _col("dynamic_se_N"),
        "dynamic_n_regions",
        (_DIR,),
        status="dynamic_status",
    ),
    Group(
        "blow-off force",
        "blowoff",
        "blowoff_force_N",
        "N",
        _half_ci("blowoff_force_fit_ci_low_N", "blowoff_force_fit_ci_high_N"),
        "n_points",
        (_DIR, _CUR, _ACC),
    ),
    Group(
        "spring rate",
        "spring_rate",
        "rate_N_mm",
        "N/mm",
        _col("rate_u_N_mm"),
        "n_samples",
        # one series per stroke speed: a gas spring stroked faster is stiffer (heat exchange),
        # so rates at different speeds are not one characteristic (a dataset written before
        # the speed was kept has no such column: one series per selection, as then); and per
        # direction: between isothermal and adiabatic the compression branch is stiffer or
        # softer than the rebound one (thermal hysteresis), each its own characteristic
        (_ACC, ("speed_m_s", "{:g} m/s"), _DIR),
    ),
    Group(
        "gas pressure at rest (charge position)",
        "rest_pressure",
        "pressure_Pa",
        "MPa",
        _col("pressure_u_Pa", 1e-6),
        "n_samples",
        (("accumulator", "accumulator {}"),),
        scale=1e-6,
    ),
)


def _label(value: Any, fmt: str) -> str:
    if isinstance(value, float) and value.is_integer() and "{:g}" not in fmt:
        value = int(value)
    try:
        return fmt.format(value)
    except (ValueError, TypeError):
        return fmt.replace("{:g}", "{}").format(value)


#: the status of a value in a dataset with no status column for it (nothing earned the "ok")
NO_STATUS = "no status recorded"
#: the status that lets a value into its series' judgement
OK = "ok"


def _status(rows: pd.DataFrame, group: Group) -> pd.Series:
    """Each row's status of ``group``'s value: its own column, else the table's ``status``,
    else ``NO_STATUS``; a missing entry is ``NO_STATUS`` too."""
    for column in (group.status, "status"):
        if column in rows.columns:
            return rows[column].astype("string").fillna(NO_STATUS).astype(str)
    return pd.Series(NO_STATUS, index=rows.index, dtype=object)


def points(data: pd.DataFrame) -> pd.DataFrame:
    """Every run's finite value of every series (``POINT_COLUMNS`` without the judgement), with
    the value's own status and whether it is ``ok`` (module docstring)."""
    frames = []
    if data.empty or "characteristic" not in data.columns:
        return pd.DataFrame(columns=POINT_COLUMNS)
    for group in GROUPS:
        rows = data[data["characteristic"].astype(str) == group.characteristic]
        if rows.empty or group.value not in rows.columns:
            continue
        value = pd.to_numeric(rows[group.value], errors="coerce") * group.scale
        keep = np.isfinite(value.to_numpy(dtype=float))
        rows, value = rows[keep], value[keep]
        if rows.empty:
            continue
        status = _status(rows, group)
        names = []
        for _, row in rows.iterrows():
            parts = [_label(row[c], f) for c, f in group.keys if c in rows.columns]
            names.append(", ".join(p for p in parts if p and p != "nan"))
        frame = pd.DataFrame(
            {
                "rig": rows["rig"].astype(str).to_numpy(),
                "group": group.name,
                "series": [f"{group.name}: {n}" if n else group.name for n in names],
                "unit": group.unit,
                "run_id": rows["run_id"].astype(str).to_numpy(),
                "file": rows["file"].astype(str).to_numpy(),
                "procedure": rows["procedure"].astype(str).to_numpy(),
                "started_utc": pd.to_datetime(rows["started_utc"], utc=True).to_numpy(),
                "value": value.to_numpy(dtype=float),
                "u": group.uncertainty(rows).to_numpy(dtype=float),
                "n_samples": pd.to_numeric(rows.get(group.count), errors="coerce").to_numpy(),
                "run_status": status.to_numpy(),
                "ok": (status == OK).to_numpy(dtype=bool),
            }
        )
        frames.append(frame)
    if not frames:
        return pd.DataFrame(columns=POINT_COLUMNS)
    out = pd.concat(frames, ignore_index=True)
    out["started_utc"] = pd.to_datetime(out["started_utc"], utc=True)
    return out.sort_values(["rig", "group", "series", "started_utc", "run_id"], ignore_index=True)


def judge(values: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, float, float, str]:
    """(z per run, median, spread = 1.4826·MAD, judgement) of one series (module docstring);
    z is NaN for every run when there are fewer than ``MIN_RUNS``."""
    n = values.size
    median = float(np.median(values)) if n else math.nan
    spread = float(MAD_TO_SIGMA * np.median(np.abs(values - median))) if n else math.nan
    if n < MIN_RUNS:
        return (
            np.full(n, np.nan),
            median,
            spread,
            (f"not enough runs to judge: {n} run(s), {MIN_RUNS} needed"),
        )
    uu = np.where(np.isfinite(u), u, 0.0)
    scale = np.sqrt(spread**2 + uu**2)
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.where(scale > 0, (values - median) / scale, np.where(values == median, 0.0, np.inf))
    flagged = int(np.sum(np.abs(z) > Z_FLAG))
    text = (
        f"{flagged} of {n} runs outside the spread (|z| > {Z_FLAG:g})"
        if flagged
        else f"all {n} runs within the spread (|z| <= {Z_FLAG:g})"
    )
    return z, median, spread, text


def _direction_words(up: bool, negative: bool) -> str:
    """ "rising"/"falling" for a slope up or down; for a series of negative values (a rebound
    force, friction or blow-off point, signed by the convention: rebound negative) what the
    magnitude does, which is what an engineer reads: a slope down is a force rising in
    magnitude. The signed slope stays in its columns."""
    if not negative:
        return "rising" if up else "falling"
    return (
        f"{'falling' if up else 'rising'} in magnitude (negative values, signed slope "
        f"{'positive' if up else 'negative'})"
    )


def trend(t_s: np.ndarray, values: np.ndarray, u: np.ndarray) -> dict[str, Any]:
    """Theil–Sen slope per day with its 95 % interval, the change over the span, the verdict
    (module docstring; ``u`` the runs' standard uncertainties)."""
    out: dict[str, Any] = {
        "slope_per_day": math.nan,
        "slope_low_per_day": math.nan,
        "slope_high_per_day": math.nan,
        "change_over_span": math.nan,
        "span_days": math.nan,
    }
    n = values.size
    if n < MIN_RUNS:
        return out | {"trend": f"not enough runs to judge: {n} run(s), {MIN_RUNS} needed"}
    span = float(np.max(t_s) - np.min(t_s)) if n else 0.0
    if not span > 0:
        return out | {"trend": "every run has the same start time: no trend over time"}
    from scipy.stats import theilslopes

    days = (t_s - t_s.min()) / _DAY_S
    slope, _, low, high = theilslopes(values, days, alpha=0.95)
    span_days = span / _DAY_S
    change = float(slope * span_days)
    finite_u = u[np.isfinite(u)]
    resolved = Z95 * float(np.median(finite_u)) if finite_u.size else 0.0
    verdict = "no trend (the 95 % interval of the slope includes 0)"
    spanned = float(np.max(values) - np.min(values))
    if (low > 0 or high < 0) and min(abs(change), spanned) <= resolved:
        verdict = (
            f"no trend (a change of {change:+.3g}, values over {spanned:.3g}, is within one "
            f"run's ±{resolved:.3g})"
        )
    elif low > 0 or high < 0:
        verdict = _direction_words(low > 0, bool(np.all(values < 0)))
    return {
        "slope_per_day": float(slope),
        "slope_low_per_day": float(low),
        "slope_high_per_day": float(high),
        "change_over_span": change,
        "span_days": span_days,
        "trend": verdict,
    }


def trends(data: pd.DataFrame) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(points, series): every run's value of every series with its z and flag, and one row
    per series with its judgement and trend (``POINT_COLUMNS``, ``SERIES_COLUMNS``). Only the
    ``ok`` values are judged (``n_runs``); the others keep z NaN and no flag, are counted in
    ``n_not_ok`` and named in the judgement. Runs without a start time have no place in time:
    they are left out, and counted in the series' judgement."""
    pts = points(data)
    if pts.empty:
        return pts, pd.DataFrame(columns=SERIES_COLUMNS)
    pts["z"] = np.nan
    pts["flagged"] = False
    rows = []
    for key, part in pts.groupby(["rig", "group", "series"], sort=True):
        rig, group, series = (str(k) for k in key)
        unit = str(part["unit"].iloc[0])
        ok = part["ok"].to_numpy(dtype=bool)
        not_ok = int((~ok).sum())
        part = part[ok]
        timed = part["started_utc"].notna().to_numpy()
        undated = int((~timed).sum())
        part = part[timed]
        values = part["value"].to_numpy(dtype=float)
        z, median, spread, judgement = judge(values, part["u"].to_numpy(dtype=float))
        pts.loc[part.index, "z"] = z
        flagged = np.abs(z) > Z_FLAG
        pts.loc[part.index, "flagged"] = flagged
        if undated:
            judgement += f"; {undated} run(s) without a start time left out"
        if not_ok:
            judgement += f"; {not_ok} value(s) not ok left out (shown, not judged)"
        # seconds since the epoch, whatever the stored time unit (ns, us or ms)
        epoch = pd.Timestamp(0, tz="UTC")
        t_s = (part["started_utc"] - epoch).dt.total_seconds().to_numpy(dtype=float)
        rows.append(
            {
                "rig": rig,
                "group": group,
                "series": series,
                "unit": unit,
                "n_runs": len(part),
                "n_not_ok": not_ok,
                "median": median,
                "spread": spread,
                "n_flagged": int(flagged.sum()),
                "flagged_runs": " ".join(part.loc[flagged, "run_id"].astype(str)),
                "judgement": judgement,
            }
            | trend(t_s, values, part["u"].to_numpy(dtype=float))
        )
    pts["flagged"] = pts["flagged"].astype(bool)
    pts["ok"] = pts["ok"].astype(bool)
    return pts[POINT_COLUMNS], pd.DataFrame(rows, columns=SERIES_COLUMNS)


def _slug(text: str) -> str:
    keep = "".join(c if c.isalnum() else "-" for c in text.lower())
    return "-".join(p for p in keep.split("-") if p)[:60] or "rig"


RULE = (
    f"A run is outside the spread of a series when |z| > {Z_FLAG:g}, z = (x − median) / "
    f"√((1.4826·MAD)² + u²) over the series' runs (the modified z-score of Iglewicz and Hoaglin "
    f"with the run's own uncertainty u added); a series with fewer than {MIN_RUNS} runs is not "
    "judged and no run of it is flagged. Only values whose status is ok are judged or used to "
    "judge: a value the analysis did not call ok is shown (hollow grey in the figures, listed "
    "with its status below) and left out of the median, the spread, the flags and the trend. "
    "Trend: the Theil–Sen slope over the runs' start "
    "times; rising or falling (in magnitude, for negative values such as rebound forces) when "
    "its 95 % interval excludes 0 and both the change over the "
    "runs and the range of their values exceed one run's 95 % half-width (1.96 · median u). "
    "Bars: ±1 standard "
    "uncertainty (for a blow-off knee its fit's 95 % interval / 1.96: the F–V accuracy in its "
    "whole interval is common to the runs of one bench)."
)


def write_trends(
    data: pd.DataFrame, out_dir: Path, fmt: str = "png", source: str = ""
) -> dict[str, Path]:
    """``trends.csv`` (every run's value of every series, its z and flag), ``trend_series.csv``
    (one row per series), a figure per rig and group and ``trends.html``, in ``out_dir``."""
    import html

    from rigctl.analysis.plots import trends as plots
    from rigctl.analysis.report import CSS, embed, html_table

    out_dir.mkdir(parents=True, exist_ok=True)
    pts, series = trends(data)
    files = {"trends": out_dir / "trends.csv", "trend_series": out_dir / "trend_series.csv"}
    pts.to_csv(files["trends"], index=False, float_format="%.9g")
    series.to_csv(files["trend_series"], index=False, float_format="%.9g")
    runs = data["run_id"].nunique() if "run_id" in data.columns else 0
    body = [
        f"<h1>Trends of {runs} run(s)</h1>",
        f'<p class="small">from {html.escape(source)}</p>' if source else "",
        f"<p>{html.escape(RULE)}</p>",
    ]
    if series.empty:
        body.append('<p class="warn">No headline value with a value in any run.</p>')
    for rig, rig_series in series.groupby("rig", sort=True):
        rig_points = pts[pts["rig"] == rig]
        body.append(f"<h2>{html.escape(str(rig))}</h2>")
        body.append(
            f"<p>{rig_points['run_id'].nunique()} run(s), "
            f"{rig_points['started_utc'].min():%Y-%m-%d %H:%M} to "
            f"{rig_points['started_utc'].max():%Y-%m-%d %H:%M} UTC</p>"
            if rig_points["started_utc"].notna().any()
            else ""
        )
        absent = [g.name for g in GROUPS if g.name not in set(rig_series["group"])]
        if absent:
            body.append(
                '<p class="small">No run of this rig has a value of: '
                f"{html.escape(', '.join(absent))} (the analysis refused it or the procedures "
                "do not measure it; each run's report says why).</p>"
            )
        flagged = rig_points[rig_points["flagged"]]
        not_ok = rig_points[~rig_points["ok"]]
        if len(flagged):
            body.append('<div class="warn"><b>Runs outside the spread</b>')
            body.append(
                html_table(flagged, ["run_id", "series", "value", "u", "unit", "z"], "runs outside")
            )
            body.append("</div>")
        body.append(
            html_table(
                rig_series,
                [
                    "series",
                    "unit",
                    "n_runs",
                    "n_not_ok",
                    "median",
                    "spread",
                    "judgement",
                    "trend",
                    "change_over_span",
                    "span_days",
                ],
                "series",
            )
        )
        if len(not_ok):
            body.append(
                f"<p><b>{len(not_ok)} value(s) not ok</b>, shown but not judged (each with the "
                "status its analysis gave it):</p>"
            )
            body.append(
                html_table(
                    not_ok, ["run_id", "series", "value", "u", "unit", "run_status"], "not ok"
                )
            )
        for group in dict.fromkeys(rig_series["group"]):
            g_series = rig_series[rig_series["group"] == group]
            path = out_dir / f"{_slug(str(rig))}-{_slug(str(group))}.{fmt}"
            written = plots.group_figure(
                rig_points[rig_points["group"] == group],
                g_series,
                f"{rig}: {group}",
                Z_FLAG,
                path,
            )
            files[written.stem] = written
            body.append(f"<h3>{html.escape(str(group))}</h3>{embed(written)}")
    page = out_dir / "trends.html"
    page.write_text(
        '<!DOCTYPE html><html><head><meta charset="utf-8">'
        f"<title>rigctl trends</title><style>{CSS}</style></head><body>"
        + "\n".join(body)
        + "</body></html>\n",
        encoding="utf-8",
    )
    files["html"] = page
    return files

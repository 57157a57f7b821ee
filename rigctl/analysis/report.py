"""Files of an analysis: CSV tables, figures, one self-contained ``report.html``, optional .mat.

The report embeds every figure as base64 (PNG, or SVG as a data URI), uses no script, no font and
no stylesheet from the network, and opens offline. The findings (gaps, missing channels, an
aborted run, disagreements) come first, above every number.
"""

from __future__ import annotations

import base64
import datetime as _dt
import html
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from rigctl import __version__
from rigctl.analysis.findings import Finding
from rigctl.analysis.headline import (
    blowoff_rows,
    damping_pivot,
    force_title,
    friction_rows,
    params_file_text,
    spring_rows,
)
from rigctl.errors import AnalysisError

#: report tables show at most this many rows (the CSV files have them all)
MAX_TABLE_ROWS = 200
#: a table longer than this is folded away (``<details>``), its size in the summary line
COLLAPSE_ROWS = 20

#: the page's style: its width bounded (72em of text, within 1280 px with the margins), every
#: table in its own horizontally scrolling box, figures scaled to the page, long words (paths,
#: hashes) broken rather than widening the page
CSS = """
*,*::before,*::after{box-sizing:border-box}
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;margin:2em auto;
max-width:72em;padding:0 1em;color:#222}
h1{font-size:1.5em}h2{font-size:1.2em;border-bottom:1px solid #ccc;margin-top:2em}
p,li,dd,summary,h1,h2,h3{overflow-wrap:anywhere}
.scroll{max-width:100%;overflow-x:auto;margin:0.5em 0}
table{border-collapse:collapse;font-size:0.8em;margin:0}
td,th{border:1px solid #ddd;padding:2px 6px;text-align:right;vertical-align:top}
th{background:#f3f3f3;position:sticky;top:0}
td.t{text-align:left}td.wrap{overflow-wrap:anywhere;min-width:12em}
.warn{background:#fff3cd;border:1px solid #e0c060;padding:0.6em 1em;margin:0.5em 0}
.ok{background:#e8f5e9;border:1px solid #8c8;padding:0.6em 1em}
.absent{background:#f3f3f3;border:1px solid #ccc;padding:0.6em 1em;margin:0.5em 0}
img{max-width:100%;height:auto;border:1px solid #eee;margin:0.5em 0}
pre{white-space:pre-wrap;overflow-wrap:anywhere;background:#f8f8f8;padding:0.5em}
details{margin:0.5em 0}summary{cursor:pointer;color:#036}
details .scroll{max-height:40em;overflow-y:auto}
nav.toc{border:1px solid #ddd;padding:0.3em 1em;margin:1em 0;columns:2 20em}
nav.toc ol{margin:0.3em 0}
.small{font-size:0.8em;color:#555}
"""


#: currents (columns ending in ``_A``) are written to this resolution [A]: a 0 A level computed
#: as a median of readings may come out as -1.1e-16, which is 0
CURRENT_RESOLUTION_A = 1e-9


def clean_table(df: pd.DataFrame) -> pd.DataFrame:
    """``df`` without negative zeros, currents rounded to ``CURRENT_RESOLUTION_A``."""
    out = df.copy()
    for col in out.columns:
        if not pd.api.types.is_float_dtype(out[col]):
            continue
        values = out[col].to_numpy(dtype=float)
        if str(col).endswith("_A"):
            values = np.round(values / CURRENT_RESOLUTION_A) * CURRENT_RESOLUTION_A
        out[col] = values + 0.0  # + 0.0 turns -0.0 into 0.0
    return out


def write_tables(tables: dict[str, pd.DataFrame], out_dir: Path) -> dict[str, Path]:
    """Each table as ``<name>.csv`` (SI units; column names carry them)."""
    out = {}
    for name, table in tables.items():
        path = out_dir / f"{name}.csv"
        clean_table(table).to_csv(path, index=False, float_format="%.9g")
        out[name] = path
    return out


def embed(path: Path) -> str:
    """A figure file as an ``<img>`` with its data inline (the page opens offline)."""
    data = path.read_bytes()
    mime = "image/svg+xml" if path.suffix == ".svg" else "image/png"
    return (
        f'<img alt="{html.escape(path.stem)}" src="data:{mime};base64,'
        f'{base64.b64encode(data).decode("ascii")}">'
    )


def _fmt(value: Any) -> str:
    if isinstance(value, bool | np.bool_):
        return "yes" if value else "no"
    if isinstance(value, float | np.floating):
        v = float(value)
        if math.isnan(v):
            return "–"
        text = f"{v:.4g}"
        return "0" if float(text) == 0 else text
    return html.escape(str(value))


def scroll_box(table: str) -> str:
    """A table in its own box that scrolls sideways, so a wide table never widens the page."""
    return f'<div class="scroll">{table}</div>'


def collapsible(summary: str, body: str, n_rows: int) -> str:
    """``body`` inside ``<details>`` (closed) when it has more than ``COLLAPSE_ROWS`` rows."""
    if n_rows <= COLLAPSE_ROWS:
        return body
    return f"<details><summary>{html.escape(summary)}</summary>{body}</details>"


def html_table(df: pd.DataFrame, columns: Sequence[str] | None = None, title: str = "table") -> str:
    """``df`` as an HTML table in a scrolling box (at most ``MAX_TABLE_ROWS`` rows, the CSV
    files have them all), folded away under ``title`` when longer than ``COLLAPSE_ROWS``."""
    if df is None or len(df) == 0:
        return f'<p class="small">{html.escape(title)}: (empty)</p>'
    cols = [c for c in (columns or df.columns) if c in df.columns]
    df = clean_table(df[cols])
    head = "".join(f"<th>{html.escape(str(c))}</th>" for c in cols)
    body = []
    for row in df[cols].head(MAX_TABLE_ROWS).itertuples(index=False):
        cells = []
        for v in row:
            cls = ' class="t"' if isinstance(v, str) else ""
            cells.append(f"<td{cls}>{_fmt(v)}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    more = (
        f'<p class="small">{len(df) - MAX_TABLE_ROWS} more rows in the CSV file</p>'
        if len(df) > MAX_TABLE_ROWS
        else ""
    )
    table = scroll_box(f"<table><tr>{head}</tr>{''.join(body)}</table>") + more
    return collapsible(f"{title}: {len(df)} rows (show)", table, len(df))


def findings_html(findings: Sequence[Finding]) -> str:
    warns = [f for f in findings if f.severity == "warning"]
    infos = [f for f in findings if f.severity != "warning"]
    parts = []
    if warns:
        items = "".join(
            f"<li><b>{html.escape(f.topic)}</b>: {html.escape(f.message)}</li>" for f in warns
        )
        parts.append(
            f'<div class="warn"><b>{len(warns)} warning(s): gaps and limits of this analysis'
            f"</b><ul>{items}</ul></div>"
        )
    else:
        parts.append('<div class="ok">No gap, missing channel or disagreement found.</div>')
    if infos:
        items = "".join(f"<li>{html.escape(f.topic)}: {html.escape(f.message)}</li>" for f in infos)
        parts.append(f'<ul class="small">{items}</ul>')
    return "".join(parts)


def _frame_html(df: pd.DataFrame) -> str:
    """A table of display strings (``rigctl.analysis.headline``)."""
    if df is None or len(df) == 0:
        return '<p class="small">(none)</p>'
    head = "".join(f"<th>{html.escape(str(c))}</th>" for c in df.columns)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(str(v))}</td>" for v in row) + "</tr>"
        for row in df.itertuples(index=False)
    )
    return scroll_box(f"<table><tr>{head}</tr>{body}</table>")


def headline_html(an: Any) -> str:
    """The top of the report: what was left out, the charge used, the numbers an engineer
    reads first (``rigctl.analysis.headline``)."""
    res = an.constants.current_resolution_A
    h = an.headline
    parts = []
    if an.constants.skipped:
        items = "".join(f"<li>{html.escape(t)}</li>" for t in an.constants.skipped)
        parts.append(
            '<div class="warn"><b>Corrections left out for want of a constant</b>'
            f"<ul>{items}</ul></div>"
        )
    charge = an.constants.charge.summary if an.model is not None else "model not run"
    parts.append(f"<p><b>Gas charge:</b> {html.escape(charge)}</p>")
    if (given := params_file_text(an.constants)) is not None:
        parts.append(f"<p><b>Parameter file:</b> {html.escape(given)}</p>")
    refs = ", ".join(f"{v * 1e3:g}" for v in h.reference_velocities_m_s)
    parts += [
        f"<h3>Damping force at {refs} mm/s [N]: {html.escape(force_title(an.fv))}</h3>",
        '<p class="small">Measured at the reference velocity, or marked ~: interpolated by '
        "the power law through the measured velocities that bracket it (never extrapolated), "
        "its estimated interpolation error included in the ±; ± standard uncertainty "
        f"({html.escape(h.uncertainty_method)}); ? uncertain, ! from a point not ok; "
        "c = F/v at the lowest reference velocity; "
        "C compression, R rebound; currents as measured, to the driver's resolution "
        f"({res * 1e3:g} mA). Every cell: headline_fv.csv.</p>",
        _frame_html(damping_pivot(h, res)),
        "<h3>Blow-off per CVV current (± half its 95 % interval, not a standard uncertainty)</h3>",
        _frame_html(blowoff_rows(an.blowoff, res)),
        "<h3>Friction</h3>",
        _frame_html(friction_rows(an.friction_summary)),
        "<h3>Spring rate at the charge position [N/mm]</h3>",
        _frame_html(spring_rows(h.spring)),
    ]
    return "".join(parts)


FV_REPORT_COLUMNS = [
    "direction",
    "cvv_current_A",
    "accumulators",
    "velocity_m_s",
    "valve_velocity_m_s",
    "nominal_velocity_m_s",
    "force_N",
    "force_pressure_std_N",
    "force_loadcell_N",
    "friction_N",
    "n_samples",
    "segment",
    "agrees_with_segment",
    "notes",
]


@dataclass(frozen=True)
class Section:
    """One numbered part of a report: its anchor, its title in the table of contents, its
    HTML."""

    id: str
    title: str
    body: str


def section(anchor: str, title: str, *parts: str) -> Section:
    return Section(anchor, title, "".join(parts))


def page_html(title: str, head: Sequence[str], sections: Sequence[Section]) -> str:
    """A whole self-contained page: ``head`` (title, warnings), a table of contents linking
    every section, the sections."""
    toc = "".join(
        f'<li><a href="#{html.escape(s.id)}">{html.escape(s.title)}</a></li>' for s in sections
    )
    body = "".join(head) + f'<nav class="toc"><b>Contents</b><ol>{toc}</ol></nav>'
    body += "\n".join(
        f'<section id="{html.escape(s.id)}"><h2>{html.escape(s.title)}</h2>{s.body}</section>'
        for s in sections
    )
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        f"<title>{html.escape(title)}</title><style>{CSS}</style></head>"
        f"<body>{body}</body></html>\n"
    )


def _absent(text: str) -> str:
    return f'<div class="absent">{html.escape(text)}</div>'


def _items(rows: Sequence[tuple[str, Any]], title: str) -> str:
    return html_table(pd.DataFrame(list(rows), columns=["item", "value"]), title=title)


#: the ``procedure`` record's entries in words (any other entry is listed under its own name)
_PROCEDURE_ITEMS = {
    "name": "procedure",
    "description": "description",
    "source": "procedure file",
    "sha256": "procedure file sha256",
    "segments": "segments planned",
    "duration_s": "planned duration [s]",
    "start_m": "start position [m]",
}


def procedure_html(an: Any) -> str:
    """What was run, from the file's ``procedure`` and ``run`` records and what it holds."""
    meta = an.metadata
    proc = meta.get("procedure") or {}
    run = meta.get("run") or {}
    parts = []
    if proc:
        rows = [(_PROCEDURE_ITEMS.get(k, k), v) for k, v in proc.items()]
        parts.append(_items(rows, "procedure record"))
    else:
        parts.append(
            _absent(
                "The file records no procedure (metadata record 'procedure' absent): the "
                "procedure's name, file and plan are unknown."
            )
        )
    recorded = [
        ("run file", str(an.path) if an.path else "–"),
        ("segments recorded", f"{len(an.segments)}"),
        ("samples", f"{an.n_samples}"),
        ("recorded duration", f"{an.duration_s:.2f} s" if an.n_samples else "–"),
        *[(f"run: {k}", v) for k, v in run.items()],
        *[(f"recording: {k}", v) for k, v in (meta.get("recording") or {}).items()],
    ]
    if not run:
        recorded.append(("run", "not recorded (metadata record 'run' absent): start unknown"))
    parts.append("<h3>The run</h3>" + _items(recorded, "run record"))
    return "".join(parts)


def rig_html(an: Any) -> str:
    """The rig the file says it was recorded on (``rig``, ``calibration``, ``software``
    records)."""
    meta = an.metadata
    rig = meta.get("rig") or {}
    parts = []
    if rig:
        parts.append(_items(list(rig.items()), "rig record"))
        if not rig.get("name") or not rig.get("sha256"):
            parts.append(
                _absent(
                    "The rig record names no "
                    + " and no ".join(w for w in ("name", "sha256") if not rig.get(w))
                    + ": which rig file the run was recorded with is unknown."
                )
            )
    else:
        parts.append(
            _absent(
                "The file records no rig (metadata record 'rig' absent): the rig's name, file "
                "and limits are unknown. The constants the analysis needed came from the "
                "sources listed under 'Where each constant came from'."
            )
        )
    calibration = meta.get("calibration") or {}
    if calibration:
        per: dict[str, dict[str, str]] = {}
        for key, value in calibration.items():
            sensor, _, what = key.partition(".")
            per.setdefault(sensor, {})[what or "value"] = value
        table = pd.DataFrame([{"sensor": s, **fields} for s, fields in per.items()])
        parts.append("<h3>Sensors and calibration</h3>" + html_table(table, title="sensors"))
    else:
        parts.append(_absent("The file records no sensor calibration (metadata 'calibration')."))
    software = meta.get("software") or {}
    if software:
        parts.append("<h3>Software</h3>" + _items(list(software.items()), "software record"))
    return "".join(parts)


def _si_shown(name: str, value: float) -> str:
    """A charge value the model uses, in the unit an engineer reads it in."""
    if name.endswith("_Pa"):
        return f"{value / 1e6:.4f} MPa"
    if name.endswith("_m3"):
        return f"{value * 1e6:.3f} ml"
    if name.endswith("_K"):
        return f"{value - 273.15:.2f} °C ({value:g} K)"
    return f"{value:g}"


def charge_html(an: Any) -> str:
    """The gas charge: the record the analysis used (``--charge-record`` or the file's
    ``gas_charge``): operator, pressures, the charge values the model uses, every reading
    accepted against its range with the reason; or that there is none."""
    charge = an.constants.charge
    record = getattr(charge, "record", None)
    stored = an.metadata.get("gas_charge") or {}
    if record is None:
        where = (
            "the run's file has none (metadata record 'gas_charge' absent)"
            if not stored
            else "the run's file has a 'gas_charge' record without the record itself ('json')"
        )
        return _absent(
            f"No gas-charge record: {where}, and none was given with --charge-record. The "
            "operator, the charge pressures and any overridden reading are unknown"
            + (". The model used the rig file's nominal charge." if an.model is not None else ".")
        )
    data = record.data

    def said(key: str) -> Any:
        value = data.get(key)
        return "not in the record" if value is None or value == "" else value

    rig = data.get("rig") if isinstance(data.get("rig"), dict) else {}
    run_sha = (an.metadata.get("rig") or {}).get("sha256")
    if not rig.get("sha256"):
        rig_match = "cannot tell: the record names no rig file hash"
    elif not run_sha:
        rig_match = "cannot tell: the run records no rig file hash"
    elif rig["sha256"] == run_sha:
        rig_match = "the run's rig file (same sha256)"
    else:
        rig_match = f"a different rig file than the run's (sha256 {run_sha[:12]}… in the run)"
    rows = [
        ("record", record.source),
        ("status", record.status or "not in the record"),
        ("what it lacks", record.incomplete() or "nothing (complete)"),
        ("operator", said("operator")),
        ("started (UTC)", said("started_utc")),
        ("ended (UTC)", said("ended_utc")),
        ("rig in the record", f"{rig.get('name') or '–'} (sha256 {rig.get('sha256') or '–'})"),
        ("that rig file is", rig_match),
        ("reference temperature [K]", said("reference_temperature_K")),
        ("atmospheric pressure [Pa]", said("atmospheric_pressure_Pa")),
        (
            "the model",
            charge.summary if an.model is not None else f"not run (--no-model); {charge.summary}",
        ),
    ]
    parts = [_items(rows, "gas-charge record")]
    if not record.complete:
        parts.append(f'<div class="warn">Incomplete record: {html.escape(charge.summary)}</div>')
    if record.model_overrides:
        used = pd.DataFrame(
            [
                {
                    "parameter": name,
                    "value_SI": value,
                    "shown": _si_shown(name, value),
                    "source": stored.get(f"{name}.source", record.source),
                }
                for name, value in record.model_overrides.items()
            ]
        )
        parts.append("<h3>Charge values the model uses</h3>" + html_table(used, title="charge"))
    else:
        parts.append(_absent("The record gives no charge value (model_overrides empty)."))
    computed = data.get("computed")
    if isinstance(computed, dict):
        pressures = pd.DataFrame(
            [
                {
                    "name": name,
                    "what": c.get("label", ""),
                    "value_Pa": c.get("value"),
                    "shown": c.get("shown", ""),
                }
                for name, c in computed.items()
                if isinstance(c, dict) and c.get("unit") == "Pa"
            ]
        )
        parts.append(
            "<h3>Pressures of the charge</h3>"
            '<p class="small">Gauge pressures the checklist computed or the operator read, as '
            "the record keeps them.</p>" + html_table(pressures, title="pressures")
        )
    else:
        parts.append(_absent("The record keeps no computed pressures ('computed' absent)."))
    overrides = data.get("overrides")
    if isinstance(overrides, list) and overrides:
        table = pd.DataFrame(
            [
                {
                    k: o.get(k)
                    for k in ("step", "input", "value", "unit", "allowed", "reason", "time_utc")
                }
                for o in overrides
                if isinstance(o, dict)
            ]
        )
        parts.append(
            "<h3>Readings accepted outside their range (overrides)</h3>"
            + html_table(table, title="overrides")
        )
    elif isinstance(overrides, list):
        parts.append("<p>No reading was accepted outside its range (overrides: none).</p>")
    else:
        parts.append(
            _absent(
                "The record has no 'overrides' list: whether any reading was accepted outside "
                "its range is unknown."
            )
        )
    parts.append(
        "<details><summary>The record as stored (JSON)</summary>"
        f"<pre>{html.escape(record.text)}</pre></details>"
    )
    return "".join(parts)


def _friction_text() -> str:
    """The Friction section's text: how ``characteristics.friction_tables`` and
    ``friction_summary`` get the values its tables hold, with their own limits."""
    from rigctl.analysis.characteristics import (
        DYNAMIC_FRICTION_MAX_M_S,
        DYNAMIC_FRICTION_MIN_M_S,
        FRICTION_PLATEAU_N,
        MIN_BREAKAWAYS,
    )

    return (
        "<p>Friction = load cell − p_strut × piston area, per constant-velocity region "
        "(friction.csv). Static: per direction the median of the breakaway peaks "
        "(breakaways.csv: each motion started from standstill or a reversal, its peak "
        f"measured on its own friction trace; at least {MIN_BREAKAWAYS}). Dynamic: the regions "
        f"on the low-speed plateau (between {DYNAMIC_FRICTION_MIN_M_S * 1e3:g} and "
        f"{DYNAMIC_FRICTION_MAX_M_S * 1e3:g} mm/s, within {FRICTION_PLATEAU_N:g} N of the "
        "slowest) regressed on their pressure rate, the level their intercept at zero "
        "pressure rate (a load-cell/pressure timing skew moves each region's friction in "
        "proportion to its rate); where the rates do not determine it, their median; with a "
        "seal friction found to grow with the strut pressure, the level at "
        "dynamic_pressure_Pa (dynamic_method says which).</p>"
    )


def write_report(an: Any, out_dir: Path, figures: dict[str, Path], title: str) -> Path:
    """``report.html`` for one analysis."""
    d = an.kinematics.differentiator
    meta_rows = pd.DataFrame(
        [
            ("DAQ rate", f"{an.rate_hz:g} Hz"),
            ("piston area", f"{an.piston_area_m2 * 1e6:.2f} mm²"),
            (
                "velocity",
                f"Savitzky–Golay derivative, order {d.polyorder}, window {d.window} samples "
                f"({d.window_s * 1e3:.1f} ms), bandwidth {d.bandwidth_hz:.1f} Hz (-3 dB), "
                f"velocity noise ≈ {an.kinematics.noise_std_m_s * 1e3:.2f} mm/s",
            ),
            ("regions", f"{len(an.regions)} constant-velocity regions"),
            ("model", an.model.setup.source if an.model is not None else "not run (--no-model)"),
        ],
        columns=["item", "value"],
    )

    def fig(name: str) -> str:
        return embed(figures[name]) if name in figures else ""

    head = [
        f"<h1>{html.escape(title)}</h1>",
        f'<p class="small">rigctl {__version__}, written '
        f"{_dt.datetime.now(_dt.UTC).strftime('%Y-%m-%d %H:%M UTC')}. SI units; sign: "
        "displacement, velocity and force positive in compression.</p>",
    ]
    sections = [
        section("headline", "Headline", headline_html(an)),
        section(
            "findings",
            "Gaps, warnings and how the numbers were made",
            findings_html(an.findings),
            html_table(meta_rows, title="method"),
        ),
        section("procedure", "Procedure", procedure_html(an)),
        section("rig", "Rig", rig_html(an)),
        section("charge", "Gas charge", charge_html(an)),
        section(
            "constants",
            "Where each constant came from",
            "<p>Every physical constant this analysis used, its value (SI) and its source: the "
            "run's metadata records, the rig file given with --rig, the gas-charge record, or "
            "an analysis setting. Also in constants.csv.</p>",
            html_table(an.tables()["constants"], title="constants.csv"),
        ),
        section("overview", "Run overview", fig("overview")),
        section(
            "fv",
            f"Force–velocity (fig. 4.7): {force_title(an.fv)}",
            "<p>One point per constant-velocity region: mean of (p_strut - accumulator-side oil "
            "pressure) × piston area (eq. 3.2) where the strut pressure is measured; the "
            "load-cell value has the gas spring (p_acc × A) and the model's friction look-up "
            "(fig. 4.11) removed (force_source says which each point is). Plotted against the "
            "valve-flow velocity: the piston velocity less the oil the strut's compressed oil "
            "volume takes up (eq. 4.7), which the valve's characteristic depends on (the piston "
            "velocity when the oil compliance is unknown). Error bars: ±1 std over the "
            "region.</p>",
            fig("fv_envelope"),
            html_table(an.fv, FV_REPORT_COLUMNS, title="fv.csv"),
        ),
        section(
            "blowoff",
            "Blow-off and flutter (fig. 4.8, 4.9)",
            "<p>Blow-off force: the knee of a piecewise orifice fit, "
            "v = c1·√min(F, F_b) + c2·√max(F - F_b, 0), per direction and current. Flutter: "
            "largest pressure-drop fluctuation (as a force) within ±15 % of F_b, and its ratio "
            "to the other points' median.</p>",
            fig("blowoff"),
            fig("flutter"),
            html_table(an.blowoff, title="blowoff.csv"),
        ),
        section(
            "friction",
            "Friction (fig. 4.11)",
            _friction_text(),
            fig("friction"),
            html_table(an.friction_summary, title="friction_summary.csv"),
        ),
        section(
            "spring",
            "Spring (fig. 4.17a, 4.18)",
            fig("spring"),
            html_table(an.spring, title="spring.csv"),
        ),
        section(
            "loops",
            "Force–displacement loops (fig. 4.17b–d)",
            fig("loops"),
            html_table(
                an.loops.drop(columns=["start", "stop"], errors="ignore"), title="loops.csv"
            ),
        ),
    ]
    if "sine_fv" in figures:
        sections.append(
            section(
                "sine",
                "Sine tests: peak-velocity F–V and loops",
                "<p>Crank-dyno style sine tests (sine_fv.csv, sine_cycles.csv, sine_loops.csv): "
                "per point and direction the mean peak velocity ωX and the force at the "
                "peak-velocity instant over the settled sinusoidal cycles, less the gas spring "
                "force measured at each peak (accumulator pressure × piston area), or, where no "
                "accumulator pressure is recorded, less the force of a rest at the centre "
                "(crank-dyno convention) with the gas force that may leave in "
                "(gas_force_left_bound_N) in the ± (gas_force_method says which). Sign: "
                "compression > 0. Error bars: ±1 std over the cycles (force_std_N, "
                "velocity_std_m_s); force_sem_N is the mean's standard error, the rest's error "
                "(static_force_se_N) and the bound included where the rest is used. Loops: the "
                "middle used cycle of each point less the rest's force (a constant shift: the "
                "spring's slope stays), one colour per peak speed, a column per CVV "
                "current.</p>",
                fig("sine_fv"),
                fig("sine_loops"),
                html_table(an.sine.points, title="sine_fv.csv"),
            )
        )
    if an.comparison is not None:
        sections.append(
            section(
                "model",
                "Model comparison",
                "<p>The reference model driven by the measured displacement, velocity, CVV "
                "current and valve states. nrms = RMS / measured range.</p>",
                html_table(an.comparison, title="comparison.csv"),
                fig("residuals"),
            )
        )
    path = out_dir / "report.html"
    path.write_text(page_html(title, head, sections), encoding="utf-8")
    return path


def write_analysis(
    an: Any,
    out_dir: Path,
    fmt: str = "png",
    mat: bool = False,
    figures: bool = True,
    processes: int = 1,
) -> dict[str, Path]:
    """Every output file of one analysis into ``out_dir``; name -> path.

    ``figures=False``: the tables and the report without figures (the report's title says so);
    matplotlib is then not imported. ``processes=2``: the figures are shared with a forked
    child process while this one writes the tables and draws the rest, where forking is safe
    (``plots._parallel``; the files are the same).
    """
    if out_dir.exists() and not out_dir.is_dir():
        raise AnalysisError("is an existing file, not a folder", file=out_dir)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise AnalysisError(
            f"cannot create the output folder: {exc.strerror}", file=out_dir
        ) from None
    files: dict[str, Path] = {}

    def tables() -> None:
        files.update(write_tables(an.tables(), out_dir))

    drawn: dict[str, Path] = {}
    if figures:
        from rigctl.analysis.plots.analysis import write_all

        drawn = write_all(an, out_dir, fmt, processes=processes, meanwhile=tables)
    else:
        tables()
    files.update({f"plot:{k}": v for k, v in drawn.items()})
    title = f"Analysis of {an.path.name}" if an.path else "Analysis"
    if not figures:
        title += " (figures left out)"
    files["report"] = write_report(an, out_dir, drawn, title)
    if mat:
        from rigctl.analysis.output import write_mat

        files["mat"] = write_mat(an, out_dir / "analysis.mat")
    return files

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
    spring_rows,
)
from rigctl.errors import AnalysisError

#: report tables show at most this many rows (the CSV files have them all)
MAX_TABLE_ROWS = 200

_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;margin:2em;max-width:72em;
color:#222}
h1{font-size:1.5em}h2{font-size:1.2em;border-bottom:1px solid #ccc;margin-top:2em}
table{border-collapse:collapse;font-size:0.8em;margin:0.5em 0}
td,th{border:1px solid #ddd;padding:2px 6px;text-align:right}th{background:#f3f3f3}
td.t{text-align:left}
.warn{background:#fff3cd;border:1px solid #e0c060;padding:0.6em 1em;margin:0.5em 0}
.ok{background:#e8f5e9;border:1px solid #8c8;padding:0.6em 1em}
img{max-width:100%;border:1px solid #eee;margin:0.5em 0}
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


def _embed(path: Path) -> str:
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


def html_table(df: pd.DataFrame, columns: Sequence[str] | None = None) -> str:
    if df is None or len(df) == 0:
        return '<p class="small">(empty)</p>'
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
    return f"<table><tr>{head}</tr>{''.join(body)}</table>{more}"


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
    return f"<table><tr>{head}</tr>{body}</table>"


def headline_html(an: Any) -> str:
    """The top of the report: what was left out, the charge used, the numbers an engineer
    reads first (``rigctl.analysis.headline``)."""
    res = an.constants.current_resolution_A
    h = an.headline
    parts = ["<h2>Headline</h2>"]
    if an.constants.skipped:
        items = "".join(f"<li>{html.escape(t)}</li>" for t in an.constants.skipped)
        parts.append(
            '<div class="warn"><b>Corrections left out for want of a constant</b>'
            f"<ul>{items}</ul></div>"
        )
    charge = an.constants.charge.summary if an.model is not None else "model not run"
    parts.append(f"<p><b>Gas charge:</b> {html.escape(charge)}</p>")
    refs = ", ".join(f"{v * 1e3:g}" for v in h.reference_velocities_m_s)
    parts += [
        f"<h3>Damping force at {refs} mm/s [N]: {html.escape(force_title(an.fv))}</h3>",
        f'<p class="small">Interpolated between the measured velocities that bracket each '
        "reference (never extrapolated); ± standard uncertainty "
        f"({html.escape(h.uncertainty_method)}); c = F/v at the lowest reference velocity; "
        "C compression, R rebound; currents as measured, to the driver's resolution "
        f"({res * 1e3:g} mA). Every cell: headline_fv.csv.</p>",
        _frame_html(damping_pivot(h, res)),
        "<h3>Blow-off per CVV current (± half its confidence interval)</h3>",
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


def write_report(an: Any, out_dir: Path, figures: dict[str, Path], title: str) -> Path:
    """``report.html`` for one analysis."""
    d = an.kinematics.differentiator
    run_meta = an.metadata.get("run", {})
    meta_rows = pd.DataFrame(
        [
            ("run file", str(an.path) if an.path else "–"),
            ("samples", f"{len(an.samples)}"),
            ("duration", f"{an.samples['time_s'].iat[-1]:.2f} s"),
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
            *[(f"run: {k}", v) for k, v in run_meta.items()],
        ],
        columns=["item", "value"],
    )
    sections = [
        f"<h1>{html.escape(title)}</h1>",
        f'<p class="small">rigctl {__version__}, written '
        f"{_dt.datetime.now(_dt.UTC).strftime('%Y-%m-%d %H:%M UTC')}. SI units; sign: "
        "displacement, velocity and force positive in compression.</p>",
        headline_html(an),
        "<h2>Gaps, warnings and how the numbers were made</h2>",
        findings_html(an.findings),
        html_table(meta_rows),
        "<h2>Where each constant came from</h2>",
        "<p>Every physical constant this analysis used, its value (SI) and its source: the "
        "run's metadata records, the rig file given with --rig, the gas-charge record, or an "
        "analysis setting. Also in constants.csv.</p>",
        html_table(an.tables()["constants"]),
        "<h2>Run overview</h2>",
        _embed(figures["overview"]) if "overview" in figures else "",
        f"<h2>Force–velocity (fig. 4.7): {html.escape(force_title(an.fv))}</h2>",
        "<p>One point per constant-velocity region: mean of (p_strut - accumulator-side oil "
        "pressure) × piston area (eq. 3.2) where the strut pressure is measured; the load-cell "
        "value has the gas spring (p_acc × A) and the model's friction look-up (fig. 4.11) "
        "removed (force_source says which each point is). Plotted against the valve-flow "
        "velocity: the piston velocity less the oil the strut's compressed oil volume takes up "
        "(eq. 4.7), which the valve's characteristic depends on (the piston velocity when the "
        "oil compliance is unknown). Error bars: ±1 std over the region.</p>",
        _embed(figures["fv_envelope"]) if "fv_envelope" in figures else "",
        html_table(an.fv, FV_REPORT_COLUMNS),
        "<h2>Blow-off and flutter (fig. 4.8, 4.9)</h2>",
        "<p>Blow-off force: the knee of a piecewise orifice fit, "
        "v = c1·√min(F, F_b) + c2·√max(F - F_b, 0), per direction and current. Flutter: "
        "largest pressure-drop fluctuation (as a force) within ±15 % of F_b, and its ratio to "
        "the other points' median.</p>",
        _embed(figures["blowoff"]) if "blowoff" in figures else "",
        _embed(figures["flutter"]) if "flutter" in figures else "",
        html_table(an.blowoff),
        "<h2>Friction (fig. 4.11)</h2>",
        "<p>Load cell - p_strut × piston area, per constant-velocity region. Static: the "
        "largest value per direction (as far as the velocities tested resolve the peak); "
        "dynamic: median above 0.2 m/s.</p>",
        _embed(figures["friction"]) if "friction" in figures else "",
        html_table(an.friction_summary),
        "<h2>Spring (fig. 4.17a, 4.18)</h2>",
        _embed(figures["spring"]) if "spring" in figures else "",
        html_table(an.spring),
        "<h2>Force–displacement loops (fig. 4.17b–d)</h2>",
        _embed(figures["loops"]) if "loops" in figures else "",
        html_table(an.loops.drop(columns=["start", "stop"], errors="ignore")),
    ]
    if "sine_fv" in figures:
        sections += [
            "<h2>Sine tests: peak-velocity F–V and loops</h2>",
            "<p>Crank-dyno style sine tests (sine_fv.csv, sine_cycles.csv, sine_loops.csv): per "
            "point and direction the mean peak velocity ωX and the force at the peak-velocity "
            "instant over the settled sinusoidal cycles, static (gas) force removed where a rest "
            "at the centre measured it (static_removed). Sign: compression > 0. Error bars: ±1 "
            "std over the cycles (force_std_N, velocity_std_m_s); force_sem_N is the mean's "
            "standard error. Loops: the middle used cycle of each point, one colour per peak "
            "speed, a column per CVV current.</p>",
            _embed(figures["sine_fv"]),
            _embed(figures["sine_loops"]) if "sine_loops" in figures else "",
            html_table(an.sine.points),
        ]
    if an.comparison is not None:
        sections += [
            "<h2>Model comparison</h2>",
            "<p>The reference model driven by the measured displacement, velocity, CVV current "
            "and valve states. nrms = RMS / measured range.</p>",
            html_table(an.comparison),
            _embed(figures["residuals"]) if "residuals" in figures else "",
        ]
    body = "\n".join(sections)
    page = (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>{html.escape(title)}</title><style>{_CSS}</style></head>"
        f"<body>{body}</body></html>\n"
    )
    path = out_dir / "report.html"
    path.write_text(page, encoding="utf-8")
    return path


def write_analysis(an: Any, out_dir: Path, fmt: str = "png", mat: bool = False) -> dict[str, Path]:
    """Every output file of one analysis into ``out_dir``; name -> path."""
    from rigctl.analysis.plots.analysis import write_all

    if out_dir.exists() and not out_dir.is_dir():
        raise AnalysisError("is an existing file, not a folder", file=out_dir)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise AnalysisError(
            f"cannot create the output folder: {exc.strerror}", file=out_dir
        ) from None
    files: dict[str, Path] = dict(write_tables(an.tables(), out_dir))
    figures = write_all(an, out_dir, fmt)
    files.update({f"plot:{k}": v for k, v in figures.items()})
    title = f"Analysis of {an.path.name}" if an.path else "Analysis"
    files["report"] = write_report(an, out_dir, figures, title)
    if mat:
        from rigctl.analysis.output import write_mat

        files["mat"] = write_mat(an, out_dir / "analysis.mat")
    return files

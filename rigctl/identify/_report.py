"""``<out>.identify/report.html``: each fit of an identification, as a user checks it.

One self-contained HTML file (inline SVG, no script, no external file) with, per group that was
identified: the data the group used, the identified model, the nominal model, and the residuals
(data − identified) below:

* gas: the gas-side pressures against time, per run and accumulator, and the reference model
  with the identified and with the nominal charge and τ (``_gas._model_pressures``); a run
  left out of the fit is drawn too, its heading says so, and a table gives each such run's
  reason, residual and what it gives alone;
* friction: the friction of each constant-velocity region against its velocity, and the
  look-up (``rigctl.model.friction``) with the identified and the nominal levels;
* blowoff / cvv: the F–V points below and above blow-off at each CVV current, and the
  valve block's steady characteristic (``rigctl.model.damping.damping_force``) with the
  identified and the nominal parameters;
* cvv_response: the force around each current switch, and the model with the identified and
  the nominal spool lag;
* sv10: each valve opening's delay against its pressure drop, with eq. 4.18 identified and
  nominal, and the pressure difference across the first openings with the valve law at the
  identified and the nominal delay (``_sv10``);
* oil: the strut pressure of the locked strokes against displacement, with the identified and
  the nominal oil compliance.

The plots are drawn here as SVG polylines (matplotlib belongs to ``rigctl.analysis.plots``);
long series are thinned to ``MAX_POINTS`` per line for the figure only.
"""

from __future__ import annotations

import html
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

MAX_POINTS = 1500
_W, _H, _PAD_L, _PAD_R, _PAD_T, _PAD_B = 760, 250, 70, 170, 12, 38
_COLOURS = {"data": "#444", "identified": "#d62728", "nominal": "#1f77b4", "residual": "#2ca02c"}


def _ticks(lo: float, hi: float, n: int = 5) -> list[float]:
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi <= lo:
        return [lo]
    raw = (hi - lo) / n
    mag = 10 ** math.floor(math.log10(raw))
    step = min((m * mag for m in (1, 2, 5, 10) if m * mag >= raw), default=raw)
    first = math.ceil(lo / step) * step
    return [first + k * step for k in range(int((hi - first) / step) + 1)]


def svg_plot(
    lines: Sequence[tuple[np.ndarray, np.ndarray, str, str, str]],
    xlabel: str,
    ylabel: str,
) -> str:
    """An SVG line/marker plot: ``lines`` of (x, y, label, colour key, "line" | "dots")."""
    xs = [np.asarray(x, float) for x, *_ in lines]
    ys = [np.asarray(y, float) for _, y, *_ in lines]
    allx = np.concatenate([x[np.isfinite(x)] for x in xs]) if xs else np.zeros(1)
    ally = np.concatenate([y[np.isfinite(y)] for y in ys]) if ys else np.zeros(1)
    if not allx.size or not ally.size:
        return "<p>(no data)</p>"
    x0, x1 = float(allx.min()), float(allx.max())
    y0, y1 = float(ally.min()), float(ally.max())
    if x1 == x0:
        x1 = x0 + 1.0
    if y1 == y0:
        y1 = y0 + 1.0
    pw, ph = _W - _PAD_L - _PAD_R, _H - _PAD_T - _PAD_B

    def px(x: np.ndarray) -> np.ndarray:
        return _PAD_L + (x - x0) / (x1 - x0) * pw

    def py(y: np.ndarray) -> np.ndarray:
        return _PAD_T + (1 - (y - y0) / (y1 - y0)) * ph

    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{_W}" height="{_H}" font-size="11">']
    out.append(f'<rect x="{_PAD_L}" y="{_PAD_T}" width="{pw}" height="{ph}" fill="none" '
               'stroke="#999"/>')  # fmt: skip
    for t in _ticks(x0, x1):
        p = float(px(np.array(t)))
        out.append(f'<text x="{p:.1f}" y="{_H - _PAD_B + 14}" text-anchor="middle">{t:.4g}</text>')
    for t in _ticks(y0, y1):
        p = float(py(np.array(t)))
        out.append(f'<text x="{_PAD_L - 4}" y="{p + 4:.1f}" text-anchor="end">{t:.4g}</text>')
        out.append(f'<line x1="{_PAD_L}" x2="{_PAD_L + pw}" y1="{p:.1f}" y2="{p:.1f}" '
                   'stroke="#eee"/>')  # fmt: skip
    out.append(f'<text x="{_PAD_L + pw / 2}" y="{_H - 4}" text-anchor="middle">'
               f"{html.escape(xlabel)}</text>")  # fmt: skip
    out.append(f'<text x="12" y="{_PAD_T + ph / 2}" transform="rotate(-90 12 {_PAD_T + ph / 2})" '
               f'text-anchor="middle">{html.escape(ylabel)}</text>')  # fmt: skip
    for k, ((_, _, label, colour, style), x, y) in enumerate(zip(lines, xs, ys, strict=True)):
        ok = np.isfinite(x) & np.isfinite(y)
        x, y = x[ok], y[ok]
        if x.size > MAX_POINTS:
            pick = np.linspace(0, x.size - 1, MAX_POINTS).astype(int)
            x, y = x[pick], y[pick]
        c = _COLOURS.get(colour, colour)
        if style == "dots":
            out += [f'<circle cx="{a:.1f}" cy="{b:.1f}" r="2.2" fill="{c}"/>'
                    for a, b in zip(px(x), py(y), strict=True)]  # fmt: skip
        elif x.size:
            pts = " ".join(f"{a:.1f},{b:.1f}" for a, b in zip(px(x), py(y), strict=True))
            out.append(f'<polyline points="{pts}" fill="none" stroke="{c}" stroke-width="1.2"/>')
        ly = _PAD_T + 14 + 14 * k
        out.append(f'<text x="{_W - _PAD_R + 8}" y="{ly}" fill="{c}">{html.escape(label)}</text>')
    out.append("</svg>")
    return "\n".join(out)


def _gas(runs: list[Any], result: Any) -> list[str]:
    from rigctl.identify import _gas

    params = _identified(result)
    left_out = {x.run for g in result.groups if g.group == "gas" for x in g.left_out}
    parts = []
    for run in runs:
        s = _gas._series(run)
        if s is None or not s.meas:
            continue
        ident = _gas._model_pressures(s, params)
        nom = _gas._model_pressures(s, result.nominal)
        t = s.t[s.pick]
        for k, meas in s.meas.items():
            if not np.isfinite(meas).any():
                continue
            out = " (left out of the fit)" if run.name in left_out else ""
            parts.append(f"<h3>{html.escape(run.name)}: accumulator {k} gas pressure{out}</h3>")
            parts.append(svg_plot([
                (t, meas / 1e6, "measured", "data", "line"),
                (t, ident[k] / 1e6, "identified", "identified", "line"),
                (t, nom[k] / 1e6, "nominal", "nominal", "line"),
            ], "time [s]", "p_gas [MPa]"))  # fmt: skip
            parts.append(svg_plot([
                (t, (meas - ident[k]) / 1e3, "measured - identified", "residual", "line"),
                (t, (meas - nom[k]) / 1e3, "measured - nominal", "nominal", "line"),
            ], "time [s]", "residual [kPa]"))  # fmt: skip
    return parts


def _friction(runs: list[Any], result: Any) -> list[str]:
    from rigctl.model.friction import friction_force

    pts = [r.analysis.friction for r in runs if r.analysis.friction is not None]
    pts = [p for p in pts if len(p)]
    if not pts:
        return []
    import pandas as pd

    table = pd.concat(pts, ignore_index=True)
    v = table["velocity_m_s"].to_numpy(float)
    f = table["friction_N"].to_numpy(float)
    grid = np.concatenate([np.linspace(v.min(), -1e-4, 300), np.linspace(1e-4, v.max(), 300)])
    ident = np.asarray(friction_force(grid, _identified(result)), float)
    nom = np.asarray(friction_force(grid, result.nominal), float)
    res = f - np.asarray(friction_force(v, _identified(result)), float)
    return [
        "<h3>friction of each constant-velocity region</h3>",
        svg_plot([
            (v, f, "regions", "data", "dots"),
            (grid, ident, "identified", "identified", "line"),
            (grid, nom, "nominal", "nominal", "line"),
        ], "velocity [m/s]", "friction [N]"),
        svg_plot([(v, res, "region - identified", "residual", "dots")],
                 "velocity [m/s]", "residual [N]"),
    ]  # fmt: skip


def _fv(runs: list[Any], result: Any) -> list[str]:
    from rigctl.analysis.characteristics import valve_velocity
    from rigctl.model.damping import damping_force

    params = _identified(result)
    parts = []
    for run in runs:
        fv = run.analysis.fv
        if fv is None or not len(fv):
            continue
        fv = fv[np.isfinite(fv["force_N"].to_numpy(float))]
        for current in sorted(set(fv["cvv_current_A"].round(2))):
            d = fv[fv["cvv_current_A"].round(2) == current]
            if len(d) < 3:
                continue
            v = valve_velocity(d)
            f = d["force_N"].to_numpy(float)
            grid = np.linspace(float(v.min()), float(v.max()), 400)
            cur = min(float(current), result.nominal.cvv_max_current_A)
            ident = np.asarray(damping_force(grid, cur, params), float)
            nom = np.asarray(damping_force(grid, cur, result.nominal), float)
            res = f - np.asarray(damping_force(v, cur, params), float)
            parts.append(f"<h3>{html.escape(run.name)}: F–V points at {current:g} A</h3>")
            parts.append(svg_plot([
                (v, f, "F-V points", "data", "dots"),
                (grid, ident, "identified", "identified", "line"),
                (grid, nom, "nominal", "nominal", "line"),
            ], "valve-flow velocity [m/s]", "damping force [N]"))  # fmt: skip
            parts.append(svg_plot([(v, res, "point - identified", "residual", "dots")],
                                  "valve-flow velocity [m/s]", "residual [N]"))  # fmt: skip
    return parts


def _cvv_response(runs: list[Any], result: Any) -> list[str]:
    from rigctl.identify import _cvv_step

    windows, _ = _cvv_step._windows(runs)
    params = _identified(result)
    parts = []
    for k, w in enumerate(windows[:8]):
        t = (w.t - w.t_cmd) * 1e3
        lines, resid = [(t, w.force, "measured", "data", "line")], []
        for label, p in (("identified", params), ("nominal", result.nominal)):
            fm = _cvv_step._model_force(w, p)
            a = np.column_stack([np.ones(fm.size), fm])
            coef, *_ = np.linalg.lstsq(a, w.force, rcond=None)
            lines.append((t, a @ coef, label, label, "line"))
            if label == "identified":
                resid.append((t, w.force - a @ coef, "measured - identified", "residual", "line"))
        parts.append(f"<h3>{html.escape(w.run)}: step {k + 1}, {w.from_A:g} -> {w.to_A:g} A</h3>")
        parts.append(svg_plot(lines, "time after the command [ms]", "force [N]"))
        parts.append(svg_plot(resid, "time after the command [ms]", "residual [N]"))
    return parts


def _sv10(runs: list[Any], result: Any) -> list[str]:
    from rigctl.identify import _sv10
    from rigctl.model.valves import switching_delay

    found, _ = _sv10.switches(runs)
    fitted = [sw for sw in found if _sv10._fit_switch(sw)]
    if not fitted:
        return []
    params = _identified(result)
    coef = [getattr(params, n) for n in _sv10.NAMES]
    nom = [getattr(result.nominal, n) for n in _sv10.NAMES]
    drop = np.array([abs(sw.drop_Pa) for sw in fitted])
    delay = np.array([sw.delay_s for sw in fitted])
    grid = np.linspace(0.0, float(drop.max()) * 1.05, 200)
    parts = [
        "<h3>switching delay of each valve opening against its pressure drop</h3>",
        svg_plot([
            (drop / 1e6, delay * 1e3, "openings", "data", "dots"),
            (grid / 1e6, switching_delay(grid, *coef) * 1e3, "identified", "identified", "line"),
            (grid / 1e6, switching_delay(grid, *nom) * 1e3, "nominal", "nominal", "line"),
        ], "pressure drop [MPa]", "delay [ms]"),
        svg_plot([(drop / 1e6, (delay - switching_delay(drop, *coef)) * 1e3,
                   "opening - identified", "residual", "dots")],
                 "pressure drop [MPa]", "residual [ms]"),
    ]  # fmt: skip
    for sw in fitted[:6]:
        t = sw.t * 1e3
        lines = [(t, (sw.a - sw.b) / 1e6, "measured", "data", "line")]
        for label, p in (("identified", coef), ("nominal", nom)):
            y0, w = _sv10._simulate(sw, float(switching_delay(sw.drop_Pa, *p)))
            lines.append((t, (sw.a - y0 - sw.zero_Pa * (1.0 - w)) / 1e6, label, label, "line"))
        parts.append(
            f"<h3>{html.escape(sw.run)}: valve {sw.valve} opens at {sw.t_cmd:.3f} s, "
            f"{sw.drop_Pa / 1e6:.3g} MPa</h3>"
        )
        parts.append(svg_plot(lines, "time after the command [ms]", "p_open - p_opening [MPa]"))
    return parts


def _oil(runs: list[Any], result: Any) -> list[str]:
    from rigctl.identify import _oil

    found, _ = _oil.strokes(runs)
    est = {e.name: e for e in result.estimates}
    if not found or _oil.NAME not in est:
        return []
    params = _identified(result)
    area = _oil.piston_area(runs)  # the one the fit used, not the model record's diameter
    k = area * params.oil_bulk_modulus_Pa / params.oil_volume_m3
    k_nom = area * result.nominal.oil_bulk_modulus_Pa / result.nominal.oil_volume_m3
    dx = np.concatenate([x - x.mean() for _, x, _, _ in found])
    dp = np.concatenate([p - p.mean() for _, _, p, _ in found])
    grid = np.array([float(dx.min()), float(dx.max())])
    return [
        "<h3>strut pressure of the locked strokes, each about its own mean</h3>",
        svg_plot([
            (dx * 1e3, dp / 1e6, "locked strokes", "data", "dots"),
            (grid * 1e3, k * grid / 1e6, "identified", "identified", "line"),
            (grid * 1e3, k_nom * grid / 1e6, "nominal", "nominal", "line"),
        ], "displacement - stroke mean [mm]", "p_strut - stroke mean [MPa]"),
        svg_plot([(dx * 1e3, (dp - k * dx) / 1e3, "measured - identified", "residual", "dots")],
                 "displacement - stroke mean [mm]", "residual [kPa]"),
    ]  # fmt: skip


def _identified(result: Any) -> Any:
    from rigctl.model.params import StrutParams

    specs = StrutParams.specs()
    values = {e.name: e.value for e in result.estimates if e.name in specs}
    values.update(result.fixed)
    return result.nominal.replace(values)


_SECTIONS = {
    "gas": _gas,
    "friction": _friction,
    "blowoff": _fv,
    "cvv_response": _cvv_response,
    "sv10": _sv10,
    "oil": _oil,
}


def write_report(result: Any, runs: list[Any], path: Path) -> Path:
    """Write the report (module docstring) to ``path``; returns it."""
    body = [
        "<h1>rigctl identify</h1>",
        f"<p>{len(result.runs)} run(s): {html.escape(', '.join(result.runs))}. Nominal model: "
        f"{html.escape(result.nominal_source)}. Red: identified model; blue: nominal; grey: "
        "data; green: residual (data − identified).</p>",
    ]
    body += [f"<p><b>note:</b> {html.escape(n)}</p>" for n in getattr(result, "notes", [])]
    done: set[Any] = set()
    for g in result.groups:
        body.append(f"<h2>{html.escape(g.group)}: {html.escape(g.status)}</h2>")
        body.append(f"<p>{html.escape(g.message)}</p>")
        if g.estimates:
            body.append("<table border='1' cellpadding='3' style='border-collapse:collapse'>"
                        "<tr><th>parameter</th><th>value</th><th>SE</th><th>95 % interval</th>"
                        "<th>nominal</th><th>unit</th><th>n</th></tr>")  # fmt: skip
            for e in g.estimates:
                ci = "derived, not measured" if e.rests_on else f"{e.low:.6g} … {e.high:.6g}"
                body.append(
                    f"<tr><td>{html.escape(e.name)}</td><td>{e.value:.6g}</td><td>{e.se:.3g}</td>"
                    f"<td>{ci}</td><td>{e.nominal:.6g}</td>"
                    f"<td>{html.escape(e.unit)}</td><td>{e.n} {html.escape(e.n_of)}</td></tr>"
                )
            body.append("</table>")
            for e in g.estimates:
                if e.rests_on:
                    body.append(
                        f"<p><b>{html.escape(e.name)} is derived, not measured</b>: it rests on "
                        f"{html.escape('; '.join(e.rests_on))}. {html.escape(e.note)}</p>"
                    )
        for u in g.undetermined:
            body.append(f"<p>{html.escape(u.name)} stays nominal: {html.escape(u.reason)}</p>")
        if g.left_out:
            body.append(
                "<p><b>Runs left out of the fit</b> (what each gives alone):</p>"
                "<table border='1' cellpadding='3' style='border-collapse:collapse'>"
                "<tr><th>run</th><th>why</th><th>residual</th><th>alone</th></tr>"
            )
            for x in g.left_out:
                alone = "<br>".join(
                    f"{html.escape(n)} {v:.6g} (SE {s:.3g}) {html.escape(u)}"
                    for n, v, s, u in x.estimates
                )
                body.append(
                    f"<tr><td>{html.escape(x.run)}</td><td>{html.escape(x.reason)}</td>"
                    f"<td>{html.escape(x.rms)}</td><td>{alone}</td></tr>"
                )
            body.append("</table>")  # fmt: skip
        draw = _SECTIONS.get(g.group)
        if g.group == "cvv":
            draw = _fv
        if draw is not None and g.estimates and draw not in done:
            done.add(draw)
            try:
                body += draw(runs, result)
            except Exception as exc:  # a figure must not cost the parameter file
                body.append(f"<p>(figure not drawn: {html.escape(str(exc))})</p>")
    text = (
        "<!DOCTYPE html><html><head><meta charset='utf-8'><title>rigctl identify</title>"
        "<style>body{font-family:sans-serif;max-width:800px;margin:1em auto}</style></head>"
        "<body>" + "\n".join(body) + "</body></html>\n"
    )
    path.write_text(text, encoding="utf-8")
    return path

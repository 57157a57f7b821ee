"""Figures of a sinusoidal (crank-dyno) test: peak-velocity F–V, and F–D / F–V loops.

Both take an ``Analysis`` whose ``sine`` result has points (``analysis.sine``) and a path, write
one figure and return the path. Sign convention as everywhere in rigctl: displacement, velocity
and force positive in compression. The peak-velocity forces have the gas spring force removed
as ``gas_force_method`` says (measured at each peak from the accumulator pressure, else the
rest's force); the loops have the rest's force removed where a rest at the centre measured it
(a constant shift: the loops keep the spring's slope and its thermal hysteresis). Reference:
J. C. Dixon, *The Shock Absorber Handbook*, 2nd ed., Wiley 2007, §9 (peak-velocity plots, work
loops).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from rigctl.analysis.plots._mpl import CURRENT_CMAP, new_figure, save
from rigctl.analysis.sine import CURRENT_TOLERANCE_A, METHOD_PRESSURE, METHOD_REST

#: at most this many current panels in the loops figure (spread over the measured currents)
MAX_LOOP_PANELS = 4
#: compression and rebound points of the F–V figure
_MARKERS = {"compression": "o", "rebound": "s"}


def _level(current_A: Any) -> np.ndarray:
    """CVV currents [A] grouped to ``CURRENT_TOLERANCE_A`` (the sine analysis' own grouping)."""
    c = np.asarray(current_A, dtype=float)
    return np.round(c / CURRENT_TOLERANCE_A) * CURRENT_TOLERANCE_A + 0.0


def _amps(current_A: float) -> str:
    return f"{float(current_A) + 0.0:.2f} A"


def _colours(values: Sequence[float]) -> dict[float, Any]:
    cmap = CURRENT_CMAP
    uniq = sorted(set(values))
    return {c: cmap(i / max(len(uniq) - 1, 1)) for i, c in enumerate(uniq)}


def _spread(levels: Sequence[float], n: int) -> list[float]:
    """At most ``n`` of ``levels``, spread over the range (first and last always)."""
    uniq = sorted(set(levels))
    if len(uniq) <= n:
        return uniq
    pick = np.unique(np.linspace(0, len(uniq) - 1, n).round().astype(int))
    return [uniq[int(i)] for i in pick]


def _gas_words(pts: pd.DataFrame) -> str:
    """How the points' gas force was taken out (``sine_fv.csv`` ``gas_force_method``)."""
    methods = set(pts["gas_force_method"]) if len(pts) else set()
    if methods == {METHOD_PRESSURE}:
        return "gas force measured at each peak, p_acc × area, removed"
    if methods == {METHOD_REST}:
        return "rest force removed (crank-dyno): gas force left in, in the ±"
    return "gas force removed by " + ", ".join(sorted(methods))


def sine_fv(an: Any, path: Path) -> Path:
    """Peak-velocity F–V (Dixon §9): one point per sine test point and direction, signed
    (compression > 0), one colour per CVV current, circles compression, squares rebound.
    Error bars: ±1 standard deviation over the point's used cycles of the peak force (vertical,
    ``force_std_N``) and of the peak velocity (horizontal, ``velocity_std_m_s``); the mean's
    standard error (``force_sem_N``) is in the table."""
    fig, ax = new_figure(7.0, 4.8)
    pts = an.sine.points
    pts = pts[np.isfinite(pts["force_N"])] if len(pts) else pts
    if len(pts):
        pts = pts.assign(level=_level(pts["cvv_current_A"]))
        colours = _colours(list(pts["level"]))
        for (level, accs, direction), g in pts.groupby(["level", "accumulators", "direction"]):
            g = g.sort_values("velocity_m_s")
            ax.errorbar(
                g["velocity_m_s"],
                g["force_N"] / 1e3,
                yerr=g["force_std_N"].fillna(0.0) / 1e3,
                xerr=g["velocity_std_m_s"].fillna(0.0),
                fmt=_MARKERS.get(str(direction), "o") + "-",
                ms=4,
                lw=0.8,
                elinewidth=0.8,
                capsize=2,
                color=colours[float(level)],
                label=f"{_amps(float(level))}, acc. {accs}, {direction}",
            )
        ax.axhline(0.0, color="k", lw=0.6)
        ax.axvline(0.0, color="k", lw=0.6)
        ax.text(0.98, 0.96, "compression", ha="right", va="top", transform=ax.transAxes)
        ax.text(0.02, 0.04, "rebound", ha="left", va="bottom", transform=ax.transAxes)
        ax.legend(fontsize=7, loc="upper left")
        force = _gas_words(pts)
    else:
        ax.text(0.5, 0.5, "no sine point", ha="center", transform=ax.transAxes)
        force = "–"
    ax.set_xlabel("peak velocity [m/s] (compression > 0)")
    ax.set_ylabel("peak-velocity force [kN] (compression > 0)")
    ax.set_title(f"Peak-velocity F–V of the sine tests ({force}); bars ±1 std", fontsize=9)
    return save(fig, path)


def sine_loops(an: Any, path: Path) -> Path:
    """F–D (top row) and F–V (bottom row) loops of the sine tests: a column per CVV current
    (at most ``MAX_LOOP_PANELS``, spread over the measured ones), one colour per peak speed.
    Each loop is the middle used cycle of its point (``sine_loops``), the rest's force removed
    where a rest at the point's centre measured it (the title says whether every point had one)."""
    lp = an.sine.loops
    pts = an.sine.points
    levels = sorted(set(_level(lp["cvv_current_A"]))) if len(lp) else []
    shown = _spread(levels, MAX_LOOP_PANELS)
    cols = max(1, len(shown))
    fig, axes = new_figure(max(4.5 * cols, 5.5), 7.0, nrows=2, ncols=cols, squeeze=False)
    if not shown:
        axes[0][0].text(0.5, 0.5, "no sine loop", ha="center", transform=axes[0][0].transAxes)
    # a point's speed: its mean peak compression velocity (the sine's ωX)
    comp = pts[pts["direction"] == "compression"] if len(pts) else pd.DataFrame()
    speed = dict(zip(comp.get("point", []), comp.get("velocity_m_s", []), strict=True))
    colours = _colours([round(float(v), 3) for v in speed.values()])
    for k, level in enumerate(shown):
        fd, fvx = axes[0][k], axes[1][k]
        sel = lp[_level(lp["cvv_current_A"]) == level]
        for point, g in sel.groupby("point", sort=True):
            vp = float(speed.get(point, np.nan))
            colour = colours.get(round(vp, 3), "0.5")
            label = f"{vp:.3g} m/s" if np.isfinite(vp) else f"point {point}"
            f_kN = g["force_N"].to_numpy(dtype=float) / 1e3
            fd.plot(g["displacement_m"] * 1e3, f_kN, "-", color=colour, lw=0.9, label=label)
            fvx.plot(g["velocity_m_s"], f_kN, "-", color=colour, lw=0.9, label=label)
        fd.set_title(f"{_amps(level)}: force–displacement", fontsize=9)
        fvx.set_title(f"{_amps(level)}: force–velocity", fontsize=9)
        fd.set_xlabel("displacement [mm] (compression > 0)")
        fvx.set_xlabel("velocity [m/s] (compression > 0)")
        # compression: displacement rising, force > 0 (upper branch); rebound the lower
        fd.text(0.5, 0.97, "compression (x rising)", ha="center", va="top", transform=fd.transAxes)
        fd.text(0.5, 0.03, "rebound (x falling)", ha="center", va="bottom", transform=fd.transAxes)
        fvx.axvline(0.0, color="k", lw=0.6)
        fvx.text(0.98, 0.96, "compression", ha="right", va="top", transform=fvx.transAxes)
        fvx.text(0.02, 0.04, "rebound", ha="left", va="bottom", transform=fvx.transAxes)
        for ax in (fd, fvx):
            ax.axhline(0.0, color="k", lw=0.6)
            ax.set_ylabel("force [kN] (compression > 0)")
        fd.legend(fontsize=7, title="peak speed", loc="best")
    st = an.sine.static
    removed = bool(len(st)) and bool(st["found"].all())
    static = "rest (static) force removed" if removed else "rest force not removed everywhere"
    title = f"Sine loops: middle used cycle of each point,\n{static}"
    if len(shown) < len(levels):
        title += f" ({len(shown)} of {len(levels)} currents)"
    fig.suptitle(title, fontsize=10)
    return save(fig, path)

"""Figures of ``rigctl batch trends``: one headline value over the runs' start times.

One figure per rig and group (force at reference velocity, friction, blow-off, spring rate,
rest pressure), one panel per series: each run's value with its ±1 standard-uncertainty bar,
the series' median and its spread (median ± 3.5 · 1.4826 MAD, the band outside which a run is
flagged when the series has enough runs), flagged runs in red; values that are not ok (their
status in ``trends.csv``) as hollow grey circles, outside the judgement.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from rigctl.analysis.plots._mpl import new_figure, save

#: panels per row
COLUMNS = 3
FLAGGED = "#d62728"
POINT = "#1f77b4"
#: a value that is not ok: shown, not judged
NOT_OK = "0.55"


def group_figure(
    points: pd.DataFrame, series: pd.DataFrame, title: str, z_flag: float, path: Path
) -> Path:
    """The figure of one rig's group: ``points`` and ``series`` rows of that group only."""
    names = list(series["series"])
    n = len(names)
    ncols = min(COLUMNS, n)
    nrows = math.ceil(n / ncols)
    # constrained layout reserves the suptitle's height above the panels' two-line titles;
    # tight_layout let it run into the top row's titles once the figure had several rows
    fig, axes = new_figure(
        4.0 * ncols,
        2.8 * nrows + 0.4,
        nrows=nrows,
        ncols=ncols,
        squeeze=False,
        sharex=True,
        layout="constrained",
    )
    for ax in axes.flat[n:]:
        ax.set_visible(False)
    # sharex labels only the bottom row: a column whose last panels are hidden keeps its times
    for ax in axes.flat[max(n - ncols, 0) : n]:
        ax.tick_params(axis="x", labelbottom=True)
    for ax, (_, s) in zip(axes.flat, series.iterrows(), strict=False):
        p = points[points["series"] == s["series"]]
        p = p[p["started_utc"].notna()]
        t = pd.to_datetime(p["started_utc"]).dt.tz_localize(None).to_numpy()
        y = p["value"].to_numpy(dtype=float)
        u = np.where(np.isfinite(p["u"].to_numpy(dtype=float)), p["u"].to_numpy(dtype=float), 0)
        flagged = p["flagged"].to_numpy(dtype=bool)
        ok = p["ok"].to_numpy(dtype=bool)
        plain = ok & ~flagged
        ax.errorbar(t[plain], y[plain], yerr=u[plain], fmt="o", ms=3.5, color=POINT,
                    capsize=2, lw=0.8, label="run ± u")  # fmt: skip
        if (~ok).any():
            ax.errorbar(t[~ok], y[~ok], yerr=u[~ok], fmt="o", ms=4, color=NOT_OK, mfc="none",
                        capsize=2, lw=0.8, label="not ok (not judged)")  # fmt: skip
        if flagged.any():
            ax.errorbar(t[flagged], y[flagged], yerr=u[flagged], fmt="s", ms=5, color=FLAGGED,
                        capsize=2, lw=0.8, label="outside the spread")  # fmt: skip
        median, spread = float(s["median"]), float(s["spread"])
        if math.isfinite(median):
            ax.axhline(median, color="0.4", lw=0.8, ls="--", label="median")
            if int(s["n_runs"]) >= 1 and math.isfinite(spread) and spread > 0:
                ax.axhspan(median - z_flag * spread, median + z_flag * spread, color="0.85",
                           alpha=0.5, lw=0, label=f"median ± {z_flag:g}·1.4826 MAD")  # fmt: skip
        label = str(s["series"]).split(": ", 1)[-1]
        ax.set_title(f"{label}\n{s['trend']}", fontsize=8)
        ax.set_ylabel(f"[{s['unit']}]")
        ax.tick_params(axis="x", labelrotation=30, labelsize=7)
    axes.flat[0].legend(fontsize=7, loc="best")
    fig.suptitle(title, fontsize=10)
    return save(fig, path)

"""The constant-velocity regions of a run as the friction tests read them, computed here."""

from __future__ import annotations

from pathlib import Path

import numpy as np

DIRECTIONS = ("compression", "rebound")


def regions(run: Path) -> dict[str, list[tuple[float, float, float]]]:
    """(|v|, |F|, |A·dp/dt|) of each direction's constant-velocity regions, the rate the
    least-squares slope of p_strut over the region times the piston area."""
    from rigctl.identify._runs import load_runs

    (r,), _ = load_runs([run])
    an = r.analysis
    t = an.samples["time_s"].to_numpy(dtype=float)
    p = an.samples["p_strut"].to_numpy(dtype=float)
    out: dict[str, list[tuple[float, float, float]]] = {d: [] for d in DIRECTIONS}
    for row in an.friction.itertuples():
        reg = an.regions.iloc[int(row.region)]
        a, b = int(reg["start"]), int(reg["stop"])
        rate = abs(np.polyfit(t[a:b], p[a:b], 1)[0] * an.piston_area_m2)
        out[row.direction].append((abs(row.velocity_m_s), abs(row.friction_N), rate))
    return out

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


def region_solve(run: Path, fixed: dict[str, float] | None = None, params_file: Path | None = None):
    """The levels solved from the constant-velocity regions alone through the look-up's
    nominal shape (``rigctl.identify._friction._identify_from_regions``): the relations this
    solves are what the tests check; identify writes its dynamic levels from it, and its
    static levels from the breakaways instead (the region-based static level would rest on
    the assumed v_p, v_d)."""
    from rigctl.identify._friction import _identify_from_regions
    from rigctl.identify._runs import load_runs

    runs, _ = load_runs([run], params_file=params_file)
    return _identify_from_regions(runs, dict(fixed or {}))


def rows_of(group) -> dict[str, dict[str, str]]:
    """``group``'s estimates and nominal values as the rows of parameters.csv."""
    out = {
        e.name: {
            "status": "identified",
            "value": repr(e.value),
            "se": repr(e.se),
            "ci95_low": repr(e.low),
            "ci95_high": repr(e.high),
            "note": e.note,
        }
        for e in group.estimates
    }
    for u in group.undetermined:
        out[u.name] = {"status": "nominal", "value": repr(u.nominal), "note": u.reason}
    return out

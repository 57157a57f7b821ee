"""A direction whose F–V curve bends gradually (the analysis' "gradual" blow-off rows: the valve
opens progressively, no knee) gives no opening pressure, and says why rather than asking for a
blow-off sweep the runs already hold."""

from __future__ import annotations

import types

import pandas as pd

from rigctl.analysis.characteristics import BLOWOFF_COLUMNS
from rigctl.identify._blowoff import identify_blowoff
from rigctl.model.params import StrutParams


def _run(name: str, statuses: dict[tuple[str, float], str]) -> types.SimpleNamespace:
    rows = [
        {c: float("nan") for c in BLOWOFF_COLUMNS}
        | {"direction": d, "cvv_current_A": i, "accumulators": "1", "status": s, "n_points": 8}
        for (d, i), s in statuses.items()
    ]
    table = pd.DataFrame(rows, columns=BLOWOFF_COLUMNS)
    analysis = types.SimpleNamespace(blowoff=table, piston_area_m2=1.0e-3)
    return types.SimpleNamespace(name=name, analysis=analysis, nominal=StrutParams())


def test_a_gradual_curve_is_not_called_unexcited():
    runs = [
        _run(
            "sweep.mcap",
            {
                ("compression", 1.1): "gradual: no single blow-off point, the valve opens ...",
                ("compression", 0.4): "uncertain: 95 % interval ±385 N is more than 5% ...",
                ("rebound", 0.4): "not reached or not resolved: no clear change of slope",
            },
        )
    ]
    result = identify_blowoff(runs, {})
    why = {u.name: u.reason for u in result.undetermined}
    assert why["blowoff_preload_compression_m"].startswith(
        "not determined by these runs: the compression F–V curve bends gradually"
    )
    assert "1.1 A in sweep.mcap" in why["blowoff_preload_compression_m"]
    # a direction with no bend at all is still the run's lack of a blow-off sweep
    assert why["blowoff_preload_rebound_m"].startswith("not excited by these runs")

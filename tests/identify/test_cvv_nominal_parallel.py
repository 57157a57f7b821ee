"""CVV areas from runs without 0 A: the nominal parallel orifice's error is in their intervals.

The F–V points are written here from the orifice law Q = A_tot·√(2ΔP/ρ) (v = Q/A_piston,
F = ΔP·A_piston) with a parallel orifice 4 % below the nominal C_d·A_p (within the ±8 % a
drilling and its C_d are known to): A_CVV(I) = A_tot(I) − C_d·A_p is then off by 4 % of C_d·A_p,
12 % at 0.3 A, where the area is a third of the parallel orifice's. Without a 0 A run nothing in
the runs measures that, so the interval must hold it.
"""

from __future__ import annotations

import math
import types

import numpy as np
import pandas as pd

from rigctl.identify import _cvv
from rigctl.model.params import StrutParams

AREA = 8.0425e-4  # piston [m²]
CURRENTS = {0.3: 3.0e-7, 0.6: 1.5e-6, 1.0: 3.9e-6}  # true A_CVV [m²]


def _runs_and_points():
    nominal = StrutParams()
    rho = nominal.oil_density_kg_m3
    a_par = 0.96 * nominal.discharge_coefficient * nominal.blowoff_parallel_area_m2
    rng = np.random.default_rng(3)
    rows = []
    for current, a_cvv in CURRENTS.items():
        for dp in np.linspace(0.3e6, 2.5e6, 8):
            v = (a_par + a_cvv) * math.sqrt(2 * dp / rho) / AREA
            rows.append((current, v * (1 + 2e-3 * rng.standard_normal()), dp * AREA))
    pts = pd.DataFrame(rows, columns=["current", "v", "f"]).assign(area=AREA, run="r.mcap")
    return [types.SimpleNamespace(nominal=nominal)], pts


def test_areas_without_0_A_carry_the_nominal_parallel_orifice_s_error(monkeypatch):
    runs, pts = _runs_and_points()
    monkeypatch.setattr(_cvv, "_points", lambda _runs: (pts, []))
    result = _cvv.identify_cvv(runs, {})  # type: ignore[arg-type]
    found = {e.name: e for e in result.estimates}
    for current, true in CURRENTS.items():
        e = found[f"cvv_area_at_{current:g}A_m2"]
        assert e.low <= true <= e.high, (current, e.value, e.low, e.high, true)
        assert "nominal C_d*A_p" in e.note and "is in the SE" in e.note
    # the bias is there (the value rests on the nominal), the interval says how far it may be
    e = found["cvv_area_at_0.3A_m2"]
    assert e.value < 0.95 * CURRENTS[0.3]
    assert e.se > 0.05 * CURRENTS[0.3]
    assert result.status == "partial"
    assert any(u.name == "blowoff_parallel_area_m2" for u in result.undetermined)

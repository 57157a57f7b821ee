"""The static friction rests on the nominal look-up shape (v_p, v_d): the note says how much.

The recorded smoke run (sample_runs/) has its largest friction per direction at 50 mm/s, ten
times the nominal peak velocity v_p = 5 mm/s: there F_s = F_d + (|F| − F_d)·exp((|v| − v_p)/v_d)
(rigctl.model.friction's look-up solved for F_s), so F_s moves with the nominal shape by

    dF_s/dv_p = (|F| − F_d)·exp((|v| − v_p)/v_d) / v_d
    dF_s/dv_d = (|F| − F_d)·exp((|v| − v_p)/v_d) · (|v| − v_p) / v_d²

written here from the look-up by hand, with the region's |F|, |v| from the analysis' friction
table and the F_d that the look-up and the F_s written imply, and compared with what the
estimate's note says. This is the region-based solve (``_identify_from_regions``): identify
no longer writes its static level, which rests on the assumed shape; it measures the static
friction from the breakaways.
"""

from __future__ import annotations

import math
import re

import pytest

from tests.conftest import ROOT

SMOKE = ROOT / "sample_runs" / "20261216T190022Z-smoke.mcap"


def test_static_friction_note_gives_its_sensitivity_to_the_nominal_shape():
    from rigctl.identify._friction import _identify_from_regions
    from rigctl.identify._runs import load_runs

    # the level solved from the regions (identify writes the breakaways' static level, and
    # this solve's dynamic one, whose note gives its own sensitivity)
    runs, _ = load_runs([SMOKE])
    group = _identify_from_regions(runs, {})
    est = {e.name: e for e in group.estimates}
    nominal = runs[0].nominal
    v_p, v_d = nominal.friction_peak_velocity_m_s, nominal.friction_decay_velocity_m_s
    table = runs[0].analysis.friction
    for direction, sign in (("compression", 1.0), ("rebound", -1.0)):
        d = table[table["direction"] == direction]
        peak = d.iloc[int((sign * d["friction_N"]).to_numpy().argmax())]
        mag, speed = abs(float(peak["friction_N"])), abs(float(peak["velocity_m_s"]))
        assert speed > v_p  # the decaying branch of the look-up
        # the dynamic level F_s was solved with, from the look-up itself and the F_s written
        f_s = est[f"friction_static_{direction}_N"].value
        e = math.exp((speed - v_p) / v_d)
        f_d = (f_s - mag * e) / (1.0 - e)
        assert 20.0 < f_d < mag  # a dynamic level, below the region's friction
        grow = (mag - f_d) * e
        per_mm_s_of_v_p = grow / v_d * 1e-3
        per_10_mm_s_of_v_d = grow * (speed - v_p) / v_d**2 * 1e-2
        note = est[f"friction_static_{direction}_N"].note
        assert "the model record states no uncertainty for them" in note
        m = re.search(r"changes by ([\d.]+) N per mm/s of v_p and ([\d.]+) N per 10 mm/s", note)
        assert m, note
        # a 1 % finite difference of a convex exponential: within 2 % of the derivative
        assert float(m[1]) == pytest.approx(per_mm_s_of_v_p, rel=0.02)
        assert float(m[2]) == pytest.approx(per_10_mm_s_of_v_d, rel=0.02)

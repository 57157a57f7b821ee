"""The charge-drift check (``rest.charge_drift``) on a run whose valves switch between the
strokes (the truth bench's polytropic gas, ``tests.truth.strut``: each accumulator keeps
``p·V^n``, so no gas is lost and a rest's pressure is set by the position and the valve
history alone): compression strokes on both accumulators to a different end each time,
rebound strokes on accumulator 1 alone. Valve 2 closes at each stroke's end, so accumulator 1
holds at the rebound end a volume that depends on where that was: its rests there differ
from stroke to stroke (the truth below) though the charge holds. Before rests were compared by
history, the rising end positions read as accumulator 1's charge rising or falling."""

from __future__ import annotations

import pytest

from rigctl.analysis import AnalysisOptions, analyze_run
from tests.truth.bench import Artefacts, SV10Valve, generate
from tests.truth.plan import _hold, _move, timed
from tests.truth.strut import TRUTH, gas_pressure

pytestmark = pytest.mark.slow

#: the compression strokes' ends [m] (each from and back to REBOUND_END_M) and the rebound end
ENDS_M = (0.010, 0.018, 0.026, 0.034, 0.042)
REBOUND_END_M = -0.030
#: each hold [s]: rests of 0.6 s
HOLD_S = 0.6
CURRENT_A = 1.5


def _plan():
    segs = [_hold(0.0, HOLD_S, CURRENT_A, "both", "start")]
    segs.append(_move(0.0, REBOUND_END_M, CURRENT_A, "both", "start"))
    for end in ENDS_M:
        g = f"to {end * 1e3:+.0f} mm"
        segs.append(_hold(REBOUND_END_M, HOLD_S, CURRENT_A, "both", g))
        segs.append(_move(REBOUND_END_M, end, CURRENT_A, "both", g))
        segs.append(_hold(end, HOLD_S, CURRENT_A, "both", g))
        segs.append(_move(end, REBOUND_END_M, CURRENT_A, "1", g))
        segs.append(_hold(REBOUND_END_M, HOLD_S, CURRENT_A, "1", g))
    segs.append(_hold(REBOUND_END_M, HOLD_S, CURRENT_A, "both", "end"))
    segs.append(_move(REBOUND_END_M, 0.0, CURRENT_A, "both", "end"))
    return timed("truth-switch-each", "valve 2 closed each rebound", segs, switch_anywhere=True)


@pytest.fixture(scope="module")
def analysed(tmp_path_factory):
    path = tmp_path_factory.mktemp("switch") / "switch.mcap"
    # a valve wide enough to equalise the two accumulators within a hold
    valve = SV10Valve(area_m2=1.9e-4, opening_s=0.004)
    run = generate(path, _plan(), 1000.0, Artefacts(sv10_valve=valve), seed=5)
    return run, analyze_run(run.path, AnalysisOptions(model=False))


def _true_rebound_end_pressures():
    """Accumulator 1's gauge pressure at the rebound end after each compression stroke, from
    the polytropic law (``strut`` docstring): both share one pressure from the charge, valve 2
    closes at the stroke's end, accumulator 1 then expands alone."""
    s = TRUTH
    p0 = s.charge_pressure_Pa + s.atmospheric_Pa
    v_both = s.acc1_volume_m3 + s.acc2_volume_m3
    out = []
    for end in ENDS_M:
        p_end = gas_pressure(end, 0.0, p0, v_both, s.area_m2, s.polytropic_n)
        v1 = s.acc1_volume_m3 * (p0 / p_end) ** (1 / s.polytropic_n)
        p1 = gas_pressure(REBOUND_END_M, end, p_end, v1, s.area_m2, s.polytropic_n)
        out.append(float(p1) - s.atmospheric_Pa)
    return out


def test_the_rebound_end_rests_differ_though_no_gas_is_lost(analysed):
    _, an = analysed
    truth = _true_rebound_end_pressures()
    # the premise: the rests at one position and valve state differ by over 1 % of the charge
    assert max(truth) - min(truth) > 0.01 * TRUTH.charge_pressure_Pa, truth
    at_end = [
        r.p_Pa
        for r in an.gas_rests
        if r.accumulator == 1 and r.valves == (1, 0) and abs(r.x_m - REBOUND_END_M) < 1e-3
    ]
    # each stroke's rest on accumulator 1 alone reads its own truth
    for p in truth:
        assert min(abs(q - p) for q in at_end) < 2e-3 * p, (p, at_end)


def test_no_leak_is_read_from_rests_of_different_histories(analysed):
    _, an = analysed
    charge = [f for f in an.findings if f.topic == "charge" and "accumulator" in f.message]
    assert charge, [f.message for f in an.findings if f.topic == "charge"]
    assert all(f.severity == "info" for f in charge), [f.message for f in charge]
    assert not (an.spring["status"].astype(str) == "gas charge drifting").any()

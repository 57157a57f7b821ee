"""`identify --only sv10` on valves that are not eq. 4.19's, from the independent truth bench.

``tests/truth`` (``bench.SV10Valve``, ``plan.sv10_plan``): six openings at ±1 and 2 MPa,
each valve an orifice (the turbulent orifice equation) opening along its own law. Eq. 4.19's
valve equalises the pressures within about 1 ms once open, so its delay T is read off how fast
they meet; a valve whose own conductance limits the flow makes them meet later whatever its
opening takes, and a valve with a dead time does not move them at all for that time. Neither is
a delay eq. 4.18 can be given: the group must refuse and say what it saw, not write a delay
several times the valve's (the orifice below, 3.7e-5 m², opening over 30 ms, gave 99-372 ms).
"""

from __future__ import annotations

import re

import pytest

from rigctl.identify import _sv10
from rigctl.identify._runs import load_runs
from tests.truth import plan as P
from tests.truth.bench import Artefacts, SV10Valve, generate

pytestmark = pytest.mark.slow

#: C_d·A of the open valve [m²] (about 100 l/min at 0.7 MPa: more than an SV10-24's rating)
#: and its opening time [s]; the dead-time valve: 30 ms without flow, then 4 ms to open
FLOW_LIMITED = SV10Valve(area_m2=3.7e-5, opening_s=0.030)
DEAD_TIME = SV10Valve(area_m2=1.9e-4, dead_time_s=0.030, opening_s=0.004)


def _runs(tmp_path_factory, name, valve):
    path = tmp_path_factory.mktemp(name) / f"{name}.mcap"
    generate(path, P.sv10_plan(), 2000.0, Artefacts(model_record=True, sv10_valve=valve), seed=5)
    runs, _ = load_runs([path])
    return runs


@pytest.fixture(scope="module")
def flow_limited(tmp_path_factory):
    return _runs(tmp_path_factory, "sv10-flow", FLOW_LIMITED)


@pytest.fixture(scope="module")
def dead_time(tmp_path_factory):
    return _runs(tmp_path_factory, "sv10-dead", DEAD_TIME)


def test_the_openings_are_found(flow_limited):
    found, _ = _sv10.switches(flow_limited)
    assert len(found) == len(P.SV10_STROKES)
    drops = sorted(abs(sw.a0 - sw.b0) / 1e6 for sw in found)
    assert drops[0] > 0.9 and drops[-1] < 2.2


def test_a_flow_limited_valve_is_refused_with_what_was_seen(flow_limited):
    result = _sv10.identify_sv10(flow_limited, {})
    assert result.status == "refused", result.message
    assert not result.estimates  # no delay written
    msg = result.message
    assert msg.startswith(f"{len(P.SV10_STROKES) - 1} of {len(P.SV10_STROKES)} valve opening")
    assert "do not follow eq. 4.19's transient" in msg and "flow-limited valve" in msg
    assert "too few" not in msg
    # the meeting time the message states is the truth's: 90 % of the drop gone 15-18 ms
    # after the command (the orifice's, not a delay's)
    meet = re.search(r"meet ([\d.]+)-([\d.]+) ms after the command", msg)
    assert meet and 12 <= float(meet[1]) <= float(meet[2]) <= 22, msg
    assert {u.reason for u in result.undetermined} == {"the switches do not follow eq. 4.19"}


def test_the_delays_it_would_have_written_were_several_times_the_valve_s(flow_limited):
    # why refusing is right: each switch's best eq. 4.19 delay is far from the 30 ms opening
    found, _ = _sv10.switches(flow_limited)
    fitted = [sw for sw in found if _sv10._fit_switch(sw)]
    assert fitted and all(sw.delay_s > 3 * FLOW_LIMITED.opening_s for sw in fitted)
    assert not any(sw.follows for sw in fitted)


def test_a_dead_time_valve_is_refused_leading_with_the_dead_time(dead_time):
    result = _sv10.identify_sv10(dead_time, {})
    assert result.status == "refused" and not result.estimates
    msg = result.message
    assert msg.startswith(f"{len(P.SV10_STROKES)} of {len(P.SV10_STROKES)} valve opening(s) "
                          "have no delay eq. 4.19 can follow"), msg  # fmt: skip
    assert "dead time" in msg and "too few" not in msg
    begin = re.search(r"begin to move ([\d.]+)(?:-([\d.]+))? ms", msg)
    assert begin, msg
    lo, hi = float(begin[1]), float(begin[2] or begin[1])
    # 10 % of the drop gone: just after the truth's 30 ms dead time
    assert DEAD_TIME.dead_time_s * 1e3 <= lo <= hi <= (DEAD_TIME.dead_time_s + 0.004) * 1e3

"""A stroke whose commanded constant-velocity phase is shorter than a region can be (its
steady part, the trims and the velocity window) gives no F–V point, and the finding says so
with both lengths and what would give one, instead of reading as lost data ("gaps"). The
truth bench (``tests.truth``): short, fast strokes with no gap in the run."""

from __future__ import annotations

import re

import pytest

from rigctl.analysis import AnalysisOptions, analyze_run
from tests.truth.bench import Artefacts, generate
from tests.truth.plan import Segment, _hold, _move, timed

#: ±5 mm strokes at 0.4 m/s with 100 m/s² ramps: a 21 ms cruise (the stroke less v²/a, at v),
#: and 0.05 m/s strokes of 40 mm beside them (0.8 s of cruise: regions)
SHORT = (0.4, 0.010)
LONG = (0.05, 0.040)
ACCEL = 100.0
CURRENT_A = 1.5


def _plan():
    segs = [_hold(0.0, 0.25, CURRENT_A, "1", "g"), _move(0.0, -0.02, CURRENT_A, "1", "g")]
    for v, stroke in (SHORT, LONG):
        for sign in (1.0, -1.0):
            x0, x1 = (-0.02, -0.02 + stroke) if sign > 0 else (-0.02 + stroke, -0.02)
            name = "compression" if sign > 0 else "rebound"
            segs.append(
                Segment("stroke", f"{name} {v:g}", x0, x1, v, ACCEL, 0.1, CURRENT_A, "1", "g")
            )
    segs.append(_move(-0.02, 0.0, CURRENT_A, "1", "g"))
    return timed("truth-short", "short fast strokes", segs)


@pytest.fixture(scope="module")
def analysed(tmp_path_factory):
    path = tmp_path_factory.mktemp("short") / "short.mcap"
    run = generate(path, _plan(), 2000.0, Artefacts(), seed=9)
    return analyze_run(run.path, AnalysisOptions(model=False))


def test_a_phase_too_short_for_a_region_is_said_with_its_length(analysed):
    said = [f.message for f in analysed.findings if "shorter than the" in f.message]
    assert len(said) == 2, [f.message for f in analysed.findings]  # both short strokes
    m = re.search(r"lasts (\d+) ms, shorter than the (\d+) ms a region needs", said[0])
    assert m is not None, said[0]
    cruise_ms = (SHORT[1] - SHORT[0] ** 2 / ACCEL) / SHORT[0] * 1e3
    assert abs(int(m.group(1)) - cruise_ms) <= 1.0, (said[0], cruise_ms)
    assert int(m.group(2)) > int(m.group(1))
    assert "gap" not in said[0] and "a longer stroke or a lower speed" in said[0]
    # the long strokes beside them give their points
    assert (analysed.fv["status"] == "ok").sum() >= 2

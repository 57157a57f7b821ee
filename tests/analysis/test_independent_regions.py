"""Constant-velocity regions on independent runs with a bench's imperfections (``tests/truth``):
spring strokes without markers cut by lost samples.

The truth is the plan: each stroke's constant-velocity part (``GeneratedRun.windows``) is one
region; the servo ripple's frequency and amplitude are the bench's (``Artefacts``); the stroke
length and speed of the spring cycles are the plan's.
"""

from __future__ import annotations

import pytest

from tests.analysis import _independent as T
from tests.truth.plan import SPRING_SPEED, SPRING_STROKES


def test_spring_without_markers_has_one_rate_per_selection(tmp_path_factory):
    """Spring cycles without markers, their strokes cut by lost samples: one rate per
    accumulator selection at the plan's speed (the pieces' measured speeds differ by µm/s),
    and the stroke time that of the whole stroke (2 L at 18 mm/s), not of a piece."""
    run, an = T.analysed("spring-2k-no-markers-gaps", tmp_path_factory)
    assert run.gaps, "the run must have lost samples"
    rates = an.headline.spring
    assert sorted(rates["accumulators"]) == sorted(SPRING_STROKES), rates
    for r in rates.itertuples():
        assert r.speed_m_s == pytest.approx(SPRING_SPEED, rel=1e-3)
        stroke_s = 2 * SPRING_STROKES[r.accumulators] / SPRING_SPEED
        assert r.stroke_time_s == pytest.approx(stroke_s, rel=0.1), r
        assert r.status == "ok", r

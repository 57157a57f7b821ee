"""Constant-velocity regions on independent runs with a bench's imperfections (``tests/truth``):
a servo valve's ripple on the actuator, a noisy CVV current monitor without segment markers,
and spring strokes without markers cut by lost samples.

The truth is the plan: each stroke's constant-velocity part (``GeneratedRun.windows``) is one
region; the servo ripple's frequency and amplitude are the bench's (``Artefacts``); the stroke
length and speed of the spring cycles are the plan's.
"""

from __future__ import annotations

import re

import pandas as pd
import pytest

from tests.analysis import _independent as T
from tests.truth.plan import SPRING_SPEED, SPRING_STROKES


def _regions_per_window(run, regions) -> tuple[set[int], dict[int, int]]:
    """(the measuring windows, the regions lying in each)."""
    kinds = T.kinds(run)
    hit: dict[int, int] = {}
    for r in regions.itertuples():
        w = run.window_of(float(r.t_start_s), float(r.t_end_s), kinds=kinds)
        if w is not None:
            hit[w.segment] = hit.get(w.segment, 0) + 1
    return {w.segment for w in run.windows(kinds)}, hit


@pytest.mark.slow
def test_servo_ripple_keeps_every_stroke_one_region(tmp_path_factory):
    """5 µm at 73 Hz (±2.3 mm/s): every stroke at 18-100 mm/s is one region, not lost or cut
    into pieces, and a finding names the ripple (frequency within 0.5 Hz, displacement
    amplitude within 15 %: the sensor's filter and the estimate's leakage)."""
    run, an = T.analysed("ripple-1k", tmp_path_factory)
    wanted, hit = _regions_per_window(run, an.regions)
    assert set(hit) == wanted, f"strokes without a region: {sorted(wanted - set(hit))}"
    assert all(n == 1 for n in hit.values()), {k: n for k, n in hit.items() if n > 1}
    said = [f.message for f in an.findings if "periodic ripple" in f.message]
    assert len(said) == 1, said
    m = re.search(r"at ([\d.]+) Hz .*±([\d.]+) µm", said[0])
    assert m is not None, said[0]
    art = run.artefacts
    assert abs(float(m.group(1)) - art.servo_ripple_Hz) <= 0.5
    assert abs(float(m.group(2)) * 1e-6 - art.servo_ripple_m) <= 0.15 * art.servo_ripple_m
    rates = an.headline.spring
    assert list(rates["direction"]) == ["compression", "rebound"], rates
    assert list(rates["status"]) == ["ok", "ok"], rates
    # and none on a run without one
    _, plain = T.analysed("spring-2k", tmp_path_factory)
    assert not [f for f in plain.findings if "periodic ripple" in f.message]


def test_a_run_read_in_blocks_finds_the_ripple_as_the_whole_run_does(tmp_path_factory):
    """The same ripple run read in blocks: each block finds the ripple in its own velocity and
    judges steadiness on its period, so the strokes are the same regions and the F–V table is
    the whole run's (before, the blocks looked for no ripple and cut every stroke)."""
    from rigctl.analysis.pipeline import AnalysisOptions, analyze_in_blocks

    run, whole = T.analysed("ripple-1k", tmp_path_factory)
    blocks = analyze_in_blocks(run.path, AnalysisOptions(model=False))
    wanted, hit = _regions_per_window(run, blocks.regions)
    assert set(hit) == wanted and all(n == 1 for n in hit.values()), hit
    cols = ["t_start_s", "t_end_s", "velocity_m_s", "force_N", "force_se_N", "status"]
    pd.testing.assert_frame_equal(
        blocks.fv[cols].reset_index(drop=True), whole.fv[cols].reset_index(drop=True)
    )
    said = [f.message for f in blocks.findings if "periodic ripple" in f.message]
    assert said == [f.message for f in whole.findings if "periodic ripple" in f.message]


@pytest.mark.slow
def test_noisy_current_without_markers_does_not_cut_strokes(tmp_path_factory):
    """12 mA rms and 50 mA peak-to-peak PWM ripple on the measured current, no segment
    markers: the level detector's threshold follows the measured noise, so each stroke (and
    constant-velocity move) is one region, and a finding says which noise was used."""
    run, an = T.analysed("damping-1k-no-markers-noisy-current", tmp_path_factory)
    wanted, hit = _regions_per_window(run, an.regions)
    assert all(n == 1 for n in hit.values()), {k: n for k, n in hit.items() if n > 1}
    assert set(hit) == wanted, f"windows without a region: {sorted(wanted - set(hit))}"
    said = [f.message for f in an.findings if "measured CVV current has" in f.message]
    assert len(said) == 1, said
    # the channel's noise as measured: 12 mA of white noise and a 50 mA triangle (14.4 mA
    # rms) seen through sample-to-sample differences, between the two and their sum
    m = re.search(r"has ([\d.]+) mA rms", said[0])
    assert m is not None and 12.0 <= float(m.group(1)) <= 12.0 + 14.4, said[0]


def test_spring_without_markers_has_one_rate_per_selection(tmp_path_factory):
    """Spring cycles without markers, their strokes cut by lost samples: one rate per
    accumulator selection at the plan's speed (the pieces' measured speeds differ by µm/s),
    and the stroke time that of the whole stroke (2 L at 18 mm/s), not of a piece."""
    run, an = T.analysed("spring-2k-no-markers-gaps", tmp_path_factory)
    assert run.gaps, "the run must have lost samples"
    rates = an.headline.spring
    assert sorted(rates["accumulators"].unique()) == sorted(SPRING_STROKES), rates
    # one rate per selection and direction
    assert len(rates) == 2 * len(SPRING_STROKES), rates
    assert (rates.groupby("accumulators")["direction"].nunique() == 2).all(), rates
    for r in rates.itertuples():
        assert r.speed_m_s == pytest.approx(SPRING_SPEED, rel=1e-3)
        stroke_s = 2 * SPRING_STROKES[r.accumulators] / SPRING_SPEED
        assert r.stroke_time_s == pytest.approx(stroke_s, rel=0.1), r
        assert r.status == "ok", r

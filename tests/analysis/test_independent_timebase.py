"""The DAQ time base on independent truth runs (``tests/truth``): time stamps that jitter about
the sample clock (a logger stamping in software), the same with a clock set while recording and
samples lost, and float32-second stamps whose median step is not the rate."""

from __future__ import annotations

import re

import numpy as np
import pytest

from tests.analysis import _independent as T
from tests.truth import runs


def _said(analysis) -> str:
    return " ".join(" ".join(f.message.split()) for f in analysis.findings)


def _daq_rate(analysis):
    return next(c for c in analysis.constants.table if c.name == "daq_rate")


def _ok_fv(run, analysis):
    fv = analysis.fv
    ok = fv[T.claims_ok(fv)]
    inside = [i for i, r in enumerate(ok.itertuples()) if run.window_of(r.t_start_s, r.t_end_s)]
    return ok.iloc[inside]


def _velocity_errors(run, fv) -> np.ndarray:
    """Each row's velocity relative to its window's programmed one, less 1."""
    out = []
    for r in fv.itertuples(index=False):
        w = run.window_of(float(r.t_start_s), float(r.t_end_s))
        out.append(float(r.velocity_m_s) / w.velocity_m_s - 1.0)
    return np.array(out)


def test_jittering_stamps_are_analysed_on_the_counter_time_base_and_said(tmp_path_factory):
    """1 kHz, every stamp 0.2 ms rms off its sample's time (clipped at 0.44 ms), the counter
    and the 1000 Hz record exact: the run is analysed on the counter × the fitted period (said,
    with the jitter's size), and its F–V points are ok and within their bars of the truth at
    the programmed velocities; no step is reported as a clock step or a gap."""
    run, an = T.analysed("damping-1k-stamp-jitter", tmp_path_factory)
    said = _said(an)
    m = re.search(r"the stamps scatter about the counter's line by ([\d.]+) µs rms", said)
    assert m, said
    # the clipped normal's rms: 0.2 ms · 0.94 (clipped at 2.2 σ)
    assert float(m.group(1)) == pytest.approx(runs.STAMP_JITTER_S * 0.94e6, rel=0.1)
    assert "sample counter × the period fitted to the stamps" in said
    assert "of the DAQ time off its period" not in said
    rate = _daq_rate(an)
    assert rate.value == 1000.0 and rate.source == "run metadata 'rig'"
    ok = _ok_fv(run, an)
    # 3 speeds each way at one current
    assert len(ok) >= 6, an.fv[["t_start_s", "velocity_m_s", "status"]]
    assert not T.fv_misses(run, ok)
    assert np.abs(_velocity_errors(run, ok)).max() < 2e-3


def test_a_clock_step_and_lost_samples_among_jittering_stamps_are_still_found(
    tmp_path_factory,
):
    """The jittering logger's clock is set 5 ms forward at 2 s and 3 stretches of samples are
    lost: the jitter is recognised, the clock step is still said as one step of the clock
    (+5 ms at 2 s), the lost samples as lost, and the F–V points stay within their bars."""
    run, an = T.analysed("damping-1k-stamp-jitter-clock-step-gaps", tmp_path_factory)
    said = _said(an)
    assert "the 1 clock jump(s) among them stay in it" in said, said
    m = re.search(
        r"1 step\(s\) of the DAQ time off its period .* the largest \+([\d.]+) ms, the first "
        r"at t = ([\d.]+) s\): a clock set or stepped",
        said,
    )
    assert m, said
    assert float(m.group(1)) == pytest.approx(5.0, abs=0.5)
    assert float(m.group(2)) == pytest.approx(2.0, abs=0.01)
    assert len(an.gaps) == 3 and re.search(r"samples? lost", said), said
    ok = _ok_fv(run, an)
    assert len(ok) >= 4 and not T.fv_misses(run, ok)


def test_float32_stamps_keep_the_recorded_rate(tmp_path_factory):
    """5 kHz stamped in float32 seconds 60 s after the logger started: the steps take a few
    values 3.8 µs apart and their median is 0.8 % off the period, but their mean over the run
    is the recorded 5000 Hz to 1e-7: the record is kept, nothing says otherwise, and the
    velocities are the programmed ones (a 0.8 % rate error would move each by as much)."""
    run, an = T.analysed("damping-5k-float32-stamps", tmp_path_factory)
    rate = _daq_rate(an)
    assert rate.value == 5000.0 and rate.source == "run metadata 'rig'"
    said = _said(an)
    assert "DAQ rate" not in said and "jitter" not in said, said
    ok = _ok_fv(run, an)
    assert len(ok) >= 6 and not T.fv_misses(run, ok)
    assert np.abs(_velocity_errors(run, ok)).max() < 2e-3


def test_jittering_stamps_are_not_analysed_in_blocks(tmp_path_factory):
    """The counter's line is fitted to the whole run's stamps: read in blocks, the run is
    refused with the reason and what to do, not analysed block by block into empty tables."""
    from rigctl.analysis.pipeline import AnalysisOptions, analyze_in_blocks
    from rigctl.errors import AnalysisError

    run = runs.get("damping-1k-stamp-jitter", tmp_path_factory)
    with pytest.raises(AnalysisError, match=r"jitter .* analyse it whole \(--read whole\)"):
        analyze_in_blocks(run.path, AnalysisOptions(model=False), block_s=1.0)

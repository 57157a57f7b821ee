"""The reference model driven block by block gives the samples of one call over the whole run."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from rigctl.analysis import model_comparison as M
from rigctl.analysis.pipeline import AnalysisOptions, analyze_run
from rigctl.errors import AnalysisError

SAMPLE_RUNS = Path(__file__).resolve().parents[2] / "sample_runs"
RUNS = ["20261216T190022Z-smoke.mcap", "20261216T190151Z-damping-short.mcap"]  # the 2nd: 77 gaps
FIELDS = ("force", "delta_p", "p_strut", "spring_force", "friction", "scored")


@pytest.fixture(scope="module")
def runs():
    return {name: analyze_run(SAMPLE_RUNS / name, AnalysisOptions()) for name in RUNS}


def _inputs(an):
    setup = an.model.setup
    return an.samples, an.kinematics.velocity, an.kinematics.block, setup, an.rate_hz


def _in_blocks(samples, velocity, block, setup, rate, cuts, overlap):
    """Drive the model over the rows between ``cuts``, each block handed over with
    ``overlap`` rows on each side (as a block read with overlap is)."""
    edges = [0, *cuts, len(samples)]
    parts, carry, findings = [], None, []
    for k, (a, b) in enumerate(itertools.pairwise(edges)):
        lo, hi = max(a - overlap, 0), min(b + overlap, len(samples))
        run, f = M.run_model(
            samples.iloc[lo:hi],
            velocity[lo:hi],
            block[lo:hi],
            setup,
            rate,
            core=slice(a - lo, b - lo),
            reach=hi - lo,
            carry=carry,
            final=k == len(edges) - 2,
        )
        parts.append(run)
        carry = run.carry
        findings += f
    return parts, findings


@pytest.mark.parametrize("name", RUNS)
@pytest.mark.parametrize("n_blocks", [2, 7])
def test_the_model_in_blocks_is_one_call_over_the_run(runs, name, n_blocks):
    an = runs[name]
    samples, velocity, block, setup, rate = _inputs(an)
    whole, whole_findings = M.run_model(samples, velocity, block, setup, rate)
    n = len(samples)
    # uneven cuts, one a sample after a gap's edge when the run has gaps
    cuts = sorted({int(n * k / n_blocks) + 3 * k for k in range(1, n_blocks)})
    jumps = np.nonzero(np.diff(block) != 0)[0] + 1
    if jumps.size > 5:
        cuts = sorted({*cuts, int(jumps[5]) + 1})
    parts, findings = _in_blocks(samples, velocity, block, setup, rate, cuts, overlap=40)
    assert sum(len(p.force) for p in parts) == n
    for name_ in FIELDS:
        joined = np.concatenate([getattr(p, name_) for p in parts])
        np.testing.assert_array_equal(joined, getattr(whole, name_), err_msg=name_)
    assert findings == whole_findings


def _with_missing(an, rows: slice, channel: str):
    samples = an.samples.copy()
    values = samples[channel].to_numpy(dtype=float).copy()
    values[rows] = np.nan
    samples[channel] = values
    return samples


@pytest.mark.parametrize("channel", ["displacement", "cvv_current"])
def test_a_stretch_bridged_across_a_block_edge_is_bridged_as_in_one_call(runs, channel):
    """Missing samples on both sides of a cut, and a cut inside a stretch longer than the
    overlap: the model's inputs are interpolated between the whole run's neighbours."""
    an = runs[RUNS[0]]
    _, velocity, block, setup, rate = _inputs(an)
    n = len(an.samples)
    cut = n // 2
    samples = _with_missing(an, slice(cut - 30, cut + 25), channel)
    whole, whole_findings = M.run_model(samples, velocity, block, setup, rate)
    assert any("bridged" in f.message and f.severity == "warning" for f in whole_findings)
    # the stretch is longer than the overlap read before the cut: its left neighbour comes
    # from the block before
    parts, findings = _in_blocks(samples, velocity, block, setup, rate, [cut, cut + 10], 40)
    for name_ in FIELDS:
        joined = np.concatenate([getattr(p, name_) for p in parts])
        np.testing.assert_array_equal(joined, getattr(whole, name_), err_msg=name_)
    assert findings == whole_findings


def test_a_stretch_past_the_rows_read_is_refused(runs):
    an = runs[RUNS[0]]
    _, velocity, block, setup, rate = _inputs(an)
    n = len(an.samples)
    cut = n // 2
    samples = _with_missing(an, slice(cut - 10, cut + 100), "displacement")
    with pytest.raises(AnalysisError, match="run past the samples read") as info:
        _in_blocks(samples, velocity, block, setup, rate, [cut], overlap=40)
    assert info.value.field == "displacement"


def _edges(n: int, n_blocks: int) -> list[int]:
    return sorted({int(n * k / n_blocks) + 3 * k for k in range(1, n_blocks)})


@pytest.mark.parametrize("piece", [None, 1000])
@pytest.mark.parametrize("name", RUNS)
def test_the_comparison_in_blocks_is_that_of_the_run_whole(runs, name, piece, monkeypatch):
    """The error figures from the blocks' own rows equal the whole run's, also when the sums
    run over several pieces (``piece``: a piece shorter than a block, so that pieces span
    block edges); and those of the run in one piece are numpy's mean, max and range of the
    scored errors."""
    if piece is not None:
        monkeypatch.setattr(M, "SUM_PIECE", piece)
    an = runs[name]
    samples, velocity, block, setup, rate = _inputs(an)
    model, _ = M.run_model(samples, velocity, block, setup, rate)
    whole = M.comparison_table(samples, an.segments, an.fv, model, an.piston_area_m2)
    cuts = _edges(len(samples), 5)
    parts, _ = _in_blocks(samples, velocity, block, setup, rate, cuts, overlap=40)
    acc = M.ComparisonStats(an.segments, an.piston_area_m2)
    for (a, b), part in zip(itertools.pairwise([0, *cuts, len(samples)]), parts, strict=True):
        acc.add(samples.iloc[a:b], part)
    pd.testing.assert_frame_equal(acc.table(an.fv), whole, check_exact=True)
    # the figures themselves, from the definition (the overall load-cell force row)
    row = whole[(whole["quantity"] == "force") & (whole["segment_kind"] == "all")].iloc[0]
    meas = samples["force"].to_numpy(dtype=float)
    ok = model.scored & np.isfinite(meas) & np.isfinite(model.force)
    err = meas[ok] - model.force[ok]
    assert row["n"] == ok.sum() > 0.5 * len(samples)
    exact = piece is None
    check = (lambda a, b: a == b) if exact else (lambda a, b: a == pytest.approx(b, rel=1e-12))
    assert check(row["rms_N"], float(np.sqrt(np.mean(err * err))))
    assert check(row["bias_N"], float(np.mean(err)))
    assert row["max_abs_N"] == float(np.max(np.abs(err)))
    assert row["measured_range_N"] == float(np.ptp(meas[ok]))


def test_pieces_of_one_read_bridge_to_the_end_of_the_run_as_one_call(runs):
    """A block driven in pieces: missing displacement from inside the first piece to the end
    of the run is held at the last finite value, as in one call."""
    an = runs[RUNS[0]]
    _, velocity, block, setup, rate = _inputs(an)
    n = len(an.samples)
    samples = _with_missing(an, slice(n - 500, n), "displacement")
    whole, whole_findings = M.run_model(samples, velocity, block, setup, rate)
    edges = [0, n - 700, n - 300, n]
    parts, carry, findings = [], None, []
    for a, b in itertools.pairwise(edges):
        run, f = M.run_model(
            samples,
            velocity,
            block,
            setup,
            rate,
            core=slice(a, b),
            reach=n,
            carry=carry,
            final=b == n,
            read_ends_run=True,
        )
        parts.append(run)
        carry = run.carry
        findings += f
    for name_ in FIELDS:
        joined = np.concatenate([getattr(p, name_) for p in parts])
        np.testing.assert_array_equal(joined, getattr(whole, name_), err_msg=name_)
    assert findings == whole_findings

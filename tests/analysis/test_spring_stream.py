"""The spring table of a run read in blocks (``spring_stream``) is the whole run's
``spring_table``, to the bit, however the samples are cut into blocks and chunks."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from rigctl.analysis import characteristics as C
from rigctl.analysis import spring_stream
from rigctl.analysis.spring_stream import SpringStream

SAMPLE_RUNS = Path(__file__).resolve().parents[2] / "sample_runs"
AREA = 8.042e-4


def _slow_run(seed: int, n: int = 40_000) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Slow strokes over ±20 mm: a linear spring plus noise, with outliers (spikes) and NaN
    readings, accumulator 1 then both; regions of ragged lengths in both directions."""
    rng = np.random.default_rng(seed)
    x = 0.02 * np.sin(np.linspace(0, 6 * np.pi, n))
    p = 6.5e6 + 1.2e8 * x + rng.normal(0, 3e3, n)
    p[rng.integers(0, n, n // 100)] += rng.choice([-1, 1], n // 100) * 6e5  # spikes
    p[rng.integers(0, n, n // 500)] = np.nan
    both = np.arange(n) >= n // 2
    samples = pd.DataFrame(
        {
            "displacement": x,
            "force": p * AREA + rng.normal(0, 5, n),
            "p_strut": p,
            "p_acc1_oil": p,
            "p_acc2_oil": np.where(both, p + 1e3, np.nan),
            "valve1": np.ones(n, bool),
            "valve2": both,
        }
    )
    cuts = np.unique(np.concatenate([[0], np.sort(rng.integers(1, n, 30)), [n]]))
    v = np.gradient(x)
    starts, stops = cuts[:-1], cuts[1:] - rng.integers(0, 50, cuts.size - 1)
    keep = stops > starts
    starts, stops = starts[keep], stops[keep]
    up = v[starts] > 0
    regions = pd.DataFrame(
        {
            "start": starts,
            "stop": stops,
            "velocity_m_s": np.where(up, 0.01, -0.01),
            "direction": np.where(up, "compression", "rebound"),
        }
    )
    return samples, regions


def _assert_same(got: pd.DataFrame, want: pd.DataFrame) -> None:
    pd.testing.assert_frame_equal(got, want, check_exact=True)
    for col in want.columns:
        if want[col].dtype == float:  # the same bits (and -0.0 is not 0.0)
            assert np.array_equal(
                got[col].to_numpy().view(np.int64), want[col].to_numpy().view(np.int64)
            ), col


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize(("chunk", "collect"), [(97, 0), (5_000, 300), (10**7, 10**7)])
def test_blocks_and_chunks_give_the_spring_table_of_the_whole(seed, chunk, collect):
    samples, regions = _slow_run(seed)
    model = samples["p_acc1_oil"].to_numpy() * AREA * 1.01
    want, want_findings = C.spring_table(samples, regions, AREA, model)
    assert len(want) > 20 and (want["n_rejected"] > 0).any()
    assert (want["n_used"] % 2 == 0).any() and (want["n_used"] % 2 == 1).any()
    stream = SpringStream(AREA, chunk=chunk, collect=collect)
    # blocks of uneven sizes, each with the samples it was read with
    edges = [0, 1, 4, 9, 10, 17, len(regions)]
    for a, b in itertools.pairwise(edges):
        stream.add(samples, regions.iloc[a:b].reset_index(drop=True), model)
    got, findings = stream.table()
    _assert_same(got, want)
    assert findings == want_findings
    # the bins per stroke, which the spring rates are fitted from, to the bit as well
    strokes = C.spring_strokes(samples, regions, AREA)
    assert strokes["stroke"].nunique() == len(C.spring_regions(regions))
    _assert_same(stream.strokes(), strokes)


def _median_of(values_by_bin: list[np.ndarray], collect: int, chunk: int) -> np.ndarray:
    """The stream's median of |y| per bin for samples y on x = 0 with a flat line (so the
    residuals are the values themselves)."""
    inv = np.concatenate([np.full(v.size, b) for b, v in enumerate(values_by_bin)])
    y = np.concatenate(values_by_bin)
    stream = SpringStream(AREA, chunk=chunk, collect=collect)
    rec = np.empty(inv.size, spring_stream._RECORD)
    rec["bin"], rec["x"], rec["y"] = inv, 0.0, y
    rec.tofile(stream._file)
    nb = len(values_by_bin)
    zero = np.zeros(nb)
    try:
        return stream._median_abs_residual(zero, zero, zero)
    finally:
        stream.close()


@pytest.mark.parametrize("collect", [0, 7, 10**6])
def test_the_median_is_pandas_group_median_for_odd_even_ties_and_nan(collect):
    rng = np.random.default_rng(3)
    bins = [
        np.array([1.0]),
        np.array([1.0, 2.0]),
        np.array([0.1, 0.7]),  # (0.1 + 0.7) / 2 rounds: pandas' order of the sum matters not
        np.array([np.nan, 5.0, np.nan]),
        np.array([np.nan, np.nan]),  # no value: NaN
        np.array([3.0, 3.0, 3.0, 3.0]),  # ties
        np.array([1e-300, 1e300]),  # the two middle values far apart in their bits
        np.array([0.0, -0.0, 2.0]),
        np.round(rng.normal(size=1001), 2),  # odd, with repeats
        rng.normal(size=1000) * 10.0 ** rng.integers(-5, 5, 1000),  # even, many octaves
        np.concatenate([rng.normal(size=999), [np.inf]]),  # not finite: not a sample
    ]
    y = np.concatenate(bins)
    want = (
        pd.Series(np.where(np.isfinite(y), np.abs(y), np.nan))
        .groupby(np.concatenate([np.full(v.size, b) for b, v in enumerate(bins)]))
        .median()
        .to_numpy()
    )
    for chunk in (1, 13, 10**6):
        got = _median_of(bins, collect, chunk)
        assert np.array_equal(got, want, equal_nan=True)


def test_a_sample_run_in_blocks_and_small_chunks_has_the_whole_runs_spring_table(monkeypatch):
    """The recorded spring run, cut into 2-s blocks and read back 1000 samples at a time,
    gathering at most 50 values: ``rigctl analyze``'s spring table of the whole run."""
    from rigctl.analysis.pipeline import analyze_run, characterise_in_blocks

    name = SAMPLE_RUNS / "20261216T190053Z-spring-short.mcap"
    whole = analyze_run(name)
    monkeypatch.setattr(spring_stream, "CHUNK_SAMPLES", 1000)
    monkeypatch.setattr(spring_stream, "COLLECT_VALUES", 50)
    blocks = characterise_in_blocks(name, block_s=2.0)
    assert len(blocks.blocks) >= 3 and len(whole.spring) > 20
    _assert_same(blocks.spring, whole.spring)
    _assert_same(
        blocks.spring_strokes, C.spring_strokes(whole.samples, whole.regions, whole.piston_area_m2)
    )


def test_the_scratch_file_is_removed(tmp_path):
    samples, regions = _slow_run(0, 5_000)
    stream = SpringStream(AREA, scratch_dir=tmp_path)
    stream.add(samples, regions)
    assert len(list(tmp_path.iterdir())) == 1
    stream.table()
    assert not list(tmp_path.iterdir())
    with SpringStream(AREA, scratch_dir=tmp_path) as other:
        other.add(samples, regions)
    assert not list(tmp_path.iterdir())

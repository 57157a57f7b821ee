"""The shortcuts that make long runs faster and leaner give what the plain computation gives."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from rigctl.analysis.conditioning import _bandwidth, condition_channels
from rigctl.analysis.fv import _median
from rigctl.analysis.model_comparison import segment_kind_of_samples
from rigctl.analysis.pipeline import analyze_run, analyze_samples
from rigctl.recording import load_run

SAMPLE_RUNS = Path(__file__).resolve().parents[2] / "sample_runs"


def _sg_derivative(window: int, polyorder: int, dt: float) -> np.ndarray:
    """Savitzky–Golay first-derivative coefficients from their definition: the slope at the
    centre of the least-squares polynomial through the window (Schafer 2011, eq. 3)."""
    half = window // 2
    k = np.arange(-half, half + 1, dtype=float)
    vander = np.vander(k, polyorder + 1, increasing=True)  # columns 1, k, k^2, ...
    pinv = np.linalg.pinv(vander)
    return pinv[1] / dt  # the k^1 coefficient of the fit, per second


@pytest.mark.parametrize(
    ("window", "rate_hz", "f_max"),
    [(25, 2000.0, 400.0), (41, 2000.0, None), (81, 2000.0, 400.0), (13, 1000.0, None)],
)
def test_bandwidth_is_the_first_grid_frequency_below_minus_3_db(window, rate_hz, f_max):
    dt = 1.0 / rate_hz
    h = _sg_derivative(window, 2, dt)
    half = window // 2
    k = np.arange(-half, half + 1)
    top = rate_hz / 2 if f_max is None else min(f_max, rate_hz / 2)
    f = np.linspace(top / 2000.0, top, 2000)
    # the DTFT of the coefficients against the ideal differentiator's gain 2πf
    gain = np.abs(
        np.cos(2 * np.pi * np.outer(f, k) * dt) @ h
        + 1j * (np.sin(2 * np.pi * np.outer(f, k) * dt) @ h)
    ) / (2 * np.pi * f)
    first = f[np.argmax(gain < 1 / math.sqrt(2))]
    assert _bandwidth(window, 2, rate_hz, f_max) == pytest.approx(first, abs=top / 2000.0)


def test_median_is_numpys_for_odd_even_and_nan():
    rng = np.random.default_rng(5)
    for n in [1, 2, 3, 4, 5, 10, 11, 999, 1000]:
        for _ in range(20):
            a = np.round(rng.normal(size=n), 1)  # repeated values too
            assert _median(a) == np.median(a)
            a[rng.integers(0, n)] = np.nan
            assert math.isnan(_median(a))


def test_segment_kind_codes_later_segment_wins():
    t = np.arange(10.0)
    segments = pd.DataFrame(
        {"t_start_s": [0.0, 2.0, 5.0], "t_end_s": [6.0, 3.0, np.nan], "kind": ["a", "b", "a"]}
    )
    codes, names = segment_kind_of_samples(t, segments)
    kinds = [names[c] for c in codes]
    # 0-6 a, then 2-3 b over it, then 5 to the last sample a again (no end marker)
    assert kinds == ["a", "a", "b", "b", "a", "a", "a", "a", "a", "a"]
    codes, names = segment_kind_of_samples(t, pd.DataFrame())
    assert names == [""] and not codes.any()


def test_unchanged_channels_are_not_copied():
    run = load_run(SAMPLE_RUNS / "20261216T190120Z-damping-short.mcap")
    out, _ = condition_channels(run.samples, 1000.0, filters={}, ranges={})
    for name in ("force", "displacement", "p_strut"):
        assert np.shares_memory(out[name].to_numpy(), run.samples[name].to_numpy())
    lo, hi = np.nanmin(run.samples["force"]), np.nanmax(run.samples["force"])
    out, _ = condition_channels(run.samples, 1000.0, filters={}, ranges={"force": (lo, hi)})
    assert not np.shares_memory(out["force"].to_numpy(), run.samples["force"].to_numpy())
    assert np.isnan(out["force"].to_numpy()).sum() >= 2  # both range ends read as clipped


def test_analyze_run_equals_analyze_samples_of_the_loaded_tables():
    path = SAMPLE_RUNS / "20261216T190151Z-damping-short.mcap"
    run = load_run(path)
    whole = analyze_samples(
        run.samples,
        run.segments,
        run.metadata,
        events=run.events,
        commands=run.commands,
        gaps=run.gaps,
        reader_warnings=list(run.warnings),
        path=path,
        conditions=run.conditions,
    )
    handed_over = analyze_run(path)
    pd.testing.assert_frame_equal(handed_over.samples, whole.samples, check_exact=True)
    for name, table in whole.tables().items():
        pd.testing.assert_frame_equal(handed_over.tables()[name], table, check_exact=True)
    assert len(run.samples) == len(whole.samples)  # the caller's table is left as it was

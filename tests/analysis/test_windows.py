"""The compiled sliding-window means against their definition, window by window."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from rigctl.analysis._windows import level_differences, window_means


def _mean(values: np.ndarray) -> float:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # an all-NaN window: NaN
        return float(np.nanmean(values)) if values.size else float("nan")


def _channel(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    y = 0.3 * rng.integers(0, 4, size=n) + 1e-3 * rng.normal(size=n)
    y[rng.integers(0, n, size=n // 6)] = np.nan
    y[n // 3 : n // 3 + 12] = np.nan  # a gap longer than the windows
    return y


@pytest.mark.parametrize("w", [1, 2, 5, 9, 400])
def test_window_means_are_the_means_of_each_window(w: int) -> None:
    y = _channel(300, w)
    back, fwd = window_means(y, w)
    n = y.size
    for k in range(n):
        assert back[k] == pytest.approx(
            _mean(y[max(0, k - w + 1) : k + 1]), rel=1e-12, abs=1e-12, nan_ok=True
        )
        assert fwd[k] == pytest.approx(_mean(y[k : k + w]), rel=1e-12, abs=1e-12, nan_ok=True)
    if w <= 12:  # a window inside the gap holds no value
        assert np.isnan(back[n // 3 + 11]) and np.isnan(fwd[n // 3])


@pytest.mark.parametrize("h", [2, 3, 8, 500])
def test_level_differences_are_after_less_before(h: int) -> None:
    y = _channel(250, 10 + h)
    d, enough = level_differences(y, h)
    for k in range(y.size):
        after, before = y[k : k + h], y[max(0, k - h) : k]
        n_after, n_before = int(np.isfinite(after).sum()), int(np.isfinite(before).sum())
        want = _mean(after) - _mean(before)
        assert d[k] == pytest.approx(want, rel=1e-9, abs=1e-12, nan_ok=True)
        assert bool(enough[k]) == (n_after >= h // 2 and n_before >= h // 2)


def test_empty_and_one_sample() -> None:
    assert [a.size for a in window_means(np.zeros(0), 3)] == [0, 0]
    back, fwd = window_means(np.array([0.7]), 3)
    assert back[0] == fwd[0] == 0.7
    d, enough = level_differences(np.array([0.7]), 2)
    assert np.isnan(d[0]) and not enough[0]

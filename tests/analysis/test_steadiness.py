"""The steadiness test of region finding (compiled) and the filling of short holes give what
their definitions give, sample by sample, written out as plain loops."""

from __future__ import annotations

import numpy as np
import pytest

from rigctl.analysis._steady import steady_samples
from rigctl.analysis.regions import _fill_short_holes


def _steady_by_definition(
    v: np.ndarray, window: int, rel_tol: float, abs_tol: float, still: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sample i is steady when it moves (finite, |v| > still) and every sample of its window
    (``i - window // 2`` ... ``+ window - 1``, cut to the run; scipy.ndimage's window of that
    size) is finite and max - min < max(rel_tol·|v_i|, abs_tol)."""
    n = v.size
    steady = np.zeros(n, dtype=bool)
    moving = np.zeros(n, dtype=bool)
    sign = np.zeros(n, dtype=np.int8)
    for i in range(n):
        if not np.isfinite(v[i]):
            continue
        moving[i] = abs(v[i]) > still
        sign[i] = 1 if v[i] > 0 else -1 if v[i] < 0 else 0
        w = v[max(0, i - window // 2) : min(n, i - window // 2 + window)]
        if np.isfinite(w).all():
            steady[i] = moving[i] and w.max() - w.min() < max(rel_tol * abs(v[i]), abs_tol)
    return steady, moving, sign


@pytest.mark.parametrize("window", [1, 2, 3, 4, 7, 8, 25])
def test_steady_samples_follow_the_definition(window):
    rng = np.random.default_rng(window)
    for _ in range(40):
        n = int(rng.integers(0, 60))
        # coarse values: ties inside a window, exact zeros, values at the threshold
        v = np.round(rng.normal(0.0, 1.0, n), 1)
        v[rng.random(n) < 0.1] = np.nan
        v[rng.random(n) < 0.03] = np.inf
        v[rng.random(n) < 0.03] = -np.inf
        got = steady_samples(v, window, 0.3, 0.4, 0.2)
        want = _steady_by_definition(v, window, 0.3, 0.4, 0.2)
        for g, w, name in zip(got, want, ("steady", "moving", "sign"), strict=True):
            np.testing.assert_array_equal(g, w, err_msg=name)


def test_a_plateau_with_a_step_is_steady_except_around_the_step():
    v = np.concatenate([np.full(50, 0.1), np.full(50, 0.2)])
    steady, moving, sign = steady_samples(v, 11, 0.03, 1e-3, 1e-3)
    assert moving.all() and (sign == 1).all()
    # a window of 11 holds the step for the 5 samples before it and the 5 from it on
    assert steady[:45].all() and steady[55:].all() and not steady[45:55].any()


def _fill_by_definition(steady, moving, length, block, cond, sign):
    """Each maximal run of non-steady samples shorter than ``length``, with steady samples on
    both sides in one block, condition and direction and every sample of it moving, becomes
    steady."""
    out = steady.copy()
    n = steady.size
    i = 0
    while i < n:
        if steady[i]:
            i += 1
            continue
        j = i
        while j < n and not steady[j]:
            j += 1
        if i > 0 and j < n and j - i < length:
            lo, hi = i - 1, j
            if (
                block[lo] == block[hi]
                and cond[lo] == cond[hi]
                and sign[lo] == sign[hi]
                and moving[i:j].all()
            ):
                out[i:j] = True
        i = j
    return out


def test_short_holes_are_filled_as_defined():
    rng = np.random.default_rng(5)
    for _ in range(200):
        n = int(rng.integers(0, 80))
        steady = rng.random(n) < 0.7
        moving = rng.random(n) < 0.9
        block = np.cumsum(rng.random(n) < 0.05)
        cond = np.cumsum(rng.random(n) < 0.05)
        sign = np.where(rng.random(n) < 0.9, 1, -1).astype(np.int8)
        length = int(rng.integers(1, 6))
        got = _fill_short_holes(steady, moving, length, block, cond, sign)
        want = _fill_by_definition(steady, moving, length, block, cond, sign)
        np.testing.assert_array_equal(got, want)

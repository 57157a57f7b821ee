"""Means over sliding windows of a long channel, compiled (numba): the CVV current's level
detector and its settling test (``regions``) on an hour of samples.

The same arithmetic as the NumPy form they replace, to the bit: each window's sum is the
difference of two running sums of the finite values (``np.cumsum``, which adds in order), and
its count the difference of two running counts, at the same indices (a window reaching past an
end is cut there). Here each running sum is carried by its own accumulator, advanced by the same
additions in the same order, so it takes the values ``np.cumsum`` gives, without the 7 million
element arrays NumPy needs for the sums, their shifted copies and the temporaries between them
(on an hour at 2 kHz the NumPy form spent more in allocating and filling memory than in the
additions).

Both kernels take a contiguous read-only float64 array (one compiled signature: pandas'
columns are read-only) and divide by a zero count to NaN (``error_model="numpy"``), as NumPy
does under ``errstate(invalid="ignore", divide="ignore")``.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def _take(y: np.ndarray, j: int, s: float, c: int) -> tuple[float, int]:  # pragma: no cover
    """A running sum and count of the finite values with ``y[j]`` added (when finite)."""
    v = y[j]
    if v == v:
        return s + v, c + 1
    return s, c


@njit(cache=True, error_model="numpy")
def _window_means_kernel(
    y: np.ndarray, w: int, back: np.ndarray, fwd: np.ndarray
) -> None:  # pragma: no cover - compiled
    n = y.size
    # (s, c) pairs: the running sum and count of the finite values before an index j (cs[j],
    # ws[j] of the NumPy form), one pair per index the windows need
    s_hi, c_hi = 0.0, 0  # cs[k + 1]
    s_lo, c_lo = 0.0, 0  # cs[max(0, k + 1 - w)]
    for k in range(n):
        s_hi, c_hi = _take(y, k, s_hi, c_hi)
        if k + 1 - w > 0:
            s_lo, c_lo = _take(y, k - w, s_lo, c_lo)
        back[k] = (s_hi - s_lo) / (c_hi - c_lo)
    s_k, c_k = 0.0, 0  # cs[k]
    s_w, c_w = 0.0, 0  # cs[min(k + w, n)]
    for i in range(min(w, n)):
        s_w, c_w = _take(y, i, s_w, c_w)
    for k in range(n):
        fwd[k] = (s_w - s_k) / (c_w - c_k)
        s_k, c_k = _take(y, k, s_k, c_k)
        if k + w < n:
            s_w, c_w = _take(y, k + w, s_w, c_w)


@njit(cache=True, error_model="numpy")
def _level_differences_kernel(
    y: np.ndarray, h: int, d: np.ndarray, enough: np.ndarray
) -> None:  # pragma: no cover - compiled
    n = y.size
    half = h // 2
    s_b, c_b = 0.0, 0  # cs[max(0, k - h)]
    s_k, c_k = 0.0, 0  # cs[k]
    s_a, c_a = 0.0, 0  # cs[min(k + h, n)]
    for i in range(min(h, n)):
        s_a, c_a = _take(y, i, s_a, c_a)
    for k in range(n):
        n_after = c_a - c_k
        n_before = c_k - c_b
        d[k] = (s_a - s_k) / n_after - (s_k - s_b) / n_before
        enough[k] = n_before >= half and n_after >= half
        s_k, c_k = _take(y, k, s_k, c_k)
        if k + h < n:
            s_a, c_a = _take(y, k + h, s_a, c_a)
        if k + 1 - h > 0:
            s_b, c_b = _take(y, k - h, s_b, c_b)


def _read_only(a: np.ndarray) -> np.ndarray:
    out: np.ndarray = np.ascontiguousarray(a, dtype=np.float64).view()
    out.flags.writeable = False
    return out


def window_means(y: np.ndarray, w: int) -> tuple[np.ndarray, np.ndarray]:
    """(backward, forward): the mean of the finite values of ``y[k-w+1 : k+1]`` and of
    ``y[k : k+w]`` per sample (NaN where a window holds none)."""
    n = int(np.asarray(y).size)
    back = np.empty(n)
    fwd = np.empty(n)
    if n:
        _window_means_kernel(_read_only(y), int(w), back, fwd)
    return back, fwd


def level_differences(y: np.ndarray, h: int) -> tuple[np.ndarray, np.ndarray]:
    """(d, enough): the mean of the finite values of ``y[k : k+h]`` less that of
    ``y[k-h : k]`` per sample (windows cut at the ends; NaN where one holds none), and whether
    both hold at least ``h // 2`` values."""
    n = int(np.asarray(y).size)
    d = np.empty(n)
    enough = np.empty(n, dtype=np.bool_)
    if n:
        _level_differences_kernel(_read_only(y), int(h), d, enough)
    return d, enough

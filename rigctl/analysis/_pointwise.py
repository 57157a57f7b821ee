"""``scipy.ndimage.convolve1d(x, weights, mode="constant")`` at chosen samples only (numba).

The displacement noise needs the smoothed displacement at a subsample of a long run (every
k-th residual); convolving the whole run for it costs a pass and several whole-run arrays. The
value at one sample is that of scipy's ``NI_Correlate1D`` (scipy/ndimage/src/ni_filters.c) with
the reversed weights: for weights symmetric (or antisymmetric) to ``DBL_EPSILON`` it adds the
centre term, then ``(x[i - j] ± x[i + j]) · w[c - j]`` for ``j`` from the half width down to 1;
otherwise the last term first, then the others from the first. The same operations in the same
order give the same bits; a sample whose window leaves the array takes zeros there (``mode=
"constant"``, ``cval=0``).
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: the tolerance of scipy's symmetry test (C's DBL_EPSILON)
_DBL_EPSILON = float(np.finfo(np.float64).eps)


@njit(cache=True)
def _at(x: np.ndarray, k: int) -> float:  # pragma: no cover - compiled
    return x[k] if 0 <= k < x.size else 0.0


@njit(cache=True)
def _correlate_at(
    x: np.ndarray, fw: np.ndarray, symmetric: int, positions: np.ndarray
) -> np.ndarray:  # pragma: no cover - compiled
    size = fw.size
    size1 = size // 2
    size2 = size - size1 - 1
    out = np.empty(positions.size)
    for q in range(positions.size):
        i = positions[q]
        if symmetric > 0:
            acc = _at(x, i) * fw[size1]
            for jj in range(-size1, 0):
                acc += (_at(x, i + jj) + _at(x, i - jj)) * fw[size1 + jj]
        elif symmetric < 0:
            acc = _at(x, i) * fw[size1]
            for jj in range(-size1, 0):
                acc += (_at(x, i + jj) - _at(x, i - jj)) * fw[size1 + jj]
        else:
            acc = _at(x, i + size2) * fw[size1 + size2]
            for jj in range(-size1, size2):
                acc += _at(x, i + jj) * fw[size1 + jj]
        out[q] = acc
    return out


def convolve_at(x: np.ndarray, weights: np.ndarray, positions: np.ndarray) -> np.ndarray:
    """``convolve1d(x, weights, mode="constant")[positions]`` of a 1-D float64 ``x`` and an
    odd number of ``weights``, computed at ``positions`` only."""
    fw = np.ascontiguousarray(np.asarray(weights, dtype=np.float64)[::-1])
    if fw.size % 2 == 0:
        raise ValueError("convolve_at takes an odd number of weights")
    size1 = fw.size // 2
    symmetric = 0
    if fw.size & 1:
        pairs = np.arange(1, size1 + 1)
        if np.all(np.abs(fw[size1 + pairs] - fw[size1 - pairs]) <= _DBL_EPSILON):
            symmetric = 1
        elif np.all(np.abs(fw[size1 + pairs] + fw[size1 - pairs]) <= _DBL_EPSILON):
            symmetric = -1
    return _correlate_at(
        np.ascontiguousarray(x, dtype=np.float64),
        fw,
        symmetric,
        np.ascontiguousarray(positions, dtype=np.int64),
    )

"""The steadiness test of ``regions.find_regions`` in one compiled pass (numba).

A sample is steady when, over a window of ``window`` samples about it, the velocity varies by
less than ``max(rel_tol·|v|, abs_tol)`` and ``|v|`` exceeds the still-stand threshold; a window
reaching a missing velocity is never steady. Written with numpy it takes a maximum and a minimum
filter (``scipy.ndimage``) and a dozen whole-run temporaries; here it is one pass with a
monotonic queue for each extreme (the window's largest and smallest value, exactly: no
arithmetic but the one subtraction the numpy form does, so the same decisions to the bit).

The window is that of ``scipy.ndimage.maximum_filter1d(size=window, mode="nearest")``: samples
``i - window // 2`` to ``i - window // 2 + window - 1``, cut to the run (the nearest-edge
extension repeats an edge sample that the cut window already holds).
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def _steady_kernel(
    v: np.ndarray, window: int, rel_tol: float, abs_tol: float, still: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # pragma: no cover - compiled
    n = v.size
    steady = np.zeros(n, dtype=np.bool_)
    moving = np.zeros(n, dtype=np.bool_)
    sign = np.zeros(n, dtype=np.int8)
    if n == 0:
        return steady, moving, sign
    left = window // 2
    right = window - 1 - left
    # ring buffers (a power of two long, at least window + 1) of the sample indices and values
    # of each queue: values decrease from the front (hi) / increase (lo); a missing velocity is
    # +inf in hi and -inf in lo, so that a window holding one has an infinite spread
    size = 1
    while size < window + 1:
        size *= 2
    mask = size - 1
    qi_hi = np.empty(size, dtype=np.int64)
    qv_hi = np.empty(size)
    qi_lo = np.empty(size, dtype=np.int64)
    qv_lo = np.empty(size)
    h0, h1, l0, l1 = 0, 0, 0, 0  # front and one past the back (counts; position & mask)
    for j in range(n + right):
        if j < n:
            x = v[j]
            fin = np.isfinite(x)
            up = x if fin else np.inf
            down = x if fin else -np.inf
            while h1 > h0 and qv_hi[(h1 - 1) & mask] <= up:
                h1 -= 1
            qi_hi[h1 & mask] = j
            qv_hi[h1 & mask] = up
            h1 += 1
            while l1 > l0 and qv_lo[(l1 - 1) & mask] >= down:
                l1 -= 1
            qi_lo[l1 & mask] = j
            qv_lo[l1 & mask] = down
            l1 += 1
        o = j - right
        if o < 0:
            continue
        first = o - left
        while qi_hi[h0 & mask] < first:
            h0 += 1
        while qi_lo[l0 & mask] < first:
            l0 += 1
        x = v[o]
        if np.isfinite(x):
            ax = abs(x)
            mv = ax > still
            moving[o] = mv
            sign[o] = 1 if x > 0 else (-1 if x < 0 else 0)
            t = rel_tol * ax
            tol = t if t > abs_tol else abs_tol
            steady[o] = mv and (qv_hi[h0 & mask] - qv_lo[l0 & mask]) < tol
    return steady, moving, sign


def steady_samples(
    velocity: np.ndarray, window: int, rel_tol: float, abs_tol: float, still: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(steady, moving, sign) per sample of ``velocity`` [m/s] (NaN: missing): steady as the
    module docstring says, moving = finite and ``|v| > still``, sign of v (int8; 0 where v is
    missing or zero)."""
    v = np.ascontiguousarray(velocity, dtype=np.float64)
    return _steady_kernel(v, max(int(window), 1), float(rel_tol), float(abs_tol), float(still))

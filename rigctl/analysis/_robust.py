"""``fv.robust_mean`` over many sample ranges of one channel at once, compiled (numba).

The same steps as ``fv.robust_mean`` (its docstring has the method), range by range, without
one round of numpy calls per range: a one-hour run has thousands of regions, and each call
costs more in its overhead than in its arithmetic. The means are NumPy's pairwise sums
(``_pairwise_sum``, the algorithm of ``np.add.reduce`` on a contiguous float64 array), so the
averages themselves (``value``) are NumPy's to the bit; the sums of products behind the
standard error, the stds and the slope are plain loops, equal to NumPy's ``einsum`` to
rounding (about 1e-15 relative).

Each kernel is compiled for one set of argument types (numba compiles, and caches, one machine
code per set, ~2 s each): the wrappers hand the kernels read-only views whether the caller's
arrays are writable or not (pandas' columns are read-only), the medians are taken of
contiguous writable arrays, and the two sums are compiled for the one signature they are
declared with (numba would otherwise compile one for each call whose index is the literal ``0``
or a count that starts at it: a literal is a type of its own to numba).
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: columns of ``robust_means``' result
FIELDS = ("value", "se", "n", "n_used", "n_rejected", "n_eff", "std", "std_line", "slope")


#: ``_block_sum`` and ``_pairwise_sum``: a contiguous float64 array and two int64 indices
_SUM_SIGNATURE = "float64(float64[::1], int64, int64)"


@njit(_SUM_SIGNATURE, cache=True)
def _block_sum(a: np.ndarray, lo: int, n: int) -> float:  # pragma: no cover - compiled
    """NumPy's pairwise sum of a[lo:lo+n] for n <= 128 (one block: 8 accumulators)."""
    if n < 8:
        res = 0.0
        for i in range(lo, lo + n):
            res += a[i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    stop = n - (n % 8)
    while i < stop:
        j = lo + i
        r0 += a[j]
        r1 += a[j + 1]
        r2 += a[j + 2]
        r3 += a[j + 3]
        r4 += a[j + 4]
        r5 += a[j + 5]
        r6 += a[j + 6]
        r7 += a[j + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@njit(_SUM_SIGNATURE, cache=True)
def _pairwise_sum(a: np.ndarray, lo: int, n: int) -> float:  # pragma: no cover - compiled
    """Σ a[lo:lo+n] in the order of NumPy's pairwise summation: blocks of at most 128 summed
    by ``_block_sum``, longer spans split in two halves (the first a multiple of 8) whose sums
    are added. Iterative (a recursive compiled function cannot be cached)."""
    if n <= 128:
        return _block_sum(a, lo, n)
    # post-order walk of the split tree: (lo, n, children done?) nodes, partial sums
    node_lo = np.empty(192, dtype=np.int64)
    node_n = np.empty(192, dtype=np.int64)
    node_done = np.empty(192, dtype=np.bool_)
    sums = np.empty(128)
    top, depth = 0, 0
    node_lo[0], node_n[0], node_done[0] = lo, n, False
    top = 1
    while top > 0:
        top -= 1
        lo_, n_, done = node_lo[top], node_n[top], node_done[top]
        if n_ <= 128:
            sums[depth] = _block_sum(a, lo_, n_)
            depth += 1
        elif done:
            depth -= 1
            sums[depth - 1] = sums[depth - 1] + sums[depth]
        else:
            n2 = n_ // 2
            n2 -= n2 % 8
            node_lo[top], node_n[top], node_done[top] = lo_, n_, True
            node_lo[top + 1], node_n[top + 1], node_done[top + 1] = lo_ + n2, n_ - n2, False
            node_lo[top + 2], node_n[top + 2], node_done[top + 2] = lo_, n2, False
            top += 3
    return sums[0]


@njit(cache=True)
def _mean(a: np.ndarray) -> float:  # pragma: no cover - compiled
    return _pairwise_sum(a, 0, a.size) / a.size


@njit(cache=True)
def _median(a: np.ndarray) -> float:  # pragma: no cover - compiled
    """The median of finite values: the middle order statistic, or the mean of the middle two
    (as ``np.median``)."""
    return np.median(a)


@njit(cache=True)
def _sorted_median(a: np.ndarray) -> float:  # pragma: no cover - compiled
    h = a.size // 2
    if a.size % 2:
        return a[h]
    return (a[h - 1] + a[h]) / 2


@njit(cache=True)
def _robust_kernel(
    y: np.ndarray, starts: np.ndarray, stops: np.ndarray, subsample: int, sigmas: float
) -> np.ndarray:  # pragma: no cover - compiled
    nr = starts.size
    out = np.full((nr, 9), np.nan)
    longest = 0  # np.max(stops - starts), as one loop
    for q in range(nr):
        longest = max(longest, stops[q] - starts[q])
    kept = np.empty(longest)
    kk = np.empty(longest)
    for q in range(nr):
        a, b = starts[q], stops[q]
        seg = y[a:b]
        finite = np.isfinite(seg)
        n = int(finite.sum())
        out[q, 2] = n
        if n < 3:
            out[q, 3] = 0
            out[q, 4] = 0
            out[q, 5] = 0.0
            continue
        if n == seg.size:
            yy = seg
            k_all = np.arange(n).astype(np.float64)
        else:
            yy = seg[finite]
            k_all = np.nonzero(finite)[0].astype(np.float64)
        h = n // 2
        kmid = _sorted_median(k_all)
        step = max(1, n // subsample)
        m1 = _median(yy[:h:step].copy())
        m2 = _median(yy[n - h :: step].copy())
        dk = _sorted_median(k_all[n - h :]) - _sorted_median(k_all[:h])
        slope = (m2 - m1) / dk if dk > 0 else 0.0
        sub = np.empty((n + step - 1) // step)
        for j in range(sub.size):
            i = j * step
            sub[j] = yy[i] - slope * (k_all[i] - kmid)
        level = _median(sub)
        for j in range(sub.size):
            i = j * step
            sub[j] = abs(yy[i] - level - slope * (k_all[i] - kmid))
        sigma = 1.4826 * _median(sub)
        if sigma > 0:
            limit = sigmas * sigma
        else:  # np.std of the residuals
            r = yy - level - slope * (k_all - kmid)
            d = r - _mean(r)
            limit = sigmas * np.sqrt(_mean(d * d))
        m = 0
        for i in range(n):
            kc = k_all[i] - kmid
            if not limit > 0 or abs(yy[i] - level - slope * kc) <= limit:
                kept[m] = yy[i]
                kk[m] = kc
                m += 1
        out[q, 3] = m
        out[q, 4] = n - m
        if m < 3:
            out[q, 0] = _pairwise_sum(kept, 0, m) / m if m else np.nan
            out[q, 5] = float(m)
            continue
        value = _pairwise_sum(kept, 0, m) / m
        kmean = _pairwise_sum(kk, 0, m) / m
        skk = 0.0
        sky = 0.0
        for i in range(m):
            kk[i] = kk[i] - kmean
            skk += kk[i] * kk[i]
            sky += kk[i] * (kept[i] - value)
        bb = sky / skk if skk > 0 else 0.0
        denom = 0.0
        lag = 0.0
        sdd = 0.0
        prev = 0.0
        for i in range(m):
            dev = kept[i] - value
            e = dev - bb * kk[i]
            denom += e * e
            if i:
                lag += e * prev
            prev = e
            sdd += dev * dev
        var = denom / max(m - 2, 1)
        rho = lag / denom if denom > 0 else 0.0
        rho = min(max(rho, 0.0), 0.99)
        n_eff = max(1.0, min(float(m), m * (1.0 - rho) / (1.0 + rho)))
        out[q, 0] = value
        out[q, 1] = np.sqrt(var / n_eff)
        out[q, 5] = n_eff
        out[q, 6] = np.sqrt(max(sdd / m, 0.0))
        out[q, 7] = np.sqrt(denom / m)
        out[q, 8] = bb
    return out


@njit(cache=True)
def _nanmean_kernel(
    y: np.ndarray, starts: np.ndarray, stops: np.ndarray
) -> np.ndarray:  # pragma: no cover - compiled
    out = np.full(starts.size, np.nan)
    for q in range(starts.size):
        a, b = starts[q], stops[q]
        zeroed = np.empty(b - a)  # np.where(np.isfinite(seg), seg, 0.0), as one loop
        count = 0
        for i in range(b - a):
            v = y[a + i]
            if np.isfinite(v):
                zeroed[i] = v
                count += 1
            else:
                zeroed[i] = 0.0
        if count:
            out[q] = _pairwise_sum(zeroed, 0, zeroed.size) / count
    return out


def _read_only(a: np.ndarray, dtype: type) -> np.ndarray:
    """``a`` as a contiguous read-only array of ``dtype`` (a view when it already is one)."""
    out: np.ndarray = np.ascontiguousarray(a, dtype=dtype).view()
    out.flags.writeable = False
    return out


def nanmeans(y: np.ndarray, starts: np.ndarray, stops: np.ndarray) -> np.ndarray:
    """``np.nanmean(y[a:b])`` of every range, to the bit (NaN, silently, for a range without a
    finite value)."""
    return _nanmean_kernel(
        _read_only(y, np.float64), _read_only(starts, np.int64), _read_only(stops, np.int64)
    )


def robust_means(
    y: np.ndarray, starts: np.ndarray, stops: np.ndarray, subsample: int, sigmas: float
) -> np.ndarray:
    """One row of ``FIELDS`` per range ``y[start:stop]`` (``fv.robust_mean``'s values)."""
    return _robust_kernel(
        _read_only(y, np.float64),
        _read_only(starts, np.int64),
        _read_only(stops, np.int64),
        int(subsample),
        float(sigmas),
    )


# --- per-bin sums of the spring table (``characteristics._bin_line_stats``) -------------------
# Each sum is accumulated sample by sample in sample order, as ``np.bincount(inv, weights=...)``
# does: the same additions in the same order, so the same bits, in one pass instead of one per
# sum.


@njit(cache=True)
def line_sums(
    inv: np.ndarray, keep: np.ndarray, x: np.ndarray, y: np.ndarray, nbins: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:  # pragma: no cover
    """Per bin: count, Σx, Σy, Σx², Σxy of the kept samples (the others add zeros)."""
    n = np.zeros(nbins)
    sx = np.zeros(nbins)
    sy = np.zeros(nbins)
    sxx = np.zeros(nbins)
    sxy = np.zeros(nbins)
    line_sums_into(inv, keep, x, y, n, sx, sy, sxx, sxy)
    return n, sx, sy, sxx, sxy


@njit(cache=True)
def line_residuals(
    inv: np.ndarray,
    keep: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    mx: np.ndarray,
    my: np.ndarray,
    slope: np.ndarray,
) -> np.ndarray:  # pragma: no cover - compiled
    """y - my - slope·(x - mx) of each kept sample about its bin's line; NaN elsewhere."""
    out = np.empty(inv.size)
    for i in range(inv.size):
        b = inv[i]
        out[i] = y[i] - my[b] - slope[b] * (x[i] - mx[b]) if keep[i] else np.nan
    return out


@njit(cache=True)
def residual_sums(
    inv: np.ndarray, keep: np.ndarray, good: np.ndarray, e: np.ndarray, nbins: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # pragma: no cover - compiled
    """Per bin: Σe², Σ e_i·e_(i-1) over neighbours both kept in one bin, and the count of good
    samples not kept."""
    ss = np.zeros(nbins)
    lag = np.zeros(nbins)
    rejected = np.zeros(nbins)
    for i in range(inv.size):
        b = inv[i]
        ss[b] += e[i] * e[i]
        if i and inv[i] == inv[i - 1] and keep[i] and keep[i - 1]:
            lag[b] += e[i] * e[i - 1]
        rejected[b] += 1.0 if good[i] and not keep[i] else 0.0
    return ss, lag, rejected


@njit(cache=True)
def finite_sums(
    inv: np.ndarray, v: np.ndarray, nbins: int
) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover - compiled
    """Per bin: count and Σ of the finite values."""
    n = np.zeros(nbins)
    total = np.zeros(nbins)
    finite_sums_into(inv, v, n, total)
    return n, total


@njit(cache=True)
def line_slopes(
    t: np.ndarray, y: np.ndarray, starts: np.ndarray, stops: np.ndarray
) -> np.ndarray:  # pragma: no cover - compiled
    """Least-squares slope dy/dt over each range's samples where both are finite (time from
    the first of them); NaN with fewer than 3 such samples or no time span."""
    out = np.full(starts.size, np.nan)
    for q in range(starts.size):
        a, b = starts[q], stops[q]
        m = 0
        t0 = 0.0
        t_lo, t_hi = np.inf, -np.inf
        st, sy = 0.0, 0.0
        for i in range(a, b):
            if np.isfinite(t[i]) and np.isfinite(y[i]):
                if m == 0:
                    t0 = t[i]
                m += 1
                st += t[i] - t0
                sy += y[i]
                t_lo = min(t_lo, t[i])
                t_hi = max(t_hi, t[i])
        if m < 3 or not t_hi - t_lo > 0:
            continue
        tm, ym = st / m, sy / m
        stt, sty = 0.0, 0.0
        for i in range(a, b):
            if np.isfinite(t[i]) and np.isfinite(y[i]):
                dt = t[i] - t0 - tm
                stt += dt * dt
                sty += dt * (y[i] - ym)
        out[q] = sty / stt
    return out


# --- the same per-bin sums carried from one chunk of samples to the next ----------------------
# ``line_sums``, ``residual_sums`` and ``finite_sums`` with their accumulators passed in and
# added to in place: the loop bodies are theirs, so the samples of a run fed chunk by chunk, in
# sample order, give the bits of one call over all of them (the spring table of a run read in
# blocks, ``analysis.spring_stream``).


@njit(cache=True)
def line_sums_into(
    inv: np.ndarray,
    keep: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    n: np.ndarray,
    sx: np.ndarray,
    sy: np.ndarray,
    sxx: np.ndarray,
    sxy: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """``line_sums`` of these samples added to the accumulators ``n, sx, sy, sxx, sxy``."""
    for i in range(inv.size):
        b = inv[i]
        if keep[i]:
            w, xi, yi = 1.0, x[i], y[i]
        else:
            w, xi, yi = 0.0, 0.0, 0.0
        n[b] += w
        sx[b] += xi
        sy[b] += yi
        sxx[b] += xi * xi
        sxy[b] += xi * yi


@njit(cache=True)
def residual_sums_into(
    inv: np.ndarray,
    keep: np.ndarray,
    good: np.ndarray,
    e: np.ndarray,
    ss: np.ndarray,
    lag: np.ndarray,
    rejected: np.ndarray,
    last: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """``residual_sums`` of these samples added to ``ss, lag, rejected``. ``last`` carries the
    sample before them: [count of samples so far (0: none), its bin, 1.0 if kept, its e]; it
    is updated to this chunk's last sample."""
    seen, prev_bin, prev_keep, prev_e = last[0], int(last[1]), last[2] > 0, last[3]
    for i in range(inv.size):
        b = inv[i]
        ss[b] += e[i] * e[i]
        if i:
            prev_bin, prev_keep, prev_e = inv[i - 1], keep[i - 1], e[i - 1]
        if (i or seen > 0) and b == prev_bin and keep[i] and prev_keep:
            lag[b] += e[i] * prev_e
        rejected[b] += 1.0 if good[i] and not keep[i] else 0.0
    if inv.size:
        j = inv.size - 1
        last[0] = seen + inv.size
        last[1] = float(inv[j])
        last[2] = 1.0 if keep[j] else 0.0
        last[3] = e[j]


@njit(cache=True)
def finite_sums_into(
    inv: np.ndarray, v: np.ndarray, n: np.ndarray, total: np.ndarray
) -> None:  # pragma: no cover - compiled
    """``finite_sums`` of these values added to ``n, total``."""
    for i in range(inv.size):
        b = inv[i]
        if np.isfinite(v[i]):
            n[b] += 1.0
            total[b] += v[i]
        else:
            n[b] += 0.0
            total[b] += 0.0


def median_step(t: np.ndarray) -> float:
    """``float(np.median(np.diff(t)))``, the same value (``majority_median``)."""
    return majority_median(np.diff(t))


def majority_median(values: np.ndarray) -> float:
    """``float(np.median(values))``, the same value, without the partition when it is not
    needed: a DAQ clock's steps are nearly all one value, and when more than half of them equal
    the first, the median (the middle one, or the mean of the two middle ones) is that value."""
    if values.size and 2 * int(np.count_nonzero(values == values[0])) > values.size:
        return float(values[0])
    return float(np.median(values))

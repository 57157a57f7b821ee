"""The spring table of a run read in blocks, equal to ``characteristics.spring_table`` of the
whole run to the bit, in memory that does not grow with the run.

``spring_table`` needs, per displacement bin, a least-squares line, the MEDIAN of the absolute
residuals about it (the outlier rule), the line again through the samples kept, and the
residual sums with their AR(1) lag term. The sums are sequential per bin in sample order
(``_robust.line_sums``, ``residual_sums``), so accumulators carried from block to block give
the bits of one pass. The median needs every slow sample: the blocks' slow samples (bin,
displacement, spring force) are appended to a scratch file, 24 bytes a sample, and read back
in chunks of ``chunk`` samples:

1. the line sums accumulate while the blocks are read (``SpringStream.add``);
2. the median of |residual| of each bin is selected exactly by its bits (a non-negative
   float64's bits, as an unsigned integer, order as the value does): per pass, a histogram of
   the next ``_DIGIT_BITS`` bits of the residuals whose higher bits match the prefix found so
   far, for the middle order statistic(s) of every bin (two for an even count: pandas' group
   median is then their mean, ``(lo + hi) / 2``); once the values still in question number at
   most ``collect`` they are gathered and the order statistic is taken from them sorted;
3. the samples kept by the rule give the line again (one pass), and
4. their residuals the sums of squares and lags (one pass).

Memory: the per-bin accumulators, ``2 · bins · 2^_DIGIT_BITS`` counters, one chunk and at most
``collect`` gathered values. The scratch file is deleted when the table is made or the stream
is closed.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from rigctl.analysis import _robust
from rigctl.analysis import characteristics as C
from rigctl.analysis.findings import Finding

#: samples read back from the scratch file at a time
CHUNK_SAMPLES = 2_000_000
#: the values still in question of every bin are gathered once they are at most this many
COLLECT_VALUES = 2_000_000
#: bits of the residuals' float64 resolved per histogram pass
_DIGIT_BITS = 8
_RECORD = np.dtype([("bin", "<i8"), ("x", "<f8"), ("y", "<f8")])


class SpringStream:
    """Accumulates the spring table block by block (``add``), then makes it (``table``).

    ``chunk`` and ``collect``: ``CHUNK_SAMPLES`` and ``COLLECT_VALUES`` unless given; the
    scratch file goes to ``scratch_dir`` (the system's temporary folder unless given)."""

    def __init__(
        self,
        piston_area_m2: float,
        *,
        chunk: int | None = None,
        collect: int | None = None,
        scratch_dir: str | Path | None = None,
    ) -> None:
        self.area = piston_area_m2
        self.chunk = max(1, int(CHUNK_SAMPLES if chunk is None else chunk))
        self.collect = max(0, int(COLLECT_VALUES if collect is None else collect))
        fd, name = tempfile.mkstemp(prefix="rigctl-spring-", suffix=".bin", dir=scratch_dir)
        self._file = os.fdopen(fd, "w+b")
        self._path = Path(name)
        self._ids: dict[int, int] = {}  # bin key -> bin number (in order of appearance)
        self.samples = 0
        self.regions = 0  # regions seen in every block (not only slow ones)
        self.slow_regions = 0
        #: slow regions measured above the limit, within its tolerance, and the fastest [m/s]
        self.over_limit = 0
        self.fastest = 0.0
        self._count = np.zeros(0, np.int64)
        self._regions = np.zeros(0, np.int64)  # slow regions per bin
        self._line = [np.zeros(0) for _ in range(5)]  # n, Σx, Σy, Σx², Σxy of the good ones
        self._means = [np.zeros(0) for _ in range(6)]  # (n, Σ) of x, load cell, model
        self._strokes: list[pd.DataFrame] = []  # each block's per-stroke bins

    def strokes(self) -> pd.DataFrame:
        """``characteristics.spring_strokes`` of the whole run (each region is in one block,
        and its bins depend on its own samples only: the same rows, to the bit)."""
        parts = [p for p in self._strokes if len(p)]
        if not parts:
            return pd.DataFrame(columns=C.SPRING_STROKE_COLUMNS)
        return pd.concat(parts, ignore_index=True)[C.SPRING_STROKE_COLUMNS]

    # --- gathering --------------------------------------------------------------------------

    def add(
        self,
        samples: pd.DataFrame,
        regions: pd.DataFrame,
        model_spring_force: np.ndarray | None = None,
    ) -> None:
        """The regions of one block (``start``/``stop`` rows of ``samples``, in run order; each
        region given once, in the block that holds it) and its conditioned samples."""
        self.regions += len(regions)
        slow = C.spring_regions(regions)
        if len(slow):
            n_over, fastest = C.spring_over_limit(slow)
            self.over_limit += n_over
            if n_over:
                self.fastest = max(self.fastest, fastest)
        if not len(slow):
            return
        self._strokes.append(C.spring_strokes(samples, slow, self.area, self.slow_regions))
        self.slow_regions += len(slow)
        keys, x, y, load, model, crossed, _ = C.spring_samples(
            samples, slow, self.area, model_spring_force
        )
        if not keys.size:
            return
        local, local_inv = np.unique(keys, return_inverse=True)
        for key in local.tolist():
            if key not in self._ids:
                self._ids[key] = len(self._ids)
        self._grow(len(self._ids))
        lut = np.array([self._ids[k] for k in local.tolist()], dtype=np.int64)
        inv = lut[local_inv.reshape(-1)]
        self._count += np.bincount(inv, minlength=self._count.size)
        crossed_bins = lut[np.searchsorted(local, crossed)]
        self._regions += np.bincount(crossed_bins, minlength=self._regions.size)
        good = np.isfinite(y) & np.isfinite(x)
        _robust.line_sums_into(inv, good, x, y, *self._line)
        for k, values in enumerate((x, load, model)):
            _robust.finite_sums_into(inv, values, self._means[2 * k], self._means[2 * k + 1])
        rec = np.empty(inv.size, _RECORD)
        rec["bin"], rec["x"], rec["y"] = inv, x, y
        self._file.seek(0, os.SEEK_END)
        rec.tofile(self._file)
        self.samples += inv.size

    def _grow(self, nbins: int) -> None:
        extra = nbins - self._count.size
        if extra <= 0:
            return
        self._count = np.concatenate([self._count, np.zeros(extra, np.int64)])
        self._regions = np.concatenate([self._regions, np.zeros(extra, np.int64)])
        self._line = [np.concatenate([a, np.zeros(extra)]) for a in self._line]
        self._means = [np.concatenate([a, np.zeros(extra)]) for a in self._means]

    def _chunks(self) -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """(bin, x, y) of every slow sample, in order, ``chunk`` at a time."""
        self._file.flush()
        self._file.seek(0)
        while True:
            rec = np.fromfile(self._file, _RECORD, count=self.chunk)
            if not rec.size:
                return
            yield (
                np.ascontiguousarray(rec["bin"]),
                np.ascontiguousarray(rec["x"]),
                np.ascontiguousarray(rec["y"]),
            )

    # --- the table --------------------------------------------------------------------------

    def table(
        self, isothermal: Mapping[str, Any] | None = None
    ) -> tuple[pd.DataFrame, list[Finding]]:
        """``spring_table`` of the whole run; the scratch file is deleted."""
        try:
            if not self.slow_regions:
                return pd.DataFrame(columns=C.SPRING_COLUMNS), C.spring_empty_findings(self.regions)
            stats = self._line_stats()
            keys = np.fromiter(self._ids, dtype=np.int64, count=len(self._ids))
            order = np.argsort(keys, kind="stable")
            xm, lm, mm = (
                C.finite_mean(self._means[2 * k], self._means[2 * k + 1]) for k in range(3)
            )
            table, findings = C.spring_frame(
                keys[order],
                self._count[order],
                xm[order],
                tuple(a[order] for a in stats),
                lm[order],
                mm[order],
                isothermal,
                self._regions[order],
            )
            return table, C.spring_tolerance_findings(self.over_limit, self.fastest) + findings
        finally:
            self.close()

    def _line_stats(self) -> tuple[np.ndarray, ...]:
        """``characteristics._bin_line_stats`` over every slow sample, by passes over them."""
        nbins = self._count.size
        n, sx, sy, sxx, sxy = self._line
        mx, my, slope = C.bin_line(n, sx, sy, sxx, sxy)
        sigma = 1.4826 * self._median_abs_residual(mx, my, slope)
        # the line of the samples kept
        line2 = [np.zeros(nbins) for _ in range(5)]
        for inv, x, y, _good, keep in self._kept(mx, my, slope, sigma):
            _robust.line_sums_into(inv, keep, x, y, *line2)
        mx2, my2, slope2 = C.bin_line(*line2)
        ss, lag, rejected = np.zeros(nbins), np.zeros(nbins), np.zeros(nbins)
        last = np.zeros(4)
        for inv, x, y, good, keep in self._kept(mx, my, slope, sigma):
            e = np.nan_to_num(_robust.line_residuals(inv, keep, x, y, mx2, my2, slope2))
            _robust.residual_sums_into(inv, keep, good, e, ss, lag, rejected, last)
        return C.bin_line_finish(line2[0], my2, ss, lag, rejected)

    def _kept(
        self, mx: np.ndarray, my: np.ndarray, slope: np.ndarray, sigma: np.ndarray
    ) -> Iterator[tuple[np.ndarray, ...]]:
        for inv, x, y in self._chunks():
            good = np.isfinite(y) & np.isfinite(x)
            resid = _robust.line_residuals(inv, good, x, y, mx, my, slope)
            yield inv, x, y, good, C.bin_keep(good, resid, sigma[inv])

    def _abs_residual_bits(
        self, mx: np.ndarray, my: np.ndarray, slope: np.ndarray
    ) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        """(bin, bits of |residual|) of every good sample, chunk by chunk."""
        for inv, x, y in self._chunks():
            good = np.isfinite(y) & np.isfinite(x)
            r = np.abs(_robust.line_residuals(inv, good, x, y, mx, my, slope))
            ok = ~np.isnan(r)
            yield inv[ok], r[ok].view(np.uint64)

    def _median_abs_residual(self, mx: np.ndarray, my: np.ndarray, slope: np.ndarray) -> np.ndarray:
        """Per bin, the median of |residual| about (mx, my, slope) of its good samples, as
        ``pd.Series(...).groupby(bin).median()`` gives it (NaN for a bin without one)."""
        nbins = mx.size
        # slot s < nbins: the lower middle order statistic of bin s; s + nbins: the upper
        # (the same one for an odd count)
        live = np.ones(2 * nbins, dtype=bool)
        prefix = np.zeros(2 * nbins, np.uint64)
        rank = np.zeros(2 * nbins, np.int64)
        count = np.zeros(nbins, np.int64)
        left = np.zeros(2 * nbins, np.int64)  # values sharing each slot's prefix
        digit = 1 << _DIGIT_BITS
        resolved = 0  # the high bits of every live slot's order statistic known
        while True:
            if resolved and (resolved == 64 or int(left[live].sum()) <= self.collect):
                break
            shift = np.uint64(64 - resolved - _DIGIT_BITS)
            hist = np.zeros(2 * nbins * digit, np.int64)
            for inv, bits in self._abs_residual_bits(mx, my, slope):
                for side in (0, 1):
                    slot = inv + side * nbins
                    m = live[slot] & _matches(bits, prefix[slot], resolved)
                    d = ((bits[m] >> shift) & np.uint64(digit - 1)).astype(np.int64)
                    hist += np.bincount(slot[m] * digit + d, minlength=hist.size)
            table = hist.reshape(2 * nbins, digit)
            if resolved == 0:
                count = table[:nbins].sum(axis=1)
                rank = np.concatenate([(count - 1) // 2, count // 2])
                live = np.concatenate([count, count]) > 0
            cum = np.cumsum(table, axis=1)
            for s in np.nonzero(live)[0].tolist():
                d = int(np.searchsorted(cum[s], rank[s], side="right"))
                rank[s] -= int(cum[s, d - 1]) if d else 0
                prefix[s] = (prefix[s] << np.uint64(_DIGIT_BITS)) | np.uint64(d)
                left[s] = int(table[s, d])
            resolved += _DIGIT_BITS
        value = np.full(2 * nbins, np.nan)
        if live.any():
            value[live] = self._collect(mx, my, slope, prefix, resolved, rank, live)
        lo, hi = value[:nbins], value[nbins:]
        # pandas' median of an even count: (kth(n/2) + kth(n/2 - 1)) / 2
        return np.where(count > 0, np.where(count % 2 == 1, lo, (hi + lo) / 2), np.nan)

    def _collect(
        self,
        mx: np.ndarray,
        my: np.ndarray,
        slope: np.ndarray,
        prefix: np.ndarray,
        resolved: int,
        rank: np.ndarray,
        live: np.ndarray,
    ) -> np.ndarray:
        """The order statistic ``rank`` among the values of each live slot's prefix."""
        nbins = mx.size
        slots: list[np.ndarray] = []
        values: list[np.ndarray] = []
        for inv, bits in self._abs_residual_bits(mx, my, slope):
            for side in (0, 1):
                slot = inv + side * nbins
                m = live[slot] & _matches(bits, prefix[slot], resolved)
                slots.append(slot[m])
                values.append(bits[m])
        slot_all = np.concatenate(slots) if slots else np.zeros(0, np.int64)
        bits_all = np.concatenate(values) if values else np.zeros(0, np.uint64)
        order = np.lexsort((bits_all, slot_all))
        slot_all, bits_all = slot_all[order], bits_all[order]
        first = np.searchsorted(slot_all, np.nonzero(live)[0])
        return bits_all[first + rank[live]].view(np.float64)

    def close(self) -> None:
        """Delete the scratch file."""
        if not self._file.closed:
            self._file.close()
        self._path.unlink(missing_ok=True)

    def __enter__(self) -> SpringStream:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _matches(bits: np.ndarray, prefix: np.ndarray, resolved: int) -> np.ndarray:
    """Whether the top ``resolved`` bits of each value are its slot's ``prefix``."""
    if resolved == 0:
        return np.ones(bits.size, dtype=bool)
    if resolved >= 64:
        return bits == prefix
    return (bits >> np.uint64(64 - resolved)) == prefix

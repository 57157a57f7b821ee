"""The displacement noise of a long run, computed at its subsample only, is the number the
whole smoothed run gives; the pointwise convolution behind it is scipy's, to the bit."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.ndimage import convolve1d
from scipy.signal import savgol_coeffs

from rigctl.analysis._pointwise import convolve_at
from rigctl.analysis.conditioning import (
    _block_slices,
    block_ids,
    design_differentiator,
    smooth_derivative,
)
from rigctl.analysis.conditioning import _displacement_noise as noise


@pytest.mark.parametrize("kind", ["smoothing", "derivative", "asymmetric"])
def test_convolve_at_is_scipys_convolve1d_to_the_bit(kind):
    rng = np.random.default_rng(len(kind))
    for _ in range(50):
        n = int(rng.integers(1, 120))
        window = 2 * int(rng.integers(0, 12)) + 1
        x = rng.normal(0.0, 1.0, n) * 10.0 ** rng.integers(-6, 3)
        if kind == "asymmetric":
            w = rng.normal(size=window)
        else:
            order = min(2, window - 1)
            w = savgol_coeffs(window, order, deriv=int(kind == "derivative"), delta=5e-4)
        want = convolve1d(x, w, mode="constant")
        pos = rng.permutation(n)[: max(1, n // 3)]
        got = convolve_at(x, w, pos)
        np.testing.assert_array_equal(got.view(np.int64), want[pos].view(np.int64))


def test_an_even_number_of_weights_is_refused():
    with pytest.raises(ValueError, match="odd"):
        convolve_at(np.zeros(5), np.ones(4), np.arange(5))


def _noise_of_the_whole_run(x, ids, diff):
    """The estimate as defined: the MAD (x 1.4826) of every k-th residual about the whole
    smoothed run, k = count // 200000 above 400000 residuals."""
    smooth = smooth_derivative(x, ids, diff, 0)
    resid = (x - smooth)[np.isfinite(smooth)]
    if resid.size > 400_000:
        resid = resid[:: resid.size // 200_000]
    return float(1.4826 * np.median(np.abs(resid - np.median(resid))))


@pytest.mark.parametrize("bandwidth_hz", [50.0, 5.0])
def test_noise_of_a_long_run_with_gaps_is_that_of_the_whole_smoothed_run(bandwidth_hz):
    rate = 2000.0
    n = 900_000  # over 400 000 residuals: the subsampled path
    rng = np.random.default_rng(3)
    t = np.arange(n) / rate
    x = 0.04 * np.sin(2 * np.pi * 0.5 * t) + rng.normal(0.0, 1e-5, n)
    x[rng.integers(0, n, 40)] = np.nan  # dropouts split the run into blocks
    x[[1000, 1005]] = np.nan  # a block of 4 samples, shorter than a window, between them
    seq = np.arange(n, dtype=np.uint32)
    seq[600_000:] += 5  # a sequence gap
    time_ns = (np.arange(n) * (1e9 / rate)).astype(np.int64)
    ids = block_ids(time_ns, seq, np.isfinite(x), rate)
    diff = design_differentiator(rate, bandwidth_hz)
    want = _noise_of_the_whole_run(x, ids, diff)
    assert noise(x, ids, diff, _block_slices(ids)) == want
    assert noise(x, ids, diff) == want
    assert 0.5e-5 < want < 2e-5  # about the 10 µm of noise put in

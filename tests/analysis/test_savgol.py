"""``conditioning.savgol_coeffs``: the Savitzky–Golay weights of Savitzky and Golay's (1964)
tables, the same bits as ``scipy.signal.savgol_coeffs`` for every window the analysis uses, and
an analysis that imports neither scipy.signal nor scipy.stats."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from scipy.signal import savgol_coeffs as scipy_savgol_coeffs

from rigctl.analysis.conditioning import savgol_coeffs


@pytest.mark.parametrize(
    ("window", "weights"),
    [
        # Savitzky & Golay 1964, table I (quadratic/cubic smoothing), normalised by their sum
        (5, np.array([-3, 12, 17, 12, -3]) / 35),
        (7, np.array([-2, 3, 6, 7, 6, 3, -2]) / 21),
        (9, np.array([-21, 14, 39, 54, 59, 54, 39, 14, -21]) / 231),
    ],
)
def test_smoothing_weights_are_those_of_the_1964_tables(window, weights):
    np.testing.assert_allclose(savgol_coeffs(window, 2), weights, rtol=0, atol=1e-15)


@pytest.mark.parametrize("window", [5, 11, 101])
def test_the_first_derivative_is_the_slope_of_the_least_squares_line(window):
    """For a quadratic, the centre slope weights are k / (Δ Σ k²) (the cubic term's weights
    are odd in k and the quadratic's even: only the line's survive at the centre)."""
    dt = 1 / 2000
    k = np.arange(window) - window // 2
    slope = k / (dt * np.sum(k * k))
    np.testing.assert_allclose(
        savgol_coeffs(window, 2, deriv=1, delta=dt, use="dot"),
        slope,
        rtol=1e-12,
        atol=1e-14 * np.abs(slope).max(),  # the centre weight, 0, to rounding
    )
    # convolution order is the reverse (solved on its own: equal to rounding)
    np.testing.assert_allclose(
        savgol_coeffs(window, 2, deriv=1, delta=dt),
        slope[::-1],
        rtol=1e-12,
        atol=1e-14 * np.abs(slope).max(),
    )


def test_the_same_bits_as_scipy_for_every_window_the_analysis_uses():
    differ = [
        (window, deriv, use, delta)
        for window in range(3, 402, 2)
        for deriv in (0, 1, 2)
        for use in ("conv", "dot")
        for delta in (1 / 2000, 1 / 1000, 1.0)
        if not np.array_equal(
            savgol_coeffs(window, 2, deriv=deriv, delta=delta, use=use),
            scipy_savgol_coeffs(window, 2, deriv=deriv, delta=delta, use=use),
        )
    ]
    assert differ == []
    assert np.array_equal(savgol_coeffs(7, 2, deriv=3), np.zeros(7))


def test_an_even_window_is_refused():
    with pytest.raises(ValueError, match="odd"):
        savgol_coeffs(6, 2)


def test_the_analysis_imports_neither_scipy_signal_nor_scipy_stats():
    code = (
        "import sys, rigctl.analysis.pipeline, rigctl.analysis.report, "
        "rigctl.analysis.plots.analysis, rigctl.cli.analyze; "
        "print(sorted(m for m in sys.modules if m in ('scipy.signal', 'scipy.stats')))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"

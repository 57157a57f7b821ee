"""The simulated sensors' anti-aliasing filters, designed without scipy.signal.

``rigctl.rig._sensors`` designs its Butterworth sections with numpy (importing scipy.signal
cost ~1 s of every ``rigctl run``'s start-up). Held to the definition of the filter (|H| = 1/√2
at the cut-off, 1 at DC, monotonic, the steady state of a constant input) and, bit for bit, to
``scipy.signal.butter(..., output="sos")`` and ``sosfilt_zi``: the simulated bench reads the
same values as before, to the last bit, for every order a rig file may give (1-8).
"""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
from scipy import signal

from rigctl.rig._sensors import butter_lowpass_sos, sos_steady_state
from tests.conftest import ROOT

#: (DAQ rate, cut-off) [Hz]: the prototype's (400 Hz, 256 Hz at 1 and 2 kHz) and the edges
CASES = [
    (rate, fc)
    for rate in (500.0, 1000.0, 2000.0, 1234.5, 10000.0)
    for fc in (1.0, 50.0, 256.0, 400.0, 0.1 * rate, 0.45 * rate)
    if fc < 0.95 * rate / 2
]


def _gain(sos: np.ndarray, f_hz: np.ndarray, rate_hz: float) -> np.ndarray:
    """|H(e^{jω})|, the product of each section's b(z⁻¹)/a(z⁻¹), from its definition."""
    z1 = np.exp(-2j * np.pi * f_hz / rate_hz)
    h = np.ones_like(z1)
    for b0, b1, b2, a0, a1, a2 in sos:
        h *= (b0 + b1 * z1 + b2 * z1**2) / (a0 + a1 * z1 + a2 * z1**2)
    return np.abs(h)


@pytest.mark.parametrize("order", range(1, 9))
def test_the_design_is_a_butterworth_low_pass_and_scipys_to_the_bit(order):
    for rate, fc in CASES:
        sos = butter_lowpass_sos(order, fc, rate)
        assert sos.shape == ((order + 1) // 2, 6)
        assert _gain(sos, np.array([fc]), rate)[0] == pytest.approx(1 / math.sqrt(2), rel=1e-9)
        f = np.linspace(0.0, 0.999 * rate / 2, 500)
        gain = _gain(sos, f, rate)
        assert gain[0] == pytest.approx(1.0, rel=1e-9)
        assert np.all(np.diff(gain) <= 1e-12)  # maximally flat, then falling: no ripple
        reference = signal.butter(order, fc, btype="low", fs=rate, output="sos")
        assert np.array_equal(sos, reference), (order, rate, fc)
        zi = sos_steady_state(sos)
        assert np.array_equal(zi, signal.sosfilt_zi(reference)), (order, rate, fc)
        # the state after a long constant input: the filter then passes it unchanged
        x = np.full(50, 3.25)
        y, _ = signal.sosfilt(sos, x, zi=zi * x[0])
        np.testing.assert_allclose(y, x, rtol=1e-9)


def test_a_run_imports_no_scipy_signal():
    """The bench, the procedure runner and `rigctl run` itself, as a fresh process loads them."""
    code = (
        "import sys, rigctl.cli.run, rigctl.rig.sim, rigctl.procedure.runner;"
        "print(sorted(m for m in sys.modules if m.startswith('scipy.signal')))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"

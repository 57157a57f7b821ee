"""The measurement chain of the simulated bench: sensor, analogue filter, ADC, calibration.

For each channel of the rig file (``SensorConfig``), in this order (thesis 3.2):

1. the sensor reads the true value plus its zero ``offset`` [SI];
2. the analogue anti-aliasing low-pass (400 Hz displacement/force through the National modular
   controller, 256 Hz pressures through the LTC1563): a Butterworth of ``filter_order`` with its
   −3 dB point at ``filter_Hz``, discretised by the bilinear transform at the DAQ rate with the
   cut-off pre-warped, so the digital response is −3 dB at exactly the configured frequency
   (``butter_lowpass_sos``: the coefficients of ``scipy.signal.butter(..., fs=rate,
   output="sos")``, bit for bit). Its state is carried from block to block, and it starts
   in steady state on the first value (a bench that has been powered up for a while);
3. electrical noise at the DAQ input, white and Gaussian with standard deviation ``noise_std``
   (added after the filter so that the configured figure is what a user measures at rest), and
   whatever else enters the line after the filter (``post``: EMI spikes of a fault);
4. the ADC over the sensor's range (16 bit by default): values clip at the range ends and are
   rounded to the quantum (range / 2**bits);
5. the calibration the DAQ applies: reported = calibration_gain · adc + calibration_offset.

A channel that is not fitted (``present = false``) reads NaN: never a made-up value.

All channels of a block go through one compiled loop (``_chain``): the filters are second-order
sections in transposed direct form II, the same recursion as ``scipy.signal.sosfilt``.

The filters are designed here with numpy rather than with ``scipy.signal``: importing that
package (it imports most of scipy, scipy.stats among it) took about 1 s of CPU, some 40 % of a
short ``rigctl run``'s start-up, for two small designs per channel.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numba import njit

from rigctl.rig.config import SensorConfig

#: a cut-off this close to Nyquist cannot be represented: the filter is then left out
_NYQUIST_FRACTION = 0.95
#: SensorConfig figures per channel in the compiled loop's parameter table
_P_PRESENT, _P_OFFSET, _P_NOISE, _P_LO, _P_HI, _P_Q, _P_GAIN, _P_CAL = range(8)
_N_PARAMS = 8


@njit(cache=True)
def _chain(
    true: np.ndarray,  # (channels, n)
    noise: np.ndarray,  # (channels, n), standard normal
    sos: np.ndarray,  # (channels, sections, 6)
    n_sections: np.ndarray,  # (channels,)
    zi: np.ndarray,  # (channels, sections, 2), updated in place
    started: np.ndarray,  # (channels,) bool, updated in place
    zi_unit: np.ndarray,  # (channels, sections, 2): steady state for a unit input
    par: np.ndarray,  # (channels, _N_PARAMS)
    has_post: bool,
    post: np.ndarray,  # (channels, n): added after the filter [SI], if has_post
    out: np.ndarray,  # (channels, n)
) -> None:
    n_ch, n = true.shape
    for c in range(n_ch):
        if par[c, _P_PRESENT] == 0.0:
            for i in range(n):
                out[c, i] = np.nan
            continue
        offset = par[c, _P_OFFSET]
        if not started[c] and n > 0:
            for s in range(n_sections[c]):
                zi[c, s, 0] = zi_unit[c, s, 0] * (true[c, 0] + offset)
                zi[c, s, 1] = zi_unit[c, s, 1] * (true[c, 0] + offset)
            started[c] = True
        for i in range(n):
            out[c, i] = true[c, i] + offset
        # one section at a time over the block, its state in local variables (the same
        # recursion, sample by sample, as passing each sample through all sections)
        for s in range(n_sections[c]):
            b0, b1, b2 = sos[c, s, 0], sos[c, s, 1], sos[c, s, 2]
            a1, a2 = sos[c, s, 4], sos[c, s, 5]
            z0, z1 = zi[c, s, 0], zi[c, s, 1]
            for i in range(n):
                x = out[c, i]
                y = b0 * x + z0
                z0 = b1 * x - a1 * y + z1
                z1 = b2 * x - a2 * y
                out[c, i] = y
            zi[c, s, 0], zi[c, s, 1] = z0, z1
        lo, hi, q = par[c, _P_LO], par[c, _P_HI], par[c, _P_Q]
        noise_std, gain, cal = par[c, _P_NOISE], par[c, _P_GAIN], par[c, _P_CAL]
        for i in range(n):
            y = out[c, i]
            y += noise_std * noise[c, i] + (post[c, i] if has_post else 0.0)
            if y < lo:
                y = lo
            elif y > hi:
                y = hi
            y = lo + np.floor((y - lo) / q + 0.5) * q
            out[c, i] = gain * y + cal


def butter_lowpass_sos(order: int, cutoff_hz: float, rate_hz: float) -> np.ndarray:
    """Second-order sections (rows ``b0 b1 b2 1 a1 a2``) of a digital Butterworth low-pass of
    ``order`` >= 1, −3 dB at ``cutoff_hz`` [Hz] at ``rate_hz`` [Hz] (0 < cutoff < rate/2).

    The analogue prototype's poles ``-exp(jπm/2N)``, ``m = -N+1, -N+3, ..., N-1``, scaled to the
    cut-off pre-warped for the bilinear transform, ``ω = 2·fs·tan(π·fc/rate)`` with the rate
    normalised to fs = 2; each pole ``p`` maps to ``(2fs + p)/(2fs - p)`` and each of the N zeros
    at infinity to ``z = -1``, the gain to ``ω^N / Π(2fs - p)`` (unit gain at DC). The sections
    pair poles and zeros as ``scipy.signal.zpk2sos`` does by default (``"nearest"``): the pole
    closest to the unit circle goes into the last section, with the zeros nearest to it; an odd
    order gets an extra pole and zero at the origin; the gain goes into the first section.
    """
    n = int(order)
    warped = 2 * 2.0 * math.tan(math.pi * (cutoff_hz / (rate_hz / 2.0)) / 2.0)
    m = np.arange(-n + 1, n, 2, dtype=np.float64)
    analogue = warped * -np.exp(1j * np.pi * m / (2 * n))
    gain = float(warped**n * np.real(1.0 / np.prod(4.0 - analogue)))
    digital = (4.0 + analogue) / (4.0 - analogue)
    upper = digital[digital.imag > 0]
    # the order zpk2sos sees them in: conjugate pairs by rising real part, then the real poles
    poles = [complex(q) for q in upper[np.argsort(upper.real, kind="stable")]]
    poles += [complex(r) for r in np.sort(digital[digital.imag == 0].real)]
    zeros = [-1.0] * n
    if n % 2:
        poles.append(0j)
        zeros.append(0.0)

    def closest_to_unit_circle(candidates: list[complex]) -> int:
        # the first of equals, as numpy's argmin
        return int(np.argmin(np.abs(1 - np.abs(np.asarray(candidates)))))

    def nearest_zero(to: complex) -> float:
        return zeros.pop(int(np.argsort(np.abs(np.asarray(zeros) - to))[0]))

    sos = np.zeros(((n + 1) // 2, 6))
    for row in range(sos.shape[0] - 1, -1, -1):
        p1 = poles.pop(closest_to_unit_circle(poles))
        if p1.imag == 0:  # the real pole: with the other real one left (at the origin)
            real = [i for i, q in enumerate(poles) if q.imag == 0]
            p2 = poles.pop(real[closest_to_unit_circle([poles[i] for i in real])])
        else:
            p2 = p1.conjugate()
        z1 = nearest_zero(p1)
        z2 = nearest_zero(p1)
        sos[row, :3] = np.convolve(np.convolve([1.0], [1.0, -z1]), [1.0, -z2])
        sos[row, 3:] = np.convolve(np.convolve([1.0 + 0j], [1.0, -p1]), [1.0, -p2]).real
    sos[0, :3] *= gain
    return sos


def sos_steady_state(sos: np.ndarray) -> np.ndarray:
    """The state (transposed direct form II, two values per section) of ``sos`` after a long
    unit input: ``zi`` with ``(I - Aᵀ)·zi = b[1:] - a[1:]·b0`` per section (A its companion
    matrix), scaled by the DC gain of the sections before it (``scipy.signal.sosfilt_zi``)."""
    zi = np.empty((sos.shape[0], 2))
    scale = 1.0
    for s in range(sos.shape[0]):
        b, a = sos[s, :3], sos[s, 3:]
        companion = np.array([[-a[1] / a[0], -a[2] / a[0]], [1.0, 0.0]])
        zi[s] = scale * np.linalg.solve(np.eye(2) - companion.T, b[1:] - a[1:] * b[0])
        scale *= b.sum() / a.sum()
    return zi


class SensorBank:
    """The filter states and conversions of several channels; ``measure`` turns true values
    (one row per channel) into readings."""

    def __init__(self, configs: Sequence[SensorConfig], rate_hz: float) -> None:
        self.configs = tuple(configs)
        n_ch = len(self.configs)
        designs = []
        for c in self.configs:
            if c.present and c.filter_hz < _NYQUIST_FRACTION * 0.5 * rate_hz:
                designs.append(butter_lowpass_sos(c.filter_order, c.filter_hz, rate_hz))
            else:
                designs.append(np.zeros((0, 6)))
        max_s = max([d.shape[0] for d in designs] + [1])
        self._sos = np.zeros((n_ch, max_s, 6))
        self._zi_unit = np.zeros((n_ch, max_s, 2))
        self._n_sections = np.zeros(n_ch, np.int64)
        for i, d in enumerate(designs):
            k = d.shape[0]
            self._n_sections[i] = k
            if k:
                self._sos[i, :k] = d
                self._zi_unit[i, :k] = sos_steady_state(d)
        self._zi = np.zeros((n_ch, max_s, 2))
        self._started = np.zeros(n_ch, np.bool_)
        self._par = np.zeros((n_ch, _N_PARAMS))
        for i, c in enumerate(self.configs):
            self._par[i] = (
                1.0 if c.present else 0.0,
                c.offset,
                c.noise_std,
                c.range_min,
                c.range_max,
                c.quantum,
                c.calibration_gain,
                c.calibration_offset,
            )

    def measure(
        self, true: np.ndarray, noise: np.ndarray, post: np.ndarray | None = None
    ) -> np.ndarray:
        """Readings [SI], shape (channels, n), for ``true`` values of that shape; ``noise`` is
        standard-normal, same shape; ``post`` (same shape, SI) enters after the filter."""
        true = np.ascontiguousarray(true, dtype=np.float64)
        out = np.empty_like(true)
        _chain(
            true,
            np.ascontiguousarray(noise, dtype=np.float64),
            self._sos,
            self._n_sections,
            self._zi,
            self._started,
            self._zi_unit,
            self._par,
            post is not None,
            true if post is None else np.ascontiguousarray(post, np.float64),
            out,
        )
        return out


class SensorChain:
    """One channel alone (a ``SensorBank`` of one)."""

    def __init__(self, config: SensorConfig, rate_hz: float) -> None:
        self.config = config
        self._bank = SensorBank([config], rate_hz)

    def measure(self, true: np.ndarray, noise: np.ndarray) -> np.ndarray:
        """Readings [SI] for ``true`` values; ``noise`` is standard-normal, same length."""
        out: np.ndarray = self._bank.measure(true[np.newaxis, :], noise[np.newaxis, :])[0]
        return out

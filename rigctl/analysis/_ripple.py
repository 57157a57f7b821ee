"""A periodic ripple of the actuator (a servo valve's dither, a pump's pulsation): found in the
velocity spectrum, averaged out of the steadiness test of ``regions.find_regions``.

Why
---
A servo-hydraulic actuator seldom holds its velocity perfectly: a dither of the servo valve or
the pump's pulsation adds a small periodic motion at a fixed frequency, a few µm at tens of Hz.
5 µm at 73 Hz is ±2.3 mm/s of velocity; the 50 Hz differentiator passes about a third of it,
so over one steadiness window the velocity spreads by about 1.5 mm/s, more than the 3 %
tolerance of every stroke at 50 mm/s or slower: they would all be lost, although their mean
velocity over any whole number of ripple periods is as constant as any. The mean of a region
(hundreds of ms, tens of periods) averages the ripple anyway; only the steadiness test needs
to look past it.

How
---
The velocity of each contiguous block is cut into pieces of ``RIPPLE_SEGMENT_S`` (half
overlapping, each detrended: a constant velocity or a steady ramp leaves nothing; at most
``RIPPLE_MAX_PIECES``, evenly spread), each piece's
Hann-windowed periodogram taken, and the median over the pieces kept (a median, not Welch's
mean: the pieces with a reversal carry a broad spectrum that would bury a line, and they are a
minority). A *ripple line* is the strongest bin between ``RIPPLE_MIN_HZ`` and a quarter of the
DAQ rate whose median power exceeds ``RIPPLE_LINE_RATIO`` times the median of its neighbours
within ±``RIPPLE_NEIGHBOUR_FRACTION`` of its frequency (on runs without a ripple the largest such
ratio is 1-3; a 5 µm ripple gives about 190). Its frequency is refined by a parabola through the
log power of the three bins about the peak (Hann: better than a tenth of a bin), its amplitude
in the velocity is that of a sine with the line's power above the background.

The steadiness test then runs on the velocity averaged over one ripple period (a centred boxcar
``rate/f`` samples long, the fractional part as half weights at both ends: zero response at the
ripple frequency and its harmonics, to a few % for the fractional length), within each block; the
regions' velocities and everything measured from them still come from the unaveraged velocity.
Below ``RIPPLE_MIN_HZ`` a periodic motion may be commanded (a sine test), so it is never taken
for a ripple.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

#: length [s] of the pieces whose spectra are compared: 1 Hz resolution, and a stroke of a few
#: tenths of a second still fills most of a piece
RIPPLE_SEGMENT_S = 1.0
#: the lowest frequency [Hz] taken for a ripple: above the servo bandwidth of the bench's
#: actuator (about 40 Hz, thesis 3.2) a commanded motion has no line, and half of it leaves
#: room for a slower dither; a sine test (up to a few Hz) lies far below
RIPPLE_MIN_HZ = 20.0
#: a line is this many times the median power of its neighbours (runs without a ripple: 1-3)
RIPPLE_LINE_RATIO = 20.0
#: the neighbours of a bin: within this fraction of its frequency
RIPPLE_NEIGHBOUR_FRACTION = 0.25
#: bins either side of the peak that hold the line's power (Hann main lobe: ±2 bins)
RIPPLE_LINE_BINS = 3
#: fewest pieces for a median spectrum
RIPPLE_MIN_PIECES = 8
#: most pieces taken (evenly spread over the run): the median of 400 spectra is as sure of a
#: line as that of 7200 (an hour at 2 kHz), which took 1.1 s and 230 MB
RIPPLE_MAX_PIECES = 400


@dataclass(frozen=True)
class RippleLine:
    """A periodic ripple found in the velocity."""

    frequency_hz: float
    #: amplitude [m/s] of the ripple in the differentiated velocity (after its roll-off)
    velocity_amplitude_m_s: float
    #: amplitude [m/s] of the motion's own velocity (the differentiator's gain divided out)
    true_velocity_amplitude_m_s: float
    #: amplitude [m] of the displacement ripple (as recorded, after the sensor's filter)
    displacement_amplitude_m: float
    #: the line's power over its neighbours' median
    ratio: float
    #: pieces of the median spectrum
    pieces: int

    @property
    def period_s(self) -> float:
        return 1.0 / self.frequency_hz

    def describe(self) -> str:
        return (
            f"a periodic ripple at {self.frequency_hz:.1f} Hz in the velocity (±"
            f"{self.true_velocity_amplitude_m_s * 1e3:.2f} mm/s, ±"
            f"{self.displacement_amplitude_m * 1e6:.1f} µm of displacement; its line "
            f"{self.ratio:.0f} times its neighbours over {self.pieces} pieces of "
            f"{RIPPLE_SEGMENT_S:g} s): the constant-velocity regions are judged steady on the "
            f"velocity averaged over one period ({self.period_s * 1e3:.1f} ms); their mean "
            "velocities and forces are not averaged further"
        )


def find_ripple(
    velocity: np.ndarray,
    block: np.ndarray,
    rate_hz: float,
    gain_at: Callable[[float], float] | None = None,
) -> RippleLine | None:
    """The ripple line of ``velocity`` [m/s] (NaN: none) in contiguous blocks ``block`` (-1:
    invalid), or None (module docstring, "How"). ``gain_at`` (a function of f [Hz]) gives the
    differentiator's gain relative to the ideal one, to state the motion's own amplitude."""
    n_piece = round(RIPPLE_SEGMENT_S * rate_hz)
    f_top = rate_hz / 4.0
    if n_piece < 16 or f_top <= RIPPLE_MIN_HZ or velocity.size < n_piece:
        return None
    valid = (block >= 0) & np.isfinite(velocity)
    # start of every piece: inside one block, every sample with a velocity
    brk = np.ones(velocity.size, dtype=bool)
    brk[1:] = (block[1:] != block[:-1]) | (valid[1:] != valid[:-1])
    run_start = np.nonzero(brk)[0]
    run_stop = np.concatenate((run_start[1:], [velocity.size]))
    starts: list[int] = []
    hop = n_piece // 2
    for a, b in zip(run_start.tolist(), run_stop.tolist(), strict=True):
        if valid[a] and b - a >= n_piece:
            starts.extend(range(a, b - n_piece + 1, hop))
    if len(starts) < RIPPLE_MIN_PIECES:
        return None
    if len(starts) > RIPPLE_MAX_PIECES:
        pick = np.linspace(0, len(starts) - 1, RIPPLE_MAX_PIECES).round().astype(int)
        starts = [starts[i] for i in pick]
    idx = np.asarray(starts)[:, None] + np.arange(n_piece)[None, :]
    pieces = velocity[idx]
    # detrend each piece (least-squares line)
    tt = np.linspace(-1.0, 1.0, n_piece)
    mean = pieces.mean(axis=1, keepdims=True)
    slope = (pieces @ tt)[:, None] / float(tt @ tt)
    pieces = pieces - mean - slope * tt[None, :]
    w = np.hanning(n_piece)
    spectra = np.abs(np.fft.rfft(pieces * w[None, :], axis=1)) ** 2
    # one-sided power spectral density [(m/s)²/Hz]
    psd = np.median(spectra, axis=0) * 2.0 / (rate_hz * float(w @ w))
    f = np.fft.rfftfreq(n_piece, 1.0 / rate_hz)
    df = float(f[1] - f[0])
    band = np.nonzero((f >= RIPPLE_MIN_HZ) & (f <= f_top))[0]
    if band.size == 0:
        return None
    best, best_ratio, best_bg = -1, 0.0, 0.0
    for k in band.tolist():
        near = (np.abs(f - f[k]) <= RIPPLE_NEIGHBOUR_FRACTION * f[k]) & (
            np.abs(np.arange(f.size) - k) > RIPPLE_LINE_BINS
        )
        if not near.any():
            continue
        bg = float(np.median(psd[near]))
        if bg > 0 and psd[k] / bg > best_ratio:
            best, best_ratio, best_bg = k, float(psd[k] / bg), bg
    if best < 1 or best_ratio < RIPPLE_LINE_RATIO or best + 1 >= f.size:
        return None
    # the peak's frequency: a parabola through the log power of the three bins about it
    la, lb, lc = (math.log(max(float(psd[best + j]), 1e-300)) for j in (-1, 0, 1))
    den = la - 2 * lb + lc
    shift = 0.5 * (la - lc) / den if den < 0 else 0.0
    freq = float(f[best]) + max(-0.5, min(0.5, shift)) * df
    lo, hi = max(best - RIPPLE_LINE_BINS, 0), min(best + RIPPLE_LINE_BINS + 1, f.size)
    power = float(np.sum(np.maximum(psd[lo:hi] - best_bg, 0.0)) * df)  # = A²/2
    amp = math.sqrt(2.0 * power)
    gain = 1.0
    if gain_at is not None:
        g = float(gain_at(freq))
        gain = g if g > 0 else 1.0
    true_amp = amp / gain
    return RippleLine(freq, amp, true_amp, true_amp / (2 * math.pi * freq), best_ratio, len(starts))


def period_average(
    velocity: np.ndarray, block: np.ndarray, rate_hz: float, freq_hz: float
) -> np.ndarray:
    """``velocity`` averaged over one period of ``freq_hz`` (module docstring, "How"), centred,
    within each block of ``block``; NaN where the average would reach past a block or a missing
    value."""
    m = rate_hz / freq_hz
    whole = math.floor(m)
    frac = m - whole
    # a kernel of odd length: ``whole`` ones (one fewer when even) and the rest split at the ends
    if whole % 2 == 0:
        core, edge = whole - 1, (1.0 + frac) / 2.0
    else:
        core, edge = whole, frac / 2.0
    kernel = np.concatenate(([edge], np.ones(core), [edge])) / m
    half = kernel.size // 2
    v = np.where(np.isfinite(velocity) & (block >= 0), velocity, np.nan)
    filled = np.where(np.isfinite(v), v, 0.0)
    out = np.convolve(filled, kernel, mode="same")
    # NaN where the kernel reaches a missing value or another block
    bad = (~np.isfinite(v)).astype(np.float64)
    reach = np.convolve(bad, np.ones(kernel.size), mode="same") > 0
    change = np.zeros(v.size, dtype=np.float64)
    if v.size > 1:
        change[1:] = block[1:] != block[:-1]
    cs = np.concatenate(([0.0], np.cumsum(change)))
    k = np.arange(v.size)
    lo = np.maximum(k - half, 0)
    hi = np.minimum(k + half, v.size - 1)
    crosses = (cs[hi + 1] - cs[lo + 1]) > 0
    edge_cut = (k - half < 0) | (k + half > v.size - 1)
    out[reach | crosses | edge_cut] = np.nan
    return out

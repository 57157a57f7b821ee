"""The time base of a run whose DAQ time stamps jitter about a uniform sample clock.

A logger that samples on its ADC's clock and stamps each sample in software (the host's clock
read when the sample arrives) writes samples that are uniform in time, a sample counter that
goes on by one, and stamps that scatter about the period by the host's latency. Differentiating
on those stamps, or cutting contiguous blocks wherever a step is off the period by more than
``conditioning.PERIOD_TOLERANCE``, loses the run: every jittered step would end a block.

The counter says when the samples were taken: sample k at t0 + k·T. ``stamp_time_base`` fits
that line to the stamps (least squares, one common period T, one offset per stretch between
breaks) and gives the fitted line's times as the run's time base, when

* more than ``JITTER_SHARE`` of the steps with the counter on by one are off the period (a few
  off-period steps are a clock set while recording: ``pipeline.SampleTally.clock_findings``
  says so, and the time base stays the stamps'), and
* the stamps keep to the line: their rms residual about it is at most ``RESIDUAL_FACTOR`` times
  the jitter their steps imply (steps of independent jitter σ scatter by σ·√2). Stamps that
  wander from the line (a clock slewed, a logger that does not sample uniformly) keep their
  own times.

A break ends one stretch and starts another with its own offset: the counter jumping (samples
lost: the gap stays a gap) and a clock jump, a step, the counter on by one, off the period by
more than ``JUMP_SIGMAS`` rms of the steps and by more than one period (jitter that keeps the
stamps in order moves a step by less than a period). The jump stays in the time base, where the
contiguity check and the clock findings see it as before.

The period is fitted, not taken from the rate record: the segment markers and events carry the
same clock's stamps, and a line with another slope would drift from them over a long run (a
crystal 50 ppm off is 3.5 ms in 70 s). The resolved DAQ rate (``constants``) agrees with the
stamps' mean step within ``constants.DAQ_STEP_REL_TOL``; the finding gives both.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: a logger's stamps jitter when more than this share of its steps (the counter on by one) is
#: off the period by more than ``conditioning.PERIOD_TOLERANCE``: the share at which
#: ``SampleTally.clock_findings`` calls the steps jitter rather than a clock set
JITTER_SHARE = 0.01
#: a step more than this many rms of the steps off the period is a clock jump, not jitter: the
#: largest of 10⁷ normal steps is 5.3 of their rms
JUMP_SIGMAS = 6.0
#: the stamps keep to the counter's line when their rms residual about it is at most this many
#: times the jitter their steps imply (rms step / √2): independent jitter gives 1, a clock that
#: wanders between samples more
RESIDUAL_FACTOR = 2.0


@dataclass(frozen=True)
class StampTimeBase:
    """The counter's line fitted to jittered stamps (``stamp_time_base``)."""

    #: the fitted time of every sample [ns], on the stamps' clock
    time_ns: np.ndarray
    #: the fitted period [ns] and its standard error (from the residuals)
    period_ns: float
    period_se_ns: float
    #: rms and largest |residual| of the stamps about the line [ns]: their jitter
    jitter_rms_ns: float
    jitter_max_ns: float
    #: the steps off the period by more than ``PERIOD_TOLERANCE`` (the counter on by one), and
    #: all the steps with the counter on by one
    off_steps: int
    steps: int
    #: stretches fitted (one offset each) and the clock jumps among their breaks
    stretches: int
    clock_jumps: int
    #: the DAQ rate the steps were judged by [Hz]
    rate_hz: float

    def describe(self, rate_source: str) -> str:
        """The finding's text: what the stamps do and which time base is used."""
        fitted_hz = 1e9 / self.period_ns
        se_hz = fitted_hz * self.period_se_ns / self.period_ns
        rel = fitted_hz / self.rate_hz - 1.0
        jumps = (
            f"; the {self.clock_jumps} clock jump(s) among them stay in it"
            if self.clock_jumps
            else ""
        )
        return (
            f"DAQ time stamps jitter about a uniform sample clock: {self.off_steps} of "
            f"{self.steps} steps where the sample counter went on by one are off the period "
            f"({1e3 / self.rate_hz:.4g} ms) by more than 25 %, and the stamps scatter about "
            f"the counter's line by {self.jitter_rms_ns / 1e3:.3g} µs rms (largest "
            f"{self.jitter_max_ns / 1e3:.3g} µs): a logger sampling on its own clock and "
            "stamping in software. The analysis' time base is the sample counter × the "
            f"period fitted to the stamps ({fitted_hz:.8g} ± {se_hz:.2g} Hz, "
            f"{rel * 1e6:+.3g} ppm from the {self.rate_hz:g} Hz of {rate_source}, which the "
            f"velocities use), its offset fitted per stretch between gaps ({self.stretches} "
            f"stretch(es){jumps}); the segment markers and events keep their stamps"
        )


def stamp_time_base(time_ns: np.ndarray, seq: np.ndarray, rate_hz: float) -> StampTimeBase | None:
    """The counter's line fitted to the stamps (module docstring), or None where the stamps
    are the time base: they do not jitter (at most ``JITTER_SHARE`` of the steps off the
    period), or they do not keep to the line (``RESIDUAL_FACTOR``)."""
    from rigctl.analysis.conditioning import PERIOD_TOLERANCE

    t = np.asarray(time_ns, dtype=np.int64)
    n = t.size
    if n < 3 or not (math.isfinite(rate_hz) and rate_hz > 0):
        return None
    period = 1e9 / rate_hz
    # uint32 differences wrap exactly as the counter does (mod 2**32)
    dseq_u = np.diff(np.asarray(seq, dtype=np.uint32))
    on = dseq_u == 1
    steps = int(np.count_nonzero(on))
    if steps == 0:
        return None
    # the common case first, in integers (an hour is 7 million steps): few steps off the period
    step_ns = np.diff(t)
    tol = PERIOD_TOLERANCE * period
    off = on & ((step_ns < period - tol) | (step_ns > period + tol))
    if int(np.count_nonzero(off)) <= JITTER_SHARE * steps:
        return None
    dseq = dseq_u.astype(np.int64)
    d = step_ns.astype(float) - period
    small = on & (np.abs(d) <= period)
    if not small.any():
        return None
    rms_step = math.sqrt(float(np.mean(d[small] ** 2)))
    jump = on & (np.abs(d) > max(JUMP_SIGMAS * rms_step, period))
    brk = ~on | jump
    piece = np.concatenate(([0], np.cumsum(brk)))
    k = np.concatenate(([0], np.cumsum(dseq))).astype(float)
    tf = (t - t[0]).astype(float)
    count = np.bincount(piece).astype(float)
    k_mean = np.bincount(piece, k) / count
    t_mean = np.bincount(piece, tf) / count
    kc = k - k_mean[piece]
    tc = tf - t_mean[piece]
    sxx = float(np.dot(kc, kc))
    if sxx <= 0:
        return None
    slope = float(np.dot(kc, tc)) / sxx
    if slope <= 0:
        return None
    res = tc - slope * kc
    rms = math.sqrt(float(np.mean(res**2)))
    if rms > RESIDUAL_FACTOR * rms_step / math.sqrt(2.0):
        return None
    fitted = t[0] + np.rint(t_mean[piece] + slope * kc).astype(np.int64)
    return StampTimeBase(
        time_ns=fitted,
        period_ns=slope,
        period_se_ns=rms / math.sqrt(sxx),
        jitter_rms_ns=rms,
        jitter_max_ns=float(np.max(np.abs(res))),
        off_steps=int(off.sum()),
        steps=steps,
        stretches=int(piece[-1]) + 1,
        clock_jumps=int(jump.sum()),
        rate_hz=rate_hz,
    )

"""The host receive clock against the node's DAQ clock, by least squares. Pure, no I/O.

``host = offset + rate · daq + residual`` over (DAQ time, host receive time) pairs [ns], one
per packet (its last sample). ``rate`` is host seconds per DAQ second (1 for a real-time bench;
a simulated bench running fast has a rate below 1), ``drift_ppm = (rate − 1) · 10⁶``; the
residual's spread is the delivery jitter (``jitter_std_ns``, ``jitter_p99_ns`` of its absolute
value).
"""

from __future__ import annotations

import numpy as np


def fit_clock(pairs: np.ndarray) -> dict[str, float]:
    """The fit of an (n, 2) int64 array of (DAQ time, host time) [ns]; empty with fewer than
    two pairs or no spread in DAQ time. Times are taken relative to the first pair, so
    nanosecond epochs lose no precision in float64."""
    if len(pairs) < 2:
        return {}
    daq = (pairs[:, 0] - pairs[0, 0]).astype(np.float64)
    host = (pairs[:, 1] - pairs[0, 1]).astype(np.float64)
    if np.ptp(daq) == 0:
        return {}
    rate, intercept = np.polyfit(daq, host, 1)
    resid = host - (rate * daq + intercept)
    return {
        "packets": float(len(pairs)),
        "offset_ns": float(pairs[0, 1] - pairs[0, 0] + intercept),
        "rate": float(rate),
        "drift_ppm": float((rate - 1.0) * 1e6),
        "jitter_std_ns": float(np.std(resid)),
        "jitter_p99_ns": float(np.percentile(np.abs(resid), 99)),
    }

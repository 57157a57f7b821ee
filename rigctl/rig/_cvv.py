"""The CVV of the simulated bench: a spool that lags the coil current, and the real area curve.

Response (thesis recommendation 1: the proportional valve's response time is uncertain and must
be measured). The spool (and with it the flow area) follows the coil's mean current through a
first-order lag ``τ_v`` (``[sim.cvv] time_constant_ms``), integrated exactly for a current held
over each DAQ sample: ``i_s[k] = i[k] + (i_s[k−1] − i[k])·exp(−dt/τ_v)``. Behind the coil's own
L/R lag (``rigctl.rig._coil``) a current-command step gives a flow area, and so a damping force,
that rises like two first-order lags in series, ``1 − (τ₁·e^(−t/τ₁) − τ₂·e^(−t/τ₂))/(τ₁ − τ₂)``
in the spool position: its t10/t63/t90 are measurable on the force channel.

Area curve (thesis 4.4: eq. 4.3 "was fitted to limited experimental data", fig. 4.2 shows it
"slightly off"). The real valve's area at spool current ``i_s`` is

    A_real(i_s) = g · A_4.3(clamp(i_s − δI, 0, I_max))

with the true strut's eq. 4.3 coefficients, ``g = area_gain`` and ``δI = current_offset_mA``
(a positive offset: the spool's overlap makes the real valve open later than the polynomial).
The packaged rig: 10 mA later, 2 % less area.

With ``[sim.cvv]`` off the area is eq. 4.3 at the mean coil current, at once (the model's CVV).
``equivalent_current`` inverts eq. 4.3 so that the model's stepper (which takes a current) can be
driven with a real area where the bench runs the reference model's hydraulics.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from rigctl.model.damping import DP_IMAX, cvv_area_core
from rigctl.rig._bench_config import CvvConfig

#: bisection steps of the inversion: 1.5 A / 2**40 ≈ 1e-12 A
_BISECT_STEPS = 40


@njit(cache=True)
def _cvv_block(
    current: np.ndarray,
    dp: np.ndarray,
    lag_on: bool,
    decay: float,
    offset: float,
    gain: float,
    i_s0: float,
    spool_out: np.ndarray,
    area_out: np.ndarray,
) -> float:
    i_s = i_s0
    for k in range(current.size):
        i_s = current[k] + (i_s - current[k]) * decay if lag_on else current[k]
        spool_out[k] = i_s
        area_out[k] = gain * cvv_area_core(i_s - offset, dp)
    return i_s


@njit(cache=True)
def _equivalent_current(area: np.ndarray, dp: np.ndarray, out: np.ndarray) -> None:
    imax = dp[DP_IMAX]
    top = cvv_area_core(imax, dp)
    for k in range(area.size):
        a = area[k]
        if a <= 0.0:
            out[k] = 0.0
            continue
        if a >= top:
            out[k] = imax
            continue
        lo = 0.0
        hi = imax
        for _ in range(_BISECT_STEPS):
            mid = 0.5 * (lo + hi)
            if cvv_area_core(mid, dp) < a:
                lo = mid
            else:
                hi = mid
        out[k] = hi


class CvvValve:
    """Stateful CVV: feed it mean coil current blocks, get (spool current, area) blocks."""

    def __init__(self, config: CvvConfig | None, dp: np.ndarray, rate_hz: float) -> None:
        self.config = config
        self.dp = dp
        dt = 1.0 / rate_hz
        if config is None:
            self._lag_on, self._decay, self._offset, self._gain = False, 0.0, 0.0, 1.0
        else:
            self._lag_on = True
            self._decay = math.exp(-dt / config.time_constant_s)
            self._offset = config.current_offset_A
            self._gain = config.area_gain
        self.i_s = 0.0

    def step(self, current: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n = current.shape[0]
        spool = np.empty(n)
        area = np.empty(n)
        if n:
            self.i_s = _cvv_block(
                np.ascontiguousarray(current, dtype=np.float64),
                self.dp,
                self._lag_on,
                self._decay,
                self._offset,
                self._gain,
                self.i_s,
                spool,
                area,
            )
        return spool, area

    def equivalent_current(self, area: np.ndarray) -> np.ndarray:
        """The current at which eq. 4.3 gives ``area`` [A] (0 for no area, I_max at the top)."""
        out = np.empty(area.shape[0])
        _equivalent_current(np.ascontiguousarray(area, dtype=np.float64), self.dp, out)
        return out

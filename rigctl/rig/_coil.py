"""The CVV current driver of the simulated bench: PWM voltage on an R-L coil, and its monitor.

The ZL72-30's coil is driven by a PWM stage from the supply ``V_s``: the host sets a current, the
driver sets the duty ``D = R·I_set / V_s`` (clamped to 0..1: the driver cannot push more than
``V_s/R``), and the coil's current follows its L/R dynamics (thesis recommendation 1: the
proportional valve's response "needs to be confirmed"; Hydraforce states a coil time constant
of the order of 10 ms)::

    L · di/dt = D·V_s − R·i          (mean over a PWM period)

integrated exactly for a command held over each DAQ sample:
``i[k] = i_ss + (i[k−1] − i_ss)·exp(−dt/τ)``, ``τ = L/R``, ``i_ss = D·V_s/R``. A step of the
command therefore reaches 63.2 % after τ (10 % after 0.105 τ, 90 % after 2.303 τ).

PWM ripple: within a period the current rises at ``(V_s − R·i)/L`` for ``D/f`` and falls at
``R·i/L`` for the rest; for ``1/f ≪ τ`` the ripple is a triangle of peak-to-peak
``ΔI = V_s·D·(1 − D) / (L·f)`` around the mean (largest at D = 0.5). The current monitor passes
it through its anti-aliasing low-pass (2nd-order Butterworth at ``monitor_filter_Hz``: the
triangle's fundamental is attenuated by ``1/sqrt(1 + (f/f_c)⁴)``, the harmonics more, which is
neglected) and adds white noise ``noise_mA``; the monitor is unipolar (0-2 A into the DAQ), so
it reads no less than 0 A. The DAQ samples that monitor: the ``cvv_current``
sample field is the *measured* current; the commands channel keeps the set point. What the
valve's spool sees is the mean current (its own lag, ``rigctl.rig._cvv``, filters the ripple).

An open coil (fault ``coil-open``) carries no current at all from its onset: the monitor reads
0 A (plus noise), the valve closes behind its own lag (0 A is the hardest damping).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from rigctl.rig._bench_config import CoilConfig


@njit(cache=True)
def _coil_block(
    command: np.ndarray,
    t: np.ndarray,
    open_circuit: np.ndarray,
    noise: np.ndarray,
    i0: float,
    dt: float,
    r_ohm: float,
    l_h: float,
    v_s: float,
    f_pwm: float,
    ripple_gain: float,
    noise_a: float,
    mean_out: np.ndarray,
    measured_out: np.ndarray,
) -> float:
    decay = math.exp(-dt * r_ohm / l_h)
    i = i0
    for k in range(command.size):
        if open_circuit[k]:
            i = 0.0
            mean_out[k] = 0.0
            measured_out[k] = max(noise_a * noise[k], 0.0)
            continue
        duty = min(max(r_ohm * command[k] / v_s, 0.0), 1.0)
        i_ss = duty * v_s / r_ohm
        i = i_ss + (i - i_ss) * decay
        pp = v_s * duty * (1.0 - duty) / (l_h * f_pwm)
        # triangle of unit peak-to-peak, phase from the DAQ time (the PWM runs on its own clock)
        ph = t[k] * f_pwm
        ph -= math.floor(ph)
        tri = 2.0 * abs(ph - 0.5) - 0.5
        mean_out[k] = i
        measured_out[k] = max(i + ripple_gain * pp * tri + noise_a * noise[k], 0.0)
    return i


class CoilDriver:
    """Stateful driver + monitor: feed it command blocks, get (mean, measured) current blocks."""

    def __init__(self, config: CoilConfig, rate_hz: float) -> None:
        self.config = config
        self.dt = 1.0 / rate_hz
        c = config
        #: the monitor filter's attenuation of the ripple's fundamental
        self.ripple_gain = 1.0 / math.sqrt(1.0 + (c.pwm_Hz / c.monitor_filter_Hz) ** 4)
        self.i = 0.0

    def ripple_peak_to_peak_A(self, current_A: float) -> float:
        """ΔI = V_s·D·(1 − D)/(L·f) at a steady ``current_A`` [A] (before the monitor filter)."""
        c = self.config
        d = min(max(c.resistance_ohm * current_A / c.supply_V, 0.0), 1.0)
        return c.supply_V * d * (1.0 - d) / (c.inductance_H * c.pwm_Hz)

    def step(
        self, command: np.ndarray, t_s: np.ndarray, open_circuit: np.ndarray, noise: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        c = self.config
        n = command.shape[0]
        mean = np.empty(n)
        measured = np.empty(n)
        if n:
            self.i = _coil_block(
                np.ascontiguousarray(command, dtype=np.float64),
                np.ascontiguousarray(t_s, dtype=np.float64),
                np.ascontiguousarray(open_circuit, dtype=np.bool_),
                np.ascontiguousarray(noise, dtype=np.float64),
                self.i,
                self.dt,
                c.resistance_ohm,
                c.inductance_H,
                c.supply_V,
                c.pwm_Hz,
                self.ripple_gain,
                c.noise_A,
                mean,
                measured,
            )
        return mean, measured

"""A stand-in for a lab's own servo controller and DAQ card, in-process.

A real backend talks to its controller here: a TCP or serial client for the controller's
protocol, a DAQ driver. This one keeps the example self-contained: it *plays* displacement
setpoints, one per DAQ period, as a DAQ card's analogue output buffer would feed the servo
controller, and returns what the DAQ measured at each: the actuator's displacement behind a
first-order position loop, and the force of a linear spring standing in for the strut.

Position loop: x[k+1] = x[k] + a · (setpoint[k] − x[k]), a = 1 − exp(−2π · f_bw / f_daq) (a
first-order lag of bandwidth f_bw, discretised exactly for a setpoint held over each period).
Force: F = c · x [N], c [N/m] (+ compression).
"""

from __future__ import annotations

import math

import numpy as np


class Controller:
    """Servo controller + DAQ: ``connect``, ``enable``, ``play`` blocks of setpoints,
    ``disable``, ``disconnect``."""

    def __init__(self, rate_hz: float, bandwidth_hz: float, stiffness_N_m: float) -> None:
        self.rate_hz = rate_hz
        self.bandwidth_hz = bandwidth_hz
        self.stiffness_N_m = stiffness_N_m
        self._gain = 1.0 - math.exp(-2.0 * math.pi * bandwidth_hz / rate_hz)
        self.position_m = 0.0
        self.connected = False
        self.enabled = False

    def connect(self) -> None:
        self.connected = True

    def enable(self) -> None:
        """Servo on, tracking where the actuator is."""
        self.enabled = True

    def disable(self) -> None:
        self.enabled = False

    def disconnect(self) -> None:
        self.enabled = False
        self.connected = False

    def play(self, setpoint_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The measured displacement [m] and force [N] at each of ``setpoint_m``'s periods."""
        x = np.empty(setpoint_m.shape, dtype=float)
        pos = self.position_m
        for i, target in enumerate(setpoint_m):
            if self.enabled:
                pos += self._gain * (float(target) - pos)
            x[i] = pos
        self.position_m = pos
        return x, self.stiffness_N_m * x

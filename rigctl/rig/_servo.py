"""The servo-hydraulic actuator of the simulated bench: a displacement-controlled closed loop.

The Zwick K7500 controller closes a position loop on the actuator's LVDT (thesis 3.1). Seen from
the setpoint, such a loop behaves like a second-order low-pass; we model the closed loop as

    m_a · ẍ = F_act − F_strut,    F_act = m_a · (ωn² (r − x) − 2 ζ ωn ẋ) + F_strut

i.e. the controller asks for the acceleration of a second-order system of natural frequency
ωn = 2π f_servo (the rig file's ``servo_bandwidth_Hz``) and damping ζ, and the hydraulics supply
it within two saturations:

* force: |F_act| ≤ the actuator's rated force (25 kN, thesis 3.1); with the strut pushing back
  with F_strut, what is left for accelerating the moving mass is bounded, and the actuator
  stalls when the strut force reaches the rating;
* velocity: |ẋ| ≤ the servo valve's flow limit (the rig file's ``velocity_max``);
* stroke: the cylinder's end stops (``stroke``) hold the position within the stroke.

Without velocity feed-forward a position loop lags a ramp by 2ζ/ωn · v (5.6 mm at 1 m/s and
40 Hz): the "realistic lag" a real bench shows and the analysis must cope with.

The strut force acting on the actuator comes from the strut model, which runs block by block
after the actuator; within one block the force of the previous block's last sample is used
(a lag of one block, 10–50 ms, that only matters when the actuator saturates).

Integration: explicit velocity and trapezoidal position updates, ``_SUBSTEPS`` sub-steps per
sample, stable and accurate for ωn·dt ≲ 0.3 (40 Hz at 1 kHz: 0.25 per sample, 0.06 per
sub-step). The setpoint is interpolated linearly between its samples (the Zwick gets an
analogue signal), and sample ``i``'s displacement is the actuator's position at its instant.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: well-damped closed loop, the usual tuning of a servo-hydraulic position loop
SERVO_DAMPING_RATIO = 0.7
#: assumed: actuator piston, rod and load cell of a 25 kN hydropulse, order of 40 kg
ACTUATOR_MOVING_MASS_KG = 40.0
_SUBSTEPS = 4


@njit(cache=True)
def _servo_block(
    setpoint: np.ndarray,
    dt: float,
    r0: float,
    x0: float,
    v0: float,
    omega_n: float,
    zeta: float,
    mass: float,
    force_max: float,
    velocity_max: float,
    strut_force: float,
    x_min: float,
    x_max: float,
    x_out: np.ndarray,
    v_out: np.ndarray,
) -> tuple[float, float]:
    h = dt / _SUBSTEPS
    x = x0
    v = v0
    r_prev = r0
    w2 = omega_n * omega_n
    for i in range(setpoint.shape[0]):
        r_next = setpoint[i]
        for j in range(_SUBSTEPS):
            # the setpoint is continuous (an analogue signal): interpolate it between samples
            r = r_prev + (r_next - r_prev) * j / _SUBSTEPS
            a = w2 * (r - x) - 2.0 * zeta * omega_n * v
            f_act = mass * a + strut_force
            if f_act > force_max:
                f_act = force_max
            elif f_act < -force_max:
                f_act = -force_max
            a = (f_act - strut_force) / mass
            v_old = v
            v += a * h
            if v > velocity_max:
                v = velocity_max
            elif v < -velocity_max:
                v = -velocity_max
            x += 0.5 * (v_old + v) * h  # trapezoidal: no half-step lead of the position
            # the cylinder's end stops: the actuator cannot leave its stroke
            if x > x_max:
                x = x_max
                v = min(v, 0.0)
            elif x < x_min:
                x = x_min
                v = max(v, 0.0)
        x_out[i] = x
        v_out[i] = v
        r_prev = r_next
    return x, v


class Servo:
    """Stateful actuator: feed it setpoint blocks, get displacement and velocity blocks."""

    def __init__(
        self,
        *,
        dt: float,
        bandwidth_hz: float,
        force_max: float,
        velocity_max: float,
        x0: float = 0.0,
        zeta: float = SERVO_DAMPING_RATIO,
        mass: float = ACTUATOR_MOVING_MASS_KG,
        stroke: tuple[float, float] = (-math.inf, math.inf),
    ) -> None:
        self.dt = dt
        self.omega_n = 2.0 * math.pi * bandwidth_hz
        self.zeta = zeta
        self.mass = mass
        self.force_max = force_max
        self.velocity_max = velocity_max
        self.stroke = stroke
        self.x = x0
        self.v = 0.0
        #: the last setpoint sample, where the next block's interpolation starts
        self.r = x0

    def step(self, setpoint: np.ndarray, strut_force: float) -> tuple[np.ndarray, np.ndarray]:
        n = setpoint.shape[0]
        x_out = np.empty(n)
        v_out = np.empty(n)
        if n:
            self.x, self.v = _servo_block(
                np.ascontiguousarray(setpoint, dtype=np.float64),
                self.dt,
                self.r,
                self.x,
                self.v,
                self.omega_n,
                self.zeta,
                self.mass,
                self.force_max,
                self.velocity_max,
                0.0 if not math.isfinite(strut_force) else strut_force,
                self.stroke[0],
                self.stroke[1],
                x_out,
                v_out,
            )
            self.r = float(setpoint[-1])
        return x_out, v_out

"""Trapezoidal motion profiles: how a trajectory segment becomes a setpoint over time.

One implementation, used by the plan (durations, predictions), the simulated bench and the CAN
node's interpolator, so that all three agree to the sample.

A segment moves from ``x0`` to ``target`` with velocity magnitude at most ``v`` and acceleration
magnitude at most ``a``: accelerate at ``a``, cruise at ``v``, decelerate at ``a`` (a triangle when
the distance is too short to reach ``v``), then dwell. Every profile starts and ends at rest, so
reversals always have bounded acceleration.

A sine segment (``TrajectorySegment.is_sine``) becomes a ``SineProfile`` instead:
``x(t) = x0 + A (1 - cos ωt)``, ``ω = 2πf``, for a whole number of cycles from the rebound end
``x0`` (centre ``x0 + A``), so it too starts and ends at rest at ``x0``; its velocity is
``A ω sin ωt`` (peak ``A ω`` at the centre, compression first) and its acceleration
``A ω² cos ωt`` (peak ``A ω²`` at the ends, a step of that size at the start and the end).
Both profiles offer the same interface (``position``, ``velocity``, ``time_at``, ``duration``,
``target``, ``v_peak``, ``accel``, ``extent``), so the plan, the simulated bench and the CAN node
use either without asking which.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rigctl.rig.base import TrajectorySegment


@dataclass(frozen=True)
class Profile:
    """The motion of one segment from ``x0``; times in s from the segment's start."""

    x0: float
    target: float
    v_peak: float  # reached velocity magnitude (< v for a triangle)
    accel: float
    t_accel: float  # duration of the acceleration (= deceleration) phase
    t_cruise: float
    dwell: float

    @property
    def direction(self) -> float:
        return 1.0 if self.target >= self.x0 else -1.0

    @property
    def t_move(self) -> float:
        return 2.0 * self.t_accel + self.t_cruise

    @property
    def duration(self) -> float:
        return self.t_move + self.dwell

    @property
    def extent(self) -> tuple[float, float]:
        """Lowest and highest setpoint of the motion [m]."""
        return min(self.x0, self.target), max(self.x0, self.target)

    def position(self, t: np.ndarray) -> np.ndarray:
        """Setpoint [m] at times ``t`` [s] (clipped to the segment)."""
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.t_move)
        a, ta, tc, vp = self.accel, self.t_accel, self.t_cruise, self.v_peak
        d_acc = 0.5 * a * ta * ta
        s = np.where(
            t < ta,
            0.5 * a * t * t,
            np.where(
                t < ta + tc,
                d_acc + vp * (t - ta),
                d_acc + vp * tc + vp * (t - ta - tc) - 0.5 * a * (t - ta - tc) ** 2,
            ),
        )
        return self.x0 + self.direction * s

    def velocity(self, t: np.ndarray) -> np.ndarray:
        """Setpoint velocity [m/s] at times ``t`` [s]."""
        t = np.asarray(t, dtype=float)
        a, ta, tc, vp = self.accel, self.t_accel, self.t_cruise, self.v_peak
        speed = np.where(
            t < 0.0,
            0.0,
            np.where(
                t < ta,
                a * t,
                np.where(t < ta + tc, vp, np.maximum(vp - a * (t - ta - tc), 0.0)),
            ),
        )
        speed = np.where(t >= self.t_move, 0.0, speed)
        return self.direction * speed

    def time_at(self, x: float) -> float | None:
        """First time [s] the setpoint passes ``x``, or None if it never does."""
        lo, hi = sorted((self.x0, self.target))
        if not lo <= x <= hi:
            return None
        s = abs(x - self.x0)
        a, ta, tc, vp = self.accel, self.t_accel, self.t_cruise, self.v_peak
        d_acc = 0.5 * a * ta * ta
        if s <= d_acc:
            return math.sqrt(2.0 * s / a) if a > 0 else 0.0
        if s <= d_acc + vp * tc:
            return ta + (s - d_acc) / vp
        rest = s - d_acc - vp * tc  # distance into deceleration
        disc = max(vp * vp - 2.0 * a * rest, 0.0)
        return ta + tc + (vp - math.sqrt(disc)) / a


@dataclass(frozen=True)
class SineProfile:
    """Sine motion of one segment from ``x0`` (module docstring); times in s from its start."""

    x0: float
    amplitude: float  # A [m]
    frequency: float  # f [Hz]
    cycles: int
    dwell: float

    @property
    def omega(self) -> float:
        return 2.0 * math.pi * self.frequency

    @property
    def target(self) -> float:
        return self.x0

    @property
    def v_peak(self) -> float:
        return self.amplitude * self.omega

    @property
    def accel(self) -> float:
        return self.amplitude * self.omega**2

    @property
    def t_cruise(self) -> float:
        return 0.0

    @property
    def t_move(self) -> float:
        return self.cycles / self.frequency

    @property
    def duration(self) -> float:
        return self.t_move + self.dwell

    @property
    def centre(self) -> float:
        return self.x0 + self.amplitude

    @property
    def extent(self) -> tuple[float, float]:
        return self.x0, self.x0 + 2.0 * self.amplitude

    def position(self, t: np.ndarray) -> np.ndarray:
        """Setpoint [m] at times ``t`` [s]: ``x0 + A (1 - cos ωt)``, ``x0`` outside the motion."""
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.t_move)
        return self.x0 + self.amplitude * (1.0 - np.cos(self.omega * t))

    def velocity(self, t: np.ndarray) -> np.ndarray:
        """Setpoint velocity [m/s]: ``A ω sin ωt``, 0 outside the motion."""
        t = np.asarray(t, dtype=float)
        inside = (t >= 0.0) & (t < self.t_move)
        return np.where(inside, self.v_peak * np.sin(self.omega * t), 0.0)

    def time_at(self, x: float) -> float | None:
        """First time [s] the setpoint passes ``x`` (on the first compression half-cycle)."""
        lo, hi = self.extent
        if not lo <= x <= hi or self.amplitude <= 0.0:
            return None
        return math.acos(1.0 - (x - self.x0) / self.amplitude) / self.omega


#: the motion of one segment
Motion = Profile | SineProfile


def profile(x0: float, segment: TrajectorySegment) -> Motion:
    """The motion of ``segment`` starting at rest at ``x0``: its sine or trapezoidal profile."""
    if segment.is_sine:
        return SineProfile(
            x0,
            segment.sine_amplitude_m,
            segment.sine_frequency_hz,
            segment.sine_cycles,
            segment.dwell_s,
        )
    return make_profile(
        x0, segment.target_m, segment.velocity_m_s, segment.accel_m_s2, segment.dwell_s
    )


def make_profile(
    x0: float, target: float, v_max: float, a_max: float, dwell: float = 0.0
) -> Profile:
    distance = abs(target - x0)
    if distance == 0.0 or v_max <= 0.0 or a_max <= 0.0:
        return Profile(
            x0, target if distance == 0.0 else x0, 0.0, max(a_max, 1e-12), 0.0, 0.0, dwell
        )
    t_accel = v_max / a_max
    if a_max * t_accel * t_accel >= distance:  # triangle: never reaches v_max
        t_accel = math.sqrt(distance / a_max)
        return Profile(x0, target, a_max * t_accel, a_max, t_accel, 0.0, dwell)
    t_cruise = (distance - a_max * t_accel * t_accel) / v_max
    return Profile(x0, target, v_max, a_max, t_accel, t_cruise, dwell)

"""Test plans for the truth generator: timed segments (strokes, positioning moves, holds, sine
cycles) with their motion, written here from scratch (not ``rigctl.procedure`` or
``rigctl.rig.trajectory``).

A stroke or move is a trapezoid: constant acceleration ``a`` to the speed ``V``, cruise, constant
deceleration, then the dwell at the target (inside the segment, as rigctl's plans have it). When
the distance is too short for the speed the profile is a triangle. A sine segment is a
scotch-yoke motion ``x = x_c - A·cos(2π f t)`` from the bottom of its stroke (at rest) for a
whole number of cycles, then its dwell; a hold stands still. Each segment has a CVV current and
an accumulator selection; valves switch only at the charge position (the gas model's
requirement, ``strut`` module).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from tests.truth.strut import SELECTIONS

#: the first segment starts here [s] after the first sample (the bench arming, as rigctl runs)
PLAN_START_S = 0.05


@dataclass(frozen=True)
class Segment:
    """One plan segment. SI units; velocities signed (+ compression)."""

    kind: str  # "stroke" | "move" | "hold" | "sine"
    label: str
    start_m: float
    target_m: float
    speed_m_s: float  # |V| of a stroke/move; peak velocity of a sine
    accel_m_s2: float
    dwell_s: float
    current_A: float
    selection: str
    group: str = ""
    repeat: int = 0
    duration_hold_s: float = 0.0
    amplitude_m: float = 0.0
    frequency_Hz: float = 0.0
    cycles: int = 0
    settle_cycles: int = 0
    index: int = -1
    t_start_s: float = math.nan
    #: a CVV current change inside the motion: to ``switch_current_A`` once the setpoint has
    #: passed ``switch_at_m`` (NaN: none); ``switch_recorded`` False leaves it out of the
    #: segment's ``actions`` (a change the recording does not state: only the measured current
    #: shows it)
    switch_at_m: float = math.nan
    switch_current_A: float = math.nan
    switch_recorded: bool = True

    # --- motion ---------------------------------------------------------------------------

    @property
    def direction(self) -> str:
        if self.kind == "sine":
            return "both"
        d = self.target_m - self.start_m
        return "compression" if d > 0 else "rebound" if d < 0 else "none"

    @property
    def sign(self) -> float:
        d = self.target_m - self.start_m
        return 1.0 if d > 0 else -1.0 if d < 0 else 0.0

    def _trapezoid(self) -> tuple[float, float, float]:
        """(peak speed, accel time, cruise time)."""
        dist = abs(self.target_m - self.start_m)
        v, a = self.speed_m_s, self.accel_m_s2
        if dist == 0:
            return 0.0, 0.0, 0.0
        if dist >= v * v / a:
            return v, v / a, (dist - v * v / a) / v
        vp = math.sqrt(dist * a)
        return vp, vp / a, 0.0

    @property
    def motion_s(self) -> float:
        if self.kind == "hold":
            return 0.0
        if self.kind == "sine":
            return self.cycles / self.frequency_Hz
        _, ta, tc = self._trapezoid()
        return 2 * ta + tc

    @property
    def duration_s(self) -> float:
        if self.kind == "hold":
            return self.duration_hold_s
        return self.motion_s + self.dwell_s

    @property
    def t_end_s(self) -> float:
        return self.t_start_s + self.duration_s

    @property
    def nominal_velocity_m_s(self) -> float:
        """Signed cruise velocity of a stroke/move; 0 for a hold; NaN for a sine."""
        if self.kind == "hold":
            return 0.0
        if self.kind == "sine":
            return math.nan
        return self.sign * self.speed_m_s

    def cv_window(self) -> tuple[float, float] | None:
        """Absolute times [s] of the setpoint's constant-velocity cruise (strokes and moves)."""
        if self.kind not in ("stroke", "move"):
            return None
        vp, ta, tc = self._trapezoid()
        if tc <= 0 or vp < self.speed_m_s:
            return None
        return self.t_start_s + ta, self.t_start_s + ta + tc

    def position(self, t: np.ndarray) -> np.ndarray:
        """Setpoint [m] at local times ``t`` [s] (0 = segment start)."""
        t = np.asarray(t, dtype=float)
        if self.kind == "hold":
            return np.full(t.shape, self.start_m)
        if self.kind == "sine":
            w = 2 * math.pi * self.frequency_Hz
            tt = np.clip(t, 0.0, self.motion_s)
            return self.start_m + self.amplitude_m * (1.0 - np.cos(w * tt))
        vp, ta, tc = self._trapezoid()
        a, s = self.accel_m_s2, self.sign
        tm = 2 * ta + tc
        tt = np.clip(t, 0.0, tm)
        d = np.where(
            tt < ta,
            0.5 * a * tt * tt,
            np.where(
                tt < ta + tc,
                0.5 * a * ta * ta + vp * (tt - ta),
                abs(self.target_m - self.start_m) - 0.5 * a * (tm - tt) ** 2,
            ),
        )
        return self.start_m + s * d

    def velocity(self, t: np.ndarray) -> np.ndarray:
        """Setpoint velocity [m/s] at local times ``t`` [s]."""
        t = np.asarray(t, dtype=float)
        if self.kind == "hold":
            return np.zeros(t.shape)
        if self.kind == "sine":
            w = 2 * math.pi * self.frequency_Hz
            inside = (t >= 0) & (t <= self.motion_s)
            return np.where(inside, self.amplitude_m * w * np.sin(w * t), 0.0)
        vp, ta, tc = self._trapezoid()
        a, s = self.accel_m_s2, self.sign
        tm = 2 * ta + tc
        v = np.where(
            t < 0,
            0.0,
            np.where(t < ta, a * t, np.where(t < ta + tc, vp, np.maximum(a * (tm - t), 0.0))),
        )
        return s * v

    def switch_time_s(self) -> float | None:
        """Absolute time [s] at which the setpoint passes ``switch_at_m`` (the command
        changes), or None without a switch."""
        if not math.isfinite(self.switch_at_m) or self.kind not in ("stroke", "move"):
            return None
        t = np.linspace(0.0, self.motion_s, max(2, round(self.motion_s * 1e5) + 1))
        past = np.nonzero(self.sign * (self.position(t) - self.switch_at_m) >= 0)[0]
        return self.t_start_s + float(t[past[0]]) if past.size else None

    def actions(self) -> list[dict[str, float]]:
        """The segment's recorded mid-motion actions (as the runner writes them)."""
        if not math.isfinite(self.switch_at_m) or not self.switch_recorded:
            return []
        return [{"at_position_m": self.switch_at_m, "cvv_current_A": self.switch_current_A}]

    def record(self) -> dict[str, object]:
        """The segment's fields as rigctl's runner writes them on the segments channel
        (valve1/valve2 = accumulator connected)."""
        v1, v2 = SELECTIONS[self.selection]
        rec: dict[str, object] = {
            "index": self.index,
            "kind": self.kind,
            "label": self.label,
            "nominal_velocity_m_s": self.nominal_velocity_m_s,
            "start_m": self.start_m,
            "target_m": self.target_m,
            "stroke_m": abs(self.target_m - self.start_m),
            "direction": self.direction,
            "cvv_current_A": self.current_A,
            "valve1": v1,
            "valve2": v2,
            "accumulators": self.selection,
            "accel_m_s2": self.accel_m_s2,
            "dwell_s": self.dwell_s,
            "duration_s": self.duration_s,
            "t_start_s": self.t_start_s - PLAN_START_S,
            "group": self.group,
            "point": 0,
            "repeat": self.repeat,
            "step": 1,
            "line": 0,
            "actions": self.actions(),
        }
        if self.kind == "sine":
            rec |= {
                "stroke_m": 2 * self.amplitude_m,
                "amplitude_m": self.amplitude_m,
                "frequency_Hz": self.frequency_Hz,
                "peak_velocity_m_s": self.speed_m_s,
                "cycles": self.cycles,
                "settle_cycles": self.settle_cycles,
            }
        return rec


@dataclass(frozen=True)
class Plan:
    name: str
    description: str
    segments: tuple[Segment, ...]

    @property
    def end_s(self) -> float:
        return self.segments[-1].t_end_s


def timed(
    name: str, description: str, segments: list[Segment], switch_anywhere: bool = False
) -> Plan:
    """Number the segments and lay them end to end from ``PLAN_START_S``; check that each one
    starts where the previous ended and that valves switch only at the charge position (unless
    ``switch_anywhere``: for a bench whose valves let unequal pressures equalise,
    ``bench.SV10Valve``)."""
    out = []
    t = PLAN_START_S
    x = 0.0
    sel = segments[0].selection
    for i, s in enumerate(segments):
        if abs(s.start_m - x) > 1e-12:
            raise ValueError(f"segment {i} ({s.label}) starts at {s.start_m} m, not at {x} m")
        if s.selection != sel and abs(x) > 1e-12 and not switch_anywhere:
            raise ValueError(f"segment {i} switches valves away from the charge position")
        if s.selection == "none" and s.kind != "hold":
            raise ValueError("a locked strut (no accumulator) cannot move")
        out.append(replace(s, index=i, t_start_s=t))
        t += s.duration_s
        x = s.target_m
        sel = s.selection
    return Plan(name, description, tuple(out))


# --- the procedures -------------------------------------------------------------------------

#: stroke acceleration [m/s²] and the planned constant-velocity time of a stroke [s]
STROKE_ACCEL = 25.0
CRUISE_S = 0.1
#: the longest stroke [m]; strokes run from BASE_M upwards and back
MAX_STROKE_M = 0.09
BASE_M = -0.045
MOVE_SPEED = 0.1
MOVE_ACCEL = 2.0

DAMPING_VELOCITIES = (0.03, 0.06, 0.09, 0.13, 0.18, 0.24, 0.30, 0.37, 0.45, 0.55, 0.70)
DAMPING_CURRENTS = (0.0, 0.75, 1.5)


def _move(x0: float, x1: float, current: float, sel: str, group: str) -> Segment:
    return Segment(
        "move",
        f"{group}: move to {x1 * 1e3:+.0f} mm",
        x0,
        x1,
        MOVE_SPEED,
        MOVE_ACCEL,
        0.1,
        current,
        sel,
        group,
    )


def _hold(x: float, seconds: float, current: float, sel: str, group: str) -> Segment:
    return Segment(
        "hold",
        f"{group}: hold",
        x,
        x,
        0.0,
        1.0,
        0.0,
        current,
        sel,
        group,
        duration_hold_s=seconds,
    )


def damping_plan(
    velocities: tuple[float, ...] = DAMPING_VELOCITIES,
    currents: tuple[float, ...] = DAMPING_CURRENTS,
    selection: str = "1",
    dwell_s: float = 0.08,
    moves: bool = True,
) -> Plan:
    """Per current: hold at 0 (the current and valves change), positioning move to the base,
    a compression and a rebound stroke at each velocity, move back to 0.

    ``moves=False`` leaves out the positioning moves and holds (the strokes then start at the
    base position from the first segment: one approach move remains, a plan must start at 0).
    """
    segs: list[Segment] = []
    first = True
    for cur in currents:
        group = f"{cur:g} A, accumulator {selection}"
        if moves or first:
            segs.append(_hold(0.0, 0.25, cur, selection, group))
            segs.append(_move(0.0, BASE_M, cur, selection, group))
        first = False
        for v in velocities:
            stroke = min(MAX_STROKE_M, v * CRUISE_S + v * v / STROKE_ACCEL)
            for sign in (1.0, -1.0):
                x0 = BASE_M if sign > 0 else BASE_M + stroke
                x1 = BASE_M + stroke if sign > 0 else BASE_M
                name = "compression" if sign > 0 else "rebound"
                segs.append(
                    Segment(
                        "stroke",
                        f"{group}: {name} {v * 1e3:g} mm/s",
                        x0,
                        x1,
                        v,
                        STROKE_ACCEL,
                        dwell_s,
                        cur,
                        selection,
                        group,
                    )
                )
        if moves:
            segs.append(_move(BASE_M, 0.0, cur, selection, group))
    return timed("truth-damping", "damping envelope of the analytic truth strut", segs)


FRICTION_SLOW = ((0.002, 0.004), (0.005, 0.005))  # (speed, stroke)
FRICTION_FAST = (0.05, 0.1, 0.2, 0.35)


def friction_plan(current: float = 1.5, selection: str = "1", repeats: int = 1) -> Plan:
    """Slow strokes (2 and 5 mm/s, gentle reversals at 0.5 m/s²) for the breakaway friction,
    then 40 mm strokes at 0.05-0.35 m/s for the dynamic level, ``repeats`` times (the same
    strokes again, each time with the segments' ``repeat`` counting)."""
    group = f"friction, {current:g} A"
    segs = [_hold(0.0, 0.2, current, selection, group)]
    x = 0.0
    for v, stroke in FRICTION_SLOW:
        for sign in (1.0, -1.0):
            x1 = x + sign * stroke
            segs.append(
                Segment(
                    "stroke",
                    f"{group}: {v * 1e3:g} mm/s",
                    x,
                    x1,
                    v,
                    0.5,
                    0.2,
                    current,
                    selection,
                    group,
                )
            )
            x = x1
    segs.append(_move(x, -0.02, current, selection, group))
    x = -0.02
    for rep in range(repeats):
        for v in FRICTION_FAST:
            for sign in (1.0, -1.0):
                x1 = x + sign * 0.04
                segs.append(
                    Segment(
                        "stroke",
                        f"{group}: {v * 1e3:g} mm/s",
                        x,
                        x1,
                        v,
                        STROKE_ACCEL,
                        0.08,
                        current,
                        selection,
                        group,
                        repeat=rep,
                    )
                )
                x = x1
    segs.append(_move(x, 0.0, current, selection, group))
    return timed("truth-friction", "friction of the analytic truth strut", segs)


#: breakaway plan: cruise speeds [m/s] of the strokes from rest, their acceleration [m/s²]
#: (gentle: the sensors' low-passes resolve the peak) and the cruise time [s]
BREAKAWAY_SPEEDS = (0.01, 0.03, 0.1)
BREAKAWAY_ACCEL = 0.5
BREAKAWAY_CRUISE_S = 0.15


def breakaway_plan(
    speeds: tuple[float, ...] = BREAKAWAY_SPEEDS,
    repeats: int = 2,
    accel: float = BREAKAWAY_ACCEL,
    current: float = 1.5,
    selection: str = "1",
) -> Plan:
    """Breakaways from strokes at several speeds: per repeat and speed a compression stroke
    from rest and a rebound stroke back, each accelerating at ``accel`` from standstill (the
    dwell between them), so every stroke starts with a breakaway whose peak lies in its first
    mm/s whatever its cruise speed."""
    group = f"breakaway, {current:g} A"
    segs = [_hold(0.0, 0.2, current, selection, group)]
    for rep in range(repeats):
        for v in speeds:
            stroke = v * BREAKAWAY_CRUISE_S + v * v / accel
            for sign in (1.0, -1.0):
                x0, x1 = (0.0, stroke) if sign > 0 else (stroke, 0.0)
                name = "compression" if sign > 0 else "rebound"
                segs.append(
                    Segment(
                        "stroke",
                        f"{group}: {name} {v * 1e3:g} mm/s",
                        x0,
                        x1,
                        v,
                        accel,
                        0.2,
                        current,
                        selection,
                        group,
                        repeat=rep,
                    )
                )
    return timed("truth-breakaway", "breakaways of the analytic truth strut", segs)


SPRING_SPEED = 0.018
SPRING_STROKES = {"1": 0.02, "both": 0.02, "2": 0.012}


def spring_plan(current: float = 1.5, strokes: dict[str, float] | None = None) -> Plan:
    """Per selection: hold at 0 (valves switch), one slow cycle 0 → +L → -L → 0 at 18 mm/s."""
    segs: list[Segment] = []
    for sel, length in (strokes or SPRING_STROKES).items():
        group = f"spring, accumulator {sel}"
        segs.append(_hold(0.0, 0.3, current, sel, group))
        for x0, x1 in ((0.0, length), (length, -length), (-length, 0.0)):
            segs.append(
                Segment(
                    "stroke",
                    f"{group}: {x0 * 1e3:+.0f} → {x1 * 1e3:+.0f} mm",
                    x0,
                    x1,
                    SPRING_SPEED,
                    0.5,
                    0.1,
                    current,
                    sel,
                    group,
                )
            )
    return timed("truth-spring", "gas spring of the analytic truth strut", segs)


def thermal_spring_plan(
    speeds: tuple[float, ...] = (0.002, 0.02),
    length: float = 0.015,
    repeats: int = 1,
    dwell_s: float = 0.5,
    current: float = 1.5,
    approach_dwell_s: float | None = None,
) -> Plan:
    """Accumulator 1 only: a hold at 0, a move to -L, then per repeat and speed a full cycle
    -L → +L → -L (each displacement bin met once per direction and speed), with ``dwell_s`` at
    rest after each stroke (the rests a charge drift is read at), and a move back to 0.
    ``approach_dwell_s`` (``dwell_s`` unless given): the rest after the move to -L. Longer
    than ``dwell_s`` on a thermal gas, the first cycle starts from a gas nearer the wall's
    temperature than the repeats, which start from one cooled by the rebound before: repeated
    strokes then differ by an offset at every displacement (their thermal history)."""
    sel = "1"
    group = "thermal spring"
    first = dwell_s if approach_dwell_s is None else approach_dwell_s
    segs: list[Segment] = [
        _hold(0.0, 0.5, current, sel, group),
        Segment("move", f"{group}: to -L", 0.0, -length, 0.02, 0.5, first, current, sel, group),
    ]
    for rep in range(repeats):
        for speed in speeds:
            name = f"{group} {speed * 1e3:g} mm/s"
            for x0, x1 in ((-length, length), (length, -length)):
                segs.append(
                    Segment(
                        "stroke",
                        f"{name}: {x0 * 1e3:+.0f} → {x1 * 1e3:+.0f} mm",
                        x0,
                        x1,
                        speed,
                        0.5,
                        dwell_s,
                        current,
                        sel,
                        name,
                        repeat=rep,
                    )
                )
    segs.append(
        Segment("move", f"{group}: home", -length, 0.0, 0.02, 0.5, 0.3, current, sel, group)
    )
    return timed("truth-thermal-spring", "thermal gas spring of the truth strut", segs)


SINE_TESTS = ((0.015, 1.0), (0.015, 2.0), (0.015, 4.0), (0.03, 2.0), (0.03, 4.0))


def sine_plan(
    tests: tuple[tuple[float, float], ...] = SINE_TESTS,
    current: float = 0.75,
    selection: str = "1",
    cycles: int = 3,
    settle_cycles: int = 1,
    centre_m: float = 0.0,
    rest_s: float = 0.2,
) -> Plan:
    """Crank-dyno tests: a rest of ``rest_s`` at the centre (where the static force is
    measured), then per (amplitude, frequency) a move to the bottom of the stroke and
    ``cycles`` sine cycles (the first ``settle_cycles`` for settling), then back to the centre."""
    segs: list[Segment] = [_hold(0.0, rest_s, current, selection, "sine")]
    x = 0.0
    for amp, freq in tests:
        group = f"sine {amp * 1e3:g} mm {freq:g} Hz"
        bottom = centre_m - amp
        segs.append(_move(x, bottom, current, selection, group))
        segs.append(
            Segment(
                "sine",
                f"{group}, {current:g} A",
                bottom,
                bottom,
                2 * math.pi * freq * amp,
                0.0,
                0.1,
                current,
                selection,
                group,
                amplitude_m=amp,
                frequency_Hz=freq,
                cycles=cycles,
                settle_cycles=settle_cycles,
            )
        )
        x = bottom
    segs.append(_move(x, 0.0, current, selection, "sine"))
    return timed("truth-sine", "sinusoidal (crank-dyno) tests of the analytic truth strut", segs)


#: SV10 openings of ``sv10_plan``: (accumulator stroked alone, stroke [m]); on the truth strut
#: about +1, +2 and -1 MPa over the valve when the other one opens
SV10_STROKES = ((1, 0.023), (1, 0.041), (1, -0.030), (2, 0.006), (2, 0.011), (2, -0.008))


def sv10_plan(current: float = 1.5) -> Plan:
    """SV10 openings under a pressure drop (as ``procedures/identify-sv10.toml``): per entry of
    ``SV10_STROKES``, one accumulator stroked alone and held 0.3 s, then the other valve opened
    for 0.4 s at rest, both moved back to the charge position. Run it on a bench with an
    ``SV10Valve`` (without one the pressures cannot equalise)."""
    segs: list[Segment] = [_hold(0.0, 0.3, current, "both", "sv10")]
    for acc, stroke in SV10_STROKES:
        alone = str(acc)
        group = f"sv10: accumulator {acc} to {stroke * 1e3:+.0f} mm, then both"
        segs.append(_hold(0.0, 0.3, current, alone, group))
        segs.append(_move(0.0, stroke, current, alone, group))
        segs.append(_hold(stroke, 0.3, current, alone, group))
        segs.append(_hold(stroke, 0.4, current, "both", group))
        segs.append(_move(stroke, 0.0, current, "both", group))
    return timed("truth-sv10", "SV10 openings under a pressure drop", segs, switch_anywhere=True)


#: the strokes of ``cvv_switch_plan`` [m/s] and their currents either side of the switch [A]
SWITCH_VELOCITIES = (0.06, 0.13)
SWITCH_CURRENTS = (0.75, 1.5)


def cvv_switch_plan(recorded: bool = True) -> Plan:
    """Strokes over the whole travel whose CVV current changes at the charge position (x = 0):
    0.75 → 1.5 A in compression, 1.5 → 0.75 A in rebound (the thesis' CVV step test, a
    ``[[step.switch]]``). ``recorded`` False leaves the change out of the segments' actions:
    the recording says 0.75 A (1.5 A) for the whole stroke, and only the measured current
    shows the change."""
    low, high = SWITCH_CURRENTS
    group = "cvv switch"
    segs: list[Segment] = [_hold(0.0, 0.25, low, "1", group), _move(0.0, BASE_M, low, "1", group)]
    for v in SWITCH_VELOCITIES:
        for sign in (1.0, -1.0):
            x0, x1 = (BASE_M, -BASE_M) if sign > 0 else (-BASE_M, BASE_M)
            start, end = (low, high) if sign > 0 else (high, low)
            segs.append(
                Segment(
                    "stroke",
                    f"{group}: {'compression' if sign > 0 else 'rebound'} {v * 1e3:g} mm/s",
                    x0,
                    x1,
                    v,
                    STROKE_ACCEL,
                    0.08,
                    start,
                    "1",
                    group,
                    switch_at_m=0.0,
                    switch_current_A=end,
                    switch_recorded=recorded,
                )
            )
    segs.append(_move(BASE_M, 0.0, low, "1", group))
    name = "truth-cvv-switch" + ("" if recorded else "-unrecorded")
    return timed(name, "CVV current changes in the middle of strokes", segs)

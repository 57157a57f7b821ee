"""Expansion of a procedure into a plan: the timed segments the runner sends to the bench.

Every motion is a ``TrajectorySegment`` whose timing comes from the one trapezoidal profile
(``rigctl.rig.trajectory``), so the plan's durations, the simulated bench and the CAN node agree
to the sample. Segment index order is execution order.

Sign convention: displacement and velocity positive in compression (strut shortening). A
stroke towards larger displacement is a compression stroke; ``nominal_velocity_m_s`` carries
that sign, while the ``TrajectorySegment`` carries the magnitude (the direction is the target).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from rigctl.errors import ProcedureError
from rigctl.procedure._format import (
    _TIME_MAX_S,
    ACCUMULATORS,
    Procedure,
    Step,
    Switch,
    ValveState,
    accumulators_of,
)
from rigctl.rig.base import SegmentAction, TrajectorySegment
from rigctl.rig.config import RigConfig
from rigctl.rig.trajectory import Motion, profile

#: positions closer than this are the same position (the LVDT resolves about 4 µm, 16 bit on
#: ±125 mm); avoids approach moves of rounding-error length
_SAME_POSITION_M = 1e-9

KINDS = ("move", "stroke", "hold", "sine")
DIRECTIONS = ("compression", "rebound", "hold", "sine")


class Setpoint(NamedTuple):
    """The plan sampled on a uniform clock: time [s], displacement [m], velocity [m/s], CVV
    current [A], valve 1 and valve 2 open (bool)."""

    t: np.ndarray
    x: np.ndarray
    v: np.ndarray
    current: np.ndarray
    valve1: np.ndarray
    valve2: np.ndarray


@dataclass(frozen=True)
class PlanSegment:
    """One segment of a plan: what to send (``segment``) and what it means (the rest).

    ``kind``: "move" (positioning, not a measurement), "stroke" (a constant-velocity measuring
    stroke) or "hold" (rest in place). ``stroke_m`` is the length (>= 0); ``direction`` is
    "compression" (towards larger displacement), "rebound" or "hold". ``cvv_current_A``,
    ``valve1``, ``valve2`` are the state at the segment's start; ``segment.actions`` change it
    on the way. ``group`` names the step the segment came from (a sweep's points share it),
    ``point`` is the sweep point (0-based, 0 outside sweeps), ``repeat`` the repetition
    (0-based); ``step`` and ``line`` locate the step in the procedure file.
    """

    segment: TrajectorySegment
    kind: str
    label: str
    nominal_velocity_m_s: float
    start_m: float
    direction: str
    duration_s: float
    t_start_s: float
    group: str
    point: int
    repeat: int
    step: int
    line: int | None
    profile: Motion = field(repr=False, compare=False)
    #: sine segments: how many of the first cycles are settling (not measured)
    settling_cycles: int = 0

    @property
    def index(self) -> int:
        return self.segment.index

    @property
    def target_m(self) -> float:
        return self.segment.target_m

    @property
    def stroke_m(self) -> float:
        if self.segment.is_sine:
            return 2.0 * self.segment.sine_amplitude_m
        return abs(self.segment.target_m - self.start_m)

    @property
    def extent_m(self) -> tuple[float, float]:
        """Lowest and highest setpoint of the segment's motion [m]."""
        return self.profile.extent

    @property
    def t_end_s(self) -> float:
        return self.t_start_s + self.duration_s

    @property
    def cvv_current_A(self) -> float:
        return self.segment.cvv_current_A

    @property
    def valve1(self) -> bool:
        return self.segment.valve1

    @property
    def valve2(self) -> bool:
        return self.segment.valve2

    @property
    def accumulators(self) -> str:
        return accumulators_of(self.segment.valve1, self.segment.valve2)

    @property
    def accel_m_s2(self) -> float:
        return self.segment.accel_m_s2

    @property
    def dwell_s(self) -> float:
        return self.segment.dwell_s

    @property
    def actions(self) -> tuple[SegmentAction, ...]:
        return self.segment.actions

    def to_record(self) -> dict[str, Any]:
        """JSON-serialisable dict (SI; the MCAP segments channel and the analysis use it).

        ``valve1``/``valve2`` are open states (True = that accumulator connected), not coil
        states. ``actions``: list of ``{at_position_m, cvv_current_A, valve1, valve2,
        accumulators}``.
        """
        return {
            "index": self.index,
            "kind": self.kind,
            "label": self.label,
            "nominal_velocity_m_s": self.nominal_velocity_m_s,
            "start_m": self.start_m,
            "target_m": self.target_m,
            "stroke_m": self.stroke_m,
            "direction": self.direction,
            "cvv_current_A": self.cvv_current_A,
            "valve1": self.valve1,
            "valve2": self.valve2,
            "accumulators": self.accumulators,
            "accel_m_s2": self.accel_m_s2,
            "dwell_s": self.dwell_s,
            "duration_s": self.duration_s,
            "t_start_s": self.t_start_s,
            "group": self.group,
            "point": self.point,
            "repeat": self.repeat,
            "step": self.step,
            "line": self.line,
            "actions": [
                {
                    "at_position_m": a.at_position_m,
                    "cvv_current_A": a.cvv_current_A,
                    "valve1": a.valve1,
                    "valve2": a.valve2,
                    "accumulators": accumulators_of(a.valve1, a.valve2),
                }
                for a in self.actions
            ],
        } | self.sine_record()

    def sine_record(self) -> dict[str, Any]:
        """The sine fields of a sine segment's record (empty for other kinds): amplitude,
        frequency, centre, peak velocity, cycles in all and the settling ones among them."""
        seg = self.segment
        if not seg.is_sine:
            return {}
        return {
            "sine_amplitude_m": seg.sine_amplitude_m,
            "sine_frequency_Hz": seg.sine_frequency_hz,
            "sine_centre_m": self.start_m + seg.sine_amplitude_m,
            "sine_peak_velocity_m_s": 2.0 * math.pi * seg.sine_frequency_hz * seg.sine_amplitude_m,
            "sine_cycles": seg.sine_cycles,
            "sine_settling_cycles": self.settling_cycles,
        }


@dataclass(frozen=True)
class Plan:
    """A procedure expanded for one rig: timed segments in execution order (SI)."""

    name: str
    description: str
    source_path: str
    source_text: str = field(repr=False)
    sha256: str
    #: where the plan expects the actuator at its start [m]
    start_m: float
    segments: tuple[PlanSegment, ...]
    #: the rig's DAQ rate [Hz]: the default sampling of ``setpoint``
    sample_rate_hz: float

    @property
    def duration_s(self) -> float:
        return self.segments[-1].t_end_s if self.segments else 0.0

    def __len__(self) -> int:
        return len(self.segments)

    def trajectory_segments(self) -> list[TrajectorySegment]:
        """What to ``submit`` to a backend, in order."""
        return [s.segment for s in self.segments]

    def records(self) -> list[dict[str, Any]]:
        return [s.to_record() for s in self.segments]

    def metadata(self) -> dict[str, str]:
        """Flat string map for the run's ``procedure`` metadata record."""
        return {
            "name": self.name,
            "description": self.description,
            "source": self.source_path,
            "sha256": self.sha256,
            "segments": str(len(self.segments)),
            "duration_s": f"{self.duration_s:.6g}",
            "start_m": f"{self.start_m:g}",
        }

    def segment_at(self, t: np.ndarray) -> np.ndarray:
        """Index of the segment executing at each time ``t`` [s] from the plan's start."""
        starts = np.array([s.t_start_s for s in self.segments])
        return np.clip(np.searchsorted(starts, np.asarray(t), side="right") - 1, 0, None)

    def sample_starts(self, n: int, dt: float) -> np.ndarray:
        """First sample index of each segment on the clock ``t = k * dt`` (``n`` samples)."""
        starts = np.array([s.t_start_s for s in self.segments])
        return np.minimum(np.ceil(starts / dt - 1e-9).astype(np.int64), n)

    def setpoint(self, dt: float | None = None) -> Setpoint:
        """The commanded motion and valve states at ``t = 0, dt, 2 dt, ...`` up to the end.

        ``dt`` defaults to the DAQ period. Actions inside a segment take effect from the first
        sample at or after the setpoint passes their position.
        """
        if dt is None:
            dt = 1.0 / self.sample_rate_hz
        if not dt > 0.0:
            raise ValueError("dt must be positive")
        n = math.floor(self.duration_s / dt + 1e-9) + 1
        t = np.arange(n) * dt
        x = np.empty(n)
        v = np.empty(n)
        current = np.empty(n)
        valve1 = np.empty(n, dtype=bool)
        valve2 = np.empty(n, dtype=bool)
        first = self.sample_starts(n, dt)
        for i, seg in enumerate(self.segments):
            i0 = int(first[i])
            i1 = int(first[i + 1]) if i + 1 < len(self.segments) else n
            if i1 <= i0:
                continue
            local = t[i0:i1] - seg.t_start_s
            x[i0:i1] = seg.profile.position(local)
            v[i0:i1] = seg.profile.velocity(local)
            current[i0:i1] = seg.cvv_current_A
            valve1[i0:i1] = seg.valve1
            valve2[i0:i1] = seg.valve2
            for action in seg.actions:
                ta = seg.profile.time_at(action.at_position_m)
                if ta is None:
                    continue
                k = i0 + int(np.searchsorted(local, ta - 1e-12))
                current[k:i1] = action.cvv_current_A
                valve1[k:i1] = action.valve1
                valve2[k:i1] = action.valve2
        return Setpoint(t, x, v, current, valve1, valve2)


# -- expansion ---------------------------------------------------------------------------------
class _Builder:
    def __init__(self, procedure: Procedure) -> None:
        self.procedure = procedure
        self.defaults = procedure.defaults
        self.position = procedure.start_m
        self.t = 0.0
        self.segments: list[PlanSegment] = []

    def add(
        self,
        step: Step,
        *,
        kind: str,
        label: str,
        target: float,
        speed: float,
        accel: float,
        dwell: float,
        state: ValveState,
        actions: tuple[SegmentAction, ...] = (),
        point: int = 0,
        repeat: int = 0,
        sine: tuple[float, float, int, int] | None = None,
    ) -> None:
        """``sine``: (amplitude [m], frequency [Hz], cycles in all, settling cycles)."""
        start = self.position
        amplitude, frequency, cycles, settling = sine or (0.0, 0.0, 0, 0)
        seg = TrajectorySegment(
            index=len(self.segments),
            target_m=target,
            velocity_m_s=speed,
            accel_m_s2=accel,
            dwell_s=dwell,
            cvv_current_A=state.cvv_current_A,
            valve1=state.valve1,
            valve2=state.valve2,
            actions=actions,
            sine_amplitude_m=amplitude,
            sine_frequency_hz=frequency,
            sine_cycles=cycles,
        )
        prof = profile(start, seg)
        if kind == "hold":
            direction, nominal = "hold", 0.0
        elif kind == "sine":  # no constant velocity: the analysis finds no region to expect
            direction, nominal = "sine", math.nan
        else:
            direction = "compression" if target > start else "rebound"
            nominal = speed if target > start else -speed
        self.segments.append(
            PlanSegment(
                segment=seg,
                kind=kind,
                label=label,
                nominal_velocity_m_s=nominal,
                start_m=start,
                direction=direction,
                duration_s=prof.duration,
                t_start_s=self.t,
                group=step.label,
                point=point,
                repeat=repeat,
                step=step.number,
                line=step.line,
                profile=prof,
                settling_cycles=settling,
            )
        )
        self.t += prof.duration
        self.position = target

    def approach(self, step: Step, target: float, repeat: int, point: int = 0) -> None:
        """A positioning move to where a stroke starts, in the default (de-energised unless
        configured) state, so that e.g. a locked strut is locked at rest at the start."""
        if abs(target - self.position) <= _SAME_POSITION_M:
            self.position = target
            return
        d = self.defaults
        self.add(
            step,
            kind="move",
            label=f"{step.label}: approach to {target * 1e3:g} mm",
            target=target,
            speed=d.move_velocity_m_s,
            accel=step.accel_m_s2,
            dwell=d.dwell_s,
            state=d.state,
            point=point,
            repeat=repeat,
        )

    def stroke(
        self,
        step: Step,
        target: float,
        speed: float,
        state: ValveState,
        point: int,
        repeat: int,
        what: str,
    ) -> None:
        start = self.position
        if abs(target - start) <= _SAME_POSITION_M:
            raise ProcedureError(
                "the stroke has no length: it starts where it ends",
                file=self.procedure.path,
                line=step.line,
                field=f"step {step.number}",
                value=f"{start * 1e3:g} mm -> {target * 1e3:g} mm",
                allowed="a target other than the start position",
            )
        direction = "compression" if target > start else "rebound"
        actions = _actions(self.procedure, step, start, target, state)
        self.add(
            step,
            kind="stroke",
            label=f"{step.label}: {what}{direction} {speed * 1e3:g} mm/s",
            target=target,
            speed=speed,
            accel=step.accel_m_s2,
            dwell=step.dwell_s,
            state=state,
            actions=actions,
            point=point,
            repeat=repeat,
        )

    def sine(self, step: Step, state: ValveState, peak: float, point: int) -> None:
        """One sine point: an approach to the rebound end, then the cycles."""
        a = step.amplitude_m
        frequency = peak / (2.0 * math.pi * a)
        start = step.centre_m - a
        if step.static_hold_s > 0.0:
            # at rest at the centre in the point's valve state: the static (gas) force, which
            # the analysis subtracts (as crank-dyno practice does) where the run records no
            # accumulator pressure to measure the gas force at each peak
            self.approach(step, step.centre_m, 0, point)
            self.add(
                step,
                kind="hold",
                label=f"{step.label}: static force at {step.centre_m * 1e3:g} mm",
                target=step.centre_m,
                speed=0.0,
                accel=step.accel_m_s2,
                dwell=step.static_hold_s,
                state=state,
                point=point,
            )
        self.approach(step, start, 0, point)
        axes = "".join(
            part
            for part, n in (
                (f"acc {state.accumulators}, ", len(step.accumulator_list)),
                (f"{state.cvv_current_A:.2f} A, ", len(step.currents_A)),
            )
            if n > 1
        )
        speed = (
            f"{frequency:g} Hz ({peak * 1e3:.4g} mm/s peak)"
            if step.sine_by == "frequency"
            else f"{peak * 1e3:g} mm/s peak ({frequency:.4g} Hz)"
        )
        self.add(
            step,
            kind="sine",
            label=f"{step.label}: {axes}sine ±{a * 1e3:g} mm {speed}",
            target=start,
            speed=peak,
            accel=peak * 2.0 * math.pi * frequency,
            dwell=step.dwell_s,
            state=state,
            point=point,
            sine=(a, frequency, step.settling_cycles + step.cycles, step.settling_cycles),
        )


def _state(current: float, accumulators: str) -> ValveState:
    v1, v2 = ACCUMULATORS[accumulators]
    return ValveState(current, v1, v2)


def _actions(
    procedure: Procedure, step: Step, start: float, target: float, state: ValveState
) -> tuple[SegmentAction, ...]:
    """The step's switches that this stroke passes, in the order it passes them."""
    out = []
    lo, hi = min(start, target), max(start, target)
    current, v1, v2 = state.cvv_current_A, state.valve1, state.valve2
    ordered: list[Switch] = sorted(step.switches, key=lambda s: abs(s.at_m - start))
    for sw in ordered:
        if not lo < sw.at_m < hi:
            raise ProcedureError(
                "a switch must lie strictly between the stroke's start and end",
                file=procedure.path,
                line=sw.line,
                field=f"step {step.number}.switch.at_mm",
                value=sw.at_m * 1e3,
                allowed=f"{lo * 1e3:g} < at_mm < {hi * 1e3:g}",
            )
        if sw.cvv_current_A is not None:
            current = sw.cvv_current_A
        if sw.accumulators is not None:
            v1, v2 = ACCUMULATORS[sw.accumulators]
        out.append(SegmentAction(sw.at_m, current, v1, v2))
    return tuple(out)


#: the longest plan rigctl builds [s]: the longest hold a file may ask for (24 h). A plan
#: beyond it is a slip (a velocity of 0.0001 mm/s), and its prediction at the DAQ rate would
#: not fit in memory
PLAN_DURATION_MAX_S = _TIME_MAX_S


def _check_duration(procedure: Procedure, segments: list[PlanSegment]) -> None:
    total = math.fsum(s.duration_s for s in segments)
    if total <= PLAN_DURATION_MAX_S:
        return
    longest = max(segments, key=lambda s: s.duration_s)
    raise ProcedureError(
        f"the plan would take {total:.0f} s ({total / 3600:.1f} h); the longest segment, "
        f"{longest.label!r}, alone {longest.duration_s:.0f} s",
        file=procedure.path,
        line=longest.line,
        field=f"step {longest.step}",  # 1-based, as the file's other errors count
        allowed=f"a plan of at most {PLAN_DURATION_MAX_S:.0f} s (24 h)",
        hint=None
        if longest.kind == "hold"
        else "velocities are in the key's unit: velocity_mm_s = 100 is 0.1 m/s",
    )


def build_plan(procedure: Procedure, rig: RigConfig) -> Plan:
    """Expand ``procedure`` into timed segments for ``rig`` (its DAQ rate is the plan's clock).

    Raises ``ProcedureError`` for what the file alone makes impossible (a stroke of zero
    length, a switch the stroke never passes). The rig's envelope is checked by
    ``check_plan``, so that all its violations can be shown at once.
    """
    b = _Builder(procedure)
    for step in procedure.steps:
        state = _state(step.currents_A[0], step.accumulator_list[0])
        if step.kind == "move":
            if step.to_m is None:  # pragma: no cover - the loader requires it
                raise AssertionError("move without target")
            if abs(step.to_m - b.position) > _SAME_POSITION_M:
                b.add(
                    step,
                    kind="move",
                    label=f"{step.label}: to {step.to_m * 1e3:g} mm",
                    target=step.to_m,
                    speed=step.velocities_m_s[0],
                    accel=step.accel_m_s2,
                    dwell=step.dwell_s,
                    state=state,
                )
        elif step.kind == "hold":
            b.add(
                step,
                kind="hold",
                label=f"{step.label}: hold {step.duration_s:g} s",
                target=b.position,
                speed=0.0,
                accel=step.accel_m_s2,
                dwell=step.duration_s,
                state=state,
            )
        elif step.kind == "stroke":
            assert step.to_m is not None
            for r in range(step.repeat):
                if step.from_m is not None:
                    b.approach(step, step.from_m, r)
                b.stroke(step, step.to_m, step.velocities_m_s[0], state, 0, r, "")
        elif step.kind == "sine":
            for p, (accs, current, peak) in enumerate(step.points()):
                b.sine(step, _state(current, accs), peak, p)
        else:  # cycle, sweep
            assert step.between_m is not None
            a, z = step.between_m
            for p, (accs, current, speed) in enumerate(step.points()):
                point_state = _state(current, accs)
                # the label names the sweep axes that vary
                what = "".join(
                    part
                    for part, n in (
                        (f"acc {accs}, ", len(step.accumulator_list)),
                        (f"{current:.2f} A, ", len(step.currents_A)),
                    )
                    if n > 1
                )
                for r in range(step.repeat):
                    b.approach(step, a, r, p)
                    b.stroke(step, z, speed, point_state, p, r, what)
                    b.stroke(step, a, speed, point_state, p, r, what)
    if not b.segments:
        raise ProcedureError(
            "the procedure does not move or hold: every step is a move to where the actuator "
            "already is",
            file=procedure.path,
        )
    _check_duration(procedure, b.segments)
    return Plan(
        name=procedure.name,
        description=procedure.description,
        source_path=procedure.path,
        source_text=procedure.text,
        sha256=procedure.sha256,
        start_m=procedure.start_m,
        segments=tuple(b.segments),
        sample_rate_hz=rig.daq_rate_hz,
    )

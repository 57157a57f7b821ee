"""The procedure file: what an engineer writes to say how the bench should move.

A procedure is TOML with unit-suffixed keys (``velocity_mm_s``, ``to_mm``, ``dwell_s``), read
strictly through ``rigctl._toml``: every unknown key, wrong unit, missing field or value out of
range is a ``ProcedureError`` naming the file, the line, the field, the value and what is
allowed. Values are SI from here on. The format is documented for users in
``procedures/README.md``; in short::

    name = "smoke"
    start_mm = 0                    # where the plan expects the actuator (0 = charge position)

    [defaults]                      # every key optional; these are the values shown
    accel_m_s2 = 5.0                # acceleration at every start, stop and reversal
    dwell_s = 0.5                   # rest after every segment
    cvv_current_A = 0.0             # de-energised CVV: hardest damping (the safe state)
    accumulators = "1"              # 1 | 2 | both | none (de-energised SV10s: "1")
    move_velocity_mm_s = 20         # positioning moves (move steps, approaches)

    [[step]]
    kind = "cycle"                  # move | stroke | cycle | hold | sweep
    between_mm = [-40, 40]          # strokes -40 -> 40 (compression) -> -40 (rebound)
    velocity_mm_s = 100             # a magnitude: the direction comes from the stroke
    repeat = 2

Step kinds (the keys each takes beyond ``label``, ``cvv_current_A``, ``accumulators``,
``accel_*``, ``dwell_*``):

* ``move``: ``to_mm``, optional ``velocity_mm_s`` (default ``move_velocity``). Positioning.
* ``stroke``: ``to_mm``, ``velocity_mm_s``, optional ``from_mm`` (an approach move is inserted
  when the actuator is elsewhere), ``repeat``, ``[[step.switch]]``. One measured stroke.
* ``cycle``: ``between_mm = [a, b]``, ``velocity_mm_s``, ``repeat``, ``[[step.switch]]``. The
  strokes a -> b and b -> a, ``repeat`` times.
* ``hold``: ``duration_s``. Rest in place (CVV and valves may change at its start).
* ``sine``: ``centre_mm``, ``amplitude_mm``, ``frequency_Hz`` or ``peak_velocity_mm_s`` (peak
  velocity = 2π f A), ``cycles`` (measured), ``settling_cycles`` (run first, not measured;
  default 1), ``static_hold_s`` (rest at the centre before each point, where the analysis
  measures the static gas force; default 0: none), ``cvv_current_A``, ``accumulators``;
  frequency or peak velocity, current and valve state may each be a list or a range: a sweep
  (crank-dyno practice: a sweep over peak velocities). Each point is an approach to the
  rebound end ``centre - amplitude`` and one sine segment of ``settling_cycles + cycles``
  cycles, compression first.
* ``sweep``: ``between_mm``, ``velocity_mm_s``, ``cvv_current_A``, ``accumulators`` each a
  value, a list or (numbers) a range ``{ from = 0.3, to = 1.0, step = 0.1 }``; ``order`` (outer
  to inner, default ``["accumulators", "cvv_current", "velocity"]``); ``repeat`` (cycles per
  point), ``[[step.switch]]``. Expands into one cycle (both directions) per combination.

A switch (``[[step.switch]]`` with ``at_mm`` and ``cvv_current_A`` and/or ``accumulators``)
changes the CVV or the valves when the actuator passes ``at_mm`` in the middle of a stroke
(``rigctl.rig.base.SegmentAction``). Unset step values come from ``[defaults]``; nothing
carries over from one step to the next.

Valve states are named by the accumulators they connect, as in ``rigctl model spring
--accumulators``: "1" = valve 1 open, valve 2 closed (the de-energised, safe state); "2" = valve 1
closed, valve 2 open; "both"; "none" (locked: only the oil's compressibility).
"""

from __future__ import annotations

import hashlib
import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rigctl._toml import UNIT_SCALE, Table, TomlDoc, unit_slip_hint, unit_text
from rigctl.errors import ProcedureError

#: CVV current range of the Hydraforce ZL72-30 (thesis 4.1.2: 0-1.5 A); a rig may limit it further
CVV_CURRENT_MIN_A = 0.0
CVV_CURRENT_MAX_A = 1.5

#: accumulator selection -> (valve1 open, valve2 open); same names as `rigctl model spring`
ACCUMULATORS: dict[str, tuple[bool, bool]] = {
    "1": (True, False),
    "2": (False, True),
    "both": (True, True),
    "none": (False, False),
}

STEP_KINDS = ("move", "stroke", "cycle", "hold", "sweep", "sine")
SWEEP_AXES = ("accumulators", "cvv_current", "velocity")

# accepted units per quantity stem (the first is the one error messages suggest)
_POSITION = ("mm", "m")
_VELOCITY = ("mm_s", "m_s")
_ACCEL = ("m_s2", "mm_s2")
_TIME = ("s", "ms")

#: generous sanity bounds applied while reading; the rig's envelope is checked on the plan
_POSITION_ABS_MAX_M = 1.0
_VELOCITY_MAX_M_S = 10.0
#: below this a constant-velocity stroke cannot be told from standing still: the runner's
#: velocity estimate has about 3 mm/s of noise (LVDT 10 µm over 5 ms), and a 60 mm stroke
#: would take a minute. A step whose every velocity is slower looks like m/s typed as mm/s.
_VELOCITY_MIN_PLAUSIBLE_M_S = 1e-3
_ACCEL_MAX_M_S2 = 1000.0
_TIME_MAX_S = 24 * 3600.0
_REPEAT_MAX = 10_000
#: the most cycles one sine point may run
_CYCLES_MAX = 10_000
#: sine frequency range [Hz]: a crank dyno runs 0.1-20 Hz; above 100 Hz the servo (and a
#: 2 kHz DAQ, at 20 samples a cycle) cannot follow
_FREQUENCY_MAX_HZ = 100.0
#: settling cycles when the step names none (the first cycle starts from rest)
DEFAULT_SETTLING_CYCLES = 1
#: the most sweep points one step may expand into (a typo in a range must not make 10^6 strokes)
_SWEEP_POINTS_MAX = 5_000


def accumulators_of(valve1: bool, valve2: bool) -> str:
    """The accumulator selection name of a valve state (``(True, False)`` -> ``"1"``)."""
    for name, state in ACCUMULATORS.items():
        if state == (valve1, valve2):
            return name
    raise AssertionError("unreachable: four states cover every pair of booleans")


@dataclass(frozen=True)
class ValveState:
    """CVV current [A] and the open state of both SV10 valves."""

    cvv_current_A: float
    valve1: bool
    valve2: bool

    @property
    def accumulators(self) -> str:
        return accumulators_of(self.valve1, self.valve2)


@dataclass(frozen=True)
class Defaults:
    """``[defaults]``: values every step uses unless it sets its own (SI)."""

    accel_m_s2: float = 5.0
    dwell_s: float = 0.5
    cvv_current_A: float = 0.0
    accumulators: str = "1"
    move_velocity_m_s: float = 0.02

    @property
    def state(self) -> ValveState:
        v1, v2 = ACCUMULATORS[self.accumulators]
        return ValveState(self.cvv_current_A, v1, v2)


@dataclass(frozen=True)
class Switch:
    """A change of CVV current and/or valves at a position inside a stroke (SI).

    ``None`` leaves that part of the state as it is at that point of the stroke.
    """

    at_m: float
    cvv_current_A: float | None
    accumulators: str | None
    line: int | None


@dataclass(frozen=True)
class Step:
    """One ``[[step]]`` as written (SI), with where it is in the file.

    Sweep axes (``velocities_m_s``, ``currents_A``, ``accumulator_list``) hold one value for the
    other kinds.
    """

    number: int  # 1-based, in file order
    line: int | None
    kind: str
    label: str
    accel_m_s2: float
    dwell_s: float
    repeat: int = 1
    # positions
    to_m: float | None = None
    from_m: float | None = None
    between_m: tuple[float, float] | None = None
    # hold
    duration_s: float = 0.0
    # velocity magnitudes, currents and valve selections (several only in a sweep)
    velocities_m_s: tuple[float, ...] = ()
    currents_A: tuple[float, ...] = ()
    accumulator_list: tuple[str, ...] = ()
    order: tuple[str, ...] = SWEEP_AXES
    switches: tuple[Switch, ...] = ()
    # sine: centre and amplitude [m], cycles measured and settling; ``velocities_m_s`` holds the
    # peak velocities (2π f A) and ``sine_by`` says which the file gave
    centre_m: float = 0.0
    amplitude_m: float = 0.0
    cycles: int = 0
    settling_cycles: int = 0
    sine_by: str = ""
    static_hold_s: float = 0.0

    @property
    def n_points(self) -> int:
        """Sweep points (1 for every kind but sweep)."""
        return len(self.velocities_m_s) * len(self.currents_A) * len(self.accumulator_list)

    def points(self) -> list[tuple[str, float, float]]:
        """``(accumulators, current, velocity)`` per sweep point in execution order: ``order``
        lists the axes outer to inner."""
        values: dict[str, tuple[Any, ...]] = {
            "accumulators": self.accumulator_list,
            "cvv_current": self.currents_A,
            "velocity": self.velocities_m_s,
        }
        out = []
        for combo in itertools.product(*(values[a] for a in self.order)):
            by_axis: dict[str, Any] = dict(zip(self.order, combo, strict=True))
            out.append(
                (
                    str(by_axis["accumulators"]),
                    float(by_axis["cvv_current"]),
                    float(by_axis["velocity"]),
                )
            )
        return out


@dataclass(frozen=True)
class Procedure:
    """A validated procedure file (SI). ``build_plan`` turns it into timed segments."""

    name: str
    description: str
    path: str
    text: str = field(repr=False)
    start_m: float
    defaults: Defaults
    steps: tuple[Step, ...]

    @property
    def sha256(self) -> str:
        return hashlib.sha256(self.text.encode()).hexdigest()


def load_procedure(path: str | Path) -> Procedure:
    """Read and validate a procedure file; ``ProcedureError`` naming file, line and field."""
    doc = TomlDoc.load(path, error=ProcedureError)
    return parse_procedure(doc)


def parse_procedure_text(text: str, path: str | Path = "<procedure>") -> Procedure:
    """The same as ``load_procedure`` for text already in memory (``path`` names it)."""
    return parse_procedure(TomlDoc.parse(text, path, error=ProcedureError))


def parse_procedure(doc: TomlDoc) -> Procedure:
    top = doc.table()
    name = top.string("name", Path(str(doc.path)).stem)
    if not name.strip():
        raise top.fail("name", "must not be empty", name)
    description = top.string("description", "")
    start = _position(top, "start", 0.0)
    defaults = _defaults(top.sub("defaults"))
    step_tables = top.subs("step")
    top.finish({"start": _POSITION})
    if not step_tables:
        raise top.fail(
            None,
            "a procedure needs at least one [[step]]",
            allowed="[[step]] tables with kind = " + " | ".join(STEP_KINDS),
        )
    steps = tuple(_step(t, i + 1, defaults) for i, t in enumerate(step_tables))
    return Procedure(
        name=name,
        description=description,
        path=str(doc.path),
        text=doc.text,
        start_m=start,
        defaults=defaults,
        steps=steps,
    )


# -- pieces ------------------------------------------------------------------------------------
def _position(t: Table, stem: str, default: Any = ...) -> Any:
    return t.quantity(
        stem, _POSITION, default, minimum_si=-_POSITION_ABS_MAX_M, maximum_si=_POSITION_ABS_MAX_M
    )


def _current(t: Table, key: str, value: Any) -> float:
    allowed = f"{CVV_CURRENT_MIN_A:g} <= value <= {CVV_CURRENT_MAX_A:g} A (CVV range)"
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise t.fail(key, "must be a number", value, allowed)
    if not CVV_CURRENT_MIN_A <= value <= CVV_CURRENT_MAX_A:
        raise t.fail(key, "CVV current out of range", value, allowed)
    return float(value)


def _accumulators(t: Table, key: str, value: Any) -> str:
    allowed = " | ".join(f'"{a}"' for a in ACCUMULATORS)
    # `accumulators = 1` is what people type; accept it as "1"
    if isinstance(value, int) and not isinstance(value, bool) and str(value) in ACCUMULATORS:
        return str(value)
    if not isinstance(value, str) or value not in ACCUMULATORS:
        raise t.fail(key, "not a valve state", value, allowed)
    return value


def _defaults(t: Table | None) -> Defaults:
    base = Defaults()
    if t is None:
        return base
    out = Defaults(
        accel_m_s2=_accel(t, base.accel_m_s2),
        dwell_s=_dwell(t, base.dwell_s),
        cvv_current_A=(
            _current(t, "cvv_current_A", t.raw("cvv_current_A"))
            if "cvv_current_A" in t
            else base.cvv_current_A
        ),
        accumulators=(
            _accumulators(t, "accumulators", t.raw("accumulators"))
            if "accumulators" in t
            else base.accumulators
        ),
        move_velocity_m_s=t.quantity(
            "move_velocity",
            _VELOCITY,
            base.move_velocity_m_s,
            minimum_si=0.0,
            maximum_si=_VELOCITY_MAX_M_S,
            exclusive_minimum=True,
        ),
    )
    t.finish(
        {
            "accel": _ACCEL,
            "dwell": _TIME,
            "move_velocity": _VELOCITY,
            "cvv_current": ("A",),
        }
    )
    return out


def _accel(t: Table, default: float) -> float:
    value: float = t.quantity(
        "accel",
        _ACCEL,
        default,
        minimum_si=0.0,
        maximum_si=_ACCEL_MAX_M_S2,
        exclusive_minimum=True,
    )
    return value


def _dwell(t: Table, default: float) -> float:
    value: float = t.quantity("dwell", _TIME, default, minimum_si=0.0, maximum_si=_TIME_MAX_S)
    return value


#: keys (beyond the common ones) each kind takes; used to say what a kind does not take
_KIND_KEYS: dict[str, tuple[str, ...]] = {
    "move": ("to", "velocity"),
    "stroke": ("to", "from", "velocity", "repeat", "switch"),
    "cycle": ("between", "velocity", "repeat", "switch"),
    "hold": ("duration",),
    "sweep": ("between", "velocity", "repeat", "order", "switch"),
    "sine": (
        "centre",
        "amplitude",
        "frequency",
        "peak_velocity",
        "cycles",
        "settling_cycles",
        "static_hold",
        "order",
    ),
}


def _step(t: Table, number: int, defaults: Defaults) -> Step:
    if "kind" not in t:
        raise t.fail(None, "the step needs a kind", allowed="kind = " + " | ".join(STEP_KINDS))
    kind = t.string("kind", choices=STEP_KINDS)
    units: dict[str, tuple[str, ...]] = {
        "accel": _ACCEL,
        "dwell": _TIME,
        "velocity": _VELOCITY,
        "to": _POSITION,
        "from": _POSITION,
        "between": _POSITION,
        "duration": _TIME,
        "cvv_current": ("A",),
        "centre": _POSITION,
        "amplitude": _POSITION,
        "frequency": ("Hz",),
        "peak_velocity": _VELOCITY,
        "static_hold": _TIME,
    }
    # a quantity in the wrong unit is reported before anything it makes look missing
    t.check_units(units)
    keys = _KIND_KEYS[kind]
    kind_stems = {stem for ks in _KIND_KEYS.values() for stem in ks} | {"dwell"}
    for key in list(t.keys()):
        # a key that belongs to another kind: say so rather than just "unknown key"
        stem = next((s for s in kind_stems if key == s or key.startswith(s + "_")), None)
        if stem == "dwell" and kind == "hold":
            raise t.fail(key, "a hold step has a duration_s, not a dwell")
        if stem is not None and stem != "dwell" and stem not in keys:
            takers = [k for k, ks in _KIND_KEYS.items() if stem in ks]
            raise t.fail(
                key,
                f"a {kind} step does not take {stem!r} (only {' | '.join(takers)} steps do)",
                allowed=", ".join(_KIND_KEYS[kind]),
            )
    line = t.doc.line_of(t.path, None)
    label = t.string("label", f"step {number}")
    accel = _accel(t, defaults.accel_m_s2)
    dwell = defaults.dwell_s if kind == "hold" else _dwell(t, defaults.dwell_s)
    sweep = kind in ("sweep", "sine")

    def velocity_values(default: Any = ...) -> tuple[float, ...]:
        return _quantity_values(
            t,
            "velocity",
            _VELOCITY,
            default,
            sweep=sweep,
            minimum=0.0,
            maximum=_VELOCITY_MAX_M_S,
            hint="velocities are magnitudes: the direction comes from the stroke",
        )

    repeat = t.integer("repeat", 1, minimum=1, maximum=_REPEAT_MAX) if "repeat" in keys else 1

    to_m = _position(t, "to") if "to" in keys else None
    from_m = _position(t, "from", None) if "from" in keys else None
    between = _between(t) if "between" in keys else None
    duration = (
        t.quantity(
            "duration", _TIME, minimum_si=0.0, maximum_si=_TIME_MAX_S, exclusive_minimum=True
        )
        if "duration" in keys
        else 0.0
    )
    sine: dict[str, Any] = {}
    if kind == "sine":
        sine, velocities = _sine(t, sweep)
    elif kind == "move":
        velocities = velocity_values((defaults.move_velocity_m_s,))
    elif "velocity" in keys:
        velocities = velocity_values()
    else:
        velocities = ()
    currents = _currents(t, defaults.cvv_current_A, sweep)
    accs = _accumulator_values(t, defaults.accumulators, sweep)
    order = _order(t) if "order" in keys else SWEEP_AXES
    switches = _switches(t) if "switch" in keys else ()

    t.finish(units)

    if between is not None and between[0] == between[1]:
        raise t.fail(
            "between_mm", "the two positions must differ", [b * 1e3 for b in between], "a != b"
        )
    for sw in switches:
        if between is not None and not min(between) < sw.at_m < max(between):
            raise ProcedureError(
                "a switch must lie strictly between the stroke's end positions",
                file=t.doc.path,
                line=sw.line,
                field=f"step {number}.switch.at_mm",
                value=sw.at_m * 1e3,
                allowed=f"{min(between) * 1e3:g} < at_mm < {max(between) * 1e3:g}",
            )
    n_points = len(velocities) * len(currents) * len(accs)
    if n_points > _SWEEP_POINTS_MAX:
        raise t.fail(
            None,
            f"the sweep expands into {n_points} points",
            n_points,
            f"<= {_SWEEP_POINTS_MAX} points per step",
        )
    return Step(
        number=number,
        line=line,
        kind=kind,
        label=label,
        accel_m_s2=accel,
        dwell_s=dwell,
        repeat=repeat,
        to_m=to_m,
        from_m=from_m,
        between_m=between,
        duration_s=duration,
        velocities_m_s=velocities,
        currents_A=currents,
        accumulator_list=accs,
        order=order,
        switches=switches,
        **sine,
    )


def _sine(t: Table, sweep: bool) -> tuple[dict[str, Any], tuple[float, ...]]:
    """The keys of a sine step: (Step fields, peak velocities [m/s])."""
    centre = _position(t, "centre")
    amplitude = t.quantity(
        "amplitude",
        _POSITION,
        minimum_si=0.0,
        maximum_si=_POSITION_ABS_MAX_M,
        exclusive_minimum=True,
    )
    by_f = t.unit_key("frequency", ("Hz",))
    by_v = t.unit_key("peak_velocity", _VELOCITY)
    if (by_f is None) == (by_v is None):
        raise t.fail(
            by_f[0] if by_f else None,
            "a sine step needs its frequency or its peak velocity (one of them)",
            allowed="frequency_Hz | peak_velocity_mm_s",
        )
    if by_f is not None:
        freqs = _quantity_values(
            t,
            "frequency",
            ("Hz",),
            ...,
            sweep=sweep,
            minimum=0.0,
            maximum=_FREQUENCY_MAX_HZ,
            hint="a frequency is positive",
        )
        peaks = tuple(2.0 * math.pi * f * amplitude for f in freqs)
    else:
        peaks = _quantity_values(
            t,
            "peak_velocity",
            _VELOCITY,
            ...,
            sweep=sweep,
            minimum=0.0,
            maximum=_VELOCITY_MAX_M_S,
            hint="velocities are magnitudes",
        )
        for v in peaks:
            f = v / (2.0 * math.pi * amplitude)
            if f > _FREQUENCY_MAX_HZ:
                key = by_v[0] if by_v else "peak_velocity_mm_s"
                raise t.fail(
                    key,
                    f"{v * 1e3:g} mm/s at {amplitude * 1e3:g} mm amplitude is {f:.4g} Hz",
                    v * 1e3,
                    f"a frequency <= {_FREQUENCY_MAX_HZ:g} Hz",
                )
    cycles = t.integer("cycles", minimum=1, maximum=_CYCLES_MAX)
    settling = t.integer("settling_cycles", DEFAULT_SETTLING_CYCLES, minimum=0, maximum=_CYCLES_MAX)
    hold = t.quantity("static_hold", _TIME, 0.0, minimum_si=0.0, maximum_si=_TIME_MAX_S)
    fields = {
        "static_hold_s": hold,
        "centre_m": centre,
        "amplitude_m": amplitude,
        "cycles": cycles,
        "settling_cycles": settling,
        "sine_by": "frequency" if by_f is not None else "peak_velocity",
    }
    return fields, peaks


def _between(t: Table) -> tuple[float, float]:
    found = t.unit_key("between", _POSITION)
    if found is None:
        err = t.missing("between_mm", [f"between_{u}" for u in _POSITION], {"between": _POSITION})
        err.allowed = err.allowed or "between_mm = [a, b]"
        raise err
    key, unit = found
    scale = 1e-3 if unit == "mm" else 1.0
    lim = _POSITION_ABS_MAX_M / scale
    values = t.numbers(key, minimum=-lim, maximum=lim, scale=scale, length=2)
    return float(values[0]), float(values[1])


def _quantity_values(
    t: Table,
    stem: str,
    units: tuple[str, ...],
    default: Any,
    *,
    sweep: bool,
    minimum: float,
    maximum: float,
    hint: str,
) -> tuple[float, ...]:
    """One value (or, in a sweep, a list or a range table) of ``<stem>_<unit>``, in SI."""
    found = t.unit_key(stem, units)
    if found is None:
        if default is ...:
            raise t.missing(f"{stem}_{units[0]}", [f"{stem}_{u}" for u in units], {stem: units})
        return tuple(default)
    key, unit = found
    scale = UNIT_SCALE[unit]
    raw = t.raw(key)
    values = _values(t, key, raw, sweep)
    lo, hi = minimum / scale, maximum / scale
    allowed = f"{lo:g} < value <= {hi:g}"
    for v in values:
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise t.fail(key, "must be a number", v, allowed)
        if not lo < v <= hi:
            err = t.fail(key, "value out of range", v, allowed)
            err.hint = hint if v <= 0 else unit_slip_hint(stem, unit, v, minimum, maximum, True)
            raise err
    si = tuple(float(v) * scale for v in values)
    if stem == "velocity" and si and max(si) < _VELOCITY_MIN_PLAUSIBLE_M_S:
        other = "m_s" if unit == "mm_s" else "mm_s"
        as_other = [float(v) * {"mm_s": 1e-3, "m_s": 1.0}[other] for v in values]
        fits = all(_VELOCITY_MIN_PLAUSIBLE_M_S <= v <= maximum for v in as_other)
        raise t.fail(
            key,
            f"every velocity is below {_VELOCITY_MIN_PLAUSIBLE_M_S / scale:g} "
            f"{unit_text(unit)}: too slow to measure a constant-velocity stroke",
            values if len(values) > 1 else values[0],
            f"{_VELOCITY_MIN_PLAUSIBLE_M_S / scale:g} to {hi:g} {unit_text(unit)}",
            hint=(
                f"these look like m/s written as mm/s: {stem}_{unit} = "
                f"{_scaled_list(values, 1e3)} (or {stem}_{other} = {_scaled_list(values, 1.0)})"
                if fits and unit == "mm_s"
                else None
            ),
        )
    return si


def _scaled_list(values: list[Any], factor: float) -> str:
    scaled = [float(v) * factor for v in values]
    text = ", ".join(f"{v:g}" for v in scaled)
    return text if len(scaled) == 1 else f"[{text}]"


def _values(t: Table, key: str, raw: Any, sweep: bool) -> list[Any]:
    """A scalar as one value; in a sweep also a non-empty list or a ``{from, to, step}`` range."""
    if isinstance(raw, list | dict) and not sweep:
        raise t.fail(
            key,
            "one value expected; lists and ranges are for sweeps",
            raw,
            hint='use kind = "sweep" to step through several values',
        )
    if isinstance(raw, list):
        if not raw:
            raise t.fail(key, "empty sweep: the list has no values", raw, "a non-empty list")
        return list(raw)
    if isinstance(raw, dict):
        return _range(t, key)
    return [raw]


def _range(t: Table, key: str) -> list[float]:
    """``{ from = a, to = b, step = s }``: a, a+s, ... up to b inclusive (in the key's unit)."""
    r = t.sub(key)
    assert r is not None
    if not {"from", "to", "step"} <= set(r.keys()):
        raise t.fail(
            key,
            "a range needs from, to and step",
            t.data[key],
            "{ from = a, to = b, step = s } (in the key's unit, ends included)",
        )
    lo = r.number("from")
    hi = r.number("to")
    step = r.number("step", minimum=0.0, exclusive_minimum=True)
    r.finish()
    if hi < lo:
        raise r.fail("to", "empty sweep: a range must not run backwards", hi, f">= {lo:g}")
    n = math.floor((hi - lo) / step + 1e-9) + 1
    if n > _SWEEP_POINTS_MAX:
        raise r.fail("step", "the range has too many values", n, f"<= {_SWEEP_POINTS_MAX}")
    # rounding keeps 0.3 + 4 * 0.1 equal to the 0.7 a user means
    return [round(lo + i * step, 12) for i in range(n)]


def _currents(t: Table, default: float, sweep: bool) -> tuple[float, ...]:
    key = "cvv_current_A"
    if key not in t:
        t.raw(key, None)
        return (default,)
    raw = t.raw(key)
    return tuple(_current(t, key, v) for v in _values(t, key, raw, sweep))


def _accumulator_values(t: Table, default: str, sweep: bool) -> tuple[str, ...]:
    key = "accumulators"
    if key not in t:
        t.raw(key, None)
        return (default,)
    raw = t.raw(key)
    if isinstance(raw, dict):
        raise t.fail(key, "valve states are listed, not ranged", raw, '["1", "2", "both", "none"]')
    values = _values(t, key, raw, sweep)
    out = tuple(_accumulators(t, key, v) for v in values)
    if len(set(out)) != len(out):
        raise t.fail(key, "a valve state is listed twice", raw)
    return out


def _order(t: Table) -> tuple[str, ...]:
    raw = t.raw("order", list(SWEEP_AXES))
    allowed = "a permutation of " + ", ".join(f'"{a}"' for a in SWEEP_AXES)
    if not isinstance(raw, list) or sorted(map(str, raw)) != sorted(SWEEP_AXES):
        raise t.fail("order", "must name each sweep axis once, outer to inner", raw, allowed)
    return tuple(str(a) for a in raw)


def _switches(t: Table) -> tuple[Switch, ...]:
    out = []
    for s in t.subs("switch"):
        at = _position(s, "at")
        current = (
            _current(s, "cvv_current_A", s.raw("cvv_current_A")) if "cvv_current_A" in s else None
        )
        accs = (
            _accumulators(s, "accumulators", s.raw("accumulators")) if "accumulators" in s else None
        )
        s.raw("cvv_current_A", None)
        s.raw("accumulators", None)
        s.finish({"at": _POSITION, "cvv_current": ("A",)})
        if current is None and accs is None:
            raise s.fail(
                None,
                "a switch must change something",
                allowed="cvv_current_A and/or accumulators",
            )
        out.append(Switch(at, current, accs, s.doc.line_of(s.path, "at_mm") or s.where()["line"]))
    return tuple(sorted(out, key=lambda sw: sw.at_m))

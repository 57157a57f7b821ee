"""The rig file: what the bench is (geometry through the model parameters, sensors, actuator
envelope, DAQ rate, limits, CAN defaults).

A rig file is TOML with unit-suffixed keys, converted to SI here and nowhere else. The default
(``rigctl/data/prototype.toml``) is the thesis prototype on the Schenck bench. Unknown keys are
errors naming the file and line.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from rigctl._toml import Table, TomlDoc
from rigctl.errors import ConfigError
from rigctl.model.params import PROTOTYPE_VALUES_KEY, StrutParams
from rigctl.recording.schema import PRESSURE_FIELDS
from rigctl.rig._bench_config import (
    BenchEffects,
    PlausibilityConfig,
    parse_effects,
    parse_plausibility,
)

__all__ = [
    "ActuatorConfig",
    "BenchEffects",
    "CanConfig",
    "Limits",
    "PlausibilityConfig",
    "RigConfig",
    "SensorConfig",
    "default_rig_path",
    "load_rig",
    "parse_rig",
]

DEFAULT_RIG_NAME = "prototype.toml"

#: the unit each sensor's keys are written in, by the physical quantity it measures
_SENSOR_UNITS: dict[str, str] = {"displacement": "mm", "force": "N"} | {
    name: "MPa" for name in PRESSURE_FIELDS
}
_UNIT_SCALE = {"mm": 1e-3, "N": 1.0, "MPa": 1e6}
#: the usual 16-bit DAQ (Diamond Systems Helios, thesis 3.2)
_DEFAULT_ADC_BITS = 16

# Plausible ranges of what a rig file states, far beyond the thesis bench (25 kN, ±100 mm,
# 1.2 m/s) yet tight enough that a slipped unit or exponent is refused, not run:
#: an actuator stroke end [m] (a suspension strut bench moves some 100 mm either way)
_STROKE_ABS_MAX_M = 1.0
#: an actuator's top velocity [m/s] (servo-hydraulic damper benches reach 2-4 m/s)
_VELOCITY_MAX_M_S = 10.0
#: an actuator's top acceleration [m/s²] (100 g)
_ACCEL_MAX_M_S2 = 1000.0
#: an actuator's force rating [N] (1 MN: a large structural test frame)
_FORCE_MAX_N = 1e6
#: a sensor whose noise is this fraction of its measuring range measures nothing
_NOISE_MAX_OF_SPAN = 0.1

#: the slowest DAQ a rig file may state [Hz]: another lab's logger (``rigctl import``) may run
#: at a few hundred hertz; at 200 Hz the Nyquist frequency is twice the analysis' default
#: velocity bandwidth (50 Hz)
DAQ_RATE_MIN_HZ = 200.0


@dataclass(frozen=True)
class SensorConfig:
    """One measured channel. All values SI (m, N or Pa)."""

    name: str
    present: bool
    range_min: float
    range_max: float
    noise_std: float
    offset: float
    filter_hz: float
    filter_order: int
    adc_bits: int
    #: measured = gain * true + offset_cal is what the bench reports after calibration
    calibration_gain: float
    calibration_offset: float

    @property
    def unit(self) -> str:
        return {"mm": "m", "N": "N", "MPa": "Pa"}[_SENSOR_UNITS[self.name]]

    @property
    def quantum(self) -> float:
        """ADC quantisation step [SI]."""
        return (self.range_max - self.range_min) / 2**self.adc_bits


@dataclass(frozen=True)
class ActuatorConfig:
    """The servo-hydraulic actuator's envelope (SI)."""

    stroke_min_m: float
    stroke_max_m: float
    velocity_max_m_s: float
    accel_max_m_s2: float
    force_max_N: float
    servo_bandwidth_hz: float


@dataclass(frozen=True)
class Limits:
    """Safety limits, checked on the plan and on every sample (SI)."""

    force_max_N: float
    displacement_min_m: float
    displacement_max_m: float
    pressure_max_Pa: float
    velocity_max_m_s: float
    cvv_current_max_A: float


@dataclass(frozen=True)
class CanConfig:
    """Defaults for the CAN backend; the command line overrides them."""

    interface: str = "socketcan"
    channel: str = "can0"
    bitrate: int = 1_000_000
    fd: bool = False
    data_bitrate: int = 2_000_000
    heartbeat_period_s: float = 0.02
    watchdog_s: float = 0.1


@dataclass(frozen=True)
class RigConfig:
    """Everything rigctl knows about one bench, SI throughout."""

    name: str
    #: the reference model of this strut: what plans predict with and analyses compare to
    model: StrutParams
    #: the strut the simulated bench runs ("true" parameters, differing from ``model``)
    sim_truth: StrutParams
    sim_seed: int
    actuator: ActuatorConfig
    daq_rate_hz: float
    limits: Limits
    sensors: dict[str, SensorConfig]
    can: CanConfig
    source_path: str
    source_text: str = field(repr=False)
    #: what the simulated bench adds to its true strut (``[sim.coil]``, ``[sim.cvv]``, ...)
    sim_effects: BenchEffects = field(default_factory=BenchEffects)
    #: ``[sim] truth_draw_seed``: the true strut was drawn around ``model`` with this seed
    #: (``rigctl.rig.truth.draw``), None when it was not
    sim_truth_draw_seed: int | None = None
    #: bounds of the live plausibility checks (``[plausibility]``)
    plausibility: PlausibilityConfig = field(default_factory=PlausibilityConfig)

    @property
    def sha256(self) -> str:
        return hashlib.sha256(self.source_text.encode()).hexdigest()

    def present_sensors(self) -> list[str]:
        return [name for name, s in self.sensors.items() if s.present]

    def model_record(self) -> dict[str, str]:
        """The ``model_nominal`` metadata record: every parameter of ``model`` and, under
        ``PROTOTYPE_VALUES_KEY``, those the rig file's ``[model]`` does not set (the thesis
        prototype's values, which the record must not pass off as the rig's)."""
        import tomllib

        table = tomllib.loads(self.source_text).get("model", {})
        given = set(table) if isinstance(table, dict) else set()
        record = {name: repr(value) for name, value, _ in self.model.items()}
        unset = sorted(name for name in record if name not in given)
        if unset:
            record[PROTOTYPE_VALUES_KEY] = ", ".join(unset)
        return record

    def metadata(self) -> dict[str, str]:
        """Flat string map for MCAP metadata (``rig`` record)."""
        a, lim = self.actuator, self.limits
        out = {
            "name": self.name,
            "source": self.source_path,
            "sha256": self.sha256,
            "daq_rate_Hz": f"{self.daq_rate_hz:g}",
            "piston_area_m2": f"{self.model.piston_area_m2:.9g}",
            "stroke_min_m": f"{a.stroke_min_m:g}",
            "stroke_max_m": f"{a.stroke_max_m:g}",
            "actuator_velocity_max_m_s": f"{a.velocity_max_m_s:g}",
            "actuator_force_max_N": f"{a.force_max_N:g}",
            "limit_force_max_N": f"{lim.force_max_N:g}",
            "limit_displacement_min_m": f"{lim.displacement_min_m:g}",
            "limit_displacement_max_m": f"{lim.displacement_max_m:g}",
            "limit_pressure_max_Pa": f"{lim.pressure_max_Pa:g}",
            "limit_velocity_max_m_s": f"{lim.velocity_max_m_s:g}",
            "limit_cvv_current_max_A": f"{lim.cvv_current_max_A:g}",
            "sensors_present": ",".join(self.present_sensors()),
        }
        return out

    def calibration_metadata(self) -> dict[str, str]:
        """Flat string map for MCAP metadata (``calibration`` record): per sensor
        ``<name>.present``, unit, range, noise, offset, filter cut-off and order, ADC bits and
        calibration. A sensor not fitted has only ``<name>.present = false``: it has no range or
        filter to record."""
        out: dict[str, str] = {}
        for name, s in self.sensors.items():
            prefix = f"{name}."
            out[prefix + "present"] = str(s.present).lower()
            if not s.present:
                continue
            out |= {
                prefix + "unit": s.unit,
                prefix + "range_min": f"{s.range_min:g}",
                prefix + "range_max": f"{s.range_max:g}",
                prefix + "noise_std": f"{s.noise_std:g}",
                prefix + "offset": f"{s.offset:g}",
                prefix + "filter_Hz": f"{s.filter_hz:g}",
                prefix + "filter_order": str(s.filter_order),
                prefix + "adc_bits": str(s.adc_bits),
                prefix + "calibration_gain": f"{s.calibration_gain:g}",
                prefix + "calibration_offset": f"{s.calibration_offset:g}",
            }
        return out


def default_rig_path() -> Path:
    """The packaged rig file of the thesis prototype."""
    return Path(str(resources.files("rigctl.data").joinpath(DEFAULT_RIG_NAME)))


def load_rig(path: str | Path | None = None) -> RigConfig:
    """Read and validate a rig file (``None``: the packaged prototype)."""
    path = default_rig_path() if path is None else Path(path)
    doc = TomlDoc.load(path, error=ConfigError)
    return parse_rig(doc)


def parse_rig(doc: TomlDoc) -> RigConfig:
    top = doc.table()
    name = top.string("name", "unnamed rig")

    model_table = top.sub("model")
    model = _params(doc, model_table, StrutParams())
    sim = top.sub("sim")
    seed = 0
    truth = model
    draw_seed: int | None = None
    effects = BenchEffects()
    if sim is not None:
        seed = sim.integer("seed", 0, minimum=0)
        if "truth_draw_seed" in sim:
            from rigctl.rig.truth import draw

            draw_seed = int(sim.integer("truth_draw_seed", minimum=0))
            truth = draw(draw_seed, model)
        # explicit [sim.truth] values win over a drawn strut
        truth = _params(doc, sim.sub("truth"), truth)
        effects = parse_effects(sim)
        sim.finish()
    plausibility = parse_plausibility(top.sub("plausibility"))

    act = top.sub("actuator", required=True)
    assert act is not None
    actuator = ActuatorConfig(
        stroke_min_m=act.quantity(
            "stroke_min", ("mm", "m"), minimum_si=-_STROKE_ABS_MAX_M, maximum_si=_STROKE_ABS_MAX_M
        ),
        stroke_max_m=act.quantity(
            "stroke_max", ("mm", "m"), minimum_si=-_STROKE_ABS_MAX_M, maximum_si=_STROKE_ABS_MAX_M
        ),
        velocity_max_m_s=act.quantity(
            "velocity_max",
            ("mm_s", "m_s"),
            minimum_si=0.0,
            maximum_si=_VELOCITY_MAX_M_S,
            exclusive_minimum=True,
        ),
        accel_max_m_s2=act.quantity(
            "accel_max",
            ("mm_s2", "m_s2"),
            minimum_si=0.0,
            maximum_si=_ACCEL_MAX_M_S2,
            exclusive_minimum=True,
        ),
        force_max_N=act.quantity(
            "force_max",
            ("kN", "N"),
            minimum_si=0.0,
            maximum_si=_FORCE_MAX_N,
            exclusive_minimum=True,
        ),
        servo_bandwidth_hz=act.quantity(
            "servo_bandwidth", ("Hz",), 40.0, minimum_si=0.1, maximum_si=1000.0
        ),
    )
    act.finish(
        {
            "stroke_min": ("mm", "m"),
            "stroke_max": ("mm", "m"),
            "velocity_max": ("mm_s", "m_s"),
            "accel_max": ("mm_s2", "m_s2"),
            "force_max": ("kN", "N"),
            "servo_bandwidth": ("Hz",),
        }
    )
    if actuator.stroke_min_m >= actuator.stroke_max_m:
        raise act.fail(
            "stroke_min_mm",
            "the stroke minimum must be below the maximum",
            actuator.stroke_min_m * 1e3,
            f"< {actuator.stroke_max_m * 1e3:g} mm",
        )

    daq = top.sub("daq", required=True)
    assert daq is not None
    rate = daq.quantity("rate", ("Hz", "kHz"), minimum_si=DAQ_RATE_MIN_HZ, maximum_si=10000.0)
    daq.finish({"rate": ("Hz", "kHz")})

    lim = top.sub("limits", required=True)
    assert lim is not None
    limits = Limits(
        force_max_N=lim.quantity(
            "force_max",
            ("kN", "N"),
            minimum_si=0.0,
            maximum_si=actuator.force_max_N,
            exclusive_minimum=True,
            unit_hint=False,
        ),
        displacement_min_m=lim.quantity(
            "displacement_min",
            ("mm", "m"),
            minimum_si=actuator.stroke_min_m,
            maximum_si=actuator.stroke_max_m,
            unit_hint=False,
        ),
        displacement_max_m=lim.quantity(
            "displacement_max",
            ("mm", "m"),
            minimum_si=actuator.stroke_min_m,
            maximum_si=actuator.stroke_max_m,
            unit_hint=False,
        ),
        pressure_max_Pa=lim.quantity(
            "pressure_max",
            ("MPa", "bar", "Pa"),
            minimum_si=0.0,
            maximum_si=50e6,
            exclusive_minimum=True,
            unit_hint=False,
        ),
        velocity_max_m_s=lim.quantity(
            "velocity_max",
            ("mm_s", "m_s"),
            minimum_si=0.0,
            maximum_si=actuator.velocity_max_m_s,
            exclusive_minimum=True,
            unit_hint=False,
        ),
        cvv_current_max_A=lim.quantity(
            "cvv_current_max",
            ("A",),
            model.cvv_max_current_A,
            minimum_si=0.0,
            maximum_si=model.cvv_max_current_A,
        ),
    )
    lim.finish(
        {
            "force_max": ("kN", "N"),
            "displacement_min": ("mm", "m"),
            "displacement_max": ("mm", "m"),
            "pressure_max": ("MPa", "bar", "Pa"),
            "velocity_max": ("mm_s", "m_s"),
            "cvv_current_max": ("A",),
        }
    )
    if limits.displacement_min_m >= limits.displacement_max_m:
        raise lim.fail(
            "displacement_min_mm",
            "the displacement limits are empty",
            limits.displacement_min_m * 1e3,
            f"< {limits.displacement_max_m * 1e3:g} mm",
        )

    sensors_table = top.sub("sensors")
    sensors = _sensors(sensors_table, doc, rate)

    can_table = top.sub("can")
    can = CanConfig()
    if can_table is not None:
        can = CanConfig(
            interface=can_table.string("interface", can.interface),
            channel=str(can_table.raw("channel", can.channel)),
            bitrate=can_table.integer("bitrate", can.bitrate, minimum=10_000, maximum=1_000_000),
            fd=can_table.boolean("fd", can.fd),
            data_bitrate=can_table.integer(
                "data_bitrate", can.data_bitrate, minimum=1_000_000, maximum=8_000_000
            ),
            heartbeat_period_s=can_table.quantity(
                "heartbeat_period",
                ("ms", "s"),
                can.heartbeat_period_s,
                minimum_si=1e-3,
                maximum_si=1.0,
            ),
            watchdog_s=can_table.quantity(
                "watchdog", ("ms", "s"), can.watchdog_s, minimum_si=10e-3, maximum_si=10.0
            ),
        )
        can_table.finish()
    top.finish()

    return RigConfig(
        name=name,
        model=model,
        sim_truth=truth,
        sim_seed=seed,
        actuator=actuator,
        daq_rate_hz=rate,
        limits=limits,
        sensors=sensors,
        can=can,
        source_path=str(doc.path),
        source_text=doc.text,
        sim_effects=effects,
        sim_truth_draw_seed=draw_seed,
        plausibility=plausibility,
    )


def _params(doc: TomlDoc, table: Table | None, base: StrutParams) -> StrutParams:
    if table is None:
        return base
    for key in list(table.keys()):
        table.raw(key)  # parameters are validated by StrutParams, which knows their ranges
    # StrutParams reports unknown names and ranges; give it the file for the location
    overrides: dict[str, Any] = dict(table.data)
    try:
        return base.replace(overrides, file=doc.path, text=doc.text, plausible=True)
    except Exception as exc:  # ParameterError -> ConfigError, same facts
        from rigctl.errors import ParameterError

        if isinstance(exc, ParameterError):
            raise ConfigError(
                exc.message,
                file=exc.file,
                line=exc.line,
                field=f"{'.'.join(str(p) for p in table.path)}.{exc.field}",
                value=exc.value,
                allowed=exc.allowed,
                hint=exc.hint,
            ) from None
        raise


#: how the rig file says a channel has no sensor fitted
_ABSENT_HINT = "a channel without a sensor is declared with present = false"


def _sensors(table: Table | None, doc: TomlDoc, rate_hz: float) -> dict[str, SensorConfig]:
    """Every channel's sensor, declared: fitted (range, filter cut-off and order) or not
    (``present = false``). A missing ``[sensors.<name>]`` section is an error, never read as
    "not fitted": the analysis takes which sensors exist, and each filter, from here. Each
    number in a plausible range: noise at most a tenth of the measuring range, offsets within
    the range's span, the anti-aliasing filter below half the DAQ rate (Nyquist), a
    calibration gain within a factor of two."""
    names = tuple(_SENSOR_UNITS)
    if table is None:
        raise ConfigError(
            "required table [sensors] is missing: every channel's sensor must be declared",
            file=doc.path,
            field="sensors",
            allowed=", ".join(f"[sensors.{n}]" for n in names),
            hint=_ABSENT_HINT,
        )
    given: dict[str, Table] = {}
    for key in list(table.keys()):
        if key not in _SENSOR_UNITS:
            raise table.fail(key, "unknown sensor", allowed=", ".join(names))
        sub = table.sub(key)
        assert sub is not None
        given[key] = sub
    table.finish()
    missing = [n for n in names if n not in given]
    if missing:
        more = f" (and {', '.join(missing[1:])})" if missing[1:] else ""
        raise ConfigError(
            f"required table [sensors.{missing[0]}] is missing{more}",
            file=doc.path,
            field=f"sensors.{missing[0]}",
            allowed=", ".join(f"[sensors.{n}]" for n in names),
            hint=f"{_ABSENT_HINT}: [sensors.{missing[0]}] then present = false",
        )
    return {name: _sensor(name, given[name], rate_hz) for name in names}


def _sensor(name: str, t: Table, rate_hz: float) -> SensorConfig:
    unit = _SENSOR_UNITS[name]
    scale = _UNIT_SCALE[unit]
    present = t.boolean("present", True)
    # a fitted sensor states its range and its analogue filter (the analysis compensates the
    # filter's delay and flags readings at the range ends); a channel not fitted needs neither
    need: Any = ... if present else None
    try:
        rng = t.numbers(f"range_{unit}", need, length=2, scale=scale)
        filter_hz = t.number("filter_Hz", need)
        filter_order = t.integer("filter_order", need, minimum=1, maximum=8)
    except ConfigError as exc:
        if exc.hint is None and "missing" in exc.message:
            exc.hint = f"a fitted sensor states its range and filter; {_ABSENT_HINT}"
        raise
    if rng is None:
        # not fitted: nothing to measure, nothing to check against a range
        out = SensorConfig(
            name, False, math.nan, math.nan, 0.0, 0.0, math.nan, 0, _DEFAULT_ADC_BITS, 1.0, 0.0
        )
        t.finish()
        return out
    if rng[0] >= rng[1]:
        raise t.fail(
            f"range_{unit}",
            "range must be [low, high] with low < high",
            [r / scale for r in rng],
        )
    span = (rng[1] - rng[0]) / scale  # in the file's unit
    nyquist = rate_hz / 2
    filter_hz = _ranged(
        t,
        "filter_Hz",
        filter_hz,
        1.0,
        nyquist,
        1.0,
        f"below half the DAQ rate of {rate_hz:g} Hz (an anti-aliasing filter)",
    )
    out = SensorConfig(
        name=name,
        present=present,
        range_min=rng[0],
        range_max=rng[1],
        noise_std=_ranged(
            t,
            f"noise_{unit}",
            0.0,
            0.0,
            _NOISE_MAX_OF_SPAN * span,
            scale,
            f"at most a tenth of the sensor's range ({span:g} {unit})",
        ),
        offset=_ranged(
            t, f"offset_{unit}", 0.0, -span, span, scale, f"within the range's span {span:g}"
        ),
        filter_hz=filter_hz,
        filter_order=filter_order,
        adc_bits=t.integer("adc_bits", _DEFAULT_ADC_BITS, minimum=8, maximum=24),
        calibration_gain=t.number("calibration_gain", 1.0, minimum=0.5, maximum=2.0),
        calibration_offset=_ranged(
            t,
            f"calibration_offset_{unit}",
            0.0,
            -span,
            span,
            scale,
            f"within the range's span {span:g}",
        ),
    )
    t.finish()
    return out


def _ranged(
    t: Table, key: str, default: float, low: float, high: float, scale: float, why: str
) -> float:
    unit = key.rsplit("_", 1)[-1]
    """A number of the file's unit within [low, high] (that unit), in SI; the refusal says
    why the range is what it is."""
    value: float = t.number(key, default, scale=1.0)
    if not low <= value <= high:
        raise t.fail(
            key,
            "value out of range",
            value,
            f"{low:g} to {high:g} {unit}: {why}",
            hint="check the unit in the key and the exponent",
        )
    return value * scale

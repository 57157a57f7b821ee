"""The ``[sim.*]`` sections of a rig file: what the simulated bench adds to the true strut.

The reference model (``[model]``, ``[sim.truth]``) is what the thesis wrote down; a real bench
shows more. Each section below switches one such effect on and gives its magnitudes; its physics
is in its own module (named in each dataclass). A section that is absent leaves its effect off
(the bench then behaves like the model there) and the run's ``backend`` metadata says so; a
section that is present must give every magnitude (no value is made up; also with
``enabled = false``, so that switching an effect off and on again is one line), ``enabled``
defaults to true. The packaged rig file has every effect on at the magnitudes stated in its
comments.

``[plausibility]`` (top level, not under ``[sim]``: a real bench runs these checks too) holds the
bounds of the live plausibility checks (``rigctl.procedure._plausibility``); without the section
the checks use the stated defaults of ``PlausibilityConfig`` and the run's metadata says so.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from rigctl._toml import Table


@dataclass(frozen=True)
class CoilConfig:
    """CVV current driver (``rigctl.rig._coil``): PWM voltage drive of the coil, L/R lag."""

    resistance_ohm: float
    inductance_H: float
    supply_V: float
    pwm_Hz: float
    #: the current monitor's analogue low-pass before the DAQ [Hz] (2nd-order Butterworth)
    monitor_filter_Hz: float
    #: the current monitor's noise at the DAQ input [A, standard deviation]
    noise_A: float

    @property
    def time_constant_s(self) -> float:
        """τ = L/R [s]."""
        return self.inductance_H / self.resistance_ohm


@dataclass(frozen=True)
class CvvConfig:
    """CVV spool response and real area curve (``rigctl.rig._cvv``)."""

    #: first-order lag of the flow area behind the coil current [s]
    time_constant_s: float
    #: the real valve opens this much later than eq. 4.3 says [A]
    current_offset_A: float
    #: and passes this fraction of eq. 4.3's area [-]
    area_gain: float


@dataclass(frozen=True)
class BlowoffConfig:
    """Blow-off valve as a poppet (``rigctl.rig._bench_strut``), per direction the same plate."""

    mass_kg: float
    damping_N_s_m: float
    #: effective pressure area of the blocking plate over the seat area A_m [-] (> 1: it cracks
    #: below eq. 4.4's P_vfc = K·preload/A_m)
    pressure_area_ratio: float
    #: plate travel at which the annular gap reaches A_v [m]
    full_opening_m: float
    #: travel stop [m]
    stop_m: float
    #: steady flow (jet) force coefficient, closing: F = k_flow·A_gap·ΔP [-]
    flow_force_coefficient: float

    def natural_frequency_hz(self, spring_rate_N_m: float) -> float:
        """sqrt(k/m) / 2π [Hz]."""
        return math.sqrt(spring_rate_N_m / self.mass_kg) / (2.0 * math.pi)


@dataclass(frozen=True)
class ValveBlockConfig:
    """The strut chamber's own oil compliance (``rigctl.rig._bench_strut``)."""

    #: oil volume on the strut side of the valve block [m³] (part of the model's oil volume)
    strut_oil_volume_m3: float


@dataclass(frozen=True)
class ActuatorDynamicsConfig:
    """Valve-controlled hydraulic actuator (``rigctl.rig._bench_strut``, Merritt's model)."""

    moving_mass_kg: float
    #: supply pressure P_s [Pa]; piston area = force rating / P_s
    supply_pressure_Pa: float
    #: hydraulic natural frequency of oil column and moving mass [Hz]
    hydraulic_frequency_Hz: float
    #: hydraulic damping ratio (the servo valve's flow-pressure coefficient) [-]
    hydraulic_damping_ratio: float
    #: integral time of the PI position controller [s]
    integral_time_s: float


@dataclass(frozen=True)
class PlausibilityConfig:
    """Bounds of the live plausibility checks (``rigctl.procedure._plausibility``)."""

    #: a sensor reading the identical value for this long is frozen [s]
    frozen_s: float = 0.05
    #: |setpoint − displacement| beyond this ... [m]
    tracking_error_m: float = 10e-3
    #: ... for this long is a tracking failure [s]
    tracking_s: float = 0.02
    #: |measured − commanded CVV current| beyond this ... [A]
    current_error_A: float = 0.05
    #: ... for this long after the command last changed settled [s]
    current_s: float = 0.1
    #: |force − p_strut·A| beyond this ... [N] (friction, filters and the poppet stay below)
    force_balance_N: float = 1500.0
    #: ... for this long [s]
    force_balance_s: float = 0.1
    #: "rig file" or "rigctl default (no [plausibility] section)"
    source: str = "rigctl default (no [plausibility] section)"


@dataclass(frozen=True)
class BenchEffects:
    """Which effects the simulated bench adds to its true strut (None: off)."""

    coil: CoilConfig | None = None
    cvv: CvvConfig | None = None
    blowoff: BlowoffConfig | None = None
    valve_block: ValveBlockConfig | None = None
    actuator: ActuatorDynamicsConfig | None = None

    def metadata(self) -> dict[str, str]:
        """Flat string map of every effect and its magnitudes (run ``backend`` metadata)."""
        out: dict[str, str] = {}
        for f in fields(self):
            cfg = getattr(self, f.name)
            out[f"{f.name}.enabled"] = "false" if cfg is None else "true"
            if cfg is not None:
                for g in fields(cfg):
                    out[f"{f.name}.{g.name}"] = f"{getattr(cfg, g.name):g}"
        return out


def _enabled(t: Table) -> bool:
    return bool(t.boolean("enabled", True))


def parse_effects(sim: Table | None) -> BenchEffects:
    """The ``[sim.coil]``, ``[sim.cvv]``, ``[sim.blowoff]``, ``[sim.valve_block]`` and
    ``[sim.actuator]`` sections (see the module docstring)."""
    if sim is None:
        return BenchEffects()
    coil: CoilConfig | None = None
    cvv: CvvConfig | None = None
    blowoff: BlowoffConfig | None = None
    block: ValveBlockConfig | None = None
    act: ActuatorDynamicsConfig | None = None
    t = sim.sub("coil")
    if t is not None:
        on = _enabled(t)
        # every key is read (and checked) also when the effect is switched off
        coil = CoilConfig(
            resistance_ohm=t.number("resistance_ohm", minimum=0.1, maximum=1000.0),
            inductance_H=t.number("inductance_mH", minimum=0.01, maximum=10_000.0, scale=1e-3),
            supply_V=t.number("supply_V", minimum=1.0, maximum=100.0),
            pwm_Hz=t.quantity("pwm", ("Hz", "kHz"), minimum_si=10.0, maximum_si=1e6),
            monitor_filter_Hz=t.quantity(
                "monitor_filter", ("Hz", "kHz"), minimum_si=1.0, maximum_si=1e5
            ),
            noise_A=t.number("noise_mA", minimum=0.0, maximum=100.0, scale=1e-3),
        )
        coil = coil if on else None
        t.finish()
    t = sim.sub("cvv")
    if t is not None:
        on = _enabled(t)
        cvv = CvvConfig(
            time_constant_s=t.quantity(
                "time_constant", ("ms", "s"), minimum_si=1e-4, maximum_si=2.0
            ),
            current_offset_A=t.number(
                "current_offset_mA", minimum=-200.0, maximum=200.0, scale=1e-3
            ),
            area_gain=t.number("area_gain", minimum=0.5, maximum=1.5),
        )
        cvv = cvv if on else None
        t.finish()
    t = sim.sub("blowoff")
    if t is not None:
        on = _enabled(t)
        blowoff = BlowoffConfig(
            mass_kg=t.quantity("mass", ("g", "kg"), minimum_si=1e-4, maximum_si=1.0),
            damping_N_s_m=t.number("damping_N_s_m", minimum=0.0, maximum=1e4),
            pressure_area_ratio=t.number("pressure_area_ratio", minimum=0.5, maximum=3.0),
            full_opening_m=t.quantity(
                "full_opening", ("mm", "m"), minimum_si=1e-6, maximum_si=5e-3
            ),
            stop_m=t.quantity("stop", ("mm", "m"), minimum_si=1e-6, maximum_si=1e-2),
            flow_force_coefficient=t.number("flow_force_coefficient", minimum=0.0, maximum=2.0),
        )
        if blowoff.stop_m < blowoff.full_opening_m:
            raise t.fail(
                "stop_mm",
                "the travel stop must not be below the full opening",
                blowoff.stop_m * 1e3,
                f">= {blowoff.full_opening_m * 1e3:g} mm",
            )
        blowoff = blowoff if on else None
        t.finish({"mass": ("g", "kg"), "full_opening": ("mm", "m"), "stop": ("mm", "m")})
    t = sim.sub("valve_block")
    if t is not None:
        on = _enabled(t)
        block = ValveBlockConfig(
            strut_oil_volume_m3=t.quantity(
                "strut_oil_volume", ("ml", "l"), minimum_si=1e-6, maximum_si=10e-3
            )
        )
        block = block if on else None
        t.finish({"strut_oil_volume": ("ml", "l")})
    t = sim.sub("actuator")
    if t is not None:
        on = _enabled(t)
        act = ActuatorDynamicsConfig(
            moving_mass_kg=t.quantity("moving_mass", ("kg",), minimum_si=0.1, maximum_si=1e4),
            supply_pressure_Pa=t.quantity(
                "supply_pressure", ("MPa", "bar"), minimum_si=1e6, maximum_si=50e6
            ),
            hydraulic_frequency_Hz=t.quantity(
                "hydraulic_frequency", ("Hz",), minimum_si=5.0, maximum_si=2000.0
            ),
            hydraulic_damping_ratio=t.number("hydraulic_damping_ratio", minimum=0.01, maximum=2.0),
            integral_time_s=t.quantity(
                "integral_time", ("ms", "s"), minimum_si=1e-3, maximum_si=100.0
            ),
        )
        act = act if on else None
        t.finish({"moving_mass": ("kg",), "supply_pressure": ("MPa", "bar"),
                  "hydraulic_frequency": ("Hz",), "integral_time": ("ms", "s")})  # fmt: skip
    return BenchEffects(coil, cvv, blowoff, block, act)


def parse_plausibility(t: Table | None) -> PlausibilityConfig:
    """The ``[plausibility]`` section (every key optional; the defaults are stated)."""
    d = PlausibilityConfig()
    if t is None:
        return d
    out = PlausibilityConfig(
        frozen_s=t.quantity("frozen", ("ms", "s"), d.frozen_s, minimum_si=1e-3, maximum_si=10.0),
        tracking_error_m=t.quantity(
            "tracking_error", ("mm", "m"), d.tracking_error_m, minimum_si=1e-4, maximum_si=0.2
        ),
        tracking_s=t.quantity(
            "tracking_time", ("ms", "s"), d.tracking_s, minimum_si=0.0, maximum_si=10.0
        ),
        current_error_A=t.number(
            "current_error_mA", d.current_error_A, minimum=1.0, maximum=1500.0, scale=1e-3
        ),
        current_s=t.quantity(
            "current_time", ("ms", "s"), d.current_s, minimum_si=0.0, maximum_si=10.0
        ),
        force_balance_N=t.quantity(
            "force_balance", ("N", "kN"), d.force_balance_N, minimum_si=1.0, maximum_si=50e3
        ),
        force_balance_s=t.quantity(
            "force_balance_time", ("ms", "s"), d.force_balance_s, minimum_si=0.0, maximum_si=10.0
        ),
        source="rig file",
    )
    t.finish(
        {
            "frozen": ("ms", "s"),
            "tracking_error": ("mm", "m"),
            "tracking_time": ("ms", "s"),
            "current_time": ("ms", "s"),
            "force_balance": ("N", "kN"),
            "force_balance_time": ("ms", "s"),
        }
    )
    return out

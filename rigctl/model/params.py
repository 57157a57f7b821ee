"""Parameters of the strut reference model, with units, defaults and where each default comes from.

Every number the model uses is here, once, in SI units. Defaults are the thesis prototype
(``../shared/reference``, chapter 4); a value the thesis does not give carries an explicit
"assumed: why" source. ``StrutParams`` is immutable: an override makes a new, validated copy.

Accumulator numbering: accumulator 1 is the 0.16 l accumulator behind SV10 valve 1 (normally
open), accumulator 2 the 0.04 l one behind valve 2 (normally closed). On power loss valve 1 stays
open and valve 2 closes, so the strut keeps the 0.16 l spring: an intermediate stiffness, the safe
state of DESIGN.md.

The parameter file (``--params FILE.toml``) is flat: ``name = value`` with the names below, each
ending in its SI unit. Any subset may be given; an unknown name, a wrong type or a value outside
its physical range is a ``ParameterError`` naming the file, the line, the name and the range.
So is a value outside the plausible range of a strut like this one (``ParamSpec``), in a
parameter or rig file or ``--fix``: far more often a slip of unit (6.4 written for 6.4 MPa)
than a real strut, so the error offers the readings of the value in the other units of the
field's unit that would be plausible ("did you mean 6.4 MPa = 6.4e6 Pa?", ``OTHER_UNITS``).

A parameter file may also state the standard uncertainty of its values, in one
``[standard_error]`` table after the values: ``name = SE`` with the same names and units, a
finite number >= 0 (``read_standard_errors``), each of a value the file gives, except the
friction look-up's shape (``NOMINAL_STANDARD_ERRORS``: e.g. ``friction_peak_velocity_m_s =
0.002`` alone states the SE of the nominal v_p). It
is read only by what carries an uncertainty of a nominal value into a result (``rigctl
identify --params``: v_p and v_d into the static friction); the model itself takes the values.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import re
import tomllib
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rigctl.errors import ParameterError

#: 32 mm piston, thesis section 3.4 / 4.1.3
_PISTON_DIAMETER_M = 0.032
_PISTON_AREA_M2 = math.pi / 4 * _PISTON_DIAMETER_M**2
#: strokes of the gas-charging procedure, thesis 3.4.1 steps 6 and 7: the stroke that pushes oil
#: into an accumulator until its gas volume is the design volume, from the floating piston at the
#: bottom. Accumulator volume = gas volume + stroke * piston area.
_CHARGE_STROKE_ACC1_M = 137.27e-3
_CHARGE_STROKE_ACC2_M = 34.31e-3


#: plausible ranges (``ParamSpec.plausible_minimum``) of the quantities of a strut like the
#: thesis prototype (32 mm piston, 0.04-0.16 l accumulators, 6.5 MPa), wide enough for any strut
#: on a 25 kN bench: a value outside is far more likely a slip of unit than a real strut
#: 5-200 mm piston
_PLAUSIBLE_DIAMETER_M = (5e-3, 0.2)
#: 1 cm3 to 20 l of gas or oil
_PLAUSIBLE_VOLUME_M3 = (1e-6, 20e-3)
#: a gas charge of 0.1-50 MPa (the transducers' 50 MPa range, DESIGN.md)
_PLAUSIBLE_CHARGE_PA = (0.1e6, 50e6)
#: ambient pressure from about 9 km altitude to a deep mine
_PLAUSIBLE_ATMOSPHERE_PA = (30e3, 110e3)
#: 0.1-10 GPa: mineral oil with entrained air (0.1 GPa) to well above any oil (about 2 GPa),
#: so that an identified compliance a little stiff from noise is still written and read back
_PLAUSIBLE_BULK_MODULUS_PA = (0.1e9, 10e9)
#: mineral, synthetic and water-glycol hydraulic fluids
_PLAUSIBLE_OIL_DENSITY_KG_M3 = (600.0, 1300.0)
#: valve orifice areas of 0.001-100 mm2 (the piston itself is 804 mm2)
_PLAUSIBLE_VALVE_AREA_M2 = (1e-9, 100e-6)
#: a valve spring of 1-1000 N/mm
_PLAUSIBLE_VALVE_SPRING_N_M = (1e3, 1e6)
#: valve travels and preloads of up to 10 mm
_PLAUSIBLE_VALVE_TRAVEL_M = (0.0, 10e-3)
#: friction of up to 5 kN (a fifth of the 25 kN actuator)
_PLAUSIBLE_FRICTION_N = (0.0, 5e3)
#: a thermal time constant of 10 ms to 1000 s
_PLAUSIBLE_TAU_S = (0.01, 1000.0)
#: friction's static peak within 0.01-100 mm/s, its decay within 0.1-1000 mm/s (fig. 4.11: a few
#: mm/s and 0.05-0.1 m/s)
_PLAUSIBLE_PEAK_VELOCITY_M_S = (1e-5, 0.1)
_PLAUSIBLE_DECAY_VELOCITY_M_S = (1e-4, 1.0)
#: SV10 delay terms (eq. 4.18: 0.42 ms/MPa2, 0.20 ms/MPa, 41.9 ms) of at most a second each at
#: a 10 MPa drop
_PLAUSIBLE_SV10_C2_S_MPA2 = (0.0, 10e-3)
_PLAUSIBLE_SV10_C1_S_MPA = (0.0, 0.1)
_PLAUSIBLE_SV10_C0_S = (0.0, 1.0)


@dataclass(frozen=True)
class ParamSpec:
    """How one parameter is described, bounded and sourced."""

    name: str
    unit: str
    source: str
    description: str
    minimum: float | None = None
    maximum: float | None = None
    #: False: the minimum itself is not allowed (volume > 0, not >= 0)
    minimum_inclusive: bool = False
    maximum_inclusive: bool = True
    #: the range a strut of this kind on a bench like this plausibly has (inclusive), a decade
    #: or more either side of the thesis prototype: a value outside it is, most likely, written
    #: in another unit (6.4 for 6.4 MPa), and a parameter file giving it is refused
    #: (``plausible``, ``unit_hint``). None: the physical range is all there is
    plausible_minimum: float | None = None
    plausible_maximum: float | None = None

    def allowed(self) -> str:
        lo = (
            ""
            if self.minimum is None
            else f"{self.minimum:g} {'<=' if self.minimum_inclusive else '<'} "
        )
        hi = (
            ""
            if self.maximum is None
            else f" {'<=' if self.maximum_inclusive else '<'} {self.maximum:g}"
        )
        if not lo and not hi:
            return "any finite value"
        return f"{lo}{self.name}{hi}" + (f" [{self.unit}]" if self.unit else "")

    def check(self, value: float) -> bool:
        if not math.isfinite(value):
            return False
        if self.minimum is not None and (
            value < self.minimum or (value == self.minimum and not self.minimum_inclusive)
        ):
            return False
        return not (
            self.maximum is not None
            and (value > self.maximum or (value == self.maximum and not self.maximum_inclusive))
        )

    def plausible(self, value: float) -> bool:
        """Within the physical range and the plausible one (``plausible_minimum``)."""
        if not self.check(value):
            return False
        lo, hi = self.plausible_minimum, self.plausible_maximum
        return (lo is None or value >= lo) and (hi is None or value <= hi)

    def plausible_range(self) -> str:
        """``1e+05 <= acc1_charge_pressure_Pa <= 5e+07 [Pa]``: the plausible range, within
        the physical one (``allowed`` without a plausible range)."""
        if self.plausible_minimum is None and self.plausible_maximum is None:
            return self.allowed()
        lo = self.plausible_minimum if self.plausible_minimum is not None else self.minimum
        hi = self.plausible_maximum if self.plausible_maximum is not None else self.maximum
        left = "" if lo is None else f"{_num(lo)} <= "
        right = "" if hi is None else f" <= {_num(hi)}"
        return f"{left}{self.name}{right}" + (f" [{self.unit}]" if self.unit else "")

    def unit_hint(self, value: float) -> str | None:
        """``did you mean 6.4 MPa = 6.4e6 Pa?``: the readings of ``value`` in the other units
        of this parameter's unit (``OTHER_UNITS``) that are plausible, or None."""
        if not math.isfinite(value):
            return None
        meant = []
        for name, to_si in OTHER_UNITS.get(self.unit, ()):
            si = to_si(value)
            if self.plausible(si):
                meant.append(f"{_num(value)} {name} = {_num(si)} {self.unit}")
        return f"did you mean {' or '.join(meant)}?" if meant else None

    def refusal(self, value: float) -> tuple[str, str, str | None] | None:
        """None for a plausible value, else (problem, allowed range, unit hint or None)."""
        if not self.check(value):
            return "value outside its physical range", self.allowed(), self.unit_hint(value)
        if not self.plausible(value):
            return (
                "value outside the plausible range of a strut like this (a value in another unit?)",
                self.plausible_range(),
                self.unit_hint(value),
            )
        return None


def _num(x: float) -> str:
    """``6.4e6``, ``0.032``, ``101325``: ``:g`` without its ``+`` and leading exponent 0."""
    text = f"{x:g}"
    mantissa, e, exponent = text.partition("e")
    if not e:
        return text
    return f"{mantissa}e{int(exponent)}"


def _scale(factor: float) -> Any:
    return lambda value: value * factor


#: other units a parameter's value may be written in by mistake, by its SI unit: (name, the
#: value in that unit -> SI). Pressures as gauges and data sheets give them, lengths and
#: volumes as drawings do, temperatures in °C
OTHER_UNITS: dict[str, tuple[tuple[str, Any], ...]] = {
    "Pa": (("MPa", _scale(1e6)), ("bar", _scale(1e5)), ("kPa", _scale(1e3)),
           ("GPa", _scale(1e9)), ("mbar", _scale(1e2))),
    "m": (("mm", _scale(1e-3)), ("cm", _scale(1e-2)), ("µm", _scale(1e-6))),
    "m2": (("mm2", _scale(1e-6)), ("cm2", _scale(1e-4))),
    "m3": (("l", _scale(1e-3)), ("cm3", _scale(1e-6)), ("mm3", _scale(1e-9))),
    "N": (("kN", _scale(1e3)),),
    "N/m": (("N/mm", _scale(1e3)),),
    "m/s": (("mm/s", _scale(1e-3)), ("cm/s", _scale(1e-2))),
    "s": (("ms", _scale(1e-3)),),
    "s/MPa": (("ms/MPa", _scale(1e-3)),),
    "s/MPa2": (("ms/MPa2", _scale(1e-3)),),
    "A": (("mA", _scale(1e-3)),),
    "K": (("°C", lambda value: value + 273.15),),
    "kg/m3": (("g/cm3", _scale(1e3)),),
}  # fmt: skip


def _p(
    unit: str,
    source: str,
    description: str,
    minimum: float | None = None,
    maximum: float | None = None,
    *,
    minimum_inclusive: bool = False,
    maximum_inclusive: bool = True,
    plausible: tuple[float | None, float | None] = (None, None),
) -> dict[str, Any]:
    return {
        "unit": unit,
        "source": source,
        "description": description,
        "minimum": minimum,
        "maximum": maximum,
        "minimum_inclusive": minimum_inclusive,
        "maximum_inclusive": maximum_inclusive,
        "plausible_minimum": plausible[0],
        "plausible_maximum": plausible[1],
    }


def _field(default: Any, **spec: Any) -> Any:
    return dataclasses.field(default=default, metadata=spec)


#: the key of a run's ``model_nominal`` record that lists (comma-separated) the parameters the
#: rig file's ``[model]`` table did not set: they hold the thesis prototype's values, and a
#: reader of the record says so instead of crediting them to the rig
PROTOTYPE_VALUES_KEY = "prototype_values"


@dataclass(frozen=True)
class StrutParams:
    """All parameters of the reference model. SI units; names carry the unit."""

    # --- geometry --------------------------------------------------------------------------
    piston_diameter_m: float = _field(
        _PISTON_DIAMETER_M,
        **_p(
            "m",
            "thesis 3.4, 4.1.3: 32 mm piston",
            "strut piston diameter",
            0.0,
            plausible=_PLAUSIBLE_DIAMETER_M,
        ),
    )

    # --- accumulators and charge -------------------------------------------------------------
    acc1_gas_volume_m3: float = _field(
        0.16e-3,
        **_p(
            "m3",
            "thesis 3.4: 0.16 l accumulator",
            "accumulator 1 gas volume at charge",
            0.0,
            plausible=_PLAUSIBLE_VOLUME_M3,
        ),
    )
    acc2_gas_volume_m3: float = _field(
        0.04e-3,
        **_p(
            "m3",
            "thesis 3.4: 0.04 l accumulator",
            "accumulator 2 gas volume at charge",
            0.0,
            plausible=_PLAUSIBLE_VOLUME_M3,
        ),
    )
    acc1_volume_m3: float = _field(
        0.16e-3 + _CHARGE_STROKE_ACC1_M * _PISTON_AREA_M2,
        **_p(
            "m3",
            "derived: thesis 3.4.1 step 7, 0.16 l + 137.27 mm x piston area",
            "accumulator 1 volume above the floating piston when it is at the bottom",
            0.0,
            plausible=_PLAUSIBLE_VOLUME_M3,
        ),
    )
    acc2_volume_m3: float = _field(
        0.04e-3 + _CHARGE_STROKE_ACC2_M * _PISTON_AREA_M2,
        **_p(
            "m3",
            "derived: thesis 3.4.1 step 6, 0.04 l + 34.31 mm x piston area",
            "accumulator 2 volume above the floating piston when it is at the bottom",
            0.0,
            plausible=_PLAUSIBLE_VOLUME_M3,
        ),
    )
    acc1_charge_pressure_Pa: float = _field(
        6.5e6,
        **_p(
            "Pa",
            "thesis 3.4.1 step 7: 6.5 MPa",
            "accumulator 1 charge pressure",
            0.0,
            50e6,
            plausible=_PLAUSIBLE_CHARGE_PA,
        ),
    )
    acc2_charge_pressure_Pa: float = _field(
        6.5e6,
        **_p(
            "Pa",
            "thesis 3.4.1 step 6: 6.5 MPa",
            "accumulator 2 charge pressure",
            0.0,
            50e6,
            plausible=_PLAUSIBLE_CHARGE_PA,
        ),
    )
    atmospheric_pressure_Pa: float = _field(
        101325.0,
        **_p(
            "Pa",
            "assumed: standard atmosphere; charge and sensor pressures are gauge",
            "ambient pressure added to gauge pressures for the equation of state (BWR is absolute)",
            0.0,
            200e3,
            minimum_inclusive=True,
            plausible=_PLAUSIBLE_ATMOSPHERE_PA,
        ),
    )
    charge_temperature_K: float = _field(
        293.15,
        **_p(
            "K",
            "assumed: charged at a 20 °C lab temperature (not stated in the thesis)",
            "gas temperature at which the charge pressure was set",
            200.0,
            400.0,
        ),
    )
    ambient_temperature_K: float = _field(
        293.15,
        **_p(
            "K",
            "assumed: 20 °C lab (the thesis does not state T_s of eq. 4.13)",
            "wall/ambient temperature the gas relaxes to (T_s, eq. 4.13)",
            200.0,
            400.0,
        ),
    )
    thermal_time_constant_s: float = _field(
        6.5,
        **_p(
            "s",
            "thesis 4.4: 6.5 s fitted to the prototype (4.3.2.1 used 3.2 s)",
            "thermal time constant tau of the energy equation, eq. 4.13",
            0.0,
            plausible=_PLAUSIBLE_TAU_S,
        ),
    )

    # --- oil ---------------------------------------------------------------------------------
    oil_density_kg_m3: float = _field(
        870.0,
        **_p(
            "kg/m3",
            "assumed: mineral hydraulic oil (ISO VG 32) at 20 °C, 850-880 kg/m3",
            "oil density rho in the orifice equations",
            0.0,
            plausible=_PLAUSIBLE_OIL_DENSITY_KG_M3,
        ),
    )
    oil_bulk_modulus_Pa: float = _field(
        1.5e9,
        **_p(
            "Pa",
            "assumed: effective bulk modulus of mineral oil with steel walls, 1.2-1.8 GPa",
            "bulk modulus beta, eq. 4.7",
            0.0,
            plausible=_PLAUSIBLE_BULK_MODULUS_PA,
        ),
    )
    oil_volume_m3: float = _field(
        0.30e-3,
        **_p(
            "m3",
            "assumed: strut cylinder, valve block and passages, about 0.3 l (not stated)",
            "oil volume V_oil compressed between the piston and the accumulators, eq. 4.7",
            0.0,
            plausible=_PLAUSIBLE_VOLUME_M3,
        ),
    )

    cavitation_pressure_Pa: float = _field(
        3.0e3,
        **_p(
            "Pa",
            "assumed: air release/vapour pressure of mineral oil, a few kPa abs (thesis: none)",
            "absolute pressure at which the oil on the strut side cavitates (the floor of p_strut)",
            1.0e3,
            101325.0,
        ),
    )

    # --- damping: blow-off valve (eq. 4.1, 4.4-4.6, 4.21) and CVV (eq. 4.2, 4.3) -------------
    discharge_coefficient: float = _field(
        0.62,
        **_p(
            "",
            "thesis eq. 4.21: C_d = 0.62 applied to A_p",
            "discharge coefficient of A_p",
            0.0,
            1.0,
        ),
    )
    blowoff_parallel_area_m2: float = _field(
        1.33e-6,
        **_p(
            "m2",
            "thesis eq. 4.21: A_p = 1.33 mm2",
            "blow-off valve parallel orifice A_p",
            0.0,
            plausible=_PLAUSIBLE_VALVE_AREA_M2,
        ),
    )
    blowoff_area_compression_m2: float = _field(
        5.74e-6,
        **_p(
            "m2",
            "thesis eq. 4.21: A_v-compression = 5.74 mm2 (C_d included)",
            "blow-off annular area after opening, compression",
            0.0,
            plausible=_PLAUSIBLE_VALVE_AREA_M2,
        ),
    )
    blowoff_area_rebound_m2: float = _field(
        7.55e-6,
        **_p(
            "m2",
            "thesis eq. 4.21: A_v-rebound = 7.55 mm2 (C_d included)",
            "blow-off annular area after opening, rebound",
            0.0,
            plausible=_PLAUSIBLE_VALVE_AREA_M2,
        ),
    )
    blowoff_seat_area_m2: float = _field(
        3.0e-6,
        **_p(
            "m2",
            "thesis 4.1.3: A_m = 3 mm2",
            "area the pressure acts on to open the blow-off valve (A_m, eq. 4.4)",
            0.0,
            plausible=_PLAUSIBLE_VALVE_AREA_M2,
        ),
    )
    blowoff_spring_rate_N_m: float = _field(
        21.99e3,
        **_p(
            "N/m",
            "thesis 3.3.1: 21.99 N/mm",
            "blow-off spring stiffness K, eq. 4.4",
            0.0,
            plausible=_PLAUSIBLE_VALVE_SPRING_N_M,
        ),
    )
    blowoff_preload_compression_m: float = _field(
        0.60e-3,
        **_p(
            "m",
            "assumed: preload for a compression blow-off near 3.5 kN (thesis 4.1.3, fig. 4.4, 4.8)",
            "blow-off spring preload, compression (eq. 4.4)",
            0.0,
            minimum_inclusive=True,
            plausible=_PLAUSIBLE_VALVE_TRAVEL_M,
        ),
    )
    blowoff_preload_rebound_m: float = _field(
        0.50e-3,
        **_p(
            "m",
            "assumed: rebound blow-off a little below compression, as in fig. 4.8",
            "blow-off spring preload, rebound (eq. 4.4)",
            0.0,
            minimum_inclusive=True,
            plausible=_PLAUSIBLE_VALVE_TRAVEL_M,
        ),
    )
    blowoff_opening_m: float = _field(
        0.1e-3,
        **_p(
            "m",
            "thesis 4.1.3: displacement to fully open = 0.1 mm (basic model, eq. 4.5)",
            "blow-off travel from cracking to fully open (basic valve model only)",
            0.0,
            plausible=_PLAUSIBLE_VALVE_TRAVEL_M,
        ),
    )
    cvv_area_c3_m2_A3: float = _field(
        -5.044e-6, **_p("m2/A3", "thesis eq. 4.3", "CVV area polynomial, cubic coefficient")
    )
    cvv_area_c2_m2_A2: float = _field(
        1.1997e-5, **_p("m2/A2", "thesis eq. 4.3", "CVV area polynomial, quadratic coefficient")
    )
    cvv_area_c1_m2_A: float = _field(
        5.065e-8, **_p("m2/A", "thesis eq. 4.3", "CVV area polynomial, linear coefficient")
    )
    cvv_area_c0_m2: float = _field(
        -3.33e-8, **_p("m2", "thesis eq. 4.3", "CVV area polynomial, constant term")
    )
    cvv_max_current_A: float = _field(
        1.5,
        **_p("A", "thesis 4.1.2: ZL72-30 range 0-1.5 A", "largest CVV current", 0.0, 1.5),
    )
    cvv_time_constant_s: float = _field(
        0.0,
        **_p(
            "s",
            "thesis 4.3.3 models none (0: the area follows the current at once); "
            "recommendation 1 asks for it measured (rigctl identify, CVV steps)",
            "first-order lag of the CVV spool (its area) behind the measured coil current",
            0.0,
            0.5,
            minimum_inclusive=True,
        ),
    )

    # --- SV10-24 switching delay (eq. 4.18) ----------------------------------------------------
    sv10_delay_c2_s_MPa2: float = _field(
        0.4212e-3,
        **_p(
            "s/MPa2",
            "thesis eq. 4.18 (ms and MPa, see model.valves)",
            "SV10 delay, quadratic term",
            0.0,
            minimum_inclusive=True,
            plausible=_PLAUSIBLE_SV10_C2_S_MPA2,
        ),
    )
    sv10_delay_c1_s_MPa: float = _field(
        0.2038e-3,
        **_p(
            "s/MPa",
            "thesis eq. 4.18 (ms and MPa, see model.valves)",
            "SV10 delay, linear term",
            0.0,
            minimum_inclusive=True,
            plausible=_PLAUSIBLE_SV10_C1_S_MPA,
        ),
    )
    sv10_delay_c0_s: float = _field(
        41.908e-3,
        **_p(
            "s",
            "thesis eq. 4.18: 41.908 ms at zero pressure drop",
            "SV10 delay at zero pressure drop",
            0.0,
            minimum_inclusive=True,
            plausible=_PLAUSIBLE_SV10_C0_S,
        ),
    )

    # --- friction look-up (fig. 4.11) -----------------------------------------------------------
    friction_static_compression_N: float = _field(
        100.0,
        **_p(
            "N",
            "thesis 4.2, fig. 4.11: static peak about 100 N",
            "friction peak, compression",
            0.0,
            minimum_inclusive=True,
            plausible=_PLAUSIBLE_FRICTION_N,
        ),
    )
    friction_static_rebound_N: float = _field(
        150.0,
        **_p(
            "N",
            "thesis 4.2, fig. 4.11: static peak about 150 N",
            "friction peak, rebound",
            0.0,
            minimum_inclusive=True,
            plausible=_PLAUSIBLE_FRICTION_N,
        ),
    )
    friction_dynamic_compression_N: float = _field(
        30.0,
        **_p(
            "N",
            "thesis 4.2, fig. 4.11: dynamic about 30 N",
            "dynamic friction, compression",
            0.0,
            minimum_inclusive=True,
            plausible=_PLAUSIBLE_FRICTION_N,
        ),
    )
    friction_dynamic_rebound_N: float = _field(
        80.0,
        **_p(
            "N",
            "thesis 4.2, fig. 4.11: dynamic about 80 N",
            "dynamic friction, rebound",
            0.0,
            minimum_inclusive=True,
            plausible=_PLAUSIBLE_FRICTION_N,
        ),
    )
    friction_peak_velocity_m_s: float = _field(
        5e-3,
        **_p(
            "m/s",
            "assumed: read off fig. 4.11, the static peak sits within the first few mm/s",
            "velocity at which friction reaches its static peak",
            0.0,
            plausible=_PLAUSIBLE_PEAK_VELOCITY_M_S,
        ),
    )
    friction_decay_velocity_m_s: float = _field(
        0.05,
        **_p(
            "m/s",
            "assumed: read off fig. 4.11, dynamic friction is reached by about 0.05-0.1 m/s",
            "velocity scale over which friction falls from peak to dynamic value",
            0.0,
            plausible=_PLAUSIBLE_DECAY_VELOCITY_M_S,
        ),
    )

    # --- switches: each part of the model can be turned off -----------------------------------
    damping_enabled: bool = _field(
        True,
        **_p("", "thesis 4.1, eq. 4.20", "include the valve-block pressure drop (damping)"),
    )
    blowoff_basic_model: bool = _field(
        False,
        **_p(
            "",
            "thesis 4.1.1/4.1.3 (Dixon's basic valve, eq. 4.1, 4.4-4.6); default: eq. 4.21",
            "use the basic three-stage valve model instead of the prototype form eq. 4.21",
        ),
    )
    friction_enabled: bool = _field(True, **_p("", "thesis 4.2", "include the friction look-up"))
    energy_equation_enabled: bool = _field(
        True,
        **_p(
            "",
            "thesis 4.3.1, eq. 4.13",
            "gas temperature from the energy equation (else isothermal)",
        ),
    )
    oil_compressibility_enabled: bool = _field(
        True, **_p("", "thesis eq. 4.7", "include oil compressibility")
    )
    sv10_delay_enabled: bool = _field(
        True, **_p("", "thesis eq. 4.18-4.19", "model the SV10 switching delay")
    )
    cavitation_enabled: bool = _field(
        True,
        **_p(
            "",
            "assumed: not modelled in the thesis; see rigctl.model.strut",
            "hold the strut-side pressure at cavitation_pressure_Pa and track the vapour cavity",
        ),
    )

    # ------------------------------------------------------------------------------------------
    @property
    def piston_area_m2(self) -> float:
        """Piston area A_piston [m²]."""
        return math.pi / 4.0 * self.piston_diameter_m**2

    @classmethod
    def specs(cls) -> dict[str, ParamSpec]:
        """Description, unit, source and bounds of every parameter, by name."""
        return {f.name: ParamSpec(name=f.name, **f.metadata) for f in dataclasses.fields(cls)}

    def items(self) -> Iterator[tuple[str, Any, ParamSpec]]:
        """(name, value, spec) for every parameter, in declaration order."""
        specs = self.specs()
        for f in dataclasses.fields(self):
            yield f.name, getattr(self, f.name), specs[f.name]

    def replace(
        self,
        overrides: Mapping[str, Any],
        *,
        file: str | Path | None = None,
        text: str | None = None,
        plausible: bool = False,
    ) -> StrutParams:
        """A validated copy with ``overrides`` applied.

        ``file`` and ``text`` (the file's contents) only serve the error message's location.
        ``plausible``: also refuse a value outside its plausible range (``ParamSpec``), for
        values a person wrote (a parameter or rig file); values rigctl computed (a fit's
        iterate, a charge record) are held to the physical range only.
        """
        specs = self.specs()
        types = {f.name: f.type for f in dataclasses.fields(self)}
        clean: dict[str, Any] = {}
        for name, value in overrides.items():
            line = _line_of(text, name)
            if name not in specs:
                close = difflib.get_close_matches(name, specs, n=1)
                raise ParameterError(
                    "unknown model parameter",
                    file=file,
                    line=line,
                    field=name,
                    hint=f"did you mean {close[0]!r}?" if close else "see `rigctl model params`",
                )
            spec = specs[name]
            if types[name] in ("bool", bool):
                if not isinstance(value, bool):
                    raise ParameterError(
                        "must be true or false",
                        file=file,
                        line=line,
                        field=name,
                        value=value,
                        allowed="true | false",
                    )
                clean[name] = value
                continue
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ParameterError(
                    "must be a number",
                    file=file,
                    line=line,
                    field=name,
                    value=value,
                    allowed=spec.allowed(),
                )
            refused = spec.refusal(float(value))
            if refused is not None and (plausible or not spec.check(float(value))):
                problem, allowed, hint = refused
                raise ParameterError(
                    problem, file=file, line=line, field=name, value=value, allowed=allowed,
                    hint=hint,
                )  # fmt: skip
            clean[name] = float(value)
        new = dataclasses.replace(self, **clean)
        new._check_consistency(file)
        return new

    def _check_consistency(self, file: str | Path | None) -> None:
        for i in (1, 2):
            gas = getattr(self, f"acc{i}_gas_volume_m3")
            total = getattr(self, f"acc{i}_volume_m3")
            if gas >= total:
                raise ParameterError(
                    "the gas volume at charge must be smaller than the accumulator volume",
                    file=file,
                    field=f"acc{i}_gas_volume_m3",
                    value=gas,
                    allowed=f"< acc{i}_volume_m3 = {total:g} m3",
                )

    @classmethod
    def from_toml(cls, path: str | Path, base: StrutParams | None = None) -> StrutParams:
        """Defaults (or ``base``) overridden by the flat ``name = value`` table in ``path``."""
        path = Path(path)
        values, text = read_param_file(path)
        return (base or cls()).replace(values, file=path, text=text, plausible=True)


#: the table of a parameter file that states standard uncertainties of its values
STANDARD_ERROR_TABLE = "standard_error"
#: the parameters whose standard error a file may state without giving the value: the SE of
#: the nominal value, which ``rigctl identify --params`` carries into its estimates (the
#: friction look-up's shape v_p, v_d, into the friction levels). Any other SE belongs to a
#: value the same file gives: without it the value used is another's, which the SE is not of.
NOMINAL_STANDARD_ERRORS = ("friction_peak_velocity_m_s", "friction_decay_velocity_m_s")


def read_param_file(path: str | Path) -> tuple[dict[str, Any], str]:
    """The ``name = value`` table of a parameter file (unchecked) and the file's text.

    ``ParameterError`` for an unreadable file, bad TOML, a nested table, or a bad
    ``[standard_error]`` table (``read_standard_errors``; it is not among the values)."""
    path = Path(path)
    data, text = _load(path)
    _standard_errors(data, path, text)
    return _flatten(data, path, text), text


def read_standard_errors(path: str | Path) -> dict[str, float]:
    """The ``[standard_error]`` table of a parameter file: {parameter name: SE in its unit}.

    Empty when the file has none. ``ParameterError`` (file, line, field
    ``standard_error.NAME``, value, allowed range) for an unknown or switch name, a value that
    is not a number, or one that is negative or not finite."""
    path = Path(path)
    data, text = _load(path)
    return _standard_errors(data, path, text)


def _load(path: Path) -> tuple[dict[str, Any], str]:
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ParameterError(f"cannot read parameter file: {exc.strerror}", file=path) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"not valid TOML: {exc}", file=path) from None
    return data, text


def _standard_errors(data: Mapping[str, Any], path: Path, text: str) -> dict[str, float]:
    table = data.get(STANDARD_ERROR_TABLE)
    if table is None:
        return {}
    if not isinstance(table, dict):
        raise ParameterError(
            f"must be a table: [{STANDARD_ERROR_TABLE}] with `name = SE` lines",
            file=path,
            line=_line_of(text, STANDARD_ERROR_TABLE),
            field=STANDARD_ERROR_TABLE,
            value=table,
        )
    specs = StrutParams.specs()
    types = {f.name: f.type for f in dataclasses.fields(StrutParams)}
    given = _flatten(data, path, text)
    out: dict[str, float] = {}
    for name, value in table.items():
        line = _line_of(text, name, after=f"[{STANDARD_ERROR_TABLE}]")
        field = f"{STANDARD_ERROR_TABLE}.{name}"
        if name not in specs:
            close = difflib.get_close_matches(name, specs, n=1)
            raise ParameterError(
                "a standard error of an unknown model parameter",
                file=path,
                line=line,
                field=field,
                value=value,
                hint=f"did you mean {close[0]!r}?" if close else "see `rigctl model params`",
            )
        if types[name] in ("bool", bool):
            raise ParameterError(
                "a switch (true | false) has no standard error",
                file=path,
                line=line,
                field=field,
                value=value,
            )
        if name not in given and name not in NOMINAL_STANDARD_ERRORS:
            raise ParameterError(
                f"a standard error of a value the file does not give (no `{name} = ...` "
                "above the table): the value used would be the nominal one, which this SE is "
                "not of",
                file=path,
                line=line,
                field=field,
                value=value,
                hint=f"give the value it is the SE of (`{name} = VALUE` before "
                f"[{STANDARD_ERROR_TABLE}]) or remove the line; only "
                f"{' and '.join(NOMINAL_STANDARD_ERRORS)} take an SE of the nominal value "
                "(identify --params carries it into the friction levels)",
            )
        unit = f" [{specs[name].unit}]" if specs[name].unit else ""
        allowed = f"0 <= SE of {name}{unit}, finite"
        problem = ""
        if isinstance(value, bool) or not isinstance(value, int | float):
            problem = "a standard error must be a number"
        elif not (math.isfinite(value) and value >= 0):
            problem = "a standard error must be finite and not negative"
        if problem:
            raise ParameterError(
                problem, file=path, line=line, field=field, value=value, allowed=allowed
            )
        out[name] = float(value)
    return out


def _flatten(data: Mapping[str, Any], path: Path, text: str) -> dict[str, Any]:
    """Accept the flat form, or the same keys under one ``[model]`` table; the
    ``[standard_error]`` table is not a value (``read_standard_errors``)."""
    data = {k: v for k, v in data.items() if k != STANDARD_ERROR_TABLE}
    if set(data) == {"model"} and isinstance(data["model"], dict):
        data = data["model"]
    for key, value in data.items():
        if isinstance(value, dict):
            raise ParameterError(
                "parameter files are flat: `name = value` (or one [model] table)",
                file=path,
                line=_line_of(text, key),
                field=key,
            )
    return dict(data)


def _line_of(text: str | None, key: str, after: str | None = None) -> int | None:
    """1-based line on which ``key`` is assigned in TOML ``text`` (tomllib keeps no positions);
    ``after``: the first such line after the table header ``after`` (e.g. ``[standard_error]``)."""
    if not text:
        return None
    start = 0
    if after is not None:
        header = re.compile(rf"^\s*{re.escape(after)}\s*(#.*)?$", re.MULTILINE).search(text)
        if header is None:
            return None
        start = header.end()
    pattern = re.compile(rf"^\s*[\"']?{re.escape(key)}[\"']?\s*=", re.MULTILINE)
    match = pattern.search(text, start)
    return text.count("\n", 0, match.start()) + 1 if match else None


DEFAULT_PARAMS = StrutParams()

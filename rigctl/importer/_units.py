"""The unit strings an import map may name, by physical quantity, and their conversion to SI.

A source file's unit is written as the people who made the file wrote it (``mm``, ``kN``,
``bar``, ``degC``), so the table holds the usual spellings of each unit. A unit the table does
not know is an error naming the map line: a guessed conversion would silently scale a whole run.

SI value = (value in the unit) · ``factor`` + ``offset`` (the offset only for temperatures).
"""

from __future__ import annotations

from dataclasses import dataclass

#: 1 inch [m] and 1 pound-force [N] (exact by definition, NIST SP 811 appendix B)
_INCH_M = 0.0254
_LBF_N = 4.4482216152605
#: 1 psi [Pa] = 1 lbf / in²
_PSI_PA = _LBF_N / _INCH_M**2
#: standard gravity [m/s²] (kgf)
_G0 = 9.80665
#: 0 °C [K]
_ZERO_C_K = 273.15


@dataclass(frozen=True)
class Unit:
    name: str
    quantity: str
    factor: float
    offset: float = 0.0

    def to_si(self, value: float) -> float:
        return value * self.factor + self.offset


def _units(quantity: str, table: dict[str, float | tuple[float, float]]) -> dict[str, Unit]:
    out = {}
    for names, conv in table.items():
        factor, offset = conv if isinstance(conv, tuple) else (conv, 0.0)
        for name in names.split("|"):
            out[name] = Unit(name, quantity, factor, offset)
    return out


#: unit string -> Unit (quantity, factor to SI, offset to SI)
UNITS: dict[str, Unit] = {
    **_units("time", {"s|sec": 1.0, "ms": 1e-3, "us|µs|μs": 1e-6, "ns": 1e-9, "min": 60.0}),
    **_units(
        "length",
        {"m": 1.0, "mm": 1e-3, "cm": 1e-2, "um|µm|μm": 1e-6, "in|inch": _INCH_M},
    ),
    **_units("force", {"N": 1.0, "kN": 1e3, "daN": 10.0, "lbf": _LBF_N, "kgf": _G0}),
    **_units(
        "pressure",
        {
            "Pa": 1.0,
            "kPa": 1e3,
            "MPa": 1e6,
            "bar": 1e5,
            "mbar": 1e2,
            "psi": _PSI_PA,
            "N/mm2|N/mm^2|N/mm²": 1e6,
        },
    ),
    **_units("current", {"A": 1.0, "mA": 1e-3}),
    **_units(
        "temperature",
        {
            "K": 1.0,
            "degC|°C|C|deg C": (1.0, _ZERO_C_K),
            "degF|°F|F": (5.0 / 9.0, _ZERO_C_K - 32.0 * 5.0 / 9.0),
        },
    ),
}

#: the SI unit each quantity is recorded in
SI_UNIT = {
    "time": "s",
    "length": "m",
    "force": "N",
    "pressure": "Pa",
    "current": "A",
    "temperature": "K",
}


def known_units(quantity: str) -> list[str]:
    """The unit strings of ``quantity``, for an error's 'allowed'."""
    return [u.name for u in UNITS.values() if u.quantity == quantity]

"""The reference model of the strut (thesis chapter 4): pure SI functions and numba steppers.

Public API:

* :class:`StrutParams` (``params``): every parameter with its unit, source and range.
* ``damping``: :func:`cvv_area` (eq. 4.3), :func:`valve_flow` / :func:`delta_p` (eq. 4.1-4.6,
  4.21), :func:`damping_force`, :func:`blowoff_points`.
* ``friction``: :func:`friction_force` (fig. 4.11).
* ``gas``, ``nitrogen``, ``valves``: the gas spring (BWR, energy equation, flow split, SV10).
* ``strut``: :class:`StrutModel` (eq. 4.20 plus friction), :class:`StrutResult`,
  :class:`StrutState`.

Everything but the parameters is imported on first use (``rigctl.model.StrutModel``): the
compiled modules pull in numba, and importing ``rigctl.model.params`` (the rig file does) must
stay instant for ``rigctl --help``.

The model imports nothing of rigctl but ``rigctl.errors``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from rigctl._lazy import lazy_exports
from rigctl.model.params import DEFAULT_PARAMS, ParamSpec, StrutParams

if TYPE_CHECKING:
    from rigctl.model.damping import (
        BlowoffPoint,
        blowoff_points,
        cvv_area,
        damping_force,
        delta_p,
        orifice_flow,
        valve_flow,
    )
    from rigctl.model.friction import friction_force
    from rigctl.model.strut import StrutModel, StrutResult, StrutState

#: public name -> module that defines it (imported on first access)
_LAZY = {
    "BlowoffPoint": "damping",
    "blowoff_points": "damping",
    "cvv_area": "damping",
    "damping_force": "damping",
    "delta_p": "damping",
    "orifice_flow": "damping",
    "valve_flow": "damping",
    "friction_force": "friction",
    "StrutModel": "strut",
    "StrutResult": "strut",
    "StrutState": "strut",
}

__getattr__ = lazy_exports(__name__, _LAZY)


__all__ = [
    "DEFAULT_PARAMS",
    "BlowoffPoint",
    "ParamSpec",
    "StrutModel",
    "StrutParams",
    "StrutResult",
    "StrutState",
    "blowoff_points",
    "cvv_area",
    "damping_force",
    "delta_p",
    "friction_force",
    "orifice_flow",
    "valve_flow",
]

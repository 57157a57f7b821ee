"""Randomised true struts: a plausible strut drawn around a nominal one, reproducibly.

A real strut is never the nominal one: charges are set by hand at the gas-charging station, the
thermal time constant is only known to lie between Els' and Vosloo's values (thesis 4.4, recom-
mendation 2), orifices and springs have manufacturing tolerances, seal friction varies from seal
to seal. ``draw(seed, nominal)`` returns a ``StrutParams`` with each parameter of ``BANDS``
(or group of parameters, which share the factor) multiplied by an independent factor uniform in
``[1 − band, 1 + band]`` (seeded:
``numpy.random.default_rng(seed)``, one draw per band in the order of ``BANDS``), so tests can run
on many struts, not one, and ``rigctl identify`` can be checked against struts it has not seen.
A rig file asks for one with ``[sim] truth_draw_seed = N``; explicit ``[sim.truth]`` values are
applied on top of the drawn strut.

The bands (relative, ±) and why:

==================================  =====  =====================================================
parameter                           band   reason
==================================  =====  =====================================================
acc1/acc2_charge_pressure_Pa        0.03   hand charging to 6.5 MPa with a 0.25 % gauge, then
                                           temperature and the first strokes (±0.2 MPa)
thermal_time_constant_s             0.35   3.2 s to 6.5 s reported (thesis 4.4): about ±35 %
blowoff_parallel_area_m2            0.08   a 1.3 mm² drilling: ±0.05 mm on its ~1.3 mm diameter
blowoff_area_compression/rebound    0.10   fitted areas of the annular gap (fig. 4.10)
blowoff_preload_compression/rebound 0.10   preload set by shims (±0.05 mm on 0.5-0.6 mm)
blowoff_spring_rate_N_m             0.05   spring manufacturer's tolerance on the rate
cvv_area_c0..c3 (one factor)        0.05   a different valve of the same type (eq. 4.3 is one
                                           valve's fit to limited data, thesis fig. 4.2); one
                                           factor for all four keeps the curve's shape, so it
                                           stays monotonic over 0-1.5 A
friction_* (static and dynamic)     0.30   seal friction, 20-200 N "in the noise band" (4.2)
==================================  =====  =====================================================
"""

from __future__ import annotations

import numpy as np

from rigctl.model.params import StrutParams

#: parameter name (or names sharing one factor, comma-separated) -> relative half-width of its
#: band (see the module docstring)
BANDS: dict[str, float] = {
    "acc1_charge_pressure_Pa": 0.03,
    "acc2_charge_pressure_Pa": 0.03,
    "thermal_time_constant_s": 0.35,
    "blowoff_parallel_area_m2": 0.08,
    "blowoff_area_compression_m2": 0.10,
    "blowoff_area_rebound_m2": 0.10,
    "blowoff_preload_compression_m": 0.10,
    "blowoff_preload_rebound_m": 0.10,
    "blowoff_spring_rate_N_m": 0.05,
    "cvv_area_c3_m2_A3,cvv_area_c2_m2_A2,cvv_area_c1_m2_A,cvv_area_c0_m2": 0.05,
    "friction_static_compression_N": 0.30,
    "friction_static_rebound_N": 0.30,
    "friction_dynamic_compression_N": 0.30,
    "friction_dynamic_rebound_N": 0.30,
}


def draw(seed: int, nominal: StrutParams | None = None) -> StrutParams:
    """A true strut around ``nominal`` (default: the thesis prototype), reproducible by ``seed``.

    Each parameter of ``BANDS`` is ``nominal · (1 + band · u)`` with ``u`` uniform in [-1, 1];
    the others are the nominal ones. The same seed and nominal give the same strut.

    >>> a, b = draw(3), draw(3)
    >>> a == b, a.acc1_charge_pressure_Pa != StrutParams().acc1_charge_pressure_Pa
    (True, True)
    """
    base = nominal if nominal is not None else StrutParams()
    rng = np.random.default_rng(int(seed))
    u = rng.uniform(-1.0, 1.0, len(BANDS))
    current = {name: value for name, value, _ in base.items()}
    changes: dict[str, float] = {}
    for (group, band), ui in zip(BANDS.items(), u, strict=True):
        for name in group.split(","):
            changes[name] = float(current[name]) * (1.0 + band * float(ui))
    return base.replace(changes)


def within_bands(truth: StrutParams, nominal: StrutParams) -> dict[str, float]:
    """Each banded parameter's relative deviation from ``nominal`` (for checks and reports)."""
    t = {name: value for name, value, _ in truth.items()}
    n = {name: value for name, value, _ in nominal.items()}
    return {
        name: float(t[name]) / float(n[name]) - 1.0 for group in BANDS for name in group.split(",")
    }

"""Seal friction of the strut: the velocity look-up of thesis 4.2, fig. 4.11.

The thesis measured friction as load cell minus strut pressure times piston area, against
velocity: stick-slip gives static peaks of about 100 N in compression and 150 N in rebound at
low speed, falling to a dynamic level of about 30 N and 80 N as the velocity rises. The curve is
encoded as a closed-form look-up with the four levels and two velocity scales of the parameter
set (``friction_*``), separately for each direction::

    |F|(v) = F_s · |v| / v_p                                   |v| <= v_p
    |F|(v) = F_d + (F_s - F_d) · exp(-(|v| - v_p) / v_d)       |v| >  v_p

``F_s`` the static peak, ``F_d`` the dynamic level, ``v_p`` the velocity of the peak and ``v_d``
the decay scale (both read off fig. 4.11, see ``rigctl model params``). The force has the sign of
the velocity: it opposes the motion, so with the sign convention of rigctl (velocity and force
positive in compression) it is positive in compression.

**Zero velocity.** Coulomb-type friction jumps from -F to +F at v = 0. The look-up instead rises
linearly from zero to the static peak over ``|v| <= v_p`` (a few mm/s): the usual regularisation
of stick-slip for a velocity-driven model, which keeps the force continuous through zero (and a
numerical stepper free of chatter). A velocity look-up cannot represent sticking at rest (a force
held with zero velocity); the thesis' curve (fig. 4.11) is velocity-based in the same way. The
force is continuous at ``v_p`` as well (both branches give ``F_s``), with a kink.

Switch off with ``friction_enabled = false``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt
from numba import njit

from rigctl.model.params import StrutParams

FloatArray = npt.NDArray[np.float64]

#: packed friction parameters (index constants of the vector from friction_params)
FR_ENABLED = 0
FR_STATIC_C = 1
FR_STATIC_R = 2
FR_DYNAMIC_C = 3
FR_DYNAMIC_R = 4
FR_V_PEAK = 5
FR_V_DECAY = 6
#: 1 / FR_V_DECAY [s/m] (a multiplication in the per-sample core instead of a division)
FR_INV_DECAY = 7
FR_SIZE = 8


def friction_params(params: StrutParams) -> FloatArray:
    """Pack the friction parameters for the compiled core (indices ``FR_*``)."""
    out = np.zeros(FR_SIZE)
    out[FR_ENABLED] = 1.0 if params.friction_enabled else 0.0
    out[FR_STATIC_C] = params.friction_static_compression_N
    out[FR_STATIC_R] = params.friction_static_rebound_N
    out[FR_DYNAMIC_C] = params.friction_dynamic_compression_N
    out[FR_DYNAMIC_R] = params.friction_dynamic_rebound_N
    out[FR_V_PEAK] = params.friction_peak_velocity_m_s
    out[FR_V_DECAY] = params.friction_decay_velocity_m_s
    out[FR_INV_DECAY] = 1.0 / params.friction_decay_velocity_m_s
    return out


@njit(cache=True)
def friction_force_core(velocity: float, fp: FloatArray) -> float:
    """Friction force [N] at strut velocity [m/s] (positive in compression); see module doc."""
    if fp[FR_ENABLED] == 0.0 or velocity == 0.0:
        return 0.0
    speed = abs(velocity)
    if velocity > 0.0:
        f_s, f_d = fp[FR_STATIC_C], fp[FR_DYNAMIC_C]
    else:
        f_s, f_d = fp[FR_STATIC_R], fp[FR_DYNAMIC_R]
    v_p = fp[FR_V_PEAK]
    if speed <= v_p:
        f = f_s * speed / v_p
    else:
        f = f_d + (f_s - f_d) * math.exp(-(speed - v_p) * fp[FR_INV_DECAY])
    return f if velocity > 0.0 else -f


@njit(cache=True)
def _friction_many(v: FloatArray, fp: FloatArray) -> FloatArray:
    out = np.empty(v.size)
    for k in range(v.size):
        out[k] = friction_force_core(v[k], fp)
    return out


def friction_force(velocity_m_s: npt.ArrayLike, params: StrutParams) -> Any:
    """Seal friction force [N] at strut velocity ``velocity_m_s`` [m/s], thesis 4.2, fig. 4.11.

    Opposes the motion (positive in compression, negative in rebound), zero at rest, continuous
    everywhere. With the thesis values: 100 N at the compression peak, 150 N at the rebound peak,
    tending to 30 N and 80 N. Valid for the prototype's seals at operating pressure (the thesis
    expects friction to grow with pressure; that dependence is not modelled). Zero when
    ``params.friction_enabled`` is false.
    """
    v = np.asarray(velocity_m_s, dtype=np.float64)
    out = _friction_many(np.ascontiguousarray(v).ravel(), friction_params(params)).reshape(v.shape)
    return out[()] if out.ndim == 0 else out

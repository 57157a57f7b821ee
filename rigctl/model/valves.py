"""SV10-24 on/off valves: switching delay (eq. 4.18) and opening fraction (fig. 4.15, eq. 4.19).

Thesis section 4.3.3, after Els (2006).

Switching delay, eq. 4.18
-------------------------
``T = 0.4212 ΔP² + 0.2038 ΔP + 41.908`` with no units printed. The reading used here is
**ΔP in MPa, T in ms**: the pressure drop over the valve when it is switched, in MPa, gives
the total switching time in milliseconds. Check against the requirement that the system "must
respond within 100 ms":

* ΔP = 0: 41.908 ms (the same in any pressure unit).
* ΔP = 6.5 MPa (charge pressure against an empty line): 0.4212·6.5² + 0.2038·6.5 + 41.908
  = 61.0 ms. Read in bar (65 bar): 1.83 s; in Pa: about 2e13 ms.
* ΔP = 10 MPa: 86.1 ms. In bar: 4.3 s; with T read in seconds even at ΔP = 0: 41.9 s.
* ΔP = 11 MPa: 95.1 ms; the 100 ms limit is reached at ΔP = 11.5 MPa.

Only MPa/ms keeps the whole working range of the strut (valve pressure drops up to about
11 MPa: the charge pressure of 6.5 MPa against a compressed accumulator) within 100 ms, so it
is the intended reading. The parameters store the coefficients converted to seconds
(``sv10_delay_c2_s_MPa2`` = 0.4212e-3 s/MPa², ``sv10_delay_c1_s_MPa`` = 0.2038e-3 s/MPa,
``sv10_delay_c0_s`` = 41.908e-3 s).

Opening fraction, fig. 4.15 and eq. 4.19
----------------------------------------
Fig. 4.15 (not reproduced in the text) builds "a function" from the total delay; section 4.3.3
says the switch "happened over a particular time duration and is not immediately between 2
sampling time data points". The reading used: the valve's effective opening ``f`` ramps
**linearly** from its value at the command to the commanded end (1 open, 0 closed) over the
delay T; a new command during a ramp restarts the ramp from the current ``f`` toward the new end
with the delay of the pressure drop at that moment.

Eq. 4.19 as printed, ``P(i+1) = P(i) + frac × P(i+1)``, would roughly double the pressure in
one step; the physically meaningful reading (and the words around it: "the pressure update ...
instead of the full update") is that the accumulator gets the fraction ``frac`` of the *update*
it would get if the valve were fully open::

    P_gas(i+1) = P_gas(i) + φ · (P_oil(i+1) − P_gas(i))

so a fully open valve (φ = 1) forces equal pressures (eq. 4.17) and a closed one (φ = 0) no
flow. Applied per sample, the thesis' form would make the transition depend on the sampling
rate (twice the samples, twice the equalisation). The thesis' model ran at 1 kHz; to keep the
same behaviour at any rate, the per-sample fraction is converted so that the same share of the
imbalance is removed per millisecond: ``φ = 1 − (1 − f)^(dt / 1 ms)`` (= f at 1 kHz).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "BLEND_REFERENCE_DT_S",
    "blend_factor",
    "blend_factor_s",
    "opening_fraction",
    "switching_delay",
    "switching_delay_s",
]

#: sample period at which eq. 4.19's per-sample fraction is defined: the thesis model's 1 kHz
BLEND_REFERENCE_DT_S = 1e-3
_PA_PER_MPA = 1e6


@numba.njit(cache=True)
def switching_delay_s(delta_p_Pa: float, c2_s_MPa2: float, c1_s_MPa: float, c0_s: float) -> float:
    """SV10-24 switching delay T [s] for a pressure drop ``delta_p_Pa`` [Pa] over the valve.

    eq. 4.18 with ΔP in MPa (the magnitude is used; the sign of the drop does not matter).
    """
    dp = abs(delta_p_Pa) / _PA_PER_MPA
    return c2_s_MPa2 * dp * dp + c1_s_MPa * dp + c0_s


@numba.njit(cache=True)
def blend_factor_s(fraction: float, dt: float) -> float:
    """Per-sample blend φ of eq. 4.19 for opening fraction ``fraction`` and step ``dt`` [s].

    φ = 1 − (1 − f)^(dt / 1 ms): the thesis' f at 1 kHz, rate-independent otherwise.
    """
    if fraction >= 1.0:
        return 1.0
    if fraction <= 0.0:
        return 0.0
    return 1.0 - math.exp(dt / BLEND_REFERENCE_DT_S * math.log1p(-fraction))


def switching_delay(
    delta_p_Pa: ArrayLike,
    c2_s_MPa2: float = 0.4212e-3,
    c1_s_MPa: float = 0.2038e-3,
    c0_s: float = 41.908e-3,
) -> NDArray[np.float64]:
    """SV10-24 switching delay T [s] over the pressure drop ΔP [Pa] (eq. 4.18, MPa and ms).

    Defaults are the thesis' coefficients (``StrutParams.sv10_delay_*``).

    >>> round(float(switching_delay(0.0)) * 1e3, 3)
    41.908
    >>> round(float(switching_delay(6.5e6)) * 1e3, 1)
    61.0
    """
    dp = np.abs(np.asarray(delta_p_Pa, dtype=np.float64)) / _PA_PER_MPA
    return np.asarray(c2_s_MPa2 * dp * dp + c1_s_MPa * dp + c0_s, dtype=np.float64)


def opening_fraction(
    t_since_command_s: ArrayLike, delay_s: float, start: float = 0.0, target: float = 1.0
) -> NDArray[np.float64]:
    """Effective opening f [0..1] at ``t_since_command_s`` [s] after a switch command.

    Linear ramp (fig. 4.15 reading) from ``start`` at the command to ``target`` after
    ``delay_s`` (> 0); before the command (t < 0) the valve is at ``start``. Opening: start 0,
    target 1; closing: start 1, target 0.
    """
    t = np.asarray(t_since_command_s, dtype=np.float64)
    if not delay_s > 0.0:
        return np.where(t < 0.0, start, target).astype(np.float64)
    s = np.clip(t / delay_s, 0.0, 1.0)
    return np.asarray(start + (target - start) * s, dtype=np.float64)


def blend_factor(fraction: ArrayLike, dt: float) -> NDArray[np.float64]:
    """Vectorised :func:`blend_factor_s`: per-sample pressure-update fraction φ of eq. 4.19."""
    f = np.clip(np.asarray(fraction, dtype=np.float64), 0.0, 1.0)
    with np.errstate(divide="ignore"):
        phi = 1.0 - np.exp(dt / BLEND_REFERENCE_DT_S * np.log1p(-f))
    return np.asarray(np.where(f >= 1.0, 1.0, phi), dtype=np.float64)

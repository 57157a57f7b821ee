"""Nitrogen: the Benedict–Webb–Rubin (BWR) equation of state and the gas energy equation.

Thesis section 4.3.1, eq. 4.11–4.14, constants of Addendum B (Els & Grobbelaar 1993 for BWR,
Jacobsen & Stewart 1973 for the ideal-gas heat capacity). Everything is per kilogram: specific
volume ``v`` [m³/kg], temperature ``T`` [K], pressure ``P`` [Pa, absolute].

Equation of state (eq. 4.14)::

    P = R T / v + (B0 R T − A0 − C0 / T²) / v² + (b R T − a) / v³ + a α / v⁶
        + c (1 + γ / v²) exp(−γ / v²) / (v³ T²)

Corrections to Addendum B
-------------------------
Every constant was checked against the reference equation of state for nitrogen (Span et al.
2000, through CoolProp) over 1–30 MPa and 250–400 K, and converted to a molar basis
(M = 28.0134 g/mol) to compare with the published BWR constants for nitrogen.

* The line ``≡ 2.96625e-6 [(m³/kg)³]`` has lost its symbol: it is ``b``, the only constant not
  otherwise listed, and the only one whose size fits ``b R T / v³`` (on a molar basis
  0.0023278 L²/mol², beside Cooper & Goldfrank's 0.00198 L²/mol²). Its unit is (m³/kg)², not
  (m³/kg)³ as printed (b R T / v³ must be a pressure). The printed units of ``A0`` and ``C0``
  carry the same slip: they are (m³/kg)²·Pa and (m³/kg)²·K²·Pa.
* ``C0`` is printed as 1.0405873e-6; the exponent's sign is lost. The value is **1.0405873e6**
  (m³/kg)²·K²·Pa, i.e. 8059 atm·L²·K²/mol² on a molar basis (Cooper & Goldfrank: 5889).
  A least-squares fit of ``C0`` alone, all other constants as printed, gives 1.01e6.
* ``c`` is printed as 7.3806143e-5. Those are the digits of ``c`` on a molar basis
  (c·M³ = 0.073806 Pa·m⁹·K²/mol³ = 728.41 atm·L³·K²/mol³), printed with the exponent off by
  10³. Per kilogram **c = 7.3806143e-2 / M³ = 3357.34** (m³/kg)³·K²·Pa. Checks (with C0
  corrected): read as a per-kg value with a wrong exponent (7.3806e3) the EOS is 6.4 % off
  CoolProp at 250 K and 30 MPa; left as printed (the term vanishes) 8 %; with 3357.34 it is
  1.5 %. (With both C0 and c as printed both terms vanish: P is then 1.7 % off, but cv, whose
  real-gas part comes only from the C0 and c terms, is 9 % off instead of 2.5 %.) The thesis' own
  start-up deficit (gas mass from the ideal-gas law, eq. 4.8, at 6.5 MPa and 20 °C, "roughly
  0.7 %", DESIGN.md) comes out as 0.69 % with 3357.34, and as 0.39 % with 7380.6.
* ``a``, ``A0``, ``B0``, ``α``, ``γ`` and ``R`` are as printed (molar equivalents 0.025103
  atm·L³/mol³, 1.05367 atm·L²/mol², 0.040743 L/mol, 1.2891e-4 L³/mol³, 0.0053 L²/mol²;
  R = 8.31451 / 0.0280134 J/(kg·K)).

Accuracy achieved (asserted in ``tests/model/test_nitrogen.py``), pressure from CoolProp's
density on a 30 × 16 grid over 1–30 MPa × 250–400 K: **max |ΔP/P| = 1.52 %** (at 250 K,
30 MPa; the model under-predicts; asserted < 1.6 %), **RMS 0.37 %** (asserted < 0.4 %); in
the working range of the strut (charge 6.6 MPa absolute, up to 20 MPa, 280–350 K) 0.39 %.
cv against CoolProp's Cvmass on the same grid: max 2.36 % (asserted < 2.5 %), RMS 1.1 %.

Ideal-gas heat capacity (eq. 4.11)
----------------------------------
As printed, eq. 4.11 lacks the operator before the Planck–Einstein term; it is a sum::

    cv0 / R = N1/T³ + N2/T² + N3/T + (N4 − 1) + N5 T + N6 T² + N7 T³
              + N8 y² eʸ / (eʸ − 1)²,    y = N9 / T

Jacobsen & Stewart's polynomial is cp0/R (N4 = 3.504 ≈ 7/2 for a diatomic gas); the "(N4 − 1)"
turns it into cv0/R = cp0/R − 1, so the bracket as printed does give cv0. Checked against
CoolProp: within 0.15 % over 250–400 K.

Real-gas heat capacity (eq. 4.12)
---------------------------------
cv = cv0 + ∫_∞^v T (∂²P/∂T²)_v dv. From BWR only the C0 and c terms depend on T non-linearly::

    T ∂²P/∂T² = −6 C0 / (T³ v²) + 6 c (1 + γ/v²) exp(−γ/v²) / (T³ v³)
    cv = cv0 + (6 / T³)(C0 / v − c / γ) + (3 c / T³)(2 / γ + 1 / v²) exp(−γ / v²)

The print of eq. 4.12 has ``(2/γ − 1/v²)``: the sign of ``1/v²`` is wrong (substitute
u = 1/v²: ∫(1 + γu) e^(−γu) du gives 2(1 − e^(−γU))/γ − U e^(−γU), whose exponential part is
+(2/γ + U)). Against CoolProp's cv the corrected form is within 2.5 % (printed form: 9 %).

Energy equation (eq. 4.13, Otis & Pourmovahed 1985)
---------------------------------------------------
dT/dt = (T_s − T)/τ − (T / cv)(∂P/∂T)_v dv/dt. The printed bracket,
T R/v (1 + b/v²) + (T B0 R + 2 C0/T²)/v² − 2c/(v³T²) (1 + γ/v²) e^(−γ/v²), equals
T (∂P/∂T)_v exactly, and the signs are right: compression (dv/dt < 0) heats the gas, heat flows
to the wall (T_s) with the thermal time constant τ.

Validity: gas phase, 250–400 K and up to about 30 MPa (tested); the functions run outside it
(e.g. 200–450 K, 0.1–60 MPa) with growing error. ``specific_volume`` returns the gas root.

Scalar cores are ``@numba.njit(cache=True)`` (names ending in ``_s``) so the compiled strut
loop calls them directly; the public functions are numpy-broadcasting wrappers around compiled
array loops (they return arrays, 0-d for scalar input).
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "A0",
    "ALPHA",
    "B0",
    "C0",
    "GAMMA",
    "MOLAR_MASS_KG_MOL",
    "R_SPECIFIC",
    "C",
    "a",
    "b",
    "cv",
    "cv0",
    "dp_dT",
    "dp_dv",
    "exp_neg_s",
    "heating_coefficient_s",
    "heating_terms_s",
    "mass_for_charge",
    "pressure",
    "pressure_derivs_e_s",
    "pressure_derivs_inv_s",
    "pressure_derivs_s",
    "pressure_from_parts_s",
    "pressure_parts_inv_s",
    "specific_volume",
    "temperature_rate",
]

#: molar mass of N2 [kg/mol] (used only to document the molar-basis check of the constants)
MOLAR_MASS_KG_MOL = 0.0280134
#: specific gas constant R [J/(kg K)], Addendum B (= 8.31451 / 0.0280134)
R_SPECIFIC = 296.797

# --- BWR constants, per kilogram (Addendum B, corrected as the module docstring explains) ---
#: a [(m³/kg)³ Pa], Addendum B
a = 0.115703387
#: A0 [(m³/kg)² Pa], Addendum B
A0 = 136.0474619
#: b [(m³/kg)²], Addendum B (symbol lost in print)
b = 2.96625e-6
#: B0 [m³/kg], Addendum B
B0 = 0.001454417
#: c [(m³/kg)³ K² Pa]: printed 7.3806143e-5 is the molar-basis digits; per kg = 7.3806143e-2/M³
C = 7.3806143e-2 / MOLAR_MASS_KG_MOL**3
#: C0 [(m³/kg)² K² Pa]: printed 1.0405873e-6, exponent sign lost
C0 = 1.0405873e6
#: α [(m³/kg)³], Addendum B
ALPHA = 5.863972e-9
#: γ [(m³/kg)²], Addendum B
GAMMA = 6.7539311e-6

# --- ideal-gas heat capacity, Jacobsen & Stewart (1973), Addendum B ---
_N1 = -735.210
_N2 = 34.224
_N3 = -0.557648
_N4 = 3.5040
_N5 = -1.7339e-5
_N6 = 1.7465e-8
_N7 = -3.5689e-12
_N8 = 1.0054
_N9 = 3353.4061

#: relative pressure tolerance of ``specific_volume`` (well below the EOS's own error)
_PRESSURE_RTOL = 1e-12
#: iteration cap of the bracketed Newton solve (it converges in 3-6)
_MAX_ITER = 100


# ----------------------------------------------------------------------------------------------
# scalar cores (compiled)
# ----------------------------------------------------------------------------------------------
#: ``exp_neg_s``: exp(−x) = exp(−k/16) · exp(k/16 − x) with k the nearest sixteenth, from a
#: table of exp(−k/16) (k = 0..1024, to x = 64) and the degree-8 Taylor polynomial of exp on
#: |k/16 − x| ≤ 1/32 (remainder (1/32)⁹/9! < 1e-19, far below rounding)
_EXP_STEPS = 16.0
_EXP_X_MAX = 64.0
_EXP_TABLE = np.exp(-np.arange(int(_EXP_X_MAX * _EXP_STEPS) + 1) / _EXP_STEPS)


@numba.njit(cache=True)
def exp_neg_s(x: float) -> float:
    """exp(−x), inline: within 2 ulp of the exact value for 0 ≤ x < 64, ``math.exp`` elsewhere.

    The gas stepper's two exponentials (exp(−γ/v²), cv0's exp(−θ/T)) are on its critical path;
    a call to the C library's exp costs about as much and makes the compiled step save and
    reload every value it holds in registers around it. k/16 − x is exact (Sterbenz), so the
    error is the table's and the polynomial's rounding. Not ``inline="always"``: LLVM inlines
    it into the step anyway, and numba's own inlining of its six uses there made the model's
    first compile 25 % longer.
    """
    if 0.0 <= x < _EXP_X_MAX:
        k = int(x * _EXP_STEPS + 0.5)
        r = k * (1.0 / _EXP_STEPS) - x
        r2 = r * r
        r4 = r2 * r2
        # Σ rⁿ/n!, n = 0..8, in Estrin's scheme (short dependency chain)
        q = (
            (1.0 + r)
            + r2 * (0.5 + r * (1.0 / 6.0))
            + r4
            * (
                (1.0 / 24.0 + r * (1.0 / 120.0))
                + r2 * (1.0 / 720.0 + r * (1.0 / 5040.0))
                + r4 * (1.0 / 40320.0)
            )
        )
        return _EXP_TABLE[k] * q
    return math.exp(-x)


@numba.njit(cache=True)
def pressure_s(v: float, T: float) -> float:
    """BWR pressure P [Pa abs] at specific volume v [m³/kg] and temperature T [K], eq. 4.14."""
    v2 = v * v
    v3 = v2 * v
    e = math.exp(-GAMMA / v2)
    return (
        R_SPECIFIC * T / v
        + (B0 * R_SPECIFIC * T - A0 - C0 / (T * T)) / v2
        + (b * R_SPECIFIC * T - a) / v3
        + a * ALPHA / (v3 * v3)
        + C * (1.0 + GAMMA / v2) * e / (v3 * T * T)
    )


@numba.njit(cache=True)
def dp_dv_s(v: float, T: float) -> float:
    """(∂P/∂v)_T [Pa kg/m³] of BWR."""
    v2 = v * v
    v3 = v2 * v
    v4 = v2 * v2
    e = math.exp(-GAMMA / v2)
    g = GAMMA / v2
    # d/dv [(1 + γ/v²) e^(−γ/v²) / v³] = e (−3/v⁴ − 3γ/v⁶ + 2γ²/v⁸)
    d_exp = e * (-3.0 - 3.0 * g + 2.0 * g * g) / v4
    return (
        -R_SPECIFIC * T / v2
        - 2.0 * (B0 * R_SPECIFIC * T - A0 - C0 / (T * T)) / v3
        - 3.0 * (b * R_SPECIFIC * T - a) / v4
        - 6.0 * a * ALPHA / (v3 * v4)
        + C * d_exp / (T * T)
    )


@numba.njit(cache=True)
def pressure_derivs_s(v: float, T: float) -> tuple[float, float, float]:
    """(P [Pa abs], (∂P/∂v)_T, (∂P/∂T)_v) of BWR in one pass (one exponential, two divisions).

    The gas stepper's hot path; the same formulas as ``pressure_s``, ``dp_dv_s``, ``dp_dT_s``.
    """
    iv = 1.0 / v
    return pressure_derivs_inv_s(iv, T, 1.0 / T, math.exp(-GAMMA * (iv * iv)))


@numba.njit(cache=True)
def pressure_derivs_e_s(v: float, T: float, e: float) -> tuple[float, float, float]:
    """``pressure_derivs_s`` given its exponential e = exp(−γ/v²) (the stepper has it already)."""
    return pressure_derivs_inv_s(1.0 / v, T, 1.0 / T, e)


@numba.njit(cache=True, inline="always")
def pressure_derivs_inv_s(iv: float, T: float, iT: float, e: float) -> tuple[float, float, float]:
    """``pressure_derivs_s`` from 1/v, T, 1/T and e = exp(−γ/v²): no division (the stepper has
    the reciprocals already; a division is the slowest step of the arithmetic)."""
    k_t, k_0, k_c, k_tv, k_0v, k_cv = pressure_parts_inv_s(iv, e)
    return pressure_from_parts_s(k_t, k_0, k_c, k_tv, k_0v, k_cv, T, iT)


@numba.njit(cache=True, inline="always")
def pressure_parts_inv_s(iv: float, e: float) -> tuple[float, float, float, float, float, float]:
    """BWR's pressure as P = T·K_T(v) + K_0(v) + K_C(v)/T², exactly (eq. 4.14 regrouped by
    its temperature terms): (K_T, K_0, K_C, dK_T/dv, dK_0/dv, dK_C/dv) from 1/v and
    e = exp(−γ/v²), without a division.

    Only the volume enters, so the gas stepper evaluates these while the step's temperature is
    still being solved for; ``pressure_from_parts_s`` then needs a few multiplications.
    """
    iv2 = iv * iv
    iv3 = iv2 * iv
    iv4 = iv2 * iv2
    iv6 = iv3 * iv3
    g = GAMMA * iv2
    aa = a * ALPHA
    ce = C * (1.0 + g) * e * iv3  # c (1 + γ/v²) e^(−γ/v²) / v³
    k_t = R_SPECIFIC * (iv + B0 * iv2 + b * iv3)
    k_0 = -A0 * iv2 - a * iv3 + aa * iv6
    k_c = ce - C0 * iv2
    # d/dv of each: d(1/vⁿ)/dv = −n/vⁿ⁺¹; d[(1 + γ/v²) e^(−γ/v²) / v³]/dv = e (−3 − 3g + 2g²)/v⁴
    k_tv = -R_SPECIFIC * (iv2 + 2.0 * B0 * iv3 + 3.0 * b * iv4)
    k_0v = 2.0 * A0 * iv3 + 3.0 * a * iv4 - 6.0 * aa * iv6 * iv
    k_cv = C * e * (-3.0 - 3.0 * g + 2.0 * g * g) * iv4 + 2.0 * C0 * iv3
    return k_t, k_0, k_c, k_tv, k_0v, k_cv


@numba.njit(cache=True, inline="always")
def pressure_from_parts_s(
    k_t: float, k_0: float, k_c: float, k_tv: float, k_0v: float, k_cv: float, T: float, iT: float
) -> tuple[float, float, float]:
    """(P, (∂P/∂v)_T, (∂P/∂T)_v) at T (1/T = iT) from ``pressure_parts_inv_s``."""
    iT2 = iT * iT
    p = T * k_t + k_0 + k_c * iT2
    p_v = T * k_tv + k_0v + k_cv * iT2
    p_t = k_t - 2.0 * k_c * iT2 * iT
    return p, p_v, p_t


@numba.njit(cache=True)
def heating_coefficient_s(v: float, T: float) -> float:
    """(∂P/∂T)_v / cv [kg K/m³]: in the energy equation dT = −T (∂P/∂T)_v / cv · dv.

    One pass (two exponentials, three divisions); the same formulas as
    ``dp_dT_s`` and ``cv_s``.
    """
    return heating_terms_s(v, T)[0]


@numba.njit(cache=True)
def heating_terms_s(v: float, T: float) -> tuple[float, float, float]:
    """(``heating_coefficient_s``, γ/v², exp(−γ/v²)): the exponential for a nearby volume."""
    iv = 1.0 / v
    p_t, c_v, g, e = heating_parts_inv_s(iv, T, 1.0 / T)
    return p_t / c_v, g, e


@numba.njit(cache=True, inline="always")
def heating_parts_inv_s(iv: float, T: float, iT: float) -> tuple[float, float, float, float]:
    """(s·(∂P/∂T)_v, s·cv, γ/v², exp(−γ/v²)) from 1/v, T and 1/T, without a division.

    Both are scaled by the same factor s = (1 − e^(−y))² > 0, y = N9/T, which clears the
    denominator of cv0's Planck–Einstein term, y² eʸ/(eʸ − 1)² = y² e^(−y)/(1 − e^(−y))²
    (the same value; e^(−y) never overflows): their ratio, the heating coefficient, is the
    same, and the gas stepper needs only the ratio (it divides once for the whole step).
    """
    iv2 = iv * iv
    iv3 = iv2 * iv
    g = GAMMA * iv2
    e = exp_neg_s(g)
    iT2 = iT * iT
    iT3 = iT2 * iT
    p_t = (
        R_SPECIFIC * iv
        + (B0 * R_SPECIFIC + 2.0 * C0 * iT3) * iv2
        + b * R_SPECIFIC * iv3
        - 2.0 * C * (1.0 + g) * e * iv3 * iT3
    )
    y = _N9 * iT
    u = exp_neg_s(y)
    om = 1.0 - u
    sc = om * om
    cv_rest = (
        R_SPECIFIC
        * (_N1 * iT3 + _N2 * iT2 + _N3 * iT + (_N4 - 1.0) + T * (_N5 + T * (_N6 + T * _N7)))
        + 6.0 * iT3 * (C0 * iv - C / GAMMA)
        + 3.0 * C * iT3 * (2.0 / GAMMA + iv2) * e
    )
    return sc * p_t, sc * cv_rest + R_SPECIFIC * _N8 * y * y * u, g, e


@numba.njit(cache=True)
def dp_dT_s(v: float, T: float) -> float:
    """(∂P/∂T)_v [Pa/K] of BWR; T·dp_dT is the bracket of eq. 4.13."""
    v2 = v * v
    v3 = v2 * v
    e = math.exp(-GAMMA / v2)
    return (
        R_SPECIFIC / v
        + (B0 * R_SPECIFIC + 2.0 * C0 / (T * T * T)) / v2
        + b * R_SPECIFIC / v3
        - 2.0 * C * (1.0 + GAMMA / v2) * e / (v3 * T * T * T)
    )


@numba.njit(cache=True)
def cv0_s(T: float) -> float:
    """Ideal-gas cv0 [J/(kg K)] of eq. 4.11 (with the missing ``+`` restored)."""
    y = _N9 / T
    ey = math.exp(y)
    pe = _N8 * y * y * ey / ((ey - 1.0) * (ey - 1.0))
    poly = (
        _N1 / (T * T * T)
        + _N2 / (T * T)
        + _N3 / T
        + (_N4 - 1.0)
        + _N5 * T
        + _N6 * T * T
        + _N7 * T * T * T
    )
    return R_SPECIFIC * (poly + pe)


@numba.njit(cache=True)
def cv_s(v: float, T: float) -> float:
    """Real-gas cv [J/(kg K)] = cv0 + ∫_∞^v T (∂²P/∂T²)_v dv, eq. 4.12 corrected."""
    v2 = v * v
    T3 = T * T * T
    e = math.exp(-GAMMA / v2)
    return cv0_s(T) + 6.0 / T3 * (C0 / v - C / GAMMA) + 3.0 * C / T3 * (2.0 / GAMMA + 1.0 / v2) * e


@numba.njit(cache=True)
def temperature_rate_s(v: float, T: float, dv_dt: float, T_s: float, tau: float) -> float:
    """dT/dt [K/s] of eq. 4.13: (T_s − T)/τ − (T/cv)(∂P/∂T)_v dv/dt. τ = inf: adiabatic."""
    return (T_s - T) / tau - T / cv_s(v, T) * dp_dT_s(v, T) * dv_dt


@numba.njit(cache=True)
def specific_volume_s(p: float, T: float) -> float:
    """Gas-branch specific volume v [m³/kg] with P(v, T) = p [Pa abs]; NaN if p, T ≤ 0.

    Bracketed Newton: a bracket [lo, hi] with P(lo) > p > P(hi) is grown geometrically from the
    ideal-gas volume, then Newton steps that leave the bracket are replaced by bisection.
    """
    if not (p > 0.0 and T > 0.0):
        return math.nan
    v = R_SPECIFIC * T / p
    lo = v
    hi = v
    f = pressure_s(v, T) - p
    if f > 0.0:
        for _ in range(200):
            hi *= 1.5
            if pressure_s(hi, T) - p < 0.0:
                break
    else:
        for _ in range(200):
            lo /= 1.5
            if pressure_s(lo, T) - p > 0.0:
                break
    for _ in range(_MAX_ITER):
        f = pressure_s(v, T) - p
        if abs(f) <= _PRESSURE_RTOL * p:
            return v
        if f > 0.0:
            lo = v
        else:
            hi = v
        d = dp_dv_s(v, T)
        step_ok = d < 0.0
        vn = v - f / d if step_ok else 0.5 * (lo + hi)
        if not (lo < vn < hi):
            vn = 0.5 * (lo + hi)
        v = vn
    return v


# ----------------------------------------------------------------------------------------------
# public, numpy-broadcasting wrappers
# ----------------------------------------------------------------------------------------------
# Array loops, one per core: plain cached njit functions load in milliseconds (numba ufuncs
# built with ``vectorize`` take most of a second each, even from the cache).
@numba.njit(cache=True)
def _pressure_loop(v, T, out):  # type: ignore[no-untyped-def]
    for i in range(out.size):
        out[i] = pressure_s(v[i], T[i])


@numba.njit(cache=True)
def _dp_dv_loop(v, T, out):  # type: ignore[no-untyped-def]
    for i in range(out.size):
        out[i] = dp_dv_s(v[i], T[i])


@numba.njit(cache=True)
def _dp_dT_loop(v, T, out):  # type: ignore[no-untyped-def]
    for i in range(out.size):
        out[i] = dp_dT_s(v[i], T[i])


@numba.njit(cache=True)
def _cv_loop(v, T, out):  # type: ignore[no-untyped-def]
    for i in range(out.size):
        out[i] = cv_s(v[i], T[i])


@numba.njit(cache=True)
def _cv0_loop(T, out):  # type: ignore[no-untyped-def]
    for i in range(out.size):
        out[i] = cv0_s(T[i])


@numba.njit(cache=True)
def _specific_volume_loop(p, T, out):  # type: ignore[no-untyped-def]
    for i in range(out.size):
        out[i] = specific_volume_s(p[i], T[i])


@numba.njit(cache=True)
def _temperature_rate_loop(v, T, dv_dt, T_s, tau, out):  # type: ignore[no-untyped-def]
    for i in range(out.size):
        out[i] = temperature_rate_s(v[i], T[i], dv_dt[i], T_s[i], tau[i])


def _apply(loop: Any, *args: ArrayLike) -> NDArray[np.float64]:
    """Broadcast ``args``, run the compiled ``loop`` over them, give the broadcast shape back."""
    arrays = [np.asarray(a, dtype=np.float64) for a in args]
    shape = np.broadcast_shapes(*(a.shape for a in arrays))
    # writeable contiguous copies: numba would warn about reading broadcast views
    flat = [
        np.array(np.broadcast_to(a, shape), dtype=np.float64, order="C").ravel() for a in arrays
    ]
    out = np.empty(flat[0].size, dtype=np.float64)
    loop(*flat, out)
    return out.reshape(shape)


def pressure(v: ArrayLike, T: ArrayLike) -> NDArray[np.float64]:
    """BWR pressure P [Pa, absolute], eq. 4.14.

    v: specific volume [m³/kg] (> 0); T: temperature [K]. Broadcasts.

    >>> round(float(pressure(1 / 75.0, 293.15)) / 1e6, 2)  # 75 kg/m³ at 20 °C
    6.48
    """
    return _apply(_pressure_loop, v, T)


def dp_dv(v: ArrayLike, T: ArrayLike) -> NDArray[np.float64]:
    """Isothermal slope (∂P/∂v)_T [Pa·kg/m³] of BWR (negative in the gas phase)."""
    return _apply(_dp_dv_loop, v, T)


def dp_dT(v: ArrayLike, T: ArrayLike) -> NDArray[np.float64]:
    """(∂P/∂T)_v [Pa/K] of BWR. T·dp_dT is the bracket of eq. 4.13."""
    return _apply(_dp_dT_loop, v, T)


def cv0(T: ArrayLike) -> NDArray[np.float64]:
    """Ideal-gas specific heat cv0 [J/(kg·K)], eq. 4.11 (Jacobsen & Stewart 1973).

    T: temperature [K], valid 200–1000 K (tested 250–400 K against CoolProp, < 0.15 %).
    """
    return _apply(_cv0_loop, T)


def cv(v: ArrayLike, T: ArrayLike) -> NDArray[np.float64]:
    """Real-gas specific heat cv [J/(kg·K)] from BWR, eq. 4.12 with the corrected sign.

    v [m³/kg], T [K]; within 2.5 % of CoolProp over 1–30 MPa × 250–400 K.
    """
    return _apply(_cv_loop, v, T)


def specific_volume(p: ArrayLike, T: ArrayLike) -> NDArray[np.float64]:
    """Specific volume v [m³/kg] of the gas at absolute pressure p [Pa] and T [K] (BWR inverse).

    NaN where p ≤ 0 or T ≤ 0.
    """
    return _apply(_specific_volume_loop, p, T)


def temperature_rate(
    v: ArrayLike, T: ArrayLike, dv_dt: ArrayLike, T_s: ArrayLike, tau: ArrayLike
) -> NDArray[np.float64]:
    """Gas temperature rate dT/dt [K/s], energy equation 4.13.

    v [m³/kg], T [K], dv_dt [m³/(kg·s)] (< 0 in compression), T_s wall temperature [K],
    tau thermal time constant [s] (``np.inf`` for adiabatic).
    """
    return _apply(_temperature_rate_loop, v, T, dv_dt, T_s, tau)


def mass_for_charge(p_abs: ArrayLike, V: ArrayLike, T: ArrayLike) -> NDArray[np.float64]:
    """Gas mass m [kg] that gives absolute pressure p_abs [Pa] in volume V [m³] at T [K], by BWR.

    This replaces the ideal-gas mass of eq. 4.8, with which a BWR model would start about
    0.7 % below its own 6.5 MPa charge; with this mass ``pressure(V / m, T) == p_abs``.
    """
    return np.asarray(V, dtype=np.float64) / specific_volume(p_abs, T)

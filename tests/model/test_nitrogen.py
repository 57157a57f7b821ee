"""BWR nitrogen (rigctl.model.nitrogen) against the reference EOS (Span et al. 2000, CoolProp).

The error bounds asserted here are the ones stated in the module docstring.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rigctl.model import nitrogen as n2
from tests.helpers.coolprop import CP

FLUID = "Nitrogen"

PRESSURES = np.linspace(1e6, 30e6, 30)
TEMPERATURES = np.linspace(250.0, 400.0, 16)


@pytest.fixture(scope="module")
def grid():
    """(v, T, p) on 1-30 MPa x 250-400 K, v from CoolProp's density."""
    p, t = np.meshgrid(PRESSURES, TEMPERATURES)
    p, t = p.ravel(), t.ravel()
    rho = np.array([CP.PropsSI("D", "P", pi, "T", ti, FLUID) for pi, ti in zip(p, t, strict=True)])
    cv = np.array(
        [CP.PropsSI("Cvmass", "P", pi, "T", ti, FLUID) for pi, ti in zip(p, t, strict=True)]
    )
    return 1.0 / rho, t, p, cv


def test_pressure_matches_reference_eos(grid):
    v, t, p, _ = grid
    rel = n2.pressure(v, t) / p - 1.0
    assert np.max(np.abs(rel)) < 0.016
    assert np.sqrt(np.mean(rel**2)) < 0.004


def test_pressure_in_working_range_is_tighter(grid):
    v, t, p, _ = grid
    sel = (p <= 20e6) & (t >= 280.0) & (t <= 350.0)
    rel = n2.pressure(v[sel], t[sel]) / p[sel] - 1.0
    assert np.max(np.abs(rel)) < 0.004


def _bwr_pressure_and_cv(v, t, c, c0):
    """eq. 4.14 and eq. 4.12 (corrected sign) written out with given c and C0."""
    r, g = n2.R_SPECIFIC, n2.GAMMA
    e = np.exp(-g / v**2)
    p = (
        r * t / v
        + (n2.B0 * r * t - n2.A0 - c0 / t**2) / v**2
        + (n2.b * r * t - n2.a) / v**3
        + n2.a * n2.ALPHA / v**6
        + c * (1 + g / v**2) * e / (v**3 * t**2)
    )
    cv = n2.cv0(t) + 6 / t**3 * (c0 / v - c / g) + 3 * c / t**3 * (2 / g + 1 / v**2) * e
    return p, cv


def test_printed_addendum_b_values_are_worse(grid):
    """The corrections matter: each printed alternative is further from the reference EOS."""
    v, t, p, cv_ref = grid
    printed_c, printed_c0 = 7.3806143e-5, 1.0405873e-6

    def max_err(c, c0):
        pm, cvm = _bwr_pressure_and_cv(v, t, c, c0)
        return np.max(np.abs(pm / p - 1)), np.max(np.abs(cvm / cv_ref - 1))

    p_ok, cv_ok = max_err(n2.C, n2.C0)
    assert (p_ok, cv_ok) == (pytest.approx(0.0152, abs=5e-4), pytest.approx(0.0236, abs=1e-3))
    p_pr, cv_pr = max_err(printed_c, printed_c0)  # both as printed
    assert p_pr > 0.016 and cv_pr > 0.08
    assert max_err(printed_c, n2.C0)[0] > 0.07  # c as printed, C0 corrected
    assert max_err(7.3806143e3, n2.C0)[0] > 0.06  # c read per kg with a wrong exponent


def test_c_is_the_molar_value_converted_per_kg():
    # 728.41 atm L^3 K^2 / mol^3 (digits 7.3806143 once multiplied by 101325 Pa/atm)
    c_molar_si = 7.3806143e-2  # Pa m^9 K^2 / mol^3
    assert pytest.approx(c_molar_si / 0.0280134**3) == n2.C
    assert pytest.approx(3357.34, rel=1e-5) == n2.C


def test_cv0_is_the_ideal_gas_cv():
    for t in (250.0, 300.0, 350.0, 400.0):
        ref = CP.PropsSI("Cvmass", "T", t, "P", 10.0, FLUID)  # 10 Pa: ideal gas
        assert float(n2.cv0(t)) == pytest.approx(ref, rel=1.5e-3)
        # the Jacobsen-Stewart polynomial with N4 (not N4 - 1) is cp0: cp0 - cv0 = R
        assert CP.PropsSI("Cp0mass", "T", t, "P", 1e5, FLUID) - float(n2.cv0(t)) == (
            pytest.approx(n2.R_SPECIFIC, rel=5e-3)
        )


def test_cv_matches_reference_eos(grid):
    v, t, _, cv_ref = grid
    rel = n2.cv(v, t) / cv_ref - 1.0
    assert np.max(np.abs(rel)) < 0.025


def test_cv_is_cv0_plus_integral_of_t_d2p_dt2():
    """eq. 4.12 (corrected) against a numerical integral of T d2P/dT2 over v from infinity.

    d2P/dT2 by central differences of dp_dT (itself checked against pressure below).
    """
    from scipy.integrate import quad

    for t, v in ((280.0, 0.006), (350.0, 0.003)):
        h = 0.1

        def integrand(u: float, t: float = t, h: float = h) -> float:  # u = 1/v
            d2 = (n2.dp_dT(1.0 / u, t + h) - n2.dp_dT(1.0 / u, t - h)) / (2 * h)
            return float(t * d2) / u**2  # dv = -du/u^2; int_inf^v dv = int_0^(1/v) (-) du

        integral = -quad(integrand, 0.0, 1.0 / v, epsrel=1e-10)[0]
        assert float(n2.cv(v, t)) == pytest.approx(float(n2.cv0(t)) + integral, rel=1e-6)


def test_dp_dT_and_dp_dv_are_the_derivatives_of_pressure():
    v, t = 0.01, 310.0
    h_t, h_v = 1e-3, 1e-8
    num_t = (n2.pressure(v, t + h_t) - n2.pressure(v, t - h_t)) / (2 * h_t)
    num_v = (n2.pressure(v + h_v, t) - n2.pressure(v - h_v, t)) / (2 * h_v)
    assert float(n2.dp_dT(v, t)) == pytest.approx(float(num_t), rel=1e-7)
    assert float(n2.dp_dv(v, t)) == pytest.approx(float(num_v), rel=1e-6)


def test_energy_equation_bracket_is_t_dp_dt():
    """The printed bracket of eq. 4.13 equals T (dP/dT)_v."""
    v, t = 0.008, 300.0
    r = n2.R_SPECIFIC
    bracket = (
        t * r / v * (1 + n2.b / v**2)
        + (t * n2.B0 * r + 2 * n2.C0 / t**2) / v**2
        - 2 * n2.C / (v**3 * t**2) * (1 + n2.GAMMA / v**2) * math.exp(-n2.GAMMA / v**2)
    )
    assert bracket == pytest.approx(t * float(n2.dp_dT(v, t)), rel=1e-12)


def test_adiabatic_rate_matches_reference_isentrope():
    """With tau = inf, dT/dv from eq. 4.13 equals CoolProp's isentropic (dT/dv)_s within 3 %."""
    for p, t in ((6.6e6, 293.15), (20e6, 330.0)):
        rho = CP.PropsSI("D", "P", p, "T", t, FLUID)
        s = CP.PropsSI("Smass", "P", p, "T", t, FLUID)
        dv = 1e-4 / rho
        t_lo = CP.PropsSI("T", "Dmass", 1 / (1 / rho - dv), "Smass", s, FLUID)
        t_hi = CP.PropsSI("T", "Dmass", 1 / (1 / rho + dv), "Smass", s, FLUID)
        ref = (t_hi - t_lo) / (2 * dv)
        model = float(n2.temperature_rate(1 / rho, t, 1.0, t, math.inf))
        assert model == pytest.approx(ref, rel=0.03)


def test_temperature_rate_relaxes_to_wall():
    assert float(n2.temperature_rate(0.01, 300.0, 0.0, 290.0, 5.0)) == pytest.approx(-2.0)
    # compression heats
    assert float(n2.temperature_rate(0.01, 300.0, -1e-3, 300.0, 5.0)) > 0.0


@settings(max_examples=200, deadline=None)
@given(p=st.floats(1e5, 40e6), t=st.floats(240.0, 420.0))
def test_specific_volume_inverts_pressure(p: float, t: float):
    v = float(n2.specific_volume(p, t))
    assert v > 0.0
    assert float(n2.pressure(v, t)) == pytest.approx(p, rel=1e-10)


def test_specific_volume_rejects_nonphysical_input():
    assert np.isnan(n2.specific_volume(-1.0, 300.0))
    assert np.isnan(n2.specific_volume(1e6, 0.0))


def test_specific_volume_broadcasts():
    v = n2.specific_volume(np.array([1e6, 1e7]), 300.0)
    assert v.shape == (2,)
    assert v[0] > v[1]


def test_mass_for_charge_starts_at_the_charge_pressure():
    """The BWR-consistent mass reproduces the charge; eq. 4.8's ideal-gas mass starts ~0.7 % low."""
    p_abs, vol, t = 6.5e6 + 101325.0, 0.16e-3, 293.15
    m = float(n2.mass_for_charge(p_abs, vol, t))
    assert float(n2.pressure(vol / m, t)) == pytest.approx(p_abs, rel=1e-10)
    m_ideal = p_abs * vol / (n2.R_SPECIFIC * t)
    deficit = 1.0 - float(n2.pressure(vol / m_ideal, t)) / p_abs
    assert 0.006 < deficit < 0.008
    # and the real mass agrees with the reference EOS within the EOS's error at this state
    m_ref = CP.PropsSI("D", "P", p_abs, "T", t, FLUID) * vol
    assert m == pytest.approx(m_ref, rel=2e-3)


def test_fused_derivatives_agree_with_the_separate_ones():
    for v, t in ((0.013, 293.15), (0.003, 260.0), (0.02, 390.0)):
        p, p_v, p_t = n2.pressure_derivs_s(v, t)
        assert p == pytest.approx(float(n2.pressure(v, t)), rel=1e-13)
        assert p_v == pytest.approx(float(n2.dp_dv(v, t)), rel=1e-12)
        assert p_t == pytest.approx(float(n2.dp_dT(v, t)), rel=1e-12)
        g = float(n2.dp_dT(v, t) / n2.cv(v, t))
        assert n2.heating_coefficient_s(v, t) == pytest.approx(g, rel=1e-12)


def test_scaled_heating_parts_keep_the_ratio_and_the_exponential():
    """The gas stepper's division-free (s·∂P/∂T, s·cv): a positive common factor s, so their
    ratio is the heating coefficient; e = exp(−γ/v²). Also far outside the working range, where
    cv0's Planck–Einstein term is large (600 K) or vanishing (120 K)."""
    for v, t in ((0.013, 293.15), (0.003, 260.0), (0.02, 390.0), (0.0005, 120.0), (0.05, 600.0)):
        pt_s, cv_s, g, e = n2.heating_parts_inv_s(1.0 / v, t, 1.0 / t)
        scale = pt_s / float(n2.dp_dT(v, t))
        assert 0.0 < scale <= 1.0
        assert cv_s / float(n2.cv(v, t)) == pytest.approx(scale, rel=1e-12)
        assert g == pytest.approx(n2.GAMMA / v**2, rel=1e-14)
        assert e == pytest.approx(math.exp(-n2.GAMMA / v**2), rel=1e-14)

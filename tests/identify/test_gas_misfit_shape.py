"""What a gas run the model cannot follow most likely differs in (``rigctl.identify._gas.
_misfit_shape``), against truths that do not come from ``rigctl.model``:

* the truth bench's thermal gas (``tests.truth.bench.thermal_gas``) is an ideal gas with
  γ = ``GAMMA_IDEAL`` = 1.4, where rigctl's is BWR nitrogen. Its refusal (``test_gas_leak``)
  now says the misfit is the gas's heating, with the exponent the run implies (the bench's
  1.4 within 0.05) against nitrogen's at the charge state. Before, it said only "a misfit of
  the model, not noise";
* the same run against a nominal gas volume 10 % below the bench's 0.21 l (``--params``) has
  two misfits at once: it is not given one cause (the heating alone would be named with an
  exponent of 1.24), the volume and the gas are among what to check;
* the isentropic exponent rigctl quotes for nitrogen is checked against the reference equation
  of state (Span, Lemmon, Jacobsen, Wagner & Yokozeki, J. Phys. Chem. Ref. Data 29, 1361, 2000:
  density and speed of sound at 293.15 K, as the NIST Chemistry WebBook tabulates them),
  κ = ρ·c²/p.
"""

from __future__ import annotations

import re

import pytest

from rigctl.identify._gas import _isentropic_exponent
from rigctl.model.params import StrutParams
from tests.truth.bench import GAMMA_IDEAL
from tests.truth.runs import get

#: Span et al. (2000) nitrogen at 293.15 K: (gauge pressure [Pa] with 101 325 Pa atmosphere,
#: density [kg/m³], speed of sound [m/s])
SPAN_2000 = ((5.0e6, 58.986, 359.28), (6.8e6, 79.716, 364.45))
P_ATM = 101_325.0
#: the truth strut's accumulator 1 gas volume at the charge position [m³] (tests/truth/strut.py)
TRUTH_ACC1_M3 = 0.21e-3


@pytest.mark.parametrize(("gauge", "rho", "c"), SPAN_2000)
def test_nitrogen_isentropic_exponent_matches_the_reference_equation_of_state(gauge, rho, c):
    params = StrutParams(
        acc1_charge_pressure_Pa=gauge, charge_temperature_K=293.15, atmospheric_pressure_Pa=P_ATM
    )
    reference = rho * c**2 / (gauge + P_ATM)  # 1.4926 at 5 MPa, 1.5342 at 6.8 MPa
    assert _isentropic_exponent(params, 1) == pytest.approx(reference, rel=5e-3)
    # and nitrogen at these pressures is far from an ideal diatomic gas' 1.4
    assert reference > GAMMA_IDEAL + 0.09


def _left_out_reason(tmp_path_factory, params=None):
    from rigctl.identify import identify

    run = get("thermal-spring-1k-model", tmp_path_factory)
    result = identify([run.path], only=("gas",), params=params)
    (group,) = [g for g in result.groups if g.group == "gas"]
    assert group.status == "refused", group.message
    (out,) = group.left_out
    return out.reason


@pytest.mark.slow
def test_an_ideal_gas_is_named_as_the_gas_heating_differently(tmp_path_factory):
    reason = _left_out_reason(tmp_path_factory)
    assert "most likely, from its shape" in reason, reason
    assert "the gas heats less on compression than the model's nitrogen" in reason, reason
    found = re.search(r"exponent of about ([\d.]+) against BWR nitrogen's ([\d.]+)", reason)
    assert found, reason
    run_kappa, model_kappa = map(float, found.groups())
    assert run_kappa == pytest.approx(GAMMA_IDEAL, abs=0.05)
    gauge, rho, c = SPAN_2000[1]  # the truth strut's 6.8 MPa charge
    assert model_kappa == pytest.approx(rho * c**2 / (gauge + P_ATM), rel=5e-3)
    r2 = float(re.search(r"R² ([\d.]+) of the residual", reason).group(1))
    assert r2 >= 0.9


@pytest.mark.slow
def test_two_misfits_at_once_are_not_given_one_cause(tmp_path_factory):
    # the ideal gas and a nominal gas volume 10 % below the bench's: the fitted charge and τ
    # take much of the volume's error, and no one shape takes most of what is left; a single
    # cause named here (the heating alone gave an exponent of 1.24 for the bench's 1.4) would
    # send the engineer to one of two errors with a wrong size
    params = tmp_path_factory.mktemp("misfit") / "volume.toml"
    params.write_text(f"acc1_gas_volume_m3 = {0.9 * TRUTH_ACC1_M3:.6g}\n")
    reason = _left_out_reason(tmp_path_factory, params)
    assert "more than one of the misfits weighed" in reason, reason
    assert "most likely" not in reason and "exponent of about" not in reason, reason
    assert "acc1_gas_volume_m3 = 0.189 l" in reason and "that the gas is nitrogen" in reason

"""``rigctl identify``'s gas group on the truth bench's thermal gas (``tests.truth.bench.
thermal_gas``: accumulator 1 an ideal gas with Newtonian heat exchange, τ = 2 s; strokes at 3
and 20 mm/s with rests after each), tight and leaking 0.05 %/s (180 %/h). The truth is the
bench's law (its ``THERMAL_TAU_S``, ``LEAK_PER_S`` and the truth strut's charge), which shares
no code with ``rigctl.model``.

* A leaking run is no one charge pressure: it is left out before any fit, with the drift
  rate as ``rigctl analyze`` reads it at the rests (``rest.charge_drift``), and the charge and
  τ stay nominal with that reason (before: refused only for its 11x residual, and nothing
  said "leak"; an independent run without a stated noise was even written as identified).
* The tight run: rigctl's model is BWR nitrogen (real-gas heat capacities), the bench's an
  ideal gas with γ = 1.4. Fitted alone, the run gives the charge within its SE
  (6.7991 ± 0.0032 MPa for 6.8) but τ = 1.49 ± 0.04 s for the bench's 2.0 (26 % low), with a
  residual 6x the transducers' noise and systematic (lag-one autocorrelation 0.97). The honest
  outcome is the refusal that says so, not a τ whose interval misses the truth; the
  parameters the run excites are listed as nominal with that reason (before: they were not
  listed at all).
"""

from __future__ import annotations

import pytest

from tests.truth.runs import LEAK_PER_S, THERMAL_TAU_S, get

pytestmark = pytest.mark.slow

CHARGE = "acc1_charge_pressure_Pa"
TAU = "thermal_time_constant_s"


def _gas(name, tmp_path_factory):
    from rigctl.identify import identify

    run = get(name, tmp_path_factory)
    result = identify([run.path], only=("gas",))
    (group,) = [g for g in result.groups if g.group == "gas"]
    return run, group


def test_a_leaking_run_is_refused_with_its_drift_rate(tmp_path_factory):
    run, group = _gas("thermal-leak-1k-model", tmp_path_factory)
    assert group.status == "refused" and not group.estimates
    (out,) = group.left_out
    assert out.run == run.path.name and "drifts through the run" in out.reason
    assert "a leak" in out.reason and "falls" in out.reason
    rate = float(out.reason.split("charge falls ")[1].split(" %/h")[0])
    assert rate == pytest.approx(LEAK_PER_S * 100 * 3600, rel=0.25)  # 180 %/h
    reasons = {u.name: u.reason for u in group.undetermined}
    for name in (CHARGE, TAU):
        assert "the gas charge drifts" in reasons[name], reasons[name]
        assert "hardly depend" not in reasons[name]


def test_a_tight_run_the_model_cannot_follow_is_refused_for_its_residual(tmp_path_factory):
    run, group = _gas("thermal-spring-1k-model", tmp_path_factory)
    assert group.status == "refused" and not group.estimates
    (out,) = group.left_out
    assert "drifts" not in out.reason and "leak" not in out.reason  # it does not leak
    assert "far beyond the noise and systematic" in out.reason, out.reason
    alone = {n: (v, se) for n, v, se, _ in out.estimates}
    # what refusing avoids: τ alone misses the bench's τ by far more than its SE ...
    tau, tau_se = alone[TAU]
    assert abs(tau - THERMAL_TAU_S) > 5 * tau_se, alone
    # ... while the charge (gauge, at displacement 0) is the bench's within its SE
    charge, charge_se = alone[CHARGE]
    assert abs(charge - run.strut.charge_pressure_Pa) < 3 * charge_se, alone
    reasons = {u.name: u.reason for u in group.undetermined}
    for name in (CHARGE, TAU):
        assert "the model cannot follow" in reasons[name], reasons

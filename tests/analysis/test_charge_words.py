"""The charge-drift finding's words about the relaxation time fitted with the drift: a τ that
its own standard error does not separate from zero (rests that hardly relax: an accumulator
held closed the whole run) is said to be undetermined, never quoted as a negative time."""

from __future__ import annotations

from rigctl.analysis.rest import ChargeDrift, drift_findings


def _drift(tau_s: float, tau_u_s: float) -> ChargeDrift:
    return ChargeDrift(2, 1e-7, 7e-7, tau_s, tau_u_s, 5.0e6, 23, 52.0, False, "")


def test_an_undetermined_relaxation_time_is_not_quoted_as_one():
    (said,) = drift_findings([_drift(-0.0375, 0.06)])
    assert "τ fitted with it is not determined" in said.message, said.message
    assert "τ = -" not in said.message


def test_a_determined_relaxation_time_is_quoted():
    (said,) = drift_findings([_drift(4.1, 0.3)])
    assert "τ = 4.1 ± 0.3 s fitted with it" in said.message, said.message

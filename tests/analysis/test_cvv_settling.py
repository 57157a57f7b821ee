"""The CVV's settling after a current change (``rigctl.analysis.regions.cvv_settling``) against
closed-form responses written here, and where its spool lag comes from
(``rigctl.analysis.constants``).

A step ΔI through a first-order lag τ_c (the coil) is ``ΔI·(1 − e^(−t/τ_c))``; through that
and a second lag τ_v (the spool) it is ``ΔI·(1 − (τ_c·e^(−t/τ_c) − τ_v·e^(−t/τ_v))/(τ_c − τ_v))``
(two first-order lags in series, τ_c ≠ τ_v). Each is within δ of its new level from the time
its remaining error ``ΔI·(...)`` falls below δ, found here by bisection on the formula.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from rigctl.analysis.constants import resolve_constants
from rigctl.analysis.fv import current_change
from rigctl.analysis.regions import SETTLE_HOLD_S, SETTLE_MEAN_S, cvv_settling

RATE_HZ = 2000.0
T_STEP_S = 0.5
I0_A, I1_A = 0.3, 1.0
TAU_COIL_S = 0.010
TAU_SPOOL_S = 0.015
#: the band of the settling: half the 10 mA step that makes a new region
BAND_A = 0.005


def _remaining(t: float, spool: bool) -> float:
    """|I(t) − I1| [A] of the closed-form step response, t after the step."""
    dI = I1_A - I0_A
    if not spool:
        return dI * math.exp(-t / TAU_COIL_S)
    c, v = TAU_COIL_S, TAU_SPOOL_S
    return dI * (c * math.exp(-t / c) - v * math.exp(-t / v)) / (c - v)


def _settle_time(spool: bool) -> float:
    lo, hi = 0.0, 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _remaining(mid, spool) > BAND_A else (lo, mid)
    return hi


@pytest.fixture(scope="module")
def step():
    """A measured coil current: 0.3 → 1.0 A at 0.5 s through τ_c, 1 mA rms of noise."""
    t = np.arange(0.0, 1.5, 1.0 / RATE_HZ)
    after = np.maximum(t - T_STEP_S, 0.0)
    coil = np.where(t < T_STEP_S, I0_A, I1_A - (I1_A - I0_A) * np.exp(-after / TAU_COIL_S))
    return t, coil + np.random.default_rng(5).normal(0.0, 1e-3, t.size)


def _span(t: np.ndarray, mask: np.ndarray) -> tuple[float, float]:
    idx = np.nonzero(mask)[0]
    return float(t[idx[0]]), float(t[idx[-1] + 1])


@pytest.mark.parametrize("spool", [False, True])
def test_settling_ends_when_the_closed_form_is_within_the_band(step, spool):
    """The unsettled stretch starts at the step (not more than one mean's length before it:
    the mean ahead of a sample sees the step) and ends after the closed form is within 5 mA
    for good, by no more than the judged mean's length and the hold (the test's own lag);
    with a stated spool lag it ends after the two-lag response settles."""
    t, current = step
    got = cvv_settling(
        current, None, RATE_HZ, t, TAU_SPOOL_S if spool else None, "the test's statement"
    )
    start, end = _span(t, got.unsettled)
    assert T_STEP_S - SETTLE_MEAN_S - 2 / RATE_HZ <= start <= T_STEP_S
    settled = T_STEP_S + _settle_time(spool)
    assert settled <= end <= settled + SETTLE_MEAN_S + SETTLE_HOLD_S, (end, settled)
    assert got.settle_s and got.tolerance_A == pytest.approx(BAND_A)
    said = got.findings()[0].message
    if spool:
        assert "15 ms (the test's statement)" in said, said
    else:
        assert "is not in the settling" in said, said


def test_commanded_change_without_a_measured_current_is_not_known():
    t = np.arange(0.0, 1.0, 1.0 / RATE_HZ)
    commanded = np.where(t < 0.4, 0.3, 1.0)
    got = cvv_settling(np.full(t.size, np.nan), commanded, RATE_HZ, t)
    assert not got.unsettled.any()
    assert len(got.unknown) == 1
    k, text = got.unknown[0]
    assert t[k] == pytest.approx(0.4)
    assert "from 0.30 to 1.00 A" in text and "not measured" in text


def test_a_current_ramp_within_a_region_is_a_change():
    """0.30 → 1.00 A across a region (its first and last quarters average 0.39 and 0.91 A);
    1 mA of noise on a constant current is none."""
    rng = np.random.default_rng(1)
    ramp = np.linspace(0.3, 1.0, 400) + rng.normal(0.0, 1e-3, 400)
    got = current_change(ramp)
    assert got is not None
    assert got[0] == pytest.approx(0.3 + 0.7 * 49.5 / 399, abs=2e-3)
    assert got[1] == pytest.approx(1.0 - 0.7 * 49.5 / 399, abs=2e-3)
    assert current_change(0.6 + rng.normal(0.0, 1e-3, 400)) is None


def _constants(model: dict[str, str]):
    metadata = {
        "rig": {"piston_area_m2": "0.000804", "daq_rate_Hz": "2000"},
        "model_nominal": {"piston_diameter_m": "0.032", **model},
    }
    return resolve_constants(metadata, np.arange(100) * 500_000, model=False)


def test_spool_lag_only_from_a_statement():
    """The model record's ``cvv_time_constant_s`` is used, with its source; a record without
    it does not give the thesis prototype's 0 s as this valve's lag."""
    stated = _constants({"cvv_time_constant_s": "0.012"})
    assert stated.cvv_time_constant_s == pytest.approx(0.012)
    assert stated.cvv_time_constant_source == "run metadata 'model_nominal'"
    row = next(c for c in stated.table if c.name == "cvv_time_constant_s")
    assert "settling" in row.used_for
    missing = _constants({})
    assert missing.cvv_time_constant_s is None
    row = next(c for c in missing.table if c.name == "cvv_time_constant_s")
    assert row.used_for.startswith("not used") and "prototype" in row.source

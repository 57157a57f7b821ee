"""Predicted peaks against the limits: the check's logic with given peaks, and the reference
model's predictions against hand calculations."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from rigctl.procedure import (
    PlanRefused,
    Prediction,
    build_plan,
    check_plan,
    load_procedure,
    model_unavailable,
    predict,
    require_within_envelope,
)

ROOT = Path(__file__).resolve().parents[2]

TWO_STROKES = """
[defaults]
accel_m_s2 = 5
[[step]]
kind = "cycle"
label = "c"
between_mm = [0, 40]
velocity_mm_s = 100
"""


def given(plan, force_N, pressure_Pa) -> Prediction:
    n = len(plan)
    return Prediction(
        dt_s=5e-4,
        n_samples=0,
        elapsed_s=0.0,
        force_peak_N=np.asarray(force_N, dtype=float).reshape(n),
        pressure_peak_Pa=np.asarray(pressure_Pa, dtype=float).reshape(n),
        pressure_min_Pa=np.zeros(n),
    )


def test_predicted_peaks_above_the_limits_are_violations(plan_of, rig):
    plan = plan_of(TWO_STROKES)
    assert len(plan) == 2
    # limits of the default rig: 22 kN, 35 MPa
    pred = given(plan, [21e3, 23e3], [36e6, 10e6])
    found = check_plan(plan, rig, prediction=pred)
    assert [(v.segment, v.quantity, v.predicted) for v in found] == [
        (0, "pressure", True),
        (1, "force", True),
    ]
    assert found[1].value == 23e3 and found[1].limit == 22e3
    assert "predicted force 23 kN > limit 22 kN" in found[1].describe()
    assert "predicted pressure 36 MPa > limit 35 MPa" in found[0].describe()
    # at the limit is allowed
    assert check_plan(plan, rig, prediction=given(plan, [22e3, 0], [35e6, 0])) == []


def test_refusal_lists_each_segment_once(plan_of, rig):
    plan = plan_of(TWO_STROKES)
    tight = dataclasses.replace(rig, limits=dataclasses.replace(rig.limits, velocity_max_m_s=0.05))
    pred = given(plan, [30e3, 0.0], [0.0, 0.0])
    with pytest.raises(PlanRefused) as info:
        require_within_envelope(plan, tight, prediction=pred)
    lines = info.value.lines()
    assert len(lines) == 2
    assert "velocity 100 mm/s > limit 50 mm/s; predicted force 30 kN > limit 22 kN" in lines[0]
    assert info.value.exit_code != 0


# -- with the reference model ------------------------------------------------------------------
needs_model = pytest.mark.skipif(
    model_unavailable() is not None, reason=f"reference model: {model_unavailable()}"
)


@needs_model
def test_slow_compression_pressure_lies_between_isothermal_and_adiabatic(plan_of, rig):
    plan = plan_of(
        """
        [defaults]
        accel_m_s2 = 1
        dwell_s = 0
        cvv_current_A = 1.5
        accumulators = "1"
        [[step]]
        kind = "stroke"
        to_mm = 60
        velocity_mm_s = 5
        """
    )
    pred = predict(plan, rig)
    assert pred is not None
    m = rig.model
    area = m.piston_area_m2
    v0 = m.acc1_gas_volume_m3
    v1 = v0 - area * 0.060
    p0 = m.acc1_charge_pressure_Pa
    # ideal gas by hand: isothermal p0 V0/V1 = 9.31 MPa, adiabatic (gamma 1.4) 10.75 MPa
    p_iso = p0 * v0 / v1
    p_adi = p0 * (v0 / v1) ** 1.4
    assert p_iso == pytest.approx(9.31e6, rel=1e-3)
    peak = float(pred.pressure_peak_Pa[0])
    assert 0.97 * p_iso < peak < 1.02 * p_adi
    # the static force follows from the pressure on the piston (damping at 5 mm/s, 1.5 A is
    # a few newtons; friction below 150 N)
    assert float(pred.force_peak_N[0]) == pytest.approx(peak * area, abs=300.0)


@needs_model
def test_locked_stroke_is_refused_on_predicted_pressure(plan_of, rig):
    plan = plan_of(
        """
        [[step]]
        kind = "stroke"
        label = "locked"
        to_mm = 10
        velocity_mm_s = 5
        accumulators = "none"
        """
    )
    # oil only: dp = beta A x / V_oil = 1.5 GPa * 8.04e-4 m² * 10 mm / 0.3 l = 40 MPa
    m = rig.model
    dp = m.oil_bulk_modulus_Pa * m.piston_area_m2 * 0.010 / m.oil_volume_m3
    assert dp == pytest.approx(40.2e6, rel=1e-2)
    found = check_plan(plan, rig)
    assert {(v.segment, v.quantity) for v in found} >= {(0, "pressure")}
    (pressure,) = [v for v in found if v.quantity == "pressure"]
    assert pressure.predicted and pressure.value > rig.limits.pressure_max_Pa


@needs_model
def test_damping_envelope_prediction_is_within_limits(rig):
    # its speed (the 2 s target) is benchmarks/plan_speed.py's to judge, not a timed test's
    plan = build_plan(load_procedure(ROOT / "procedures" / "damping-envelope.toml"), rig)
    pred = predict(plan, rig)
    assert pred is not None
    assert pred.n_samples == math.floor(plan.duration_s * rig.daq_rate_hz + 1e-9) + 1
    assert pred.force_max_N <= rig.limits.force_max_N
    assert pred.pressure_max_Pa <= rig.limits.pressure_max_Pa
    # damping at 1 m/s with the CVV closed dominates: the peak is a compression stroke at
    # 0 A, 1 m/s (thesis fig. 4.7: the hardest curve at the highest velocity)
    worst = plan.segments[pred.force_max_segment]
    assert worst.cvv_current_A == 0.0 and worst.nominal_velocity_m_s == pytest.approx(1.0)


def test_the_prediction_in_blocks_is_the_prediction_in_one_call(plan_of, rig, monkeypatch):
    """The model is driven block by block (a Ctrl-C is seen between blocks); each block goes
    on from the last one's state, so block boundaries change no sample: an odd block length
    that cuts strokes, valve switches and reversals anywhere gives the same series."""
    import rigctl.procedure._check as check
    from rigctl.model.strut import StrutModel

    plan = build_plan(load_procedure(ROOT / "procedures" / "identify-sv10.toml"), rig)
    monkeypatch.setattr(check, "PREDICT_BLOCK_SAMPLES", 997)
    pred = predict(plan, rig, keep_series=True)
    sp = plan.setpoint(pred.dt_s)
    whole = StrutModel(rig.model).simulate(sp.t, sp.x, sp.current, sp.valve1, sp.valve2, v=sp.v)
    assert sp.t.size > 20 * 997
    np.testing.assert_array_equal(pred.series["force"], whole.force)
    np.testing.assert_array_equal(pred.series["p_strut"], whole.p_strut)
    p_max = np.maximum(whole.p_strut, np.maximum(whole.p_acc1, whole.p_acc2))
    np.testing.assert_array_equal(pred.series["p_max"], p_max)

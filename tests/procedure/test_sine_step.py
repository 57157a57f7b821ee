"""The procedure `sine` step: validation, expansion into a plan, the envelope check, the bench."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rigctl.errors import ProcedureError, RigError
from rigctl.procedure import build_plan, check_plan, load_procedure

SINE = """
[[step]]
kind = "sine"
centre_mm = 5
amplitude_mm = 20
peak_velocity_mm_s = [100, 250]
cycles = 3
settling_cycles = 2
static_hold_s = 0.5
cvv_current_A = 0.4
"""


def _error(write, text: str) -> ProcedureError:
    with pytest.raises(ProcedureError) as info:
        load_procedure(write(text))
    return info.value


def test_sine_step_expands_into_rests_approaches_and_sine_segments(load, rig):
    plan = build_plan(load(SINE), rig)
    kinds = [s.kind for s in plan.segments]
    # per point: to the centre, the static-force rest, to the rebound end, the sine
    assert kinds == ["move", "hold", "move", "sine", "move", "hold", "move", "sine"]
    for peak, seg in zip((0.1, 0.25), [s for s in plan.segments if s.kind == "sine"], strict=True):
        ts = seg.segment
        f = peak / (2 * math.pi * 0.02)
        assert ts.sine_frequency_hz == pytest.approx(f)
        assert ts.sine_cycles == 5 and seg.settling_cycles == 2
        assert seg.start_m == pytest.approx(-0.015) and ts.target_m == pytest.approx(-0.015)
        assert seg.duration_s == pytest.approx(5 / f + seg.dwell_s)
        assert ts.accel_m_s2 == pytest.approx(peak**2 / 0.02)
        rec = seg.to_record()
        assert rec["sine_centre_m"] == pytest.approx(0.005)
        assert rec["sine_peak_velocity_m_s"] == pytest.approx(peak)
        assert math.isnan(rec["nominal_velocity_m_s"])  # no constant velocity to expect
    hold = plan.segments[1]
    assert hold.target_m == pytest.approx(0.005) and hold.dwell_s == pytest.approx(0.5)


def test_sine_setpoint_is_the_sine(load, rig):
    plan = build_plan(load(SINE), rig)
    sp = plan.setpoint()
    seg = next(s for s in plan.segments if s.kind == "sine")
    f = seg.segment.sine_frequency_hz
    sel = (sp.t >= seg.t_start_s) & (sp.t < seg.t_start_s + 5 / f)
    tt = sp.t[sel] - seg.t_start_s
    np.testing.assert_allclose(
        sp.x[sel], -0.015 + 0.02 * (1 - np.cos(2 * np.pi * f * tt)), atol=1e-12
    )
    np.testing.assert_allclose(sp.v[sel], 0.1 * np.sin(2 * np.pi * f * tt), atol=1e-12)


def test_frequency_instead_of_peak_velocity(load, rig):
    text = SINE.replace(
        "peak_velocity_mm_s = [100, 250]", "frequency_Hz = { from = 1, to = 2, step = 0.5 }"
    )
    plan = build_plan(load(text), rig)
    sines = [s for s in plan.segments if s.kind == "sine"]
    assert [s.segment.sine_frequency_hz for s in sines] == pytest.approx([1.0, 1.5, 2.0])
    assert "1 Hz" in sines[0].label


@pytest.mark.parametrize(
    ("change", "words"),
    [
        (("cycles = 3\n", ""), "required key is missing"),
        (("peak_velocity_mm_s = [100, 250]\n", ""), "frequency or its peak velocity"),
        (("cycles = 3", "cycles = 3\nfrequency_Hz = 2"), "frequency or its peak velocity"),
        (("amplitude_mm = 20", "amplitude_mm = 0"), "value out of range"),
        (  # 9 m/s at 10 mm is 143 Hz
            (
                "amplitude_mm = 20\npeak_velocity_mm_s = [100, 250]",
                "amplitude_mm = 10\npeak_velocity_mm_s = 9000",
            ),
            "143.2 Hz",
        ),
        (("cycles = 3", "cycles = 3\nrepeat = 2"), "does not take 'repeat'"),
        (("settling_cycles = 2", "settling_cycles = -1"), "value out of range"),
        (("amplitude_mm = 20", "amplitude_cm = 2"), "not accepted"),
    ],
)
def test_bad_sine_steps_are_refused_with_the_line(write, change, words):
    old, new = change
    assert old in SINE
    err = _error(write, SINE.replace(old, new))
    assert words in str(err), str(err)
    assert err.line is not None and err.field is not None and err.field.startswith("step 1")


def test_envelope_check_covers_the_sine_peaks(load, rig):
    # ±90 mm about 60 mm: the top of the sine (150 mm) is past the displacement limit,
    # though its start and end (-30 mm) are not; 2 m/s at 90 mm is 44 m/s², past 30 m/s²
    text = (
        SINE.replace("centre_mm = 5", "centre_mm = 60")
        .replace("amplitude_mm = 20", "amplitude_mm = 90")
        .replace("[100, 250]", "2000")
    )
    plan = build_plan(load(text), rig)
    found = {v.quantity for v in check_plan(plan, rig, predict_peaks=False)}
    assert {"displacement", "acceleration"} <= found


def test_can_protocol_refuses_a_sine_segment(load, rig):
    from rigctl.rig.can import protocol

    plan = build_plan(load(SINE), rig)
    sine = next(s for s in plan.segments if s.kind == "sine").segment
    with pytest.raises(RigError) as err:
        protocol.encode_segment(sine)
    assert "no frame for sine motion" in str(err.value)
    assert "--backend sim" in str(err.value)
    protocol.encode_segment(plan.segments[0].segment)  # a trapezoidal move still encodes

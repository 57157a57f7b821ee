"""A stroke segment whose velocity is a staircase (three constant-speed plateaus in one
segment, nominal its top speed): the plateaus outside the phase its nominal speed, stroke and
acceleration command are said, with their speeds (``regions.plateaus_outside_phase``).

The strokes are written here from a stated motion: 50 mm/s for 15 mm, 150 mm/s for 25 mm,
400 mm/s for the rest of a 90 mm stroke, 25 m/s² between (an independent bench's staircase
plan), on the quadratic damper of ``_synth``.
"""

from __future__ import annotations

import re

import numpy as np
import pandas as pd
import pytest

from rigctl.analysis.conditioning import kinematics
from rigctl.analysis.pipeline import valve_open_states
from rigctl.analysis.regions import (
    find_regions,
    match_segments,
    measurement_mask,
    plateaus_outside_phase,
)

from . import _synth as S

STROKE_M = 0.09
ACCEL = 25.0
#: (speed [m/s], up to the distance [m] into the stroke)
STAIRS = ((0.05, 0.015), (0.15, 0.040), (0.40, STROKE_M))
BANDWIDTH_HZ = 50.0
CREEP_M_S = 0.003


def _staircase(dt: float) -> np.ndarray:
    """The speed of one staircase stroke, sample by sample (braking to stop at its end)."""
    v, x, out = 0.0, 0.0, []
    while True:
        target = next(s for s, up_to in STAIRS if x < up_to or up_to == STROKE_M)
        if v * v / (2 * ACCEL) >= STROKE_M - x:
            target = 0.0
        v = min(v + ACCEL * dt, target) if target >= v else max(v - ACCEL * dt, target)
        if target == 0.0 and v <= 0.0:
            break
        x += v * dt
        out.append(v)
    return np.asarray(out)


def _run(stairs: bool) -> tuple[pd.DataFrame, pd.DataFrame]:
    if not stairs:
        samples, segments = S.make_run([0.05, 0.2], stroke=STROKE_M, accel=ACCEL)
        return samples, segments.assign(accel_m_s2=ACCEL, stroke_m=STROKE_M)
    dt = 1.0 / S.RATE_HZ
    speed, hold = _staircase(dt), np.zeros(int(0.2 * S.RATE_HZ))
    # after each stroke the strut creeps back at 3 mm/s for 100 ms while the servo holds (as
    # the simulated bench's strokes do): settling, no plateau of the stroke
    creep = hold.copy()
    creep[: int(0.1 * S.RATE_HZ)] = -CREEP_M_S
    v = np.concatenate([hold, speed, creep, -speed, -creep])
    n = v.size
    x = -STROKE_M / 2 + np.cumsum(v) * dt
    rng = np.random.default_rng(3)
    t_ns = (np.arange(n) * 1e9 / S.RATE_HZ).astype(np.int64)
    p_acc = S.spring_pressure(0.2 * x)
    p_strut = p_acc + S.damping(v) / S.AREA_M2
    samples = pd.DataFrame(
        {
            "daq_time_ns": t_ns,
            "displacement": x + rng.normal(0, 1e-5, n),
            "force": p_strut * S.AREA_M2 + S.friction(v) + rng.normal(0, 4.0, n),
            "p_strut": p_strut + rng.normal(0, 4e3, n),
            "p_acc1_oil": np.full(n, np.nan),
            "p_acc1_gas": np.full(n, np.nan),
            "p_acc2_oil": p_acc + rng.normal(0, 4e3, n),
            "p_acc2_gas": p_acc + rng.normal(0, 4e3, n),
            "setpoint": x,
            "cvv_current": np.full(n, 0.4),
            "seq": np.arange(n, dtype=np.uint32),
            "valve1": np.ones(n, dtype=np.uint8),
            "valve2": np.ones(n, dtype=np.uint8),
            "flags": np.zeros(n, dtype=np.uint8),
            "time_s": t_ns * 1e-9,
        }
    )
    a, m = hold.size * dt, (hold.size + speed.size) * dt
    rows = [
        (0, "compression", a, m + hold.size * dt, 1.0),
        (1, "rebound", m + hold.size * dt, m + (hold.size + speed.size + hold.size) * dt, -1.0),
    ]
    segments = pd.DataFrame(
        [
            {
                "index": i,
                "kind": "stroke",
                "label": f"staircase {d}",
                "nominal_velocity_m_s": sign * 0.4,
                "cvv_current_A": 0.4,
                "accel_m_s2": ACCEL,
                "stroke_m": STROKE_M,
                "valve1": False,
                "valve2": True,
                "group": "stairs",
                "repeat": 0,
                "t_start_s": t0,
                "t_end_s": t1,
            }
            for i, d, t0, t1, sign in rows
        ]
    )
    return samples, segments


def _said(stairs: bool):
    samples, segments = _run(stairs)
    samples = valve_open_states(samples, {})[0]
    kin = kinematics(samples, S.RATE_HZ, BANDWIDTH_HZ)
    measurable = measurement_mask(samples, segments)
    regions, _ = match_segments(find_regions(samples, kin, measurable=measurable), segments)
    return regions, plateaus_outside_phase(samples, kin, segments, measurable=measurable)


def test_the_plateaus_of_a_staircase_stroke_beyond_its_commanded_phase_are_said():
    regions, findings = _said(stairs=True)
    # the commanded trapezoid at 400 mm/s ends 16 + 209 ms in: inside the 50 mm/s plateau,
    # which is the only one measured
    np.testing.assert_allclose(np.abs(regions["velocity_m_s"]), 0.05, rtol=0.01)
    (finding,) = findings
    assert finding.message.startswith("2 stroke segment(s) hold 4 constant-velocity plateau(s)")
    for segment, sign in ((0, "+"), (1, "-")):
        part = finding.message.split(f"segment {segment} ")[1].split(";")[0]
        speeds = [float(m) for m in re.findall(r"([+-][0-9.]+) mm/s for", part)]
        assert speeds == pytest.approx([float(f"{sign}150"), float(f"{sign}400")], abs=1.0)
    assert "They give no F–V point" in finding.message


def test_trapezoidal_strokes_have_no_plateau_outside_their_phase():
    regions, findings = _said(stairs=False)
    assert len(regions) == 4
    assert findings == []

"""Velocity, constant-velocity regions and force–velocity points on hand-built runs (_synth)."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rigctl.analysis.conditioning import (
    DEFAULT_VELOCITY_BANDWIDTH_HZ,
    _bandwidth,
    block_ids,
    butterworth_group_delay_s,
    condition_channels,
    design_differentiator,
    kinematics,
    smooth_derivative,
)
from rigctl.analysis.fv import _line_fit, fv_points
from rigctl.analysis.pipeline import valve_open_states
from rigctl.analysis.regions import (
    DEFAULT_SWITCH_SETTLE_S,
    find_regions,
    find_regions_two_pass,
    match_segments,
)
from rigctl.errors import AnalysisError

from . import _synth as S

VELOCITIES = [0.01, 0.05, 0.2, 0.5, 1.0]


def open_states(samples):
    """The analysis works on valve *open* states; the recording holds coil commands."""
    return valve_open_states(samples, {})[0]


@pytest.fixture(scope="module")
def run():
    samples, segments = S.make_run(VELOCITIES, stroke=0.08)
    return open_states(samples), segments


@pytest.fixture(scope="module")
def extracted(run):
    samples, segments = run
    kin = kinematics(samples, S.RATE_HZ, DEFAULT_VELOCITY_BANDWIDTH_HZ)
    regions, findings = match_segments(find_regions(samples, kin), segments)
    return kin, regions, findings


def test_differentiator_meets_its_bandwidth():
    d = design_differentiator(2000.0, 50.0)
    assert d.bandwidth_hz <= 50.0
    # one sample shorter would exceed the requested bandwidth: the window is the smallest
    assert _bandwidth(d.window - 2, d.polyorder, 2000.0) > 50.0
    # Schafer 2011: f_c/(fs/2) ~ (N+1)/(3.2 M - 4.6) for the smoothing filter; the derivative's
    # bandwidth is of the same order: M between 10 and 30 at 2 kHz and 50 Hz
    assert 21 <= d.window <= 61


def test_differentiator_rejects_impossible_bandwidth():
    with pytest.raises(AnalysisError, match="bandwidth"):
        design_differentiator(2000.0, 900.0)


def test_velocity_of_a_slow_sine_is_accurate():
    # 2 Hz, 20 mm amplitude: peak velocity 2*pi*2*0.02 = 0.2513 m/s, far inside the bandwidth
    rate = 2000.0
    d = design_differentiator(rate, 50.0)
    t = np.arange(4000) / rate
    x = 0.02 * np.sin(2 * np.pi * 2 * t)
    ids = np.zeros(t.size, dtype=np.int64)
    v = smooth_derivative(x, ids, d)
    expected = 0.02 * 2 * np.pi * 2 * np.cos(2 * np.pi * 2 * t)
    # interior: the local quadratic misses only the cubic term, (2 pi f)^2 M^2/10 relative
    half = d.window // 2
    assert np.max(np.abs(v - expected)[half:-half]) < 1e-3 * 0.2513
    # block edges: one-sided fit, less accurate but still within 0.5 %
    assert np.max(np.abs(v - expected)) < 5e-3 * 0.2513


def test_noise_is_attenuated_not_amplified():
    # a first difference turns 10 um white noise into 10e-6*sqrt(2)*2000 = 28 mm/s of noise;
    # the differentiator's gain (sqrt(sum h^2)) must be far lower, and match the measured std
    rate = 2000.0
    d = design_differentiator(rate, 50.0)
    rng = np.random.default_rng(1)
    x = rng.normal(0, 1e-5, 200_000)
    v = smooth_derivative(x, np.zeros(x.size, dtype=np.int64), d)
    assert np.std(v) == pytest.approx(1e-5 * d.noise_gain(), rel=0.05)
    assert np.std(v) < 0.05 * 1e-5 * math.sqrt(2) * rate


@settings(max_examples=30, deadline=None)
@given(
    slope=st.floats(-1.5, 1.5),
    curvature=st.floats(-30, 30),
    offset=st.floats(-0.1, 0.1),
)
def test_velocity_exact_for_quadratic_motion(slope, curvature, offset):
    # a quadratic is fitted exactly by the order-2 local polynomial, edges included
    rate = 2000.0
    d = design_differentiator(rate, 50.0)
    t = np.arange(300) / rate
    x = offset + slope * t + 0.5 * curvature * t * t
    v = smooth_derivative(x, np.zeros(t.size, dtype=np.int64), d)
    np.testing.assert_allclose(v, slope + curvature * t, atol=1e-9)


def test_gaps_and_nan_are_not_bridged():
    rate = 2000.0
    n = 1000
    t_ns = (np.arange(n) * 1e9 / rate).astype(np.int64)
    seq = np.arange(n, dtype=np.uint32)
    x = 0.1 * t_ns * 1e-9  # 0.1 m/s
    # 20 samples lost after 400: time and counter jump, the displacement jumps by 1 mm too
    t_ns[400:] += int(20 * 1e9 / rate)
    seq[400:] += 20
    x[400:] += 0.001
    x[700:710] = np.nan
    ids = block_ids(t_ns, seq, np.isfinite(x), rate)
    assert len({*ids[:400]}) == 1 and ids[399] != ids[400]
    assert (ids[700:710] == -1).all() and ids[699] != ids[710]
    d = design_differentiator(rate, 50.0)
    v = smooth_derivative(x, ids, d)
    # each block is differentiated on its own: the 1 mm jump leaves no trace
    ok = np.isfinite(v)
    np.testing.assert_allclose(v[ok], 0.1, rtol=1e-9)
    assert np.isnan(v[700:710]).all()


def test_short_blocks_have_no_velocity():
    rate = 2000.0
    d = design_differentiator(rate, 50.0)
    x = np.linspace(0, 0.001, 100)
    ids = np.zeros(100, dtype=np.int64)
    ids[:10] = 0
    ids[10:] = 1
    v = smooth_derivative(x, ids, d)
    assert np.isnan(v[:10]).all() and np.isfinite(v[10:]).all()


def test_one_region_per_stroke_at_the_nominal_velocity(extracted, run):
    _, regions, findings = extracted
    _, segments = run
    assert not findings, findings
    assert sorted(regions["segment"]) == list(segments["index"])
    nominal = regions["nominal_velocity_m_s"].to_numpy()
    np.testing.assert_allclose(regions["velocity_m_s"], nominal, rtol=2e-3)
    assert (regions["direction"] == np.where(nominal > 0, "compression", "rebound")).all()


def test_regions_exclude_the_reversal_ramps(extracted, run):
    samples, _segments = run
    _kin, regions, _ = extracted
    # inside every region the true speed is the cruise speed: the accel ramps (30 m/s²) are out
    for r in regions.itertuples():
        v_true = np.gradient(samples["setpoint"].to_numpy()[r.start : r.stop], 1 / S.RATE_HZ)
        assert np.allclose(v_true, r.nominal_velocity_m_s, rtol=1e-6)


def test_disagreement_with_segment_markers_is_reported(run):
    samples, segments = run
    wrong = segments.copy()
    wrong.loc[4, "nominal_velocity_m_s"] = 0.25  # recorded as 0.25, driven at 0.2 m/s
    wrong = wrong.drop(index=7)  # the 0.5 m/s rebound marker lost
    kin = kinematics(samples, S.RATE_HZ, 50.0)
    regions, findings = match_segments(find_regions(samples, kin), wrong)
    text = "\n".join(f.message for f in findings)
    assert "segment 4: measured +200.0 mm/s, nominal +250.0 mm/s" in text
    assert "outside every recorded segment" in text
    assert not regions.loc[regions["segment"] == 4, "agrees"].any()


def test_segment_without_region_is_reported():
    # 1 m/s over 40 mm: 33 ms ramps leave too short a cruise for a region
    samples, segments = S.make_run([0.05, 1.0], stroke=0.035)
    samples = open_states(samples)
    kin = kinematics(samples, S.RATE_HZ, 50.0)
    _, findings = match_segments(find_regions(samples, kin), segments)
    messages = [f.message for f in findings]
    assert any(
        "segment 2 (+1000.0 mm/s" in m and "no constant-velocity region" in m for m in messages
    )


def test_fv_points_recover_the_damper(extracted, run):
    samples, _ = run
    _, regions, _ = extracted
    fv, findings = fv_points(samples, regions, S.AREA_M2, S.friction)
    true = S.damping(fv["velocity_m_s"].to_numpy())
    tol = np.maximum(0.01 * np.abs(true), 5.0)
    assert (np.abs(fv["force_pressure_N"] - true) < tol).all()
    assert (np.abs(fv["force_loadcell_N"] - true) < tol).all()
    assert (fv["force_source"] == "pressure").all()
    # the load cell minus the strut pressure force is the friction: 30 N / -80 N by construction
    expected_fr = np.where(fv["direction"] == "compression", S.FRICTION_C_N, -S.FRICTION_R_N)
    np.testing.assert_allclose(fv["friction_N"], expected_fr, atol=2.0)
    assert (fv["accumulators"] == "2").all()
    assert not findings


def test_missing_oil_side_pressure_falls_back_to_gas_side(extracted, run):
    samples, _ = run
    _, regions, _ = extracted
    s = samples.copy()
    s["p_acc2_oil"] = np.nan
    fv, findings = fv_points(s, regions, S.AREA_M2)
    assert any("p_acc2_oil missing: used p_acc2_gas" in f.message for f in findings)
    true = S.damping(fv["velocity_m_s"].to_numpy())
    assert (np.abs(fv["force_pressure_N"] - true) < np.maximum(0.01 * np.abs(true), 5.0)).all()
    assert fv["notes"].str.contains("load-cell force includes friction").all()


def test_missing_accumulator_pressures_give_no_number(extracted, run):
    samples, _ = run
    _, regions, _ = extracted
    s = samples.copy()
    s["p_acc2_oil"] = np.nan
    s["p_acc2_gas"] = np.nan
    fv, findings = fv_points(s, regions, S.AREA_M2)
    assert fv["force_pressure_N"].isna().all() and fv["force_N"].isna().all()
    assert (fv["force_source"] == "none").all()
    assert any("p_acc2_oil and p_acc2_gas missing" in f.message for f in findings)


def test_locked_strut_has_no_valve_block_force(extracted, run):
    samples, _ = run
    _, regions, _ = extracted
    s = samples.copy()
    s["valve2"] = False
    fv, _ = fv_points(s, regions, S.AREA_M2)
    assert fv["force_pressure_N"].isna().all()
    assert (fv["accumulators"] == "none").all()
    assert fv["notes"].str.contains("both valves closed").all()


def test_valve_switch_splits_and_settles_regions(run):
    samples, segments = run
    s = samples.copy()
    # switch valve 1 open in the middle of the 0.05 m/s compression stroke (segment 2)
    seg = segments.loc[segments["index"] == 2].iloc[0]
    t_switch = 0.5 * (seg.t_start_s + seg.t_end_s)
    i_switch = int(np.searchsorted(s["time_s"], t_switch))
    s.loc[i_switch:, "valve1"] = True
    kin = kinematics(s, S.RATE_HZ, 50.0)
    regions = find_regions(s, kin)
    inside = regions[(regions.t_start_s >= seg.t_start_s) & (regions.t_end_s <= seg.t_end_s)]
    assert len(inside) == 2
    after = inside.iloc[1]
    assert after.start - i_switch >= int(DEFAULT_SWITCH_SETTLE_S * S.RATE_HZ)


@settings(max_examples=25, deadline=None)
@given(
    n=st.integers(3, 400),
    slope=st.floats(-1e3, 1e3),
    noise=st.floats(0, 10),
    with_nan=st.booleans(),
)
def test_line_fit_agrees_with_least_squares(n, slope, noise, with_nan):
    # the closed-form fit must equal numpy's least-squares line (np.polyfit)
    rng = np.random.default_rng(n)
    y = 5.0 + slope * np.arange(n) + rng.normal(0, noise + 1e-9, n)
    if with_nan and n > 6:
        y[n // 2] = np.nan
    ok = np.isfinite(y)
    k = np.arange(n)[ok]
    coef = np.polyfit(k, y[ok], 1)
    resid = y[ok] - np.polyval(coef, k)
    got_slope, got_std = _line_fit(y)
    assert got_slope == pytest.approx(coef[0], rel=1e-6, abs=1e-9)
    # the closed form subtracts the line's share from the variance: its rounding is relative to
    # the signal's span, not to the (possibly tiny) residual
    span = float(np.ptp(y[ok]))
    assert got_std == pytest.approx(np.std(resid), rel=1e-5, abs=1e-6 * (span + 1.0))


def test_fast_and_per_region_paths_agree(extracted, run):
    # the prefix-sum path (clean regions) must give the numbers of the per-region path
    samples, _ = run
    _, regions, _ = extracted
    fast, _ = fv_points(samples, regions, S.AREA_M2, S.friction, 2e-13)
    slow, _ = fv_points(samples, regions, S.AREA_M2, S.friction, 2e-13, vectorised=False)
    assert len(fast) == len(slow) == len(regions)
    for col in (
        "force_pressure_N",
        "force_loadcell_N",
        "friction_N",
        "valve_velocity_m_s",
        "p_strut_fluctuation_Pa",
        "force_pressure_std_N",
        "force_loadcell_std_N",
        "displacement_mean_m",
        "p_strut_mean_Pa",
        "cvv_current_A",
    ):
        np.testing.assert_allclose(fast[col], slow[col], rtol=1e-7, atol=1e-6, err_msg=col)
    assert (fast["force_source"] == slow["force_source"]).all()


def test_slow_strokes_found_by_the_second_pass():
    # 2 mm/s with 20 um of LVDT noise: below the 50 Hz pass' noise floor (about 8 mm/s of
    # tolerance), found by the 5 Hz pass, at the right speed; the fast strokes stay main-pass
    samples, segments = S.make_run([0.002, 0.2], stroke=0.02, noise_x=2e-5)
    samples = open_states(samples)
    kin = kinematics(samples, S.RATE_HZ, 50.0)
    assert len(find_regions(samples, kin)) == 2  # the main pass alone: only 0.2 m/s
    regions, slow_kin = find_regions_two_pass(samples, kin)
    regions, findings = match_segments(regions, segments)
    assert not findings, findings
    assert slow_kin is not None and slow_kin.differentiator.window > 5 * kin.differentiator.window
    assert sorted(regions["segment"]) == [0, 1, 2, 3]
    slow = regions[regions["pass"] == "slow"]
    assert len(slow) == 2
    np.testing.assert_allclose(np.abs(slow["velocity_m_s"]), 0.002, rtol=0.02)


def test_channels_advanced_by_their_filter_delay_and_clipping_removed():
    # a 1 m/s ramp read through a 2nd-order 256 Hz Butterworth lags by sqrt(2)/(2 pi 256 Hz) =
    # 0.879 ms (hand formula for the DC group delay); after alignment it reads the true ramp
    rate = 2000.0
    n = 400
    t_ns = (np.arange(n) * 1e9 / rate).astype(np.int64)
    delay = math.sqrt(2) / (2 * math.pi * 256.0)
    assert butterworth_group_delay_s(256.0, 2) == pytest.approx(delay, rel=1e-12)
    true = 2e6 + 1e6 * np.arange(n) / rate  # Pa: from 2 MPa, rising 1 MPa/s
    samples = pd.DataFrame(
        {
            "daq_time_ns": t_ns,
            "seq": np.arange(n, dtype=np.uint32),
            "time_s": t_ns * 1e-9,
            "p_strut": 2e6 + 1e6 * (np.arange(n) / rate - delay),
        }
    )
    samples.loc[50, "p_strut"] = 0.0  # at the sensor's range end: clipped
    meta = {
        "calibration": {
            "p_strut.filter_Hz": "256",
            "p_strut.filter_order": "2",
            "p_strut.range_min": "0",
            "p_strut.range_max": "5e7",
        }
    }
    out, findings = condition_channels(samples, meta, rate)
    y = out["p_strut"].to_numpy()
    ok = np.isfinite(y)
    np.testing.assert_allclose(y[ok], true[ok], rtol=0, atol=1e-6 * 1e6)
    assert not ok[-2:].any()  # the last samples would need samples after the run
    assert np.isnan(y[48:51]).any() and out["p_strut_clipped"].sum() == 1
    text = " ".join(f.message for f in findings)
    assert "p_strut: 1 readings at the end of the sensor's range" in text
    assert "p_strut 0.88 ms" in text

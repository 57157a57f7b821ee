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
    RegionSettings,
    _find_regions_within,
    condition_ids,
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
    # the synthetic strut's oil is rigid: compliance 0, given explicitly
    fv, findings = fv_points(samples, regions, S.AREA_M2, S.friction, 0.0)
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


def test_fv_point_of_a_region_does_not_depend_on_the_other_regions(extracted, run):
    # every point is computed from its own region's samples: the same row alone and among all
    # regions, and beside a region overlapping its second half whose oil-side pressure is
    # mostly missing (that one falls back to the gas side over the shared samples, this one
    # keeps the oil side)
    samples, _ = run
    _, regions, _ = extracted
    r0 = regions.iloc[0]
    a, b = int(r0.start), int(r0.stop)
    length = b - a
    s = samples.copy()
    s.loc[b : b + length - 1, "p_acc2_oil"] = np.nan
    overlap = regions.iloc[[0]].assign(start=a + length // 2, stop=b + length)
    alone = fv_points(s, regions.iloc[[0]], S.AREA_M2, S.friction, 0.0)[0]
    together = fv_points(s, regions, S.AREA_M2, S.friction, 0.0)[0]
    beside = fv_points(
        s, pd.concat([regions.iloc[[0]], overlap], ignore_index=True), S.AREA_M2, S.friction, 0.0
    )[0]
    single = fv_points(s, overlap, S.AREA_M2, S.friction, 0.0)[0]
    cols = [c for c in alone.columns if c != "region"]
    pd.testing.assert_frame_equal(alone[cols], together[cols].iloc[[0]], check_exact=True)
    pd.testing.assert_frame_equal(alone[cols], beside[cols].iloc[[0]], check_exact=True)
    pd.testing.assert_frame_equal(
        single[cols], beside[cols].iloc[[1]].reset_index(drop=True), check_exact=True
    )
    assert "used p_acc2_gas" in str(beside["notes"].iat[1])
    assert "p_acc2" not in str(beside["notes"].iat[0])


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


def test_both_accumulators_open_through_unequal_passages_bound_the_downstream_pressure(
    extracted, run
):
    # two accumulators behind passages of conductance 4:1, each oil side off the pressure the
    # flow works against (their conductance-weighted mean, the damper-plus-passage convention of
    # one accumulator) by the passage losses: p1 = p + w2·d, p2 = p − w1·d with d = K·v, so
    # w1·p1 + w2·p2 = p and the plain mean of the two is off p by (w2 − w1)/2 · d
    samples, _ = run
    _, regions, _ = extracted
    w1, w2, k_pa_per_m_s = 0.8, 0.2, 2e5
    s = samples.copy()
    x = s["setpoint"].to_numpy()
    v = np.gradient(x, 1.0 / S.RATE_HZ)
    p = S.spring_pressure(x)
    d = k_pa_per_m_s * v
    rng = np.random.default_rng(7)
    s["valve1"] = True
    s["p_acc1_oil"] = p + w2 * d + rng.normal(0, 4e3, len(s))
    s["p_acc2_oil"] = p - w1 * d + rng.normal(0, 4e3, len(s))
    s["p_acc1_gas"] = s["p_acc2_gas"]
    fv, _ = fv_points(s, regions, S.AREA_M2, S.friction, 0.0)
    assert (fv["accumulators"] == "both").all()
    true = S.damping(fv["velocity_m_s"].to_numpy())
    err = (fv["force_N"] - true).abs()
    # the bias (up to 48 N at 1 m/s, 1.2 %) is within each point's ±, which carries the bound
    # |d|/2 · A (80 N at 1 m/s) ...
    bound = 0.5 * k_pa_per_m_s * fv["velocity_m_s"].abs() * S.AREA_M2
    np.testing.assert_allclose(fv["downstream_split_bound_N"], bound, rtol=0.02, atol=0.5)
    assert (err <= fv["force_se_N"]).all()
    # ... so a point the bound makes too uncertain says why, and a slow one stays "ok"
    limit = np.maximum(0.01 * np.abs(true), 5.0)
    wide = fv["downstream_split_bound_N"] > limit
    assert wide.any() and (~wide).any()
    assert fv.loc[wide, "status"].str.startswith("uncertain: both accumulators open").all()
    assert (fv.loc[~wide, "status"] == "ok").all()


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


def test_a_creep_after_a_stroke_is_no_slow_stroke():
    # after each 50 mm/s stroke the strut settles back 0.5 mm, 0.5·(1 − e^(−t/0.3 s)) (a servo
    # yielding to the gas force): its speed falls from 1.7 mm/s through the slow pass' plateau
    # test for a few tens of ms, shorter than that pass' window (117 ms), so the velocity of
    # such a "region" rests on samples outside it. No region there, and the two 1.2 mm/s strokes
    # of 4 s are still found at their speed
    samples, segments = S.make_run([0.0012, 0.05], stroke=0.005, dwell=0.6, noise_x=5e-6)
    samples = open_states(samples)
    t = samples["time_s"].to_numpy()
    x = samples["displacement"].to_numpy().copy()
    creeps = []
    for seg in segments[segments["nominal_velocity_m_s"].abs() > 0.01].itertuples():
        t0 = seg.t_end_s - 0.6  # the hold after the stroke
        sign = -np.sign(seg.nominal_velocity_m_s)
        x += np.where(t > t0, sign * 0.5e-3 * (1 - np.exp(-(t - t0) / 0.3)), 0.0)
        creeps.append((t0, t0 + 0.6))
    samples["displacement"] = x
    kin = kinematics(samples, S.RATE_HZ, 50.0)
    regions, slow_kin = find_regions_two_pass(samples, kin)
    assert slow_kin is not None
    for a, b in creeps:
        assert not ((regions["t_end_s"] > a) & (regions["t_start_s"] < b)).any(), regions
    slow = regions[regions["pass"] == "slow"]
    assert len(slow) == 2
    np.testing.assert_allclose(np.abs(slow["velocity_m_s"]), 0.0012, rtol=0.02)
    assert (slow["t_end_s"] - slow["t_start_s"] > 3.5).all()


def test_slow_pass_searched_on_its_part_of_the_run_finds_what_the_whole_run_gives():
    # a long run of 50 mm/s strokes with two 2 mm/s strokes among them: the slow pass has a
    # velocity on a small part of the run only, and is searched on that part alone
    # (_find_regions_within); its regions are those of find_regions over the whole run
    samples, _ = S.make_run(
        [0.05] * 150 + [0.002] + [0.05] * 50, stroke=0.02, dwell=0.05, noise_x=2e-5
    )
    samples = open_states(samples)
    kin = kinematics(samples, S.RATE_HZ, 50.0)
    regions, slow_kin = find_regions_two_pass(samples, kin)
    assert slow_kin is not None
    share = np.isfinite(slow_kin.velocity).mean()
    assert 0 < share < 0.25, share  # the part alone is searched
    cond = condition_ids(samples, None, S.RATE_HZ)
    whole = find_regions(samples, slow_kin, RegionSettings(), cond)
    part = _find_regions_within(samples, slow_kin, RegionSettings(), cond, None)
    pd.testing.assert_frame_equal(part, whole, check_exact=True)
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
    out, findings = condition_channels(
        samples, rate, filters={"p_strut": (256.0, 2)}, ranges={"p_strut": (0.0, 5e7)}
    )
    y = out["p_strut"].to_numpy()
    ok = np.isfinite(y)
    np.testing.assert_allclose(y[ok], true[ok], rtol=0, atol=1e-6 * 1e6)
    assert not ok[-2:].any()  # the last samples would need samples after the run
    assert np.isnan(y[48:51]).any() and out["p_strut_clipped"].sum() == 1
    text = " ".join(f.message for f in findings)
    assert "p_strut: 1 readings at the low end of the sensor's range (0 MPa" in text
    assert "p_strut 0.88 ms" in text


# --- only measurements, current levels, robust averages (real-bench artefacts) ---------------

META = {"rig": {"daq_rate_Hz": f"{S.RATE_HZ:g}", "piston_area_m2": f"{S.AREA_M2:.9g}"}}


def analyse(samples, segments, events=None):
    from rigctl.analysis.pipeline import AnalysisOptions, analyze_samples

    return analyze_samples(
        samples, segments, META, events=events, options=AnalysisOptions(model=False)
    )


def aborted_run():
    """Strokes at 0.05 and 0.2 m/s; in the 0.2 m/s compression a limit aborts the run and the
    actuator runs away uncontrolled: ±1.2 m/s plateaus of 60 ms with 28.6 kN on the load cell
    and the strut pressure (what a plain plateau finder would take for two F–V points)."""
    samples, segments = S.make_run([0.05, 0.2], stroke=0.06)
    seg = segments.iloc[2]
    t_abort = 0.5 * (seg.t_start_s + seg.t_end_s)
    t = samples["time_s"].to_numpy()
    after = t >= t_abort
    k0 = int(np.argmax(after))
    x = samples["displacement"].to_numpy().copy()
    v = np.zeros(len(t))
    n_run = int(0.06 * S.RATE_HZ)
    v[k0 : k0 + n_run] = 1.2
    v[k0 + n_run : k0 + 2 * n_run] = -1.2
    x[after] = x[k0] + np.cumsum(v[after]) / S.RATE_HZ
    wild = np.zeros(len(t))
    wild[k0 : k0 + 2 * n_run] = 28.6e3
    samples = samples.assign(
        displacement=x,
        force=samples["force"] + wild,
        p_strut=samples["p_strut"] + wild / S.AREA_M2,
    )
    segments = segments.iloc[:3].copy()
    segments.loc[segments.index[-1], "t_end_s"] = np.nan  # cut short
    events = pd.DataFrame(
        {
            "daq_time_ns": [round(t_abort * 1e9)],
            "t_s": [t_abort],
            "kind": ["abort"],
            "severity": ["error"],
            "message": ["run aborted: force limit exceeded"],
        }
    )
    return samples, segments, events, t_abort


@pytest.mark.parametrize("markers", [True, False])
def test_nothing_after_an_abort_is_measured(markers):
    samples, segments, events, t_abort = aborted_run()
    an = analyse(samples, segments if markers else None, events)
    fv = an.fv
    assert len(fv) >= 2
    assert (fv["t_end_s"] < t_abort).all()
    # the strut's own force at the fastest planned speed: C·v², nothing near 28.6 kN
    assert np.abs(fv["force_N"]).max() < S.C_DAMP * 0.2**2 * 1.05
    assert np.abs(fv["velocity_m_s"]).max() < 0.2 * 1.05
    texts = [f.message for f in an.findings]
    assert any("control ended (abort" in m for m in texts)
    assert any("data alone" in m for m in texts) is (not markers)


def test_positioning_moves_are_not_fv_points():
    samples, segments = S.make_run([0.05, 0.2], stroke=0.06)
    segments = segments.copy()
    segments.loc[0, "kind"] = "move"  # the first stroke becomes a positioning move
    an = analyse(samples, segments)
    assert len(an.fv) == 2 * 2 - 1
    assert (an.fv["kind"] == "stroke").all()
    first = segments.iloc[0]
    assert not ((an.fv["t_start_s"] >= first.t_start_s) & (an.fv["t_end_s"] <= first.t_end_s)).any()
    assert any("1 move" in f.message and "not measured" in f.message for f in an.findings)


def shunt_current(n, level, seed=0):
    """A measured CVV current as a shunt gives it: 1 mA rms noise, 15 mA of PWM ripple at 1.37 kHz
    (aliased by the 2 kHz DAQ to 630 Hz) and an ADC step of 2.5 mA."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / S.RATE_HZ
    raw = level + rng.normal(0, 1e-3, n) + 15e-3 * np.sin(2 * np.pi * 1370.0 * t)
    return np.round(raw / 2.5e-3) * 2.5e-3


@pytest.mark.parametrize("markers", [True, False])
def test_a_noisy_measured_current_keeps_one_region_per_stroke(markers):
    samples, segments = S.make_run(VELOCITIES, stroke=0.08)
    samples = samples.assign(cvv_current=shunt_current(len(samples), 0.6))
    an = analyse(samples, segments if markers else None)
    fv = an.fv
    assert len(fv) == 2 * len(VELOCITIES)
    # the measured mean of 0.6 A with ripple and noise: within a tenth of the ADC step
    np.testing.assert_allclose(fv["cvv_current_measured_A"], 0.6, atol=0.3e-3)
    if markers:
        assert (fv["cvv_current_A"] == 0.6).all()
        assert (fv["cvv_current_source"] == "commanded").all()
    else:
        assert (fv["cvv_current_source"] == "measured").all()


def test_a_real_current_step_without_markers_starts_a_new_region():
    samples, _ = S.make_run([0.01], stroke=0.04)
    n = len(samples)
    level = np.where(np.arange(n) < n // 4, 0.6, 0.8)  # inside the 4 s compression stroke
    current = shunt_current(n, 0.0) + level
    samples = samples.assign(cvv_current=current)
    an = analyse(samples, None)
    comp = an.fv[an.fv["direction"] == "compression"]
    assert len(comp) == 2
    np.testing.assert_allclose(sorted(comp["cvv_current_A"]), [0.6, 0.8], atol=1e-3)
    step_t = samples["time_s"].iat[n // 4]
    assert ((comp["t_end_s"] < step_t) | (comp["t_start_s"] > step_t)).all()


def test_a_tracking_error_is_reported():
    samples, segments = S.make_run([0.05, 0.2], stroke=0.06)
    samples = samples.assign(cvv_current=shunt_current(len(samples), 0.65))
    an = analyse(samples, segments)  # segments command 0.6 A
    assert (an.fv["cvv_current_A"] == 0.6).all()
    np.testing.assert_allclose(an.fv["cvv_current_measured_A"], 0.65, atol=0.5e-3)
    assert any("tracking error" in f.message for f in an.findings)
    assert an.fv["notes"].str.contains("commanded 0.600 A").all()


def test_spikes_do_not_move_a_point_and_are_counted(extracted, run):
    samples, _ = run
    _, regions, _ = extracted
    fv0, _ = fv_points(samples, regions, S.AREA_M2, S.friction, 0.0)
    r = regions.iloc[3]
    mid = (int(r.start) + int(r.stop)) // 2
    force = samples["force"].to_numpy().copy()
    p_strut = samples["p_strut"].to_numpy().copy()
    force[mid] += 4000.0  # a load-cell spike of 4 kN
    p_strut[mid + 7] += 5e6  # and a 5 MPa pressure glitch
    spiked = samples.assign(force=force, p_strut=p_strut)
    fv1, findings = fv_points(spiked, regions, S.AREA_M2, S.friction, 0.0)
    for col in ("force_pressure_N", "force_loadcell_N", "friction_N"):
        assert fv1[col].iat[3] == pytest.approx(fv0[col].iat[3], abs=2.0), col
    assert fv1["n_rejected"].iat[3] >= fv0["n_rejected"].iat[3] + 1
    assert any("rejected as outliers" in f.message for f in findings)


def test_no_region_spans_a_gap(run):
    samples, _ = run
    kin0 = kinematics(samples, S.RATE_HZ, 50.0)
    r = find_regions(samples, kin0).iloc[2]
    cut = (int(r.start) + int(r.stop)) // 2
    gappy = samples.drop(index=range(cut, cut + 5)).reset_index(drop=True)
    kin = kinematics(gappy, S.RATE_HZ, 50.0)
    regions = find_regions(gappy, kin)
    seq = gappy["seq"].to_numpy().astype(np.int64)
    for q in regions.itertuples():
        assert (np.diff(seq[q.start : q.stop]) == 1).all()


def test_standard_error_accounts_for_correlated_noise():
    from rigctl.analysis.fv import robust_mean

    # AR(1) noise as a low-pass makes it: the variance of a mean of n samples is
    # σ²/n·(1 + ρ)/(1 - ρ) for large n (von Storch & Zwiers 6.6.8)
    rng = np.random.default_rng(3)
    rho, sigma, n, reps = 0.8, 5.0, 1000, 300
    means, ses = [], []
    for _ in range(reps):
        e = rng.normal(0, sigma * math.sqrt(1 - rho**2), n)
        y = np.empty(n)
        y[0] = rng.normal(0, sigma)
        for k in range(1, n):
            y[k] = rho * y[k - 1] + e[k]
        est = robust_mean(100.0 + y)
        means.append(est.value)
        ses.append(est.se)
    expected = sigma / math.sqrt(n) * math.sqrt((1 + rho) / (1 - rho))
    assert np.std(means) == pytest.approx(expected, rel=0.15)
    assert np.mean(ses) == pytest.approx(expected, rel=0.15)
    # the plain √n would claim three times less
    assert sigma / math.sqrt(n) < 0.4 * expected


def test_a_point_on_too_few_samples_is_not_ok():
    from rigctl.analysis.fv import point_status, robust_mean

    rng = np.random.default_rng(0)
    assert point_status(robust_mean(1000.0 + rng.normal(0, 1.0, 400))) == "ok"
    assert point_status(robust_mean(1000.0 + rng.normal(0, 1.0, 8))).startswith("too few")
    assert point_status(robust_mean(100.0 + rng.normal(0, 200.0, 400))).startswith("uncertain")


def test_a_count_just_below_its_limit_prints_the_digits_that_show_it_fails():
    """An effective count of 9.6 (or 9.96) is below the 10 a point needs; rounded to "10" the
    status read "10 effective < 10". The count is printed with the decimals it takes."""
    from rigctl.analysis.characteristics import too_few_samples_status
    from rigctl.analysis.fv import MIN_EFFECTIVE_SAMPLES, RobustMean, point_status

    assert MIN_EFFECTIVE_SAMPLES == 10.0
    for n_eff, shown in ((9.6, "9.6"), (9.96, "9.96"), (3.2, "3"), (9.4, "9")):
        est = RobustMean(1000.0, 0.1, 400, 400, 0, n_eff)
        assert point_status(est) == f"too few samples ({shown} effective < 10)"
    assert too_few_samples_status(400, 9.97, 2).startswith("too few samples (9.97 effective of")
    assert too_few_samples_status(400, 2.04, 2).startswith("too few samples (2.0 effective of")


def test_stick_slip_of_a_slow_stroke_is_one_finding_and_no_slip_agrees_with_the_plan():
    """A 1 mm/s stroke whose piston sticks for 60 % of every 0.25 s and slips at 2.5 mm/s in
    between: the slips are regions at 2.5 times the stroke's speed. None of them agrees with
    the plan (off by more than half its speed), and one finding names the stick-slip instead
    of a warning per slip; the 0.2 m/s strokes of the same run agree, with no finding."""
    v_nom, period, stick = 0.001, 0.25, 0.6
    samples, segments = S.make_run([v_nom, 0.2], stroke=0.012, noise_x=1e-6)
    t = samples["time_s"].to_numpy()
    seg = segments.iloc[0]
    a, b = float(seg["t_start_s"]) + 0.2, float(seg["t_end_s"]) - 0.3
    inside = (t >= a) & (t < b)
    # the same mean speed, in steps: still, then 1/(1 - stick) times the stroke's speed
    phase = ((t[inside] - a) / period) % 1.0
    rate = np.where(phase < stick, 0.0, v_nom / (1.0 - stick))
    x = samples["displacement"].to_numpy().copy()
    x0 = float(x[inside][0])
    x[inside] = x0 + np.cumsum(rate) / S.RATE_HZ
    samples["displacement"] = x
    samples = open_states(samples)
    kin = kinematics(samples, S.RATE_HZ, 50.0)
    regions, _ = find_regions_two_pass(samples, kin)
    regions, findings = match_segments(regions, segments)
    slips = regions[(regions["t_start_s"] >= a) & (regions["t_end_s"] <= b)]
    assert len(slips) >= 5 and (slips["segment"] == 0).all(), regions[["segment", "t_start_s"]]
    assert not slips["agrees"].any()
    np.testing.assert_allclose(slips["velocity_m_s"], v_nom / (1.0 - stick), rtol=0.2)
    said = [f.message for f in findings if "segment 0" in f.message]
    assert len(said) == 1 and "stick-slip" in said[0], said
    assert regions.loc[regions["segment"].isin([2, 3]), "agrees"].all()
    assert not [f for f in findings if "segment 2" in f.message or "segment 3" in f.message]

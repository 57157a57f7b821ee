"""The truth generator checked against its own formulas and against textbook numbers, so that
the accuracy tests built on it compare the analysis with something that is right.

Files are read back with ``rigctl.recording.load_run`` (the generator writes real MCAP files);
no analysis code is used here.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from rigctl.recording import load_run
from tests.truth import bench as B
from tests.truth import plan as P
from tests.truth import runs
from tests.truth.strut import SELECTIONS, TRUTH

# --- the strut --------------------------------------------------------------------------------


def test_piston_area_is_that_of_a_36_mm_plunger():
    assert TRUTH.area_m2 == pytest.approx(1.01788e-3, rel=1e-5)


@pytest.mark.parametrize("direction", ["compression", "rebound"])
@pytest.mark.parametrize("current", [0.0, 0.4, 0.75, 1.5])
def test_damping_is_continuous_at_the_knee_and_bends_there(direction, current):
    fk, uk = TRUTH.knee(direction, current)
    sign = math.copysign(1.0, uk)
    h = 1e-7
    below, at, above = TRUTH.fv(direction, current, np.array([uk - sign * h, uk, uk + sign * h]))
    assert at == pytest.approx(fk, rel=1e-12)
    assert below == pytest.approx(fk, abs=1e-2) and above == pytest.approx(fk, abs=1e-2)
    branch = TRUTH.compression if direction == "compression" else TRUTH.rebound
    slope_below = (at - below) / h
    slope_above = (above - at) / h
    assert slope_above / slope_below == pytest.approx(branch.slope_ratio, rel=1e-3)


def test_knee_values_by_hand_at_0_A():
    # 0 A: a(I) = 1, compression c1 = 17000, c2 = 22000, F_k = 2600 N:
    # u = (-17000 + sqrt(17000² + 4·22000·2600)) / (2·22000) = 0.130800 m/s
    fk, uk = TRUTH.knee("compression", 0.0)
    assert fk == 2600.0
    assert uk == pytest.approx((-17000 + math.sqrt(17000**2 + 4 * 22000 * 2600)) / 44000, rel=1e-12)
    # rebound is linear below its knee: u_k = F_k / c1
    fk, uk = TRUTH.knee("rebound", 0.0)
    assert (fk, uk) == (pytest.approx(-2200.0), pytest.approx(-2200.0 / 17000.0))
    # 1.5 A: knee force 2600·(1 - 0.45) and bleed area 1 + 0.75 + 2.7
    assert TRUTH.knee("compression", 1.5)[0] == pytest.approx(1430.0)
    assert TRUTH.bleed_area_factor(1.5) == pytest.approx(4.45)


def test_damping_opposes_motion_and_softens_with_current():
    v = np.linspace(-0.8, 0.8, 161)
    for cur in (0.0, 0.75, 1.5):
        f = TRUTH.damping_force(v, cur)
        assert np.all(f * v >= 0)
        assert np.all(np.diff(f) > 0)  # monotonic in velocity
    hard, soft = TRUTH.damping_force(v, 0.0), TRUTH.damping_force(v, 1.5)
    assert np.all(np.abs(soft) <= np.abs(hard))


def test_friction_law():
    s = TRUTH.friction_compression
    # far above the Stribeck velocity: Coulomb plus viscous
    assert TRUTH.friction(0.5) == pytest.approx(s.coulomb_N + 8.0 * 0.5, abs=1e-9)
    # at v_S the Stribeck term has fallen to 1/e
    expected = s.coulomb_N + (s.static_N - s.coulomb_N) / math.e + 8.0 * s.stribeck_m_s
    assert TRUTH.friction(s.stribeck_m_s) == pytest.approx(expected, rel=1e-9)
    assert TRUTH.friction_static("compression") == pytest.approx(125.0, abs=0.5)
    assert TRUTH.friction_static("rebound") == pytest.approx(-170.0, abs=0.5)
    assert TRUTH.friction_dynamic("rebound") == -72.0


def test_polytropic_spring_by_hand():
    # accumulator 2 alone: the gas volume halves at x = V2 / (2 A); p_abs doubles^n
    x = TRUTH.acc2_volume_m3 / (2 * TRUTH.area_m2)
    p_abs = (6.8e6 + 101_325.0) * 2.0**1.15
    assert TRUTH.spring_pressure(x, "2") == pytest.approx(p_abs - 101_325.0, rel=1e-12)
    assert TRUTH.spring_force(0.0, "both") == pytest.approx(6.8e6 * TRUTH.area_m2, rel=1e-12)
    # the stiffer the smaller the volume
    k = {sel: TRUTH.spring_force(0.01, sel) - TRUTH.spring_force(0.0, sel) for sel in ("1", "2")}
    assert k["2"] > 3 * k["1"]


# --- the bench --------------------------------------------------------------------------------


@pytest.mark.parametrize(("order", "cutoff"), [(2, 350.0), (3, 300.0), (4, 200.0)])
def test_filter_delay_as_designed(order, cutoff):
    """A ramp through the simulated analogue filter lags by 1/(ω_c sin(π/2n)), which is also
    the sum over the Butterworth poles of Re(-1/p) (two textbook forms of one number)."""
    dt = 1 / 16_000
    t = np.arange(0, 0.2, dt)
    y = B._butterworth(t, order, cutoff, dt)
    lag = t[-1] - y[-1]
    assert lag == pytest.approx(B.butterworth_delay_s(order, cutoff), rel=1e-6)
    _, poles, _ = signal.buttap(order)
    assert lag == pytest.approx(float(np.sum((-1 / (poles * 2 * np.pi * cutoff)).real)), rel=1e-6)


def test_generated_force_and_pressures_equal_the_analytic_sum(tmp_path_factory):
    """No noise: mid-cruise, each recorded channel is the strut's formula at the actuator's
    position and velocity one filter delay earlier (to the ADC's quantisation step)."""
    run = runs.get("quiet-2k", tmp_path_factory)
    s = load_run(run.path).samples
    t = s["time_s"].to_numpy()
    area = TRUTH.area_m2
    checked = 0
    for w in run.windows():
        seg = run.plan.segments[w.segment]
        k = int(np.searchsorted(t, 0.5 * (w.t_start_s + w.t_end_s)))

        def state(channel, seg=seg, k=k):
            local = t[k] - B.butterworth_delay_s(*B.FILTERS[channel]) - B.SERVO_LAG_S
            local -= seg.t_start_s
            return seg.position(np.array([local]))[0], seg.velocity(np.array([local]))[0]

        x, v = state("force")
        force = TRUTH.spring_force(x, "1") + TRUTH.damping_force(v, 0.75) + TRUTH.friction(v)
        assert s["force"].iat[k] == pytest.approx(float(force), abs=1.5)
        x, v = state("p_strut")
        ps = TRUTH.spring_pressure(x, "1") + TRUTH.damping_force(v, 0.75) / area
        assert s["p_strut"].iat[k] == pytest.approx(float(ps), abs=800.0)
        assert s["p_acc1_oil"].iat[k] == pytest.approx(
            float(TRUTH.spring_pressure(x, "1")), abs=800
        )
        # accumulator 2 is shut off at its charge
        assert s["p_acc2_gas"].iat[k] == pytest.approx(6.8e6, abs=800.0)
        x, _ = state("displacement")
        assert s["displacement"].iat[k] == pytest.approx(x, abs=4e-6)
        checked += 1
    assert checked == 4


def test_pressure_skew_delays_the_pressures_only(tmp_path_factory):
    """``pressure_skew_s``: mid-cruise, the pressures are the formula one filter delay plus the
    skew earlier, the load cell one filter delay earlier, as without it (the quiet run's
    check, ``test_generated_force_and_pressures_equal_the_analytic_sum``); at 0.45 m/s the
    0.6 ms skew is 10 kPa of p_strut, far above the check's 800 Pa."""
    run = runs.get("quiet-2k-pressure-skew", tmp_path_factory)
    assert run.artefacts.pressure_skew_s == runs.PRESSURE_SKEW_S
    s = load_run(run.path).samples
    t = s["time_s"].to_numpy()
    area = TRUTH.area_m2
    off = []
    for w in run.windows():
        seg = run.plan.segments[w.segment]
        k = int(np.searchsorted(t, 0.5 * (w.t_start_s + w.t_end_s)))

        def state(channel, extra=0.0, seg=seg, k=k):
            local = t[k] - B.butterworth_delay_s(*B.FILTERS[channel]) - B.SERVO_LAG_S - extra
            local -= seg.t_start_s
            return seg.position(np.array([local]))[0], seg.velocity(np.array([local]))[0]

        x, v = state("force")
        force = TRUTH.spring_force(x, "1") + TRUTH.damping_force(v, 0.75) + TRUTH.friction(v)
        assert s["force"].iat[k] == pytest.approx(float(force), abs=1.5)
        x, v = state("p_strut", runs.PRESSURE_SKEW_S)
        ps = TRUTH.spring_pressure(x, "1") + TRUTH.damping_force(v, 0.75) / area
        assert s["p_strut"].iat[k] == pytest.approx(float(ps), abs=800.0)
        x, v = state("p_strut")
        unskewed = TRUTH.spring_pressure(x, "1") + TRUTH.damping_force(v, 0.75) / area
        off.append(abs(float(s["p_strut"].iat[k]) - float(unskewed)))
    assert len(off) == 4
    assert max(off) > 5e3  # the fast strokes: the skew is there


def test_file_has_the_recorded_layout(tmp_path_factory):
    run = runs.get("quiet-2k", tmp_path_factory)
    r = load_run(run.path)
    for name in ("rig", "calibration", "procedure", "conventions", "run", "recording"):
        assert name in r.metadata, name
    assert float(r.metadata["rig"]["piston_area_m2"]) == TRUTH.area_m2
    assert r.metadata["calibration"]["p_strut.filter_order"] == "4"
    assert r.metadata["recording"]["closed"] == "normally"
    assert len(r.segments) == len(run.plan.segments)
    assert set(r.segments["kind"]) == {"hold", "move", "stroke"}
    assert r.segments["completed"].all()
    np.testing.assert_allclose(
        r.segments["t_start_s"], [s.t_start_s for s in run.plan.segments], atol=1e-3
    )
    # selection "1": the segment says accumulator 1 open; the samples carry coil commands
    # (valve 1 normally open: not energised; valve 2 normally closed: not energised)
    assert r.segments["valve1"].all() and not r.segments["valve2"].any()
    assert (r.samples["valve1"] == 0).all() and (r.samples["valve2"] == 0).all()
    assert set(r.events["kind"]) >= {"state", "segment_start", "segment_end"}
    assert (r.commands["kind"] == "submit").sum() == len(run.plan.segments)
    assert len(r.gaps) == 0 and len(r.samples) == run.n_samples


def test_compression_stroke_shortens_the_strut_and_pushes_back(tmp_path_factory):
    run = runs.get("quiet-2k", tmp_path_factory)
    s = load_run(run.path).samples
    w = next(w for w in run.windows() if w.direction == "compression")
    m = (s["time_s"] > w.t_start_s) & (s["time_s"] < w.t_end_s)
    x = s.loc[m, "displacement"].to_numpy()
    assert x[-1] > x[0]  # + compression
    assert (s.loc[m, "p_strut"] > s.loc[m, "p_acc1_oil"]).all()  # flow into the accumulator


def test_measured_current_has_1_mA_noise_and_ripple_about_the_command(tmp_path_factory):
    run = runs.get("damping-2k", tmp_path_factory)
    s = load_run(run.path).samples
    for w in run.windows():
        m = ((s["time_s"] > w.t_start_s) & (s["time_s"] < w.t_end_s)).to_numpy()
        i = s.loc[m, "cvv_current"].to_numpy()
        assert abs(i.mean() - w.current_A) < 1.5e-3
        # white 1 mA plus, while driven, a 4 mA peak-to-peak triangle (rms 4/√12 mA)
        expected = math.hypot(1e-3, 4e-3 / math.sqrt(12)) if w.current_A > 0 else 1e-3
        assert i.std() == pytest.approx(expected, rel=0.35)
    levels = np.unique(np.round(s["cvv_current"].to_numpy(), 4))
    assert levels.size > 50  # not an echo of three commanded values


def test_gaps_spikes_and_their_events(tmp_path_factory):
    run = runs.get("damping-2k-spikes-gaps", tmp_path_factory)
    r = load_run(run.path)
    assert len(run.gaps) >= 1
    assert int(r.gaps["missing"].sum()) == sum(n for _, n in run.gaps)
    assert (r.events["kind"] == "gap").sum() == len(run.gaps)
    assert len(run.spikes_s) >= 10
    f = r.samples["force"].to_numpy()
    jumps = np.abs(np.diff(f))
    assert (jumps > 1500).sum() >= len(run.spikes_s)


@pytest.mark.parametrize("name", ["abort-runaway", "abort-hold"])
def test_abort_is_recorded_as_the_runner_records_it(tmp_path_factory, name):
    run = runs.get(name, tmp_path_factory)
    r = load_run(run.path)
    kinds = list(r.events["kind"])
    assert "limit" in kinds and "abort" in kinds
    lim = r.events[r.events["kind"] == "limit"].iloc[0]
    assert lim["t_s"] == pytest.approx(run.abort_s, abs=1e-6)
    assert "safe_state" in set(r.commands["kind"])
    assert not r.segments["completed"].iloc[-1]
    assert r.metadata["recording"]["closed"].startswith("run aborted")
    assert r.samples["time_s"].iloc[-1] == pytest.approx(run.safe_s + B.SETTLE_S, abs=1e-3)
    after = r.samples[r.samples["time_s"] > run.safe_s + 8 * B.COIL_TAU_S]
    assert (after["cvv_current"].abs() < 0.01).all()
    x = after["displacement"].to_numpy()
    if name == "abort-runaway":
        assert x.min() < -0.06  # it ran away in rebound
    else:
        assert np.ptp(x[len(x) // 2 :]) < 1e-4  # it holds
    # no stroke window reaches past the limit event
    assert max(w.t_end_s for w in run.windows()) <= run.abort_s


def test_metadata_can_be_left_out(tmp_path_factory):
    assert "rig" not in load_run(runs.get("damping-2k-no-rig", tmp_path_factory).path).metadata
    r = load_run(runs.get("damping-2k-no-calibration", tmp_path_factory).path)
    assert "calibration" not in r.metadata and "rig" in r.metadata
    r = load_run(runs.get("damping-2k-no-markers", tmp_path_factory).path)
    assert len(r.segments) == 0 and len(r.commands) == 0
    assert not set(r.events["kind"]) & {"segment_start", "segment_end"}


def test_valves_switch_only_at_the_charge_position_and_every_selection_is_a_spring():
    plan = P.spring_plan()
    assert {s.selection for s in plan.segments} == {"1", "2", "both"}
    bad = [
        P.Segment("stroke", "a", 0.0, 0.01, 0.01, 0.5, 0.1, 0.0, "1"),
        P.Segment("stroke", "b", 0.01, 0.0, 0.01, 0.5, 0.1, 0.0, "2"),
    ]
    with pytest.raises(ValueError, match="charge position"):
        P.timed("bad", "", bad)
    assert set(SELECTIONS) == {"1", "2", "both", "none"}


def test_spring_run_pressures_follow_the_polytropic_law(tmp_path_factory):
    run = runs.get("spring-2k", tmp_path_factory)
    r = load_run(run.path)
    s = r.samples
    lag = B.butterworth_delay_s(*B.FILTERS["p_acc2_oil"])
    for w in run.windows():
        if w.selection != "2":
            continue
        seg = run.plan.segments[w.segment]
        m = ((s["time_s"] > w.t_start_s + 0.02) & (s["time_s"] < w.t_end_s - 0.02)).to_numpy()
        local = s.loc[m, "time_s"].to_numpy() - lag - B.SERVO_LAG_S - seg.t_start_s
        p = TRUTH.spring_pressure(seg.position(local), "2")
        np.testing.assert_allclose(s.loc[m, "p_acc2_oil"], p, rtol=2e-3)


def test_knee_is_resolvable_from_the_planned_velocities():
    """A shape-agnostic fit (two continuous quadratic regimes with a free break) of the exact
    F–V points at the planned velocities finds every knee within 1.5 %: the 3 % bar of the
    accuracy tests can be met from these points."""
    u = np.array(P.DAMPING_VELOCITIES)

    def fit(f):
        def sse(b):
            lo, hi = np.minimum(u, b), np.maximum(u - b, 0.0)
            x = np.column_stack([lo, lo * lo, hi, hi * hi])
            c, *_ = np.linalg.lstsq(x, f, rcond=None)
            return float(np.sum((f - x @ c) ** 2)), c

        grid = np.linspace(u[2], u[-3], 2000)
        b = grid[int(np.argmin([sse(g)[0] for g in grid]))]
        c = sse(b)[1]
        return b, c[0] * b + c[1] * b * b

    for direction in ("compression", "rebound"):
        sign = 1.0 if direction == "compression" else -1.0
        for cur in P.DAMPING_CURRENTS:
            fk, uk = TRUTH.knee(direction, cur)
            ub, fb = fit(sign * TRUTH.fv(direction, cur, sign * u))
            assert ub == pytest.approx(abs(uk), rel=0.015)
            assert fb == pytest.approx(abs(fk), rel=0.015)
            below = (u < abs(uk)).sum()
            assert below >= 3 and u.size - below >= 3


def test_sine_run_truth(tmp_path_factory):
    run = runs.get("sine-1k", tmp_path_factory)
    r = load_run(run.path)
    s = r.samples
    tests = run.sine_tests()
    assert len(tests) == len(P.SINE_TESTS)
    assert set(r.segments["kind"]) == {"hold", "move", "sine"}
    for row in tests:
        m = ((s["time_s"] > row["t_start_s"]) & (s["time_s"] < row["t_end_s"])).to_numpy()
        x = s.loc[m, "displacement"].to_numpy()
        assert np.ptp(x) == pytest.approx(2 * row["amplitude_m"], abs=2e-4)
        # least-squares sine at the known frequency: amplitude × ω is the peak velocity
        w = 2 * math.pi * row["frequency_Hz"]
        tt = s.loc[m, "time_s"].to_numpy()
        basis = np.column_stack([np.ones_like(tt), np.sin(w * tt), np.cos(w * tt)])
        c, *_ = np.linalg.lstsq(basis, x, rcond=None)
        assert math.hypot(c[1], c[2]) * w == pytest.approx(row["peak_velocity_m_s"], rel=2e-3)
        vp = row["peak_velocity_m_s"]
        assert row["compression_damping_N"] == float(TRUTH.damping_force(vp, row["current_A"]))
        assert row["rebound_crank_N"] == pytest.approx(
            float(TRUTH.damping_force(-vp, row["current_A"]) + TRUTH.friction(-vp))
        )


def test_thermal_gas_is_adiabatic_when_fast_and_relaxes_with_tau_at_rest():
    """``bench.thermal_gas`` against its two limits: a compression much faster than τ follows
    p·V^γ = const; at rest the pressure relaxes to the isothermal p0·V1/V with e^(−t/τ)."""
    from tests.truth.bench import GAMMA_IDEAL, thermal_gas
    from tests.truth.strut import TRUTH

    tau, dt = 2.0, 1e-4
    t = np.arange(0.0, 10.0, dt)
    x = np.clip(t / 0.01, 0.0, 1.0) * 0.02  # 20 mm in 10 ms, then at rest
    sel = np.zeros(t.size, dtype=int)  # selection "1"
    p, _, _ = thermal_gas(TRUTH, x, sel, t, tau, 0.0, 1)
    p0 = TRUTH.charge_pressure_Pa + TRUTH.atmospheric_Pa
    v1 = TRUTH.acc1_volume_m3
    v = v1 - TRUTH.area_m2 * 0.02
    k = int(0.01 / dt)
    assert p[k] == pytest.approx(p0 * (v1 / v) ** GAMMA_IDEAL, rel=0.01)
    settled = p0 * v1 / v
    excess = (p[k:] - settled) / (p[k] - settled)
    assert excess[int(tau / dt)] == pytest.approx(math.exp(-1.0), abs=0.01)
    with_leak, _, _ = thermal_gas(TRUTH, x, sel, t, tau, 1e-3, 1)
    assert with_leak[-1] / p[-1] == pytest.approx(math.exp(-1e-3 * t[-1]), rel=1e-9)


def test_sine_runs_with_a_thermal_gas_and_without_accumulator_pressures(tmp_path_factory):
    """The thermal sine runs: the gas force truth is p_acc1 × area where the pressures are
    recorded (the unfiltered truth within the filter's lag and the noise at a rest), the no-acc
    run's accumulator channels read NaN and its records say no transducer is fitted, and the
    gas force at the centre crossings is not the rest's (which is what the analysis must not
    assume): tens of N, different in compression and rebound."""
    run = runs.get("sine-1k-thermal", tmp_path_factory)
    bare = runs.get("sine-1k-thermal-no-acc", tmp_path_factory)
    r, rb = load_run(run.path), load_run(bare.path)
    s = r.samples
    rest = (s["time_s"] > 0.05) & (s["time_s"] < 0.2)
    truth = run.gas_force(s.loc[rest, "time_s"].to_numpy())
    assert truth == pytest.approx(TRUTH.charge_pressure_Pa * TRUTH.area_m2, rel=1e-9)
    measured = s.loc[rest, "p_acc1_oil"].to_numpy() * TRUTH.area_m2
    assert measured.mean() == pytest.approx(truth.mean(), abs=1.0)
    for name in B.ACCUMULATOR_CHANNELS:
        assert rb.samples[name].isna().all(), name
        assert rb.metadata["calibration"][f"{name}.present"] == "false"
        assert name not in rb.metadata["rig"]["sensors_present"].split(",")
    assert np.array_equal(rb.samples["force"].to_numpy(), s["force"].to_numpy())
    offsets = []
    for test in run.sine_tests():
        w = 2 * math.pi * test["frequency_Hz"]
        # the sine x = bottom + A(1 − cos ωt'): centre crossings at ωt' = π/2 (compression)
        # and 3π/2 (rebound) of the last cycle
        t_last = test["t_start_s"] + (test["cycles"] - 1) * 2 * math.pi / w
        crossings = t_last + np.array([0.5 * math.pi, 1.5 * math.pi]) / w
        offsets.append(run.gas_force(crossings) - truth.mean())
    offsets_arr = np.array(offsets)
    assert np.abs(offsets_arr).max() > 20.0
    assert np.abs(offsets_arr[:, 0] - offsets_arr[:, 1]).max() > 10.0


# --- the SV10 valve with its own conductance --------------------------------------------------


def _one_opening(valve: B.SV10Valve) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Accumulator 1 at 8 MPa and accumulator 2 at 7 MPa (absolute), valve 2 opening at t=0
    with the strut at rest; the pressures over 0.2 s on a 10 kHz grid."""
    strut, n = TRUTH, 2000
    t = np.arange(n) * 1e-4
    p1, p2, pc = np.empty(n), np.empty(n), np.empty(n)
    state = {1: [8.0e6, strut.acc1_volume_m3], 2: [7.0e6, strut.acc2_volume_m3]}
    c = {k: state[k][0] * state[k][1] ** strut.polytropic_n for k in (1, 2)}
    v0 = state[1][1] + state[2][1]
    B._equalise(strut, valve, t, state, 2, p1, p2, pc, 0)
    # each accumulator keeps p·V^n and the oil (incompressible, strut at rest) their total volume
    vol = {k: (c[k] / p) ** (1 / strut.polytropic_n) for k, p in ((1, p1), (2, p2))}
    assert np.allclose(vol[1] + vol[2], v0, rtol=1e-9)
    return t, p1, p2, pc


def test_an_opening_valve_equalises_the_pressures_by_the_orifice_law():
    valve = B.SV10Valve(area_m2=3.7e-5, opening_s=0.03)
    t, p1, p2, pc = _one_opening(valve)
    assert abs(p1[-1] - p2[-1]) < 1.0 and p1[0] - p2[0] > 0.99e6
    # approach, never overshoot (but for the linearised last step's mPa)
    assert np.all(np.diff(p1 - p2) <= 0.1) and np.all(p1 - p2 >= -0.1)
    # the first steps by hand: Q = a·f·√(2Δp/ρ) into accumulator 2, dp2 = n·p2/V2·Q·dt
    k = 100  # 10 ms: f = 1/3
    f = t[k] / valve.opening_s
    g = valve.area_m2 * math.sqrt(2 / valve.oil_density_kg_m3)
    node = (g**2 * p1[k - 1] + (f * g) ** 2 * p2[k - 1]) / (g**2 + (f * g) ** 2)
    q = f * g * math.sqrt(node - p2[k - 1])
    vol2 = TRUTH.acc2_volume_m3 * (7.0e6 / p2[k - 1]) ** (1 / TRUTH.polytropic_n)
    expect = TRUTH.polytropic_n * p2[k - 1] / vol2 * q * 1e-4
    assert p2[k] - p2[k - 1] == pytest.approx(expect, rel=1e-3)
    assert np.all(pc <= p1 + 0.1) and np.all(pc >= p2 - 0.1)  # the node between them


def test_a_dead_time_valve_moves_nothing_before_it_opens():
    t, p1, p2, _ = _one_opening(B.SV10Valve(area_m2=1.9e-4, dead_time_s=0.03, opening_s=0.004))
    before = t <= 0.03
    assert np.all(p1[before] == 8.0e6) and np.all(p2[before] == 7.0e6)
    assert abs(p1[-1] - p2[-1]) < 1.0


def test_the_sv10_plan_switches_away_from_the_charge_position_on_such_a_valve(tmp_path):
    plan = P.sv10_plan()
    with pytest.raises(ValueError, match="different pressures"):
        B.generate(tmp_path / "no-valve.mcap", plan, 1000.0, B.Artefacts(noise=False))
    run = B.generate(
        tmp_path / "valve.mcap",
        plan,
        1000.0,
        B.Artefacts(noise=False, sv10_valve=B.SV10Valve(area_m2=3.7e-5)),
    )
    assert run.channels["p_acc1_gas"].max() > TRUTH.charge_pressure_Pa + 1.9e6


def test_load_cell_zero_drift_and_friction_drift_move_the_load_cell_only(tmp_path):
    """``load_cell_zero_drift_N_s``: the load cell reads its zero rising linearly, to the
    ADC's step (1.5 N over ±50 kN); ``friction_drift_per_s``: mid-cruise, the load cell
    reads the friction at the velocity one filter delay earlier times 1 + rate·t more; in
    both, the pressures are those of the run without."""
    plan = P.damping_plan(velocities=(0.1, 0.45), currents=(0.75,))
    base = B.generate(tmp_path / "base.mcap", plan, 2000.0, runs.QUIET, seed=1)
    zero = B.generate(
        tmp_path / "zero.mcap",
        plan,
        2000.0,
        B.Artefacts(
            noise=False, current_noise_A=0.0, ripple_A_pp=0.0, load_cell_zero_drift_N_s=2.0
        ),
        seed=1,
    )
    fric = B.generate(
        tmp_path / "fric.mcap",
        plan,
        2000.0,
        B.Artefacts(noise=False, current_noise_A=0.0, ripple_A_pp=0.0, friction_drift_per_s=0.05),
        seed=1,
    )
    s0, sz, sf = (load_run(r.path).samples for r in (base, zero, fric))
    t = s0["time_s"].to_numpy()
    step = 100_000.0 / (2**B.ADC_BITS - 1)
    moved = sz["force"].to_numpy() - s0["force"].to_numpy()
    assert np.abs(moved - 2.0 * t).max() <= step
    checked = 0
    for w in fric.windows():
        seg = fric.plan.segments[w.segment]
        k = int(np.searchsorted(t, 0.5 * (w.t_start_s + w.t_end_s)))
        local = t[k] - B.butterworth_delay_s(*B.FILTERS["force"]) - B.SERVO_LAG_S
        v = seg.velocity(np.array([local - seg.t_start_s]))[0]
        extra = float(TRUTH.friction(v)) * 0.05 * t[k]
        assert sf["force"].iat[k] - s0["force"].iat[k] == pytest.approx(extra, abs=1.5 * step)
        checked += 1
    assert checked == 4
    for name in ("p_strut", "p_acc1_oil", "p_acc2_gas"):
        assert np.array_equal(sz[name].to_numpy(), s0[name].to_numpy())
        assert np.array_equal(sf[name].to_numpy(), s0[name].to_numpy())


def test_pressure_friction_adds_k_times_the_strut_pressure_to_the_load_cell_only(tmp_path):
    """``friction_pressure_N_Pa``: mid-cruise, the load cell reads k·p_strut more than the same
    strut without it (k of the stroke's direction, p_strut the formula's: spring pressure plus
    the valve's pressure drop one filter delay earlier), to the ADC's step and the filter's
    settling; the pressures are those of the run without; the truth traces hold the same."""
    from dataclasses import replace

    plan = P.damping_plan(velocities=(0.1, 0.3), currents=(0.75,))
    k_c, k_r = 4e-6, 6e-6
    strut = replace(TRUTH, friction_pressure_N_Pa=(k_c, k_r))
    base = B.generate(tmp_path / "base.mcap", plan, 2000.0, runs.QUIET, seed=1)
    fric = B.generate(tmp_path / "fric.mcap", plan, 2000.0, runs.QUIET, strut=strut, seed=1)
    s0, sf = (load_run(r.path).samples for r in (base, fric))
    t = s0["time_s"].to_numpy()
    step = 100_000.0 / (2**B.ADC_BITS - 1)
    checked = 0
    for w in fric.windows():
        k = int(np.searchsorted(t, 0.5 * (w.t_start_s + w.t_end_s)))
        p = float(sf["p_strut"].iat[k])  # the same in both runs, a smooth ramp mid-cruise
        slope = k_c if w.direction == "compression" else k_r
        sign = 1.0 if w.direction == "compression" else -1.0
        extra = float(sf["force"].iat[k] - s0["force"].iat[k])
        # the pressure channel lags the load cell's filter by ~1.4 ms: ≤ 0.05 MPa at these rates
        assert extra == pytest.approx(sign * slope * p, abs=2 * step + slope * 5e4)
        truth_f, truth_p = fric.friction_truth(w.t_start_s, w.t_end_s)
        base_f, _ = base.friction_truth(w.t_start_s, w.t_end_s)
        assert truth_f - base_f == pytest.approx(sign * slope * truth_p, rel=1e-9)
        checked += 1
    assert checked == 4
    for name in ("p_strut", "p_acc1_oil", "p_acc2_gas"):
        assert np.array_equal(sf[name].to_numpy(), s0[name].to_numpy())
    assert np.array_equal(s0["force"].to_numpy(), base.channels["force"])


def test_stamp_jitter_and_float32_stamps(tmp_path_factory):
    """The jittering logger's stamps: the counter and the rate exact, each stamp its sample's
    time k/rate plus a normal jitter of the stated rms clipped at STAMP_JITTER_CLIP periods (so
    in order). The float32 logger's: k/rate rounded to float32 seconds since it started, which
    makes the median step differ from the period while the span over the steps does not."""
    run = runs.get("damping-1k-stamp-jitter", tmp_path_factory)
    s = load_run(run.path).samples
    k = s["seq"].to_numpy().astype(np.int64)
    assert (np.diff(k) == 1).all()
    off = s["daq_time_ns"].to_numpy() * 1e-9 - k / run.rate_hz
    assert np.abs(off).max() <= B.STAMP_JITTER_CLIP / run.rate_hz + 1e-9
    # a normal's rms within ±2.2 σ is 0.94 σ; 2940 samples give it to 2 %
    assert np.sqrt(np.mean(off**2)) == pytest.approx(0.94 * runs.STAMP_JITTER_S, rel=0.06)
    assert (np.diff(s["daq_time_ns"].to_numpy()) > 0).all()
    f32 = runs.get("damping-5k-float32-stamps", tmp_path_factory)
    t = load_run(f32.path).samples["daq_time_ns"].to_numpy()
    steps = np.diff(t)
    s0 = f32.artefacts.stamps_float32_since_s
    ulp = np.spacing(np.float32(s0 + t[-1] * 1e-9)) * 1e9
    assert np.abs(t * 1e-9 - np.arange(t.size) / f32.rate_hz).max() <= ulp * 1e-9
    assert abs(np.median(steps) * f32.rate_hz * 1e-9 - 1.0) > 1e-3
    assert (t[-1] - t[0]) / (t.size - 1) == pytest.approx(1e9 / f32.rate_hz, rel=1e-6)

"""Sine tests analysed: peak-velocity F–V of an analytic damper (not the rigctl model) from a
lab's CSV and from another logger's MCAP, and a sine sweep run on the simulated bench."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from rigctl.analysis import AnalysisOptions, analyze_run
from rigctl.importer import import_run
from tests.conftest import run_cli
from tests.importer import _dyno as D

RIG = Path(__file__).parents[2] / "rigctl" / "data" / "prototype.toml"
SPEEDS = [0.05, 0.2, 0.6, 1.2]  # m/s: 0.4 to 9.5 Hz at 20 mm


def _tolerance(truth: float) -> float:
    return max(0.02 * abs(truth), 20.0)


def _analyse_csv(tmp: Path, frame: pd.DataFrame, name: str):
    frame.to_csv(tmp / f"{name}.csv", index=False)
    (tmp / "map.toml").write_text(D.MAP_TOML)
    import_run(tmp / f"{name}.csv", tmp / "map.toml", RIG, tmp / f"{name}.mcap")
    return analyze_run(tmp / f"{name}.mcap", AnalysisOptions(model=False))


@pytest.mark.parametrize("rate_hz", [300.0, 1000.0, 5000.0])
def test_peak_velocity_fv_of_an_analytic_damper(rate_hz, tmp_path):
    an = _analyse_csv(tmp_path, D.dyno_frame(SPEEDS, rate_hz, seed=int(rate_hz)), "dyno")
    assert an.sine is not None
    pts = an.sine.points
    assert len(pts) == 2 * len(SPEEDS)
    for r in pts.itertuples(index=False):
        assert r.cycles == 3 and r.cycles_settling == 1 and r.cycles_excluded == 0
        assert r.static_removed
        assert r.static_force_N == pytest.approx(D.F_STATIC_N, abs=5.0)
        nominal = SPEEDS[r.point] * (1 if r.direction == "compression" else -1)
        assert r.velocity_m_s == pytest.approx(nominal, rel=0.01)
        truth = float(D.damping_force(np.array([r.velocity_m_s]))[0])
        assert abs(r.force_N - truth) <= _tolerance(truth), (rate_hz, r)
        assert np.isfinite(r.force_std_N)
        assert r.force_std_N / np.sqrt(r.cycles) < _tolerance(truth)
        # a load cell only: the rest's force is subtracted (crank-dyno convention), and the
        # gas force that may leave in is bounded by the spring force's range over the cycle,
        # k·X for this linear spring (up to 16 % more: the stroke ends' ±10° windows hold the
        # damping's compression/rebound asymmetry, at 300 Hz 2 samples either side); that is in
        # the ± and keeps the point from "ok"
        assert r.gas_force_method == "rest force (crank-dyno)"
        k_x = D.K_SPRING_N_M * D.AMPLITUDE_M
        assert 0.98 * k_x <= r.gas_force_left_bound_N <= 1.2 * k_x
        assert r.force_sem_N >= r.gas_force_left_bound_N
        assert r.status.startswith("uncertain: no accumulator pressure recorded"), r.status
        # energy per cycle: ∮F dx of the damping law over the sine, by quadrature here
        omega = SPEEDS[r.point] / D.AMPLITUDE_M
        ph = np.linspace(0, 2 * np.pi, 20001)
        v = D.AMPLITUDE_M * omega * np.sin(ph)
        e_true = np.trapezoid(D.damping_force(v) * v, ph / omega)
        assert r.energy_per_cycle_J == pytest.approx(e_true, rel=0.03)
        # temperature: the logger's ramp, 40 °C + 2 K/min, averaged over the used cycles
        assert 313.0 < r.temperature_K < 313.15 + 2.0 * an.samples["time_s"].iat[-1] / 60.0 + 0.1
    loops = an.sine.loops
    assert set(loops["point"]) == set(range(len(SPEEDS)))
    assert {"displacement_m", "velocity_m_s", "force_N"} <= set(loops.columns)
    assert any(
        f.topic == "sine" and "the rest's force at the sine centre (crank-dyno" in f.message
        for f in an.findings
    )


def test_both_accumulators_through_unequal_passages_bound_the_gas_force(tmp_path):
    # the lab's CSV with both accumulators' oil sides: the gas force the flow works against is
    # the spring's, p·A, and the two readings sit off p by the passages' losses, d = K·v, in the
    # ratio of conductances 4:1 (p1 = p + w2·d, p2 = p − w1·d, so w1·p1 + w2·p2 = p); their plain
    # mean is off p by (w2 − w1)/2 · d, 39 N at 0.6 m/s
    w1, w2, k_pa_per_m_s = 0.8, 0.2, 2e5
    area = np.pi / 4 * 0.032**2  # the prototype rig file's piston
    frame = D.dyno_frame([0.05, 0.6], 1000.0, seed=3, temperature=False)
    _, x, v = D.motion([0.05, 0.6], 1000.0, 4)
    p = (D.F_STATIC_N + D.K_SPRING_N_M * (x - D.CENTRE_M)) / area
    rng = np.random.default_rng(4)
    frame["P1 [bar]"] = (p + w2 * k_pa_per_m_s * v + rng.normal(0, 3e3, v.size)) * 1e-5
    frame["P2 [bar]"] = (p - w1 * k_pa_per_m_s * v + rng.normal(0, 3e3, v.size)) * 1e-5
    frame.to_csv(tmp_path / "two.csv", index=False)
    (tmp_path / "map.toml").write_text(
        D.MAP_TOML.replace(
            '[channel.temperature]\ncolumn = "Oil T [degC]"\nunit = "degC"\n', ""
        ).replace('accumulators = "1"', 'accumulators = "both"')
        + '[channel.p_acc1_oil]\ncolumn = "P1 [bar]"\nunit = "bar"\n'
        + '[channel.p_acc2_oil]\ncolumn = "P2 [bar]"\nunit = "bar"\n'
    )
    import_run(tmp_path / "two.csv", tmp_path / "map.toml", RIG, tmp_path / "two.mcap")
    an = analyze_run(tmp_path / "two.mcap", AnalysisOptions(model=False))
    assert an.sine is not None
    pts = an.sine.points
    assert len(pts) == 4 and (pts["accumulators"] == "both").all()
    assert (pts["gas_force_method"] == "accumulator pressure").all()
    for r in pts.itertuples(index=False):
        truth = float(D.damping_force(np.array([r.velocity_m_s]))[0])
        # the bound is half the passages' loss at the peak, as a force, and the bias is in the ±
        assert r.downstream_split_bound_N == pytest.approx(
            0.5 * k_pa_per_m_s * abs(r.velocity_m_s) * area, rel=0.05, abs=0.3
        )
        assert abs(r.force_N - truth) <= r.force_sem_N, r
        fast = abs(r.velocity_m_s) > 0.3
        if fast:
            # 48 N of bound against a 1 % limit of 10–25 N: not "ok", and why
            assert r.status.startswith("uncertain: both accumulators open"), r.status
        else:
            assert r.status == "ok", r.status


def test_a_distorted_cycle_is_excluded_and_counted(tmp_path):
    rate = 1000.0
    frame = D.dyno_frame([0.3], rate, temperature=False)
    t, _, _ = D.motion([0.3], rate)
    # the third sine cycle: a 3rd harmonic of 6 % of the amplitude on the displacement
    omega = 0.3 / D.AMPLITUDE_M
    t_sine = 0.6 + 0.4 + 0.2
    period = 2 * np.pi / omega
    sel = (t >= t_sine + 2 * period) & (t < t_sine + 3 * period)
    bump = 0.06 * D.AMPLITUDE_M * np.sin(3 * omega * (t[sel] - t_sine))
    frame.loc[sel, "Pos [mm]"] += bump * 1e3
    (tmp_path / "map.toml").write_text(
        D.MAP_TOML.split("[channel.temperature]")[0] + "[conditions]\ncvv_current_A = 0.6\n"
        'accumulators = "1"\n'
    )
    frame.to_csv(tmp_path / "d.csv", index=False)
    import_run(tmp_path / "d.csv", tmp_path / "map.toml", RIG, tmp_path / "d.mcap")
    an = analyze_run(tmp_path / "d.mcap", AnalysisOptions(model=False))
    pts = an.sine.points
    assert (pts["cycles"] == 2).all()  # 4 cycles: 1 settling, 1 excluded, 2 used
    finding = next(f for f in an.findings if f.message.startswith("sine cycles"))
    assert "1 excluded as not sinusoidal" in finding.message
    assert "temperature_K" not in pts.columns  # no temperature channel: no temperature column


def test_csv_and_its_mcap_import_give_the_same_numbers(tmp_path):
    """The same test, as a CSV and as another logger's MCAP, analysed: the same F–V points."""
    from mcap_ros2.writer import Writer

    frame = D.dyno_frame(SPEEDS[:2], 1000.0, temperature=False)
    frame.to_csv(tmp_path / "d.csv", index=False)
    base = D.MAP_TOML.split("[channel.temperature]")[0] + (
        '[conditions]\ncvv_current_A = 0.6\naccumulators = "1"\n'
    )
    (tmp_path / "csv.toml").write_text(base)
    res = run_cli(
        "import", tmp_path / "d.csv", "--map", tmp_path / "csv.toml", "--rig", RIG,
        "--out", tmp_path / "csv.mcap",
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    with open(tmp_path / "logger.mcap", "wb") as f:
        w = Writer(f)
        schema = w.register_msgdef("dyno/State", "float64 t\nfloat64 pos\nfloat64 load")
        for t, x, fk in frame[["Time [s]", "Pos [mm]", "Load [kN]"]].itertuples(index=False):
            w.write_message(
                "/dyno", schema, {"t": t, "pos": x, "load": fk}, log_time=round(t * 1e9)
            )
        w.finish()
    (tmp_path / "mcap.toml").write_text(
        base.replace('"Time [s]"', '"t"').replace('"Pos [mm]"', '"pos"')
        .replace('"Load [kN]"', '"load"') + '\n[source]\ntopic = "/dyno"\n'
    )  # fmt: skip
    import_run(tmp_path / "logger.mcap", tmp_path / "mcap.toml", RIG, tmp_path / "mcap.mcap")
    # the CSV's run as a user reads it (sine_fv.csv, 6 decimals), the MCAP's in-process;
    # without figures: the numbers are compared (the sine figures: tests/analysis/test_plots.py)
    res = run_cli(
        "analyze", tmp_path / "csv.mcap", "--out", tmp_path / "an", "--no-model", "--no-figures"
    )
    assert res.returncode == 0, res.stderr
    assert "Sine tests: force at peak velocity" in res.stdout
    assert "reference model not run: the run has no CVV current" not in res.stderr
    out = {
        "csv": pd.read_csv(tmp_path / "an" / "sine_fv.csv", dtype={"accumulators": str}),
        "mcap": analyze_run(tmp_path / "mcap.mcap", AnalysisOptions(model=False)).sine.points,
    }
    pd.testing.assert_frame_equal(
        out["csv"], out["mcap"], check_exact=False, rtol=1e-6, atol=1e-6, check_dtype=False
    )
    assert len(out["csv"]) == 4 and (out["csv"]["cycles"] == 3).all()


@pytest.mark.slow
def test_sine_sweep_on_the_simulated_bench(tmp_path):
    """A sine procedure run with `rigctl run` and read with `rigctl analyze`: the segment markers
    say which cycles settle; the static force is the gas force at the centre, and the peak
    forces have the gas force the accumulator pressure measures at each peak taken out."""
    (tmp_path / "sine.toml").write_text(
        """
name = "sine-short"
[[step]]
kind = "sine"
centre_mm = 0
amplitude_mm = 10
peak_velocity_mm_s = [100, 300]
cycles = 3
settling_cycles = 1
static_hold_s = 0.4
cvv_current_A = 0.6
"""
    )
    res = run_cli("run", tmp_path / "sine.toml", "--out", tmp_path / "runs")
    assert res.returncode == 0, res.stderr
    (run,) = (tmp_path / "runs").glob("*.mcap")
    # (no figures: the tables are checked; the sine figures: tests/analysis/test_plots.py)
    res = run_cli("analyze", run, "--out", tmp_path / "an", "--no-model", "--no-figures")
    assert res.returncode == 0, res.stderr
    fv = pd.read_csv(tmp_path / "an" / "sine_fv.csv")
    cycles = pd.read_csv(tmp_path / "an" / "sine_cycles.csv")
    assert len(fv) == 4
    assert (fv["cycles"] == 3).all() and (fv["cycles_settling"] == 1).all()
    assert (fv["cycles_excluded"] == 0).all()
    assert (fv["gas_force_method"] == "accumulator pressure").all()
    assert (fv["gas_force_source"] == "p_acc1_oil × piston area").all()
    assert (cycles["segment"] >= 0).all()
    # 6.5 MPa on a 32 mm piston: 5.23 kN (the thesis' "static force of 5 kN")
    assert fv["static_force_N"].to_numpy() == pytest.approx(6.5e6 * np.pi / 4 * 0.032**2, rel=0.03)
    comp = fv[fv["direction"] == "compression"].sort_values("velocity_m_s")
    reb = fv[fv["direction"] == "rebound"].sort_values("velocity_m_s")
    assert comp["velocity_m_s"].to_numpy() == pytest.approx([0.1, 0.3], rel=0.02)
    assert (comp["force_N"] > 0).all() and (reb["force_N"] < 0).all()
    assert comp["force_N"].is_monotonic_increasing and reb["force_N"].is_monotonic_increasing
    assert (fv["energy_per_cycle_J"] > 0).all()
    assert len(pd.read_csv(tmp_path / "an" / "regions.csv")) <= 8  # only the approach moves


def test_force_drift_with_oil_temperature(tmp_path):
    """Damping that falls 1 % per kelvin while the oil warms 60 K a minute: the slope of peak
    force against cycle temperature is -1 % of the force per kelvin."""
    frame = D.dyno_frame([0.2], 1000.0, cycles=10, warming_K_min=60.0, thinning_per_K=0.01)
    an = _analyse_csv(tmp_path, frame, "warm")
    for r in an.sine.points.itertuples(index=False):
        assert r.cycles == 9
        force_40 = float(D.damping_force(np.array([r.velocity_m_s]))[0])
        truth = -0.01 * force_40
        assert abs(r.force_temperature_slope_N_K - truth) <= max(
            3 * r.force_temperature_slope_se_N_K, 0.05 * abs(truth)
        ), r
        assert r.force_temperature_slope_se_N_K < 0.1 * abs(truth)

"""`rigctl analyze` of crank-dyno sine tests on the independent truth bench (``tests/truth``):
the peak-velocity forces against the truth's ``sine_tests()`` (load cell minus the gas force at
the same instant: damping plus friction), with load-cell spikes in the cycles and in the rest
where the static force is measured, and with a gas whose temperature lags (its force at the
centre crossings is not the rest's), recorded with and without the accumulator pressures. The
truth bench's sine segment records are not rigctl's own (they lack ``sine_frequency_Hz`` and
``sine_settling_cycles``), as another tool's would be.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from tests.conftest import run_cli
from tests.truth import runs

#: the peak force within this fraction of the truth (the F–V bar is 2 %, 20 N)
REL_TOL = 0.002
#: and within this many of its standard errors, plus REL_TOL / 2 for what the cycles' scatter
#: cannot show (the lag alignment, the static force's position): 3 cycles are 2 dof
SE_FACTOR = 6.0


@pytest.fixture(scope="module")
def spiky(tmp_path_factory):
    run = runs.get("sine-1k-spikes", tmp_path_factory)
    out = tmp_path_factory.mktemp("sine") / "spiky.analysis"
    res = run_cli("analyze", run.path, "--no-model", "--no-figures", "--out", out)
    assert res.returncode == 0, res.stderr
    return run, out


def _pairs(run, out):
    fv = pd.read_csv(out / "sine_fv.csv")
    truth = run.sine_tests()
    by_direction = {
        d: fv[fv["direction"] == d].reset_index(drop=True) for d in ("compression", "rebound")
    }
    assert all(len(rows) == len(truth) for rows in by_direction.values()), fv
    for direction, rows in by_direction.items():
        for row, test in zip(rows.itertuples(), truth, strict=True):
            yield direction, row, test[f"{direction}_crank_N"]


def test_peak_forces_hold_the_truth_through_spikes(spiky):
    run, out = spiky
    misses = []
    for direction, row, truth in _pairs(run, out):
        dev = row.force_N - truth
        if abs(dev) > REL_TOL * abs(truth) or abs(
            dev
        ) > SE_FACTOR * row.force_sem_N + 0.5 * REL_TOL * abs(truth):
            misses.append(
                (
                    direction,
                    round(row.velocity_m_s, 3),
                    round(row.force_N, 1),
                    round(truth, 1),
                    round(row.force_sem_N, 2),
                )
            )
    assert not misses, misses


def test_the_static_force_is_robust_and_the_gas_force_measured(spiky):
    """The rest's force is found without its spikes; the points take the gas force from the
    accumulator pressure the run records, not from the rest."""
    _, out = spiky
    static = pd.read_csv(out / "sine_static.csv")
    assert static["found"].all()
    assert (static["samples_rejected"] > 0).any()  # the rest holds spikes; they are left out
    fv = pd.read_csv(out / "sine_fv.csv")
    assert (fv["static_force_se_N"] > 0).all()
    assert (fv["gas_force_method"] == "accumulator pressure").all(), fv["gas_force_method"]
    assert (fv["gas_force_source"] == "p_acc1_oil × piston area").all()
    assert not fv["static_removed"].any()


def test_the_spikes_and_the_missing_segment_fields_are_said(spiky):
    _, out = spiky
    said = " ".join(pd.read_csv(out / "findings.csv")["message"])
    assert "spikes" in said and "the line between the clean samples" in said
    assert "do not give their frequency (sine_frequency_Hz)" in said
    assert "sine_settling_cycles" in said


def test_every_point_of_the_spiky_run_earns_its_ok(spiky):
    _, out = spiky
    fv = pd.read_csv(out / "sine_fv.csv")
    assert (fv["status"] == "ok").all(), fv[["velocity_m_s", "force_sem_N", "status"]]


def test_no_cycle_after_an_abort_is_a_measurement(tmp_path_factory):
    """The force limit trips in the third test's cycles (the actuator then holds): no cycle
    that ends after it is used or listed, the finding says how many were left out, and the
    test left with fewer than two cycles is not "ok"."""
    run = runs.get("sine-1k-abort", tmp_path_factory)
    out = tmp_path_factory.mktemp("sine") / "aborted.analysis"
    res = run_cli("analyze", run.path, "--no-model", "--no-figures", "--out", out)
    assert res.returncode == 0, res.stderr
    cycles = pd.read_csv(out / "sine_cycles.csv")
    assert run.abort_s is not None and (cycles["t_end_s"] < run.abort_s).all()
    said = " ".join(pd.read_csv(out / "findings.csv")["message"])
    assert "ending after control of the bench ended" in said, said
    fv = pd.read_csv(out / "sine_fv.csv")
    few = fv[fv["cycles"] < 2]
    assert len(few) and few["status"].str.startswith("too few cycles").all(), fv
    assert (fv.loc[fv["cycles"] >= 2, "status"] == "ok").all(), fv


# --- a gas whose temperature lags ---------------------------------------------------------------

#: a peak force within this many of its standard errors of the truth, plus ABS_TOL_N for the
#: 16-bit steps of a pressure reading (0.78 N on the 36 mm piston) the fit cannot average away
THERMAL_SE_FACTOR = 4.0
ABS_TOL_N = 0.5


def _analysed(name, tmp_path_factory):
    run = runs.get(name, tmp_path_factory)
    out = tmp_path_factory.mktemp("sine") / f"{name}.analysis"
    res = run_cli("analyze", run.path, "--no-model", "--no-figures", "--out", out)
    assert res.returncode == 0, res.stderr
    return run, out


@pytest.fixture(scope="module")
def thermal(tmp_path_factory):
    return _analysed("sine-1k-thermal", tmp_path_factory)


@pytest.fixture(scope="module")
def thermal_bare(tmp_path_factory):
    return _analysed("sine-1k-thermal-no-acc", tmp_path_factory)


def _gas_left_in(run, out):
    """Per sine_fv.csv row: the true gas force at its used cycles' peak instants less the
    true gas force of the rest it would be compared with (what the crank-dyno convention
    leaves in the peak force), from the truth bench's own gas path."""
    fv = pd.read_csv(out / "sine_fv.csv")
    cycles = pd.read_csv(out / "sine_cycles.csv")
    static = pd.read_csv(out / "sine_static.csv").set_index("point")
    left = []
    for r in fv.itertuples():
        st = static.loc[r.point]
        rest = float(run.gas_force(np.linspace(st.t_start_s, st.t_end_s, 200)).mean())
        used = cycles[(cycles["point"] == r.point) & cycles["used"]]
        left.append(float(run.gas_force(used[f"t_peak_{r.direction}_s"].to_numpy()).mean()) - rest)
    return fv, np.array(left)


def test_peak_forces_less_the_measured_gas_force_hold_the_truth(thermal):
    """With the accumulator pressure recorded, every row is within its ± of the true damping +
    friction at peak velocity, although the true gas force at the crossings is tens of N (many
    of those ±) from the rest's: subtracting the rest's force would miss."""
    run, out = thermal
    fv, left = _gas_left_in(run, out)
    misses = []
    for direction, row, truth in _pairs(run, out):
        if row.cycles < 2:
            continue
        dev = row.force_N - truth
        if abs(dev) > THERMAL_SE_FACTOR * row.force_sem_N + ABS_TOL_N:
            misses.append((direction, round(row.velocity_m_s, 3), round(dev, 2), row.force_sem_N))
    assert not misses, misses
    assert (fv["gas_force_method"] == "accumulator pressure").all()
    ok = fv["status"] == "ok"
    assert ok.sum() >= 6
    # the truth this run poses: the rest's force would have been 20-60 N (10-60 ±) off
    assert (np.abs(left[ok]) > THERMAL_SE_FACTOR * fv.loc[ok, "force_sem_N"]).sum() >= 6


def test_without_accumulator_pressure_the_gas_force_left_in_is_in_the_plus_minus(thermal_bare):
    """No accumulator pressure: the rest's force is subtracted (crank-dyno convention), the
    gas force that leaves in is bounded from the run (the spring force's range over the cycle),
    every row is within that ± of the truth, and no row whose true gas force left in exceeds
    the cycles' own standard error is "ok"; the status and the findings say why."""
    run, out = thermal_bare
    fv, left = _gas_left_in(run, out)
    for (_, row, truth), gas_left in zip(_pairs(run, out), left, strict=True):
        if row.cycles < 2:
            continue
        assert abs(row.force_N - truth) <= row.force_sem_N, row
        statistical = row.force_std_N / np.sqrt(row.cycles)
        if abs(gas_left) > statistical:
            assert row.status != "ok", row
            assert "no accumulator pressure recorded" in row.status, row.status
            assert "crank-dyno" in row.status, row.status
    assert (np.abs(left) > fv["force_std_N"] / np.sqrt(fv["cycles"])).sum() >= 6
    assert (fv["gas_force_method"] == "rest force (crank-dyno)").all()
    assert fv["static_removed"].all()
    bound = fv["gas_force_left_bound_N"].to_numpy()
    assert (bound >= np.abs(left)).all(), (bound, left)
    said = " ".join(pd.read_csv(out / "findings.csv")["message"])
    assert "crank-dyno convention: no accumulator pressure recorded" in said, said


def test_the_energy_per_cycle_does_not_depend_on_the_gas_force_method(thermal, thermal_bare):
    """The loop area is of the measured force: the same with and without the accumulator
    pressures (the same force channel), and the truth's ∮F dx over each used cycle."""
    run, out = thermal
    with_p = pd.read_csv(out / "sine_fv.csv")
    without = pd.read_csv(thermal_bare[1] / "sine_fv.csv")
    assert np.array_equal(with_p["energy_per_cycle_J"], without["energy_per_cycle_J"])
    cycles = pd.read_csv(out / "sine_cycles.csv")
    t, v, cur = run._fine
    for c in cycles[cycles["used"]].itertuples():
        inside = (t >= c.t_start_s) & (t <= c.t_end_s)
        tt, vv = t[inside], v[inside]
        force = (
            run.strut.damping_force(vv, cur[inside]) + run.strut.friction(vv) + run.gas_force(tt)
        )
        truth = float(np.trapezoid(force * vv, tt))
        assert c.energy_J == pytest.approx(truth, rel=2e-3), (c.point, c.cycle)


def test_a_load_cell_zero_drift_is_found_and_takes_the_ok_from_the_peaks_it_moves(
    tmp_path_factory,
):
    """The sine tests with the load cell's zero rising by 2 N/s from the first sample
    (``sine-1k-zero-drift``): every peak force carries the drift at its time, alike in both
    directions. Before, every point was "ok" with it (the same drift through an independent
    bench's sine run: 27 points up to 34 SE off). The friction at the peaks (load cell −
    p_strut·A) moves alike in compression and rebound, which finds the drift; a point it moves
    beyond its ± is not "ok", and none that is "ok" misses the truth."""
    run = runs.get("sine-1k-zero-drift", tmp_path_factory)
    out = tmp_path_factory.mktemp("sine") / "drift.analysis"
    res = run_cli("analyze", run.path, "--no-model", "--no-figures", "--out", out)
    assert res.returncode == 0, res.stderr
    said = pd.read_csv(out / "findings.csv")["message"]
    drift = said[said.str.contains("the load cell's zero drifts by")]
    assert len(drift) == 1, list(said)
    per_min = float(drift.iloc[0].split("drifts by ")[1].split(" ±")[0])
    assert per_min == pytest.approx(runs.SINE_ZERO_DRIFT_N_S * 60.0, rel=0.25)
    fv = pd.read_csv(out / "sine_fv.csv")
    assert (fv["status"] != "ok").any() and "zero_drift_N" in fv.columns
    misses = [
        (direction, round(row.velocity_m_s, 3), round(row.force_N, 1), round(truth, 1))
        for direction, row, truth in _pairs(run, out)
        if row.status == "ok" and abs(row.force_N - truth) > 4 * row.force_sem_N + 0.5
    ]
    assert not misses, misses


def test_no_zero_drift_is_found_in_the_clean_sine_run(tmp_path_factory):
    run = runs.get("sine-1k", tmp_path_factory)
    out = tmp_path_factory.mktemp("sine") / "clean.analysis"
    res = run_cli("analyze", run.path, "--no-model", "--no-figures", "--out", out)
    assert res.returncode == 0, res.stderr
    said = pd.read_csv(out / "findings.csv")["message"]
    assert not said.str.contains("zero drifts").any()

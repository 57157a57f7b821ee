"""Injected faults of the simulated bench: the grammar, and what each fault does."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rigctl.errors import ConfigError, LimitExceeded, RigError
from rigctl.procedure import build_plan, parse_procedure_text
from rigctl.procedure.runner import run_plan
from rigctl.recording import RunWriter, load_run
from rigctl.recording.schema import FLAG_DROPOUT, FLAG_FAULT, FLAG_STUCK
from rigctl.rig.base import TrajectorySegment
from rigctl.rig.config import load_rig
from rigctl.rig.sim import SimRig, parse_fault
from tests.helpers.strut import LinearStrut
from tests.rig.backend_contract import collect, ended

HOLD = TrajectorySegment(0, 0.0, 0.0, 5.0, 1.0, 0.0, True, False)


@pytest.fixture(scope="module")
def rig():
    return load_rig()


def _hold(rig, *faults, seed=2, segment=HOLD):
    b = SimRig(rig, seed=seed, faults=faults, model=LinearStrut())
    b.open()
    b.arm()
    b.submit(segment)
    return collect(b, ended(segment.index))


# --- grammar ---------------------------------------------------------------------------------


def test_grammar_parses_units_and_defaults():
    f = parse_fault("gas-leak:acc=1,rate_pct_s=0.5,at_s=2")
    assert (f.kind, f.acc, f.at_s) == ("gas-leak", 1, 2.0)
    assert f.rate_per_s == pytest.approx(0.005)
    o = parse_fault("over-pressure:peak_MPa=40")
    assert o.peak_Pa == 40e6 and o.rise_s == 0.02 and o.duration_s == 0.1 and o.at_s == 0.0
    assert parse_fault("stall").kind == "stall"
    assert math.isinf(parse_fault("dropout:channel=force").duration_s)


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("leak:acc=1", "unknown fault kind"),
        ("gas-leak:acc=1", "rate_pct_s is required"),
        ("gas-leak:acc=3,rate_pct_s=1", "acc"),
        ("gas-leak:acc=1,rate_pct_s=-1", "out of range"),
        ("gas-leak:acc=1,rate_pct_s=fast", "must be a number"),
        ("dropout:channel=temperature", "unknown channel"),
        ("dropout", "channel is required"),
        ("stuck:channel=force,colour=red", "unknown key"),
        ("lost-samples:fraction=1.5", "out of range"),
        ("lost-samples:fraction", "KEY=VALUE"),
        ("stall:at_s=1,at_s=2", "given twice"),
        ("over-pressure:peak_MPa=nan", "out of range"),
    ],
)
def test_bad_specs_are_clear_errors(spec, message):
    with pytest.raises(ConfigError, match=message) as info:
        parse_fault(spec)
    assert info.value.field == "--fault"


def test_bad_spec_refused_when_the_bench_is_made(rig):
    with pytest.raises(ConfigError):
        SimRig(rig, faults=["dropout:channel=nowhere"])


# --- each fault ------------------------------------------------------------------------------


def test_dropout_reads_nan_with_flag_and_event(rig):
    s, _, events = _hold(rig, "dropout:channel=p_strut,at_s=0.3,duration_s=0.2")
    t = s["daq_time_ns"] * 1e-9
    inside = (t >= 0.3) & (t < 0.5)
    assert np.isnan(s["p_strut"][inside]).all()
    assert np.isfinite(s["p_strut"][~inside]).all()
    assert (s["flags"][inside] & FLAG_DROPOUT).all()
    assert not (s["flags"][~inside] & FLAG_DROPOUT).any()
    assert np.isfinite(s["force"]).all()  # only that channel
    fault = [e for e in events if e.kind == "fault"]
    assert len(fault) == 1 and fault[0].daq_time_ns == 300_000_000
    assert fault[0].severity == "warning" and fault[0].data["injected"] is True


def test_stuck_sensor_freezes_with_flag(rig):
    s, _, events = _hold(rig, "stuck:channel=force,at_s=0.25")
    t = s["daq_time_ns"] * 1e-9
    stuck = t >= 0.25
    assert np.ptp(s["force"][stuck]) == 0.0
    assert np.ptp(s["force"][~stuck]) > 0.0  # the noise moved it before
    assert (s["flags"][stuck] & FLAG_STUCK).all()
    assert any(e.kind == "fault" for e in events)


def test_over_pressure_reaches_its_peak_and_trips_the_runner(rig, tmp_path):
    s, _, _ = _hold(rig, "over-pressure:peak_MPa=40,at_s=0.2,rise_s=0.02,duration_s=0.1")
    t = s["daq_time_ns"] * 1e-9
    # through the 256 Hz filter the 20 ms ramp and 100 ms plateau come out at the peak
    assert np.max(s["p_strut"]) == pytest.approx(40e6, rel=0.01)
    assert np.max(s["p_strut"][t < 0.2]) < 7e6
    assert np.max(s["p_strut"][t > 0.5]) < 7e6  # and it falls back
    assert (s["flags"][(t > 0.22) & (t < 0.3)] & FLAG_FAULT).all()
    # the load cell sees the pressure times the piston area
    area = rig.sim_truth.piston_area_m2
    assert np.max(s["force"]) == pytest.approx(40e6 * area, rel=0.02)

    plan = build_plan(
        parse_procedure_text(
            'name = "hold"\n[[step]]\nkind = "hold"\nlabel = "hold"\nduration_s = 1\n'
            'cvv_current_A = 0\naccumulators = "1"\n',
            "hold.toml",
        ),
        rig,
    )
    bench = SimRig(rig, faults=["over-pressure:peak_MPa=40,at_s=0.2"], model=LinearStrut())
    # 40 MPa on the piston is 32 kN: the force limit (22 kN, 27 MPa) trips on the way up
    with bench, pytest.raises(LimitExceeded, match=r"force [0-9.]+ kN exceeds the limit 22 kN"):
        run_plan(plan, bench, RunWriter(tmp_path / "op.mcap"))
    run = load_run(tmp_path / "op.mcap")
    kinds = list(run.events["kind"])
    assert kinds.index("fault") < kinds.index("limit") < kinds.index("abort")


def test_lost_samples_leave_seq_gaps_and_events(rig):
    s, _, events = _hold(rig, "lost-samples:fraction=0.05", seed=9)
    seq = s["seq"].astype(np.int64)
    generated = seq[-1] - seq[0] + 1
    lost = generated - seq.size
    assert lost == pytest.approx(0.05 * generated, rel=0.3)  # binomial spread on ~100
    assert (np.diff(seq) >= 1).all()  # gaps, never repeats or inventions
    gaps = [e for e in events if e.kind == "gap"]
    assert sum(e.data["lost"] for e in gaps) == lost
    # the delivered samples are the same as a run without the fault: nothing was altered
    clean, _, _ = _hold(rig, seed=9)
    assert np.array_equal(clean[seq - seq[0]]["force"], s["force"])


def test_stall_stops_telemetry_and_the_runner_aborts(rig, tmp_path):
    plan = build_plan(
        parse_procedure_text(
            'name = "hold"\n[[step]]\nkind = "hold"\nlabel = "hold"\nduration_s = 2\n'
            'cvv_current_A = 0\naccumulators = "1"\n',
            "hold.toml",
        ),
        rig,
    )
    bench = SimRig(rig, faults=["stall:at_s=0.5"], model=LinearStrut())
    with bench, pytest.raises(RigError, match="lost link"):
        run_plan(plan, bench, RunWriter(tmp_path / "stall.mcap"), watchdog_s=0.15, poll_s=0.02)
    run = load_run(tmp_path / "stall.mcap")
    assert run.samples["time_s"].iloc[-1] == pytest.approx(0.5, abs=0.051)
    assert (run.events["kind"] == "abort").any()


def test_fault_start_time_counts_from_arming(rig):
    b = SimRig(rig, faults=["dropout:channel=force,at_s=0.1"], model=LinearStrut())
    b.open()
    for _ in range(3):
        b.poll(0.01)  # not armed: nothing streams, the fault clock has not started
    b.arm()
    b.submit(HOLD)
    s, _, _ = collect(b, ended(0))
    first = np.flatnonzero(np.isnan(s["force"]))[0]
    assert (s["daq_time_ns"][first] - s["daq_time_ns"][0]) == 100_000_000


def test_runner_counts_the_lost_samples_the_file_shows(rig, tmp_path):
    plan = build_plan(
        parse_procedure_text(
            'name = "hold"\n[[step]]\nkind = "hold"\nlabel = "hold"\nduration_s = 1\n'
            'cvv_current_A = 0\naccumulators = "1"\n',
            "hold.toml",
        ),
        rig,
    )
    bench = SimRig(rig, seed=3, faults=["lost-samples:fraction=0.02"], model=LinearStrut())
    with bench:
        result = run_plan(plan, bench, RunWriter(tmp_path / "lost.mcap"))
    run = load_run(tmp_path / "lost.mcap")
    assert result.lost_samples > 0
    assert int(run.gaps["missing"].sum()) == result.lost_samples
    assert len(run.samples) == result.samples
    assert (run.events["kind"] == "gap").sum() >= 1


def test_emi_spikes_come_at_their_rate_with_their_amplitude(rig):
    # 40 spikes/s of 5 % of the load cell's 98 kN (4.9 kN): Poisson, 40/s over the hold
    s, _, events = _hold(rig, "spikes:channel=force,rate_per_s=40,amplitude_pct=5", seed=4)
    expected = 40 * s.size / rig.daq_rate_hz
    jump = np.abs(s["force"] - np.median(s["force"]))
    spikes = jump > 2e3  # the noise is 4 N: nothing else comes near
    n = int(spikes.sum())
    assert expected - 3 * expected**0.5 < n < expected + 3 * expected**0.5
    assert np.median(jump[spikes]) == pytest.approx(0.05 * 98e3, rel=0.02)
    assert any(e.kind == "fault" and e.data.get("kind") == "spikes" for e in events)


def test_drift_moves_the_zero_at_its_rate(rig):
    # 6 % of the 50 MPa range per minute = 50 kPa/s on a strut at rest
    s, _, _ = _hold(rig, "drift:channel=p_acc1_gas,rate_pct_min=6,at_s=0.5")
    t = s["daq_time_ns"] * 1e-9
    late = t > 0.6
    slope = np.polyfit(t[late], s["p_acc1_gas"][late] - s["p_acc1_oil"][late], 1)[0]
    assert slope == pytest.approx(0.06 * 50e6 / 60, rel=0.05)

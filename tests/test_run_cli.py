"""`rigctl run` as a user runs it: a real subprocess, real MCAP files read back."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from rigctl.recording import load_run
from rigctl.recording.schema import SAMPLE_FIELDS
from tests.conftest import ROOT, run_cli

SMOKE = ROOT / "procedures" / "smoke.toml"

#: a hold long enough to interrupt at wall-clock pace
LONG_HOLD = """
name = "long-hold"
description = "a hold to interrupt"
[[step]]
kind = "hold"
label = "hold"
duration_s = 30
cvv_current_A = 0.0
accumulators = "1"
"""


def _runs(out: Path) -> list[Path]:
    return sorted(out.glob("*.mcap"))


def _env() -> dict[str, str]:
    return dict(os.environ, COLUMNS="160", NO_COLOR="1", TERM="dumb")


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs")
    proc = run_cli("run", SMOKE, "--out", out, "--seed", "4")
    return proc, out


def test_smoke_run_end_to_end(smoke_run):
    proc, out = smoke_run
    assert proc.returncode == 0, proc.stderr
    files = _runs(out)
    assert len(files) == 1
    assert files[0].name.endswith("-smoke.mcap")
    assert str(files[0]) in proc.stdout.replace("\n", "")
    assert "completed" in proc.stdout
    run = load_run(files[0])
    assert run.metadata["run"]["seed"] == "4"
    assert run.metadata["backend"]["backend"] == "sim"
    assert "sim_truth" in run.metadata
    assert run.attachments["smoke.toml"] == SMOKE.read_bytes()


def test_recorded_samples_are_what_the_bench_produced(smoke_run):
    """Field by field: the same bench, seed and plan run directly give the same samples."""
    from rigctl.procedure import build_plan, load_procedure
    from rigctl.rig.config import load_rig
    from rigctl.rig.sim import SimRig

    _, out = smoke_run
    run = load_run(_runs(out)[0])
    rig = load_rig()
    plan = build_plan(load_procedure(SMOKE), rig)
    bench = SimRig(rig, seed=4)
    bench.open()
    bench.arm()
    segs = plan.trajectory_segments()
    # as the runner does: read the position once (one block at rest) before submitting
    blocks = [bench.poll(0.05).samples]
    submitted = 0
    done = 0
    for _ in range(100_000):
        while submitted < len(segs) and bench.queued < bench.queue_depth:
            bench.submit(segs[submitted])
            submitted += 1
        block = bench.poll(0.05)
        blocks.append(block.samples)
        done += sum(1 for e in block.events if e.kind == "segment_end")
        if done == len(segs):
            break
    direct = np.concatenate(blocks)
    recorded = run.samples
    assert len(recorded) >= direct.size  # plus the settle after the safe state
    for name, *_ in SAMPLE_FIELDS:
        got = recorded[name].to_numpy()[: direct.size]
        want = direct[name]
        assert np.array_equal(got, want, equal_nan=True), name
    # the segments table: one row per plan segment, with the plan's values and the bench's
    # timing (start of segment i+1 == end of segment i)
    segs_df = run.segments
    assert list(segs_df["index"]) == [s.index for s in plan.segments]
    for seg, (_, row) in zip(plan.segments, segs_df.iterrows(), strict=True):
        assert row["kind"] == seg.kind
        assert row["target_m"] == pytest.approx(seg.target_m)
        assert row["cvv_current_A"] == pytest.approx(seg.cvv_current_A)
        assert bool(row["valve2"]) == seg.valve2
        assert row["t_end_s"] - row["t_start_s"] == pytest.approx(seg.duration_s, abs=1e-3)
    assert np.allclose(segs_df["t_start_s"].to_numpy()[1:], segs_df["t_end_s"].to_numpy()[:-1])


def test_static_force_at_the_charge_position(smoke_run):
    # before the first stroke the strut sits at the charge position with accumulator 1 only:
    # force = p_charge,1 · A (truth: 6.42 MPa on the 32 mm piston = 5.163 kN), no friction at rest
    from rigctl.rig.config import load_rig

    _, out = smoke_run
    run = load_run(_runs(out)[0])
    truth = load_rig().sim_truth
    expected = truth.acc1_charge_pressure_Pa * truth.piston_area_m2
    assert expected == pytest.approx(5163.5, abs=1.0)
    first = run.samples[run.samples["time_s"] < 0.005]
    assert first["force"].mean() == pytest.approx(expected, rel=0.01)
    assert first["p_strut"].mean() == pytest.approx(truth.acc1_charge_pressure_Pa, rel=0.01)


def test_plan_refusal_moves_nothing(tmp_path):
    proc_file = tmp_path / "too-fast.toml"
    proc_file.write_text(
        'name = "too-fast"\n[[step]]\nkind = "cycle"\nlabel = "fast"\n'
        "between_mm = [-20, 20]\nvelocity_mm_s = 5000\naccel_m_s2 = 5.0\n"
    )
    out = tmp_path / "runs"
    proc = run_cli("run", proc_file, "--out", out)
    assert proc.returncode != 0
    assert "refused" in proc.stderr or "velocity" in proc.stderr
    assert not out.exists() or not _runs(out)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--fault", "leak:acc=1"], "unknown fault kind"),
        (["--fault", "dropout:channel=nowhere"], "unknown channel"),
        (["--charge-record", "missing.json"], "not found"),
        (["--interface", "virtual"], "apply only to --backend can"),
        (["--backend", "teleport"], "unknown backend"),
    ],
)
def test_bad_input_is_an_error_before_anything_moves(tmp_path, args, message):
    out = tmp_path / "runs"
    proc = run_cli("run", SMOKE, "--out", out, *args, cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert message in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not out.exists() or not _runs(out)


def test_invalid_charge_record_json(tmp_path):
    bad = tmp_path / "charge.json"
    bad.write_text('{"operator": "A. N.", ')
    proc = run_cli("run", SMOKE, "--out", tmp_path / "runs", "--charge-record", bad)
    assert proc.returncode == 2
    assert "not valid JSON" in proc.stderr
    bad.write_text(json.dumps({"model_overrides": {"acc1_charge_pressure_Pa": -1.0}}))
    proc = run_cli("run", SMOKE, "--out", tmp_path / "runs", "--charge-record", bad)
    assert proc.returncode == 2
    assert "acc1_charge_pressure_Pa" in proc.stderr
    assert not _runs(tmp_path / "runs") if (tmp_path / "runs").exists() else True


def test_limit_abort_exits_4_with_a_finished_file_and_the_charge_record(tmp_path):
    record = {
        "operator": "A. N.",
        "status": "complete",
        "model_overrides": {"acc2_charge_pressure_Pa": 6.45e6},
    }
    charge = tmp_path / "charge.json"
    charge.write_text(json.dumps(record, indent=1))
    hold = tmp_path / "hold.toml"
    hold.write_text(LONG_HOLD.replace("duration_s = 30", "duration_s = 2"))
    out = tmp_path / "runs"
    proc = run_cli(
        "run", hold, "--out", out, "--charge-record", charge,
        "--fault", "over-pressure:peak_MPa=45,at_s=0.5",
    )  # fmt: skip
    assert proc.returncode == 4, proc.stderr
    assert "limit exceeded" in proc.stderr
    assert "aborted" in proc.stderr
    run = load_run(_runs(out)[0])
    assert run.metadata["gas_charge"]["json"] == charge.read_text()  # stored whole
    kinds = list(run.events["kind"])
    assert kinds.index("fault") < kinds.index("limit") < kinds.index("abort")
    # the actuator was held where it was (the excursion had pushed it back a little): after
    # the abort the setpoint changes once, to that position, and stays
    t_abort = run.events.loc[run.events["kind"] == "abort", "t_s"].iloc[0]
    after = run.samples[run.samples["time_s"] >= t_abort]
    assert int((after["setpoint"].diff().abs() > 1e-12).sum()) <= 1
    assert abs(after["setpoint"].iloc[-1] - after["displacement"].iloc[-1]) < 1e-3
    # the measured coil current: 0 A within the current monitor's noise
    assert np.allclose(after["cvv_current"], 0, atol=0.005)


def _start_realtime(tmp_path: Path) -> tuple[subprocess.Popen[str], Path]:
    hold = tmp_path / "hold.toml"
    hold.write_text(LONG_HOLD)
    out = tmp_path / "runs"
    p = subprocess.Popen(
        [sys.executable, "-m", "rigctl", "run", str(hold), "--out", str(out), "--realtime"],
        cwd=ROOT,
        env=_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    return p, out


def _wait_for_samples(out: Path, p: subprocess.Popen[str], min_bytes: int) -> Path:
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        files = _runs(out) if out.exists() else []
        if files and files[0].stat().st_size >= min_bytes:
            return files[0]
        if p.poll() is not None:
            pytest.fail(f"rigctl run ended early: {p.communicate()}")
        time.sleep(0.1)
    p.kill()
    pytest.fail("no run file appeared")


def test_sigint_to_a_realtime_run(tmp_path):
    p, out = _start_realtime(tmp_path)
    try:
        path = _wait_for_samples(out, p, 1)
        time.sleep(1.5)  # some samples at wall-clock pace
        p.send_signal(signal.SIGINT)
        time.sleep(0.05)
        p.send_signal(signal.SIGINT)  # an impatient second Ctrl-C
        _, stderr = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 130, stderr
    assert "interrupted" in stderr
    assert "the file is finished and readable" in stderr  # the operator is told it survived
    run = load_run(path)
    assert run.metadata["recording"]["closed"].startswith("run aborted")
    assert (run.events["kind"] == "abort").any()
    assert 0.5 < run.samples["time_s"].iloc[-1] < 30


@pytest.mark.skipif(not hasattr(signal, "SIGHUP"), reason="no SIGHUP on this platform")
def test_sighup_a_closed_terminal_stops_the_run_the_orderly_way(tmp_path):
    # the operator's ssh session drops: before, the process died with the bench moving and the
    # file without a footer (needing rigctl recover)
    p, out = _start_realtime(tmp_path)
    try:
        path = _wait_for_samples(out, p, 1)
        time.sleep(1.0)
        p.send_signal(signal.SIGHUP)
        _, stderr = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 130, stderr
    assert "SIGHUP" in stderr
    run = load_run(path)  # a complete file: it has its footer
    assert (run.events["kind"] == "abort").any()
    safe = run.events[run.events["message"].str.startswith("safe state")]
    assert len(safe) == 1

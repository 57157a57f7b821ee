"""`rigctl run --backend can` end to end through the CLI, with the simulated bench as a node on
the virtual bus; the MCAP file read back."""

from __future__ import annotations

import numpy as np
import pytest

from rigctl.recording import load_run
from rigctl.rig.can import backend as can_backend
from rigctl.rig.config import default_rig_path
from tests.can.conftest import NO_ANSWER_S
from tests.conftest import run_cli, run_cli_process

PROCEDURE = """
name = "can-short"
description = "two short strokes and an SV10 switch in mid-stroke, about 3 s"

[defaults]
accel_m_s2 = 5.0
dwell_s = 0.2
cvv_current_A = 0.6
accumulators = "1"

[[step]]
kind = "cycle"
label = "0.6 A, accumulator 1"
between_mm = [-10, 10]
velocity_mm_s = 100

[[step]]
kind = "stroke"
label = "valve switch mid-stroke"
from_mm = -10
to_mm = 10
velocity_mm_s = 100

[[step.switch]]
at_mm = 0
accumulators = "both"

[[step]]
kind = "move"
label = "back"
to_mm = 0
"""


@pytest.fixture
def procedure(tmp_path):
    path = tmp_path / "can-short.toml"
    path.write_text(PROCEDURE)
    return path


def _args(procedure, out, channel, *extra):
    return (
        "run", procedure, "--backend", "can", "--interface", "virtual", "--channel", channel,
        "--with-sim-node", "--out", out, *extra,
    )  # fmt: skip


@pytest.mark.realtime
def test_run_over_can_records_everything(procedure, tmp_path, channel):
    out = tmp_path / "runs"
    # a real process: host and node exchange frames in real time, not inside the test session's
    # interpreter (its other threads and its garbage collector). The rig's watchdog is 1 s, as
    # relaxed_rig's: the in-process node shares the host's interpreter, whose threads can wait
    # more than 100 ms for it on a shared machine (seen at load 1); the watchdogs themselves are
    # measured at 100 ms in test_faults.py
    rig = tmp_path / "rig.toml"
    rig.write_text(
        default_rig_path().read_text().replace("\n[can]\n", "\n[can]\nwatchdog_ms = 1000\n", 1)
    )
    r = run_cli_process(
        *_args(procedure, out, channel, "--log-frames", "--seed", "4", "--rig", rig)
    )
    assert r.returncode == 0, r.stderr
    files = list(out.glob("*.mcap"))
    assert len(files) == 1 and str(files[0].name) in r.stdout
    run = load_run(files[0])
    s = run.samples
    assert len(s) > 2000  # about 3 s at 2 kHz
    seq = s["seq"].to_numpy(np.int64)
    assert (np.diff(seq) == 1).all() and run.gaps.empty  # nothing lost on a healthy link
    assert (np.diff(s["daq_time_ns"].to_numpy()) == 500_000).all()
    assert (s["host_time_ns"].to_numpy() > 0).all()
    # the switch in mid-stroke reached the bench: valve 2 energised during the last strokes
    assert s["valve2"].iloc[0] == 0 and s["valve2"].max() == 1
    assert np.nanmax(s["displacement"]) == pytest.approx(0.010, abs=1e-3)
    assert run.metadata["backend"]["backend"] == "can"
    assert run.metadata["backend"]["bus_load_worst_case_pct"] == "69.1"
    ends = run.events[run.events["kind"] == "segment_end"]
    assert len(ends) == len(run.segments) > 0
    note = run.events[run.events["message"].str.startswith("CAN clocks")]
    assert len(note) == 1
    # raw frames: sample packets received and heartbeats sent, with host times
    f = run.frames
    assert len(f) > 5 * len(s) // 2 * 0.9
    assert {0x011, 0x100, 0x104, 0x020} <= set(f["arbitration_id"])
    assert set(f["direction"]) == {"rx", "tx"}


@pytest.mark.realtime
def test_stalled_node_aborts_the_run_and_keeps_the_file(procedure, tmp_path, channel):
    out = tmp_path / "runs"
    r = run_cli_process(*_args(procedure, out, channel, "--fault", "can-stall:at_s=0.1"))
    assert r.returncode == 3, r.stdout + r.stderr
    # the stall is caught by whichever wait notices it first: the telemetry watchdog while the
    # node owes samples, or the acknowledgement of a command sent just before it stalled
    stalls = ("no telemetry from the node", "the node stopped answering")
    assert any(text in r.stderr for text in stalls), r.stderr
    assert "Traceback" not in r.stderr
    (path,) = out.glob("*.mcap")
    run = load_run(path)
    assert len(run.samples) > 50  # what came before the stall is all there
    assert (run.events["kind"] == "abort").any()


def test_no_node_on_the_channel_is_a_clear_error(procedure, tmp_path, channel, monkeypatch):
    # in this interpreter (run_cli), the host's wait for an answer (2 s) cut short
    monkeypatch.setattr(can_backend, "ANSWER_TIMEOUT_S", NO_ANSWER_S)
    r = run_cli(
        "run", procedure, "--backend", "can", "--interface", "virtual", "--channel", channel,
        "--out", tmp_path,
    )  # fmt: skip
    assert r.returncode == 3
    assert "no bench node on CAN virtual:" in r.stderr and "Traceback" not in r.stderr

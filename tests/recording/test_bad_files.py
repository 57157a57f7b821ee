"""Files that are not complete run files: a clear ``RecordingError`` from ``load_run`` and a
one-line error with a non-zero exit from ``rigctl inspect`` (never a traceback); the file of a
killed `rigctl run`, recovered and analysed."""

from __future__ import annotations

import json
import struct
from pathlib import Path

import pytest
from mcap.writer import Writer

from rigctl.errors import RecordingError
from rigctl.recording import load_run
from tests.conftest import run_cli
from tests.recording._samples import write_run

MAGIC = b"\x89MCAP0\r\n"


def _good(tmp_path: Path) -> bytes:
    path = tmp_path / "good.mcap"
    write_run(path, seconds=2.0)
    return path.read_bytes()


def _bad_record_length(data: bytes) -> bytes:
    # the header record's length claims more bytes than the file has
    return data[:9] + struct.pack("<Q", 2**40) + data[17:]


def _no_samples_channel(path: Path) -> None:
    with open(path, "wb") as stream:
        writer = Writer(stream)
        writer.start()
        schema = writer.register_schema("x", "jsonschema", b"{}")
        channel = writer.register_channel("/other", "json", schema)
        writer.add_message(channel, 1, b"{}", 1)
        writer.finish()


CASES = {
    "empty": (lambda p, good: p.write_bytes(b""), "empty file"),
    "text": (lambda p, good: p.write_text("time,force\n0,1\n"), "not an MCAP file"),
    "truncated": (lambda p, good: p.write_bytes(good[: len(good) // 2]), "rigctl recover"),
    "no_footer_magic": (lambda p, good: p.write_bytes(good[:-3]), "truncated"),
    "bad_length": (lambda p, good: p.write_bytes(_bad_record_length(good)), "malformed"),
    "bad_footer": (
        lambda p, good: p.write_bytes(good[:-37] + b"\x02" + bytes(28) + good[-8:]),
        "malformed",
    ),
    "no_samples": (lambda p, good: _no_samples_channel(p), "no /rig/samples channel"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_load_run_refuses_with_the_file_and_the_reason(tmp_path, case):
    make, reason = CASES[case]
    path = tmp_path / f"{case}.mcap"
    make(path, _good(tmp_path))
    with pytest.raises(RecordingError, match=reason) as info:
        load_run(path)
    assert info.value.file == path


def test_load_run_on_a_missing_file_or_a_directory(tmp_path):
    with pytest.raises(RecordingError, match="no such file"):
        load_run(tmp_path / "nothing.mcap")
    with pytest.raises(RecordingError, match="not a file"):
        load_run(tmp_path)


@pytest.mark.parametrize("case", ["empty", "text", "truncated", "bad_length", "missing"])
def test_inspect_gives_one_clear_line_and_a_nonzero_exit(tmp_path, case):
    path = tmp_path / f"{case}.mcap"
    reason = "no such file"
    if case != "missing":
        make, reason = CASES[case]
        make(path, _good(tmp_path))
    result = run_cli("inspect", path, timeout=120)
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    first = result.stderr.strip().splitlines()[0]
    assert first.startswith("error:") and str(path.name) in first
    assert reason in result.stderr
    assert result.stdout == ""


def test_inspect_shows_a_good_run_and_json(tmp_path):
    path = tmp_path / "good.mcap"
    write_run(path, seconds=2.0)
    result = run_cli("inspect", path, timeout=120)
    assert result.returncode == 0, result.stderr
    out = result.stdout
    for text in (
        "/rig/samples",
        "rigctl_msgs/msg/Sample",
        "4000",
        "2000.0 Hz",
        "force [N]",
        "procedure",
        "sha256=abab",
        "segments (4)",
        "+100.0",
        "gaps: none",
    ):
        assert text in out, text  # fmt: skip
    result = run_cli("inspect", path, "--json", timeout=120)
    assert result.returncode == 0, result.stderr
    info = json.loads(result.stdout)
    assert info["samples"] == 4000
    assert info["sample_rate_Hz"] == pytest.approx(2000.0)
    assert [s["index"] for s in info["segments"]] == [0, 1, 2, 3]
    assert info["segments"][1]["velocity_m_s"] == -0.1
    assert info["segments"][3]["t_end_s"] is None  # the last one has no end marker
    assert {c["topic"]: c["messages"] for c in info["channels"]}["/rig/segments"] == 7
    assert info["metadata"]["rig"]["name"] == "test rig"
    assert info["units"]["p_strut"] == "Pa"


def test_recover_command_prints_the_report_and_writes_the_file(tmp_path):
    good = _good(tmp_path)
    path = tmp_path / "killed.mcap"
    path.write_bytes(good[: len(good) * 3 // 4])
    out = tmp_path / "fixed.mcap"
    result = run_cli("recover", path, "--out", out, timeout=120)
    assert result.returncode == 0, result.stderr
    assert "samples kept" in result.stdout and str(out.name) in result.stdout
    assert len(load_run(out).samples) > 0
    again = run_cli("recover", path, "--out", out, timeout=120)
    assert again.returncode == 2 and "refusing to overwrite" in again.stderr
    assert "Traceback" not in again.stderr


def test_sigkill_of_rigctl_run_then_rigctl_recover(tmp_path):
    """The whole path a user takes: a real run on the simulated bench at wall-clock pace is
    killed; `rigctl recover` rebuilds what was on disk, the result loads with complete chunks
    only, and `rigctl analyze` counts the planned segments that never ran. (One killed run
    for the three: each `rigctl run` process costs ~3.5 s of CPU before its first sample.)"""
    import signal
    import subprocess
    import sys
    import time

    import numpy as np

    from rigctl.procedure import build_plan, load_procedure
    from rigctl.rig.config import load_rig
    from tests.conftest import ROOT

    procedure = ROOT / "procedures" / "smoke.toml"
    planned = len(build_plan(load_procedure(procedure), load_rig()).segments)
    out = tmp_path / "runs"
    child = subprocess.Popen(
        [sys.executable, "-m", "rigctl", "run", procedure, "--out", out, "--realtime",
         "--no-progress"],
        cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 120
        files: list[Path] = []
        # wait until about two one-second chunks are on disk (2 kHz: ~85 B per sample)
        while time.monotonic() < deadline:
            files = sorted(out.glob("*.mcap")) if out.exists() else []
            if files and files[0].stat().st_size > 2 * 2000 * 85:
                break
            assert child.poll() is None, "rigctl run ended before it could be killed"
            time.sleep(0.05)
        child.send_signal(signal.SIGKILL)
    finally:
        child.kill()
        child.wait()
    assert files, "rigctl run wrote no file"
    killed = files[0]
    refused = run_cli("inspect", killed, timeout=120)
    assert refused.returncode == 2 and "rigctl recover" in refused.stderr
    fixed = tmp_path / "recovered.mcap"
    result = run_cli("recover", killed, "--out", fixed, "--json", timeout=120)
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert Path(report["destination"]) == fixed
    assert report["chunks_kept"] >= 2 and report["span_s"] >= 1.0
    run = load_run(fixed)
    assert len(run.samples) == report["samples_kept"]
    assert run.metadata["procedure"]["name"] == "smoke"
    assert run.gaps.empty
    assert not run.segments.empty
    assert run.samples["time_s"].iloc[-1] >= 1.0
    seq = run.samples["seq"].to_numpy().astype(np.int64)
    assert (np.diff(seq) == 1).all()  # complete chunks only, nothing invented
    # what ran and what never did: the analysis' own finding (the same without figures)
    started = len(run.segments)
    assert 0 < started < planned
    res = run_cli("analyze", fixed, "--out", tmp_path / "an", "--no-model", "--no-figures")
    assert res.returncode == 0, res.stderr
    assert f"{planned - started} of {planned} planned segments never ran" in res.stderr

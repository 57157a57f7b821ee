"""The live view's isolation from the run, and its Foxglove layout.

The end-to-end tests (real clients against a real `rigctl run --live`) are in
``tests/test_run_live.py``; here: a tap or a live server that fails, or cannot keep up, never
reaches the run loop, and the shipped layout is the one the code makes.
"""

from __future__ import annotations

import json
import time

import numpy as np
import pytest

from rigctl.procedure import build_plan, parse_procedure_text
from rigctl.procedure.runner import run_plan
from rigctl.recording import RunWriter, load_run
from rigctl.recording.schema import SAMPLE_DTYPE, SAMPLES_TOPIC
from rigctl.rig.config import load_rig
from tests.conftest import ROOT
from tests.helpers.mock_rig import MockRig

foxglove = pytest.importorskip("foxglove", reason="the live extra: pip install 'rigctl[live]'")

from rigctl.recording import live  # noqa: E402

TINY = """
name = "tiny"
description = "two short strokes"
[defaults]
accel_m_s2 = 5.0
dwell_s = 0.1
cvv_current_A = 0.4
accumulators = "1"
[[step]]
kind = "cycle"
label = "cycle"
between_mm = [-5, 5]
velocity_mm_s = 50
"""


class BrokenTap:
    """A tap that raises on everything it is handed, and on close."""

    def __init__(self) -> None:
        self.calls = 0

    def _fail(self, *args):
        self.calls += 1
        raise RuntimeError("the live view broke")

    write_samples = write_segment = write_event = write_command = _fail

    def close(self):
        raise RuntimeError("and cannot even close")


class CountingTap:
    """A tap that keeps how many records of each kind it was handed."""

    def __init__(self) -> None:
        self.samples = 0
        self.records = {"segment": 0, "event": 0, "command": 0}

    def write_samples(self, block, host_time_ns):
        self.samples += len(block)

    def write_segment(self, record):
        self.records["segment"] += 1

    def write_event(self, record):
        self.records["event"] += 1

    def write_command(self, record):
        self.records["command"] += 1

    def close(self):
        return {"tap": {"samples": str(self.samples)}}


def test_a_tap_that_raises_never_reaches_the_run(tmp_path):
    rig = load_rig()
    plan = build_plan(parse_procedure_text(TINY, "tiny.toml"), rig)
    broken, counting = BrokenTap(), CountingTap()
    with MockRig(rig) as bench:
        result = run_plan(plan, bench, RunWriter(tmp_path / "run.mcap"), taps=(broken, counting))
    assert result.ok
    assert broken.calls == 1  # handed the first record, then nothing more
    run = load_run(tmp_path / "run.mcap")
    assert len(run.samples) == result.samples == counting.samples
    # the other tap was handed every record the file has, and its metadata is in the file
    assert counting.records == {
        "segment": 2 * len(run.segments),
        "event": len(run.events),
        "command": len(run.commands),
    }
    assert run.metadata["tap"] == {"samples": str(result.samples)}
    assert run.metadata["recording"]["closed"] == "normally"


def _block(n: int, start: int = 0) -> tuple[np.ndarray, np.ndarray]:
    block = np.zeros(n, dtype=SAMPLE_DTYPE)
    block["seq"] = np.arange(start, start + n)
    block["daq_time_ns"] = block["seq"].astype(np.int64) * 500_000
    return block, block["daq_time_ns"] + 1_700_000_000_000_000_000


def test_a_live_view_that_cannot_keep_up_never_blocks_the_run():
    """Not started, nothing takes from its queue: hand-overs beyond QUEUE_BLOCKS are counted
    as not streamed, said once, and return at once."""
    warnings: list[str] = []
    server = live.LiveServer(2000.0, port=0, warn=warnings.append)
    n_blocks = live.QUEUE_BLOCKS + 200
    t0 = time.perf_counter()
    for i in range(n_blocks):
        server.write_samples(*_block(100, 100 * i))
        server.write_event({"daq_time_ns": i, "kind": "note", "message": "x", "severity": "info"})
    elapsed = time.perf_counter() - t0
    assert elapsed < 5.0  # no hand-over waited (2448 of them, each a copy of 100 samples)
    assert len(warnings) == 1 and "fell behind" in warnings[0]
    assert "recording goes on" in warnings[0]
    # queued: the first QUEUE_BLOCKS hand-overs (half blocks of 100 samples, half events);
    # every message after them is counted as not streamed
    kept = live.QUEUE_BLOCKS // 2
    assert server.not_streamed == {
        SAMPLES_TOPIC: 100 * (n_blocks - kept),
        "/rig/events": n_blocks - kept,
    }
    assert server.close(timeout_s=0.1)["live"]["failure"].startswith("the live view fell behind")


def test_a_failing_send_is_one_warning_and_the_rest_is_counted():
    """A started server whose sample channel fails on send."""

    class FailingChannel:
        def has_sinks(self):
            return True

        def log(self, data, log_time=None):
            raise OSError("the network went away")

        def id(self):
            return 999

    warnings: list[str] = []
    server = live.LiveServer(2000.0, port=0, warn=warnings.append).start()
    try:
        server._channels[SAMPLES_TOPIC] = FailingChannel()
        for i in range(5):
            server.write_samples(*_block(100, 100 * i))
        deadline = time.monotonic() + 10
        while server.failure is None and time.monotonic() < deadline:
            time.sleep(0.01)
        report = server.close()["live"]
    finally:
        server.stop(linger_s=0)
    assert len(warnings) == 1 and "the network went away" in warnings[0]
    assert "the network went away" in report["failure"]
    assert json.loads(report["not_streamed"])[SAMPLES_TOPIC] == 500
    assert any("network went away" in line for line in server.report())


def test_the_backlog_holds_ten_seconds_at_the_daq_rate():
    server = live.LiveServer(2000.0, port=0)
    assert server.backlog == 2000 * live.BACKLOG_S + 1024
    decimated = live.LiveServer(2000.0, port=0, every=20)
    assert decimated.backlog == 2000 * live.BACKLOG_S * (1 + 1 / 20) + 1024


@pytest.mark.parametrize(("hz", "k"), [(100.0, 20), (1000.0, 2), (7.0, 286)])
def test_decimation_keeps_every_kth_sample(hz, k):
    assert live.decimation(2000.0, hz) == k


@pytest.mark.parametrize("hz", [0.0, -5.0, 1001.0, 2000.0])
def test_decimation_outside_the_daq_rate_is_refused(hz):
    from rigctl.errors import ConfigError

    with pytest.raises(ConfigError, match="at most half the DAQ rate"):
        live.decimation(2000.0, hz)


def test_the_shipped_layout_is_the_one_the_code_makes():
    shipped = (ROOT / "docs" / "foxglove-layout.json").read_text()
    assert shipped == live.foxglove_layout(), "run: python -m rigctl.recording.live > docs/..."


def _panels(node):
    if node.get("type") == "panel":
        yield node
    for item in node.get("items", ()):
        yield from _panels(item["content"])


def test_the_layout_shows_what_the_bench_engineer_watches():
    layout = json.loads(live.foxglove_layout())
    panels = {p.get("title"): p for p in _panels(layout["content"])}
    plotted = {
        title: [s["value"] for s in p["config"]["paths"]]
        for title, p in panels.items()
        if p["panelType"] == "Plot"
    }
    assert plotted["Force"] == ["/rig/samples.force"]
    assert plotted["Pressures"] == [
        f"/rig/samples.{name}"
        for name in ("p_strut", "p_acc1_oil", "p_acc1_gas", "p_acc2_oil", "p_acc2_gas")
    ]
    assert plotted["CVV current"] == ["/rig/samples.cvv_current"]
    # the F–D loop: force against displacement, not against time
    fd = panels["F–D"]["config"]
    assert fd["xAxisVal"] == "custom" and fd["xAxisPath"]["value"] == "/rig/samples.displacement"
    assert plotted["F–D"] == ["/rig/samples.force"]
    # the event log: the user script's output in a Log panel, the script reading /rig/events
    assert panels["Events"]["panelType"] == "Log"
    assert panels["Events"]["config"]["topicToRender"] == live.EVENT_LOG_TOPIC
    (script,) = layout["userScripts"].values()
    assert 'inputs = ["/rig/events"]' in script["sourceCode"]
    assert f'output = "{live.EVENT_LOG_TOPIC}"' in script["sourceCode"]
    # every sample field the plots name exists
    fields = set(SAMPLE_DTYPE.names)
    for paths in plotted.values():
        assert {p.split(".", 1)[1] for p in paths} <= fields

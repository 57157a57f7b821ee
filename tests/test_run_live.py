"""`rigctl run --live`: real Foxglove WebSocket clients on loopback against a real run.

The clients below speak the Foxglove WebSocket protocol (subprotocol ``foxglove.sdk.v1``:
``serverInfo`` and ``advertise`` as JSON text, ``subscribe`` from the client, binary message
data ``0x01 | uint32 subscription id | uint64 log time | payload``, all little-endian) through
the ``websockets`` package; they share no code with rigctl or the foxglove SDK. What they
receive is compared with the MCAP file of the same run, read with the ``mcap`` package's own
reader (not rigctl's).
"""

from __future__ import annotations

import json
import os
import socket
import struct
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("foxglove", reason="the live view's extra: pip install 'rigctl[live]'")
websockets_sync = pytest.importorskip("websockets.sync.client")

from tests.conftest import ROOT, run_cli, run_cli_process  # noqa: E402

pytestmark = pytest.mark.slow

#: a stroke and a hold, 4.9 s of plan: long enough at wall-clock pace, on a busy machine, for
#: a client to join late (after 1 s) and one to leave mid-run, short enough for the suite
TINY = """
name = "live-tiny"
description = "a short stroke and a hold, for the live view's tests"
[defaults]
accel_m_s2 = 2.0
dwell_s = 0.2
cvv_current_A = 0.6
accumulators = "1"
[[step]]
kind = "cycle"
label = "stroke"
between_mm = [-5, 5]
velocity_mm_s = 20
[[step]]
kind = "hold"
label = "hold"
duration_s = 3.0
"""

SAMPLES = "/rig/samples"
DECIMATED = "/rig/samples/decimated"
JSON_TOPICS = ("/rig/segments", "/rig/events", "/rig/commands")
#: the decimated rate asked for: every 20th sample of the packaged rig's 2000 Hz
LIVE_HZ = 100.0
EVERY = 20


class Client(threading.Thread):
    """A Foxglove WebSocket client in a thread: subscribes to ``topics`` once they are
    advertised, keeps (log time, payload) per topic until the server closes the connection,
    or, with ``drop_after``, drops the TCP connection without a goodbye after that many
    samples."""

    def __init__(self, url: str, topics: tuple[str, ...], drop_after: int | None = None) -> None:
        super().__init__(daemon=True)
        self.url = url
        self.topics = topics
        self.drop_after = drop_after
        self.received: dict[str, list[tuple[int, bytes]]] = {t: [] for t in topics}
        self.subscribed = threading.Event()
        self.error: BaseException | None = None
        self.advertised: dict[str, dict] = {}

    def samples(self) -> int:
        return len(self.received.get(SAMPLES, ()))

    def run(self) -> None:
        try:
            self._run()
        except BaseException as exc:  # reported by the test
            self.error = exc

    def _run(self) -> None:
        from websockets.exceptions import ConnectionClosed

        with websockets_sync.connect(
            self.url, subprotocols=["foxglove.sdk.v1"], max_size=None, open_timeout=30
        ) as ws:
            by_sub: dict[int, str] = {}
            while len(self.advertised) < len(self.topics):
                msg = json.loads(ws.recv(timeout=30))
                if msg["op"] == "advertise":
                    for ch in msg["channels"]:
                        if ch["topic"] in self.topics:
                            self.advertised[ch["topic"]] = ch
            subs = []
            for i, topic in enumerate(self.topics, start=1):
                subs.append({"id": i, "channelId": self.advertised[topic]["id"]})
                by_sub[i] = topic
            ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
            self.subscribed.set()
            while True:
                try:
                    msg = ws.recv(timeout=60)
                except ConnectionClosed:
                    return
                if isinstance(msg, str):
                    continue
                assert msg[0] == 0x01, msg[:1]
                sub, log_time = struct.unpack_from("<IQ", msg, 1)
                self.received[by_sub[sub]].append((log_time, bytes(msg[13:])))
                if self.drop_after is not None and self.samples() >= self.drop_after:
                    ws.socket.shutdown(socket.SHUT_RDWR)  # gone, no close handshake
                    ws.socket.close()
                    return


def _mcap_messages(path: Path, publish: bool = False) -> dict[str, list[tuple[int, int, bytes]]]:
    """(log time, sequence, payload) per topic, in file order, by the mcap package's reader;
    with ``publish`` the publish time instead of the log time."""
    from mcap.reader import make_reader

    out: dict[str, list[tuple[int, int, bytes]]] = {}
    with open(path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages(log_time_order=False):
            t = message.publish_time if publish else message.log_time
            out.setdefault(channel.topic, []).append((t, message.sequence, bytes(message.data)))
    return out


def _mcap_metadata(path: Path) -> dict[str, dict[str, str]]:
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        return {m.name: dict(m.metadata) for m in make_reader(f).iter_metadata()}


def _wait_for(predicate, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.01)


@dataclass
class LiveRun:
    returncode: int
    stdout: str
    stderr: str
    files: list[Path]
    first: Client
    dropper: Client
    late: Client


@pytest.fixture(scope="module")
def live_run(tmp_path_factory):
    """One real `rigctl run --live` at wall-clock pace with three clients: one that is there
    from the start (the run waits for it), one that drops mid-run, one that joins late."""
    tmp = tmp_path_factory.mktemp("live")
    proc_file = tmp / "live-tiny.toml"
    proc_file.write_text(TINY)
    out = tmp / "runs"
    cmd = [sys.executable, "-m", "rigctl", "run", str(proc_file), "--out", str(out)]
    cmd += ["--seed", "7", "--realtime", "--no-progress", "--live", "--live-port", "0"]
    cmd += ["--live-rate", f"{LIVE_HZ:g}", "--live-wait", "120"]
    env = dict(os.environ, COLUMNS="200", NO_COLOR="1", TERM="dumb")
    proc = subprocess.Popen(
        cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(proc.stderr), daemon=True)
    reader.start()
    try:
        _wait_for(lambda: any("live view: ws://" in line for line in lines), 240, "the address")
        line = next(line for line in lines if "live view: ws://" in line)
        url = line.split("live view: ", 1)[1].split()[0]
        first = Client(url, (SAMPLES, DECIMATED, *JSON_TOPICS))
        first.start()
        first.subscribed.wait(30)
        dropper = Client(url, (SAMPLES,), drop_after=400)
        dropper.start()
        # a second of the run on the wall clock (the bench is paced to it), not 2000 samples
        # read by the first client, which may lag behind the run on a busy machine
        _wait_for(lambda: first.samples() > 0 or not first.is_alive(), 120, "the first sample")
        time.sleep(1.0)
        late = Client(url, (SAMPLES, "/rig/events"))
        late.start()
        stdout, _ = proc.communicate(timeout=240)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    reader.join(10)
    for c in (first, dropper, late):
        c.join(30)
    return LiveRun(
        proc.returncode, stdout, "".join(lines), sorted(out.glob("*.mcap")), first, dropper, late
    )


def test_a_client_there_from_the_start_gets_every_message_of_the_file(live_run):
    run = live_run
    assert run.returncode == 0, run.stderr
    assert run.first.error is None, run.first.error
    assert len(run.files) == 1
    mcap = _mcap_messages(run.files[0])
    file_samples = mcap[SAMPLES]
    got = run.first.received[SAMPLES]
    # the count and every value: the payloads are the file's, byte for byte
    assert len(got) == len(file_samples) > 9000
    assert [p for _, p in got] == [p for _, _, p in file_samples]
    # the times are the file's log times (DAQ time on the file's UTC time base), exactly
    live_t = np.array([t for t, _ in got], dtype=np.int64)
    file_t = np.array([t for t, _, _ in file_samples], dtype=np.int64)
    assert np.array_equal(live_t, file_t)
    # ... which is the wall clock of the run (to within the start's few seconds)
    started = _mcap_metadata(run.files[0])["run"]["started_utc"]
    from datetime import datetime

    start_ns = int(datetime.fromisoformat(started).timestamp() * 1e9)
    assert abs(live_t[0] - start_ns) < 60e9
    # the decimated channel: exactly the file's samples whose seq is a multiple of 20
    expected = [p for _, seq, p in file_samples if seq % EVERY == 0]
    assert [p for _, p in run.first.received[DECIMATED]] == expected
    assert len(expected) == pytest.approx(len(file_samples) / EVERY, abs=2)
    # segments, events and commands: the file's JSON records, in the same order
    for topic in JSON_TOPICS:
        assert run.first.received[topic] == [(t, p) for t, _, p in mcap[topic]], topic
        assert mcap[topic], topic


def test_the_live_channels_are_the_files(live_run):
    run = live_run
    from mcap.reader import make_reader

    with open(run.files[0], "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    by_topic = {c.topic: c for c in summary.channels.values()}
    for topic in (SAMPLES, *JSON_TOPICS):
        live = run.first.advertised[topic]
        channel = by_topic[topic]
        schema = summary.schemas[channel.schema_id]
        assert live["encoding"] == channel.message_encoding
        assert live["schemaName"] == schema.name
        assert live["schemaEncoding"] == schema.encoding
        assert live["schema"] == schema.data.decode()
        assert json.loads(live["metadata"]["units"]) == json.loads(channel.metadata["units"])
    decimated = run.first.advertised[DECIMATED]
    assert decimated["schemaName"] == run.first.advertised[SAMPLES]["schemaName"]
    assert "every 20th sample" in decimated["metadata"]["decimation"]


def test_a_late_client_gets_the_rest_of_the_run_without_a_gap(live_run):
    run = live_run
    assert run.returncode == 0, run.stderr
    assert run.late.error is None, run.late.error
    file_samples = [p for _, _, p in _mcap_messages(run.files[0])[SAMPLES]]
    got = [p for _, p in run.late.received[SAMPLES]]
    assert 0 < len(got) < len(file_samples) - 1000  # it joined after the first second
    start = file_samples.index(got[0])
    assert got == file_samples[start:]  # contiguous up to the last sample of the file


def test_a_client_that_drops_mid_run_changes_nothing(live_run):
    run = live_run
    assert run.returncode == 0, run.stderr
    assert "run completed" in run.stdout
    assert run.dropper.error is None, run.dropper.error
    assert run.dropper.samples() == 400
    # the file is complete: finished normally, every planned sample, none lost
    meta = _mcap_metadata(run.files[0])
    assert meta["recording"]["closed"] == "normally"
    n = len(_mcap_messages(run.files[0])[SAMPLES])
    assert int(meta["recording"]["samples"]) == n == run.first.samples()
    assert "lost" not in run.stdout
    assert "Traceback" not in run.stderr


def test_the_run_records_what_each_client_got(live_run):
    run = live_run
    live = _mcap_metadata(run.files[0])["live"]
    assert live["failure"] == ""
    assert json.loads(live["not_streamed"]) == {}
    clients = json.loads(live["messages_per_client"])
    assert int(live["clients"]) == len(clients) == 3
    counts = [c["messages"] for c in clients.values()]
    # the first client: exactly what it received, per topic
    received = {t: len(v) for t, v in run.first.received.items()}
    assert received in counts
    # the late client subscribed mid-block: counted per block the bench delivered, so to
    # within the largest block (the samples of a block share their host receive time, the
    # file's publish time)
    publish = np.array([t for t, _, _ in _mcap_messages(run.files[0], publish=True)[SAMPLES]])
    largest_block = int(np.unique(publish, return_counts=True)[1].max())
    late_count = next(c for c in counts if set(c) == {SAMPLES, "/rig/events"})
    assert abs(late_count[SAMPLES] - run.late.samples()) <= largest_block
    # the dropped client: at least what it read before it went
    drop_count = next(c for c in counts if set(c) == {SAMPLES})
    assert drop_count[SAMPLES] >= run.dropper.samples()
    # and the run's summary says so
    assert "live view ws://127.0.0.1:" in run.stdout
    assert f"{sum(received.values())} messages" in run.stdout


def test_port_in_use_is_refused_before_the_bench_moves(tmp_path):
    proc_file = tmp_path / "live-tiny.toml"
    proc_file.write_text(TINY)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        r = run_cli("run", proc_file, "--out", tmp_path / "runs", "--live", "--live-port", port)
    assert r.returncode == 2, r.stdout + r.stderr
    assert f"--live-port: cannot start the live view on 127.0.0.1:{port}" in r.stderr
    assert "in use" in r.stderr and "Traceback" not in r.stderr
    assert not list((tmp_path / "runs").glob("*.mcap"))  # no run, no file


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("--live-port", "9000"), "--live-port: --live-port is an option of the live view"),
        (("--live", "--live-host", "not-a-host.invalid"), "--live-host: cannot start the live"),
        (("--live", "--live-rate", "1500"), "--live-rate: the decimated live rate must be"),
        (("--live", "--live-rate", "0"), "--live-rate: the decimated live rate must be"),
        (("--live", "--live-port", "70000"), "not a TCP port (allowed: 0 to 65535)"),
    ],
)
def test_bad_live_options_are_refused(tmp_path, args, message):
    proc_file = tmp_path / "live-tiny.toml"
    proc_file.write_text(TINY)
    r = run_cli("run", proc_file, "--out", tmp_path / "runs", *args)
    assert r.returncode == 2, r.stdout + r.stderr
    assert message in r.stderr and "Traceback" not in r.stderr
    assert not list((tmp_path / "runs").glob("*.mcap"))  # nothing ran, no file


def test_missing_extra_says_what_to_install(tmp_path, monkeypatch):
    shadow = tmp_path / "shadow" / "foxglove"
    shadow.mkdir(parents=True)  # a package that cannot be imported, first on the path
    (shadow / "__init__.py").write_text("raise ImportError('no foxglove here')\n")
    monkeypatch.setenv("PYTHONPATH", str(tmp_path / "shadow"))
    proc_file = tmp_path / "live-tiny.toml"
    proc_file.write_text(TINY)
    r = run_cli_process("run", proc_file, "--out", tmp_path / "runs", "--live")
    assert r.returncode == 2, r.stdout + r.stderr
    assert "pip install 'rigctl[live]'" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "runs").exists()


def test_no_client_within_the_wait_starts_the_run_anyway(tmp_path):
    proc_file = tmp_path / "live-tiny.toml"
    proc_file.write_text(TINY)
    out = tmp_path / "runs"
    r = run_cli("run", proc_file, "--out", out, "--live", "--live-port", "0", "--live-wait", "0.3")
    assert r.returncode == 0, r.stderr
    assert "no live client subscribed within 0.3 s; starting the run anyway" in r.stderr
    assert "0 client(s)" in r.stdout
    (path,) = out.glob("*.mcap")
    live = _mcap_metadata(path)["live"]
    assert live["clients"] == "0" and live["failure"] == ""
    assert live["address"].startswith("ws://127.0.0.1:")


def test_ctrl_c_while_waiting_for_a_client_moves_nothing(tmp_path):
    import io

    import pexpect

    proc_file = tmp_path / "live-tiny.toml"
    proc_file.write_text(TINY)
    out = tmp_path / "runs"
    args = ["-m", "rigctl", "run", str(proc_file), "--out", str(out)]
    args += ["--no-progress", "--live", "--live-port", "0", "--live-wait", "120"]
    # at a terminal, where the operator sees the wait and presses Ctrl-C
    env = dict(os.environ, COLUMNS="200", NO_COLOR="1", TERM="xterm")
    child = pexpect.spawn(
        sys.executable, args, cwd=str(ROOT), env=env, encoding="utf-8", dimensions=(50, 200),
        timeout=120,
    )  # fmt: skip
    child.logfile_read = io.StringIO()  # everything the operator saw
    try:
        child.expect_exact("waiting up to 120 s for a live client on ws://")
        child.sendintr()
        child.expect(pexpect.EOF)
        child.wait()
    finally:
        child.close(force=True)
    screen = " ".join(child.logfile_read.getvalue().split())
    assert child.exitstatus == 130, (child.exitstatus, child.signalstatus, screen)
    assert "interrupted by the operator (Ctrl-C) while waiting for a live client" in screen
    assert "Traceback" not in screen
    assert not list(out.glob("*.mcap"))  # the bench never moved: no run, no file

"""The file layout: log times on the wall clock (DAQ time + one offset), every message in
log-time order, and the files of the earlier layout (log time = DAQ time) still read alike.

The order check is the one of the official ``mcap doctor --strict-message-order`` (its Go source,
``examineChunk``): every message's log time is at least the latest log time before it in the
file, across all channels; each chunk's start and end times are its messages' earliest and
latest; each message index entry has the log time of the message it points at. It is done with
the ``mcap`` package's own stream reader, which shares no code with rigctl's writer or reader.
"""

from __future__ import annotations

import datetime as dt
import json
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from mcap.reader import make_reader
from mcap.records import Chunk, Message, MessageIndex
from mcap.stream_reader import StreamReader, breakup_chunk

from rigctl.recording import RunWriter, load_run, recover
from rigctl.recording.schema import (
    COMMANDS_TOPIC,
    CONDITIONS_TOPIC,
    EVENTS_TOPIC,
    SAMPLE_DTYPE,
    SAMPLES_TOPIC,
    SEGMENTS_TOPIC,
)
from tests.conftest import ROOT, run_cli
from tests.helpers.procedures import short_cycle
from tests.recording._samples import DT_NS, T0_NS, block, host_times

SAMPLE_RUNS = sorted((ROOT / "sample_runs").glob("*.mcap"))

PROCEDURE = short_cycle("time-base-short")


def order_problems(path: Path) -> list[str]:
    """What ``mcap doctor --strict-message-order`` reports as errors about message times."""
    problems: list[str] = []
    latest = 0
    chunk: list[Message] | None = None
    indexes: dict[int, list[tuple[int, int]]] = {}

    def close() -> None:
        if chunk is None:
            return
        # a channel's messages are in offset order in its chunk: its index, sorted by offset,
        # must list their log times
        by_channel: dict[int, list[int]] = defaultdict(list)
        for m in chunk:
            by_channel[m.channel_id].append(m.log_time)
        for cid, times in by_channel.items():
            entries = sorted(indexes.get(cid, []), key=lambda e: e[1])
            if [t for t, _ in entries] != times:
                problems.append(f"message index of channel {cid} disagrees with its messages")

    with open(path, "rb") as stream:
        for record in StreamReader(stream, emit_chunks=True).records:
            if isinstance(record, MessageIndex):
                indexes[record.channel_id] = list(record.records)
                continue
            close()
            chunk, indexes = None, {}
            if not isinstance(record, Chunk):
                continue
            chunk = [m for m in breakup_chunk(record) if isinstance(m, Message)]
            for m in chunk:
                if m.log_time < latest:
                    problems.append(
                        f"Message.log_time {m.log_time} on channel {m.channel_id} is less than "
                        f"the latest log time {latest}"
                    )
                latest = max(latest, m.log_time)
            if chunk:
                times = [m.log_time for m in chunk]
                if (min(times), max(times)) != (record.message_start_time, record.message_end_time):
                    problems.append("chunk start/end time is not its messages'")
    close()
    return problems


def _messages(path: Path) -> list[tuple[str, int, bytes]]:
    """(topic, log time, data) of every message, in file order."""
    with open(path, "rb") as stream:
        reader = make_reader(stream)
        return [
            (channel.topic, m.log_time, m.data)
            for _, channel, m in reader.iter_messages(log_time_order=False)
        ]


def _metadata(path: Path) -> dict[str, dict[str, str]]:
    with open(path, "rb") as stream:
        return {m.name: dict(m.metadata) for m in make_reader(stream).iter_metadata()}


# --- a run as rigctl records it -------------------------------------------------------------------


@pytest.fixture(scope="module")
def recorded(tmp_path_factory) -> tuple[Path, int, int]:
    """A real run on the simulated bench, and the UTC [ns] just before and after it."""
    tmp = tmp_path_factory.mktemp("time-base")
    procedure = tmp / "time-base-short.toml"
    procedure.write_text(PROCEDURE)
    before = time.time_ns()
    result = run_cli("run", procedure, "--out", tmp / "runs", "--seed", "4", "--no-progress")
    after = time.time_ns()
    assert result.returncode == 0, result.stderr
    (path,) = (tmp / "runs").glob("*.mcap")
    return path, before, after


def test_a_recorded_run_is_in_log_time_order(recorded):
    path, _, _ = recorded
    assert order_problems(path) == []


def test_log_time_is_daq_time_on_the_wall_clock(recorded):
    path, before, after = recorded
    base = _metadata(path)["time_base"]
    assert base["layout"] == "2" and base["log_time"] == "utc"
    offset = int(base["offset_ns"])
    samples = [(t, np.frombuffer(d[4:], SAMPLE_DTYPE)[0]) for topic, t, d in _messages(path)
               if topic == SAMPLES_TOPIC]  # fmt: skip
    log = np.array([t for t, _ in samples], np.int64)
    daq = np.array([s["daq_time_ns"] for _, s in samples], np.int64)
    # one integer offset: every DAQ interval is exact in the log times
    np.testing.assert_array_equal(log - daq, np.full(len(log), offset))
    # the first sample is placed when the run was made (the simulated bench runs faster than
    # real time, so only the start is on the wall clock): the first block's latest sample is
    # "now" when the block reaches the writer, so its first sample may precede the start of
    # the run by up to one block of DAQ time (the bench makes a block faster than real time)
    block_ns = round(float(_metadata(path)["backend"]["block_s"]) * 1e9)
    assert before - block_ns <= log[0] <= after
    assert base["first_log_time_ns"] == str(log[0])
    assert base["first_utc"].startswith(
        dt.datetime.fromtimestamp(log[0] // 10**9, dt.UTC).strftime("%Y-%m-%dT%H:%M:%S")
    )
    # the JSON records carry their DAQ time; their log time is the same DAQ time, rebased
    for topic, t, data in _messages(path):
        if topic in (SEGMENTS_TOPIC, EVENTS_TOPIC, COMMANDS_TOPIC):
            assert t == json.loads(data)["daq_time_ns"] + offset, topic
    run = load_run(path)
    assert run.log_time_offset_ns == offset
    assert run.t0_ns == daq[0]  # times in the tables stay on the DAQ clock
    np.testing.assert_array_equal(run.samples["daq_time_ns"].to_numpy(), np.sort(daq))


def test_inspect_says_what_the_log_times_are(recorded):
    path, _, _ = recorded
    result = run_cli("inspect", path)
    assert result.returncode == 0, result.stderr
    first = _metadata(path)["time_base"]["first_utc"]
    assert f"log time: UTC, first sample at {first}" in " ".join(result.stdout.split())


def test_a_windowed_read_finds_its_chunks_on_the_wall_clock_file(recorded):
    path, _, _ = recorded
    whole = load_run(path)
    part = load_run(path, columns=["force"], start_s=0.5, end_s=1.0)
    inside = whole.samples[(whole.samples["time_s"] >= 0.5) & (whole.samples["time_s"] < 1.0)]
    assert len(part.samples) == len(inside) > 0
    np.testing.assert_array_equal(part.samples["force"], inside["force"])
    events = whole.events[(whole.events["t_s"] >= 0.5) & (whole.events["t_s"] < 1.0)]
    assert len(part.events) == len(events)


def test_records_written_after_their_samples_land_in_order(tmp_path):
    """What the runner does: a block's samples, then its events and segment markers with DAQ
    times inside the block, then a command at its last sample; blocks that cross chunk
    boundaries; CAN frames on the host clock. The file is in strict order and every record
    keeps its DAQ time."""
    path = tmp_path / "run.mcap"
    utc = 1_800_000_000_123_456_789
    given = []
    with RunWriter(path, chunk_duration_s=0.1, utc_clock=utc) as writer:
        writer.write_command({"daq_time_ns": 0, "kind": "arm"})
        for k, start in enumerate(range(0, 3000, 70)):
            b = block(start, 70)
            writer.write_samples(b, host_times(b))
            t = b["daq_time_ns"]
            writer.write_event({"daq_time_ns": int(t[3]), "kind": "note", "message": str(k)})
            writer.write_segment({"daq_time_ns": int(t[10]), "index": k, "phase": "start"})
            writer.write_command({"daq_time_ns": int(t[-1]), "kind": "submit"})
            hosts = host_times(b)[::20]
            writer.write_frames(
                [(int(h), 0x100 + j, bytes([j]), False, "rx") for j, h in enumerate(hosts)]
            )
            given.append(b)
    assert order_problems(path) == []
    samples = np.concatenate(given)
    offset = utc - int(samples["daq_time_ns"][0])
    assert _metadata(path)["time_base"]["offset_ns"] == str(offset)
    assert _metadata(path)["time_base"]["source"].startswith("given")
    run = load_run(path)
    np.testing.assert_array_equal(run.samples["seq"], samples["seq"])
    assert run.events["message"].tolist() == [str(k) for k in range(len(given))]
    np.testing.assert_array_equal(
        run.events["daq_time_ns"], [int(b["daq_time_ns"][3]) for b in given]
    )
    assert len(run.segments) == len(given) and len(run.commands) == len(given) + 1
    # a frame's DAQ time is its host time on the DAQ clock (the latest block's host - DAQ),
    # here within the 4 us spread of the test's receive times
    expected = np.concatenate([b["daq_time_ns"][::20] for b in given])
    assert np.abs(run.frames["daq_time_ns"].to_numpy() - expected).max() <= 4000


def test_a_sample_older_than_a_written_chunk_is_kept_at_the_latest_log_time(tmp_path):
    path = tmp_path / "run.mcap"
    with RunWriter(path, chunk_duration_s=0.1, utc_clock=10**18) as writer:
        for start in (0, 400, 800):
            b = block(start, 400)
            if start == 0:
                b = np.delete(b, 100)  # sample 100 comes 0.35 s late, its chunk written
            writer.write_samples(b, host_times(b))
        late = block(100, 1)
        writer.write_samples(late, host_times(late))
        b = block(1200, 400)
        writer.write_samples(b, host_times(b))
    assert order_problems(path) == []
    run = load_run(path)
    assert run.samples["seq"].tolist() == list(range(1600))  # at its own DAQ time
    assert run.gaps.empty
    assert run.warnings == ["samples were not in DAQ-time order in the file; sorted"]


def test_without_a_wall_clock_log_time_is_daq_time(tmp_path):
    path = tmp_path / "run.mcap"
    with RunWriter(path, utc_clock=None) as writer:
        b = block(0, 500)
        writer.write_samples(b, host_times(b))
    base = _metadata(path)["time_base"]
    assert base["log_time"] == "daq" and base["offset_ns"] == "0" and "first_utc" not in base
    assert _messages(path)[0][1] == T0_NS
    with pytest.raises(Exception, match="non-negative integer"):
        RunWriter(tmp_path / "x.mcap", utc_clock=-5)  # type: ignore[arg-type]


def test_a_time_base_record_that_says_nothing_is_refused(tmp_path):
    path = tmp_path / "run.mcap"
    with RunWriter(path, utc_clock=None) as writer:
        b = block(0, 10)
        writer.write_samples(b, host_times(b))
        writer.add_metadata("time_base", {"log_time": "utc", "offset_ns": "soon"})
    result = run_cli("inspect", path)
    assert result.returncode == 2
    assert "time_base.offset_ns is 'soon'" in result.stderr and "Traceback" not in result.stderr


def test_a_killed_writer_loses_nothing_recover_cannot_see(tmp_path, monkeypatch):
    """The time base is on disk before the first chunk, so a recovered file reads its log
    times back onto the DAQ clock."""
    from rigctl.recording import _writer

    monkeypatch.setattr(_writer, "_wall_clock", lambda: 0.0)
    path = tmp_path / "run.mcap"
    writer = RunWriter(path, utc_clock=1_900_000_000 * 10**9).start()
    for start in range(0, 7000, 100):
        b = block(start, 100)
        writer.write_samples(b, host_times(b))
        writer.write_event({"daq_time_ns": int(b["daq_time_ns"][50]), "kind": "note"})
    # killed: the file is left as it is on disk
    assert writer._file is not None
    writer._file.close()
    report = recover(path, tmp_path / "out.mcap")
    run = load_run(report.destination)
    assert order_problems(report.destination) == []
    assert run.log_time_offset_ns == 1_900_000_000 * 10**9 - T0_NS
    # complete chunks of 1 s: 3 s kept of the 3.5 s given (the last chunk was still open)
    assert run.samples["seq"].tolist() == list(range(6000))
    np.testing.assert_array_equal(
        run.events["daq_time_ns"], T0_NS + (np.arange(60) * 100 + 50) * DT_NS
    )


# --- files of the earlier layout ------------------------------------------------------------------


def _relayout(old: Path, new: Path) -> None:
    """The messages of ``old`` (layout 1), given to a ``RunWriter`` in the order the old
    writer took them (its file order), the UTC start from its ``run.started_utc``."""
    with open(old, "rb") as stream:
        reader = make_reader(stream)
        metadata = [(m.name, dict(m.metadata)) for m in reader.iter_metadata()]
        attachments = [(a.name, a.data, a.media_type) for a in reader.iter_attachments()]
        messages = [(c.topic, m) for _, c, m in reader.iter_messages(log_time_order=False)]
    started = dict(metadata)["run"]["started_utc"]
    utc = int(dt.datetime.fromisoformat(started).timestamp()) * 10**9
    with RunWriter(new, utc_clock=utc) as writer:
        for name, values in metadata:
            if name != "recording":
                writer.add_metadata(name, values)
        for name, data, media_type in attachments:
            writer.add_attachment(name, data, media_type)
        rows: list[bytes] = []
        hosts: list[int] = []

        def flush() -> None:
            if rows:
                block = np.frombuffer(b"".join(rows), SAMPLE_DTYPE).copy()
                writer.write_samples(block, np.array(hosts, np.int64))
                rows.clear()
                hosts.clear()

        write = {
            SEGMENTS_TOPIC: writer.write_segment,
            EVENTS_TOPIC: writer.write_event,
            COMMANDS_TOPIC: writer.write_command,
            CONDITIONS_TOPIC: writer.write_condition,
        }
        for topic, m in messages:
            if topic == SAMPLES_TOPIC:
                rows.append(m.data[4:])
                hosts.append(m.publish_time)
                continue
            flush()
            write[topic](json.loads(m.data))
        flush()


@pytest.mark.parametrize("path", SAMPLE_RUNS, ids=lambda p: p.name)
def test_the_sample_runs_are_of_the_earlier_layout_and_load(path):
    metadata = _metadata(path)
    assert "time_base" not in metadata
    run = load_run(path)
    assert run.log_time_offset_ns == 0
    # layout 1: log time is the DAQ time itself
    first = next(t for topic, t, _ in _messages(path) if topic == SAMPLES_TOPIC)
    assert first == run.t0_ns
    assert run.sample_count > 1000 and len(run.segments) > 0


@pytest.fixture(scope="module")
def both_layouts(tmp_path_factory) -> tuple[Path, Path]:
    """The damping sample run with injected faults, and the same messages in layout 2."""
    old = next(p for p in SAMPLE_RUNS if p.name == "20261216T190151Z-damping-short.mcap")
    new = tmp_path_factory.mktemp("relayout") / old.name
    _relayout(old, new)
    return old, new


def test_an_old_file_and_its_relayout_read_the_same(both_layouts):
    old, new = both_layouts
    assert order_problems(old)  # what the earlier writer did: records after their chunk
    assert order_problems(new) == []
    a, b = load_run(old), load_run(new)
    assert b.log_time_offset_ns != 0 and a.log_time_offset_ns == 0
    pd.testing.assert_frame_equal(a.samples, b.samples)
    for name in ("segments", "events", "commands", "gaps"):
        pd.testing.assert_frame_equal(getattr(a, name), getattr(b, name), obj=name)
    assert a.t0_ns == b.t0_ns and a.warnings == b.warnings
    wa = load_run(old, columns=["force"], start_s=2.0, end_s=4.0)
    wb = load_run(new, columns=["force"], start_s=2.0, end_s=4.0)
    pd.testing.assert_frame_equal(wa.samples, wb.samples)
    pd.testing.assert_frame_equal(wa.events, wb.events)


def test_an_old_file_and_its_relayout_analyse_to_the_same_results(both_layouts):
    from rigctl.analysis import analyze_run

    old, new = both_layouts
    a, b = analyze_run(old), analyze_run(new)
    ta, tb = a.tables(), b.tables()
    assert set(ta) == set(tb)
    for name in ta:
        pd.testing.assert_frame_equal(ta[name], tb[name], obj=name)
    assert len(a.fv) > 0


def test_the_commands_read_an_old_file(both_layouts, tmp_path):
    old, _ = both_layouts
    inspect = run_cli("inspect", old)
    assert inspect.returncode == 0, inspect.stderr
    assert "log time: DAQ time (file layout 1" in " ".join(inspect.stdout.split())
    exported = run_cli("export", old, "--to", "csv", "--out", tmp_path / "csv")
    assert exported.returncode == 0, exported.stderr
    table = pd.read_csv(tmp_path / "csv" / "samples.csv")
    np.testing.assert_array_equal(table["daq_time_ns"], load_run(old).samples["daq_time_ns"])
    cut = tmp_path / "cut.mcap"
    data = old.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    recovered = run_cli("recover", cut, "--out", tmp_path / "rec.mcap")
    assert recovered.returncode == 0, recovered.stderr
    run = load_run(tmp_path / "rec.mcap")
    assert run.log_time_offset_ns == 0 and run.sample_count > 0
    whole = load_run(old)
    np.testing.assert_array_equal(
        run.samples["seq"], whole.samples["seq"].to_numpy()[: run.sample_count]
    )


def test_strict_order_check_reads_a_file_the_mcap_writer_made(tmp_path):
    """The check itself, on a file the ``mcap`` package's writer made with one message out of
    order: it finds exactly that one."""
    from mcap.writer import Writer

    path = tmp_path / "x.mcap"
    with open(path, "wb") as stream:
        w = Writer(stream)
        w.start()
        schema = w.register_schema("x", "jsonschema", b"{}")
        channel = w.register_channel("/x", "json", schema)
        for t in (1, 2, 5, 3, 6):
            w.add_message(channel, log_time=t, publish_time=t, data=b"{}")
        w.finish()
    assert len(order_problems(path)) == 1
    assert order_problems(path)[0].startswith("Message.log_time 3 ")

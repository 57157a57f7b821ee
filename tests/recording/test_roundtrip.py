"""Sample block -> MCAP -> DataFrame, checked field by field, and the file read by others."""

from __future__ import annotations

import json
import math
from unittest import mock

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from mcap.reader import make_reader

from rigctl.errors import RecordingError
from rigctl.recording import RunWriter, _writer, load_run
from rigctl.recording.schema import (
    COMMANDS_TOPIC,
    EVENTS_TOPIC,
    FRAMES_TOPIC,
    SAMPLE_DTYPE,
    SAMPLE_FIELDS,
    SAMPLE_SCHEMA_NAME,
    SAMPLE_UNITS,
    SAMPLES_TOPIC,
    SEGMENTS_TOPIC,
    empty_samples,
)
from tests.recording._samples import DT_NS, HOST_LAG_NS, T0_NS, block, host_times, write_run


def assert_same(column: np.ndarray, expected: np.ndarray, name: str) -> None:
    """Equal value for value, NaN where NaN was written (bit patterns of finite values)."""
    assert column.dtype == expected.dtype, name
    if expected.dtype.kind == "f":
        assert np.array_equal(np.isnan(column), np.isnan(expected)), name
        assert np.array_equal(column, expected, equal_nan=True), name
    else:
        assert np.array_equal(column, expected), name


def test_every_sample_field_round_trips(tmp_path):
    path = tmp_path / "run.mcap"
    written = write_run(path, seconds=3.0, block_size=137)  # blocks straddle chunk boundaries
    run = load_run(path)
    samples = run.samples
    assert len(samples) == len(written) == 6000
    for name, _, _, _ in SAMPLE_FIELDS:
        assert_same(samples[name].to_numpy(), written[name], name)
    assert samples["p_acc2_gas"].isna().sum() == math.ceil(6000 / 7)
    # time_s counts from the first sample's DAQ time: sample k is k / 2 kHz
    np.testing.assert_allclose(samples["time_s"].to_numpy(), np.arange(6000) * DT_NS * 1e-9)
    assert run.t0_ns == T0_NS
    assert_same(samples["host_time_ns"].to_numpy(), host_times(written), "host_time_ns")
    assert run.sample_rate_hz == pytest.approx(2000.0)
    assert run.duration_s == pytest.approx(5999 * DT_NS * 1e-9)
    assert run.units == SAMPLE_UNITS
    assert run.gaps.empty


def test_chunks_hold_about_one_second(tmp_path, monkeypatch):
    from rigctl.recording import _writer

    # a stalled test machine must not close chunks early on the wall clock
    monkeypatch.setattr(_writer, "_wall_clock", lambda: 0.0)
    path = tmp_path / "run.mcap"
    write_run(path, seconds=5.0)
    with open(path, "rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    spans = [(c.message_end_time - c.message_start_time) * 1e-9 for c in summary.chunk_indexes]
    # 5 s at 2 kHz in 1 s chunks: 5 chunks, none longer than one second
    assert len(spans) == 5
    assert max(spans) < 1.0
    assert min(spans) > 0.99
    assert load_run(path).chunk_count == 5


def test_metadata_attachments_segments_events_commands(tmp_path):
    path = tmp_path / "run.mcap"
    with RunWriter(path) as writer:
        writer.add_metadata("rig", {"name": "prototype", "piston_diameter_m": "0.032"})
        writer.add_metadata("gas_charge", {"json": json.dumps({"p_Pa": 6.5e6})})
        writer.add_attachment("rig.toml", b"[rig]\nname = 'prototype'\n", "application/toml")
        writer.add_attachment("blob.bin", bytes(range(256)))
        b = block(0, 4000)
        t = b["daq_time_ns"]
        writer.write_segment(
            {"daq_time_ns": int(t[0]), "index": 0, "phase": "start", "kind": "stroke",
             "velocity_m_s": 0.25, "cvv_current_A": 0.3, "valve1": True, "valve2": False,
             "t_start_s": 12.0}
        )  # fmt: skip
        writer.write_segment(
            {"daq_time_ns": int(t[1999]), "index": 0, "phase": "end", "completed": True}
        )
        writer.write_segment(
            {"daq_time_ns": int(t[2000]), "index": 1, "phase": "start", "kind": "hold"}
        )
        writer.write_event(
            {"daq_time_ns": int(t[100]), "kind": "limit", "message": "force above 20 kN",
             "severity": "error", "data": {"force_N": 2.1e4, "spare": float("nan")}}
        )  # fmt: skip
        writer.write_command({"daq_time_ns": int(t[0]), "kind": "cvv", "cvv_current_A": 0.3})
        writer.write_samples(b, host_times(b))
    run = load_run(path)
    assert run.metadata["rig"] == {"name": "prototype", "piston_diameter_m": "0.032"}
    assert json.loads(run.metadata["gas_charge"]["json"]) == {"p_Pa": 6.5e6}
    assert run.metadata["recording"]["closed"] == "normally"
    assert run.attachments == {
        "rig.toml": b"[rig]\nname = 'prototype'\n",
        "blob.bin": bytes(range(256)),
    }
    assert run.attachment_media_types["rig.toml"] == "application/toml"

    seg = run.segments.set_index("index")
    assert list(seg.index) == [0, 1]
    assert seg.loc[0, "t_start_s"] == 0.0
    assert seg.loc[0, "t_end_s"] == pytest.approx(1999 * DT_NS * 1e-9)
    assert seg.loc[0, "velocity_m_s"] == 0.25
    assert seg.loc[0, "cvv_current_A"] == 0.3
    assert seg.loc[0, "kind"] == "stroke"
    assert bool(seg.loc[0, "completed"]) is True
    # the record's own planned t_start_s is kept apart from the measured one
    assert seg.loc[0, "planned_t_start_s"] == 12.0
    assert seg.loc[1, "t_start_s"] == pytest.approx(1.0)
    assert math.isnan(seg.loc[1, "t_end_s"])  # never ended (an aborted run looks like this)

    event = run.events.iloc[0]
    assert event["kind"] == "limit" and event["severity"] == "error"
    assert event["t_s"] == pytest.approx(100 * DT_NS * 1e-9)
    assert event["data"] == {"force_N": 2.1e4, "spare": None}  # JSON has no NaN
    assert run.commands.iloc[0]["cvv_current_A"] == 0.3
    assert run.channels[SEGMENTS_TOPIC].message_count == 3
    assert run.channels[EVENTS_TOPIC].message_count == 1
    assert run.channels[COMMANDS_TOPIC].message_count == 1
    assert run.channels[SEGMENTS_TOPIC].units["velocity_m_s"] == "m/s"


def test_samples_decode_independently_with_foxgloves_ros2_decoder(tmp_path):
    """mcap-ros2-support parses the schema text and the CDR itself: what it decodes must be
    exactly what was written, so Foxglove shows the same numbers."""
    from mcap_ros2.decoder import DecoderFactory

    path = tmp_path / "run.mcap"
    written = write_run(path, seconds=1.5)
    with open(path, "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        decoded = list(reader.iter_decoded_messages(topics=[SAMPLES_TOPIC]))
        time_base = {m.name: m.metadata for m in reader.iter_metadata()}["time_base"]
    offset = int(time_base["offset_ns"])  # log_time = DAQ time + offset, on the wall clock
    assert len(decoded) == len(written)
    for (schema, channel, message, value), expected in zip(decoded, written, strict=True):
        assert schema is not None and schema.name == SAMPLE_SCHEMA_NAME
        assert channel.message_encoding == "cdr"
        assert message.log_time == expected["daq_time_ns"] + offset
        assert message.sequence == expected["seq"]
        for name, _, _, _ in SAMPLE_FIELDS:
            got, want = getattr(value, name), expected[name].item()
            assert got == want or (math.isnan(got) and math.isnan(want)), name
    assert decoded[0][2].publish_time == written[0]["daq_time_ns"] + HOST_LAG_NS


def test_the_mcap_librarys_reader_opens_the_file(tmp_path):
    path = tmp_path / "run.mcap"
    written = write_run(path, seconds=2.0)
    with open(path, "rb") as stream:
        reader = make_reader(stream, validate_crcs=True)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        topics = {c.id: c.topic for c in summary.channels.values()}
        counts = {topics[cid]: n for cid, n in summary.statistics.channel_message_counts.items()}
        assert counts[SAMPLES_TOPIC] == len(written)
        assert counts[SEGMENTS_TOPIC] == 4 + 3  # starts at 0, 0.5, 1, 1.5 s; three ends
        segments = [json.loads(m.data) for _, _, m in reader.iter_messages(topics=[SEGMENTS_TOPIC])]
        log_times = [m.log_time for _, _, m in reader.iter_messages()]
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
        attachments = {a.name: a.data for a in reader.iter_attachments()}
    assert log_times == sorted(log_times)
    assert [s["index"] for s in segments if s["phase"] == "start"] == [0, 1, 2, 3]
    assert metadata["procedure"]["name"] == "smoke"
    assert attachments["procedure.toml"].startswith(b"[procedure]")
    json_schema = json.loads(
        next(s for s in summary.schemas.values() if s.name == "rigctl/Segment").data
    )
    assert json_schema["required"] == ["daq_time_ns", "index", "phase"]


def test_raw_can_frames_round_trip_and_decode(tmp_path):
    from mcap_ros2.decoder import DecoderFactory

    class Frame:
        def __init__(self, t: int, arbitration_id: int, data: bytes, is_fd: bool, direction: str):
            self.host_time_ns, self.arbitration_id, self.data = t, arbitration_id, data
            self.is_fd, self.direction = is_fd, direction

    b = block(0, 10)
    host = host_times(b)
    offset = int(host[-1] - b["daq_time_ns"][-1])  # host - DAQ clock of the latest sample
    path = tmp_path / "run.mcap"
    with RunWriter(path) as writer:
        # a frame before the first sample waits for the clock offset
        writer.write_frames([Frame(int(b["daq_time_ns"][2]) + offset, 0x181, b"\x01\x02\x03",
                                   False, "rx")])  # fmt: skip
        writer.write_samples(b, host)
        writer.write_frames([(int(b["daq_time_ns"][7]) + offset, 0x1FFFFFFF, bytes(range(64)),
                              True, "tx")])  # fmt: skip
    frames = load_run(path).frames
    assert list(frames["arbitration_id"]) == [0x181, 0x1FFFFFFF]
    assert list(frames["data"]) == [bytes([1, 2, 3]), bytes(range(64))]
    assert list(frames["direction"]) == ["rx", "tx"]
    assert list(frames["is_fd"]) == [False, True]
    # on the DAQ timeline: the frames sit at samples 2 and 7
    assert list(frames["daq_time_ns"]) == [b["daq_time_ns"][2], b["daq_time_ns"][7]]
    assert list(frames["host_time_ns"]) == [
        b["daq_time_ns"][2] + offset,
        b["daq_time_ns"][7] + offset,
    ]
    assert frames["t_s"].iloc[1] == pytest.approx(7 * DT_NS * 1e-9)
    with open(path, "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        decoded = [v for _, _, _, v in reader.iter_decoded_messages(topics=[FRAMES_TOPIC])]
    assert decoded[1].arbitration_id == 0x1FFFFFFF and decoded[1].is_fd and not decoded[1].is_rx
    assert bytes(decoded[1].data) == bytes(range(64))


def test_seq_gaps_are_reported_and_wraparound_is_not_a_gap(tmp_path):
    path = tmp_path / "run.mcap"
    b = block(0, 1000)
    b["seq"] = (np.arange(1000, dtype=np.int64) + 2**32 - 500) % 2**32  # wraps at sample 500
    keep = np.ones(1000, bool)
    keep[[100, 101, 102, 700]] = False  # four samples lost in two gaps
    b = b[keep]
    with RunWriter(path) as writer:
        writer.write_samples(b, host_times(b))
    gaps = load_run(path).gaps
    assert list(gaps["missing"]) == [3, 1]
    assert list(gaps["after_seq"]) == [2**32 - 500 + 99, 699 - 500]
    assert gaps["t_s"].iloc[0] == pytest.approx(99 * DT_NS * 1e-9)
    assert gaps["t_resume_s"].iloc[0] == pytest.approx(103 * DT_NS * 1e-9)


def test_writer_finishes_the_file_when_the_run_raises(tmp_path):
    path = tmp_path / "run.mcap"
    b = block(0, 3500)
    with pytest.raises(RuntimeError), RunWriter(path) as writer:
        writer.write_samples(b, host_times(b))
        raise RuntimeError("bench on fire")
    run = load_run(path)  # complete: no recovery needed, nothing lost
    assert len(run.samples) == 3500
    assert run.metadata["recording"]["closed"] == "after RuntimeError: bench on fire"


def test_writer_state_machine_and_bad_input(tmp_path):
    path = tmp_path / "run.mcap"
    writer = RunWriter(path)
    b = block(0, 10)
    with pytest.raises(RecordingError, match="call start"):
        writer.write_samples(b, host_times(b))
    writer.start()
    with pytest.raises(RecordingError, match="cannot start"):
        writer.start()
    with pytest.raises(RecordingError, match="SAMPLE_DTYPE"):
        writer.write_samples(np.zeros(3), np.zeros(3, np.int64))
    with pytest.raises(RecordingError, match="one entry per sample"):
        writer.write_samples(b, np.zeros(3, np.int64))
    with pytest.raises(RecordingError, match="strings"):
        writer.add_metadata("rig", {"seed": 3})  # type: ignore[dict-item]
    with pytest.raises(RecordingError, match="daq_time_ns"):
        writer.write_event({"kind": "note"})
    with pytest.raises(RecordingError, match="phase"):
        writer.write_segment({"daq_time_ns": 0, "index": 0})
    with pytest.raises(RecordingError, match="JSON"):
        writer.write_event({"daq_time_ns": 0, "data": object()})
    early = block(0, 10)
    early["daq_time_ns"] -= T0_NS + 1
    with pytest.raises(RecordingError, match="negative"):
        writer.write_samples(early, host_times(b))
    writer.write_samples(b, host_times(b))
    writer.finish()
    writer.finish()  # idempotent
    with pytest.raises(RecordingError, match="already finished"):
        writer.write_samples(b, host_times(b))
    assert len(load_run(path).samples) == 10  # the bad calls lost nothing
    with pytest.raises(RecordingError, match="refusing to overwrite"):
        RunWriter(path).start()
    with pytest.raises(RecordingError, match="chunk duration"):
        RunWriter(tmp_path / "x.mcap", chunk_duration_s=0)


def test_empty_run_loads(tmp_path):
    path = tmp_path / "run.mcap"
    with RunWriter(path) as writer:
        writer.add_metadata("rig", {"name": "x"})
    run = load_run(path)
    assert run.samples.empty and list(run.samples.columns)[:2] == ["time_s", "daq_time_ns"]
    assert run.segments.empty and run.events.empty and run.gaps.empty


finite_or_nan = st.floats(allow_nan=True, allow_infinity=True, width=64)


@settings(
    max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    values=hnp.arrays(
        np.float64, st.tuples(st.integers(1, 300), st.just(9)), elements=finite_or_nan
    ),
    seq0=st.integers(0, 2**32 - 1),
    small=hnp.arrays(np.uint8, 3, elements=st.integers(0, 255)),
    blocks=st.integers(1, 4),
)
def test_any_block_round_trips(tmp_path_factory, values, seq0, small, blocks):
    """Whatever the float values (NaN, infinities, signed zeros) and wherever the counter is,
    every bit comes back."""
    n = len(values)
    samples = empty_samples(n)
    floats = [name for name, kind, _, _ in SAMPLE_FIELDS if kind == "<f8"]
    for i, name in enumerate(floats):
        samples[name] = values[:, i]
    samples["daq_time_ns"] = np.arange(n, dtype=np.int64) * 250_000 + 2**62
    samples["seq"] = (seq0 + np.arange(n)) % 2**32
    samples["valve1"], samples["valve2"], samples["flags"] = small
    path = tmp_path_factory.mktemp("prop") / "run.mcap"
    # 10 ms chunks: blocks are cut at chunk boundaries (300 samples at 4 kHz span 75 ms). The
    # writer also closes a chunk after 10 ms of wall time, and then takes everything it holds
    # when no block came meanwhile (a stalled bench): the wall clock stands still here, so
    # that what is tested is the DAQ-time rule, on a loaded machine too
    with (
        mock.patch.object(_writer, "_wall_clock", lambda: 0.0),
        RunWriter(path, chunk_duration_s=0.01) as writer,
    ):
        for part in np.array_split(samples, blocks):
            writer.write_samples(part, part["daq_time_ns"] + 7)
    run = load_run(path)
    assert len(run.samples) == n
    # at least one chunk per 10 ms of DAQ time
    assert run.chunk_count >= len(np.unique((samples["daq_time_ns"] - 2**62) // 10_000_000))
    for name in SAMPLE_DTYPE.names or ():
        got = run.samples[name].to_numpy()
        assert got.tobytes() == samples[name].tobytes(), name
    assert run.gaps.empty


@pytest.mark.parametrize("indexed", [True, False])
def test_a_file_written_by_the_mcap_librarys_writer_loads(tmp_path, indexed):
    """Another writer's layout (schemas and channels inside chunks, chunks cut by size, with or
    without message indexes) goes through the reader's general path and gives the same table."""
    from mcap.writer import IndexType, Writer

    from rigctl.recording.schema import CDR_HEADER, SAMPLE_SCHEMA_TEXT

    samples = block(0, 3000)
    host = host_times(samples)
    path = tmp_path / "other.mcap"
    with open(path, "wb") as stream:
        writer = Writer(
            stream,
            chunk_size=50_000,
            index_types=IndexType.ALL if indexed else IndexType.NONE,
        )
        writer.start()
        schema = writer.register_schema(SAMPLE_SCHEMA_NAME, "ros2msg", SAMPLE_SCHEMA_TEXT.encode())
        channel = writer.register_channel(SAMPLES_TOPIC, "cdr", schema)
        events = writer.register_channel(EVENTS_TOPIC, "json", 0)
        for i, row in enumerate(samples):
            writer.add_message(
                channel, int(row["daq_time_ns"]), CDR_HEADER + row.tobytes(), int(host[i])
            )
            if i == 1500:
                event = {"daq_time_ns": int(row["daq_time_ns"]), "kind": "note"}
                writer.add_message(events, event["daq_time_ns"], json.dumps(event).encode(), 0)
        writer.finish()
    run = load_run(path)
    for name in SAMPLE_DTYPE.names or ():
        assert_same(run.samples[name].to_numpy(), samples[name], name)
    assert_same(run.samples["host_time_ns"].to_numpy(), host, "host_time_ns")
    assert run.events["t_s"].tolist() == [pytest.approx(1500 * DT_NS * 1e-9)]
    assert run.chunk_count > 5


def test_ctrl_c_while_the_summary_is_written_waits_until_the_file_is_complete(tmp_path):
    """A second Ctrl-C during ``finish`` must not leave a half-written footer: it is held back
    and delivered once the file is complete."""
    import os
    import signal

    path = tmp_path / "run.mcap"
    writer = RunWriter(path).start()
    b = block(0, 500)
    writer.write_samples(b, host_times(b))
    real_finish = writer._sink.finish  # type: ignore[union-attr]

    def interrupted_finish() -> None:
        os.kill(os.getpid(), signal.SIGINT)  # arrives while the summary is being written
        real_finish()

    writer._sink.finish = interrupted_finish  # type: ignore[union-attr, method-assign]
    with pytest.raises(KeyboardInterrupt):
        writer.finish()
    assert len(load_run(path).samples) == 500  # complete despite the interrupt
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_a_stalled_bench_does_not_hold_messages_back(tmp_path, monkeypatch):
    """Chunks close after a chunk duration of wall time too, so an event written while the
    bench sends nothing reaches the file within about a second."""
    from rigctl.recording import _writer

    now = [100.0]
    monkeypatch.setattr(_writer, "_wall_clock", lambda: now[0])
    path = tmp_path / "run.mcap"
    writer = RunWriter(path).start()
    b = block(0, 100)  # 50 ms of samples, far from a full chunk
    writer.write_samples(b, host_times(b))
    assert writer.chunk_count == 0
    now[0] += 1.5  # the bench stalls
    writer.write_event({"daq_time_ns": int(b["daq_time_ns"][-1]), "kind": "fault"})
    assert writer.chunk_count == 1  # flushed to the file, not waiting for more samples
    writer.finish()


def test_a_late_sample_is_kept_and_sorted_into_place(tmp_path):
    path = tmp_path / "run.mcap"
    b = block(0, 300)
    late = b[[0, 1, 2, 3, 5, 4, *range(6, 300)]]  # sample 5 arrived before sample 4
    with RunWriter(path) as writer:
        writer.write_samples(late, host_times(late))
    run = load_run(path)
    assert np.array_equal(run.samples["seq"].to_numpy(), b["seq"])
    assert_same(run.samples["force"].to_numpy(), b["force"], "force")
    assert run.gaps.empty  # in DAQ-time order the counter is continuous
    assert run.warnings == []  # sorted into place in its chunk: the file is in order

"""`rigctl export` as a user runs it; every output read back with the other tool's own reader
(pandas/pyarrow, scipy, asammdf, python-can) and compared with the MCAP decoded by Foxglove's
ROS 2 decoder (mcap-ros2-support), which shares no code with rigctl's reader."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from mcap.reader import make_reader

from tests.conftest import run_cli, run_cli_process
from tests.helpers.procedures import short_cycle

PROCEDURE = short_cycle("export-short")


def _decoded(path, topic):
    """(log_time, publish_time, decoded message) of one topic, by the mcap library itself."""
    from mcap_ros2.decoder import DecoderFactory

    with open(path, "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        return [
            (m.log_time, m.publish_time, v)
            for _, _, m, v in reader.iter_decoded_messages(topics=[topic])
        ]


def _run(tmp, *extra):
    procedure = tmp / "export-short.toml"
    procedure.write_text(PROCEDURE)
    out = tmp / "runs"
    r = run_cli("run", procedure, "--out", out, "--seed", "3", *extra)
    assert r.returncode == 0, r.stderr
    (path,) = out.glob("*.mcap")
    return path


@pytest.fixture(scope="session")
def sim_run(tmp_path_factory):
    return _run(tmp_path_factory.mktemp("export-sim"))


@pytest.fixture(scope="session")
def can_run(tmp_path_factory):
    import os

    from rigctl.rig.config import default_rig_path

    channel = f"rigctl-export-{os.getpid()}"
    tmp = tmp_path_factory.mktemp("export-can")
    # 1 s CAN watchdogs instead of 100 ms: node and host share this worker's interpreter beside
    # the other workers (tests/can/conftest.py relaxed_rig); the frames are what is checked here
    rig = tmp / "rig.toml"
    text = default_rig_path().read_text(encoding="utf-8")
    rig.write_text(text.replace("\n[can]\n", "\n[can]\nwatchdog_s = 1.0\n", 1), encoding="utf-8")
    return _run(
        tmp,
        "--rig", rig, "--backend", "can", "--interface", "virtual", "--channel", channel,
        "--with-sim-node", "--log-frames",
    )  # fmt: skip


@pytest.fixture(scope="session")
def truth(sim_run):
    samples = _decoded(sim_run, "/rig/samples")
    return {
        "daq_time_ns": np.array([v.daq_time_ns for _, _, v in samples], np.int64),
        "force": np.array([v.force for _, _, v in samples]),
        "p_strut": np.array([v.p_strut for _, _, v in samples]),
        "valve1": np.array([v.valve1 for _, _, v in samples]),
    }


def _same(a, b):
    np.testing.assert_array_equal(np.asarray(a, float), np.asarray(b, float))


def test_parquet_per_topic_with_int64_ns_times_and_units(sim_run, truth, tmp_path):
    import pyarrow.parquet as pq

    out = tmp_path / "pq"
    r = run_cli("export", sim_run, "--to", "parquet", "--out", out)
    assert r.returncode == 0, r.stderr
    assert {p.name for p in out.iterdir()} == {
        f"{t}.parquet" for t in ("samples", "segments", "events", "commands", "channels")
    }
    samples = pd.read_parquet(out / "samples.parquet")
    assert samples["daq_time_ns"].dtype == np.int64
    assert samples["host_time_ns"].dtype == np.int64
    np.testing.assert_array_equal(samples["daq_time_ns"].to_numpy(), truth["daq_time_ns"])
    _same(samples["force"], truth["force"])
    t0 = truth["daq_time_ns"][0]
    np.testing.assert_allclose(samples["t_s"], (truth["daq_time_ns"] - t0) * 1e-9, atol=1e-12)
    schema = pq.read_schema(out / "samples.parquet")
    assert schema.field("force").metadata[b"unit"] == b"N"
    assert schema.field("p_strut").metadata[b"unit"] == b"Pa"
    assert json.loads(schema.metadata[b"rigctl.metadata"])["procedure"]["name"] == "export-short"
    events = pd.read_parquet(out / "events.parquet")
    truth_events = _decoded_json(sim_run, "/rig/events")
    assert events["daq_time_ns"].dtype == np.int64
    assert events["daq_time_ns"].tolist() == [e["daq_time_ns"] for e in truth_events]
    assert events["message"].tolist() == [e["message"] for e in truth_events]
    channels = pd.read_parquet(out / "channels.parquet")
    unit = channels.set_index(["table", "channel"])["unit"]
    assert unit["segments", "cvv_current_A"] == "A" and unit["samples", "displacement"] == "m"


def _decoded_json(path, topic):
    with open(path, "rb") as stream:
        return [json.loads(m.data) for _, _, m in make_reader(stream).iter_messages(topics=[topic])]


def test_csv_reads_back_to_the_same_bits(sim_run, truth, tmp_path):
    out = tmp_path / "csv"
    r = run_cli("export", sim_run, "--to", "csv", "--out", out)
    assert r.returncode == 0, r.stderr
    samples = pd.read_csv(out / "samples.csv")
    np.testing.assert_array_equal(samples["daq_time_ns"].to_numpy(), truth["daq_time_ns"])
    _same(samples["force"], truth["force"])
    _same(samples["p_strut"], truth["p_strut"])
    channels = pd.read_csv(out / "channels.csv", keep_default_na=False)
    assert channels[channels["channel"] == "force"]["unit"].tolist() == ["N"]
    assert json.loads((out / "metadata.json").read_text())["run"]["backend"] == "sim"
    # one name, two quantities: each table's valve1 says which it is
    said = {
        (r.table, r.channel): r.description for r in channels.itertuples() if r.channel == "valve1"
    }
    assert "1 = energised" in said[("samples", "valve1")]
    segment = said[("segments", "valve1")]
    assert "connected" in segment and "True = open" in segment


def test_mat_holds_the_tables_units_and_metadata(sim_run, truth, tmp_path):
    from scipy.io import loadmat

    out = tmp_path / "run.mat"
    r = run_cli("export", sim_run, "--to", "mat", "--out", out)
    assert r.returncode == 0, r.stderr
    mat = loadmat(out, squeeze_me=True, simplify_cells=True)
    np.testing.assert_array_equal(mat["samples"]["daq_time_ns"], truth["daq_time_ns"])
    assert mat["samples"]["daq_time_ns"].dtype == np.int64
    _same(mat["samples"]["force"], truth["force"])
    assert mat["units"]["samples"]["force"] == "N"
    assert mat["units"]["samples"]["t_s"] == "s"
    assert mat["metadata"]["procedure"]["name"] == "export-short"
    truth_events = _decoded_json(sim_run, "/rig/events")
    assert list(mat["events"]["kind"]) == [e["kind"] for e in truth_events]


def test_mf4_channels_with_units_and_text_conversion(sim_run, truth, tmp_path):
    from asammdf import MDF

    out = tmp_path / "run.mf4"
    r = run_cli("export", sim_run, "--to", "mf4", "--out", out)
    assert r.returncode == 0, r.stderr
    mdf = MDF(out)
    try:
        force = mdf.get("force", group=0)
        assert force.unit == "N"
        _same(force.samples, truth["force"])
        t0 = truth["daq_time_ns"][0]
        np.testing.assert_allclose(force.timestamps, (truth["daq_time_ns"] - t0) * 1e-9, atol=1e-12)
        assert mdf.get("p_strut", group=0).unit == "Pa"
        ns = mdf.get("daq_time_ns", group=0)
        np.testing.assert_array_equal(ns.samples.astype(np.int64), truth["daq_time_ns"])
        valve = mdf.get("valve1", group=0)  # physical values through the value-to-text table
        expected = np.where(truth["valve1"] == 1, b"energised", b"de-energised")
        np.testing.assert_array_equal(valve.samples, expected)
        raw = mdf.get("valve1", group=0, raw=True)
        _same(raw.samples, truth["valve1"])
        names = [g.channel_group.acq_name for g in mdf.groups]
        assert names[:3] == ["samples", "segments", "events"]
        assert mdf.header.start_time.year > 2000  # the run's UTC start, not 1970
    finally:
        mdf.close()


@pytest.mark.parametrize("fmt", ["blf", "asc"])
def test_can_frames_as_a_can_log_sorted_by_time(can_run, tmp_path, fmt):
    import can

    out = tmp_path / f"run.{fmt}"
    r = run_cli("export", can_run, "--to", fmt, "--out", out)
    assert r.returncode == 0, r.stderr
    reader = can.BLFReader(out) if fmt == "blf" else can.ASCReader(out, relative_timestamp=False)
    messages = list(reader)
    frames = _decoded(can_run, "/can/frames")
    assert len(messages) == len(frames) > 1000
    host = np.sort(np.array([p for _, p, _ in frames], np.int64))
    times = np.array([m.timestamp for m in messages])
    assert (np.diff(times) >= 0).all()
    # python-can carries time as float seconds: at 1.8e9 s since 1970 one step is 0.24 µs, so
    # an interval is good to 2 steps. ASC prints µs since a start date written to 1 ms
    np.testing.assert_allclose(times - times[0], (host - host[0]) * 1e-9, atol=1e-6, rtol=0)
    np.testing.assert_allclose(times, host * 1e-9, atol=1.1e-3 if fmt == "asc" else 3e-7, rtol=0)
    assert f"{len(messages)} CAN frames" in r.stdout
    by_key = sorted((v.arbitration_id, bytes(v.data), v.is_rx) for _, _, v in frames)
    got = sorted((m.arbitration_id, bytes(m.data), m.is_rx) for m in messages)
    assert got == by_key
    assert {0x100, 0x020} <= {m.arbitration_id for m in messages}


def test_can_log_of_a_run_without_frames_is_refused(sim_run, tmp_path):
    out = tmp_path / "run.blf"
    r = run_cli("export", sim_run, "--to", "blf", "--out", out)
    assert r.returncode == 2
    assert "no raw CAN frames" in r.stderr and "--log-frames" in r.stderr
    assert "Traceback" not in r.stderr and not out.exists()


def test_bad_input_is_refused_without_losing_anything(sim_run, tmp_path):
    out = tmp_path / "run.mat"
    out.write_text("earlier export")
    r = run_cli("export", sim_run, "--to", "mat", "--out", out)
    assert r.returncode == 2 and "--overwrite" in r.stderr and "Traceback" not in r.stderr
    assert out.read_text() == "earlier export"
    r = run_cli("export", sim_run, "--to", "xls")
    assert r.returncode == 2 and "xls" in r.stderr
    r = run_cli("export", tmp_path / "missing.mcap", "--to", "csv")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    r = run_cli("export", sim_run, "--to", "csv", "--out", tmp_path / "no" / "such" / "dir")
    assert r.returncode == 2 and "does not exist" in r.stderr


@pytest.mark.parametrize(
    ("fmt", "package", "extra"), [("parquet", "pyarrow", "parquet"), ("mf4", "asammdf", "mdf")]
)
def test_missing_optional_package_says_what_to_install(
    sim_run, tmp_path, monkeypatch, fmt, package, extra
):
    shadow = tmp_path / "shadow" / package
    shadow.mkdir(parents=True)  # a package that cannot be imported, first on the path
    (shadow / "__init__.py").write_text(f"raise ImportError('no {package} here')\n")
    monkeypatch.setenv("PYTHONPATH", str(tmp_path / "shadow"))
    out = tmp_path / f"run.{fmt}"
    r = run_cli_process("export", sim_run, "--to", fmt, "--out", out)  # a new interpreter
    assert r.returncode == 2, r.stdout + r.stderr
    assert f"pip install 'rigctl[{extra}]'" in r.stderr and "Traceback" not in r.stderr
    assert not out.exists() and not list(tmp_path.glob(".*part*"))


@pytest.mark.parametrize("fraction_ns", [75_223_400, 5_000_000, 999_000_000])
def test_an_asc_log_keeps_absolute_times_whatever_the_start_milliseconds(tmp_path, fraction_ns):
    """A run starting 75 ms into a second must not read back as starting 750 ms into it."""
    import can

    from rigctl.rig.can.canlog import write_can_log

    start = 1_797_462_324_000_000_000 + fraction_ns
    host = start + np.array([0, 1_000_000, 250_000_000], np.int64)
    frames = pd.DataFrame(
        {
            "host_time_ns": host,
            "arbitration_id": [0x100, 0x020, 0x100],
            "is_fd": [False] * 3,
            "direction": ["rx", "tx", "rx"],
            "data": [b"\x01\x02", b"\x03", b"\x04\x05\x06"],
        }
    )
    out = tmp_path / "run.asc"
    assert write_can_log(frames, out, "asc") == 3
    times = np.array([m.timestamp for m in can.ASCReader(out, relative_timestamp=False)])
    # the header date is written to 1 ms and the offsets to 1 µs
    np.testing.assert_allclose(times, host * 1e-9, atol=1.1e-3, rtol=0)

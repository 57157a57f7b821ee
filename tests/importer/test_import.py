"""`rigctl import` as a user runs it: a logger's CSV, MCAP and MDF4 files into run files."""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from rigctl.recording import load_run
from tests.conftest import run_cli

from . import _dyno as D

RIG = Path(__file__).parents[2] / "rigctl" / "data" / "prototype.toml"
SPEEDS = [0.1, 0.3]
RATE = 1000.0
COLUMNS = ["Time [s]", "Pos [mm]", "Load [kN]", "Oil T [degC]"]


@pytest.fixture(scope="module")
def dyno(tmp_path_factory):
    d = tmp_path_factory.mktemp("dyno")
    frame = D.dyno_frame(SPEEDS, RATE)
    csv = d / "dyno.csv"
    frame.to_csv(csv, index=False)
    mp = d / "map.toml"
    mp.write_text(D.MAP_TOML)
    return d, frame, csv, mp


def _import(src, mp, out):
    return run_cli("import", src, "--map", mp, "--rig", RIG, "--out", out)


@pytest.fixture(scope="module")
def imported(dyno):
    d, _, csv, mp = dyno
    out = d / "csv.mcap"
    res = _import(csv, mp, out)
    assert res.returncode == 0, res.stderr
    return out, res


def test_csv_import_converts_every_channel_to_si(dyno, imported):
    _, frame, _csv, _mp = dyno
    out, res = imported
    assert "imported" in res.stdout and str(out) in res.stdout
    run = load_run(out)
    s = run.samples
    assert len(s) == len(frame)
    np.testing.assert_allclose(s["displacement"], frame["Pos [mm]"] * 1e-3, rtol=1e-12)
    np.testing.assert_allclose(s["force"], -frame["Load [kN]"] * 1e3, rtol=1e-12)
    np.testing.assert_array_equal(s["daq_time_ns"], np.round(frame["Time [s]"] * 1e9))
    assert s["p_strut"].isna().all()  # not in the source: NaN, never a made-up value
    assert (s["cvv_current"] == 0.6).all()
    # accumulator 1 connected = both SV10 coils de-energised
    assert (s["valve1"] == 0).all() and (s["valve2"] == 0).all()
    # temperature: 0.1 s window means on /rig/conditions, in K
    cond = run.conditions
    assert cond is not None and len(cond) == pytest.approx(len(frame) / (0.1 * RATE), abs=1)
    t_mid = cond["t_s"] + 0.5 * (cond["samples"] - 1) / RATE  # the last window is shorter
    np.testing.assert_allclose(cond["temperature_K"], 313.15 + t_mid * 2.0 / 60.0, atol=1e-9)


def test_imported_run_records_where_everything_came_from(dyno, imported):
    _, _, csv, mp = dyno
    run = load_run(imported[0])
    rec = run.metadata["import"]
    assert rec["source_sha256"] == hashlib.sha256(csv.read_bytes()).hexdigest()
    assert rec["map_sha256"] == hashlib.sha256(mp.read_bytes()).hexdigest()
    assert rec["channel.force"] == "'Load [kN]' [kN] × -1"
    assert "p_strut" in rec["channels_missing"].split(",")
    assert str(RIG) in rec["piston_area_m2"]
    for name in ("rig", "calibration", "conventions", "software", "model_nominal", "run"):
        assert run.metadata[name], name
    assert float(run.metadata["rig"]["daq_rate_Hz"]) == pytest.approx(RATE)
    assert run.metadata["rig"]["sensors_present"] == "displacement,force"
    assert run.attachments["map.toml"] == mp.read_bytes()


def _expect_error(d, src, map_text, *needles, name="bad"):
    """The import refuses, saying ``needles``, and writes nothing (in-process: quicker)."""
    from rigctl.errors import RigctlError
    from rigctl.importer import import_run

    mp = d / f"{name}.toml"
    mp.write_text(map_text)
    out = d / f"{name}.mcap"
    with pytest.raises(RigctlError) as err:
        import_run(src, mp, RIG, out)
    assert err.value.exit_code == 2
    text = str(err.value)
    for needle in needles:
        assert needle in text, (needle, text)
    assert not out.exists()
    assert not list(d.glob(f".{name}.mcap*")), "a half-written file was left behind"
    return text


def test_bad_input_on_the_command_line_is_exit_2_without_traceback(dyno, tmp_path):
    _, _, csv, _ = dyno
    mp = tmp_path / "map.toml"
    mp.write_text(D.MAP_TOML.replace('"Load [kN]"', '"Load"'))
    res = _import(csv, mp, tmp_path / "x.mcap")
    assert res.returncode == 2
    assert "Traceback" not in res.stderr
    assert "column 'Load' is not in dyno.csv" in res.stderr
    assert not list(tmp_path.glob("*.mcap*")) and not list(tmp_path.glob(".*"))


def test_bad_maps_are_errors_naming_the_line(dyno):
    d, _, csv, _ = dyno
    wrong_col = D.MAP_TOML.replace('"Pos [mm]"', '"Position [mm]"')
    line = wrong_col.splitlines().index("[channel.displacement]") + 1
    err = _expect_error(d, csv, wrong_col, "'Position [mm]' is not in dyno.csv", f":{line}")
    assert "did you mean 'Pos [mm]'" in err
    bad_unit = D.MAP_TOML.replace('unit = "kN"', 'unit = "kilonewton"')
    line = bad_unit.splitlines().index('unit = "kilonewton"') + 1
    _expect_error(d, csv, bad_unit, "unknown unit", f":{line}", "kN")
    wrong_quantity = D.MAP_TOML.replace('unit = "kN"', 'unit = "mm"')
    _expect_error(d, csv, wrong_quantity, "'mm' is a length unit, not a force")
    _expect_error(
        d, csv, D.MAP_TOML + "\n[channel.pressure]\ncolumn = 'P'\n", "unknown rigctl channel"
    )
    _expect_error(d, csv, D.MAP_TOML.replace('unit = "s"\n', ""), "needs its unit")


def test_bad_data_is_an_error_naming_the_row(dyno, tmp_path):
    d, _frame, _, mp = dyno
    text = mp.read_text()
    lines = (d / "dyno.csv").read_text().splitlines()
    # line 101 of the file (row 100 below the header): a number that does not parse
    bad = lines.copy()
    cells = bad[100].split(",")
    cells[2] = "1x2"
    bad[100] = ",".join(cells)
    (tmp_path / "unparseable.csv").write_text("\n".join(bad) + "\n")
    _expect_error(tmp_path, tmp_path / "unparseable.csv", text, "not a number", ":101", "1x2")
    # time back and time repeated
    back = lines.copy()
    back[50], back[51] = back[51], back[50]
    (tmp_path / "back.csv").write_text("\n".join(back) + "\n")
    _expect_error(tmp_path, tmp_path / "back.csv", text, "line 52 goes back in time")
    dup = lines.copy()
    t_prev = dup[29].split(",")[0]
    dup[30] = ",".join([t_prev, *dup[30].split(",")[1:]])
    (tmp_path / "dup.csv").write_text("\n".join(dup) + "\n")
    _expect_error(tmp_path, tmp_path / "dup.csv", text, "line 31 repeats the previous row's time")


def test_existing_output_is_never_overwritten(dyno, imported):
    _d, _, csv, mp = dyno
    before = imported[0].read_bytes()
    res = _import(csv, mp, imported[0])
    assert res.returncode == 2 and "refusing to overwrite" in res.stderr
    assert imported[0].read_bytes() == before


def test_iso_timestamps_and_a_fixed_rate(dyno, tmp_path):
    _, frame, _, _ = dyno
    small = frame.iloc[:500].copy()
    t0 = np.datetime64("2026-03-01T08:00:00", "ns")
    small["Stamp"] = [
        str(t0 + np.timedelta64(round(s * 1e9), "ns")) + "Z" for s in small["Time [s]"]
    ]
    small.to_csv(tmp_path / "iso.csv", index=False)
    (tmp_path / "iso.toml").write_text(
        D.MAP_TOML.replace(
            'column = "Time [s]"\nunit = "s"', 'column = "Stamp"\nformat = "iso8601"'
        )
    )
    res = _import(tmp_path / "iso.csv", tmp_path / "iso.toml", tmp_path / "iso.mcap")
    assert res.returncode == 0, res.stderr
    run = load_run(tmp_path / "iso.mcap")
    np.testing.assert_array_equal(run.samples["daq_time_ns"], np.arange(500) * 1_000_000)
    assert run.metadata["run"]["started_utc"].startswith("2026-03-01T08:00:00")
    # the file's log times are on that date: the first sample at the first stamp
    assert run.metadata["time_base"]["first_utc"] == "2026-03-01T08:00:00.000000000Z"
    assert run.log_time_offset_ns == t0.astype(np.int64)
    (tmp_path / "rate.toml").write_text(
        D.MAP_TOML.replace('column = "Time [s]"\nunit = "s"', "rate_Hz = 250")
    )
    res = _import(tmp_path / "iso.csv", tmp_path / "rate.toml", tmp_path / "rate.mcap")
    assert res.returncode == 0, res.stderr
    run = load_run(tmp_path / "rate.mcap")
    np.testing.assert_array_equal(run.samples["daq_time_ns"], np.arange(500) * 4_000_000)
    # a rate says nothing of the date: log time is the time from the first row
    assert run.metadata["time_base"]["log_time"] == "daq" and run.log_time_offset_ns == 0


def test_an_imported_run_is_in_log_time_order(imported):
    from tests.recording.test_time_base import order_problems

    out, _ = imported
    run = load_run(out)
    assert len(run.conditions) > 10  # the temperature windows, among the samples
    assert order_problems(out) == []


def _logger_mcap_json(frame, path: Path) -> None:
    """Another logger's MCAP: JSON messages on /dyno/state, time in the log time."""
    from mcap.writer import Writer

    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("dyno/State", "jsonschema", b'{"type": "object"}')
        cid = w.register_channel("/dyno/state", "json", sid)
        for t, x, fk, temp in frame[
            ["Time [s]", "Pos [mm]", "Load [kN]", "Oil T [degC]"]
        ].itertuples(index=False):
            ns = round(t * 1e9)
            body = {"pos": {"mm": x}, "load_kN": fk, "oil_C": temp}
            w.add_message(cid, log_time=ns, publish_time=ns, data=json.dumps(body).encode())
        w.finish()


def _logger_mcap_ros2(frame, path: Path) -> None:
    from mcap_ros2.writer import Writer

    with open(path, "wb") as f:
        w = Writer(f)
        schema = w.register_msgdef(
            "dyno_msgs/msg/State", "float64 stamp\nfloat64 pos_mm\nfloat64 load_kn\nfloat64 oil_c"
        )
        for t, x, fk, temp in frame[
            ["Time [s]", "Pos [mm]", "Load [kN]", "Oil T [degC]"]
        ].itertuples(index=False):
            w.write_message(
                "/dyno/state",
                schema,
                {"stamp": t, "pos_mm": x, "load_kn": fk, "oil_c": temp},
                log_time=round(t * 1e9) + 7,
            )
        w.finish()


def test_another_loggers_mcap_gives_the_csv_run(dyno, imported, tmp_path):
    _, frame, _, _ = dyno
    n = 2000  # decoding is per message: a part of the test is enough
    frame = frame.iloc[:n]
    ref = load_run(imported[0]).samples.iloc[:n].reset_index(drop=True)
    _logger_mcap_json(frame, tmp_path / "json.mcap")
    (tmp_path / "json.toml").write_text(
        D.MAP_TOML.replace('column = "Time [s]"\nunit = "s"', 'column = "log_time"\nunit = "ns"')
        .replace('"Pos [mm]"', '"pos.mm"')
        .replace('"Load [kN]"', '"load_kN"')
        .replace('"Oil T [degC]"', '"oil_C"')
        + '\n[source]\ntopic = "/dyno/state"\n'
    )
    res = _import(tmp_path / "json.mcap", tmp_path / "json.toml", tmp_path / "from-json.mcap")
    assert res.returncode == 0, res.stderr
    got = load_run(tmp_path / "from-json.mcap").samples
    for col in ("daq_time_ns", "displacement", "force", "cvv_current", "valve1", "valve2"):
        np.testing.assert_array_equal(got[col], ref[col], err_msg=col)

    _logger_mcap_ros2(frame, tmp_path / "ros2.mcap")
    (tmp_path / "ros2.toml").write_text(
        D.MAP_TOML.replace('"Time [s]"', '"stamp"')
        .replace('"Pos [mm]"', '"pos_mm"')
        .replace('"Load [kN]"', '"load_kn"')
        .replace('"Oil T [degC]"', '"oil_c"')
        + '\n[source]\ntopic = "/dyno/state"\n'
    )
    res = _import(tmp_path / "ros2.mcap", tmp_path / "ros2.toml", tmp_path / "from-ros2.mcap")
    assert res.returncode == 0, res.stderr
    got = load_run(tmp_path / "from-ros2.mcap").samples
    for col in ("daq_time_ns", "displacement", "force"):
        np.testing.assert_array_equal(got[col], ref[col], err_msg=col)
    # a topic the file does not have names the ones it has
    (tmp_path / "topic.toml").write_text(
        (tmp_path / "ros2.toml").read_text().replace('topic = "/dyno/state"', 'topic = "/dyno"')
    )
    res = _import(tmp_path / "ros2.mcap", tmp_path / "topic.toml", tmp_path / "x.mcap")
    assert res.returncode == 2 and "topic '/dyno' is not in ros2.mcap" in res.stderr
    assert "/dyno/state" in res.stderr


def test_mdf4_import_gives_the_csv_run(dyno, imported, tmp_path):
    asammdf = pytest.importorskip("asammdf")
    _, frame, _, _ = dyno
    t = frame["Time [s]"].to_numpy()
    mdf = asammdf.MDF(version="4.10")
    mdf.append(
        [
            asammdf.Signal(frame[c].to_numpy(), t, name=n, unit=u)
            for c, n, u in (
                ("Pos [mm]", "Pos", "mm"),
                ("Load [kN]", "Load", "kN"),
                ("Oil T [degC]", "OilT", "degC"),
            )
        ]
    )
    mdf.save(tmp_path / "bench.mf4", overwrite=True)
    (tmp_path / "mdf.toml").write_text(
        D.MAP_TOML.replace('column = "Time [s]"\nunit = "s"', 'column = "time"\nunit = "s"')
        .replace('"Pos [mm]"', '"Pos"')
        .replace('"Load [kN]"', '"Load"')
        .replace('"Oil T [degC]"', '"OilT"')
    )
    res = _import(tmp_path / "bench.mf4", tmp_path / "mdf.toml", tmp_path / "from-mdf.mcap")
    assert res.returncode == 0, res.stderr
    got = load_run(tmp_path / "from-mdf.mcap").samples
    ref = load_run(imported[0]).samples
    for col in ("daq_time_ns", "displacement", "force"):
        np.testing.assert_array_equal(got[col], ref[col], err_msg=col)


def test_mdf4_without_asammdf_says_what_to_install(dyno, tmp_path, monkeypatch):
    from rigctl.errors import SourceDataError
    from rigctl.importer import import_run

    _d, _, _, mp = dyno
    (tmp_path / "x.mf4").write_bytes(b"MDF     4.10    ")
    monkeypatch.setitem(sys.modules, "asammdf", None)  # an import of it now fails
    with pytest.raises(SourceDataError) as err:
        import_run(tmp_path / "x.mf4", mp, RIG, tmp_path / "x.mcap")
    assert "rigctl[mdf]" in str(err.value)
    assert not (tmp_path / "x.mcap").exists()


def test_the_model_record_says_which_values_the_rig_file_left_at_the_prototypes(dyno):
    """A rig file whose [model] sets only the piston and the charge: in the run it records,
    those are the rig's, and every other parameter says it is the thesis prototype's (it was
    labelled as the run's own record)."""
    from rigctl.analysis import AnalysisOptions, analyze_run

    d, _, csv, mp = dyno
    rig = d / "lab-rig.toml"
    text = RIG.read_text()
    assert "\n[model]\n" in text
    rig.write_text(
        text.replace(
            "\n[model]\n",
            "\n[model]\npiston_diameter_m = 0.03\nacc1_charge_pressure_Pa = 5.5e6\n",
            1,
        )
    )
    out = d / "lab.mcap"
    res = run_cli("import", csv, "--map", mp, "--rig", rig, "--out", out)
    assert res.returncode == 0, res.stderr
    record = load_run(out).metadata["model_nominal"]
    listed = {n.strip() for n in record["prototype_values"].split(",")}
    assert "piston_diameter_m" not in listed and "thermal_time_constant_s" in listed
    table = analyze_run(out, AnalysisOptions(model=False)).constants.table
    source = {r.name: r.source for r in table}
    assert source["acc1_charge_pressure_Pa"] == "run metadata 'model_nominal'", source
    assert source["acc1_gas_volume_m3"].endswith(
        "thesis prototype value (the rig file it was recorded with does not set it)"
    ), source


def test_rows_missing_from_a_fixed_rate_log_are_lost_samples(dyno, tmp_path):
    """Bursts of rows cut from a fixed-rate logger's CSV (a logger that dropped them): the
    samples are numbered as its counter would have them, so the run has those gaps with the
    samples lost in each, and the analysis says they were lost, not that the DAQ clock
    stepped (it said "no sample was lost")."""
    from rigctl.analysis import AnalysisOptions, analyze_run

    _, frame, _, mp = dyno
    cut = [(3000, 5), (6000, 10), (9000, 3)]
    drop = np.concatenate([np.arange(a, a + k) for a, k in cut])
    csv = tmp_path / "holes.csv"
    frame.drop(index=drop).to_csv(csv, index=False)
    out = tmp_path / "holes.mcap"
    res = run_cli("import", csv, "--map", mp, "--rig", RIG, "--out", out)
    assert res.returncode == 0, res.stderr
    run = load_run(out)
    assert run.gaps["missing"].tolist() == [k for _, k in cut], run.gaps
    said = " ".join(f.message for f in analyze_run(out, AnalysisOptions(model=False)).findings)
    assert "18 samples lost" in said, said
    assert "no sample was lost" not in said, said


def test_an_irregular_time_base_keeps_the_row_numbers(dyno, tmp_path):
    """A time step that is not a whole number of intervals (a logger without a fixed rate):
    the row number is the sample number, and nothing is said lost."""
    _, frame, _, mp = dyno
    odd = frame.copy()
    odd.loc[4000:, "Time [s]"] += 0.5 / RATE  # half an interval once
    csv = tmp_path / "odd.csv"
    odd.to_csv(csv, index=False)
    out = tmp_path / "odd.mcap"
    res = run_cli("import", csv, "--map", mp, "--rig", RIG, "--out", out)
    assert res.returncode == 0, res.stderr
    run = load_run(out)
    assert (np.diff(run.samples["seq"].to_numpy().astype(np.int64)) == 1).all()
    assert len(run.gaps) == 0


def test_a_wrapping_millisecond_counter_is_unwrapped(dyno, tmp_path):
    # a logger's time column as a 16-bit millisecond counter: it wraps at 65536 ms, so a run of
    # the dyno's length at 1 kHz would wrap several times; here the counter starts near its top
    # so it wraps within the first 2000 rows
    _, frame, _, _ = dyno
    small = frame.iloc[:3000].copy()
    ms = (64536.0 + small["Time [s]"] * 1e3) % 65536.0
    small["Counter [ms]"] = ms
    small.to_csv(tmp_path / "wrap.csv", index=False)
    plain = D.MAP_TOML.replace(
        'column = "Time [s]"\nunit = "s"', 'column = "Counter [ms]"\nunit = "ms"'
    )
    (tmp_path / "plain.toml").write_text(plain)
    # without saying so: the wrap is a step back in time, refused, and the hint names the key
    res = _import(tmp_path / "wrap.csv", tmp_path / "plain.toml", tmp_path / "plain.mcap")
    assert res.returncode == 2 and "goes back in time" in res.stderr, res.stderr
    assert "[time] wrap" in " ".join(res.stderr.split())
    (tmp_path / "wrap.toml").write_text(plain.replace('unit = "ms"', 'unit = "ms"\nwrap = 65536'))
    res = _import(tmp_path / "wrap.csv", tmp_path / "wrap.toml", tmp_path / "wrap.mcap")
    assert res.returncode == 0, res.stderr
    run = load_run(tmp_path / "wrap.mcap")
    np.testing.assert_array_equal(run.samples["daq_time_ns"], np.arange(3000) * 1_000_000)
    # a wrap with a fixed rate (no counter) is refused, naming the key
    (tmp_path / "bad.toml").write_text(
        D.MAP_TOML.replace('column = "Time [s]"\nunit = "s"', "rate_Hz = 250\nwrap = 65536")
    )
    res = _import(tmp_path / "wrap.csv", tmp_path / "bad.toml", tmp_path / "bad.mcap")
    assert res.returncode == 2 and "wrap" in res.stderr and "Traceback" not in res.stderr

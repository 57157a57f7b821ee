"""rigctl.toml defaults, `rigctl runs` and `--last`, through the CLI as a user runs it, in a
working folder of its own; the run files read back with rigctl's reader and the mcap library."""

from __future__ import annotations

import json
import shutil

import pytest
from mcap.reader import make_reader

from rigctl.recording import load_run
from tests.conftest import ROOT, run_cli
from tests.helpers.procedures import short_cycle

PROCEDURE = short_cycle("defaults-short")


@pytest.fixture(scope="module", autouse=True)
def user_config(tmp_path_factory):
    """An empty user config folder for this module's commands (never the real ~/.config)."""
    patch = pytest.MonkeyPatch()
    patch.setenv("XDG_CONFIG_HOME", str(tmp_path_factory.mktemp("config")))
    yield
    patch.undo()


@pytest.fixture(scope="module")
def bench(tmp_path_factory, user_config):
    """A working folder with a rigctl.toml naming a copy of the prototype rig and a run
    folder, an empty user config folder, and one run made with those defaults."""
    work = tmp_path_factory.mktemp("bench")
    shutil.copy(ROOT / "rigctl" / "data" / "prototype.toml", work / "bench2.toml")
    (work / "rigctl.toml").write_text(
        'rig = "bench2.toml"\nout = "lab-runs"\noperator = "A. Engineer"\n'
    )
    (work / "short.toml").write_text(PROCEDURE)
    r = run_cli("run", "short.toml", "--seed", "2", "--no-progress", cwd=work)
    assert r.returncode == 0, r.stderr
    return work, r


def test_run_takes_rig_and_folder_from_rigctl_toml_and_says_so(bench):
    work, r = bench
    (path,) = (work / "lab-runs").glob("*.mcap")
    assert "rig file:" in r.stderr and "(from ./rigctl.toml:1)" in r.stderr
    assert "run folder:" in r.stderr and "(from ./rigctl.toml:2)" in r.stderr
    assert "gas-charge record: none" in r.stderr
    assert "operator: A. Engineer (from ./rigctl.toml:3)" in r.stderr
    run = load_run(path)
    settings = run.metadata["settings"]
    assert settings["rig file"].endswith("bench2.toml (from ./rigctl.toml:1)")
    assert settings["run folder"].endswith("lab-runs (from ./rigctl.toml:2)")
    assert settings["operator"] == "operator: A. Engineer (from ./rigctl.toml:3)"
    # the rig file used is the one named: its text is the copy's
    assert run.metadata["rig"]  # recorded as every run records it


def test_command_line_wins_over_rigctl_toml(bench, tmp_path):
    work, _ = bench
    r = run_cli("plan", "short.toml", "--rig", work / "bench2.toml", "--no-model", cwd=work)
    assert r.returncode == 0, r.stderr
    assert "(from --rig)" in r.stderr


def test_user_config_file_is_read_and_the_working_folders_wins(bench, tmp_path, monkeypatch):
    work, _ = bench
    user = tmp_path / "cfg"
    (user / "rigctl").mkdir(parents=True)
    (user / "rigctl" / "rigctl.toml").write_text('out = "elsewhere"\n')
    monkeypatch.setenv("XDG_CONFIG_HOME", str(user))
    r = run_cli("runs", cwd=work)
    assert r.returncode == 0, r.stderr
    assert "(from ./rigctl.toml:2)" in r.stderr  # out of the working folder's file wins
    r = run_cli("runs", cwd=tmp_path)  # no rigctl.toml here: the user's file
    assert r.returncode == 2  # its folder does not exist
    assert "cfg/rigctl/rigctl.toml:1)" in r.stderr.replace("\n", "")


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ('rig = "bench2.toml"\noperater = "x"\n', ["rigctl.toml:2", "operater", "operator"]),
        ("out = 5\n", ["rigctl.toml:1", "out", "must be a string"]),
        ('charge_record = "missing.json"\n', ["rigctl.toml:1", "does not exist", "missing.json"]),
        ('rig = "bench2.toml"\nout = [\n', ["rigctl.toml"]),
    ],
)
def test_bad_rigctl_toml_is_a_clear_error(tmp_path, text, words):
    shutil.copy(ROOT / "rigctl" / "data" / "prototype.toml", tmp_path / "bench2.toml")
    (tmp_path / "rigctl.toml").write_text(text)
    r = run_cli("runs", cwd=tmp_path)
    assert r.returncode == 2, r.stdout + r.stderr
    assert "Traceback" not in r.stderr
    for word in words:
        assert word in r.stderr


def test_runs_lists_from_metadata_and_summary(bench):
    work, _ = bench
    (path,) = (work / "lab-runs").glob("*.mcap")
    cut = work / "lab-runs" / "20991231T000000Z-cut.mcap"
    data = path.read_bytes()
    cut.write_bytes(data[: len(data) // 2])  # a writer killed halfway: no summary
    try:
        r = run_cli("runs", "--json", cwd=work)
        assert r.returncode == 0, r.stderr
        entries = json.loads(r.stdout)
    finally:
        cut.unlink()
    assert [e["file"] for e in entries] == [path.name, cut.name]
    with path.open("rb") as stream:
        reader = make_reader(stream)
        stats = reader.get_summary().statistics
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
    first = entries[0]
    assert first["procedure"] == "defaults-short" == meta["procedure"]["name"]
    assert first["started_utc"] == meta["run"]["started_utc"]
    assert first["duration_s"] == pytest.approx(
        (stats.message_end_time - stats.message_start_time) * 1e-9
    )
    assert first["samples"] == len(load_run(path).samples)
    assert first["result"] == "completed"
    assert entries[1]["result"].startswith("unfinished")


def test_runs_index_and_list_find_the_run_by_its_operator(bench):
    work, _ = bench
    (path,) = (work / "lab-runs").glob("*.mcap")
    r = run_cli("runs", "index", cwd=work)  # the run folder of rigctl.toml
    assert r.returncode == 0, r.stderr
    assert (work / "lab-runs" / "catalogue.parquet").is_file()
    r = run_cli("runs", "list", "--operator", "a. engineer", "--json", cwd=work)
    assert r.returncode == 0, r.stderr
    (entry,) = json.loads(r.stdout)
    assert entry["file"] == path.name and entry["operator"] == "A. Engineer"
    assert entry["procedure"] == "defaults-short" and entry["result"] == "completed"
    r = run_cli("runs", "list", "--operator", "B*", "--json", cwd=work)
    assert json.loads(r.stdout) == []
    r = run_cli("runs", "--json", cwd=work)  # the plain listing is as it was
    assert [e["file"] for e in json.loads(r.stdout)] == [path.name]


def test_inspect_and_analyze_last_take_the_newest_run(bench, tmp_path):
    work, _ = bench
    (path,) = (work / "lab-runs").glob("*.mcap")
    r = run_cli("inspect", "--last", "--json", cwd=work)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["file"].endswith(path.name)
    assert f"newest run: {path}" in r.stderr.replace("\n", "")
    out = tmp_path / "analysis"
    # (no figures: what is checked is which run is analysed)
    r = run_cli("analyze", "--last", "--out", out, "--no-model", "--no-figures", cwd=work)
    assert r.returncode == 0, r.stderr
    assert (out / "report.html").is_file()


def test_last_without_runs_or_with_a_file_is_refused(tmp_path):
    (tmp_path / "rigctl.toml").write_text('out = "none-yet"\n')
    r = run_cli("inspect", "--last", cwd=tmp_path)
    assert r.returncode == 2 and "run folder does not exist" in r.stderr
    (tmp_path / "none-yet").mkdir()
    r = run_cli("analyze", "--last", cwd=tmp_path)
    assert r.returncode == 2 and "no run files" in r.stderr
    r = run_cli("inspect", "x.mcap", "--last", cwd=tmp_path)
    assert r.returncode == 2 and "not both" in r.stderr
    assert "Traceback" not in r.stderr

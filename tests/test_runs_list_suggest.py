"""`rigctl runs list --procedure NAME` with a name no run of the catalogue has (a typo): the
nearest procedure names the catalogue holds are suggested, on stderr; a name it has is not
questioned."""

from __future__ import annotations

import json
import shutil

import pytest

from tests.conftest import ROOT, run_cli

#: the procedures of the sample runs: damping-short (2), smoke (2), spring-short (1)
SAMPLES = sorted((ROOT / "sample_runs").glob("*.mcap"))


@pytest.fixture(scope="module")
def catalogue(tmp_path_factory):
    folder = tmp_path_factory.mktemp("runs")
    for path in SAMPLES:
        shutil.copy(path, folder / path.name)
    res = run_cli("runs", "index", folder)
    assert res.returncode == 0, res.stderr
    return folder


def _err(res) -> str:
    return " ".join(res.stderr.split())


def test_a_misspelt_procedure_gets_the_nearest_names(catalogue):
    res = run_cli("runs", "list", catalogue, "--procedure", "dampnig-short")
    assert res.returncode == 0, res.stderr
    assert "matches the filters" in res.stdout
    err = _err(res)
    assert "--procedure 'dampnig-short': no run in" in err
    assert "did you mean 'damping-short'" in err
    assert "'smoke'" not in err  # not near: not suggested


def test_json_stays_json_and_the_suggestion_goes_to_stderr(catalogue):
    res = run_cli("runs", "list", catalogue, "--procedure", "smok", "--json")
    assert json.loads(res.stdout) == []
    assert "did you mean 'smoke'?" in _err(res)


def test_nothing_near_lists_the_procedures_it_holds(catalogue):
    res = run_cli("runs", "list", catalogue, "--procedure", "xyzzy")
    assert "the procedures it holds: damping-short, smoke, spring-short" in _err(res)


def test_a_known_procedure_is_not_questioned(catalogue):
    res = run_cli("runs", "list", catalogue, "--procedure", "Smoke", "--json")
    assert len(json.loads(res.stdout)) == 2
    assert "--procedure" not in res.stderr
    res = run_cli("runs", "list", catalogue, "--procedure", "spring-*", "--json")
    assert len(json.loads(res.stdout)) == 1
    assert "--procedure" not in res.stderr

"""`rigctl runs index` and `rigctl runs list` of a folder without run files: not an error
(exit 0, as `rigctl runs` of an empty run folder), and said in words, never a silent 0."""

from __future__ import annotations

from tests.conftest import run_cli


def _said(res) -> str:
    return " ".join((res.stdout + res.stderr).split())


def test_index_of_a_folder_without_runs_says_none_were_found(tmp_path):
    folder = tmp_path / "bench-day"
    (folder / "notes").mkdir(parents=True)
    (folder / "notes" / "readme.txt").write_text("no runs yet\n")
    res = run_cli("runs", "index", folder)
    assert res.returncode == 0, res.stdout + res.stderr
    assert f"no run files (*.mcap) found in {folder} or below" in _said(res)
    assert (folder / "catalogue.parquet").is_file()

    res = run_cli("runs", "list", folder)
    assert res.returncode == 0, res.stdout + res.stderr
    assert f"no runs in {folder / 'catalogue.parquet'}" in _said(res)

    # the same choice as the run folder's own listing of an empty folder
    res = run_cli("runs", "--dir", folder)
    assert res.returncode == 0
    assert f"no run files (*.mcap) in {folder}" in _said(res)


def test_help_states_the_exit_status_of_an_empty_folder():
    for command in ("index", "list"):
        res = run_cli("runs", command, "--help", columns=200)
        assert res.returncode == 0
        assert "exit 0" in _said(res), command

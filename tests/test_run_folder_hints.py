"""A missing run folder's hint names what the command itself takes: `analyze --last` and
`inspect --last` have no folder option (rigctl.toml's out, or a run file instead), `rigctl runs`
has --dir, `rigctl runs index` a FOLDER argument; and the folder's source is the option given."""

from __future__ import annotations

from tests.conftest import run_cli


def _said(res) -> str:
    return " ".join((res.stdout + res.stderr).split())


def test_last_without_a_run_folder_names_no_option_the_command_lacks(tmp_path):
    for command in ("analyze", "inspect"):
        res = run_cli(command, "--last", cwd=tmp_path, columns=300)
        assert res.returncode == 2, res.stderr
        said = _said(res)
        assert "runs: the run folder does not exist" in said
        assert "--dir" not in said, command
        assert 'set out = "..." in rigctl.toml, or name the run file instead of --last' in said


def test_runs_names_its_own_option_as_the_folders_source_and_in_the_hint(tmp_path):
    res = run_cli("runs", "--dir", "nodir", cwd=tmp_path, columns=300)
    assert res.returncode == 2
    said = _said(res)
    assert "run folder: nodir (from --dir)" in said and "--out" not in said
    assert "give it with --dir" in said


def test_runs_index_names_its_folder_argument(tmp_path):
    res = run_cli("runs", "index", "nodir", cwd=tmp_path, columns=300)
    assert res.returncode == 2
    said = _said(res)
    assert "nodir: the run folder does not exist" in said
    assert "--dir" not in said and "give it as the FOLDER argument" in said

"""`rigctl checklist gas-charge` says who the operator is and where the name came from
(--operator, rigctl.toml, the answers file), never "asked" for a name it then takes from a file."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.checklist._answers_data import full, write_answers
from tests.conftest import run_cli


@pytest.fixture(autouse=True)
def _no_user_defaults(tmp_path, monkeypatch):
    """No ~/.config/rigctl/rigctl.toml of whoever runs the tests."""
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "config"))


def _charge(tmp_path: Path, *extra: str, operator: str | None = "A. Tester", cwd=None):
    answers = write_answers(tmp_path / "answers.toml", full(), operator=operator)
    out = tmp_path / "charge.json"
    res = run_cli(
        "checklist", "gas-charge", "--answers", answers, "--out", out, *extra,
        cwd=cwd, columns=200,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    lines = [ln for ln in res.stderr.splitlines() if ln.startswith("operator:")]
    return lines, json.loads(out.read_text(encoding="utf-8"))["operator"], answers


def test_the_answers_files_operator_is_said_to_be_from_it(tmp_path):
    lines, recorded, answers = _charge(tmp_path, cwd=tmp_path)
    assert recorded == "A. Tester"
    # write_answers puts `operator = ...` on the file's first line
    assert lines == [f"operator: A. Tester (from the answers file {answers}:1)"]


def test_operator_option_wins_and_says_what_it_replaced(tmp_path):
    lines, recorded, _ = _charge(tmp_path, "--operator", "J. Doe", cwd=tmp_path)
    assert recorded == "J. Doe"
    assert lines == [
        "operator: J. Doe (from --operator); the answers file's 'A. Tester' is not taken"
    ]


def test_rigctl_toml_operator_is_said_to_be_from_it(tmp_path):
    (tmp_path / "rigctl.toml").write_text('# bench defaults\noperator = "T. Oml"\n')
    lines, recorded, _ = _charge(tmp_path, operator=None, cwd=tmp_path)
    assert recorded == "T. Oml"
    assert lines == ["operator: T. Oml (from ./rigctl.toml:2)"]


def _lines(res) -> list[str]:
    return [" ".join(ln.split()) for ln in res.stderr.splitlines() if ln.startswith("operator:")]


def test_a_typed_name_and_a_resumed_record_are_said_to_be_so(tmp_path):
    out = tmp_path / "charge.json"
    # the name at the prompt, then end of input at the first step: the record is kept
    res = run_cli("checklist", "gas-charge", "--out", out, input="J. Typed\n", columns=200)
    assert res.returncode == 130, res.stderr
    assert _lines(res) == [
        "operator: asked (no --operator, none in rigctl.toml, the answers file or the record)",
        "operator: J. Typed (typed at the prompt)",
    ]
    res = run_cli("checklist", "gas-charge", "--resume", out, input="", columns=200)
    assert _lines(res) == [f"operator: J. Typed (from the resumed record {out})"]
    res = run_cli(
        "checklist", "gas-charge", "--resume", out, "--operator", "K. Second", input="",
        columns=200,
    )  # fmt: skip
    assert _lines(res) == ["operator: K. Second (from --operator; the record's: J. Typed)"]
    assert json.loads(out.read_text(encoding="utf-8"))["operators"] == ["J. Typed", "K. Second"]

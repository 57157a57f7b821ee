"""Help text as a user reads it on a narrow terminal: wrapped to the width, nothing cut off."""

from __future__ import annotations

import itertools
import re

import pytest

from tests.conftest import run_cli, run_cli_process

COMMANDS = [
    (),
    ("plan",),
    ("run",),
    ("inspect",),
    ("recover",),
    ("analyze",),
    ("compare",),
    ("batch",),
    ("batch", "analyze"),
    ("checklist", "gas-charge"),
    ("model",),
    ("model", "damping"),
    ("model", "spring"),
    ("model", "simulate"),
    ("model", "params"),
    ("rig",),
    ("rig", "dbc"),
]

#: a description line this much shorter than the 80-column width, followed by more text of
#: the same paragraph, is a hard line break left in a docstring
_RAGGED = 60


def _description(text: str) -> list[str]:
    """The prose between the usage line and the first panel, one entry per printed line."""
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if "Usage:" in line) + 1
    end = next(i for i, line in enumerate(lines) if line.startswith("╭"))
    return [line.strip() for line in lines[start:end]]


@pytest.mark.parametrize("command", COMMANDS, ids=lambda c: " ".join(c) or "rigctl")
def test_help_at_80_columns_is_wrapped_to_the_terminal(command):
    result = run_cli(*command, "--help", columns=80)
    assert result.returncode == 0, result.stderr
    assert "…" not in result.stdout, "help text cut off with an ellipsis"
    prose = _description(result.stdout)
    for line, following in itertools.pairwise(prose):
        # a list item or the end of a paragraph may be short; a line inside one may not
        if line and following and not re.match(r"[-*•]\s", following) and not line.endswith(":"):
            assert len(line) >= _RAGGED, f"ragged help line: {line!r} then {following!r}"


def test_command_list_shows_one_sentence_per_command():
    result = run_cli_process("--help", columns=80)
    assert result.returncode == 0
    commands = result.stdout[result.stdout.index("Commands") :]
    # inspect and recover say in a sentence what they do; the details are in their own help
    assert "Show what a run file holds, without changing it." in commands
    assert "attachments." not in commands


def _commands() -> list[tuple[str, ...]]:
    """Every command and group of rigctl, as a user types it (``("batch", "analyze")``)."""
    import typer

    from rigctl.cli import app

    def walk(command: object, path: tuple[str, ...]) -> list[tuple[str, ...]]:
        found = [path]
        for name, sub in getattr(command, "commands", {}).items():
            found += walk(sub, (*path, name))
        return found

    return walk(typer.main.get_command(app), ())


def test_no_help_shows_a_list_annotation():
    commands = _commands()
    assert ("compare",) in commands and ("batch", "analyze") in commands
    for command in commands:
        result = run_cli(*command, "--help", columns=120)
        assert result.returncode == 0, (command, result.stderr)
        assert "<list[" not in result.stdout, " ".join(command)


@pytest.mark.parametrize(
    ("command", "argument", "shown"),
    [
        (("compare",), "runs...", "<path>..."),
        (("identify",), "RUN.mcap", "<path>..."),
        (("batch", "analyze"), "patterns...", "<str>..."),
    ],
)
def test_a_list_argument_shows_its_elements_type(command, argument, shown):
    result = run_cli(*command, "--help", columns=120)
    assert result.returncode == 0, result.stderr
    row = next(line for line in result.stdout.splitlines() if f" {argument} " in line)
    assert row.split()[2:4] == [argument, shown], row


def test_no_help_text_loses_a_bracketed_word_to_markup():
    """Help is rendered as rich markup, where "[model]" or "[mm/s]" (a word in brackets that
    starts in lower case) is taken for a style tag and vanishes from what the user reads: every
    such bracket in a help text or a command's docstring must be escaped ("\\\\[model]")."""
    import ast
    from pathlib import Path

    tag = re.compile(r"(?<!\\)\[[a-z#/@][^\[\]]*\]")
    found = []
    for path in sorted((Path(__file__).parents[1] / "rigctl" / "cli").glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            texts = []
            if isinstance(node, ast.keyword) and node.arg == "help":
                try:
                    texts.append(ast.literal_eval(node.value))
                except ValueError:
                    continue  # an f-string: checked where it is rendered
            if isinstance(node, ast.FunctionDef) and any(
                isinstance(d, ast.Call) and getattr(d.func, "attr", "") == "command"
                for d in node.decorator_list
            ):
                texts.append(ast.get_docstring(node) or "")
            found += [
                (path.name, node.lineno, m)
                for t in texts
                if isinstance(t, str)
                for m in tag.findall(t)
            ]
    assert not found, found

from __future__ import annotations

import re

from rigctl import __version__


def test_version(cli_process):
    result = cli_process("--version")
    assert result.returncode == 0
    assert result.stdout.strip() == f"rigctl {__version__}"
    assert re.fullmatch(r"\d+\.\d+\.\d+.*", __version__)


def test_help_lists_units_and_sign_convention(cli_process):
    result = cli_process("--help")
    assert result.returncode == 0
    assert "positive in compression" in result.stdout


def test_unknown_command_is_an_error(cli):
    result = cli("no-such-command")
    assert result.returncode != 0
    assert "Traceback" not in result.stderr

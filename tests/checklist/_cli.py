"""The CLI run in-process (tests/conftest.py run_cli), for the many bad-input cases: the same
command function and error formatting as a subprocess, without paying the interpreter start-up
and the compiled model's loading for every case."""

from __future__ import annotations

import os
from dataclasses import dataclass

from tests.conftest import run_cli


@dataclass
class Result:
    returncode: int
    stdout: str
    #: with rich's line wrapping undone (words joined by single spaces)
    stderr: str


def run_inprocess(*args: str | os.PathLike[str]) -> Result:
    # 200 columns: the messages name long temporary paths, which rich would wrap mid-path
    result = run_cli(*args, columns=200)
    return Result(result.returncode, result.stdout, " ".join(result.stderr.split()))

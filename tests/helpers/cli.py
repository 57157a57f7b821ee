"""``rigctl ARGS`` as a user runs it, for the tests (and ``tests/_warm_up.py``, which runs
before the test extras are installed: nothing here imports pytest).

``run_cli`` runs ``rigctl ARGS`` in the test's own interpreter through typer's ``CliRunner``:
the same argument parsing, command functions, error formatting and exit codes as the installed
program, with stdout and stderr captured, the terminal ``columns`` wide, no colour, and the
working directory and environment a subprocess would get. It returns what
``subprocess.run`` would, so a test reads ``returncode``, ``stdout`` and ``stderr`` either way.
Starting a process per call would import numba, pandas and matplotlib again for every case.

``run_cli_process`` starts a real ``python -m rigctl``, for what only a real process shows:
help as a user's shell prints it, signals, terminals, ``python -m rigctl`` itself.

``RIGCTL_TEST_CLI=process`` makes ``run_cli`` start a real process too (the whole suite as a
user's shell would run every command; several times slower).
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import threading
import traceback
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]

#: the program name click derives for ``python -m rigctl`` (usage lines name it)
_PROG_NAME = "python -m rigctl"

#: the handlers a command may install (put back after each in-process command)
_SIGNALS = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, n))

#: what rich.Console reads from the environment and the terminal when it is built; the CLI's
#: module-level consoles were built when rigctl.cli was first imported, under pytest
_CONSOLE_ENVIRONMENT = (
    "is_jupyter",
    "legacy_windows",
    "_width",
    "_height",
    "_color_system",
    "no_color",
    "is_interactive",
)


def _environment(columns: int) -> dict[str, str]:
    """What the command's environment adds to ours: terminal width, no colour."""
    return {"COLUMNS": str(columns), "NO_COLOR": "1", "TERM": "dumb"}


def run_cli_process(
    *args: str | os.PathLike[str],
    cwd: Path | None = None,
    timeout: float = 300,
    input: str | None = None,
    columns: int = 160,
) -> subprocess.CompletedProcess[str]:
    """``python -m rigctl ARGS`` in a real subprocess, as a user types it.

    ``columns`` is the terminal width the command sees (rich wraps its output to it).
    """
    return subprocess.run(
        [sys.executable, "-m", "rigctl", *map(str, args)],
        cwd=cwd or ROOT,
        capture_output=True,
        text=True,
        timeout=timeout,
        env=dict(os.environ, **_environment(columns)),
        input=input,
    )


def console_script(folder: Path) -> Path:
    """A ``rigctl`` script in ``folder`` as pip writes it for ``[project.scripts]``: a process
    started from it has the script's folder first on its path, not its working directory (as
    ``python -m rigctl`` has)."""
    folder.mkdir(parents=True, exist_ok=True)
    script = folder / "rigctl"
    # the guard, as in pip's scripts: a process that multiprocessing starts imports the script
    script.write_text(
        "import sys\n\nfrom rigctl.cli import main\n\n"
        "if __name__ == '__main__':\n    sys.exit(main())\n"
    )
    return script


def start_cli_process(
    *args: str | os.PathLike[str],
    cwd: Path | None = None,
    columns: int = 160,
    script: Path | None = None,
) -> subprocess.Popen[str]:
    """``python -m rigctl ARGS`` started in a real subprocess as ``run_cli_process`` starts it,
    its output to pipes: the test does other work while it runs, then reads its output with
    ``communicate``. ``script``: ``python SCRIPT ARGS`` instead (``console_script``)."""
    program = [str(script)] if script is not None else ["-m", "rigctl"]
    return subprocess.Popen(
        [sys.executable, *program, *map(str, args)],
        cwd=cwd or ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=dict(os.environ, **_environment(columns)),
    )


@contextlib.contextmanager
def _consoles_as_at_start_up() -> Iterator[None]:
    """Give the CLI's shared consoles what they would read from this environment at start-up.

    Run inside the command's environment (COLUMNS, NO_COLOR, TERM set, stdout a pipe)."""
    from rich.console import Console

    import rigctl.cli

    consoles = (rigctl.cli.console, rigctl.cli.err_console)
    saved = [{k: vars(c)[k] for k in _CONSOLE_ENVIRONMENT} for c in consoles]
    for c in consoles:
        fresh = vars(Console(stderr=c.stderr))
        vars(c).update({k: fresh[k] for k in _CONSOLE_ENVIRONMENT})
    try:
        yield
    finally:
        for c, before in zip(consoles, saved, strict=True):
            vars(c).update(before)


@contextlib.contextmanager
def _warnings_as_in_a_new_interpreter() -> Iterator[None]:
    """Python's default warning filters, warnings printed to stderr: a warning in a command
    is a line on stderr, as for a user, not an exception from pytest's ``error`` filter."""
    with warnings.catch_warnings():
        warnings.resetwarnings()
        warnings.simplefilter("default")
        for category in (
            DeprecationWarning,
            PendingDeprecationWarning,
            ImportWarning,
            ResourceWarning,
        ):
            warnings.simplefilter("ignore", category)

        def show(message, category, filename, lineno, file=None, line=None):
            sys.stderr.write(warnings.formatwarning(message, category, filename, lineno, line))

        warnings.showwarning = show
        yield


def _command_built_once() -> None:
    """Make typer's ``CliRunner`` build rigctl's click command once per interpreter.

    ``CliRunner.invoke`` turns the typer app into a click command on every call: it reads
    every command function's signature and type hints (~50 ms), which over the suite's
    thousand in-process commands was a minute of CPU. The command is the same object
    ``rigctl`` builds at start-up (``typer.main.get_command``), built from the same
    functions; only the rebuilding is skipped."""
    import typer.testing

    build = typer.testing._get_command
    if getattr(build, "rigctl_once", False):
        return
    built: dict[int, Any] = {}

    def once(app: Any) -> Any:
        if id(app) not in built:
            built[id(app)] = (app, build(app))
        return built[id(app)][1]

    once.rigctl_once = True  # type: ignore[attr-defined]
    typer.testing._get_command = once


def _run_in_process(
    args: tuple[str | os.PathLike[str], ...],
    cwd: Path | None,
    input: str | None,
    columns: int,
) -> subprocess.CompletedProcess[str]:
    from typer.testing import CliRunner

    from rigctl.cli import app

    _command_built_once()
    argv = [str(a) for a in args]
    handlers = {s: signal.getsignal(s) for s in _SIGNALS}
    environ = dict(os.environ)
    threads = set(threading.enumerate())
    here = os.getcwd()
    os.chdir(cwd or ROOT)
    try:
        runner = CliRunner()
        with (
            # the command's environment and pipes, set first so the consoles are built in them
            runner.isolation(env=_environment(columns)),
            _consoles_as_at_start_up(),
            _warnings_as_in_a_new_interpreter(),
        ):
            result = runner.invoke(app, argv, input=input, prog_name=_PROG_NAME)
    finally:
        os.chdir(here)
    stderr = result.stderr
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        # an unexpected exception: a real process prints its traceback and exits 1
        stderr += "".join(traceback.format_exception(*result.exc_info))
    # the process would end here, and its signal handlers with it: `rigctl run` ignores
    # SIGINT/SIGTERM/SIGHUP from the moment its exit code is decided until it exits
    for s, handler in handlers.items():
        signal.signal(s, handler)
    # a command must leave nothing else behind that a later command (or test) would see
    assert dict(os.environ) == environ, f"{argv}: environment changed"
    left = [t for t in threading.enumerate() if t not in threads]
    for t in left:  # rich's display refresh and the bench threads are told to stop, not joined
        t.join(timeout=5)
    left = [t for t in left if t.is_alive()]
    assert not left, f"{argv}: threads still running: {left}"
    return subprocess.CompletedProcess(
        [sys.executable, "-m", "rigctl", *argv], result.exit_code, result.stdout, stderr
    )


def run_cli(
    *args: str | os.PathLike[str],
    cwd: Path | None = None,
    timeout: float = 300,
    input: str | None = None,
    columns: int = 160,
) -> subprocess.CompletedProcess[str]:
    """``rigctl ARGS`` as a user types it, run in this interpreter; returns what a completed
    process would (``returncode``, ``stdout``, ``stderr``).

    ``columns`` is the terminal width the command sees (rich wraps its output to it).
    ``timeout`` applies to a real process (``RIGCTL_TEST_CLI=process``); in-process, the
    per-test timeout (pytest-timeout) bounds the command.
    """
    if os.environ.get("RIGCTL_TEST_CLI") == "process":
        return run_cli_process(*args, cwd=cwd, timeout=timeout, input=input, columns=columns)
    return _run_in_process(args, cwd, input, columns)

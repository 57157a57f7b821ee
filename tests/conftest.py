"""Shared test helpers: run the CLI as a user does.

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

Keeping the suite fast (``make test`` under 2 minutes on 2 cores):

- Make a simulated or recorded run once, in a ``scope="module"`` (or ``"session"``) fixture, and
  keep it short; ``make test`` runs a module's tests on one worker (``--dist loadscope``), so a
  module-scoped run is made once; several runs one after another in-process with ``run_cli``
  (``tests/analysis/test_accuracy.py``): the worker has the compiled model loaded.
- Use ``run_cli`` (in-process) unless the test is about the process itself.
- ``rigctl analyze --no-figures`` where no figure is checked (they are most of its time).
- A ``rigctl batch analyze`` that is not about the batch's own local cluster runs on one worker
  thread in the test's interpreter (``tests/helpers/cluster.py``, ``--scheduler``): a local
  cluster costs ~6 s of CPU (worker processes, a forkserver importing the analysis stack).
- Import a heavy library a few tests need (CoolProp: ``tests/helpers/coolprop.py``) where it
  is used, not at the top of the module: every worker imports every test module.
- The model and the bench are compiled once per tree before the workers start
  (``pytest_sessionstart`` below, ``tests/_warm_up.py``); nothing to do in a test.
- Mark a module that makes long runs ``slow``: its tests are handed out first, then those of
  the modules that start real processes (``pytest_collection_modifyitems`` below), so that no
  worker starts one while the other has nothing left to do.
"""

from __future__ import annotations

import contextlib
import gc
import os
import signal
import subprocess
import sys
import threading
import traceback
import warnings
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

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


def _run_in_process(
    args: tuple[str | os.PathLike[str], ...],
    cwd: Path | None,
    input: str | None,
    columns: int,
) -> subprocess.CompletedProcess[str]:
    from typer.testing import CliRunner

    from rigctl.cli import app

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


@pytest.fixture
def cli():
    return run_cli


@pytest.fixture
def cli_process():
    return run_cli_process


#: numba's cache indexes of the strut stepper and of the bench's block packer: present once the
#: model and the bench were compiled in this tree (``tests/_warm_up.py``)
_COMPILED = (
    (ROOT / "rigctl" / "model" / "__pycache__", "strut._strut_loop-*.nbi"),
    (ROOT / "rigctl" / "rig" / "__pycache__", "sim._pack_block-*.nbi"),
)


def _compiled() -> bool:
    return all(any(folder.glob(pattern)) for folder, pattern in _COMPILED)


@pytest.hookimpl(tryfirst=True)
def pytest_sessionstart(session: pytest.Session) -> None:
    """With workers (``-n``), compile the model and the bench once before they start, when
    this tree has no numba cache yet (a fresh clone): otherwise every worker, and every
    ``rigctl run`` a fixture starts beside another, compiles them itself (~30 s CPU each)."""
    config = session.config
    workers = getattr(config.option, "numprocesses", None)
    if not workers or hasattr(config, "workerinput") or _compiled():
        return
    from tests._warm_up import warm_up

    warm_up()


def pytest_collection_finish(session: pytest.Session) -> None:
    """Once the tests are collected, keep what is loaded by then out of the garbage collector's
    way (``gc.freeze``): numba, scipy, pandas, matplotlib and rigctl are millions of objects
    that live until the worker ends, and every full collection (a few hundred in a run of the
    suite) walked them all, ~0.13 s each. Objects made by the tests are collected as before."""
    gc.collect()
    gc.freeze()


#: what a test module that starts real processes (``rigctl`` as a user's shell runs it, a
#: pseudo-terminal) has among its names: each process costs seconds of CPU to start and the test
#: waits on the wall clock for it
_PROCESS_NAMES = frozenset({"run_cli_process", "subprocess", "pty", "pexpect"})


def _starts_processes(item: pytest.Item) -> bool:
    module = getattr(item, "module", None)
    return "cli_process" in getattr(item, "fixturenames", ()) or (
        module is not None and not _PROCESS_NAMES.isdisjoint(vars(module))
    )


def pytest_collection_modifyitems(session: pytest.Session, items: list[pytest.Item]) -> None:
    """The modules with a ``slow`` test first, then those that start real processes, each
    module's tests kept together and in order.

    ``make test`` hands the modules to the workers in this order (``--dist loadscope
    --no-loadscope-reorder``): the long ones start first and the short ones fill in around
    them, instead of a long module starting last on one worker while the other is idle.
    """
    slow = {item.path for item in items if item.get_closest_marker("slow") is not None}
    processes = {item.path for item in items if _starts_processes(item)}
    # stable: the order is kept otherwise
    items.sort(key=lambda item: (item.path not in slow, item.path not in processes))

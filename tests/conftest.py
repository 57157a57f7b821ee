"""Shared test fixtures and the order the tests run in; ``run_cli`` and ``run_cli_process``
(``tests/helpers/cli.py``: run the CLI as a user does) are imported from here too.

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

import gc

import pytest

from tests.helpers.cli import ROOT, run_cli, run_cli_process

__all__ = ["ROOT", "run_cli", "run_cli_process"]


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

"""Figures drawn in two processes: a share of them in a forked child while this process draws
the rest (and writes the tables meanwhile).

matplotlib draws in Python, one figure at a time, and is not thread-safe: on a machine with two
cores, the second core only helps from another process. A forked child sees the analysis as it
is (copy-on-write: nothing is pickled, the hour of samples the loops figure draws from is not
copied), draws its share into the same folder and reports the files it wrote through a pipe.

The child is forked only where that is safe and useful: ``os.fork`` exists, this process may run
on two or more cores, and it runs no other thread (a thread holding a lock at the fork would
leave it held in the child; a Dask worker, for one, runs several). Otherwise, and for a single
figure, everything is drawn here, in order.

Nothing is lost when the child fails: its figures are then drawn here, so an error is raised
where it would have been without the child, with its own message. When this process fails or
is interrupted, the child is killed and reaped before the error goes on.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import threading
from collections.abc import Callable, Mapping
from pathlib import Path

#: a figure's drawing: writes it and returns the file written
Drawing = Callable[[], Path]


def usable_processes() -> int:
    """Processes the figures may be drawn in here: 2 where forking a child is safe and there
    is a second core for it, else 1."""
    if not hasattr(os, "fork") or threading.active_count() != 1:
        return 1
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cores = os.cpu_count() or 1
    return 2 if cores >= 2 else 1


def split(cost: Mapping[str, float], first_load: float = 0.0) -> tuple[list[str], list[str]]:
    """(this process' names, the child's names): longest first, each to the one with less to
    do so far (the classic LPT rule); this process starts with ``first_load`` (the tables it
    writes meanwhile). Each keeps the order of ``cost``."""
    load = [first_load, 0.0]
    share: list[set[str]] = [set(), set()]
    for name in sorted(cost, key=lambda n: -cost[n]):
        k = 0 if load[0] <= load[1] else 1
        share[k].add(name)
        load[k] += cost[name]
    return [n for n in cost if n in share[0]], [n for n in cost if n in share[1]]


def draw(
    drawings: Mapping[str, Drawing],
    cost: Mapping[str, float],
    *,
    processes: int = 1,
    meanwhile: Callable[[], None] | None = None,
    meanwhile_cost: float = 0.0,
) -> dict[str, Path]:
    """Every drawing's file, by name (in the order of ``drawings``); ``meanwhile`` is called
    here while the child draws (or first, without one). ``cost``: each drawing's relative cost
    (a missing name counts 1), to share them; ``processes`` > 1 asks for the child where
    ``usable_processes`` allows it."""
    names = list(drawings)
    if processes < 2 or len(names) < 2 or usable_processes() < 2:
        if meanwhile is not None:
            meanwhile()
        return {name: drawings[name]() for name in names}
    mine, theirs = split({n: float(cost.get(n, 1.0)) for n in names}, meanwhile_cost)
    if not theirs:
        if meanwhile is not None:
            meanwhile()
        return {name: drawings[name]() for name in names}
    read_end, write_end = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: draw its share, say what it wrote, leave without cleaning up
        code = 1
        try:
            os.close(read_end)
            written = {name: str(drawings[name]()) for name in theirs}
            with os.fdopen(write_end, "w", encoding="utf-8") as pipe:
                json.dump(written, pipe)
            code = 0
        except BaseException:  # anything: the parent draws them again (and raises it)
            code = 1
        finally:
            os._exit(code)
    os.close(write_end)
    files: dict[str, Path] = {}
    try:
        if meanwhile is not None:
            meanwhile()
        for name in mine:
            files[name] = drawings[name]()
        with os.fdopen(read_end, encoding="utf-8") as pipe:
            read_end = -1
            reply = pipe.read()
        _, status = os.waitpid(pid, 0)
        pid = 0
    finally:
        if read_end >= 0:
            os.close(read_end)
        if pid:  # this process failed or was interrupted: the child goes too
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
    theirs_files = _reply(reply, theirs) if os.waitstatus_to_exitcode(status) == 0 else None
    if theirs_files is None:  # the child failed: its figures are drawn here
        theirs_files = {name: drawings[name]() for name in theirs}
    files.update(theirs_files)
    return {name: files[name] for name in names}


def _reply(text: str, names: list[str]) -> dict[str, Path] | None:
    """The child's files, when its reply names each of ``names`` and each file exists."""
    try:
        got = json.loads(text)
    except ValueError:
        return None
    if not isinstance(got, dict) or set(got) != set(names):
        return None
    files = {name: Path(got[name]) for name in names}
    return files if all(path.is_file() for path in files.values()) else None

"""Figures shared with a forked child (``rigctl.analysis.plots._parallel``): the child really
draws a share, its files are those one process draws (matplotlib's PNGs byte for byte), a
failing child loses nothing, an error here takes the child with it, and no child is forked where
that is unsafe.

The drawings write the pid of the process that drew them, which says who drew what. They run in
a new interpreter, one thread, as ``rigctl analyze`` is when it writes (a test process may run
threads that earlier tests left, a Dask client's for one): the cases all in one
(``SCENARIOS``), each in its own folder, each reporting what it saw as JSON.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from rigctl.analysis.plots._parallel import split

SAMPLE_RUNS = Path(__file__).resolve().parents[2] / "sample_runs"

SCENARIOS = r"""
import json, os, sys, threading, time
from pathlib import Path
from rigctl.analysis.plots import _parallel

root = Path(sys.argv[1])
parent = os.getpid()
COST = {"a": 3.0, "b": 2.0, "c": 2.0, "d": 1.0}

def writer(out, name, fail_in_child=False, fail_here=False, slow_in_child=False):
    def draw():
        if os.getpid() != parent and fail_in_child:
            raise RuntimeError("the child's drawing fails")
        if os.getpid() != parent and slow_in_child:
            time.sleep(60)
        if os.getpid() == parent and fail_here:
            raise ValueError(f"{name} cannot be drawn")
        path = out / f"{name}.txt"
        path.write_text(str(os.getpid()))
        return path
    return draw

def drew(out):
    return {p.stem: int(p.read_text()) for p in sorted(out.glob("*.txt"))}

def no_child_left():
    try:
        os.waitpid(-1, os.WNOHANG)
    except ChildProcessError:
        return True
    return False

def folder(name):
    out = root / name
    out.mkdir()
    return out

seen = {"parent": parent, "threads": threading.active_count(),
        "usable": _parallel.usable_processes()}

out = folder("shared")
meanwhile = []
files = _parallel.draw({n: writer(out, n) for n in COST}, COST, processes=2,
                       meanwhile=lambda: meanwhile.append(os.getpid()))
seen["shared"] = {"files": {k: str(v) for k, v in files.items()}, "drew": drew(out),
                  "meanwhile": meanwhile, "reaped": no_child_left()}

out = folder("one")
_parallel.draw({n: writer(out, n) for n in COST}, COST, processes=1)
seen["one"] = {"drew": drew(out)}

out = folder("thread")
stop = threading.Event()
other = threading.Thread(target=stop.wait)
other.start()
usable = _parallel.usable_processes()
_parallel.draw({n: writer(out, n) for n in COST}, COST, processes=2)
stop.set()
other.join()
seen["thread"] = {"usable": usable, "drew": drew(out)}

out = folder("child_fails")
files = _parallel.draw({n: writer(out, n, fail_in_child=True) for n in COST}, COST, processes=2)
seen["child_fails"] = {"files": list(files), "drew": drew(out), "reaped": no_child_left()}

out = folder("here_fails")
start = time.monotonic()
try:
    _parallel.draw({n: writer(out, n, fail_here=(n == "a"), slow_in_child=True)
                    for n in COST}, COST, processes=2)
    raised = None
except ValueError as exc:
    raised = str(exc)
seen["here_fails"] = {"raised": raised, "drew": drew(out), "reaped": no_child_left(),
                      "waited_s": time.monotonic() - start}
import hashlib
import numpy as np
from rigctl.analysis.plots._mpl import new_figure, save

def figure(out, k):
    def draw():
        fig, ax = new_figure(4, 3)
        x = np.linspace(0, 1, 200)
        ax.plot(x, np.sin((k + 1) * 6 * x), label=f"figure {k}")
        ax.set_title(f"a real figure, number {k}")
        ax.legend()
        return save(fig, out / f"figure{k}.png")
    return draw

digests = {}
for processes in (1, 2):
    out = folder(f"png{processes}")
    files = _parallel.draw({k: figure(out, k) for k in range(4)}, {}, processes=processes)
    digests[processes] = [hashlib.sha256(p.read_bytes()).hexdigest() for p in files.values()]
seen["png"] = {"one": digests[1], "two": digests[2], "reaped": no_child_left()}
print(json.dumps(seen))
"""


def _python(code: str, *args: object) -> dict:
    proc = subprocess.run(
        [sys.executable, "-c", code, *map(str, args)], capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def seen(tmp_path_factory) -> dict:
    return _python(SCENARIOS, tmp_path_factory.mktemp("figures"))


def test_the_child_draws_a_share_and_this_process_the_rest(seen):
    assert seen["threads"] == 1
    assert seen["usable"] == 2  # the machines this runs on have two cores
    shared = seen["shared"]
    assert list(shared["files"]) == ["a", "b", "c", "d"]
    assert [Path(p).name for p in shared["files"].values()] == ["a.txt", "b.txt", "c.txt", "d.txt"]
    drawers = shared["drew"]
    here = {n for n, pid in drawers.items() if pid == seen["parent"]}
    there = set(drawers) - here
    # longest first to the one with less to do: a (3) here, b (2) there, c (2) there, d here
    assert here == {"a", "d"} and there == {"b", "c"}
    assert len({drawers[n] for n in there}) == 1  # one child drew them
    assert shared["meanwhile"] == [seen["parent"]]
    assert shared["reaped"]


def test_one_process_when_asked_or_when_another_thread_runs(seen):
    assert set(seen["one"]["drew"].values()) == {seen["parent"]}
    assert sorted(seen["one"]["drew"]) == ["a", "b", "c", "d"]
    assert seen["thread"]["usable"] == 1
    assert set(seen["thread"]["drew"].values()) == {seen["parent"]}
    assert sorted(seen["thread"]["drew"]) == ["a", "b", "c", "d"]


def test_a_failing_child_loses_nothing_its_share_is_drawn_here(seen):
    failed = seen["child_fails"]
    assert failed["files"] == ["a", "b", "c", "d"]
    assert sorted(failed["drew"]) == ["a", "b", "c", "d"]
    assert set(failed["drew"].values()) == {seen["parent"]}
    assert failed["reaped"]


def test_an_error_here_goes_on_and_the_child_is_killed_not_waited_for(seen):
    failed = seen["here_fails"]
    assert failed["raised"] == "a cannot be drawn"
    # the child sleeps 60 s before each of its drawings: it was killed, not waited for
    assert failed["waited_s"] < 60
    assert set(failed["drew"]) <= {"d"}
    assert failed["reaped"]


def test_the_share_rule_keeps_the_order_and_counts_what_is_done_meanwhile():
    assert split({"x": 1.0, "y": 1.0}) == (["x"], ["y"])
    # the tables written meanwhile (2.5) make this process the busier one from the start
    assert split({"x": 1.0, "y": 2.0, "z": 1.0}, 2.5) == (["z"], ["x", "y"])


def test_matplotlib_figures_drawn_by_the_child_are_the_bytes_drawn_here(seen):
    png = seen["png"]
    assert len(set(png["one"])) == 4  # four different figures
    assert png["two"] == png["one"]
    assert png["reaped"]

"""How long does ``rigctl identify`` take on the standard set of runs? Against a plain-Python model.

The standard set (issue 11): ``procedures/damping-envelope.toml``, ``friction.toml``,
``spring.toml``, ``identify-thermal.toml``, ``identify-cvv-step.toml`` and, when it exists,
``identify-sv10.toml`` (the script says when it is missing), each run once on the simulated
bench (``rigctl run PROCEDURE --out DIR --seed N --no-progress``, as a user runs it) into a
temporary directory, made once and used by every repeat (``--runs DIR`` keeps them in DIR and
reuses the runs already there).

Measured in this process, each repeat after a warm-up (the numba cache loaded, the first
analysis done): ``rigctl.identify.identify`` over all the runs and ``write_results`` (the
parameter file, the tables and the report), as ``rigctl identify RUN... --out strut.toml``
does. CPU time is user + system of this process, all threads (``time.process_time``: the fair
figure on a shared machine); wall time is printed beside it. The target, judged on the median
CPU time: under 60 s (issue 11; this machine has two cores).

Baseline, in the same run: the same identification with the strut model stepped in plain
Python (``_strut_loop.py_func`` with every compiled callee replaced by its own ``py_func``,
``pure_python`` of ``benchmarks/model_speed.py``). The full fit that way would take hours, so
it is estimated: every model evaluation of the measured (compiled) fit is counted with its
sample count and its CPU time; then the fit runs once more, and a subset of its evaluations
(``--python-evals``: those holding the samples at evenly spaced quantiles of all the model's
samples, each cut to its first ``--python-samples`` samples, from the state the fit gives it)
is also stepped in plain Python, which gives the plain-Python CPU time per sample; the baseline
is the compiled fit's time less its model time plus the model's samples at that rate (scaled
per sample). The script prints the subset it ran and says that the baseline is scaled.

Prints medians and spreads, the share of the fit spent in the model, the load average before
and after; exits 1 when the target is missed.

    .venv/bin/python benchmarks/identify_speed.py [--repeats 3] [--runs DIR] [--seed 7]
        [--python-evals 6] [--python-samples 4000]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from model_speed import pure_python

ROOT = Path(__file__).resolve().parents[1]
TARGET_S = 60.0
#: the standard set of runs (issue 11), in the order they are given to identify
PROCEDURES = (
    "damping-envelope",
    "friction",
    "spring",
    "identify-thermal",
    "identify-cvv-step",
    "identify-sv10",
)


@dataclass
class ModelCalls:
    """Every call of the strut loop during one identification: its samples and CPU time."""

    samples: list[int] = field(default_factory=list)
    cpu_s: list[float] = field(default_factory=list)

    @property
    def total_cpu_s(self) -> float:
        return float(sum(self.cpu_s))


def make_runs(directory: Path, seed: int) -> tuple[list[Path], list[str]]:
    """Run each procedure of the set once into ``directory`` (kept runs are reused)."""
    runs: list[Path] = []
    missing: list[str] = []
    script = Path(sys.executable).with_name("rigctl")
    rigctl = [str(script)] if script.is_file() else [sys.executable, "-m", "rigctl"]
    for name in PROCEDURES:
        proc = ROOT / "procedures" / f"{name}.toml"
        if not proc.is_file():
            missing.append(name)
            continue
        out = directory / name
        found = sorted(out.glob("*.mcap")) if out.is_dir() else []
        if not found:
            t0 = time.perf_counter()
            res = subprocess.run(
                [*rigctl, "run", str(proc), "--out", str(out), "--seed", str(seed),
                 "--no-progress"],
                capture_output=True, text=True, check=False,
            )  # fmt: skip
            if res.returncode != 0:
                raise SystemExit(f"rigctl run {proc.name} failed:\n{res.stdout}{res.stderr}")
            found = sorted(out.glob("*.mcap"))
            print(f"  made {name}: {time.perf_counter() - t0:.0f} s wall", flush=True)
        runs.append(found[-1])
    return runs, missing


def identify_once(runs: list[Path], out_dir: Path) -> None:
    from rigctl.identify import identify, write_results

    result = identify(runs)
    write_results(result, out_dir / "strut.toml")


#: the per-sample inputs of the strut loop (t, x, v, current, valve1, valve2) and its output
_SERIES = (6, 7, 8, 10, 11, 12)
_OUT = 13


def counting_loop(compiled: Any, calls: ModelCalls) -> Callable[..., Any]:
    """A stand-in for the compiled ``strut._strut_loop`` that counts and times each call."""

    def loop(*args: Any) -> Any:
        t0 = time.process_time()
        out = compiled(*args)
        calls.cpu_s.append(time.process_time() - t0)
        calls.samples.append(int(args[6].size))
        return out

    return loop


def pick_calls(samples: list[int], n_evals: int) -> list[int]:
    """The calls that hold the samples at ``n_evals`` evenly spaced quantiles of all the
    samples (so the subset is where the model's time goes, not the many short calls)."""
    cum = np.cumsum(samples)
    q = (np.arange(n_evals) + 0.5) / n_evals * cum[-1]
    return sorted({int(k) for k in np.searchsorted(cum, q, side="right")})


def python_loop_on(
    compiled: Any, picked: set[int], max_samples: int, rec: list[tuple[int, float, float]]
) -> Callable[..., Any]:
    """A stand-in for the compiled ``strut._strut_loop`` that, for the calls in ``picked``,
    first steps the model in plain Python over the call's first ``max_samples`` samples from
    the same state (timed, into ``rec``), then runs the compiled call the fit goes on with."""
    loop_py = pure_python(compiled)
    count = [0]

    def loop(*args: Any) -> Any:
        k = count[0]
        count[0] += 1
        if k in picked:
            a = list(args)
            a[0], a[1] = a[0].copy(), a[1].copy()  # the state, updated in place
            n = min(int(a[6].size), max_samples)
            for j in _SERIES:
                a[j] = np.ascontiguousarray(a[j][:n])
            a[_OUT] = np.empty((a[_OUT].shape[0], n))
            b = list(a)
            b[0], b[1], b[_OUT] = a[0].copy(), a[1].copy(), np.empty_like(a[_OUT])
            t0 = time.process_time()
            loop_py(*a)
            t1 = time.process_time()
            compiled(*b)  # the same samples compiled: the like-for-like ratio
            rec.append((n, t1 - t0, time.process_time() - t1))
        return compiled(*args)

    return loop


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="timed identifications")
    parser.add_argument("--runs", type=Path, default=None, help="keep (and reuse) the runs here")
    parser.add_argument("--seed", type=int, default=7, help="seed of the simulated bench")
    parser.add_argument(
        "--python-evals", type=int, default=6, help="model evaluations rerun in plain Python"
    )
    parser.add_argument(
        "--python-samples", type=int, default=4000, help="samples of each such evaluation"
    )
    args = parser.parse_args(argv)
    for name in ("repeats", "python_evals", "python_samples"):
        if getattr(args, name) < 1:
            parser.error(f"--{name.replace('_', '-')} must be at least 1")
    load0 = os.getloadavg()

    with tempfile.TemporaryDirectory(prefix="rigctl-identify-speed-") as tmp:
        run_dir = args.runs if args.runs is not None else Path(tmp) / "runs"
        run_dir.mkdir(parents=True, exist_ok=True)
        print(f"runs in {run_dir}", flush=True)
        runs, missing = make_runs(run_dir, args.seed)
        for name in missing:
            print(f"MISSING: procedures/{name}.toml does not exist; the set is run without it")

        from rigctl.model import strut as strut_module

        strut: Any = strut_module  # its loop is swapped for the counting stand-ins below
        compiled_loop = strut._strut_loop
        out_dir = Path(tmp) / "out"
        out_dir.mkdir()
        identify_once(runs, out_dir)  # warm-up: numba cache, imports

        cpu, wall, model_cpu, evals, samples = [], [], [], [], []
        first = ModelCalls()
        rec: list[tuple[int, float, float]] = []
        try:
            for r in range(args.repeats):
                calls = ModelCalls()
                strut._strut_loop = counting_loop(compiled_loop, calls)
                t0, w0 = time.process_time(), time.perf_counter()
                identify_once(runs, out_dir)
                cpu.append(time.process_time() - t0)
                wall.append(time.perf_counter() - w0)
                model_cpu.append(calls.total_cpu_s)
                evals.append(len(calls.samples))
                samples.append(sum(calls.samples))
                if r == 0:
                    first = calls
                print(f"  repeat {r + 1}: {cpu[-1]:.1f} s CPU, {wall[-1]:.1f} s wall, model "
                      f"{calls.total_cpu_s:.2f} s CPU in {len(calls.samples)} evaluations",
                      flush=True)  # fmt: skip
            # the baseline: the same fit once more, a subset of its evaluations also stepped
            # in plain Python (not timed as a whole)
            picked = set(pick_calls(first.samples, args.python_evals))
            strut._strut_loop = python_loop_on(compiled_loop, picked, args.python_samples, rec)
            identify_once(runs, out_dir)
        finally:
            strut._strut_loop = compiled_loop
        n_py = len(rec)
        s_py = sum(n for n, _, _ in rec)
        rate_py = sum(c for _, c, _ in rec) / max(s_py, 1)
        rate_sub = sum(c for _, _, c in rec) / max(s_py, 1)

    med_cpu = statistics.median(cpu)
    med_wall = statistics.median(wall)
    med_model = statistics.median(model_cpu)
    n_samples = statistics.median(samples)
    rate_c = med_model / n_samples
    baseline = med_cpu - med_model + n_samples * rate_py
    load1 = os.getloadavg()
    print()
    print(f"runs: {', '.join(p.parent.name for p in runs)} ({len(runs)})")
    if missing:
        print(f"missing from the standard set: {', '.join(missing)}")
    print(f"load average (1/5/15 min): before {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f}, "
          f"after {load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f}")  # fmt: skip
    print(f"identify + write_results, median of {len(cpu)}: {med_cpu:.1f} s CPU "
          f"(range {min(cpu):.1f}-{max(cpu):.1f}), {med_wall:.1f} s wall "
          f"(range {min(wall):.1f}-{max(wall):.1f})")  # fmt: skip
    print(f"  of which the compiled strut model: {med_model:.2f} s CPU "
          f"({med_model / med_cpu:.0%}), {statistics.median(evals):.0f} evaluations, "
          f"{n_samples:,.0f} samples, {rate_c * 1e9:.0f} ns per sample")  # fmt: skip
    print(f"baseline, the model in plain Python: {rate_py * 1e6:.1f} us per sample, measured on "
          f"{n_py} of the evaluations ({s_py:,} samples) and SCALED to all {n_samples:,.0f}: "
          f"{baseline:.0f} s CPU ({baseline / 3600:.2f} h)")  # fmt: skip
    print(f"speed-up over the baseline: {baseline / med_cpu:.0f}x for the fit; the model alone "
          f"{rate_py / rate_sub:.0f}x on that subset (compiled {rate_sub * 1e9:.0f} ns per "
          f"sample there)")  # fmt: skip
    ok = med_cpu < TARGET_S
    print(f"target: under {TARGET_S:g} s CPU (median): {'met' if ok else 'MISSED'}")
    if not ok:
        print("TARGET MISSED", file=sys.stderr)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())

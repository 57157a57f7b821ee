"""How much faster `rigctl batch analyze` is on a 2-worker LocalCluster than the serial loop.

Copies ``--runs`` run files (default 20, cycling through the complete sample runs of
``sample_runs/``) into a temporary folder, then, on the same files and in the same process:

* the serial loop: ``analyze_one`` (the batch's task: ``analyze_run`` + ``write_analysis`` +
  the characteristics file) on each run in turn, after one untimed warm-up analysis so that its
  imports and compiled code are ready (which favours the loop: the workers pay theirs), and
* the cluster: the ``LocalCluster`` of ``rigctl batch analyze`` (``local_cluster``) with
  ``--workers`` (default 2) processes on loopback, one task per run, timed from the cluster's
  start to the last result, and the dataset written.

Both analyse every run (``force``). Prints both wall times and their ratio (target <= 0.65;
exits non-zero when the ratio misses it), and the CPU time (user + system) of each: the serial
loop's process, and for the cluster this process plus every process it started (forkserver,
workers), read from /proc by psutil just before the cluster closes. On a machine shared with
other sessions the kernel's autogroup scheduler gives each session a fair share of the cores
whatever its number of processes, so the wall ratio only shows the cluster's speed-up when the
machine has idle cores; the CPU ratio (the cluster's overhead) holds either way. The load
average at the start and the end is printed.

    .venv/bin/python benchmarks/batch_speed.py                    # 20 runs (minutes)
    .venv/bin/python benchmarks/batch_speed.py --runs 6 --no-model
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from rigctl.cli._batch import (
    Job,
    RigctlCode,
    analyze_one,
    local_cluster,
    options_dict,
    write_dataset,
)

ROOT = Path(__file__).resolve().parents[1]
#: complete sample runs (the aborted smoke run is left out: it analyses in a fraction of the time)
SAMPLE_RUNS = (
    "20261216T190022Z-smoke.mcap",
    "20261216T190053Z-spring-short.mcap",
    "20261216T190120Z-damping-short.mcap",
    "20261216T190151Z-damping-short.mcap",
)


def make_cluster(args: argparse.Namespace) -> Any:
    """``rigctl batch analyze``'s local cluster, or with ``--dask-defaults`` a plain one."""
    if not args.dask_defaults:
        return local_cluster(args.workers)
    import logging

    from dask.distributed import LocalCluster

    return LocalCluster(
        n_workers=args.workers,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
        silence_logs=logging.CRITICAL,
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=20, help="run files to analyse")
    parser.add_argument("--workers", type=int, default=2, help="LocalCluster worker processes")
    parser.add_argument("--no-model", action="store_true", help="skip the model comparison")
    parser.add_argument("--target", type=float, default=0.65, help="required time ratio")
    parser.add_argument(
        "--dask-defaults",
        action="store_true",
        help="a LocalCluster with dask's default settings instead (the comparison)",
    )
    args = parser.parse_args()
    import psutil
    from dask.distributed import Client

    def tree_cpu_s() -> float:
        """CPU seconds (user + system) of this process and every live process below it."""
        me = psutil.Process()
        total = 0.0
        for proc in [me, *me.children(recursive=True)]:
            try:
                times = proc.cpu_times()
            except psutil.NoSuchProcess:
                continue
            total += times.user + times.system
        return total

    load_start = os.getloadavg()

    options = options_dict(fmt="png", model=not args.no_model, mat=False, bandwidth_hz=None)
    with tempfile.TemporaryDirectory() as tmp:
        runs = Path(tmp) / "runs"
        runs.mkdir()
        for i in range(args.runs):
            shutil.copy(
                ROOT / "sample_runs" / SAMPLE_RUNS[i % len(SAMPLE_RUNS)], runs / f"{i}.mcap"
            )

        def jobs(out: str) -> list[Job]:
            return [
                Job(str(runs / f"{i}.mcap"), str(Path(tmp) / out / f"{i}.analysis"), str(i))
                for i in range(args.runs)
            ]

        code = RigctlCode.of_this_process()
        warm = analyze_one(jobs("warm-up")[0], options, code, True)
        assert warm.status == "analysed", warm
        t, c = time.perf_counter(), time.process_time()
        serial = [analyze_one(job, options, code, True) for job in jobs("serial")]
        serial_s = time.perf_counter() - t
        serial_cpu = time.process_time() - c
        assert all(o.status == "analysed" for o in serial), serial

        t, c = time.perf_counter(), tree_cpu_s()
        with make_cluster(args) as cluster, Client(cluster) as client:
            started_s = time.perf_counter() - t
            cluster_jobs = jobs("cluster")
            futures = [
                client.submit(analyze_one, job, options, code, True, pure=False)
                for job in cluster_jobs
            ]
            outcomes = client.gather(futures)
            cluster_cpu = tree_cpu_s() - c
        write_dataset(Path(tmp) / "cluster", [Path(job.out_dir) for job in cluster_jobs])
        cluster_s = time.perf_counter() - t
        assert all(o.status == "analysed" for o in outcomes), outcomes

    ratio = cluster_s / serial_s
    load_end = os.getloadavg()
    kind = "dask's defaults" if args.dask_defaults else "rigctl batch analyze's settings"
    print(
        f"runs: {args.runs} (model {'off' if args.no_model else 'on'}), {os.cpu_count()} cores, "
        f"cluster with {kind}"
    )
    print(
        "load average (1, 5, 15 min): start "
        + ", ".join(f"{x:.1f}" for x in load_start)
        + "; end "
        + ", ".join(f"{x:.1f}" for x in load_end)
    )
    print(
        f"serial loop: {serial_s:.1f} s ({serial_s / args.runs:.2f} s per run), "
        f"CPU {serial_cpu:.1f} s"
    )
    print(
        f"LocalCluster of {args.workers} worker processes: {cluster_s:.1f} s, of which "
        f"{started_s:.1f} s starting the cluster; CPU {cluster_cpu:.1f} s "
        f"({cluster_cpu / serial_cpu:.2f}x the serial loop's)"
    )
    task_s = sorted(o.seconds for o in outcomes)
    print(
        "  task seconds on the workers: "
        + ", ".join(f"{s:.1f}" for s in task_s)
        + f" (median {statistics.median(task_s):.1f}; serial median "
        f"{statistics.median(o.seconds for o in serial):.1f}: the first task of each worker "
        "pays its imports)"
    )
    print(f"ratio cluster / serial: {ratio:.2f} (target <= {args.target:g})")
    if ratio > args.target:
        print("FAIL: above target", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""How much faster than real time the simulated bench runs the damping-envelope procedure at 2 kHz.

Runs ``procedures/damping-envelope.toml`` on ``SimRig`` (the packaged prototype rig, 2 kHz DAQ,
every ``[sim.*]`` effect on: coil, spool, poppet blow-off, strut chamber, valve-controlled
actuator, sub-stepped at 50 µs) ``--repeat`` times each way, interleaved so that both see the
same machine: the bench alone (poll until the last segment ends, samples discarded), and the
full run through the runner with every sample checked against the limits and the plausibility
checks and recorded to MCAP.

Prints, for each way, the median over the repeats of simulated time / CPU time (user + system
of this process, all threads: the fair figure on a shared machine) and of simulated time / wall
time, with the spread (min-max) and the number of repeats; the targets (the bench alone at least
100 times real time, the recorded run at least 50 times, issue 10) are judged on the CPU
figures. Then the cost of recording and checks relative to the bench alone (the baseline
measured in the same run: ratio of the medians), samples per CPU second, and the load average
before and after. Exits non-zero when a target is missed.

    .venv/bin/python benchmarks/sim_speed.py [--procedure PATH] [--repeat 3]
        [--target 50] [--bench-target 100]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]


@dataclass
class Timing:
    sim_s: float
    cpu_s: float
    wall_s: float
    samples: int


def _cpu() -> float:
    t = os.times()
    return t.user + t.system


def bench_alone(rig: Any, plan: Any) -> Timing:
    from rigctl.rig.sim import SimRig

    bench = SimRig(rig)
    w0, c0 = time.perf_counter(), _cpu()
    samples = 0
    sim_ns = 0
    with bench:
        bench.arm()
        segs = plan.trajectory_segments()
        submitted = ended = 0
        while ended < len(segs):
            while submitted < len(segs) and bench.queued < bench.queue_depth:
                bench.submit(segs[submitted])
                submitted += 1
            block = bench.poll(0.05)
            samples += block.samples.size
            if block.samples.size:
                sim_ns = int(block.samples["daq_time_ns"][-1])
            ended += sum(
                1 for e in block.events if e.kind == "segment_end" and e.data.get("completed")
            )
    return Timing(sim_ns * 1e-9, _cpu() - c0, time.perf_counter() - w0, samples)


def recorded_run(rig: Any, plan: Any) -> tuple[Timing, float]:
    from rigctl.procedure.runner import run_plan
    from rigctl.recording import RunWriter
    from rigctl.rig.sim import SimRig

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.mcap"
        full = SimRig(rig)
        w0, c0 = time.perf_counter(), _cpu()
        with full:
            result = run_plan(plan, full, RunWriter(path), settle_s=0.0)
        timing = Timing(result.duration_s, _cpu() - c0, time.perf_counter() - w0, result.samples)
        size_mb = path.stat().st_size / 1e6
    return timing, size_mb


def _summary(label: str, runs: list[Timing]) -> tuple[float, float]:
    cpu = [r.sim_s / r.cpu_s for r in runs]
    wall = [r.sim_s / r.wall_s for r in runs]
    med_cpu, med_wall = statistics.median(cpu), statistics.median(wall)
    print(
        f"{label:20s} {runs[0].sim_s:6.1f} s simulated: {med_cpu:6.1f}x real time per CPU "
        f"second ({min(cpu):.1f}-{max(cpu):.1f}), {med_wall:6.1f}x per wall second "
        f"({min(wall):.1f}-{max(wall):.1f}), median of {len(runs)}"
    )
    return med_cpu, med_wall


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--procedure", type=Path, default=ROOT / "procedures" / "damping-envelope.toml"
    )
    parser.add_argument("--repeat", type=int, default=3, help="repeats of each way (odd: 3)")
    parser.add_argument(
        "--target", type=float, default=50.0, help="required speed-up with recording [x]"
    )
    parser.add_argument(
        "--bench-target", type=float, default=100.0, help="required speed-up, bench alone [x]"
    )
    args = parser.parse_args()
    if args.repeat < 1:
        print(f"error: --repeat must be at least 1, got {args.repeat}", file=sys.stderr)
        return 2

    from rigctl.procedure import build_plan, load_procedure
    from rigctl.rig.config import load_rig
    from rigctl.rig.sim import SimRig

    rig = load_rig()
    plan = build_plan(load_procedure(args.procedure), rig)
    load0 = os.getloadavg()
    print(
        f"{plan.name}: {len(plan)} segments, {plan.duration_s:.1f} s planned, "
        f"DAQ {rig.daq_rate_hz:g} Hz; load average {load0[0]:.2f} on {os.cpu_count()} CPUs"
    )

    # warm-up: compile (or load from cache) the numba kernels outside the timing
    with SimRig(rig) as warm:
        warm.arm()
        warm.submit(plan.segments[0].segment)
        warm.poll(0.05)

    alone: list[Timing] = []
    full: list[Timing] = []
    size_mb = 0.0
    for _ in range(args.repeat):
        alone.append(bench_alone(rig, plan))
        timing, size_mb = recorded_run(rig, plan)
        full.append(timing)

    ratio_bench, _ = _summary("bench alone:", alone)
    ratio_full, _ = _summary("run with recording:", full)
    cpu_alone = statistics.median(r.cpu_s for r in alone)
    cpu_full = statistics.median(r.cpu_s for r in full)
    print(
        f"recording and checks cost {cpu_full / cpu_alone:.2f}x the bench alone "
        f"(median CPU {cpu_full:.2f} s against {cpu_alone:.2f} s; {size_mb:.1f} MB MCAP)"
    )
    print(
        f"samples per CPU second: bench {alone[0].samples / cpu_alone:,.0f}, "
        f"recorded run {full[0].samples / cpu_full:,.0f}"
    )
    load1 = os.getloadavg()
    print(f"load average {load0[0]:.2f} before, {load1[0]:.2f} after")
    ok_full = ratio_full >= args.target
    ok_bench = ratio_bench >= args.bench_target
    print(f"target {args.bench_target:g}x real time per CPU second, bench alone: "
          f"{'met' if ok_bench else 'MISSED'}")  # fmt: skip
    print(f"target {args.target:g}x real time per CPU second, with recording: "
          f"{'met' if ok_full else 'MISSED'}")  # fmt: skip
    return 0 if ok_full and ok_bench else 1


if __name__ == "__main__":
    sys.exit(main())

"""How much faster than real time the simulated bench runs the damping-envelope procedure at 2 kHz.

Runs ``procedures/damping-envelope.toml`` on ``SimRig`` (the packaged prototype rig, 2 kHz DAQ,
every ``[sim.*]`` effect on: coil, spool, poppet blow-off, strut chamber, valve-controlled
actuator, sub-stepped at 50 µs) twice: the bench alone (poll until the last segment ends,
samples discarded), and the full run through the runner with every sample checked against the
limits and the plausibility checks and recorded to MCAP. Prints simulated time / wall time for
each (targets: the bench alone at least 100 times real time, the recorded run at least 50
times, issue 10), the cost of recording relative to the bench alone (the baseline measured in
the same run), and samples per second last. Exits non-zero when a target is missed. The
machine's load matters: compare with a run of the previous version at the same time.

    .venv/bin/python benchmarks/sim_speed.py [--procedure PATH] [--target 50] [--bench-target 100]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--procedure", type=Path, default=ROOT / "procedures" / "damping-envelope.toml"
    )
    parser.add_argument(
        "--target", type=float, default=50.0, help="required speed-up with recording [x]"
    )
    parser.add_argument(
        "--bench-target", type=float, default=100.0, help="required speed-up, bench alone [x]"
    )
    args = parser.parse_args()

    from rigctl.procedure import build_plan, load_procedure
    from rigctl.procedure.runner import run_plan
    from rigctl.recording import RunWriter
    from rigctl.rig.config import load_rig
    from rigctl.rig.sim import SimRig

    rig = load_rig()
    plan = build_plan(load_procedure(args.procedure), rig)
    print(
        f"{plan.name}: {len(plan)} segments, {plan.duration_s:.1f} s planned, "
        f"DAQ {rig.daq_rate_hz:g} Hz"
    )

    # warm-up: compile (or load from cache) the numba kernels outside the timing
    with SimRig(rig) as warm:
        warm.arm()
        warm.submit(plan.segments[0].segment)
        warm.poll(0.05)

    # 1. the bench alone
    bench = SimRig(rig)
    t0 = time.perf_counter()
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
    wall_bench = time.perf_counter() - t0
    sim_s = sim_ns * 1e-9
    ratio_bench = sim_s / wall_bench

    # 2. the full run: runner, limit checks, MCAP recording
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.mcap"
        full = SimRig(rig)
        t0 = time.perf_counter()
        with full:
            result = run_plan(plan, full, RunWriter(path), settle_s=0.0)
        wall_full = time.perf_counter() - t0
        size_mb = path.stat().st_size / 1e6
    ratio_full = result.duration_s / wall_full

    print(f"bench alone:        {sim_s:8.1f} s simulated in {wall_bench:6.2f} s wall = "
          f"{ratio_bench:6.1f}x real time")  # fmt: skip
    print(f"run with recording: {result.duration_s:8.1f} s simulated in {wall_full:6.2f} s "
          f"wall = {ratio_full:6.1f}x real time ({size_mb:.1f} MB MCAP)")  # fmt: skip
    print(f"recording and checks cost {wall_full / wall_bench:.2f}x the bench alone")
    print(f"samples per second: bench {samples / wall_bench:,.0f}, "
          f"recorded run {result.samples / wall_full:,.0f}")  # fmt: skip
    ok_full = ratio_full >= args.target
    ok_bench = ratio_bench >= args.bench_target
    print(f"target {args.bench_target:g}x real time, bench alone: "
          f"{'met' if ok_bench else 'MISSED'}")  # fmt: skip
    print(f"target {args.target:g}x real time, with recording: {'met' if ok_full else 'MISSED'}")
    return 0 if ok_full and ok_bench else 1


if __name__ == "__main__":
    sys.exit(main())

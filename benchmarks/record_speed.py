"""What recording to MCAP costs on top of a run: CPU time with and without the file.

Runs ``procedures/damping-envelope.toml`` on ``SimRig`` (the packaged prototype rig, 2 kHz DAQ)
through the runner three ways, ``--repeats`` times each, interleaved: the bench alone (poll until
the last segment ends), the runner with every check but a writer that keeps nothing (the
baseline), and the runner recording to MCAP with ``RunWriter``. Prints the median CPU time
(user + system of this process, fairer than wall time on a shared machine) of each, simulated
seconds per CPU second, and the ratios to the baseline measured in the same run: recording /
no file is what the writer costs. Also the writer alone: the recorded run's blocks written
again to a new file, with nothing else running.

    .venv/bin/python benchmarks/record_speed.py [--procedure PATH] [--repeats 3]
"""

from __future__ import annotations

import argparse
import resource
import statistics
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]


def _cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


class _Discard:
    """A writer that keeps nothing (the runner's ``Writer`` protocol)."""

    state = "new"

    def start(self) -> _Discard:
        self.state = "recording"
        return self

    def add_metadata(self, *args: Any) -> None: ...
    def add_attachment(self, *args: Any) -> None: ...
    def write_samples(self, *args: Any) -> None: ...
    def write_segment(self, *args: Any) -> None: ...
    def write_event(self, *args: Any) -> None: ...
    def write_command(self, *args: Any) -> None: ...
    def finish(self, **kwargs: Any) -> None: ...


class _Keep(_Discard):
    """Keeps every call, to write them again with nothing else running."""

    def __init__(self) -> None:
        self.calls: list[tuple[str, tuple[Any, ...]]] = []

    def write_samples(self, *args: Any) -> None:
        self.calls.append(("write_samples", tuple(a.copy() for a in args)))

    def write_segment(self, *args: Any) -> None:
        self.calls.append(("write_segment", args))

    def write_event(self, *args: Any) -> None:
        self.calls.append(("write_event", args))

    def write_command(self, *args: Any) -> None:
        self.calls.append(("write_command", args))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--procedure", type=Path, default=ROOT / "procedures" / "damping-envelope.toml"
    )
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()

    from rigctl.procedure import build_plan, load_procedure
    from rigctl.procedure.runner import run_plan
    from rigctl.recording import RunWriter
    from rigctl.rig.config import load_rig
    from rigctl.rig.sim import SimRig

    rig = load_rig()
    plan = build_plan(load_procedure(args.procedure), rig)
    with SimRig(rig) as warm:  # numba kernels compiled (or loaded) outside the timing
        warm.arm()
        warm.submit(plan.segments[0].segment)
        warm.poll(0.05)

    def bench() -> float:
        sim_ns = 0
        b = SimRig(rig)
        with b:
            b.arm()
            segs = plan.trajectory_segments()
            submitted = ended = 0
            while ended < len(segs):
                while submitted < len(segs) and b.queued < b.queue_depth:
                    b.submit(segs[submitted])
                    submitted += 1
                block = b.poll(0.05)
                if block.samples.size:
                    sim_ns = int(block.samples["daq_time_ns"][-1])
                ended += sum(
                    1 for e in block.events if e.kind == "segment_end" and e.data.get("completed")
                )
        return sim_ns * 1e-9

    def run(writer: Any) -> float:
        with SimRig(rig) as backend:
            return run_plan(plan, backend, writer, settle_s=0.0).duration_s

    kept = _Keep()
    simulated = run(kept)
    with tempfile.TemporaryDirectory() as tmp:

        def recorded() -> float:
            path = Path(tmp) / "run.mcap"
            path.unlink(missing_ok=True)
            return run(RunWriter(path))

        def writer_alone() -> float:
            path = Path(tmp) / "again.mcap"
            path.unlink(missing_ok=True)
            with RunWriter(path) as writer:
                for name, call_args in kept.calls:
                    getattr(writer, name)(*call_args)
            return simulated

        ways: dict[str, Callable[[], float]] = {
            "bench alone": bench,
            "runner, no file": lambda: run(_Discard()),
            "runner, recording": recorded,
            "writer alone": writer_alone,
        }
        cpu: dict[str, list[float]] = {name: [] for name in ways}
        for _ in range(args.repeats):
            for name, way in ways.items():
                before = _cpu_s()
                way()
                cpu[name].append(_cpu_s() - before)
    median = {name: statistics.median(values) for name, values in cpu.items()}
    base = median["runner, no file"]
    print(f"{plan.name}: {simulated:.1f} s simulated, DAQ {rig.daq_rate_hz:g} Hz, "
          f"median of {args.repeats} (CPU s, user + system)")  # fmt: skip
    for name, value in median.items():
        print(f"{name:18s} {value:7.2f} s CPU = {simulated / value:6.1f} s simulated per "
              f"CPU s, {value / base:5.3f}x the runner without a file  "
              f"(all: {', '.join(f'{v:.2f}' for v in cpu[name])})")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""What a ``rigctl`` process costs before and while it does a small job: CPU per command.

Each command is started ``--repeat`` times as a user types it (``python -m rigctl ...``, from
the repository, stdin closed, output discarded), the commands taking turns so that all see the
same machine; printed is the median CPU time (user + system of the process, the fair figure on
a shared machine), the spread (min-max) and the exit code. The numba cache should be in place
(``python -m tests._warm_up``): the first compile is not a start-up cost. No targets: the
figures are for comparing two versions in one session (run this script in each checkout).

The commands: the help of the whole program and of two commands (typer, rich and the
command modules only), ``rigctl run`` of the smoke procedure on the simulated bench (numba,
scipy's filter design, the MCAP writer), the start of ``rigctl checklist gas-charge`` up to its
first question (the nitrogen model), ``rigctl analyze --no-figures`` of a short sample run
(no matplotlib) and ``rigctl rig dbc`` (no python-can).

    .venv/bin/python benchmarks/startup_speed.py [--repeat 5]
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: (label, arguments); {out} is a fresh folder per start
COMMANDS = [
    ("rigctl --help", ["--help"]),
    ("rigctl run --help", ["run", "--help"]),
    ("rigctl checklist gas-charge --help", ["checklist", "gas-charge", "--help"]),
    ("rigctl run procedures/smoke.toml", ["run", "procedures/smoke.toml", "--out", "{out}"]),
    (
        "rigctl checklist gas-charge (first question)",
        ["checklist", "gas-charge", "--out", "{out}/charge", "--operator", "benchmark"],
    ),
    (
        "rigctl analyze (short run, --no-figures)",
        [
            "analyze",
            "sample_runs/20261216T190120Z-damping-short.mcap",
            "--out",
            "{out}/analysis",
            "--no-figures",
        ],
    ),
    ("rigctl rig dbc", ["rig", "dbc"]),
]


def _cpu_of(args: list[str]) -> tuple[float, int]:
    """CPU seconds (user + system) of one ``python -m rigctl ARGS`` and its exit code."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    proc = subprocess.run(
        [sys.executable, "-m", "rigctl", *args],
        cwd=ROOT,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env=dict(os.environ, NO_COLOR="1", COLUMNS="120"),
        check=False,
    )
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return cpu, proc.returncode


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5, help="starts of each command (odd: 5)")
    args = parser.parse_args()
    if args.repeat < 1:
        print(f"error: --repeat must be at least 1, got {args.repeat}", file=sys.stderr)
        return 2
    load0 = os.getloadavg()
    print(f"load average {load0[0]:.2f} on {os.cpu_count()} CPUs; {args.repeat} starts each")
    times: dict[str, list[float]] = {label: [] for label, _ in COMMANDS}
    codes: dict[str, int] = {}
    with tempfile.TemporaryDirectory(prefix="rigctl-startup-") as tmp:
        for k in range(args.repeat):
            for label, argv in COMMANDS:
                out = Path(tmp) / f"{k}-{len(times[label])}-{abs(hash(label))}"
                cpu, codes[label] = _cpu_of([a.format(out=out) for a in argv])
                times[label].append(cpu)
    for label, _ in COMMANDS:
        xs = times[label]
        print(
            f"{label:46s} {statistics.median(xs):6.2f} s CPU (median; {min(xs):.2f}-{max(xs):.2f})"
            f"  exit {codes[label]}"
        )
    print(f"load average {load0[0]:.2f} before, {os.getloadavg()[0]:.2f} after")
    return 0


if __name__ == "__main__":
    sys.exit(main())

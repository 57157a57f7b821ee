"""Peak memory of `rigctl analyze` against the run's length (issue 15: an 8-hour 2 kHz run under
2 GB, memory not growing with the run beyond the result tables).

Each case is one run of ``--hours`` hours at 2 kHz, analysed by the CLI as a user runs it
(``python -m rigctl analyze RUN --out DIR``) in its own process; the peak is that process's
resident-set high-water mark (``ru_maxrss`` of ``os.wait4``), with its wall and CPU time. The
runs are written once into ``--cache`` (default ``~/.cache/rigctl-bench``) and reused: the
constant-velocity cycles of ``analyze_speed.py`` (±40 mm at 0.01-1 m/s, five CVV currents, two
accumulator selections, force from the reference model's steady damping, an isothermal gas
spring and the friction look-up, sensor noise), generated and recorded with the real
``RunWriter`` one cycle at a time, so that writing an 8-hour file needs little memory (it takes
about as long per hour as the analysis).

Two things are measured (``--mode``): ``rigctl analyze`` of the whole run, and the block-wise
characterisation ``characterise_in_blocks`` (constant-velocity regions, F–V points, blow-off,
friction, force–displacement loops, the spring table, the model comparison and the findings
about the data, equal to the whole analysis' tables, in memory of one block), the same way in
its own process.
Printed: per case and mode the peak [MB], the peak per hour of run, and the growth per hour
fitted over the cases; the 8-hour peak measured, or projected from that fit when 8 h is not
among the cases (``--hours 8`` writes a 3.9 GB file). ``rigctl analyze`` reads a run whole
while that fits its memory budget (``--read auto``; 2 GB here, the least it has, given as
``--memory-budget-gb 2``: up to about 20 minutes at 2 kHz) and
in blocks above; ``--cli-max-hours`` limits the runs it is measured on. Each analysis runs
under an address-space limit (``--limit-gb``) so that a case that would exhaust a shared
machine fails instead (reported as over the limit). Exits non-zero when an 8-hour peak
(measured or projected) is over ``--target-gb``.

    .venv/bin/python benchmarks/analyze_memory.py                   # 0.5, 1, 2 h
    .venv/bin/python benchmarks/analyze_memory.py --hours 1 8 --mode blocks
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from analyze_speed import CURRENTS, RATE_HZ, SPEEDS, STROKE_M, _cycle

TARGET_GB = 2.0
HOURS = (0.5, 1.0, 2.0)
#: the generator's version: a cached file made by another version is written again
GENERATOR = "1"


def generate(path: Path, hours: float, seed: int = 0) -> int:
    """Write ``hours`` of constant-velocity cycles at 2 kHz to ``path``, one cycle at a time;
    returns the sample count."""
    from rigctl.model.damping import damping_force
    from rigctl.model.friction import friction_force
    from rigctl.model.params import StrutParams
    from rigctl.recording import RunWriter
    from rigctl.recording.schema import empty_samples

    params = StrutParams()
    area = params.piston_area_m2
    rng = np.random.default_rng(seed)
    n_target = round(hours * 3600 * RATE_HZ)
    conditions = [(s, c, v2) for v2 in (False, True) for c in CURRENTS for s in SPEEDS]
    cycles = {speed: _cycle(speed) for speed in SPEEDS}
    period_ns = 1e9 / RATE_HZ
    meta = {
        "rig": {"daq_rate_Hz": f"{RATE_HZ:g}", "piston_area_m2": f"{area:.9g}"},
        "model_nominal": {name: repr(value) for name, value, _ in params.items()},
    }
    n = 0
    k = 0
    x_end = -STROKE_M / 2
    with RunWriter(path) as w:
        for name, rec in meta.items():
            w.add_metadata(name, rec)
        while n < n_target:
            speed, current, valve2 = conditions[k % len(conditions)]
            v = cycles[speed][: n_target - n]
            m = v.size
            x = x_end + np.cumsum(v) / RATE_HZ
            x_end = float(x[-1])
            v0 = params.acc2_gas_volume_m3 if valve2 else params.acc1_gas_volume_m3
            p_acc = params.acc1_charge_pressure_Pa * v0 / (v0 - area * x)  # isothermal
            p_strut = p_acc + damping_force(v, current, params) / area
            force = p_strut * area + friction_force(v, params)
            t_ns = ((n + np.arange(m)) * period_ns).astype(np.int64)
            half = cycles[speed].size // 2
            for j, (sign, a, b) in enumerate(((1, 0, half), (-1, half, cycles[speed].size))):
                if a >= m:
                    break
                vel = sign * speed
                rec: dict[str, Any] = {
                    "index": 2 * k + j,
                    "kind": "stroke",
                    "label": f"{vel:+g} m/s {current:g} A",
                    "velocity_m_s": vel,
                    "cvv_current_A": current,
                    "valve1": not valve2,
                    "valve2": bool(valve2),
                    "group": f"{speed:g}@{current:g}",
                    "repeat": 0,
                }
                w.write_segment({**rec, "phase": "start", "daq_time_ns": int(t_ns[a])})
                w.write_segment({**rec, "phase": "end", "daq_time_ns": int(t_ns[min(b, m) - 1])})
            block = empty_samples(m)
            noise = rng.normal(0, 4e3, m)
            block["daq_time_ns"] = t_ns
            block["displacement"] = x + rng.normal(0, 1e-5, m)
            block["force"] = force + rng.normal(0, 4.0, m)
            block["p_strut"] = p_strut + rng.normal(0, 4e3, m)
            if valve2:
                block["p_acc2_oil"] = p_acc + noise
            else:
                block["p_acc1_oil"] = p_acc + noise
            block["setpoint"] = x
            block["cvv_current"] = current
            block["seq"] = (n + np.arange(m)).astype(np.uint32)
            # SV10 coil commands: accumulator 2 alone = both energised
            block["valve1"] = valve2
            block["valve2"] = valve2
            w.write_samples(block, t_ns + 1_000_000)
            n += m
            k += 1
    return n


def cached_run(cache: Path, hours: float) -> Path:
    """The run of ``hours`` in ``cache``, written first when missing."""
    cache.mkdir(parents=True, exist_ok=True)
    path = cache / f"analyze-memory-g{GENERATOR}-{hours:g}h.mcap"
    if not path.exists():
        partial = path.with_suffix(".partial")
        t = time.perf_counter()
        n = generate(partial, hours)
        partial.rename(path)
        print(
            f"  wrote {path.name}: {n} samples, {path.stat().st_size / 1e6:.0f} MB in "
            f"{time.perf_counter() - t:.0f} s",
            flush=True,
        )
    return path


#: the block-wise characterisation (regions, F–V points, blow-off, friction, loops, spring
#: table, model comparison, findings about the data) as a user calls it
BLOCKS_CODE = (
    "import sys; from rigctl.analysis.pipeline import characterise_in_blocks; "
    "b = characterise_in_blocks(sys.argv[1]); "
    "print(len(b.blocks), len(b.regions), len(b.fv), len(b.friction), len(b.loops), "
    "len(b.spring), len(b.data_findings), b.comparison is not None, b.largest_block_samples)"
)


def measure(
    run: Path, out: Path, limit_gb: float, mode: str = "cli"
) -> tuple[int, float, float, float]:
    """(exit code, peak RSS [MB], wall [s], CPU [s]) in a new process of `rigctl analyze RUN`
    (``mode`` "cli") or of ``characterise_in_blocks(RUN)`` ("blocks")."""
    limit = int(limit_gb * 2**30)

    def cap() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))

    if mode == "blocks":
        cmd = [sys.executable, "-c", BLOCKS_CODE, str(run)]
    else:
        # the least budget --read auto has (its default is half the memory available, which
        # differs between machines and moments): the same choice of read on every machine
        cmd = [sys.executable, "-m", "rigctl", "analyze", str(run), "--out", str(out), "--force",
               "--memory-budget-gb", "2"]  # fmt: skip
    t = time.perf_counter()
    child = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, preexec_fn=cap)
    assert child.stderr is not None
    err = child.stderr.read()
    _, status, usage = os.wait4(child.pid, 0)
    child.returncode = os.waitstatus_to_exitcode(status)
    wall = time.perf_counter() - t
    if child.returncode:
        sys.stderr.write(err.decode(errors="replace")[-2000:])
    return child.returncode, usage.ru_maxrss / 1024, wall, usage.ru_utime + usage.ru_stime


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--hours", type=float, nargs="+", default=list(HOURS), help="run lengths [h]")
    ap.add_argument(
        "--cache",
        type=Path,
        default=Path.home() / ".cache" / "rigctl-bench",
        help="folder of the generated runs (kept for the next time)",
    )
    ap.add_argument("--target-gb", type=float, default=TARGET_GB, help="8-hour peak allowed")
    ap.add_argument(
        "--limit-gb", type=float, default=12.0, help="address-space limit of each analysis"
    )
    ap.add_argument(
        "--mode",
        choices=["cli", "blocks", "both"],
        default="both",
        help="what is measured: `rigctl analyze` of the whole run (cli), the block-wise "
        "characterisation (regions, F–V points, blow-off, friction, loops, model comparison: "
        "characterise_in_blocks), or both",
    )
    ap.add_argument(
        "--cli-max-hours",
        type=float,
        default=8.0,
        help="longest run `rigctl analyze` is measured on (read whole, about 1.8 GB per hour, "
        "while that fits its 2 GB budget; in blocks above)",
    )
    args = ap.parse_args()
    hours = sorted(set(args.hours))
    if any(h <= 0 for h in hours):
        ap.error("--hours must be positive")

    print(f"runs in {args.cache} (generated once)")
    modes = ["cli", "blocks"] if args.mode == "both" else [args.mode]
    results: dict[str, list[tuple[float, float]]] = {mode: [] for mode in modes}
    with tempfile.TemporaryDirectory() as tmp:
        for h in hours:
            run = cached_run(args.cache, h)
            for mode in modes:
                if mode == "cli" and h > args.cli_max_hours:
                    print(f"{h:5g} h  {mode:6s}  not measured (over --cli-max-hours)")
                    continue
                code, peak_mb, wall, cpu = measure(run, Path(tmp) / f"{h:g}h", args.limit_gb, mode)
                load = os.getloadavg()[0]
                state = "ok" if code == 0 else f"FAILED (exit {code}; over the limit?)"
                print(
                    f"{h:5g} h  {mode:6s}  {run.stat().st_size / 1e6:7.0f} MB file  peak RSS "
                    f"{peak_mb:7.0f} MB ({peak_mb / h:5.0f} MB/h)  wall {wall:6.1f} s  "
                    f"CPU {cpu:6.1f} s  load {load:.1f}  {state}",
                    flush=True,
                )
                if code == 0:
                    results[mode].append((h, peak_mb))
    failed = False
    for mode, rows in results.items():
        what = (
            "rigctl analyze"
            if mode == "cli"
            else "regions, F–V, blow-off, friction, loops, spring, comparison in blocks"
        )
        print(f"{what}:")
        failed |= _verdict(rows, args.target_gb)
    return 1 if failed else 0


def _verdict(rows: list[tuple[float, float]], target_gb: float) -> bool:
    """Print the growth and the 8-hour figure of one mode; True when it fails the target."""
    if not rows:
        print("  FAIL: no case finished")
        return True
    at8 = dict(rows).get(8.0)
    if len(rows) >= 2:
        slope, base = np.polyfit([h for h, _ in rows], [m for _, m in rows], 1)
        print(f"  growth: {slope:.0f} MB per hour of run (fixed part {base:.0f} MB)")
        if at8 is None:
            at8 = base + 8 * slope
            print(f"  8 h projected from the fit: {at8:.0f} MB")
    if at8 is None:
        print("  8 h: not measured (give two or more --hours to project it)")
        return False
    ok = at8 <= target_gb * 1024
    verdict = "ok" if ok else "FAIL"
    print(f"  8 h peak: {at8:.0f} MB (target < {target_gb * 1024:.0f} MB): {verdict}")
    return not ok


if __name__ == "__main__":
    sys.exit(main())

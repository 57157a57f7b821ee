"""How fast is `rigctl analyze` on a one-hour run at 2 kHz (7.2 million samples)?

Target (issue 15; issue 5 asked for 30 s): end to end (load, velocity, regions,
characteristics, the reference model driven by the whole hour, the comparison, CSV, figures and
report) in under 10 s on a 2-core machine.

The hour is generated outside the timed part and recorded with ``rigctl.recording.RunWriter``:
constant-velocity cycles over ±40 mm at 0.01-1 m/s for five CVV currents and two accumulator
selections, the force from the reference model's steady damping characteristic, an isothermal
gas spring and the friction look-up, with sensor noise. The baseline, timed in the same run, is
``load_run`` alone (reading the file into a table, the least any analysis must do): the report
gives the analysis as a multiple of it, which is steadier than seconds on a shared machine.

The target is timed in this process, the libraries imported and the compiled loops loaded
(``analyze_run`` and ``write_analysis`` as ``rigctl analyze`` calls them). ``--cli`` also times
``python -m rigctl analyze RUN`` in a new process, as a user waits for it: the imports (pandas,
scipy, numba's cached loops, matplotlib: about 3 s here) and the terminal summary on top.

    .venv/bin/python benchmarks/analyze_speed.py [--minutes 60] [--repeat 1] [--keep DIR] [--cli]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

RATE_HZ = 2000.0
TARGET_S = 10.0
STROKE_M = 0.08
ACCEL_M_S2 = 30.0
DWELL_S = 0.2
SPEEDS = (0.01, 0.05, 0.1, 0.2, 0.5, 1.0)
CURRENTS = (0.0, 0.3, 0.6, 1.0, 1.5)


def _cycle(speed: float) -> np.ndarray:
    """Velocity samples of one compression + rebound cycle with dwells [m/s]."""
    dt = 1.0 / RATE_HZ
    t_acc = speed / ACCEL_M_S2
    t_move = 2 * t_acc + (STROKE_M - ACCEL_M_S2 * t_acc**2) / speed
    tt = np.arange(int(np.ceil(t_move * RATE_HZ))) * dt
    ramp = np.minimum.reduce(
        [ACCEL_M_S2 * tt, np.full(tt.size, speed), np.maximum(ACCEL_M_S2 * (t_move - tt), 0)]
    )
    hold = np.zeros(int(DWELL_S * RATE_HZ))
    return np.concatenate([ramp, hold, -ramp, hold])


def generate(path: Path, minutes: float, seed: int = 0) -> int:
    """Write the benchmark run; returns its sample count."""
    from rigctl.model.damping import damping_force
    from rigctl.model.friction import friction_force
    from rigctl.model.params import StrutParams
    from rigctl.recording import RunWriter
    from rigctl.recording.schema import empty_samples

    params = StrutParams()
    area = params.piston_area_m2
    rng = np.random.default_rng(seed)
    n_target = int(minutes * 60 * RATE_HZ)
    conditions = [(s, c, v2) for v2 in (False, True) for c in CURRENTS for s in SPEEDS]
    v_parts, cur_parts, v2_parts, segs = [], [], [], []
    n = 0
    k = 0
    while n < n_target:
        speed, current, valve2 = conditions[k % len(conditions)]
        v = _cycle(speed)
        half = v.size // 2
        for sign, a, b in ((1, 0, half), (-1, half, v.size)):
            segs.append((n + a, n + b, sign * speed, current, valve2))
        v_parts.append(v)
        cur_parts.append(np.full(v.size, current))
        v2_parts.append(np.full(v.size, valve2))
        n += v.size
        k += 1
    v = np.concatenate(v_parts)[:n_target]
    cur = np.concatenate(cur_parts)[:n_target]
    v2 = np.concatenate(v2_parts)[:n_target]
    n = v.size
    x = -STROKE_M / 2 + np.cumsum(v) / RATE_HZ
    v0 = np.where(v2, params.acc2_gas_volume_m3, params.acc1_gas_volume_m3)
    p_acc = params.acc1_charge_pressure_Pa * v0 / (v0 - area * x)  # isothermal ideal gas
    dp = np.empty(n)
    for c in CURRENTS:  # the damping characteristic per current, vectorised
        m = cur == c
        dp[m] = damping_force(v[m], c, params) / area
    p_strut = p_acc + dp
    force = p_strut * area + friction_force(v, params)
    block = empty_samples(n)
    t_ns = (np.arange(n) * (1e9 / RATE_HZ)).astype(np.int64)
    block["daq_time_ns"] = t_ns
    block["displacement"] = x + rng.normal(0, 1e-5, n)
    block["force"] = force + rng.normal(0, 4.0, n)
    block["p_strut"] = p_strut + rng.normal(0, 4e3, n)
    noise = rng.normal(0, 4e3, n)
    block["p_acc1_oil"] = np.where(v2, np.nan, p_acc + noise)
    block["p_acc2_oil"] = np.where(v2, p_acc + noise, np.nan)
    block["setpoint"] = x
    block["cvv_current"] = cur
    block["seq"] = np.arange(n, dtype=np.uint32)
    # the samples hold SV10 coil commands (schema): accumulator 1 alone = neither energised,
    # accumulator 2 alone = both energised (valve 1 normally open, valve 2 normally closed)
    block["valve1"] = v2
    block["valve2"] = v2
    meta = {
        "rig": {"daq_rate_Hz": f"{RATE_HZ:g}", "piston_area_m2": f"{area:.9g}"},
        # the model the run is compared with: analyze takes it from the run, never by default
        "model_nominal": {name: repr(value) for name, value, _ in params.items()},
    }
    chunk = int(RATE_HZ)  # one second per write, as the runner does
    with RunWriter(path) as w:
        for name, rec in meta.items():
            w.add_metadata(name, rec)
        j = 0
        for start in range(0, n, chunk):
            stop = min(start + chunk, n)
            while j < len(segs) and segs[j][0] < stop:
                a, b, vel, c, valve2 = segs[j]
                rec = {
                    "index": j,
                    "kind": "stroke",
                    "label": f"{vel:+g} m/s {c:g} A",
                    "velocity_m_s": vel,
                    "cvv_current_A": c,
                    "valve1": not valve2,
                    "valve2": bool(valve2),
                    "group": f"{abs(vel):g}@{c:g}",
                    "repeat": 0,
                }
                w.write_segment({**rec, "phase": "start", "daq_time_ns": int(t_ns[a])})
                w.write_segment({**rec, "phase": "end", "daq_time_ns": int(t_ns[min(b, n) - 1])})
                j += 1
            w.write_samples(block[start:stop], t_ns[start:stop] + 1_000_000)
    return n


def _profile(run: Path, options: object, out: Path, top: int) -> None:
    """One more analysis under cProfile with a CPU-time clock; the ``top`` functions by
    cumulative CPU time (the profiler's own cost inflates Python-heavy parts)."""
    import cProfile
    import pstats

    from rigctl.analysis.pipeline import analyze_run
    from rigctl.analysis.report import write_analysis

    prof = cProfile.Profile(timer=time.process_time)
    prof.enable()
    write_analysis(analyze_run(run, options), out, "png", mat=False)  # type: ignore[arg-type]
    prof.disable()
    print(f"\ncProfile, CPU time, top {top} by cumulative time:")
    pstats.Stats(prof, stream=sys.stdout).sort_stats("cumulative").print_stats(top)


def _time_cli(run: Path, out: Path, repeat: int) -> None:
    """``python -m rigctl analyze RUN`` in a new process, ``repeat`` times: the median wall."""
    import subprocess

    cmd = [sys.executable, "-m", "rigctl", "analyze", str(run), "--out", str(out), "--force"]
    walls = []
    for _ in range(repeat):
        t = time.perf_counter()
        done = subprocess.run(cmd, capture_output=True, text=True)
        walls.append(time.perf_counter() - t)
        if done.returncode != 0:
            print(f"rigctl analyze failed (exit {done.returncode}):\n{done.stderr}")
            return
    blocks = "read in blocks" in done.stderr
    print(
        f"rigctl analyze in a new process: {statistics.median(walls):.2f} s (median of {repeat}; "
        f"imports and terminal summary included; read {'in blocks' if blocks else 'whole'})"
    )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--minutes", type=float, default=60.0, help="run length [min]")
    ap.add_argument("--repeat", type=int, default=1, help="timed repetitions (median reported)")
    ap.add_argument("--no-model", action="store_true", help="skip the reference model")
    ap.add_argument("--keep", type=Path, help="write the run and outputs here instead of a tmp dir")
    ap.add_argument(
        "--profile",
        type=int,
        default=0,
        metavar="N",
        help="after the timing, analyse once more under cProfile (CPU time) and print the N "
        "functions with the most cumulative CPU time",
    )
    ap.add_argument(
        "--cli",
        action="store_true",
        help="also time `python -m rigctl analyze RUN` in a new process (median of --repeat)",
    )
    args = ap.parse_args()

    from rigctl.analysis.pipeline import AnalysisOptions, analyze_run
    from rigctl.analysis.report import write_analysis
    from rigctl.recording import load_run

    with tempfile.TemporaryDirectory() as tmp:
        base = args.keep or Path(tmp)
        base.mkdir(parents=True, exist_ok=True)
        run = base / f"bench-{args.minutes:g}min.mcap"
        if run.exists():
            run.unlink()
        t = time.perf_counter()
        n = generate(run, args.minutes)
        print(
            f"generated {n} samples ({n / RATE_HZ / 60:.1f} min at {RATE_HZ:g} Hz) in "
            f"{time.perf_counter() - t:.1f} s: {run.stat().st_size / 1e6:.0f} MB"
        )
        options = AnalysisOptions(model=not args.no_model)
        # numba compiles the model and the analysis' compiled loops once (then caches them on
        # disk): not the analysis' cost. A short run analysed before the timing compiles them
        # (no figures: importing matplotlib stays in the timing, as a user pays it each time).
        warm = base / "warm-up.mcap"
        if warm.exists():
            warm.unlink()
        generate(warm, 0.5)
        analyze_run(warm, options)
        baseline, total, cpu0, cpu = [], [], [], []
        an = None
        for _ in range(args.repeat):
            t, c = time.perf_counter(), time.process_time()
            load_run(run)
            baseline.append(time.perf_counter() - t)
            cpu0.append(time.process_time() - c)
            t, c = time.perf_counter(), time.process_time()
            an = analyze_run(run, options)
            # as `rigctl analyze` writes it: figures shared with a forked child (two cores)
            write_analysis(an, base / "out", "png", mat=False, processes=2)
            total.append(time.perf_counter() - t)
            cpu.append(time.process_time() - c)
        assert an is not None
        med, med0 = statistics.median(total), statistics.median(baseline)
        print(f"load_run alone (baseline): {med0:.2f} s (CPU {statistics.median(cpu0):.2f} s)")
        print(
            f"analyze end to end:        {med:.2f} s  = {med / med0:.1f} x load_run, "
            f"{n / med / 1e6:.2f} M samples/s   (target < {TARGET_S:g} s)"
        )
        print(
            f"  CPU time (all threads): {statistics.median(cpu):.2f} s; load average "
            f"{os.getloadavg()[0]:.1f} (on a busy machine the wall time is the CPU time's share)"
        )
        for step, seconds in an.timings_s.items():
            print(f"  {step:<16} {seconds:6.2f} s")
        print(f"regions: {len(an.regions)}, F–V points: {len(an.fv)}, warnings: {len(an.warnings)}")
        if args.cli:
            _time_cli(run, base / "out-cli", args.repeat)
        if args.profile:
            _profile(run, options, base / "out-profile", args.profile)
        return 0 if med < TARGET_S else 1


if __name__ == "__main__":
    sys.exit(main())

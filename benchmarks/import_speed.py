"""How fast ``rigctl import`` turns a lab's CSV into a run file, against the straightforward way.

Writes (in a temporary directory) a CSV of ``--duration-s`` seconds (default 30 s; the issue's
case is one hour, which this scales to) at ``--rate-hz`` (default 2 kHz) with a time column and
10 channels (displacement, force, five pressures, setpoint, CVV current, oil temperature), and
the map for it. Then, in the same process and on the same file:

* the target: ``rigctl.importer.import_run`` (the whole command: map, rig file, read, checks,
  conversion, metadata, the run file written in blocks and renamed);
* the baseline: ``pandas.read_csv`` of the same file, then a Python loop over its rows that
  converts each row to SI and writes it as one sample with ``RunWriter.write_samples`` (and the
  temperature windows with ``write_condition``): the same MCAP content, written row by row.

Both are timed as the median of ``--repeat`` runs (default 1: the baseline takes a while).
Prints rows per second, both times scaled to one hour of data, and their ratio (target >= 10).
Exits non-zero when the ratio misses it.

    .venv/bin/python benchmarks/import_speed.py
    .venv/bin/python benchmarks/import_speed.py --duration-s 600 --repeat 1
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

from rigctl.importer import import_run
from rigctl.recording import RunWriter
from rigctl.recording.schema import empty_samples
from rigctl.rig.config import default_rig_path

TARGET_RATIO = 10.0
ONE_HOUR_S = 3600.0
#: CSV column, rigctl channel, unit, factor to SI
COLUMNS = (
    ("Pos [mm]", "displacement", "mm", 1e-3),
    ("Load [kN]", "force", "kN", 1e3),
    ("P strut [bar]", "p_strut", "bar", 1e5),
    ("P acc1 oil [bar]", "p_acc1_oil", "bar", 1e5),
    ("P acc1 gas [bar]", "p_acc1_gas", "bar", 1e5),
    ("P acc2 oil [bar]", "p_acc2_oil", "bar", 1e5),
    ("P acc2 gas [bar]", "p_acc2_gas", "bar", 1e5),
    ("Setpoint [mm]", "setpoint", "mm", 1e-3),
    ("I CVV [A]", "cvv_current", "A", 1.0),
    ("Oil T [degC]", "temperature", "degC", 1.0),
)
ZERO_C_K = 273.15
TEMPERATURE_WINDOW_S = 0.1  # as the importer averages it


def write_csv(path: Path, duration_s: float, rate_hz: float, seed: int = 1) -> int:
    rng = np.random.default_rng(seed)
    n = round(duration_s * rate_hz)
    t = np.arange(n) / rate_hz
    x = 25.0 * np.sin(2 * np.pi * 1.5 * t)
    frame = {"Time [s]": np.round(t, 6)}
    for col, _, _, _ in COLUMNS:
        base = {"Pos [mm]": x, "Setpoint [mm]": x, "Load [kN]": 5.2 + 0.8 * np.cos(3 * t)}.get(
            col, np.full(n, 65.0)
        )
        if col == "I CVV [A]":
            base = np.full(n, 0.6)
        if col == "Oil T [degC]":
            base = 40.0 + t / 60.0
        frame[col] = np.round(base + rng.normal(0.0, 1e-3, n), 5)
    pd.DataFrame(frame).to_csv(path, index=False)
    return n


def write_map(path: Path) -> None:
    lines = ['[time]\ncolumn = "Time [s]"\nunit = "s"\n']
    for col, name, unit, _ in COLUMNS:
        lines.append(f'[channel.{name}]\ncolumn = "{col}"\nunit = "{unit}"\n')
    lines.append('[conditions]\naccumulators = "1"\n')
    path.write_text("\n".join(lines))


def baseline(csv: Path, out: Path, rate_hz: float) -> int:
    """read_csv, then one sample per row through the writer."""
    frame = pd.read_csv(csv)
    per_window = max(1, round(TEMPERATURE_WINDOW_S * rate_hz))
    t_sum, t_count, t_first = 0.0, 0, 0
    with RunWriter(out, overwrite=True) as writer:
        writer.add_metadata("import", {"source": str(csv)})
        for k, row in enumerate(frame.itertuples(index=False)):
            t_ns = round(row[0] * 1e9)
            sample = empty_samples(1)
            sample["daq_time_ns"] = t_ns
            sample["seq"] = k
            for j, (_, name, _, factor) in enumerate(COLUMNS, start=1):
                if name == "temperature":
                    if t_count == 0:
                        t_first = t_ns
                    t_sum += row[j] + ZERO_C_K
                    t_count += 1
                else:
                    sample[name] = row[j] * factor
            writer.write_samples(sample, np.array([t_ns]))
            if t_count == per_window:
                writer.write_condition(
                    {
                        "daq_time_ns": t_first,
                        "window_s": per_window / rate_hz,
                        "samples": t_count,
                        "temperature_K": t_sum / t_count,
                    }
                )
                t_sum, t_count = 0.0, 0
    return len(frame)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration-s", type=float, default=30.0)
    ap.add_argument("--rate-hz", type=float, default=2000.0)
    ap.add_argument("--repeat", type=int, default=1)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        csv, mp = d / "dyno.csv", d / "map.toml"
        n = write_csv(csv, args.duration_s, args.rate_hz)
        write_map(mp)
        size_mb = csv.stat().st_size / 1e6
        print(f"{n} rows x {len(COLUMNS)} channels, {args.duration_s:g} s at {args.rate_hz:g} Hz, "
              f"CSV {size_mb:.1f} MB")  # fmt: skip
        target_s, base_s = [], []
        for i in range(args.repeat):
            out = d / f"target{i}.mcap"
            t0 = time.perf_counter()
            import_run(csv, mp, default_rig_path(), out)
            target_s.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            baseline(csv, d / f"base{i}.mcap", args.rate_hz)
            base_s.append(time.perf_counter() - t0)
            out.unlink()
            (d / f"base{i}.mcap").unlink()
        tgt, base = statistics.median(target_s), statistics.median(base_s)
    scale = ONE_HOUR_S / args.duration_s
    ratio = base / tgt
    print(f"rigctl import:                 {tgt:8.3f} s  ({n / tgt:12,.0f} rows/s)  "
          f"one hour: {tgt * scale:7.1f} s")  # fmt: skip
    print(f"read_csv + per-row write loop: {base:8.3f} s  ({n / base:12,.0f} rows/s)  "
          f"one hour: {base * scale:7.1f} s")  # fmt: skip
    ok = ratio >= TARGET_RATIO
    print(f"ratio {ratio:.1f}x (target >= {TARGET_RATIO:g}x): {'ok' if ok else 'MISSED'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())

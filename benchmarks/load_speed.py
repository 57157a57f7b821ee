"""How fast ``rigctl.recording.load_run`` reads a run, against the mcap library's own reader.

Writes (in a temporary directory) a run of ``--duration-s`` seconds (default one hour) at
``--rate-hz`` (default 2 kHz) with the real ``RunWriter``: noisy sinusoidal strokes, a segment
start/end pair, a command and an event every few seconds, as a real run has. Then, in the same
process and on the same file:

* ``load_run`` into DataFrames (median of ``--repeat`` runs before and as many after), and
* the baseline: ``mcap.reader.make_reader(...).iter_messages(topics=[samples])`` decoding each
  sample payload with ``np.frombuffer`` into a preallocated structured array, then a DataFrame:
  the straightforward use of the library. Its default log-time order is the guarantee
  ``load_run`` gives too (rows in DAQ-time order), so that is the target's baseline.
  ``--file-order`` also times ``log_time_order=False`` (file order, about half the time again),
  which shows how much of the gain is the library's ordering heap.

Prints both as samples per second, their ratio (target >= 50), the file size and the peak memory
of ``load_run`` (tracemalloc). Then, on the same file and interleaved with the whole read (so
each median sees the same machine), what reading only what is asked gives: two columns of the
whole run (``columns=["displacement", "force"]``), and every column of one ``--window-s``
window in the middle of the run (only its chunks are decompressed), each as samples per second
and as a ratio to the whole read; the rate of each is checked against ``--min-rate`` (10 M
samples/s). Exits non-zero when the ratio, the whole read's rate or a variant's rate misses its
target. Rates are wall clock, as a user waits for them; on a shared machine the figures per CPU
second, printed beside them, are the ones to compare.

    .venv/bin/python benchmarks/load_speed.py                 # one hour at 2 kHz (minutes)
    .venv/bin/python benchmarks/load_speed.py --duration-s 300
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np

from rigctl.recording import RunWriter, load_run
from rigctl.recording.schema import SAMPLE_DTYPE, SAMPLES_TOPIC, empty_samples

BLOCK_S = 0.05  # the runner polls the bench in blocks of about this length
SEGMENT_S = 4.0  # one stroke per this many seconds
STROKE_M = 0.05  # stroke amplitude [m]
FORCE_N = 5.2e3  # static force [N] (6.5 MPa on a 32 mm piston)
PRESSURE_PA = 6.5e6  # charge pressure [Pa]
NOISE = 1e-3  # relative sensor noise


def make_run(path: Path, duration_s: float, rate_hz: float, seed: int = 1) -> int:
    """Write a synthetic run; returns the number of samples."""
    rng = np.random.default_rng(seed)
    n_total = round(duration_s * rate_hz)
    per_block = max(1, round(BLOCK_S * rate_hz))
    dt_ns = round(1e9 / rate_hz)
    next_segment = 0
    with RunWriter(path) as writer:
        writer.add_metadata("rig", {"name": "benchmark", "daq_rate_hz": repr(rate_hz)})
        writer.add_metadata("conventions", {"sign": "positive in compression"})
        writer.add_attachment("procedure.toml", b"# benchmark\n" * 50, "application/toml")
        for i in range(0, n_total, per_block):
            k = min(per_block, n_total - i)
            block = empty_samples(k)
            idx = np.arange(i, i + k)
            t = idx * (dt_ns * 1e-9)
            x = STROKE_M * np.sin(2 * np.pi * t / SEGMENT_S)
            block["daq_time_ns"] = idx * dt_ns
            block["seq"] = idx
            block["displacement"] = x + rng.normal(0, STROKE_M * NOISE, k)
            block["setpoint"] = x
            block["force"] = FORCE_N * (1 + 0.2 * x / STROKE_M) + rng.normal(0, FORCE_N * NOISE, k)
            for name in ("p_strut", "p_acc1_oil", "p_acc1_gas", "p_acc2_oil"):
                block[name] = PRESSURE_PA * (1 + 0.1 * x / STROKE_M) + rng.normal(
                    0, PRESSURE_PA * NOISE, k
                )
            block["cvv_current"] = 0.6
            block["valve1"] = 1
            block["p_acc2_gas"] = np.nan  # a transducer not fitted reads NaN
            host = block["daq_time_ns"] + 2_000_000 + rng.integers(0, 100_000, k)
            t_ns = int(block["daq_time_ns"][0])
            if t_ns >= next_segment * SEGMENT_S * 1e9:
                seg = {"index": next_segment, "kind": "stroke", "velocity_m_s": 0.08}
                if next_segment:
                    writer.write_segment(seg | {"daq_time_ns": t_ns, "phase": "end"})
                writer.write_command({"daq_time_ns": t_ns, "kind": "submit", "index": next_segment})
                writer.write_segment(seg | {"daq_time_ns": t_ns, "phase": "start"})
                writer.write_event({"daq_time_ns": t_ns, "kind": "state", "message": "stroke"})
                next_segment += 1
            writer.write_samples(block, host)
    return n_total


def baseline_load(path: Path, *, log_time_order: bool = True) -> int:
    """The mcap library's message reader, one ``np.frombuffer`` per sample message."""
    import pandas as pd
    from mcap.reader import make_reader

    with open(path, "rb") as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        sample_id = next(c.id for c in summary.channels.values() if c.topic == SAMPLES_TOPIC)
        n = summary.statistics.channel_message_counts[sample_id]
        out = np.empty(n, SAMPLE_DTYPE)
        host = np.empty(n, np.int64)
        for i, (_, _, message) in enumerate(
            reader.iter_messages(topics=[SAMPLES_TOPIC], log_time_order=log_time_order)
        ):
            out[i] = np.frombuffer(message.data, SAMPLE_DTYPE, count=1, offset=4)[0]
            host[i] = message.publish_time
    table = pd.DataFrame({name: out[name] for name in SAMPLE_DTYPE.names or ()})
    table["host_time_ns"] = host
    return len(table)


def floor_cpu_s(path: Path, frame_bytes: int) -> tuple[float, float]:
    """CPU seconds of the two costs no reader of this file into a new DataFrame avoids, each
    measured alone: zstd decompression of every chunk (read with the mcap library's record
    stream, decompressed by ``zstandard``), and the first touch of as much new memory as the
    DataFrame takes, allocated as the reader allocates its columns (on 4 kB pages)."""
    import zstandard
    from mcap.records import Chunk
    from mcap.stream_reader import StreamReader

    from rigctl.recording._reader import small_pages

    with open(path, "rb") as stream:
        reader = StreamReader(stream, emit_chunks=True)
        chunks = [r for r in reader.records if isinstance(r, Chunk)]
    decompressor = zstandard.ZstdDecompressor()
    cpu = time.process_time()
    for chunk in chunks:
        decompressor.decompress(chunk.data, max_output_size=chunk.uncompressed_size)
    decompress_s = time.process_time() - cpu
    with small_pages():
        cpu = time.process_time()
        memory = np.empty(frame_bytes, np.uint8)
        memory.fill(1)
        touch_s = time.process_time() - cpu
    del memory
    return decompress_s, touch_s


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration-s", type=float, default=3600.0, help="run length [s]")
    parser.add_argument("--rate-hz", type=float, default=2000.0, help="DAQ rate [Hz]")
    parser.add_argument(
        "--repeat", type=int, default=3, help="load_run runs before and after the baseline"
    )
    parser.add_argument("--target", type=float, default=50.0, help="required speed-up")
    parser.add_argument(
        "--file-order", action="store_true", help="also time the reader in file order"
    )
    parser.add_argument(
        "--min-rate", type=float, default=10e6, help="required load_run rate [samples/s]"
    )
    parser.add_argument("--window-s", type=float, default=60.0, help="window length [s]")
    args = parser.parse_args()

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "benchmark.mcap"
        t = time.perf_counter()
        n = make_run(path, args.duration_s, args.rate_hz)
        write_s = time.perf_counter() - t
        size = path.stat().st_size
        print(f"run: {args.duration_s:g} s at {args.rate_hz:g} Hz = {n} samples")
        print(
            f"file: {size / 1e6:.1f} MB ({size / n:.1f} bytes/sample), written in {write_s:.1f} s"
        )
        print(f"write: {n / write_s:,.0f} samples/s (including making the synthetic data)")

        def timed_loads(repeat: int) -> list[tuple[float, float]]:
            """(wall, CPU of all threads) seconds of each load_run."""
            out = []
            for _ in range(repeat):
                wall, cpu = time.perf_counter(), time.process_time()
                run = load_run(path)
                out.append((time.perf_counter() - wall, time.process_time() - cpu))
                assert len(run.samples) == n
                del run
            return out

        # load_run before and after the (long) baseline, so both see the machine as it was
        loads = timed_loads(args.repeat)

        tracemalloc.start()
        run = load_run(path)
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        frame_bytes = run.samples.memory_usage(index=False).sum()
        del run

        wall, cpu = time.perf_counter(), time.process_time()
        count = baseline_load(path)
        slow_s, slow_cpu = time.perf_counter() - wall, time.process_time() - cpu
        assert count == n
        file_order_s = None
        if args.file_order:
            wall = time.perf_counter()
            assert baseline_load(path, log_time_order=False) == n
            file_order_s = time.perf_counter() - wall
        loads += timed_loads(args.repeat)
        fast_s = statistics.median(w for w, _ in loads)
        fast_cpu = statistics.median(c for _, c in loads)

        # reading only what is asked, each variant interleaved with a whole read
        middle = max(0.0, args.duration_s / 2 - args.window_s / 2)
        variants = {
            "whole run, every column": {},
            "whole run, 2 columns": {"columns": ["displacement", "force"]},
            f"{args.window_s:g} s window, every column": {
                "start_s": middle,
                "end_s": middle + args.window_s,
            },
        }
        times: dict[str, list[float]] = {name: [] for name in variants}
        cpus: dict[str, list[float]] = {name: [] for name in variants}
        rows: dict[str, int] = {}
        floors: list[tuple[float, float]] = []
        for _ in range(args.repeat):
            for name, kwargs in variants.items():
                wall, cpu = time.perf_counter(), time.process_time()
                part = load_run(path, **kwargs)
                times[name].append(time.perf_counter() - wall)
                cpus[name].append(time.process_time() - cpu)
                rows[name] = len(part.samples)
                del part
            floors.append(floor_cpu_s(path, int(frame_bytes)))

    ratio = slow_s / fast_s
    print(
        f"load_run peak memory: {peak / 1e6:.0f} MB "
        f"(the samples DataFrame is {frame_bytes / 1e6:.0f} MB)"
    )
    print(f"mcap message reader: {slow_s:.2f} s, {n / slow_s:,.0f} samples/s")
    if file_order_s is not None:
        print(
            f"mcap message reader in file order: {file_order_s:.2f} s, "
            f"{n / file_order_s:,.0f} samples/s"
        )
    print(
        f"load_run (median of {len(loads)}, before and after): {fast_s:.3f} s, "
        f"{n / fast_s:,.0f} samples/s; {n / fast_cpu:,.0f} samples per CPU second"
    )
    print(
        f"CPU time (all threads): reader {slow_cpu:.2f} s, load_run {fast_cpu:.3f} s, "
        f"ratio {slow_cpu / fast_cpu:.0f}x (less sensitive to a busy machine)"
    )
    if file_order_s is not None:
        print(f"speed-up over file order: {file_order_s / fast_s:.0f}x")
    print(f"speed-up (wall clock): {ratio:.0f}x (target >= {args.target:g}x)")
    print(f"reading only what is asked (median of {args.repeat}, interleaved):")
    whole_name = next(iter(variants))
    whole_s = statistics.median(times[whole_name])
    slow_variants = []
    for name, values in times.items():
        median = statistics.median(values)
        rate = rows[name] / median
        if rate < args.min_rate:
            slow_variants.append(name)
        cpu_rate = rows[name] / statistics.median(cpus[name])
        print(
            f"  {name}: {rows[name]} samples in {median:.3f} s, {rate:,.0f} samples/s "
            f"({whole_s / median:.2f}x the whole read's speed; "
            f"{'meets' if rate >= args.min_rate else 'below'} {args.min_rate:,.0f}); "
            f"{cpu_rate:,.0f} samples per CPU second"
        )
    decompress_s = statistics.median(d for d, _ in floors)
    touch_s = statistics.median(t for _, t in floors)
    print(
        f"floor per CPU second (median of {len(floors)}): zstd decompression alone "
        f"{n / decompress_s:,.0f} samples/s, first touch of the DataFrame's "
        f"{frame_bytes / 1e6:.0f} MB alone {n / touch_s:,.0f} samples/s; both together "
        f"{n / (decompress_s + touch_s):,.0f} samples/s is the most any reader of this file into "
        "a new DataFrame of every column reaches per CPU second on this machine"
    )
    failed = False
    if ratio < args.target:
        print("FAIL: below target", file=sys.stderr)
        failed = True
    if n / fast_s < args.min_rate:
        print(
            f"FAIL: load_run reads {n / fast_s:,.0f} samples/s, below {args.min_rate:,.0f}",
            file=sys.stderr,
        )
        failed = True
    for name in slow_variants:
        print(f"FAIL: {name}: below {args.min_rate:,.0f} samples/s", file=sys.stderr)
        failed = True
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())

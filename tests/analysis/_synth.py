"""Hand-built recorded runs (sample and segment tables) with a known, simple strut.

The strut here is deliberately not the reference model: a quadratic damper
F_d = C · v · |v|, an isothermal ideal-gas spring p = p0 · V0 / (V0 - A·x) and Coulomb friction,
so each extracted number can be checked against a formula written in the test.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

RATE_HZ = 2000.0
AREA_M2 = np.pi / 4 * 0.032**2
#: damping coefficient [N s²/m²]: 1 m/s -> 4 kN
C_DAMP = 4000.0
P0_PA = 6.5e6
V0_M3 = 0.04e-3
FRICTION_C_N = 30.0
FRICTION_R_N = 80.0
ACCEL = 30.0  # m/s², the actuator's limit in the prototype rig file


def damping(v: np.ndarray) -> np.ndarray:
    return C_DAMP * v * np.abs(v)


def spring_pressure(x: np.ndarray) -> np.ndarray:
    return P0_PA * V0_M3 / (V0_M3 - AREA_M2 * x)


def friction(v: np.ndarray) -> np.ndarray:
    return np.where(v > 0, FRICTION_C_N, np.where(v < 0, -FRICTION_R_N, 0.0))


def make_run(
    velocities: list[float],
    stroke: float = 0.04,
    dwell: float = 0.1,
    noise_x: float = 1e-5,
    noise_f: float = 4.0,
    noise_p: float = 4e3,
    current: float = 0.6,
    seed: int = 0,
    accel: float = ACCEL,
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Cycles -stroke/2 -> +stroke/2 -> -stroke/2 at each velocity: (samples, segments)."""
    rng = np.random.default_rng(seed)
    dt = 1.0 / RATE_HZ
    v_parts = [np.zeros(int(dwell * RATE_HZ))]
    seg_rows = []
    t_cursor = len(v_parts[0]) * dt
    index = 0
    for vel in velocities:
        for sign in (1.0, -1.0):
            t_acc = vel / accel
            d_acc = 0.5 * accel * t_acc**2
            t_cruise = (stroke - 2 * d_acc) / vel
            t_move = 2 * t_acc + t_cruise
            n = int(np.ceil(t_move * RATE_HZ))
            tt = np.arange(n) * dt
            speed = np.minimum.reduce(
                [accel * tt, np.full(n, vel), np.maximum(accel * (t_move - tt), 0.0)]
            )
            hold = np.zeros(int(dwell * RATE_HZ))
            v_parts += [sign * speed, hold]
            seg_rows.append(
                {
                    "index": index,
                    "kind": "stroke",
                    "label": f"{vel:g} m/s {'compression' if sign > 0 else 'rebound'}",
                    "nominal_velocity_m_s": sign * vel,
                    "cvv_current_A": current,
                    "valve1": False,
                    "valve2": True,
                    "group": f"v{vel:g}",
                    "repeat": 0,
                    "t_start_s": t_cursor,
                    "t_end_s": t_cursor + (n + len(hold)) * dt,
                }
            )
            t_cursor += (n + len(hold)) * dt
            index += 1
    v = np.concatenate(v_parts)
    x = -stroke / 2 + np.cumsum(v) * dt
    n = v.size
    t_ns = (np.arange(n) * 1e9 / RATE_HZ).astype(np.int64)
    p_acc = spring_pressure(x)
    p_strut = p_acc + damping(v) / AREA_M2
    force = p_strut * AREA_M2 + friction(v)
    samples = pd.DataFrame(
        {
            "daq_time_ns": t_ns,
            "displacement": x + rng.normal(0, noise_x, n),
            "force": force + rng.normal(0, noise_f, n),
            "p_strut": p_strut + rng.normal(0, noise_p, n),
            "p_acc1_oil": np.full(n, np.nan),
            "p_acc1_gas": np.full(n, np.nan),
            "p_acc2_oil": p_acc + rng.normal(0, noise_p, n),
            "p_acc2_gas": p_acc + rng.normal(0, noise_p, n),
            "setpoint": x,
            "cvv_current": np.full(n, current),
            "seq": np.arange(n, dtype=np.uint32),
            # SV10 coil commands as recorded (schema): valve 1 energised = closed, valve 2
            # energised = open, i.e. accumulator 2 alone
            "valve1": np.ones(n, dtype=np.uint8),
            "valve2": np.ones(n, dtype=np.uint8),
            "flags": np.zeros(n, dtype=np.uint8),
            "time_s": t_ns * 1e-9,
        }
    )
    return samples, pd.DataFrame(seg_rows)


def write_mcap(
    samples: pd.DataFrame,
    segments: pd.DataFrame,
    path,
    metadata: dict[str, dict[str, str]] | None = None,
):
    """Record a hand-built run as a real MCAP file with ``rigctl.recording.RunWriter``."""
    from rigctl.recording import RunWriter
    from rigctl.recording.schema import SAMPLE_DTYPE, empty_samples

    block = empty_samples(len(samples))
    for name in SAMPLE_DTYPE.names:
        block[name] = samples[name].to_numpy()
    t0 = int(samples["daq_time_ns"].iat[0])
    meta = {"rig": {"daq_rate_Hz": f"{RATE_HZ:g}", "piston_area_m2": f"{AREA_M2:.9g}"}}
    meta.update(metadata or {})
    with RunWriter(path) as writer:
        for name, record in meta.items():
            writer.add_metadata(name, record)
        seg_rows = segments.to_dict("records")
        chunk = 20_000
        k = 0
        for start in range(0, len(block), chunk):
            part = block[start : start + chunk]
            t_end = int(part["daq_time_ns"][-1])
            while k < len(seg_rows) and t0 + seg_rows[k]["t_start_s"] * 1e9 <= t_end:
                _segment_markers(writer, seg_rows[k], t0)
                k += 1
            writer.write_samples(part, part["daq_time_ns"] + 1_000_000)
        for row in seg_rows[k:]:
            _segment_markers(writer, row, t0)
    return path


def _segment_markers(writer, row, t0: int) -> None:
    fields = {
        "index": int(row["index"]),
        "kind": row["kind"],
        "label": row["label"],
        "velocity_m_s": float(row["nominal_velocity_m_s"]),
        "cvv_current_A": float(row["cvv_current_A"]),
        "valve1": bool(row["valve1"]),
        "valve2": bool(row["valve2"]),
        "group": row["group"],
        "repeat": int(row["repeat"]),
    }
    writer.write_segment(
        {**fields, "phase": "start", "daq_time_ns": t0 + round(row["t_start_s"] * 1e9)}
    )
    writer.write_segment(
        {**fields, "phase": "end", "daq_time_ns": t0 + round(row["t_end_s"] * 1e9)}
    )


def two_runs(folder):
    """Two small recorded runs in ``folder`` (a.mcap, b.mcap: the second's load cell 5 N
    higher), for tests of what commands do with their output folders: (folder, a, b)."""
    samples, segments = make_run([0.1, 0.3], stroke=0.03)
    a = write_mcap(samples, segments, folder / "a.mcap")
    b = write_mcap(samples.assign(force=samples["force"] + 5.0), segments, folder / "b.mcap")
    return folder, a, b

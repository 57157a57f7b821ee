"""Each accumulator's gas pressure at rest at the charge position, before the first motion.

Displacement 0 is the charge position: there each accumulator's gas fills its design volume,
so a gas-side pressure read at rest there is the accumulator's charge pressure at the gas'
present temperature (thesis 3.4.1: the accumulators are charged with the floating piston at
the bottom). A run starts at rest: the strut has stood still long enough for the gas to take
the ambient temperature, which ``rigctl run`` holds before the first segment. The window is
therefore every sample before the first segment marker starts, and only while the strut is
within ``REST_POSITION_TOL_M`` of the charge position and moves by less than
``REST_SPREAD_M`` over it. Across runs this value falls when an accumulator's gas leaks past
its seal (a trend ``rigctl batch trends`` shows).

Value: the median of the gas-side sensor (``p_acc1_gas``, ``p_acc2_gas``) over the window.
Uncertainty: the standard error std/√n_eff, with n_eff = min(n, duration · 2 · f_c) the
independent samples the sensor's low-pass (cut-off f_c from the run's ``calibration`` record,
``<channel>.filter_Hz``) allows; without a recorded filter every sample is taken as
independent, and the table says which.

An accumulator is ``ok`` when its sensor read in the whole window and it was either isolated
(its SV10 closed) or the only one connected: with both connected at different charges the
oil moves into the lower-charged one and both read a shared pressure, not their charges.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd

#: the strut is at the charge position when its displacement is within this of 0 [m]
REST_POSITION_TOL_M = 1e-3
#: ... and at rest when its displacement spans less than this over the window [m]
REST_SPREAD_M = 0.2e-3
#: fewest samples of the window worth a value
MIN_REST_SAMPLES = 20
#: accumulator number -> gas-side pressure channel, valve column (open states)
ACCUMULATORS = {1: ("p_acc1_gas", "valve1"), 2: ("p_acc2_gas", "valve2")}
#: the sample columns this module reads (``load_run(columns=...)``)
COLUMNS = ("displacement", "p_acc1_gas", "p_acc2_gas", "valve1", "valve2")

REST_COLUMNS = [
    "accumulator",
    "sensor",
    "connected",
    "pressure_Pa",
    "pressure_u_Pa",
    "pressure_std_Pa",
    "n_samples",
    "n_effective",
    "uncertainty_basis",
    "displacement_m",
    "window_start_s",
    "window_end_s",
    "status",
]


def _cutoff_hz(metadata: dict[str, dict[str, str]], channel: str) -> float | None:
    text = metadata.get("calibration", {}).get(f"{channel}.filter_Hz", "")
    try:
        value = float(text)
    except ValueError:
        return None
    return value if math.isfinite(value) and value > 0 else None


def first_motion_s(segments: pd.DataFrame | None) -> float | None:
    """Start [s, run time] of the first segment marker; None without markers."""
    if segments is None or segments.empty or "t_start_s" not in segments.columns:
        return None
    starts = pd.to_numeric(segments["t_start_s"], errors="coerce").dropna()
    return float(starts.min()) if len(starts) else None


def rest_pressures(
    samples: pd.DataFrame, first_motion: float | None, metadata: dict[str, dict[str, str]]
) -> pd.DataFrame:
    """One row per accumulator (``REST_COLUMNS``): its gas pressure at rest at the charge
    position before ``first_motion`` [s, run time], with uncertainty, counts and status.

    ``samples`` holds ``time_s`` and ``COLUMNS`` (valves as the recording stores them, SV10
    coil commands unless the run's conventions say otherwise)."""
    from rigctl.analysis.pipeline import valve_open_states

    rows: list[dict[str, Any]] = []
    if first_motion is None:
        why = "no segment markers: the start of motion is not known"
        return _refused(why)
    window = samples[samples["time_s"] < first_motion]
    n = len(window)
    if n < MIN_REST_SAMPLES:
        return _refused(
            f"too short: {n} sample(s) before the first motion (needs {MIN_REST_SAMPLES})"
        )
    x = window["displacement"].to_numpy(dtype=float)
    x_mid = float(np.nanmedian(x)) if np.isfinite(x).any() else math.nan
    spread = float(np.nanmax(x) - np.nanmin(x)) if np.isfinite(x).any() else math.nan
    t0, t1 = float(window["time_s"].iloc[0]), float(window["time_s"].iloc[-1])
    where = ""
    if not math.isfinite(x_mid):
        where = "no displacement reading before the first motion"
    elif abs(x_mid) > REST_POSITION_TOL_M:
        where = (
            f"not at the charge position: x = {x_mid * 1e3:.2f} mm before the first motion "
            f"(allowed ±{REST_POSITION_TOL_M * 1e3:g} mm)"
        )
    elif spread > REST_SPREAD_M:
        where = (
            f"not at rest: x spans {spread * 1e3:.2f} mm before the first motion "
            f"(allowed {REST_SPREAD_M * 1e3:g} mm)"
        )
    opened, _ = valve_open_states(window, metadata)
    connected = {
        k: bool(np.all(opened[valve].to_numpy(dtype=bool)))
        for k, (_, valve) in ACCUMULATORS.items()
    }
    for k, (channel, _) in ACCUMULATORS.items():
        row: dict[str, Any] = dict.fromkeys(REST_COLUMNS, math.nan)
        row.update(
            accumulator=k,
            sensor=channel,
            connected=connected[k],
            n_samples=n,
            displacement_m=x_mid,
            window_start_s=t0,
            window_end_s=t1,
            uncertainty_basis="",
        )
        p = window[channel].to_numpy(dtype=float) if channel in window.columns else np.array([])
        good = p[np.isfinite(p)]
        if where:
            row["status"] = where
        elif good.size < n:
            row["status"] = (
                f"no reading: {channel} read {good.size} of {n} samples before the first motion"
            )
        else:
            fc = _cutoff_hz(metadata, channel)
            duration = (t1 - t0) + (t1 - t0) / max(n - 1, 1)
            if fc is not None:
                n_eff = float(np.clip(duration * 2.0 * fc, 1.0, n))
                basis = f"std / √n_eff, n_eff = duration · 2 · {fc:g} Hz ({channel} filter)"
            else:
                n_eff = float(n)
                basis = "std / √n (no filter recorded: samples taken as independent)"
            std = float(np.std(good, ddof=1))
            row.update(
                pressure_Pa=float(np.median(good)),
                pressure_std_Pa=std,
                pressure_u_Pa=std / math.sqrt(n_eff),
                n_effective=n_eff,
                uncertainty_basis=basis,
            )
            other = connected[3 - k]
            if connected[k] and other:
                row["status"] = (
                    "both accumulators connected: the reading is their shared pressure, "
                    "not this accumulator's charge"
                )
            else:
                row["status"] = "ok"
        rows.append(row)
    return pd.DataFrame(rows, columns=REST_COLUMNS)


def _refused(why: str) -> pd.DataFrame:
    rows = []
    for k, (channel, _) in ACCUMULATORS.items():
        row: dict[str, Any] = dict.fromkeys(REST_COLUMNS, math.nan)
        row.update(accumulator=k, sensor=channel, n_samples=0, uncertainty_basis="", status=why)
        rows.append(row)
    return pd.DataFrame(rows, columns=REST_COLUMNS)

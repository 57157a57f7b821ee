"""Constant-velocity regions: found in the data and matched to the recorded segments (thesis
section 3.3, step 2 of the recipe in ``rigctl.analysis.fv``).

----------------------------------
Found from the data alone: a sample is *steady* when, over a centred window of one
differentiator length, the velocity varies by less than ``max(rel_tol·|v|, abs_tol)`` and
``|v|`` exceeds the still-stand threshold; ``abs_tol`` is raised to a multiple of the velocity
noise estimated from the displacement residual, so noisy data cannot produce false plateaux.
Contiguous runs of steady samples with one CVV current and one valve state form a region; each
region is trimmed by ``trim_s`` at both ends (the reversal transient, the 256 Hz pressure filter
and the SV10 delay after a switch are outside the average) and kept when at least
``min_duration_s`` remains. The regions are then cross-checked with the recorded segment markers:
a region outside any segment, a region whose velocity differs from its segment's nominal velocity,
and a constant-velocity segment with no region are reported as ``Finding``s, never dropped
silently. Strokes of a few mm/s (the friction procedure) are below the main pass' noise floor; a
second pass with a tenth of the bandwidth finds them (``find_regions_two_pass``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
from scipy.ndimage import maximum_filter1d, minimum_filter1d

from rigctl.analysis.conditioning import Kinematics, design_differentiator, smooth_derivative
from rigctl.analysis.findings import Finding

#: relative velocity tolerance of a plateau (the thesis' regions are constant to a few %)
DEFAULT_REL_TOL = 0.03
#: smallest absolute velocity tolerance [m/s]
DEFAULT_ABS_TOL_M_S = 0.5e-3
#: the absolute tolerance is at least this many velocity-noise standard deviations (the spread
#: over a window is max - min, about ±3 sigma of a correlated noise)
NOISE_TOL_FACTOR = 8.0
#: below this speed [m/s] the actuator is taken to be standing still (no region)
DEFAULT_STILL_M_S = 1.0e-3
#: what is cut from each end of a region [s], beyond the half window the steadiness test already
#: loses: the settling of the 256 Hz pressure filter (a few ms) and of the hydraulics
DEFAULT_TRIM_S = 0.005
#: what is cut after a valve switch [s]: the SV10-24 delay, eq. 4.18 (42 ms at no pressure drop,
#: about 85 ms at 10 MPa)
DEFAULT_SWITCH_SETTLE_S = 0.1
#: shortest usable region after trimming [s]
DEFAULT_MIN_DURATION_S = 0.02
#: a CVV current change larger than this [A] starts a new region
CURRENT_STEP_A = 0.01
#: region velocity vs segment nominal: reported when off by more than this fraction ...
NOMINAL_REL_TOL = 0.05
#: ... and more than this [m/s]
NOMINAL_ABS_TOL_M_S = 2e-3


@dataclass(frozen=True)
class RegionSettings:
    rel_tol: float = DEFAULT_REL_TOL
    abs_tol_m_s: float = DEFAULT_ABS_TOL_M_S
    still_m_s: float = DEFAULT_STILL_M_S
    trim_s: float = DEFAULT_TRIM_S
    switch_settle_s: float = DEFAULT_SWITCH_SETTLE_S
    min_duration_s: float = DEFAULT_MIN_DURATION_S


def condition_ids(samples: pd.DataFrame) -> np.ndarray:
    """A number that changes whenever the CVV current (by > 10 mA) or a valve state changes."""
    cur = samples["cvv_current"].to_numpy(dtype=float)
    v1 = samples["valve1"].to_numpy()
    v2 = samples["valve2"].to_numpy()
    n = cur.size
    brk = np.zeros(n, dtype=bool)
    if n > 1:
        cur_f = np.where(np.isfinite(cur), cur, -1.0)
        # a step between consecutive samples (the DAQ rate is far above any current ramp)
        steps = np.abs(np.diff(cur_f)) > CURRENT_STEP_A / 4
        brk[1:] = (v1[1:] != v1[:-1]) | (v2[1:] != v2[:-1]) | steps
    return np.cumsum(brk)


def find_regions(
    samples: pd.DataFrame,
    kin: Kinematics,
    settings: RegionSettings | None = None,
    cond: np.ndarray | None = None,
) -> pd.DataFrame:
    """Constant-velocity regions found from the data (module docstring, "regions").

    Returns one row per region: ``start``, ``stop`` (sample indices, stop exclusive),
    ``t_start_s``, ``t_end_s``, ``velocity_m_s`` (mean), ``velocity_std_m_s``, ``direction``
    ("compression" | "rebound"), ``n_samples``.
    """
    s = settings or RegionSettings()
    v = kin.velocity
    n = v.size
    win = kin.differentiator.window
    rate = kin.differentiator.rate_hz
    finite = np.isfinite(v)
    vf = np.where(finite, v, 0.0)
    hi = maximum_filter1d(np.where(finite, vf, np.inf), win, mode="nearest")
    lo = minimum_filter1d(np.where(finite, vf, -np.inf), win, mode="nearest")
    spread = hi - lo
    abs_tol = max(s.abs_tol_m_s, NOISE_TOL_FACTOR * kin.noise_std_m_s)
    tol = np.maximum(s.rel_tol * np.abs(vf), abs_tol)
    moving = finite & (np.abs(vf) > s.still_m_s)
    steady = moving & (spread < tol)
    if cond is None:
        cond = condition_ids(samples)
    sign = np.sign(vf).astype(np.int64)
    steady = _fill_short_holes(steady, moving, win, kin.block, cond, sign)
    # one region never spans a gap, a direction change or a change of CVV current / valves
    key = steady.astype(np.int8)
    brk = np.ones(n, dtype=bool)
    if n > 1:
        brk[1:] = (
            (key[1:] != key[:-1])
            | (kin.block[1:] != kin.block[:-1])
            | (cond[1:] != cond[:-1])
            | (sign[1:] != sign[:-1])
        )
    starts = np.nonzero(brk & steady)[0]
    trim = round(s.trim_s * rate)
    settle = round(s.switch_settle_s * rate)
    v1 = samples["valve1"].to_numpy()
    v2 = samples["valve2"].to_numpy()
    switch_idx = np.nonzero((v1[1:] != v1[:-1]) | (v2[1:] != v2[:-1]))[0] + 1
    min_len = max(round(s.min_duration_s * rate), 2)
    rows = []
    t = samples["time_s"].to_numpy(dtype=float)
    if starts.size:
        # stop of each run: next break after the start
        brk_idx = np.nonzero(brk)[0]
        pos = np.searchsorted(brk_idx, starts, side="right")
        stops = np.where(pos < brk_idx.size, brk_idx[np.minimum(pos, brk_idx.size - 1)], n)
        # a condition change also needs the SV10 delay / current settling: the trim covers it
        for a, b in zip(starts.tolist(), stops.tolist(), strict=True):
            a2, b2 = a + trim, b - trim
            # the valve really switches one SV10 delay after its command
            k = np.searchsorted(switch_idx, a2, side="right") - 1
            if k >= 0 and a2 - switch_idx[k] < settle:
                a2 = int(switch_idx[k]) + settle
            if b2 - a2 < min_len:
                continue
            seg = v[a2:b2]
            mean = float(np.mean(seg))
            if abs(mean) < abs_tol:  # noise on a hold, not a motion
                continue
            rows.append(
                {
                    "start": a2,
                    "stop": b2,
                    "t_start_s": float(t[a2]),
                    "t_end_s": float(t[b2 - 1]),
                    "velocity_m_s": mean,
                    "velocity_std_m_s": float(np.std(seg)),
                    "direction": "compression" if mean > 0 else "rebound",
                    "n_samples": b2 - a2,
                }
            )
    return pd.DataFrame(
        rows,
        columns=[
            "start",
            "stop",
            "t_start_s",
            "t_end_s",
            "velocity_m_s",
            "velocity_std_m_s",
            "direction",
            "n_samples",
        ],
    )


def _fill_short_holes(
    steady: np.ndarray,
    moving: np.ndarray,
    length: int,
    block: np.ndarray,
    cond: np.ndarray,
    sign: np.ndarray,
) -> np.ndarray:
    """Mark as steady the non-steady holes shorter than ``length`` samples inside one motion.

    A real change between two plateaus cannot hide in such a hole: every window that contains a
    velocity step larger than the tolerance fails the spread test, so the step leaves a hole of at
    least one window. Shorter holes are noise peaks. The hole must lie in one block, at one
    condition, in one direction, with the actuator moving throughout.
    """
    n = steady.size
    if n < 3:
        return steady
    change = np.nonzero(np.diff(steady.astype(np.int8)) != 0)[0] + 1
    starts = np.concatenate(([0], change))
    stops = np.concatenate((change, [n]))
    hole = ~steady[starts] & (starts > 0) & (stops < n) & (stops - starts < length)
    a, b = starts[hole], stops[hole]
    lo, hi = a - 1, b
    not_moving = np.concatenate(([0], np.cumsum(~moving)))
    ok = (
        (block[lo] == block[hi])
        & (cond[lo] == cond[hi])
        & (sign[lo] == sign[hi])
        & (not_moving[b] - not_moving[a] == 0)
    )
    marks = np.zeros(n + 1, dtype=np.int64)
    np.add.at(marks, a[ok], 1)
    np.add.at(marks, b[ok], -1)
    return steady | (np.cumsum(marks[:n]) > 0)


#: the slow pass differentiates with this fraction of the main bandwidth
SLOW_PASS_BANDWIDTH_FRACTION = 0.1
#: the slow pass only supplies regions slower than this many main-pass tolerances
SLOW_PASS_SPEED_FACTOR = 4.0


def find_regions_two_pass(
    samples: pd.DataFrame,
    kin: Kinematics,
    settings: RegionSettings | None = None,
) -> tuple[pd.DataFrame, Kinematics | None]:
    """Regions from the main differentiator plus the slow strokes it cannot resolve.

    The main pass (``bandwidth_hz``, about 50 Hz) keeps reversals sharp but its velocity noise
    (about 0.5 mm/s on the thesis bench) hides strokes of a few mm/s, which the friction
    procedure uses. A second pass with a tenth of the bandwidth (a ten times longer window, about
    thirty times less noise) finds those; it contributes only regions slower than
    ``SLOW_PASS_SPEED_FACTOR`` main-pass tolerances that overlap no main-pass region. Returns the
    merged regions (with ``pass`` = "main" | "slow") and the slow pass' kinematics.
    """
    s = settings or RegionSettings()
    cond = condition_ids(samples)
    main = find_regions(samples, kin, s, cond)
    main["pass"] = "main"
    d = kin.differentiator
    bw = d.bandwidth_hz * SLOW_PASS_BANDWIDTH_FRACTION
    if bw <= 0 or len(samples) < 10 * d.window:
        return main, None
    slow_diff = design_differentiator(d.rate_hz, bw)
    x = samples["displacement"].to_numpy(dtype=float)
    limit = SLOW_PASS_SPEED_FACTOR * max(s.abs_tol_m_s, NOISE_TOL_FACTOR * kin.noise_std_m_s)
    # only where the main pass found nothing and the motion is slow: a fraction of a long run
    candidate = (kin.block >= 0) & np.isfinite(kin.velocity) & (np.abs(kin.velocity) < limit)
    if len(main):
        marks = np.zeros(x.size + 1, dtype=np.int64)
        np.add.at(marks, main["start"].to_numpy(), 1)
        np.add.at(marks, main["stop"].to_numpy(), -1)
        candidate &= np.cumsum(marks[:-1]) == 0
    brk = np.ones(x.size, dtype=bool)
    brk[1:] = (kin.block[1:] != kin.block[:-1]) | (candidate[1:] != candidate[:-1])
    block = np.where(candidate, np.cumsum(brk), -1)
    v = smooth_derivative(x, block, slow_diff, 1)
    slow_kin = Kinematics(
        v,
        block,
        slow_diff,
        kin.displacement_noise_m * slow_diff.noise_gain(),
        kin.displacement_noise_m,
    )
    slow = find_regions(samples, slow_kin, s, cond)
    slow = slow[np.abs(slow["velocity_m_s"]) < limit]
    if len(slow) and len(main):
        starts, stops = main["start"].to_numpy(), main["stop"].to_numpy()
        pos = np.searchsorted(starts, slow["stop"].to_numpy())
        prev_stop = np.where(pos > 0, stops[np.maximum(pos - 1, 0)], -1)
        slow = slow[prev_stop <= slow["start"].to_numpy()]
    if len(slow) == 0:
        return main, slow_kin
    slow = slow.assign(**{"pass": "slow"})
    merged = pd.concat([main, slow], ignore_index=True) if len(main) else slow
    return merged.sort_values("start").reset_index(drop=True), slow_kin


def match_segments(
    regions: pd.DataFrame, segments: pd.DataFrame
) -> tuple[pd.DataFrame, list[Finding]]:
    """Attach each region to the recorded segment containing it; report disagreements.

    Adds ``segment`` (index, -1 when none), ``kind``, ``label``, ``nominal_velocity_m_s``,
    ``group``, ``repeat`` and ``agrees`` (bool) to a copy of ``regions``.
    """
    out = regions.copy()
    findings: list[Finding] = []
    n = len(out)
    seg_idx = np.full(n, -1, dtype=np.int64)
    kinds = np.array([""] * n, dtype=object)
    labels = np.array([""] * n, dtype=object)
    nominal = np.full(n, np.nan)
    group = np.array([""] * n, dtype=object)
    repeat = np.full(n, -1, dtype=np.int64)
    agrees = np.ones(n, dtype=bool)
    if segments is None or len(segments) == 0:
        if n:
            findings.append(
                Finding("warning", "regions", "the run has no segment markers: regions unchecked")
            )
        out["segment"], out["kind"], out["label"] = seg_idx, kinds, labels
        out["nominal_velocity_m_s"], out["group"], out["repeat"] = nominal, group, repeat
        out["agrees"] = agrees
        return out, findings
    seg = segments.sort_values("t_start_s").reset_index(drop=True)
    s_start = seg["t_start_s"].to_numpy(dtype=float)
    s_end = seg["t_end_s"].to_numpy(dtype=float)
    s_nom = _column(seg, "nominal_velocity_m_s", np.nan).astype(float)
    mid = 0.5 * (out["t_start_s"].to_numpy(dtype=float) + out["t_end_s"].to_numpy(dtype=float))
    pos = np.searchsorted(s_start, mid, side="right") - 1
    for i in range(n):
        j = int(pos[i])
        if j < 0 or not (mid[i] <= s_end[j]):
            agrees[i] = False
            findings.append(
                Finding(
                    "warning",
                    "regions",
                    f"constant-velocity region at {out['t_start_s'].iat[i]:.3f}-"
                    f"{out['t_end_s'].iat[i]:.3f} s "
                    f"({out['velocity_m_s'].iat[i] * 1e3:+.1f} mm/s) lies outside every "
                    "recorded segment",
                    float(out["t_start_s"].iat[i]),
                )
            )
            continue
        seg_idx[i] = int(_value(seg, "index", j, j))
        kinds[i] = str(_value(seg, "kind", j, ""))
        labels[i] = str(_value(seg, "label", j, ""))
        group[i] = str(_value(seg, "group", j, ""))
        repeat[i] = int(_value(seg, "repeat", j, -1))
        nominal[i] = s_nom[j]
        vm = float(out["velocity_m_s"].iat[i])
        if np.isfinite(s_nom[j]) and s_nom[j] != 0.0:
            tol = max(NOMINAL_REL_TOL * abs(s_nom[j]), NOMINAL_ABS_TOL_M_S)
            if abs(vm - s_nom[j]) > tol:
                agrees[i] = False
                findings.append(
                    Finding(
                        "warning",
                        "regions",
                        f"segment {seg_idx[i]}: measured {vm * 1e3:+.1f} mm/s, nominal "
                        f"{s_nom[j] * 1e3:+.1f} mm/s (off by more than "
                        f"{tol * 1e3:.1f} mm/s)",
                        float(out["t_start_s"].iat[i]),
                    )
                )
        elif np.isfinite(s_nom[j]) and s_nom[j] == 0.0:
            agrees[i] = False
            findings.append(
                Finding(
                    "warning",
                    "regions",
                    f"segment {seg_idx[i]} is nominally still but moves at {vm * 1e3:+.1f} mm/s",
                    float(out["t_start_s"].iat[i]),
                )
            )
    # constant-velocity segments without a region
    found = set(seg_idx[seg_idx >= 0].tolist())
    for j in range(len(seg)):
        idx = int(_value(seg, "index", j, j))
        if np.isfinite(s_nom[j]) and s_nom[j] != 0.0 and idx not in found:
            findings.append(
                Finding(
                    "warning",
                    "regions",
                    f"segment {idx} ({s_nom[j] * 1e3:+.1f} mm/s, {_value(seg, 'label', j, '')}) "
                    "has no constant-velocity region in the data (too short, disturbed, or cut "
                    "by a gap)",
                    float(s_start[j]),
                )
            )
    out["segment"], out["kind"], out["label"] = seg_idx, kinds, labels
    out["nominal_velocity_m_s"], out["group"], out["repeat"] = nominal, group, repeat
    out["agrees"] = agrees
    return out, findings


def _column(df: pd.DataFrame, name: str, default: float) -> np.ndarray:
    if name in df.columns:
        return pd.to_numeric(df[name], errors="coerce").to_numpy(dtype=float)
    return np.full(len(df), default)


def _value(df: pd.DataFrame, name: str, j: int, default: Any) -> Any:
    if name not in df.columns:
        return default
    value = df[name].iat[j]
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return default
    return value

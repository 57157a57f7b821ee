"""The reference model driven by the measurement, and how far it is from it (thesis 4.4).

The model (``rigctl.model.strut.StrutModel``) takes the *measured* displacement, the velocity
from ``conditioning`` (as the thesis fed its model the feedback displacement and velocity), the
recorded CVV current and valve states. Its parameters come resolved, with their sources, from
``rigctl.analysis.constants`` (the run's model record or ``--rig FILE``, with the gas-charge
record's values applied): ``ModelSetup``.

The model starts where the bench starts: at rest at the first recorded displacement, in the
safe valve state (valve 1 open, valve 2 closed), gas at ambient temperature; the recorded valve
commands then act with the model's SV10 delay.

The model cannot step over missing samples: for driving it only, a NaN displacement or velocity
is interpolated linearly between its finite neighbours, and a sequence gap is simply a longer
time step. Such samples, and ``GAP_GUARD_S`` after each, are excluded from every error figure
and counted in the findings: the comparison never scores a bridged sample.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from rigctl.analysis.characteristics import valve_velocity
from rigctl.analysis.findings import Finding, iter_rows
from rigctl.errors import AnalysisError
from rigctl.model.params import StrutParams

#: samples this long after a gap or a bridged stretch are not scored [s] (the model's oil and
#: damping states settle within milliseconds; the gas temperature error decays with τ but is
#: small over a gap of a few samples)
GAP_GUARD_S = 0.05

#: the valves' open states in the bench's safe state, where every run starts (DESIGN.md)
SAFE_VALVE1_OPEN = True
SAFE_VALVE2_OPEN = False

COMPARISON_COLUMNS = [
    "scope",
    "quantity",
    "segment_kind",
    "n",
    "rms_N",
    "nrms",
    "max_abs_N",
    "bias_N",
    "measured_range_N",
]


def _parse(value: str) -> Any:
    text = value.strip()
    if text.lower() in ("true", "false"):
        return text.lower() == "true"
    try:
        return float(text)
    except ValueError:
        return text


def params_from_record(
    record: Mapping[str, str] | None, base: StrutParams | None = None
) -> StrutParams:
    """StrutParams rebuilt from a metadata record of ``name -> str(value)`` (unknown keys ignored:
    a record may carry descriptive entries such as a source file)."""
    base = base or StrutParams()
    if not record:
        return base
    specs = StrutParams.specs()
    overrides = {k: _parse(v) for k, v in record.items() if k in specs}
    return base.replace(overrides)


@dataclass
class ModelSetup:
    params: StrutParams
    source: str  # where the parameters came from, in words
    overrides: dict[str, float]


@dataclass
class ModelRun:
    """The model's answer at every sample, and which samples may be scored."""

    force: np.ndarray
    delta_p: np.ndarray
    p_strut: np.ndarray
    spring_force: np.ndarray  # downstream (accumulator-side) pressure × A_piston [N]
    friction: np.ndarray
    scored: np.ndarray  # bool: not bridged, not within the guard after a gap
    setup: ModelSetup


def _fill(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    ok = np.isfinite(values)
    if ok.all():
        return values, ok
    if not ok.any():
        raise AnalysisError("no finite displacement to drive the model with", field="displacement")
    idx = np.arange(values.size)
    return np.interp(idx, idx[ok], values[ok]), ok


def run_model(
    samples: pd.DataFrame,
    velocity: np.ndarray,
    block: np.ndarray,
    setup: ModelSetup,
    rate_hz: float,
) -> tuple[ModelRun, list[Finding]]:
    """Drive the reference model with the measured inputs (module docstring)."""
    from rigctl.model.strut import StrutModel  # compiled model: import only when used

    findings: list[Finding] = []
    t = samples["time_s"].to_numpy(dtype=float)
    x, ok_x = _fill(samples["displacement"].to_numpy(dtype=float))
    v, ok_v = _fill(np.where(np.isfinite(velocity), velocity, np.nan))
    cur_raw = samples["cvv_current"].to_numpy(dtype=float)
    cur, ok_c = _fill(cur_raw)
    cur = np.clip(cur, 0.0, setup.params.cvv_max_current_A)
    v1 = samples["valve1"].to_numpy().astype(bool)
    v2 = samples["valve2"].to_numpy().astype(bool)
    model = StrutModel(setup.params)
    # before a run the bench stands in its safe state (valve 1 open, valve 2 closed: DESIGN.md);
    # the recorded first valve command takes effect one SV10 delay later, as on the bench, and
    # the oil the accumulators exchange meanwhile shifts the spring for the rest of the run
    state = model.initial_state(
        valve1=SAFE_VALVE1_OPEN, valve2=SAFE_VALVE2_OPEN, displacement_m=float(x[0])
    )
    result, _ = model.run(state, t, x, cur, v1, v2, v=v)
    area = setup.params.piston_area_m2
    bridged = ~(ok_x & ok_v & ok_c)
    # samples after a block edge (gap or NaN) settle for GAP_GUARD_S
    guard = round(GAP_GUARD_S * rate_hz)
    edge = np.zeros(t.size, dtype=bool)
    if t.size > 1:
        starts = np.nonzero(np.diff(block) != 0)[0] + 1
        for s in starts:
            edge[s : s + guard] = True
    scored = ~bridged & ~edge
    n_b = int(bridged.sum())
    n_blocks = _distinct_count(block[block >= 0])
    if n_b:
        # the channel alignment leaves the last sample or two of every block without a value
        edge_only = n_b <= 2 * max(n_blocks, 1)
        findings.append(
            Finding(
                "info" if edge_only else "warning",
                "model",
                f"{n_b} samples with a missing displacement, velocity or current were bridged "
                "to drive the model and are not scored"
                + (
                    " (block ends left without a value by the channel alignment)"
                    if edge_only
                    else ""
                ),
            )
        )
    p_acc1 = np.asarray(result.p_acc1, dtype=float)
    p_acc2 = np.asarray(result.p_acc2, dtype=float)
    down = np.where(v1 & v2, 0.5 * (p_acc1 + p_acc2), np.where(v2, p_acc2, p_acc1))
    down = np.where(~v1 & ~v2, np.nan, down)
    return (
        ModelRun(
            force=np.asarray(result.force, dtype=float),
            delta_p=np.asarray(result.delta_p, dtype=float),
            p_strut=np.asarray(result.p_strut, dtype=float),
            spring_force=down * area,
            friction=np.asarray(result.friction, dtype=float),
            scored=scored,
            setup=setup,
        ),
        findings,
    )


def _distinct_count(ids: np.ndarray) -> int:
    """``np.unique(ids).size``; without the sort when ``ids`` never decreases (block numbers
    count up along the run)."""
    if ids.size == 0:
        return 0
    step = np.diff(ids)
    if (step >= 0).all():
        return 1 + int(np.count_nonzero(step))
    return int(np.unique(ids).size)


def _stats(
    measured: np.ndarray, predicted: np.ndarray, ok: np.ndarray | None = None
) -> dict[str, float]:
    """Error figures of ``predicted`` against ``measured`` over the samples where both are
    finite; ``ok``: those samples, when the caller knows them (the same numbers)."""
    if ok is None:
        ok = np.isfinite(measured) & np.isfinite(predicted)
    n = int(ok.sum())
    if n == 0:
        return {
            "n": 0,
            "rms_N": math.nan,
            "nrms": math.nan,
            "max_abs_N": math.nan,
            "bias_N": math.nan,
            "measured_range_N": math.nan,
        }
    meas = measured[ok]
    err = meas - predicted[ok]
    rng = float(np.max(meas) - np.min(meas))
    rms = float(np.sqrt(np.mean(err * err)))
    return {
        "n": n,
        "rms_N": rms,
        "nrms": rms / rng if rng > 0 else math.nan,
        "max_abs_N": float(np.max(np.abs(err))),
        "bias_N": float(np.mean(err)),
        "measured_range_N": rng,
    }


def segment_kind_of_samples(
    time_s: np.ndarray, segments: pd.DataFrame
) -> tuple[np.ndarray, list[str]]:
    """Kind of the segment each sample belongs to, as (code per sample, kind of each code):
    code 0 is "" (outside every segment); a later segment overrides an earlier one."""
    codes = np.zeros(time_s.size, dtype=np.int32)
    names = [""]
    if segments is None or len(segments) == 0 or "kind" not in segments.columns:
        return codes, names
    code_of = {"": 0}
    for r in iter_rows(segments):
        t0, t1 = float(r.t_start_s), float(r.t_end_s)
        if not math.isfinite(t0):
            continue
        if not math.isfinite(t1):
            t1 = float(time_s[-1]) if time_s.size else t0
        a = int(np.searchsorted(time_s, t0))
        b = int(np.searchsorted(time_s, t1, side="right"))
        kind = str(r.kind)
        if kind not in code_of:
            code_of[kind] = len(names)
            names.append(kind)
        codes[a:b] = code_of[kind]
    return codes, names


def comparison_table(
    samples: pd.DataFrame,
    segments: pd.DataFrame,
    fv: pd.DataFrame,
    model: ModelRun,
    piston_area_m2: float,
) -> pd.DataFrame:
    """RMS, normalised RMS (by the measured range), maximum and mean error of the model.

    ``samples`` scope: measured load-cell force vs model force, and measured pressure-drop force
    (p_strut - downstream) · A vs the model's ΔP · A, per segment kind and overall, scored samples
    only. ``fv_points`` scope: each F–V point's force vs the model's steady damping force at the
    point's velocity and current (``rigctl.model.damping.damping_force``).
    """
    from rigctl.analysis.fv import ChannelView

    t = samples["time_s"].to_numpy(dtype=float)
    codes, names = segment_kind_of_samples(t, segments)
    counts = np.bincount(codes, minlength=len(names))
    present = sorted({name for name, k in zip(names, counts.tolist(), strict=True) if name and k})
    meas_f = samples["force"].to_numpy(dtype=float)
    ch = ChannelView.of(samples)
    down = np.where(
        ch.valve1 & ch.valve2,
        0.5 * (ch.p_acc1_oil + ch.p_acc2_oil),
        np.where(ch.valve2, ch.p_acc2_oil, ch.p_acc1_oil),
    )
    down = np.where(~ch.valve1 & ~ch.valve2, np.nan, down)
    meas_d = (ch.p_strut - down) * piston_area_m2
    model_d = model.delta_p * piston_area_m2
    rows = []
    of_kind = {kind: codes == names.index(kind) for kind in present}
    for quantity, m, p in (("force", meas_f, model.force), ("damping_force", meas_d, model_d)):
        # the scored samples where both are finite: m[scored][ok] is m[valid], element for
        # element, so the figures are those of _stats(m[scored], p[scored])
        valid = model.scored & np.isfinite(m) & np.isfinite(p)
        rows.append(
            {
                "scope": "samples",
                "quantity": quantity,
                "segment_kind": "all",
                **_stats(m, p, valid),
            }
        )
        for kind in present:
            rows.append(
                {
                    "scope": "samples",
                    "quantity": quantity,
                    "segment_kind": kind,
                    **_stats(m, p, valid & of_kind[kind]),
                }
            )
    if len(fv):
        ok = np.isfinite(fv["force_N"].to_numpy()) & np.isfinite(fv["cvv_current_A"].to_numpy())
        pts = fv[ok]
        if len(pts):
            pred = model_fv(pts, model.setup.params)
            for direction in ("all", "compression", "rebound"):
                sel = (
                    np.ones(len(pts), bool)
                    if direction == "all"
                    else (pts["direction"] == direction).to_numpy()
                )
                rows.append(
                    {
                        "scope": "fv_points",
                        "quantity": "damping_force",
                        "segment_kind": direction,
                        **_stats(pts["force_N"].to_numpy()[sel], pred[sel]),
                    }
                )
    return pd.DataFrame(rows, columns=COMPARISON_COLUMNS)


def model_fv(fv: pd.DataFrame, params: StrutParams) -> np.ndarray:
    """The model's steady damping force [N] at each F–V point's valve-flow velocity and current
    (``rigctl.model.damping.damping_force``)."""
    from rigctl.model.damping import damping_force

    if len(fv) == 0:
        return np.zeros(0)
    cur = np.clip(
        np.nan_to_num(fv["cvv_current_A"].to_numpy(dtype=float)), 0.0, params.cvv_max_current_A
    )
    return np.asarray(damping_force(valve_velocity(fv), cur, params), dtype=float)

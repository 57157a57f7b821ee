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
    #: where the model stands after these samples (to drive the next block from)
    carry: ModelCarry | None = None


def _fill(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    ok = np.isfinite(values)
    if ok.all():
        return values, ok
    if not ok.any():
        raise AnalysisError("no finite displacement to drive the model with", field="displacement")
    idx = np.arange(values.size)
    return np.interp(idx, idx[ok], values[ok]), ok


#: the model outputs the analysis reads (``StrutModel.run_kept``)
_KEPT = ("force", "delta_p", "p_strut", "p_acc1", "p_acc2", "friction")
#: the inputs bridged over missing samples, by the sample column they come from
_DRIVEN = ("displacement", "velocity", "cvv_current")


@dataclass
class ModelCarry:
    """Where a model driven block by block stands after one block (``run_model`` with
    ``core``): the strut's state and what the next block needs to give the samples of one
    whole-run call."""

    state: Any  # rigctl.model.strut.StrutState
    #: index in the whole run of the next sample to drive
    at: int
    #: per driven input: (index in the whole run, value) of its last finite sample so far
    last_finite: dict[str, tuple[int, float]]
    #: samples at the start of the next block still inside the guard after a block edge
    guard_left: int
    #: bridged samples and contiguous sample blocks so far (for the finding at the end)
    bridged: int
    blocks: int


def _fill_part(
    name: str, values: np.ndarray, core: slice, reach: int, carry: ModelCarry | None, final: bool
) -> tuple[np.ndarray, np.ndarray]:
    """``_fill`` of the whole run at the rows ``core`` of a block read with overlap: the
    interpolation between the same finite neighbours, on index differences (exact whatever
    the offset). The neighbour before the block comes from ``carry``, the one after from the
    rows up to ``reach`` (those whose values are the whole run's; ``final``: the read ends the
    run, and so does the last finite value). ``AnalysisError`` when a missing stretch runs
    past them."""
    ok = np.isfinite(values)
    core_ok = ok[core]
    if core_ok.all():
        return values[core], core_ok
    idx = np.arange(values.size, dtype=np.float64)
    ahead = ok[core.start : reach]
    xp = idx[core.start : reach][ahead]
    fp = values[core.start : reach][ahead]
    prior = carry.last_finite.get(name) if carry is not None else None
    if prior is not None and carry is not None:
        # the whole run's last finite value before the block, at its distance before the core
        xp = np.concatenate(([float(prior[0] - carry.at + core.start)], xp))
        fp = np.concatenate(([prior[1]], fp))
    if xp.size == 0:
        if carry is None and final:
            raise AnalysisError(
                "no finite displacement to drive the model with", field="displacement"
            )
        raise _past_block(name, core)
    missing = np.nonzero(~core_ok)[0]
    if not final and core.start + int(missing[-1]) > xp[-1]:
        raise _past_block(name, core)
    return np.interp(idx[core], xp, fp), core_ok


def _past_block(name: str, core: slice) -> AnalysisError:
    return AnalysisError(
        f"missing {name} samples run past the samples read for a block (rows {core.start}-"
        f"{core.stop} of the block read): the model cannot bridge them in blocks; analyse the "
        "run whole or with longer blocks",
        field=name,
    )


def run_model(
    samples: pd.DataFrame,
    velocity: np.ndarray,
    block: np.ndarray,
    setup: ModelSetup,
    rate_hz: float,
    *,
    core: slice | None = None,
    reach: int | None = None,
    carry: ModelCarry | None = None,
    final: bool = True,
    read_ends_run: bool | None = None,
) -> tuple[ModelRun, list[Finding]]:
    """Drive the reference model with the measured inputs (module docstring).

    In blocks: ``samples``, ``velocity`` and ``block`` (contiguous-block numbers) of a block
    read with an overlap on each side, ``core`` the block's own rows, ``reach`` the end of the
    rows whose values are the whole run's (default: the core's end; the read's end when it
    ends the run), ``carry`` what the previous block left (``ModelRun.carry``; None for the
    first block), ``final`` whether the block ends the run and ``read_ends_run`` whether the
    rows read do (default: ``final``; a block driven in pieces has one final piece, but
    every piece's missing inputs may run to the end of the run). The ModelRun then holds the
    ``core`` rows, equal to those of one call over the whole run, and its ``carry`` continues
    the next block; the finding on bridged samples comes with the final block.
    """
    from rigctl.model.strut import StrutModel  # compiled model: import only when used

    findings: list[Finding] = []
    n_read = len(samples)
    part = core if core is not None else slice(0, n_read)
    if part.start > 0 and carry is None:
        raise AnalysisError(
            "a block after the first needs the carry of the block before it", field="carry"
        )
    t = samples["time_s"].to_numpy(dtype=float)[part]
    cur_raw = samples["cvv_current"].to_numpy(dtype=float)
    if core is None:
        x, ok_x = _fill(samples["displacement"].to_numpy(dtype=float))
        v, ok_v = _fill(np.where(np.isfinite(velocity), velocity, np.nan))
        cur, ok_c = _fill(cur_raw)
    else:
        ends = final if read_ends_run is None else read_ends_run
        end = n_read if ends else (part.stop if reach is None else reach)
        x, ok_x = _fill_part(
            "displacement", samples["displacement"].to_numpy(dtype=float), part, end, carry, ends
        )
        v, ok_v = _fill_part(
            "velocity", np.where(np.isfinite(velocity), velocity, np.nan), part, end, carry, ends
        )
        cur, ok_c = _fill_part("cvv_current", cur_raw, part, end, carry, ends)
    cur = np.clip(cur, 0.0, setup.params.cvv_max_current_A)
    v1 = samples["valve1"].to_numpy()[part].astype(bool)
    v2 = samples["valve2"].to_numpy()[part].astype(bool)
    model = StrutModel(setup.params)
    if carry is None:
        # before a run the bench stands in its safe state (valve 1 open, valve 2 closed:
        # DESIGN.md); the recorded first valve command takes effect one SV10 delay later, as on
        # the bench, and the oil the accumulators exchange meanwhile shifts the spring for the
        # rest of the run
        state = model.initial_state(
            valve1=SAFE_VALVE1_OPEN, valve2=SAFE_VALVE2_OPEN, displacement_m=float(x[0])
        )
    else:
        state = carry.state
    # only the outputs read below are kept for every sample (an hour: 350 MB, not 860 MB)
    result, state = model.run_kept(state, t, x, cur, v1, v2, v=v, keep=_KEPT)
    area = setup.params.piston_area_m2
    bridged = ~(ok_x & ok_v & ok_c)
    # samples after a block edge (gap or NaN) settle for GAP_GUARD_S
    guard = round(GAP_GUARD_S * rate_hz)
    n = t.size
    edge = np.zeros(n, dtype=bool)
    guard_left = carry.guard_left if carry is not None else 0
    edge[:guard_left] = True
    # a block edge at a row of this part: its number differs from the row's before (the row
    # before the part is read with it, or the part starts the run)
    ids = np.asarray(block)
    lo = max(part.start, 1)
    starts = np.nonzero(ids[lo : part.stop] != ids[lo - 1 : part.stop - 1])[0] + (lo - part.start)
    for s in starts.tolist():
        edge[s : s + guard] = True
    next_guard = max(guard_left - n, 0)
    if starts.size:
        next_guard = max(next_guard, int(starts[-1]) + guard - n)
    scored = ~bridged & ~edge
    n_b = int(bridged.sum()) + (carry.bridged if carry is not None else 0)
    own_ids = ids[part]
    new_block = own_ids >= 0
    if part.start > 0:
        new_block[0] &= bool(ids[part.start] != ids[part.start - 1])
    new_block[1:] &= own_ids[1:] != own_ids[:-1]
    n_blocks = int(new_block.sum()) + (carry.blocks if carry is not None else 0)
    if core is None:
        n_blocks = _distinct_count(ids[ids >= 0])
    if n_b and final:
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
    # the last finite input values so far, for the next block's bridging (x and v are the
    # recorded values where finite; the current before clipping, as _fill sees it)
    base = carry.at if carry is not None else 0
    last_finite = dict(carry.last_finite) if carry is not None else {}
    for name, ok, values in zip(_DRIVEN, (ok_x, ok_v, ok_c), (x, v, cur_raw[part]), strict=True):
        hit = np.nonzero(ok)[0]
        if hit.size:
            last_finite[name] = (base + int(hit[-1]), float(values[hit[-1]]))
    p_acc1 = result["p_acc1"]
    p_acc2 = result["p_acc2"]
    # the connected accumulators' pressure: their mean when both are, NaN when neither is
    down = np.where(v2, p_acc2, p_acc1)
    both = v1 & v2
    down[both] = 0.5 * (p_acc1[both] + p_acc2[both])
    down[~(v1 | v2)] = np.nan
    return (
        ModelRun(
            force=result["force"],
            delta_p=result["delta_p"],
            p_strut=result["p_strut"],
            spring_force=down * area,
            friction=result["friction"],
            scored=scored,
            setup=setup,
            carry=ModelCarry(
                state=state,
                at=base + n,
                last_finite=last_finite,
                guard_left=next_guard,
                bridged=n_b,
                blocks=n_blocks,
            ),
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


#: values summed in one piece (numpy's pairwise sum) for the mean of an error figure; longer
#: series are summed in pieces of this many values in sample order, the pieces added in turn,
#: so that a run in blocks and the run whole add the same pieces (2**20: about 9 min of
#: scored samples at 2 kHz; a shorter run's figures are those of one ``np.mean``)
SUM_PIECE = 2**20


class _Sum:
    """The sum of a series of values given in parts, in pieces of ``SUM_PIECE`` values (the
    same sum whatever the parts): one ``np.add.reduce`` for a series of one piece."""

    def __init__(self) -> None:
        self.total: float | None = None
        self.pending: list[np.ndarray] = []
        self.n_pending = 0

    def add(self, values: np.ndarray) -> None:
        if not values.size:
            return
        self.pending.append(values)
        self.n_pending += values.size
        if self.n_pending < SUM_PIECE:
            return
        one = len(self.pending) == 1 and self.pending[0].flags.c_contiguous
        joined = self.pending[0] if one else np.concatenate(self.pending)  # no copy of one part
        whole = joined.size // SUM_PIECE * SUM_PIECE
        for k in range(0, whole, SUM_PIECE):
            self._add_piece(joined[k : k + SUM_PIECE])
        rest = joined[whole:]
        self.pending = [rest.copy()] if rest.size else []
        self.n_pending = rest.size

    def _add_piece(self, piece: np.ndarray) -> None:
        value = float(np.add.reduce(piece))
        self.total = value if self.total is None else self.total + value

    def value(self) -> float:
        if self.pending:
            self._add_piece(
                np.concatenate(self.pending) if len(self.pending) > 1 else self.pending[0]
            )
            self.pending, self.n_pending = [], 0
        return 0.0 if self.total is None else self.total


class _ErrorStats:
    """The error figures of ``_stats`` accumulated over parts of a series."""

    def __init__(self) -> None:
        self.n = 0
        self.err = _Sum()
        self.err2 = _Sum()
        self.max_abs = -math.inf
        self.lo = math.inf
        self.hi = -math.inf

    def add(self, measured: np.ndarray, predicted: np.ndarray, ok: np.ndarray) -> None:
        meas = measured[ok]
        if not meas.size:
            return
        err = meas - predicted[ok]
        self.n += meas.size
        self.err.add(err)
        self.err2.add(err * err)
        self.max_abs = max(self.max_abs, float(np.max(np.abs(err))))
        self.lo = min(self.lo, float(np.min(meas)))
        self.hi = max(self.hi, float(np.max(meas)))

    def figures(self) -> dict[str, float]:
        n = self.n
        if n == 0:
            return {
                "n": 0,
                "rms_N": math.nan,
                "nrms": math.nan,
                "max_abs_N": math.nan,
                "bias_N": math.nan,
                "measured_range_N": math.nan,
            }
        rng = self.hi - self.lo
        rms = math.sqrt(self.err2.value() / n)
        return {
            "n": n,
            "rms_N": rms,
            "nrms": rms / rng if rng > 0 else math.nan,
            "max_abs_N": self.max_abs,
            "bias_N": self.err.value() / n,
            "measured_range_N": rng,
        }


def _stats(
    measured: np.ndarray, predicted: np.ndarray, ok: np.ndarray | None = None
) -> dict[str, float]:
    """Error figures of ``predicted`` against ``measured`` over the samples where both are
    finite; ``ok``: those samples, when the caller knows them (the same numbers)."""
    if ok is None:
        ok = np.isfinite(measured) & np.isfinite(predicted)
    acc = _ErrorStats()
    acc.add(measured, predicted, ok)
    return acc.figures()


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


class ComparisonStats:
    """``comparison_table``'s sample figures accumulated block by block: ``add`` each block's
    own rows (conditioned samples and the model's ``ModelRun`` of them, in run order), then
    ``table`` with the run's F–V points. The figures are those of the run whole."""

    def __init__(self, segments: pd.DataFrame, piston_area_m2: float) -> None:
        self.segments = segments
        self.area = piston_area_m2
        self.kinds: dict[str, int] = {}  # kind -> samples of that kind so far
        self.stats: dict[tuple[str, str], _ErrorStats] = {}
        self.params: StrutParams | None = None

    def _of(self, quantity: str, kind: str) -> _ErrorStats:
        return self.stats.setdefault((quantity, kind), _ErrorStats())

    def add(self, samples: pd.DataFrame, model: ModelRun) -> None:
        from rigctl.analysis.fv import ChannelView

        self.params = model.setup.params
        t = samples["time_s"].to_numpy(dtype=float)
        codes, names = segment_kind_of_samples(t, self.segments)
        counts = np.bincount(codes, minlength=len(names))
        for name, k in zip(names, counts.tolist(), strict=True):
            if name and k:
                self.kinds[name] = self.kinds.get(name, 0) + k
        meas_f = samples["force"].to_numpy(dtype=float)
        ch = ChannelView.of(samples)
        down = np.where(
            ch.valve1 & ch.valve2,
            0.5 * (ch.p_acc1_oil + ch.p_acc2_oil),
            np.where(ch.valve2, ch.p_acc2_oil, ch.p_acc1_oil),
        )
        down = np.where(~ch.valve1 & ~ch.valve2, np.nan, down)
        meas_d = (ch.p_strut - down) * self.area
        model_d = model.delta_p * self.area
        for quantity, m, p in (("force", meas_f, model.force), ("damping_force", meas_d, model_d)):
            valid = model.scored & np.isfinite(m) & np.isfinite(p)
            self._of(quantity, "all").add(m, p, valid)
            for code, kind in enumerate(names):
                if kind:
                    self._of(quantity, kind).add(m, p, valid & (codes == code))

    def table(self, fv: pd.DataFrame, params: StrutParams | None = None) -> pd.DataFrame:
        present = sorted(self.kinds)
        rows = []
        for quantity in ("force", "damping_force"):
            for kind in ("all", *present):
                rows.append(
                    {
                        "scope": "samples",
                        "quantity": quantity,
                        "segment_kind": kind,
                        **self._of(quantity, kind).figures(),
                    }
                )
        params = params if params is not None else self.params
        if len(fv) and params is not None:
            ok = np.isfinite(fv["force_N"].to_numpy()) & np.isfinite(fv["cvv_current_A"].to_numpy())
            pts = fv[ok]
            if len(pts):
                pred = model_fv(pts, params)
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
    point's velocity and current (``rigctl.model.damping.damping_force``). Means are sums in
    pieces of ``SUM_PIECE`` values (``ComparisonStats`` gives the same block by block).
    """
    acc = ComparisonStats(segments, piston_area_m2)
    acc.add(samples, model)
    return acc.table(fv, model.setup.params)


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

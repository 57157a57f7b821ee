"""Friction that changes with time: do the friction rows of a condition measured more than once
agree within their standard errors?

Friction is load cell − p_strut·A_piston (thesis 4.2, ``characteristics.friction_tables``), the
small difference of two large forces. A friction row's standard error is the scatter of that
difference within its region: it says nothing of what moves between regions. Two things do on a
bench, and either moves every row of a run by a different amount depending on when it was
measured:

* the load cell's zero drifts (its amplifier warms up, a zero taken before the bench settled):
  the load cell reads F + F₀(t), the pressures do not, so every friction row moves by F₀(t),
  compression and rebound **the same way** (+F₀ makes compression friction larger and rebound
  friction, negative, smaller in magnitude);
* the seal friction itself changes (with the oil's temperature as the strut warms, running-in):
  then compression and rebound friction move **apart in magnitude** (both larger, or both
  smaller).

The F–V points do not see the first (they come from the pressures, ``fv.repeat_scatter`` judges
their repeats), and nothing within a region does. What shows both is a stroke repeated at the
same speed and condition at another time: ``friction_repeats`` compares those.

The rule, per direction (``friction_repeats``):

* the rows (not "too few samples": their standard error is not to be trusted) are grouped into
  strokes (the pieces of one segment combined, ``fv._per_stroke``) and the strokes into
  conditions, with the key of the F–V repeats (direction, CVV current to 0.01 A, accumulator
  selection, nominal speed to 0.1 mm/s);
* χ² = Σ (F_i − F̄_c)²/se_i² over the conditions measured more than once, F̄_c the
  inverse-variance mean of condition c, on Σ(k_c − 1) degrees of freedom. The repeats disagree
  when χ² is beyond chance (``FRICTION_REPEAT_P``) and their rms scatter about F̄_c exceeds
  ``FRICTION_REPEAT_N``;
* the change per minute is the least-squares slope of F_i − F̄_c on t_i − t̄_c (the strokes'
  mid times) over the conditions, its standard error the larger of the residuals' and the one
  the rows' own standard errors carry (two strokes leave no residual).

Where a direction's repeats disagree, every "ok" row of that direction loses its "ok" (a row
measured once moved with the others: its value depends on when it was measured), and so do the
static and dynamic friction of its summary; the rows of a direction that has no repeat to show
it lose it too (a load-cell zero drift, the commoner cause, moves both directions). A direction
whose own repeats agree keeps its rows.

Which cause: each direction's change is taken as s_d = z + k·F_d, z the drift of the load
cell's zero (the same newtons in both directions) and k a relative change of the friction (the
same fraction of each direction's friction F_d, signed, the mean of its repeated strokes). The
two directions' slopes give both: k = (s_C − s_R)/(F_C − F_R), z = s_C − k·F_C, their standard
errors from the slopes'. The friction part in newtons is k·F̄, F̄ = (F_C − F_R)/2 the mean
magnitude. One part is named the cause when the other is within ``FRICTION_MODE_SHARE`` of it
or within ``TREND_SE`` of its standard error of zero; where neither is beyond ``TREND_SE``, the
repeats scatter without a trend; otherwise the finding gives both and says the run does not
tell them apart. The split rests on that model (a friction change by the same
fraction both ways; the compression and rebound seals of one strut in one oil); a friction that
changes in one direction only reads as part zero drift, part friction change, and is then not
named.

What is not used, and why: a rest is no load-cell zero reference. A strut held still keeps the
friction it stopped with, anywhere in its stick band (up to the breakaway force either way,
fig. 4.11), so load cell − p_strut·A at rest is not zero and differs from rest to rest with the
motion before it; nor is its creep during a rest the zero's alone (the stuck seal's elastomer
relaxes under the held shear, the gas exchanges heat and the pressure moves). A run without a
repeated condition therefore cannot show a drift, and nothing is said of one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from rigctl.analysis.findings import Finding
from rigctl.analysis.fv import REPEAT_P, _per_stroke, repeat_condition

#: the friction repeats of a direction disagree when the χ² of their values about their
#: conditions' means is beyond chance at this level (the F–V repeats' ``fv.REPEAT_P``) ...
FRICTION_REPEAT_P = REPEAT_P
#: ... and they scatter by more than this [N] rms about those means: 1-3 % of the dynamic
#: friction of fig. 4.11 (30 and 80 N), a fifth of the largest standard error an "ok" friction
#: may have (``characteristics.MAX_FRICTION_SE_N``): a smaller scatter changes no conclusion
#: drawn from a friction value, however small the rows' own standard errors are
FRICTION_REPEAT_N = 1.0
#: a trend with time is stated when its slope is beyond this many of its standard errors (as
#: ``fv.repeat_scatter`` states one)
TREND_SE = 3.0
#: one part of the change (the load cell's zero drift, or the friction's relative change at
#: its mean magnitude) is named the cause when the other is at most this fraction of it: the
#: two directions' repeats are strokes apart in time, and a drift that is not linear changes
#: its rate between them (a warm-up with a 40 s time constant by 12 % over 5 s), which leaves a
#: part of the other kind of that order
FRICTION_MODE_SHARE = 0.25
#: the directions, in the order the findings name them
DIRECTIONS = ("compression", "rebound")
#: what the rows and the summary say when they lose their "ok" here begins with this
STATUS = "changing with time"


@dataclass(frozen=True)
class DirectionRepeats:
    """The repeats of one direction (``friction_repeats``)."""

    direction: str
    conditions: int  # measured more than once
    strokes: int  # of those conditions
    chi2: float
    dof: int
    p: float
    rms_N: float  # scatter about the conditions' means
    mean_N: float  # the mean friction of the repeated strokes (signed)
    slope_N_s: float  # change with time [N/s], NaN without
    slope_se_N_s: float
    t_first_s: float  # the repeats' first and last mid times
    t_last_s: float

    @property
    def disagree(self) -> bool:
        return self.p < FRICTION_REPEAT_P and self.rms_N > FRICTION_REPEAT_N

    def per_minute(self) -> str:
        if not math.isfinite(self.slope_N_s):
            return "no trend measurable"
        return f"{self.slope_N_s * 60:+.3g} ± {self.slope_se_N_s * 60:.2g} N/min"

    def words(self) -> str:
        return (
            f"{self.conditions} condition(s) measured more than once ({self.strokes} strokes, "
            f"{self.t_first_s:.0f}-{self.t_last_s:.0f} s), {self.rms_N:.2g} N rms about their "
            f"means (χ²/dof = {self.chi2 / self.dof:.3g}, p = {self.p:.2g})"
        )


def _strokes(table: pd.DataFrame, regions: pd.DataFrame) -> pd.DataFrame:
    """The usable rows of ``table`` as strokes with their condition (``_per_stroke``)."""
    status = table["status"].astype(str)
    value = table["friction_N"].to_numpy(dtype=float)
    se = table["friction_se_N"].to_numpy(dtype=float)
    use = ~status.str.startswith("too few samples").to_numpy() & np.isfinite(value) & (se > 0)
    rows = table[use]
    n = len(rows)
    idx = rows["region"].to_numpy(dtype=np.int64)
    known = (idx >= 0) & (idx < len(regions))

    def of_region(column: str, fallback: np.ndarray) -> np.ndarray:
        if column not in regions.columns:
            return fallback
        got = np.asarray(fallback, dtype=float).copy()
        got[known] = regions[column].to_numpy(dtype=float)[idx[known]]
        return np.where(np.isfinite(got), got, fallback)

    t0 = rows["t_start_s"].to_numpy(dtype=float)
    frame = pd.DataFrame(
        {
            "force_N": rows["friction_N"].to_numpy(dtype=float),
            "force_se_N": rows["friction_se_N"].to_numpy(dtype=float),
            "t_start_s": t0,
            "t_end_s": of_region("t_end_s", t0),
            "segment": of_region("segment", np.full(n, -1.0)),
            "direction": rows["direction"].astype(str).to_numpy(),
            "cvv_current_A": rows["cvv_current_A"].to_numpy(dtype=float),
            "accumulators": rows["accumulators"].astype(str).to_numpy(),
            "nominal_velocity_m_s": of_region("nominal_velocity_m_s", np.full(n, math.nan)),
            "velocity_m_s": rows["velocity_m_s"].to_numpy(dtype=float),
        }
    )
    return _per_stroke(frame) if n else frame


def direction_repeats(strokes: pd.DataFrame, direction: str) -> DirectionRepeats | None:
    """The repeats of ``direction`` among ``strokes`` (``_strokes``); None when no condition
    of it was measured more than once."""
    from scipy.special import chdtrc

    d = strokes[strokes["direction"] == direction]
    if not len(d):
        return None
    key = repeat_condition(d)
    chi2, dof, conditions, strokes_n = 0.0, 0, 0, 0
    resid: list[float] = []
    dt: list[float] = []
    var: list[float] = []
    times: list[float] = []
    values: list[float] = []
    for _, g in d.groupby(key):
        if len(g) < 2:
            continue
        f = g["force_N"].to_numpy(dtype=float)
        se = g["force_se_N"].to_numpy(dtype=float)
        w = 1.0 / se**2
        mean = float(np.sum(w * f) / np.sum(w))
        chi2 += float(np.sum(w * (f - mean) ** 2))
        dof += len(g) - 1
        conditions += 1
        strokes_n += len(g)
        t = 0.5 * (g["t_start_s"].to_numpy(dtype=float) + g["t_end_s"].to_numpy(dtype=float))
        resid += (f - f.mean()).tolist()
        dt += (t - t.mean()).tolist()
        var += (se**2).tolist()
        times += t.tolist()
        values += f.tolist()
    if not conditions:
        return None
    r, x, v = np.asarray(resid), np.asarray(dt), np.asarray(var)
    sxx = float(x @ x)
    slope = slope_se = math.nan
    if sxx > 0:
        slope = float(x @ r) / sxx
        # the rows' own errors carried through the slope; and, where the points leave residuals
        # (more than the conditions' means and the slope), their scatter about the line
        slope_se = math.sqrt(float(x**2 @ v)) / sxx
        free = r.size - conditions - 1
        if free > 0:
            left = r - slope * x
            slope_se = max(slope_se, math.sqrt(float(left @ left) / free / sxx))
    raw = np.asarray(resid)
    return DirectionRepeats(
        direction=direction,
        conditions=conditions,
        strokes=strokes_n,
        chi2=chi2,
        dof=dof,
        p=float(chdtrc(dof, chi2)),
        rms_N=math.sqrt(float(raw @ raw) / dof),
        mean_N=float(np.mean(values)),
        slope_N_s=slope,
        slope_se_N_s=slope_se,
        t_first_s=min(times),
        t_last_s=max(times),
    )


def _small(part: float, other: float, se: float) -> bool:
    """Whether ``part`` of a change is negligible beside ``other`` (``FRICTION_MODE_SHARE``) or
    within ``TREND_SE`` of its standard error of zero."""
    return abs(part) <= max(FRICTION_MODE_SHARE * abs(other), TREND_SE * se)


def cause_words(rep: dict[str, DirectionRepeats | None]) -> str:
    """Which cause the two directions' changes point to (module docstring)."""
    c_rep, r_rep = rep.get("compression"), rep.get("rebound")
    check = (
        " Check the load cell's zero (its amplifier's warm-up; a zero taken before the bench "
        "settled) and the oil temperature (seal friction changes with it)."
    )
    if c_rep is None or r_rep is None:
        only = c_rep.direction if c_rep is not None else "rebound"
        return (
            f"Only the {only} strokes were repeated, so the run does not tell a load-cell zero "
            "drift (which moves compression and rebound friction the same way) from a change "
            "of the friction itself (which moves them apart in magnitude)." + check
        )
    s_c, s_r = c_rep.slope_N_s, r_rep.slope_N_s
    f_c, f_r = c_rep.mean_N, r_rep.mean_N
    if not (math.isfinite(s_c) and math.isfinite(s_r)) or not f_c > 0 > f_r:
        return "The repeats give no trend with time in one direction." + check
    span = f_c - f_r
    k = (s_c - s_r) / span  # the friction's relative change [1/s]
    zero = s_c - k * f_c  # the load cell's zero drift [N/s]
    zero_se = math.hypot(c_rep.slope_se_N_s * f_r, r_rep.slope_se_N_s * f_c) / span
    level = 0.5 * span
    # the friction part in newtons at the mean magnitude: (s_C − s_R)/2
    fric, fric_se = k * level, 0.5 * math.hypot(c_rep.slope_se_N_s, r_rep.slope_se_N_s)
    parts = (
        f"a load-cell zero drift of {zero * 60:+.3g} ± {zero_se * 60:.2g} N/min and a friction "
        f"change of {k * 6000:+.3g} % ± {fric_se / level * 6000:.2g} % per minute of its "
        f"{level:.3g} N mean magnitude ({fric * 60:+.3g} N/min) fit the two directions"
    )
    if abs(zero) <= TREND_SE * zero_se and abs(fric) <= TREND_SE * fric_se:
        return (
            f"The repeats scatter without a trend with time ({parts}, neither beyond "
            f"{TREND_SE:g} standard errors): the friction changed back and forth, or the "
            "repeated strokes were not alike (another stroke range, where the friction "
            "depends on position)." + check
        )
    if _small(fric, zero, fric_se) and not _small(zero, fric, zero_se):
        return (
            f"The change is common to both directions ({parts}): the pattern of a load-cell "
            "zero drift (its amplifier warming up; the pressures do not move with it), not of "
            "the seal friction, which would move compression and rebound apart in magnitude. "
            "Check the load cell's zero, then the oil temperature."
        )
    if _small(zero, fric, zero_se) and not _small(fric, zero, fric_se):
        grows = "grows" if fric > 0 else "falls"
        return (
            f"The change moves the two directions apart in magnitude ({parts}: |friction| "
            f"{grows} in both): the pattern of the seal friction itself changing (with the "
            "oil's temperature as the strut warms, running-in), not of a load-cell zero drift, "
            "which would move both the same way. Check the oil temperature, then the load "
            "cell's zero."
        )
    return (
        f"Neither cause alone fits ({parts}): a load-cell zero drift and a friction change "
        "together, a change of one direction only, or a drift whose rate changed between the "
        "two directions' repeats; the run does not tell them apart." + check
    )


def friction_repeats(
    table: pd.DataFrame, summary: pd.DataFrame, regions: pd.DataFrame
) -> tuple[pd.DataFrame, pd.DataFrame, list[Finding]]:
    """The friction rows (``characteristics.friction_rows``, as judged so far) and the summary
    (``characteristics.friction_summary``) judged by their repeats (module docstring);
    ``regions``: the regions the rows' ``region`` numbers index (their segment, nominal speed
    and end time). Returns copies, and a warning where the repeats disagree (an info where
    they agree); nothing where no condition was measured twice."""
    out, summ = table.copy(), summary.copy()
    if not len(out) or "status" not in out.columns:
        return out, summ, []
    strokes = _strokes(out, regions)
    rep = {d: direction_repeats(strokes, d) for d in DIRECTIONS} if len(strokes) else {}
    found = [r for r in rep.values() if r is not None]
    if not found:
        return out, summ, []
    changed = [r for r in found if r.disagree]
    if not changed:
        return (
            out,
            summ,
            [
                Finding(
                    "info",
                    "friction",
                    "the friction repeats agree: "
                    + "; ".join(f"{r.direction}: {r.words()}" for r in found)
                    + f" (within chance, or within {FRICTION_REPEAT_N:g} N rms); a load-cell "
                    "zero drift or a friction change over that time would show there",
                )
            ],
        )
    evidence = "; ".join(f"the {r.direction} repeats {r.per_minute()}" for r in changed)
    reasons: dict[str, str] = {}
    for direction in DIRECTIONS:
        own = rep.get(direction)
        if own is not None and own.disagree:
            reasons[direction] = (
                f"{STATUS}: the {direction} friction repeats disagree ({own.words()}), "
                f"{own.per_minute()}; this value depends on when it was measured"
            )
        elif own is None:
            reasons[direction] = (
                f"{STATUS}: {evidence}; a load-cell zero drift moves {direction} friction the "
                f"same way, and no {direction} condition was measured twice to show whether "
                "it did"
            )
    status = out["status"].astype(object).to_numpy().copy()
    direction_of = out["direction"].astype(str).to_numpy()
    lost: dict[str, int] = {}
    for i, d in enumerate(direction_of):
        if d in reasons and status[i] == "ok":
            status[i] = reasons[d]
            lost[d] = lost.get(d, 0) + 1
    out["status"] = status
    summ = _demote_summary(summ, reasons)
    said = "; ".join(
        f"{r.direction}: {r.words()}, {r.per_minute()}"
        + (" (disagree)" if r.disagree else " (agree)")
        for r in found
    )
    took = ", ".join(f"{n} {d} row(s)" for d, n in lost.items()) or "no row that was 'ok'"
    return (
        out,
        summ,
        [
            Finding(
                "warning",
                "friction",
                "friction changed with time: the repeated strokes' friction (load cell − "
                f"p_strut·A) disagrees beyond its standard errors ({said}). "
                + cause_words(rep)
                + f" Not 'ok' now: {took} and the static and dynamic friction of "
                + " and ".join(reasons)
                + " (a value measured once moved with the others)",
            )
        ],
    )


def _demote_summary(summary: pd.DataFrame, reasons: dict[str, str]) -> pd.DataFrame:
    """The summary's static and dynamic values of the directions in ``reasons`` not "ok",
    its ``status`` put together again as ``friction_summary`` does."""
    if not len(summary) or not reasons:
        return summary
    rows: list[dict[Any, Any]] = summary.to_dict("records")
    for row in rows:
        why = reasons.get(str(row["direction"]))
        if why is None:
            continue
        touched = False
        for what in ("static", "dynamic"):
            if row[f"{what}_status"] == "ok":
                row[f"{what}_status"] = why
                touched = True
        if touched:
            row["status"] = "; ".join(
                f"{what}: {row[f'{what}_status']}"
                for what in ("static", "dynamic")
                if row[f"{what}_status"] != "ok"
            )
    return pd.DataFrame(rows, columns=summary.columns)

"""What the accuracy tests on independent runs share: the runs analysed once per session, the
accuracy bars of issue 9 and the rule that no result is "ok" that misses its bar.

A table's rows *claim* to be good when the table has a ``status`` column and the row's status
is ``"ok"``, and every row claims it when the table has no status at all (a value shown
without a status is presented as a measurement).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd

from tests.truth import runs
from tests.truth.bench import GeneratedRun

#: F–V within max(2 %, 20 N)
FV_REL, FV_ABS_N = 0.02, 20.0
#: friction within 10 N
FRICTION_N = 10.0
#: spring within 1 %
SPRING_REL = 0.01
#: blow-off (force and velocity) within 3 %
BLOWOFF_REL = 0.03

_ANALYSES: dict[str, Any] = {}


def analysed(name: str, tmp_path_factory: Any) -> tuple[GeneratedRun, Any]:
    """(run, analysis) of the named run of ``tests.truth.runs``, analysed once per session with
    ``rigctl.analysis.analyze_run`` on the MCAP file read back (no model: it is not the truth)."""
    from rigctl.analysis import AnalysisOptions, analyze_run

    run = runs.get(name, tmp_path_factory)
    if name not in _ANALYSES:
        _ANALYSES[name] = analyze_run(run.path, AnalysisOptions(model=False))
    return run, _ANALYSES[name]


def claims_ok(table: pd.DataFrame) -> np.ndarray:
    if "status" not in table.columns:
        return np.ones(len(table), dtype=bool)
    return (table["status"].astype(str).str.strip() == "ok").to_numpy()


def fv_bar(truth: float) -> float:
    return max(FV_REL * abs(truth), FV_ABS_N)


def kinds(run: GeneratedRun) -> tuple[str, ...]:
    """What counts as a measurement: the strokes, and without segment markers also the
    positioning moves (nothing in such a file tells a constant-velocity move from a stroke)."""
    return ("stroke",) if run.artefacts.segment_markers else ("stroke", "move")


def fv_misses(run: GeneratedRun, fv: pd.DataFrame) -> list[str]:
    """Every F–V row that is not a measurement or misses its bar, in words."""
    out = []
    for r in fv.itertuples(index=False):
        w = run.window_of(float(r.t_start_s), float(r.t_end_s), kinds=kinds(run))
        where = f"{r.t_start_s:.3f}-{r.t_end_s:.3f} s, {r.velocity_m_s * 1e3:+.1f} mm/s"
        if w is None:
            out.append(f"{where}: not inside a measuring stroke (kind {getattr(r, 'kind', '?')})")
            continue
        truth = float(run.strut.damping_force(float(r.velocity_m_s), w.current_A))
        err = float(r.force_N) - truth
        if not abs(err) <= fv_bar(truth):
            out.append(f"{where} at {w.current_A:g} A: {r.force_N:.1f} N, truth {truth:.1f} N")
    return out


def friction_misses(run: GeneratedRun, friction: pd.DataFrame) -> list[str]:
    out = []
    for r in friction.itertuples(index=False):
        t0 = float(r.t_start_s)
        w = run.window_of(t0, t0, kinds=kinds(run))
        if w is None:
            out.append(f"region at {t0:.3f} s: not inside a measuring stroke")
            continue
        truth = float(run.strut.friction(float(r.velocity_m_s)))
        if not abs(float(r.friction_N) - truth) <= FRICTION_N:
            out.append(
                f"region at {t0:.3f} s, {r.velocity_m_s * 1e3:+.1f} mm/s: "
                f"{r.friction_N:.1f} N, truth {truth:.1f} N"
            )
    return out


def friction_summary_misses(run: GeneratedRun, summary: pd.DataFrame) -> list[str]:
    out = []
    for r in summary.itertuples(index=False):
        d = str(r.direction)
        for what, value, truth in (
            ("static", float(r.static_N), run.strut.friction_static(d)),
            ("dynamic", float(r.dynamic_N), run.strut.friction_dynamic(d)),
        ):
            if not abs(value - truth) <= FRICTION_N:
                out.append(f"{d} {what}: {value:.1f} N, truth {truth:.1f} N")
    return out


def nearest_current(run: GeneratedRun, current: float) -> float | None:
    currents = sorted({w.current_A for w in run.windows()})
    if not currents or not math.isfinite(current):
        return None
    best = min(currents, key=lambda c: abs(c - current))
    return best if abs(best - current) < 0.05 else None


def blowoff_misses(run: GeneratedRun, blowoff: pd.DataFrame) -> list[str]:
    out = []
    for r in blowoff.itertuples(index=False):
        d = str(r.direction)
        cur = nearest_current(run, float(r.cvv_current_A))
        label = f"{d} {r.cvv_current_A:g} A"
        if cur is None:
            out.append(f"{label}: no such commanded current")
            continue
        fk, vk = run.strut.knee(d, cur)
        f, v = float(r.blowoff_force_N), float(r.blowoff_velocity_m_s)
        if not (abs(f - fk) <= BLOWOFF_REL * abs(fk) and abs(v - vk) <= BLOWOFF_REL * abs(vk)):
            out.append(f"{label}: {f:.0f} N at {v:.4f} m/s, truth {fk:.0f} N at {vk:.4f} m/s")
    return out


def spring_misses(run: GeneratedRun, spring: pd.DataFrame) -> list[str]:
    out = []
    for r in spring.itertuples(index=False):
        sel = str(r.accumulators)
        x, f = float(r.displacement_m), float(r.spring_force_N)
        if sel == "none":
            continue
        truth = float(run.strut.spring_force(x, sel))
        if not abs(f - truth) <= SPRING_REL * abs(truth):
            out.append(f"accumulator {sel} at {x * 1e3:+.1f} mm: {f:.0f} N, truth {truth:.0f} N")
    return out

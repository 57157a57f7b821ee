"""Friction that changes with time, on runs of the independent truth strut (``tests/truth``).

The runs (``runs.py``) stroke the flat-friction strut (``runs.FLAT_FRICTION``: 48 N
compression, 72 N rebound at every speed) through the friction plan with its fast strokes
twice (``plan.friction_plan(repeats=2)``, 0.05-0.35 m/s each way, about 3.7 s apart):

* ``friction-2k-repeats``: nothing drifts; the repeats agree;
* ``friction-2k-repeats-zero-drift``: the load cell's zero rises by ``runs.LOAD_CELL_DRIFT_N_S``
  (1 N/s = 60 N/min, ``Artefacts.load_cell_zero_drift_N_s``), the pressures do not: every
  friction row is off by the zero at its time, in both directions the same way;
* ``friction-2k-repeats-friction-drift``: the seal friction grows by
  ``runs.FRICTION_DRIFT_PER_S`` (2 %/s of its level, ``Artefacts.friction_drift_per_s``): both
  directions' magnitudes grow, 0.96 N/s in compression and 1.44 N/s in rebound.

The truth of a row is the bench's friction at the middle of its region (for the friction
that changes, the friction at that time: such a row is right at its time, but holds no value of
the strut at its speed, and says so).

Before the repeats were compared, every row of the two drifting runs was "ok", the zero-drift
run's 0.8-15.4 N (4-91 SE) off, its dynamic friction 57.90 ± 1.44 "ok" (truth 48) and
−61.28 ± 1.46 "ok" (truth −72), and nothing warned.
"""

from __future__ import annotations

import re

import numpy as np
import pandas as pd
import pytest

from rigctl.analysis.friction_drift import STATUS, friction_repeats
from tests.analysis import _independent as T
from tests.truth import runs
from tests.truth.bench import GeneratedRun

DRIFTING = ["friction-2k-repeats-zero-drift", "friction-2k-repeats-friction-drift"]
#: an "ok" row misses when it is further than this many of its SE from the truth ...
OK_SE = 4.0
#: ... and further than this [N]
OK_N = 0.5


def _truth(run: GeneratedRun, an, table: pd.DataFrame) -> np.ndarray:
    """The true friction of each row at the middle of its region [N]."""
    regions = an.regions
    idx = table["region"].to_numpy(dtype=int)
    t = 0.5 * (
        regions["t_start_s"].to_numpy(dtype=float)[idx]
        + regions["t_end_s"].to_numpy(dtype=float)[idx]
    )
    v = table["velocity_m_s"].to_numpy(dtype=float)
    level = np.asarray(run.strut.friction(v))
    return level * (1.0 + run.artefacts.friction_drift_per_s * t)


def _drift_finding(an) -> str:
    said = [f.message for f in an.findings if f.topic == "friction" and STATUS in f.message]
    said += [
        f.message
        for f in an.findings
        if f.topic == "friction" and f.message.startswith("friction changed with time")
    ]
    assert said, [f.message for f in an.findings if f.topic == "friction"]
    return said[-1]


@pytest.mark.parametrize("name", DRIFTING)
def test_no_friction_row_is_ok_that_the_drift_moves_off_its_se(tmp_path_factory, name):
    run, an = T.analysed(name, tmp_path_factory)
    table = an.friction
    assert len(table) >= 16
    ok = T.claims_ok(table)
    err = table["friction_N"].to_numpy(dtype=float) - _truth(run, an, table)
    se = table["friction_se_N"].to_numpy(dtype=float)
    misses = [
        f"{v * 1e3:+.0f} mm/s at {t:.1f} s: {e:+.2f} N ({e / s:+.1f} SE), ok"
        for v, t, e, s, o in zip(
            table["velocity_m_s"], table["t_start_s"], err, se, ok, strict=True
        )
        if o and abs(e) > OK_SE * s and abs(e) > OK_N
    ]
    assert not misses, misses
    if run.artefacts.load_cell_zero_drift_N_s:
        # the premise: the zero's drift moves most rows far beyond their SE
        assert np.mean(np.abs(err) > 8 * se) > 0.5
    else:
        # a friction that changes is measured right at each row's time, but the row is not
        # the strut's friction at its speed: which value it holds depends on when it was
        # measured, and the rows say so
        assert table["status"].astype(str).str.startswith(STATUS).all()
    # and the summary's static and dynamic friction lose their "ok" with them
    summary = an.friction_summary
    for what in ("static", "dynamic"):
        for status in summary[f"{what}_status"].astype(str):
            assert status != "ok"
    assert summary["dynamic_status"].astype(str).str.startswith(STATUS).all()


def _per_minute(text: str, label: str) -> tuple[float, float]:
    m = re.search(label + r" of ([+-][\d.]+(?:e[+-]?\d+)?) ± ([\d.]+(?:e[+-]?\d+)?) N/min", text)
    assert m, text
    return float(m.group(1)), float(m.group(2))


def test_a_load_cell_zero_drift_is_named_with_its_rate(tmp_path_factory):
    """The finding gives the zero's drift per minute within 10 % and 3 SE of the truth, and
    names the load cell: the change is common to both directions."""
    _, an = T.analysed("friction-2k-repeats-zero-drift", tmp_path_factory)
    text = _drift_finding(an)
    rate, se = _per_minute(text, "a load-cell zero drift")
    truth = runs.LOAD_CELL_DRIFT_N_S * 60.0
    assert rate == pytest.approx(truth, rel=0.1)
    assert abs(rate - truth) < 3 * se + 1.0
    assert "common to both directions" in text
    assert "apart in magnitude (" not in text


def test_a_friction_change_is_told_from_a_zero_drift(tmp_path_factory):
    """A friction that grows by the same fraction both ways moves compression and rebound
    apart in magnitude: the finding says so, with the friction part (the mean of the two
    directions' slopes in magnitude, 2 %/s of (48 + 72)/2 N = 72 N/min) within 10 %."""
    _, an = T.analysed("friction-2k-repeats-friction-drift", tmp_path_factory)
    text = _drift_finding(an)
    assert "apart in magnitude" in text and "grows in both" in text
    m = re.search(r"mean magnitude \(([+-][\d.]+) N/min\)", text)
    assert m, text
    strut = runs.FLAT_FRICTION
    level = 0.5 * (strut.friction_compression.coulomb_N + strut.friction_rebound.coulomb_N)
    assert float(m.group(1)) == pytest.approx(runs.FRICTION_DRIFT_PER_S * level * 60.0, rel=0.1)
    zero, zero_se = _per_minute(text, "a load-cell zero drift")
    assert abs(zero) < max(3 * zero_se, 6.0)


def test_repeats_that_agree_keep_every_row_ok(tmp_path_factory):
    """No drift: the repeats agree, the rows and the summary keep their "ok" (each of them
    within its bar of the truth), and an info says the repeats agree."""
    run, an = T.analysed("friction-2k-repeats", tmp_path_factory)
    table = an.friction
    assert T.claims_ok(table).all(), table["status"].tolist()
    err = table["friction_N"].to_numpy(dtype=float) - _truth(run, an, table)
    assert (np.abs(err) < np.maximum(OK_SE * table["friction_se_N"], OK_N)).all()
    assert (an.friction_summary["status"].astype(str) == "ok").all()
    friction_said = [f for f in an.findings if f.topic == "friction"]
    assert any(f.message.startswith("the friction repeats agree") for f in friction_said)
    assert not any(f.severity == "warning" for f in friction_said)


def test_a_run_without_repeats_says_nothing_of_a_drift(tmp_path_factory):
    """The friction plan strokes each speed once: no repeat, nothing said of a change with
    time, no row's status touched."""
    _, an = T.analysed("friction-2k", tmp_path_factory)
    for f in an.findings:
        assert "repeats agree" not in f.message or f.topic != "friction"
        assert "changed with time" not in f.message
    assert not an.friction["status"].astype(str).str.startswith(STATUS).any()


def _rows(values: list[tuple[str, float, float, int]]) -> tuple[pd.DataFrame, pd.DataFrame]:
    """A friction table and its regions: (direction, speed [m/s], friction [N], time [s]) per
    row, each its own stroke (segment), 0.5 s long, SE 0.1 N."""
    rows, regions = [], []
    for i, (direction, speed, value, t) in enumerate(values):
        sign = 1.0 if direction == "compression" else -1.0
        rows.append(
            {
                "direction": direction,
                "velocity_m_s": sign * speed,
                "friction_N": value,
                "friction_se_N": 0.1,
                "cvv_current_A": 1.0,
                "accumulators": "1",
                "region": i,
                "t_start_s": float(t),
                "status": "ok",
            }
        )
        regions.append(
            {
                "t_start_s": float(t),
                "t_end_s": t + 0.5,
                "segment": i,
                "nominal_velocity_m_s": sign * speed,
            }
        )
    return pd.DataFrame(rows), pd.DataFrame(regions)


def _summary() -> pd.DataFrame:
    return pd.DataFrame(
        [
            {"direction": d, "static_status": "ok", "dynamic_status": "ok", "status": "ok"}
            for d in ("compression", "rebound")
        ]
    )


def test_only_one_direction_repeated_takes_the_ok_from_both():
    """Compression repeated, 40 → 46 N in 60 s (+6 N/min); rebound measured once: the
    rebound row loses its "ok" too (a zero drift would move it), and the finding says the run
    cannot tell the causes apart."""
    table, regions = _rows(
        [
            ("compression", 0.1, 40.0, 0),
            ("rebound", 0.1, -60.0, 30),
            ("compression", 0.1, 46.0, 60),
        ]
    )
    out, summary, said = friction_repeats(table, _summary(), regions)
    assert out["status"].astype(str).str.startswith(STATUS).all()
    assert "no rebound condition was measured twice" in out["status"].iloc[1]
    assert (summary["dynamic_status"].astype(str).str.startswith(STATUS)).all()
    assert len(said) == 1 and said[0].severity == "warning"
    # 6 N in 60 s; the SE of a two-point slope: √2 · 0.1 N / 60 s = 0.14 N/min
    assert "+6 ± 0.14 N/min" in said[0].message
    assert "Only the compression strokes were repeated" in said[0].message


def test_a_direction_whose_repeats_agree_keeps_its_ok():
    """Compression repeats change by 6 N, rebound repeats agree: only compression loses its
    "ok"; the split names neither cause alone (one direction changed)."""
    table, regions = _rows(
        [
            ("compression", 0.1, 40.0, 0),
            ("rebound", 0.1, -60.0, 1),
            ("compression", 0.1, 46.0, 60),
            ("rebound", 0.1, -60.05, 61),
        ]
    )
    out, summary, said = friction_repeats(table, _summary(), regions)
    status = out["status"].astype(str)
    assert status[out["direction"] == "compression"].str.startswith(STATUS).all()
    assert (status[out["direction"] == "rebound"] == "ok").all()
    assert summary.set_index("direction").loc["rebound", "status"] == "ok"
    assert "Neither cause alone fits" in said[0].message

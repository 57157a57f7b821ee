"""Spring rates per direction (``headline.spring_rates``) on spring tables written here from
curves with known slopes, and the spring bins' "too few samples" saying why.

The tables are what ``characteristics.spring_table`` writes (2 mm bins, one row per bin,
selection, direction and stroke speed); the forces are quadratics in x with a slope at x = 0
chosen per direction, so each direction's true rate is that slope."""

from __future__ import annotations

import re

import numpy as np
import pandas as pd
import pytest

from rigctl.analysis import characteristics as C
from rigctl.analysis.conditioning import kinematics
from rigctl.analysis.fv import MIN_EFFECTIVE_SAMPLES
from rigctl.analysis.headline import (
    SPRING_RATE_COLUMNS,
    SPRING_RATE_HALF_SPAN_M,
    spring_rate_findings,
    spring_rates,
    spring_rows,
)
from rigctl.analysis.pipeline import valve_open_states
from rigctl.analysis.regions import find_regions, match_segments
from tests.analysis import _synth as S

#: the bins of the synthetic tables: -20 … +20 mm in 2 mm steps [m]
BINS_M = np.arange(-0.020, 0.0201, 0.002)
#: samples a bin averages, and the bins' own noise [N] (a spring bin's standard error)
BIN_SAMPLES = 400
BIN_NOISE_N = 0.5
#: the bins within the fit's window of x = 0
WINDOW_BINS = int((np.abs(BINS_M) <= SPRING_RATE_HALF_SPAN_M).sum())


def _branch(direction: str, rate_N_mm: float, offset_N: float, rng, x=BINS_M) -> pd.DataFrame:
    """One direction's bins of F = 5 kN + offset + k·x + 2e5 N/m²·x² (k in N/mm)."""
    force = 5000.0 + offset_N + rate_N_mm * 1e3 * x + 2e5 * x**2
    force = force + rng.normal(0.0, BIN_NOISE_N, x.size)
    return pd.DataFrame(
        {
            "accumulators": "1",
            "direction": direction,
            "displacement_m": x,
            "n_samples": BIN_SAMPLES,
            "spring_force_N": force,
            "loadcell_force_N": force,
            "status": "ok",
            "speed_m_s": 0.01,
        }
    )


def _table(k_c: float, k_r: float, seed: int = 3) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    # the branches apart by 150 N (friction, hysteresis): an offset is not a slope
    return pd.concat(
        [_branch("compression", k_c, 75.0, rng), _branch("rebound", k_r, -75.0, rng)],
        ignore_index=True,
    )


def test_each_direction_has_its_own_rate_and_the_difference_is_stated():
    k_c, k_r = 30.0, 24.0
    rates = spring_rates(_table(k_c, k_r))
    assert list(rates.columns) == SPRING_RATE_COLUMNS
    by = rates.set_index("direction")
    assert sorted(by.index) == ["compression", "rebound"]
    for direction, truth in (("compression", k_c), ("rebound", k_r)):
        r = by.loc[direction]
        assert r.at_displacement_m == 0.0 and r.n_bins == WINDOW_BINS
        assert r.n_samples == WINDOW_BINS * BIN_SAMPLES
        # 0.5 N of noise on 2 mm bins: the cubic's slope to about 0.1 N/mm
        assert 0 < r.rate_u_N_mm < 0.005 * truth, r
        # the stated ± holds the slope the curve was written with
        assert abs(r.rate_N_mm - truth) <= 3 * r.rate_u_N_mm, r
        assert r.status == "ok"
    said = [f for f in spring_rate_findings(rates) if "differs from the rebound" in f.message]
    assert len(said) == 1 and said[0].severity == "warning", said
    m = re.search(r"by ([+-][\d.]+) ± ([\d.]+) N/mm", said[0].message)
    assert m is not None, said[0].message
    d, u = float(m.group(1)), float(m.group(2))
    assert abs(d - (k_c - k_r)) <= 3 * u
    # the table a person reads says which direction each rate is
    rows = spring_rows(rates)
    assert list(rows["dir."]) == ["C", "R"]
    # ... and what each rests on: strokes ("–": the bins were not fitted stroke by stroke
    # here), bins, samples
    assert (
        list(rows["n (strokes / bins / samples)"])
        == [f"– / {WINDOW_BINS} / {WINDOW_BINS * BIN_SAMPLES}"] * 2
    )


def test_equal_slopes_and_offset_branches_give_no_difference_finding():
    """Compression and rebound 150 N apart with one slope: two rates that agree, and no
    finding of a difference (an offset is friction, not a spring rate)."""
    rates = spring_rates(_table(27.0, 27.0))
    assert (rates["status"] == "ok").all()
    for r in rates.itertuples():
        assert abs(r.rate_N_mm - 27.0) <= 3 * r.rate_u_N_mm, r
    assert not [f for f in spring_rate_findings(rates) if "differs" in f.message]


def test_a_direction_without_ok_bins_says_why_and_the_other_is_not_moved():
    table = _table(30.0, 24.0)
    comp = (table["direction"] == "compression").to_numpy()
    table.loc[comp, "status"] = "too few samples (2.0 effective of 400 < 10: crossed by 2 strokes)"
    rates = spring_rates(table).set_index("direction")
    c, r = rates.loc["compression"], rates.loc["rebound"]
    assert np.isnan(c.rate_N_mm) and c.n_bins == 0
    assert c.status.startswith(f"no ok bin: {BINS_M.size} 'too few samples'"), c.status
    assert "crossed by 2 strokes" in c.status
    assert abs(r.rate_N_mm - 24.0) <= 3 * r.rate_u_N_mm and r.status == "ok"


def test_a_rate_off_the_charge_position_is_not_ok_and_says_where_its_bins_are():
    rng = np.random.default_rng(5)
    x = np.arange(-0.040, -0.0099, 0.002)  # rebound ok bins only from -40 to -10 mm
    table = pd.concat(
        [_branch("compression", 30.0, 75.0, rng), _branch("rebound", 24.0, -75.0, rng, x)],
        ignore_index=True,
    )
    rates = spring_rates(table).set_index("direction")
    r = rates.loc["rebound"]
    assert r.status == "charge position outside the ok bins (-40 to -10 mm): rate at their median"
    assert r.at_displacement_m == pytest.approx(-0.025)
    # the slope of the written curve there: k + 2·2e5·x
    assert abs(r.rate_N_mm - (24.0 + 4e5 * -0.025 * 1e-3)) <= 3 * r.rate_u_N_mm
    # two rates at different displacements are not differenced
    assert not [f for f in spring_rate_findings(rates.reset_index()) if "differs" in f.message]


@pytest.fixture(scope="module")
def two_strokes_offset():
    """Two slow cycles at 10 mm/s, the accumulator transducer reading 0.1 MPa high on the first
    and 0.1 MPa low on the second (a charge that changes from stroke to stroke): in every bin
    the residuals are two blocks of one offset each."""
    samples, segments = S.make_run([0.01, 0.01], stroke=0.04)
    samples = valve_open_states(samples, {})[0]
    kin = kinematics(samples, S.RATE_HZ, 50.0)
    regions, _ = match_segments(find_regions(samples, kin), segments)
    slow = C.spring_regions(regions)
    p = samples["p_acc2_oil"].to_numpy().copy()
    for i, r in enumerate(slow.itertuples()):
        p[int(r.start) : int(r.stop)] += 100e3 if i < 2 else -100e3
    return samples.assign(p_acc2_oil=p), regions, slow


def test_a_bin_of_few_strokes_with_offsets_says_why_it_has_too_few_samples(two_strokes_offset):
    samples, regions, slow = two_strokes_offset
    assert len(slow) == 4  # two each way
    table, _ = C.spring_table(samples, regions, S.AREA_M2)
    inner = table[np.abs(table["displacement_m"]) < 0.012]
    assert len(inner) > 10
    for r in inner.itertuples():
        # two strokes each way cross every inner bin; their residuals are the two offsets
        assert r.status.startswith("too few samples ("), r.status
        assert "autocorrelated" in r.status and "crossed by 2 strokes" in r.status, r.status
        assert r.n_effective < MIN_EFFECTIVE_SAMPLES


def test_trends_follow_each_directions_rate_as_its_own_series():
    """Five runs' spring rates, compression 30 and rebound 24 N/mm: two series of a rig (one
    per direction), each with its own runs' values, never one series mixing the two."""
    from rigctl.analysis.trends import points

    rows = []
    for i in range(5):
        for direction, rate in (("compression", 30.0), ("rebound", 24.0)):
            rows.append(
                {
                    "characteristic": "spring_rate",
                    "rig": "bench",
                    "run_id": f"r{i}",
                    "file": f"r{i}.mcap",
                    "procedure": "spring",
                    "started_utc": f"2026-12-0{i + 1}T10:00:00Z",
                    "accumulators": "1",
                    "direction": direction,
                    "speed_m_s": 0.02,
                    "rate_N_mm": rate + 0.01 * i,
                    "rate_u_N_mm": 0.05,
                    "n_samples": 4000,
                    "status": "ok",
                }
            )
    pts = points(pd.DataFrame(rows))
    series = pts.groupby("series")["value"]
    assert sorted(series.groups) == [
        "spring rate: accumulators 1, 0.02 m/s, compression",
        "spring rate: accumulators 1, 0.02 m/s, rebound",
    ]
    assert series.mean().round(2).tolist() == [30.02, 24.02]


def _strokes(direction: str, rates_N_mm: list[float], first: int, rng) -> pd.DataFrame:
    """Per-stroke bins (``characteristics.spring_strokes``' columns) of one direction: stroke k
    a quadratic with slope ``rates_N_mm[k]`` at x = 0 and its own offset, 0.5 N of bin noise."""
    rows = []
    for k, rate in enumerate(rates_N_mm):
        force = 5000.0 + 40.0 * k + rate * 1e3 * BINS_M + 2e5 * BINS_M**2
        rows.append(
            pd.DataFrame(
                {
                    "accumulators": "1",
                    "direction": direction,
                    "speed_m_s": 0.01,
                    "stroke": first + k,
                    "displacement_m": BINS_M,
                    "spring_force_N": force + rng.normal(0.0, BIN_NOISE_N, BINS_M.size),
                    "spring_force_se_N": BIN_NOISE_N,
                    "n_used": BIN_SAMPLES,
                    "n_effective": BIN_SAMPLES,
                    "force_source": "pressure",
                }
            )
        )
    return pd.concat(rows, ignore_index=True)[C.SPRING_STROKE_COLUMNS]


def test_two_strokes_that_happen_to_agree_take_the_scatter_the_other_directions_show():
    """Compression's two strokes differ by 1 N/mm (a slope that changes from stroke to stroke
    by far more than the bins' noise explains); rebound's two agree to a fraction of that. The
    stroke-to-stroke scatter is the measurement's, not one direction's: rebound's ± is at
    least compression's excess scatter applied to its own errors, not its internal error
    alone, and compression's ± covers its own strokes' spread."""
    rng = np.random.default_rng(11)
    strokes = pd.concat(
        [
            _strokes("compression", [30.0, 31.0], 0, rng),
            _strokes("rebound", [25.0, 25.02], 2, rng),
        ],
        ignore_index=True,
    )
    rates = spring_rates(_table(30.5, 25.01), strokes=strokes).set_index("direction")
    c, r = rates.loc["compression"], rates.loc["rebound"]
    assert int(c.n_strokes) == 2 and int(r.n_strokes) == 2
    shown = spring_rows(rates.reset_index())["n (strokes / bins / samples)"]
    assert all(text.startswith("2 / ") for text in shown), list(shown)
    # the mean of its strokes within its ±, about their spread over √2 (0.71/√2 = 0.5 N/mm)
    assert abs(c.rate_N_mm - 30.5) <= c.rate_u_N_mm and c.rate_u_N_mm >= 0.45
    # rebound alone: an internal error of a few 0.01 N/mm; with the pooled scatter, the excess
    # of compression's (about 1 N/mm against 0.02) lifts it several times
    alone = spring_rates(_table(30.5, 25.01), strokes=strokes[strokes.direction == "rebound"])
    u_alone = float(alone.set_index("direction").loc["rebound", "rate_u_N_mm"])
    assert r.rate_u_N_mm > 3 * u_alone, (r.rate_u_N_mm, u_alone)
    assert abs(r.rate_N_mm - 25.01) <= r.rate_u_N_mm


def test_a_rate_on_bins_a_run_check_took_the_ok_from_does_not_read_ok():
    """A force scale off (a piston area from another strut) takes "ok" from every spring bin;
    the rate fitted through them leads with that reason and says what the fit alone gives,
    never a bare "(ok)" at the end that reads as if the rate were ok."""
    rng = np.random.default_rng(5)
    strokes = pd.concat(
        [_strokes("compression", [30.0, 30.1], 0, rng), _strokes("rebound", [24.0, 24.1], 2, rng)],
        ignore_index=True,
    )
    table = _table(30.05, 24.05)
    reason = "force scales disagree (load cell vs p_strut·A)"
    table["status"] = reason
    rates = spring_rates(table, strokes=strokes)
    assert len(rates) == 2
    for status in rates["status"]:
        assert status.startswith(reason + "; the fit alone: "), status
        assert not status.endswith("(ok)"), status

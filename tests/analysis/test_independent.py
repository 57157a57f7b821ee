"""Accuracy of ``rigctl.analysis`` on runs of the independent truth strut (``tests/truth``): an
analytic strut that is not the reference model, on a bench with its own filters, a measured
CVV current, spikes, gaps, aborts, moves and holds, and missing metadata.

The bars are issue 9's: F–V within max(2 %, 20 N), friction within 10 N, spring within 1 %,
blow-off within 3 %; and no result is "ok" that misses its bar.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from rigctl.errors import AnalysisError
from tests.analysis import _independent as T

DAMPING = ["damping-1k", "damping-2k", "damping-5k"]
ALL = [
    *DAMPING,
    "damping-2k-no-markers",
    "damping-2k-spikes-gaps",
    "damping-2k-no-calibration",
    "abort-runaway",
    "abort-hold",
    "friction-2k",
    "friction-2k-spikes",
    "spring-2k",
]


# --- F–V --------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "name",
    [
        "damping-1k",
        "damping-2k",
        "damping-5k",
        "damping-2k-no-markers",
        "damping-2k-spikes-gaps",
        "abort-hold",
    ],
)
def test_fv_points_of_measuring_strokes_are_within_max_2pct_20N(tmp_path_factory, name):
    run, an = T.analysed(name, tmp_path_factory)
    fv = an.fv[T.claims_ok(an.fv)]
    inside = [i for i, r in enumerate(fv.itertuples()) if run.window_of(r.t_start_s, r.t_end_s)]
    assert inside, "no F–V point inside a measuring stroke"
    misses = T.fv_misses(run, fv.iloc[inside])
    assert not misses, misses


@pytest.mark.parametrize(
    "name",
    [*DAMPING, "damping-2k-no-markers", "damping-2k-spikes-gaps"],
)
def test_every_measuring_stroke_gives_one_fv_point(tmp_path_factory, name):
    """Each stroke's constant-velocity part is one region, one F–V point (a gap may cost the
    stroke it falls into, nothing else)."""
    run, an = T.analysed(name, tmp_path_factory)
    fv = an.fv[T.claims_ok(an.fv)]
    hit: dict[int, int] = {}
    for r in fv.itertuples():
        w = run.window_of(r.t_start_s, r.t_end_s)
        if w is not None:
            hit[w.segment] = hit.get(w.segment, 0) + 1
    gapped = {
        w.segment
        for w in run.windows()
        for t, n in run.gaps
        if w.t_start_s - 0.05 <= t <= w.t_end_s + n / run.rate_hz
    }
    wanted = {w.segment for w in run.windows()} - gapped
    assert set(hit) >= wanted, f"strokes without a point: {sorted(wanted - set(hit))}"
    assert all(n == 1 for n in hit.values()), {k: n for k, n in hit.items() if n > 1}


@pytest.mark.parametrize(
    "name",
    ["damping-2k", "abort-runaway", "abort-hold"],
)
def test_regions_come_only_from_strokes_under_control(tmp_path_factory, name):
    """No F–V point or friction region from a positioning move, a hold, or the motion after
    an abort. (Without segment markers a move cannot be told from a stroke: not asked.)"""
    run, an = T.analysed(name, tmp_path_factory)
    outside = [
        f"{r.t_start_s:.3f}-{r.t_end_s:.3f} s {r.velocity_m_s * 1e3:+.0f} mm/s"
        for r in an.fv.itertuples()
        if run.window_of(r.t_start_s, r.t_end_s) is None
    ]
    outside += [
        f"friction region at {r.t_start_s:.3f} s"
        for r in an.friction.itertuples()
        if run.window_of(r.t_start_s, r.t_start_s) is None
    ]
    assert not outside, outside
    assert len(an.fv) > 0, "no F–V point at all"
    if run.abort_s is not None:
        assert (an.fv["t_end_s"] <= run.abort_s).all()


# --- blow-off ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "name",
    ["damping-1k", "damping-2k", "damping-2k-no-markers", "damping-5k"],
)
def test_blowoff_knee_within_3pct_per_current_and_direction(tmp_path_factory, name):
    run, an = T.analysed(name, tmp_path_factory)
    table = an.blowoff
    ok = table[T.claims_ok(table)]
    misses = T.blowoff_misses(run, ok)
    assert not misses, misses
    found = {(str(r.direction), T.nearest_current(run, r.cvv_current_A)) for r in ok.itertuples()}
    wanted = {(d, c) for d, c, _ in run.conditions()}
    assert found >= wanted, f"no ok knee for {sorted(wanted - found)}"


# --- friction ---------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["damping-1k", "damping-2k", "damping-2k-spikes-gaps"])
def test_friction_of_each_stroke_within_10N(tmp_path_factory, name):
    """Load cell minus strut pressure × area per region, against F_f(v): the channels' own
    filter delays (from the calibration record) must be compensated to get there."""
    run, an = T.analysed(name, tmp_path_factory)
    table = an.friction[T.claims_ok(an.friction)]
    inside = [
        i for i, r in enumerate(table.itertuples()) if run.window_of(r.t_start_s, r.t_start_s)
    ]
    assert inside, "no friction value inside a measuring stroke"
    misses = T.friction_misses(run, table.iloc[inside])
    assert not misses, misses


@pytest.mark.parametrize(
    "name",
    ["friction-2k", "friction-2k-spikes"],
)
def test_friction_within_10N(tmp_path_factory, name):
    """Per region against F_f(v), and the breakaway (static) and Coulomb (dynamic) values per
    direction, both claimed ok."""
    run, an = T.analysed(name, tmp_path_factory)
    misses = T.friction_misses(run, an.friction[T.claims_ok(an.friction)])
    summary = an.friction_summary
    misses += T.friction_summary_misses(run, summary)
    assert not misses, misses
    assert T.claims_ok(summary).all(), summary[["direction", "status"]].to_dict("records")
    assert set(summary["direction"]) == {"compression", "rebound"}


# --- spring -----------------------------------------------------------------------------------


def test_spring_within_1pct_for_every_selection(tmp_path_factory):
    run, an = T.analysed("spring-2k", tmp_path_factory)
    spring = an.spring[T.claims_ok(an.spring)]
    misses = T.spring_misses(run, spring)
    assert not misses, misses
    for sel, length in {"1": 0.02, "2": 0.012, "both": 0.02}.items():
        x = spring.loc[spring["accumulators"] == sel, "displacement_m"].to_numpy()
        # the curve covers most of the stroke in 2 mm bins
        assert x.size and np.ptp(x) > 1.5 * length, (sel, x)


#: a spring rate within 2 of its standard uncertainties of the truth and this fraction of it
#: besides: the pressure filter's lag (2.1 ms) against the displacement's moves each branch's
#: slope by curvature · speed · lag (0.05 % at 18 mm/s), and the cubic over ±10 mm of 2 mm bins
#: follows a polytropic curve, which is not a cubic, to about 0.1 %
SPRING_RATE_TOL_REL = 0.005


def test_spring_rate_per_direction_is_the_polytropic_slope(tmp_path_factory):
    """Each selection's rate in each direction against the truth strut's polytropic gas,
    p = p0·(V0/(V0 − A·x))^n: dF/dx at x = 0 is n·p0·A²/V0 (p0 absolute), the same in both
    directions (no heat exchange, no hysteresis), and no difference between them is said."""
    run, an = T.analysed("spring-2k", tmp_path_factory)
    s = run.strut
    p0 = s.charge_pressure_Pa + s.atmospheric_Pa
    rates = an.headline.spring
    assert len(rates) == 6, rates  # three selections, two directions
    for r in rates.itertuples():
        truth = s.polytropic_n * p0 * s.area_m2**2 / s.volumes(r.accumulators) * 1e-3
        assert r.status == "ok" and r.at_displacement_m == 0.0, r
        assert abs(r.rate_N_mm - truth) <= 2 * r.rate_u_N_mm + SPRING_RATE_TOL_REL * truth, (
            r,
            truth,
        )
    assert not [f for f in an.findings if "differs from the rebound rate" in f.message]


def test_without_accumulator_pressures_the_rate_is_the_load_cells_stroke_by_stroke(
    tmp_path_factory,
):
    """The same strokes on a bench with no accumulator pressure transducer: no spring force
    (the accumulator's pressure × area), but each constant-velocity stroke's load cell is the
    spring force plus a damping and a friction constant along it, so with its own intercept
    its slope is the polytropic rate; before, every rate was "no ok bin"."""
    run, an = T.analysed("spring-2k-no-acc", tmp_path_factory)
    s = run.strut
    p0 = s.charge_pressure_Pa + s.atmospheric_Pa
    rates = an.headline.spring
    assert len(rates) == 6, rates
    assert an.spring["spring_force_N"].isna().all()
    for r in rates.itertuples():
        truth = s.polytropic_n * p0 * s.area_m2**2 / s.volumes(r.accumulators) * 1e-3
        assert r.force_source.startswith("load cell, stroke by stroke"), r
        assert r.status == "ok" and r.at_displacement_m == 0.0, r
        assert abs(r.rate_N_mm - truth) <= 2 * r.rate_u_N_mm + SPRING_RATE_TOL_REL * truth, (
            r,
            truth,
        )
    said = [f.message for f in an.findings if f.message.startswith("accumulator pressures miss")]
    assert len(said) == 1 and "the load cell's slope stroke by stroke" in said[0]


# --- no result is "ok" that misses its bar ----------------------------------------------------


@pytest.mark.parametrize("name", ALL)
def test_no_result_is_ok_that_misses_its_bar(tmp_path_factory, name):
    """Every F–V point, friction value, spring bin and blow-off point the analysis presents as
    good (status "ok", or no status at all) is within its bar of the truth. (A file without
    calibration records may also be refused whole: then nothing is claimed.)"""
    try:
        run, an = T.analysed(name, tmp_path_factory)
    except AnalysisError:
        if name == "damping-2k-no-calibration":
            return
        raise
    misses = [f"fv: {m}" for m in T.fv_misses(run, an.fv[T.claims_ok(an.fv)])]
    misses += [
        f"friction: {m}" for m in T.friction_misses(run, an.friction[T.claims_ok(an.friction)])
    ]
    summary = an.friction_summary[T.claims_ok(an.friction_summary)]
    misses += [f"friction summary: {m}" for m in T.friction_summary_misses(run, summary)]
    misses += [f"spring: {m}" for m in T.spring_misses(run, an.spring[T.claims_ok(an.spring)])]
    misses += [f"blow-off: {m}" for m in T.blowoff_misses(run, an.blowoff[T.claims_ok(an.blowoff)])]
    assert not misses, misses


@pytest.mark.parametrize("name", ["damping-1k", "damping-2k", "damping-5k"])
def test_blowoff_knee_intervals_hold_the_true_knee(tmp_path_factory, name):
    """The 95 % interval of every ok knee holds ``strut.knee``, force and velocity. The fit's
    scatter alone (``blowoff_force_fit_ci_*``) put the rebound knees (digressive, saturating
    above the knee) 1.5-2x its half-width from the truth: the shape across the gap between two
    test speeds and the F–V accuracy are in the whole interval."""
    run, an = T.analysed(name, tmp_path_factory)
    ok = an.blowoff[T.claims_ok(an.blowoff)]
    assert len(ok) >= 4, an.blowoff.to_string()
    misses = []
    for r in ok.itertuples():
        fk, vk = run.strut.knee(str(r.direction), T.nearest_current(run, r.cvv_current_A))
        if not (r.blowoff_force_ci_low_N <= fk <= r.blowoff_force_ci_high_N):
            misses.append(f"{r.direction} {r.cvv_current_A:g} A force {fk:.1f} N outside")
        if not (r.blowoff_velocity_ci_low_m_s <= vk <= r.blowoff_velocity_ci_high_m_s):
            misses.append(f"{r.direction} {r.cvv_current_A:g} A velocity {vk:.5f} m/s outside")
        # not useless: within the 5 % an ok knee is held to
        assert r.blowoff_force_ci_high_N - r.blowoff_force_ci_low_N <= 0.1 * abs(fk)
        # the fit's own interval is the narrower part of it
        assert r.blowoff_force_ci_low_N <= r.blowoff_force_fit_ci_low_N
        assert r.blowoff_force_fit_ci_high_N <= r.blowoff_force_ci_high_N
    assert not misses, misses


def test_progressive_blowoff_is_not_a_point(tmp_path_factory):
    """The truth bench's main stage opening progressively (``runs.PROGRESSIVE``: 5 % to 95 %
    open over ±74 % of u_k) has no knee: no blow-off row is "ok", and where the curve bends
    within the tested speeds (1.5 A, both directions) the status says it bends gradually,
    with a velocity range that holds the truth's mid-point u_k and no blow-off force."""
    run, an = T.analysed("damping-2k-progressive", tmp_path_factory)
    table = an.blowoff
    assert len(table) >= 6, table.to_string()
    assert not T.claims_ok(table).any(), table[["direction", "cvv_current_A", "status"]]
    gradual = table[table["status"].astype(str).str.startswith("gradual")]
    assert {str(d) for d in gradual["direction"]} == {"compression", "rebound"}, table.status
    for r in gradual.itertuples(index=False):
        _, vk = run.strut.knee(str(r.direction), T.nearest_current(run, r.cvv_current_A))
        lo, hi = sorted((r.bend_velocity_low_m_s, r.bend_velocity_high_m_s))
        assert lo <= vk <= hi, (vk, lo, hi)
        assert math.isnan(r.blowoff_force_N)
        assert "opens progressively" in str(r.status)


def test_mains_hum_on_the_pressures_is_named(tmp_path_factory):
    """20 kPa of 50 Hz on every pressure channel (``damping-2k-hum``, each its own phase,
    after the filters: pick-up on the signal lines) is said with its frequency and amplitude,
    for the accumulators' channels at least (p_strut's line sits in the broadband pressure
    changes of the damping strokes, found only where they leave enough quiet pieces), and the
    F–V points stay right; the same run without it says nothing of a line."""
    run, an = T.analysed("damping-2k-hum", tmp_path_factory)
    said = [f.message for f in an.findings if "carries a periodic line" in f.message]
    assert {m.split()[0] for m in said} >= {"p_acc1_oil", "p_acc2_oil"}, said
    for message in said:
        freq = float(message.split(" at ")[1].split(" Hz")[0])
        amp_kpa = float(message.split("Hz, ")[1].split(" kPa")[0])
        assert freq == pytest.approx(50.0, abs=0.2) and "50 Hz mains" in message
        assert amp_kpa == pytest.approx(20.0, rel=0.15)
    assert not T.fv_misses(run, an.fv[T.claims_ok(an.fv)])
    _, clean = T.analysed("damping-2k", tmp_path_factory)
    assert not [f for f in clean.findings if "carries a periodic line" in f.message]

"""The load cell against p_strut·A_piston (``rigctl.analysis.force_scale``).

The slope of one region on lines written here (the truth is the slope put in), and `rigctl
analyze` of independent truth runs (``tests/truth``) whose rig record states another strut's
piston, whose pressure transducers read 3 % high, or whose load cell reads 0.5 % high: the
truth there is the plunger's own diameter and the gains the bench applied.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pandas as pd
import pytest

from rigctl.analysis import force_scale as FS
from tests.analysis import _independent as T
from tests.conftest import run_cli
from tests.truth import runs


def _region(slope: float, n: int = 4000, seed: int = 0, spikes: int = 0):
    """p_strut·A rising 2 kN along a gas-spring bend, with noise; the load cell ``slope`` times
    it plus a constant friction of 80 N and its own noise."""
    rng = np.random.default_rng(seed)
    k = np.linspace(0.0, 1.0, n)
    hydraulic = 5000.0 + 2000.0 * k + 600.0 * k**2
    force = slope * hydraulic + 80.0 + rng.normal(0.0, 4.0, n)
    x = hydraulic + rng.normal(0.0, 2.8, n)
    if spikes:
        force[rng.integers(0, n, spikes)] += 3000.0
    return x, force


@pytest.mark.parametrize("slope", [1.0, 0.8789, 1.005])
def test_a_regions_slope_holds_the_one_put_in(slope):
    x, y = _region(slope, n=FS.REGION_SUBSAMPLE, spikes=5)
    got, se, n = FS._slope(x, y)
    assert n == x.size - 5  # the spikes, and only they, left out
    assert abs(got - slope) < 3 * se and se < 5e-4
    # a long region: measured on an even subsample, the count the region's
    x, y = _region(slope, n=20 * FS.REGION_SUBSAMPLE, seed=1)
    got, se, n = FS._slope(x, y)
    assert n == x.size and abs(got - slope) < 3 * se


def test_a_region_whose_pressure_hardly_moves_gives_no_slope():
    rng = np.random.default_rng(1)
    x = 5000.0 + rng.normal(0.0, 2.8, 4000)  # a rest: noise only
    assert FS._slope(x, x + rng.normal(0.0, 4.0, x.size)) is None


def test_regions_that_scatter_beyond_their_errors_widen_the_run_s_error():
    tight = [FS.RegionSlope(k, 1.0 + 0.002 * (-1) ** k, 1e-4, 1000, 5e3) for k in range(6)]
    scale = FS.force_scale(tight)
    assert scale is not None
    assert scale.se == pytest.approx(0.002 * math.sqrt(6 / 5) / math.sqrt(6), rel=0.01)
    assert FS.force_scale(tight[:2]) is None  # fewer than MIN_SLOPE_REGIONS: no verdict


def _analyse(name, tmp_path_factory):
    run = runs.get(name, tmp_path_factory)
    out = tmp_path_factory.mktemp("cli") / f"{name}.analysis"
    res = run_cli("analyze", run.path, "--no-model", "--no-figures", "--out", out)
    assert res.returncode == 0, res.stderr
    # what the terminal says (the warnings) and what findings.csv holds (the infos too)
    findings = pd.read_csv(out / "findings.csv")
    return run, " ".join(" ".join([res.stderr, *findings["message"]]).split()), out


def _slope_said(said: str) -> tuple[float, float]:
    m = re.search(r"p_strut·A_piston over \d+ constant-velocity regions \(\d+ samples\): slope "
                  r"([\d.]+) ± ([\d.e+-]+)", said)  # fmt: skip
    assert m, said
    return float(m.group(1)), float(m.group(2))


def test_a_rig_record_of_another_piston_is_found_and_nothing_of_force_is_ok(tmp_path_factory):
    """The record states 32 mm for the 36 mm plunger: every pressure force 21 % low, each
    repeatable to 0.1 %. The load cell's slope gives the plunger's diameter back."""
    run, said, out = _analyse("damping-2k-area-of-another-strut", tmp_path_factory)
    slope, _ = _slope_said(said)
    recorded = math.pi / 4 * 0.032**2
    assert slope == pytest.approx(run.strut.area_m2 / recorded, rel=2e-3)
    m = re.search(r"a diameter of ([\d.]+) mm", said)
    assert m and float(m.group(1)) == pytest.approx(36.0, abs=0.05)
    fv = pd.read_csv(out / "fv.csv")
    assert len(fv) >= 4 and not T.claims_ok(fv).any()
    assert (fv["status"] == FS.STATUS).sum() >= 4
    for name in ("friction", "blowoff", "spring"):
        table = pd.read_csv(out / f"{name}.csv")
        assert not T.claims_ok(table).any(), name
    summary = pd.read_csv(out / "friction_summary.csv")
    assert not (summary[["static_status", "dynamic_status", "status"]] == "ok").any().any()


def test_pressure_transducers_reading_high_are_found(tmp_path_factory):
    _, said, out = _analyse("damping-2k-pressure-gain", tmp_path_factory)
    slope, _ = _slope_said(said)
    assert slope == pytest.approx(1 / 1.03, rel=2e-3)
    assert "the load cell reads -2.9% against the strut pressure" in said
    fv = pd.read_csv(out / "fv.csv")
    assert not T.claims_ok(fv[fv["force_source"] == "pressure"]).any()


def test_a_load_cell_half_a_percent_high_leaves_the_fv_points_but_not_the_friction(
    tmp_path_factory,
):
    """0.5 % is within the F–V points' bar (they are pressure drops, on the transducers'
    scale) but makes ~35 N of friction at the plunger's 7 kN: the points stay ok and true,
    no friction is ok."""
    run, said, out = _analyse("damping-2k-load-cell-gain", tmp_path_factory)
    slope, se = _slope_said(said)
    assert slope == pytest.approx(1.005, abs=max(3 * se, 5e-4))
    assert "friction, the small difference of the two, is off by" in said
    fv = pd.read_csv(out / "fv.csv")
    ok = fv[T.claims_ok(fv)]
    assert len(ok) >= 4 and not T.fv_misses(run, ok)
    friction = pd.read_csv(out / "friction.csv")
    assert len(friction) >= 4 and not T.claims_ok(friction).any()
    assert friction["status"].str.startswith(FS.STATUS).all()


def test_a_true_bench_gives_one_scale_and_says_so(tmp_path_factory):
    """The same plan with the transducers zero-offset only (an offset moves no slope)."""
    _, said, out = _analyse("damping-2k-p-strut-offset", tmp_path_factory)
    slope, se = _slope_said(said)
    assert abs(slope - 1.0) < max(3 * se, 1e-3)
    assert "give one force scale" in said and "force scales disagree" not in said
    assert FS.STATUS not in pd.read_csv(out / "friction.csv")["status"].tolist()


def test_compare_says_when_the_runs_piston_areas_differ(tmp_path_factory):
    """One plunger, two rig records (36 mm and the 32 mm of another strut): compare says the
    areas differ, with both and where each came from; two runs of one area say nothing of it."""
    good = runs.get("damping-2k-pressure-gain", tmp_path_factory)
    other = runs.get("damping-2k-area-of-another-strut", tmp_path_factory)
    out = tmp_path_factory.mktemp("cli") / "compare"
    res = run_cli(
        "compare", good.path, other.path, "--out", out, "--no-model", "--no-figures"
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    said = " ".join(res.stderr.split())
    area = f"{good.strut.area_m2 * 1e6:.1f} mm²"
    assert f"the runs' piston areas differ (A: {area} (run metadata 'rig'); B: 804.2 mm²" in said
    same = run_cli(
        "compare", good.path, runs.get("damping-2k-load-cell-gain", tmp_path_factory).path,
        "--out", out.with_name("same"), "--no-model", "--no-figures",
    )  # fmt: skip
    assert same.returncode == 0, same.stderr
    assert "piston areas differ" not in same.stderr

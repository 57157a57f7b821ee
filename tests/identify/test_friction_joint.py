"""Static and dynamic friction solved jointly: the values written satisfy both relations.

The look-up (thesis fig. 4.11, rigctl.model.friction) written out here by hand, per direction:

    |F|(v) = F_s·|v|/v_p                      |v| <= v_p
    |F|(v) = F_d + (F_s − F_d)·e(v)            above, e(v) = exp(−(|v| − v_p)/v_d)

The static relation is the region of largest friction put into it; the dynamic relation says
that F_d is the intercept, at zero pressure rate, of the least-squares line through the fast
regions' levels F_d,i = (|F_i| − F_s·e_i)/(1 − e_i) against their |A·dp_strut/dt| (the
identification's stated estimator, its module docstring). Both are computed here from the
analysis' friction table and the run's samples, with numpy's polyfit, not with the solver:
the values `rigctl identify` writes are plugged back in.

Runs: the recorded smoke run (sample_runs/), and hand-built runs whose load cell carries a
friction made from the formula above with a known F_s, F_d (tests/analysis/_synth: a quadratic
damper and an ideal-gas spring, recorded as real MCAP files), from which F_s, F_d are
recovered within their noise; and the same with strokes that cannot separate them.

``rigctl identify`` writes the dynamic levels of this solve; its static levels are the
breakaway peaks measured in the runs (tests/identify/test_friction_breakaways.py), since the
static level of the solve rests on the look-up's assumed shape. So the relations are checked
on the solve itself (``_identify_from_regions``, tests/identify/_friction_regions.py), and
the command on what it writes: the same dynamic levels, the static ones nominal with the
reason (none of these runs starts gently enough to resolve a breakaway).
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest

from tests.analysis import _synth as S
from tests.conftest import ROOT, run_cli
from tests.identify._friction_regions import region_solve, rows_of
from tests.identify._friction_regions import regions as _regions

SMOKE = ROOT / "sample_runs" / "20261216T190022Z-smoke.mcap"
V_P, V_D = 0.005, 0.05  # the smoke run's nominal model (its model_nominal record)
MIN_FAST = 0.04  # the regions the dynamic level is taken from (rigctl.analysis, stated)
SIGNS = {"compression": 1.0, "rebound": -1.0}

#: the friction the hand-built strut carries
TRUTH = {"compression": (120.0, 40.0), "rebound": (160.0, 70.0)}


def _lookup(v: np.ndarray, f_s: float, f_d: float) -> np.ndarray:
    s = np.abs(v)
    return np.where(s <= V_P, f_s * s / V_P, f_d + (f_s - f_d) * np.exp(-(s - V_P) / V_D))


def _friction(v: np.ndarray) -> np.ndarray:
    (sc, dc), (sr, dr) = TRUTH["compression"], TRUTH["rebound"]
    return np.where(v > 0, _lookup(v, sc, dc), np.where(v < 0, -_lookup(v, sr, dr), 0.0))


def _synthetic(tmp_path: Path, name: str, velocities: list[float], seed: int) -> Path:
    """A run of strokes at ``velocities`` whose friction is the look-up above."""
    from rigctl.recording import load_run

    samples, segments = S.make_run(velocities, stroke=0.04, seed=seed)
    x = samples["setpoint"].to_numpy()
    v = np.diff(x, prepend=-0.04 / 2) * S.RATE_HZ  # the cycle's exact velocity
    samples["force"] = samples["force"] - S.friction(v) + _friction(v)
    # its rig identity and nominal model, at 2 kHz; no calibration: the hand-built channels
    # have no filter whose delay the analysis would compensate
    smoke = load_run(SMOKE).metadata
    meta = {k: dict(smoke[k]) for k in ("rig", "conventions", "model_nominal")}
    meta["rig"]["daq_rate_Hz"] = f"{S.RATE_HZ:g}"
    return S.write_mcap(samples, segments, tmp_path / f"{name}.mcap", meta)


def _identify(tmp_path: Path, run: Path, *extra: str) -> tuple[dict[str, dict[str, str]], str]:
    out = tmp_path / f"{run.stem}-strut.toml"
    res = run_cli("identify", run, "--only", "friction", "--out", out, *extra)
    assert res.returncode == 0, res.stderr + res.stdout
    with (tmp_path / f"{run.stem}-strut.identify" / "parameters.csv").open(encoding="utf-8") as fh:
        return {r["parameter"]: r for r in csv.DictReader(fh)}, res.stdout


def _residuals(regions, f_s: float, f_d: float) -> tuple[float, float]:
    """(static, dynamic) relation residuals [N] of the values written."""
    speed, mag, _ = max(regions, key=lambda r: r[1])
    if speed <= V_P:
        static = f_s * speed / V_P - mag
    else:
        e = math.exp(-(speed - V_P) / V_D)
        static = f_d + (f_s - f_d) * e - mag
    fast = [r for r in regions if r[0] >= MIN_FAST and r[0] > V_P]
    e = np.exp(-(np.array([r[0] for r in fast]) - V_P) / V_D)
    levels = (np.array([r[1] for r in fast]) - f_s * e) / (1.0 - e)
    rates = np.array([r[2] for r in fast])
    intercept = np.polyfit(rates, levels, 1)[1]
    return static, f_d - intercept


def _levels(rows, direction: str) -> tuple[float, float, float, float]:
    s, d = (rows[f"friction_{k}_{direction}_N"] for k in ("static", "dynamic"))
    return float(s["value"]), float(s["se"]), float(d["value"]), float(d["se"])


@pytest.fixture(scope="module")
def smoke_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("smoke")


@pytest.fixture(scope="module")
def smoke(smoke_dir) -> dict[str, dict[str, str]]:
    rows, _ = _identify(smoke_dir, SMOKE)
    return rows


@pytest.fixture(scope="module")
def smoke_solve():
    return region_solve(SMOKE)


def _writes_the_solve_s_dynamic_levels_and_no_static_one(written, solve) -> None:
    """The command writes the solve's dynamic levels, and no static level: the run's
    breakaways are not resolved, said so."""
    solved = rows_of(solve)
    for direction in SIGNS:
        s, d = (f"friction_{k}_{direction}_N" for k in ("static", "dynamic"))
        assert written[d]["status"] == "identified"
        assert float(written[d]["value"]) == float(solved[d]["value"])
        assert written[s]["status"] == "nominal", written[s]
        assert "breakaway" in written[s]["note"] and "(v_p, v_d)" in written[s]["note"]


def test_smoke_run_levels_of_one_direction_are_correlated_by_their_solve(
    smoke, smoke_dir, smoke_solve
):
    # c_s·F_s + c_d·F_d = |F_p| with c_s, c_d > 0: an error moves them in opposite senses
    corr = smoke_solve.correlation
    for direction in SIGNS:
        s, d = (f"friction_{k}_{direction}_N" for k in ("static", "dynamic"))
        assert -1.0 <= corr.loc[s, d] < 0.0 and corr.loc[s, d] == corr.loc[d, s]
        assert corr.loc[s, s] == 1.0
    assert corr.loc["friction_static_compression_N", "friction_static_rebound_N"] == 0.0
    # the static levels written are not the solve's: the correlations written hold none
    path = smoke_dir / f"{SMOKE.stem}-strut.identify" / "correlations.csv"
    if path.exists():
        with path.open() as fh:
            names = {r["parameter_a"] for r in csv.DictReader(fh)}
        assert not any(n.startswith("friction_static_") for n in names)
    _writes_the_solve_s_dynamic_levels_and_no_static_one(smoke, smoke_solve)


def test_smoke_run_static_and_dynamic_satisfy_both_relations(smoke, smoke_solve):
    regions = _regions(SMOKE)
    solved = rows_of(smoke_solve)
    for direction in SIGNS:
        f_s, se_s, f_d, se_d = _levels(solved, direction)
        static, dynamic = _residuals(regions[direction], f_s, f_d)
        assert abs(static) < 1e-9 and abs(dynamic) < 1e-9, (direction, static, dynamic)
        # the sim's true friction (sample_runs/rig-1kHz.toml [sim.truth]) within the interval
        truth_s, truth_d = {"compression": (100.0, 34.0), "rebound": (150.0, 76.0)}[direction]
        for value, se, truth in ((f_s, se_s, truth_s), (f_d, se_d, truth_d)):
            assert abs(value - truth) < 2.5 * se, (direction, value, se, truth)
        note = solved[f"friction_static_{direction}_N"]["note"]
        assert "solved jointly and exactly" in note
    _writes_the_solve_s_dynamic_levels_and_no_static_one(smoke, smoke_solve)


def test_a_friction_made_from_the_look_up_is_recovered(tmp_path):
    run = _synthetic(tmp_path, "lookup", [0.02, 0.1, 0.2, 0.3, 0.4], seed=3)
    solve = region_solve(run)
    rows = rows_of(solve)
    regions = _regions(run)
    for direction, (truth_s, truth_d) in TRUTH.items():
        f_s, se_s, f_d, se_d = _levels(rows, direction)
        static, dynamic = _residuals(regions[direction], f_s, f_d)
        assert abs(static) < 1e-9 and abs(dynamic) < 1e-9
        assert 0 < se_s < 5 and 0 < se_d < 5
        assert abs(f_s - truth_s) < 3 * se_s, (direction, f_s, se_s)
        assert abs(f_d - truth_d) < 3 * se_d, (direction, f_d, se_d)
    assert solve.status == "identified"
    # the command: the dynamic levels, and the static ones not claimed (no breakaway)
    written, out = _identify(tmp_path, run)
    _writes_the_solve_s_dynamic_levels_and_no_static_one(written, solve)
    assert "friction: partial" in out


def test_strokes_all_near_one_speed_do_not_separate_the_levels(tmp_path):
    # 45 and 50 mm/s: the largest friction and the fast regions say the same of F_s and F_d
    run = _synthetic(tmp_path, "near", [0.045, 0.05], seed=4)
    out = tmp_path / "near-strut.toml"
    res = run_cli("identify", run, "--only", "friction", "--out", out)
    text = " ".join(res.stdout.split())
    assert res.returncode != 0 and not out.exists()  # nothing identified: no file
    assert "Traceback" not in res.stderr
    assert "friction: ill-conditioned." in text
    for direction in SIGNS:
        said = text.split(f"friction_dynamic_{direction}_N stays nominal: ")[1]
        assert said.startswith("not separable by these runs (ill-conditioned)")
        assert "--fix one of the two levels" in said.split(" friction_")[0]
        said = text.split(f"friction_static_{direction}_N stays nominal: ")[1]
        assert "the static friction is the breakaway peak" in said.split(" friction_")[0]
    # the solve: a known dynamic level makes the static one solvable from its relation alone
    fixed = {"friction_dynamic_compression_N": 40.0, "friction_dynamic_rebound_N": 70.0}
    rows = rows_of(region_solve(run, fixed))
    for direction, (truth_s, _) in TRUTH.items():
        row = rows[f"friction_static_{direction}_N"]
        assert row["status"] == "identified"
        assert abs(float(row["value"]) - truth_s) < 3 * float(row["se"])
        assert "solved with F_d = " in row["note"] and "(--fix)" in row["note"]
    rows = rows_of(region_solve(run))
    for direction in SIGNS:
        for kind in ("static", "dynamic"):
            note = rows[f"friction_{kind}_{direction}_N"]["note"]
            assert note.startswith("not separable by these runs (ill-conditioned)")


def test_without_a_fast_stroke_the_static_level_is_not_printed_as_identified(tmp_path):
    # 20 mm/s only: |F| = F_s·e + F_d·(1 − e), one relation for two levels
    run = _synthetic(tmp_path, "slow", [0.02], seed=5)
    out = tmp_path / "slow-strut.toml"
    res = run_cli("identify", run, "--only", "friction", "--out", out)
    text = " ".join(res.stdout.split())
    assert res.returncode != 0 and not out.exists()  # nothing identified: no file
    assert "Traceback" not in res.stderr
    assert "friction: not excited" in text
    for direction in SIGNS:
        said = text.split(f"friction_static_{direction}_N stays nominal: ")[1]
        assert said.startswith("not determined by these runs: the static friction is the")
        assert f"friction_dynamic_{direction}_N stays nominal: not excited" in text
    # the solve would not have claimed it either: one relation for two levels
    rows = rows_of(region_solve(run))
    for direction in SIGNS:
        note = rows[f"friction_static_{direction}_N"]["note"]
        assert rows[f"friction_static_{direction}_N"]["status"] == "nominal"
        assert "one relation for two levels" in note


def test_a_fixed_level_with_no_physical_solution_for_the_other_is_refused(tmp_path):
    # F_d = 150 N above the 61 N measured at 50 mm/s: the static relation would need F_s < 0
    rows = rows_of(region_solve(SMOKE, {"friction_dynamic_compression_N": 150.0}))
    row = rows["friction_static_compression_N"]
    assert row["status"] == "nominal"
    assert "no physical solution" in row["note"] and "(--fix)" in row["note"]
    assert rows["friction_static_rebound_N"]["status"] == "identified"
    # the command with it: no traceback, the fixed value written, the rebound dynamic level
    written, out = _identify(tmp_path, SMOKE, "--fix", "friction_dynamic_compression_N=150")
    assert "Traceback" not in out
    assert written["friction_dynamic_rebound_N"]["status"] == "identified"
    assert written["friction_static_compression_N"]["status"] == "nominal"


def test_nominal_values_a_partial_model_record_leaves_out_are_named_as_the_prototype_s(
    tmp_path,
):
    """A model record without the friction look-up (an imported run's, say): the parameter
    file's nominal says which values are the thesis prototype's, not the record's."""
    from rigctl.recording import load_run

    samples, segments = S.make_run([0.02, 0.1, 0.2, 0.3, 0.4], stroke=0.04, seed=3)
    smoke = load_run(SMOKE).metadata
    meta = {k: dict(smoke[k]) for k in ("rig", "conventions", "model_nominal")}
    meta["rig"]["daq_rate_Hz"] = f"{S.RATE_HZ:g}"
    for name in list(meta["model_nominal"]):
        if name.startswith("friction_"):
            del meta["model_nominal"][name]
    run = S.write_mcap(samples, segments, tmp_path / "partial.mcap", meta)
    out = tmp_path / "partial.toml"
    res = run_cli("identify", run, "--only", "friction", "--out", out)
    assert res.returncode == 0, res.stderr + res.stdout
    header = next(line for line in out.read_text().splitlines() if "# nominal model:" in line)
    assert "thesis prototype values where it gives none:" in header
    assert "friction_static_compression_N" in header and "friction_peak_velocity_m_s" in header
    assert "acc1_gas_volume_m3" not in header  # the record gives it

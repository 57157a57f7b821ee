"""`rigctl compare`: every value carries its status and every difference its own, and a
difference of values that are not both ok is never called significant.

The tables: hand-made analyses (their F–V points, friction summaries and blow-off results as
`rigctl analyze` writes them), whose statuses and numbers are the truth. The terminal: the two
damping sample runs (``sample_runs/README.md``), whose run A rests its dynamic friction on two
regions ("too few: 2 region(s) < 3") and whose blow-off knees are not resolved; the console
must show each friction difference with its σ and that run A's side is not ok.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from rigctl.analysis.compare_runs import compare_tables
from tests.conftest import ROOT, run_cli

TOO_FEW = "too few: 2 region(s) < 3"
STATIC = "not resolved: all 6 of them start faster than 1 m/s²"
NO_KNEE = "not resolved: 3 distinct velocities, a knee needs 6"


def _friction(compression: tuple[float, float, str], rebound: tuple[float, float, str]):
    rows = []
    for direction, (value, se, status) in (("compression", compression), ("rebound", rebound)):
        rows.append(
            {"direction": direction, "static_N": np.nan, "static_se_N": np.nan,
             "static_status": STATIC, "dynamic_N": value, "dynamic_se_N": se,
             "dynamic_n_regions": 2 if status == TOO_FEW else 5, "dynamic_status": status,
             "status": f"static: {STATIC}" + ("" if status == "ok" else f"; dynamic: {status}")}
        )  # fmt: skip
    return pd.DataFrame(rows)


def _fv(statuses: list[str], force: float) -> pd.DataFrame:
    """Repeated strokes at one condition (compression, 0.6 A, 0.1 m/s), one row per stroke."""
    return pd.DataFrame(
        {"direction": "compression", "cvv_current_A": 0.6, "accumulators": "1",
         "nominal_velocity_m_s": 0.1, "velocity_m_s": 0.1, "force_N": force,
         "force_se_N": 0.3, "n_used": 500, "status": statuses}
    )  # fmt: skip


def _blowoff(force: float, status: str) -> pd.DataFrame:
    half = 10.0 if math.isfinite(force) else np.nan
    return pd.DataFrame(
        [{"direction": "compression", "cvv_current_A": 0.6, "accumulators": "1", "n_points": 3,
          "blowoff_force_N": force, "blowoff_force_fit_ci_low_N": force - half,
          "blowoff_force_fit_ci_high_N": force + half, "status": status}]
    )  # fmt: skip


def _analysis(friction, fv, blowoff):
    return SimpleNamespace(fv=fv, friction_summary=friction, blowoff=blowoff, spring=pd.DataFrame())


@pytest.fixture(scope="module")
def tables():
    a = _analysis(
        _friction((36.7317776, 0.26332185, TOO_FEW), (-77.0, 0.3, "ok")),
        _fv(["ok", "too few samples (9 < 10)"], 144.0),
        _blowoff(np.nan, NO_KNEE),
    )
    b = _analysis(
        _friction((31.7033202, 1.32837113, "ok"), (-80.0, 0.4, "ok")),
        _fv(["ok", "ok"], 150.0),
        _blowoff(np.nan, NO_KNEE),
    )
    return compare_tables([a, b], ["A", "B"])


def test_a_friction_difference_with_a_side_not_ok_is_not_significant(tables):
    fr = tables["compare_friction"].set_index("direction")
    comp = fr.loc["compression"]
    # each side's status is its dynamic value's own, not the joint static+dynamic one
    assert comp["status[A]"] == TOO_FEW and comp["status[B]"] == "ok"
    assert comp["diff[B]"] == pytest.approx(-5.02845748)
    assert comp["diff_z[B]"] == pytest.approx(-5.02845748 / math.hypot(0.26332185, 1.32837113))
    assert abs(comp["diff_z[B]"]) > 3
    assert comp["diff_status[B]"] == (
        f"not ok: run A is not ok ({TOO_FEW}): not a significant difference, whatever its size"
    )
    # both ok: a difference to judge (-3 N at 0.5 N: 6 σ)
    assert fr.loc["rebound", "diff_status[B]"] == "ok"
    assert fr.loc["rebound", "diff_z[B]"] == pytest.approx(-3.0 / 0.5)


def test_a_blowoff_without_a_value_has_no_uncertainty_and_no_difference(tables):
    (row,) = tables["compare_blowoff"].to_dict("records")
    assert math.isnan(row["u[A]"]) and math.isnan(row["u[B]"])  # not 0: nothing is exact
    assert math.isnan(row["diff_u[B]"])
    assert row["status[A]"] == NO_KNEE
    assert row["diff_status[B]"] == (
        f"no difference: run A has no value ({NO_KNEE}); run B has no value ({NO_KNEE})"
    )


def test_repeated_strokes_are_ok_only_when_every_one_is(tables):
    (row,) = tables["compare_fv"].to_dict("records")
    assert row["status[A]"] == "too few samples (9 < 10)" and row["status[B]"] == "ok"
    assert row["diff_status[B]"].startswith("not ok: run A is not ok (too few samples")


@pytest.fixture(scope="module")
def samples(tmp_path_factory):
    out = tmp_path_factory.mktemp("compare_status") / "cmp"
    runs = [
        ROOT / "sample_runs" / f"{start}-damping-short.mcap"
        for start in ("20261216T190120Z", "20261216T190151Z")
    ]
    res = run_cli(
        "compare", *runs, "--rig", ROOT / "sample_runs" / "rig-1kHz.toml", "--out", out,
        "--no-figures", columns=200,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    return res, out


def test_the_console_shows_each_friction_difference_with_its_sigma_and_status(samples):
    res, out = samples
    said = " ".join(res.stdout.split())
    fr = pd.read_csv(out / "compare_friction.csv")
    assert {"status[A]", "status[B]", "diff_status[B]", "diff_z[B]"} <= set(fr.columns)
    assert "dynamic friction differences to run A:" in said
    not_ok = fr[fr["diff_status[B]"].str.startswith("not ok")]
    assert len(not_ok), fr  # the case this test is about: a side resting on too few regions
    for row in fr.to_dict("records"):
        if row["diff_status[B]"].startswith("no difference"):
            continue
        line = (
            f"{row['direction']}: B − A = {row['diff[B]']:+.2f} ± {row['diff_u[B]']:.2f} N "
            f"({abs(row['diff_z[B]']):.1f} σ)"
        )
        assert line in said, (line, said)
        if row["diff_status[B]"] != "ok":
            assert f"{line}: {row['diff_status[B]']}" in said
    judged = fr[(fr["diff_status[B]"] == "ok") & (fr["diff_z[B]"].abs() > 3)]
    assert ("significant (> 3 σ)" in said) == bool(len(judged))


def test_the_console_says_why_no_blowoff_is_differenced(samples):
    res, out = samples
    said = " ".join(res.stdout.split())
    bo = pd.read_csv(out / "compare_blowoff.csv")
    assert bo["blowoff_force_N[A]"].isna().all() and bo["u[A]"].isna().all()
    assert f"blow-off force differences to run A: {len(bo)} condition(s) without a difference:" in (
        said
    )
    assert "run A has no value (not resolved:" in said


def test_a_blowoff_difference_is_judged_in_standard_uncertainties():
    # each knee's fit gives a 95 % interval of ±10 N (characteristics.KNEE_COVERAGE = 1.96
    # standard errors): u = 10/1.96 = 5.10 N each, so 40 N apart is 40/√2/5.10 = 5.5 σ, a
    # significant difference by the 3σ bar every compare table uses (as ±10 N it read 2.8 σ)
    a = _analysis(_friction((36.0, 0.3, "ok"), (-77.0, 0.3, "ok")), _fv(["ok"], 144.0),
                  _blowoff(2000.0, "ok"))  # fmt: skip
    b = _analysis(_friction((36.0, 0.3, "ok"), (-77.0, 0.3, "ok")), _fv(["ok"], 144.0),
                  _blowoff(2040.0, "ok"))  # fmt: skip
    (row,) = compare_tables([a, b], ["A", "B"])["compare_blowoff"].to_dict("records")
    assert row["u[A]"] == pytest.approx(10.0 / 1.959964, rel=1e-4)
    assert row["diff_z[B]"] == pytest.approx(40.0 / math.hypot(row["u[A]"], row["u[B]"]))
    assert abs(row["diff_z[B]"]) > 3 and row["diff_status[B]"] == "ok"


def test_runs_whose_rig_records_are_the_same_need_no_rig_file_hash():
    # two runs of another tool's writer: the same rig record, name and sensors, no rig file's
    # hash in it. Before, each was "cannot tell whether run A comes from the same rig"
    from rigctl.analysis.compare_runs import RunInfo, rig_warnings

    record = (("daq_rate_Hz", "2500"), ("name", "lab rig"), ("piston_diameter_m", "0.036"))

    def info(key: str, rec: tuple[tuple[str, str], ...]) -> RunInfo:
        return RunInfo(key, key, "--label", f"{key}.mcap", None, None, "lab rig", None, rec)

    assert rig_warnings([info("A", record), info("B", record)]) == []
    other = (*record[:2], ("piston_diameter_m", "0.040"))
    said = rig_warnings([info("A", record), info("B", other)])
    assert len(said) == 2 and all(w.startswith("cannot tell whether run") for w in said)

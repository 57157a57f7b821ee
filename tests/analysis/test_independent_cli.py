"""`rigctl analyze` as a user runs it (a subprocess) on independent truth runs (``tests/truth``):
the CSV tables it writes against the exact truth, what it says, and what it refuses.
"""

from __future__ import annotations

import re

import numpy as np
import pandas as pd
import pytest

from tests.analysis import _independent as T
from tests.conftest import run_cli
from tests.truth import runs


@pytest.fixture(scope="module")
def aborted(tmp_path_factory):
    """An aborted run (limit, then a runaway in rebound) at 0 A, analysed by the command."""
    run = runs.get("abort-runaway", tmp_path_factory)
    out = tmp_path_factory.mktemp("cli") / "aborted.analysis"
    res = run_cli("analyze", run.path, "--no-model", "--out", out)
    return run, res, out


def test_analyze_of_an_aborted_run_writes_tables_and_says_it_was_aborted(aborted):
    _, res, out = aborted
    assert res.returncode == 0, res.stderr
    assert (out / "fv.csv").is_file() and (out / "report.html").is_file()
    said = res.stdout + res.stderr
    assert re.search(r"abort", said, re.IGNORECASE), said


def test_analyze_fv_csv_within_max_2pct_20N_of_the_truth(aborted):
    run, _, out = aborted
    fv = pd.read_csv(out / "fv.csv")
    inside = [i for i, r in enumerate(fv.itertuples()) if run.window_of(r.t_start_s, r.t_end_s)]
    assert inside, "no F–V point inside a measuring stroke"
    misses = T.fv_misses(run, fv.iloc[inside])
    assert not misses, misses


def test_analyze_has_no_fv_point_after_the_abort(aborted):
    run, _, out = aborted
    fv = pd.read_csv(out / "fv.csv")
    assert (fv["t_end_s"] <= run.abort_s).all(), fv.loc[fv["t_end_s"] > run.abort_s].to_dict()


def test_analyze_never_prints_a_measured_0_A_as_minus_0_00(aborted):
    """The measured current at 0 A is noise about zero (1 mA rms): its mean may be negative,
    and it must not read -0.00 (nor -0 in a CSV)."""
    _, res, out = aborted
    assert "-0.00" not in res.stdout
    for name in ("fv.csv", "blowoff.csv"):
        text = (out / name).read_text()
        assert not re.search(r"(^|,)-0(\.0*)?(e[-+]?\d+)?(,|$)", text, re.MULTILINE), name


def test_a_200_hz_run_gets_a_velocity_bandwidth_it_allows_and_says_so(tmp_path_factory):
    """At 200 Hz the default 50 Hz is not below a quarter of the rate: the analysis uses a
    tenth of the rate, says so, and lists it in constants.csv as its own default; the F–V
    points stay within their bar of the truth. A bandwidth the user gives is never replaced."""
    run = runs.get("damping-200", tmp_path_factory)
    out = tmp_path_factory.mktemp("cli") / "slow.analysis"
    res = run_cli("analyze", run.path, "--no-model", "--no-figures", "--out", out)
    assert res.returncode == 0, res.stderr
    findings = pd.read_csv(out / "findings.csv")
    said = " ".join(findings["message"])
    assert "velocity bandwidth 20 Hz: the default 50 Hz is not below a quarter" in said, said
    consts = pd.read_csv(out / "constants.csv").set_index("name")
    assert float(consts.loc["velocity_bandwidth", "value"]) == 20.0
    assert consts.loc["velocity_bandwidth", "source"].startswith("rigctl default for a 200 Hz")
    fv = pd.read_csv(out / "fv.csv")
    inside = [i for i, r in enumerate(fv.itertuples()) if run.window_of(r.t_start_s, r.t_end_s)]
    assert inside, "no F–V point inside a measuring stroke"
    assert not T.fv_misses(run, fv.iloc[inside])
    given = run_cli(
        "analyze", run.path, "--no-model", "--no-figures", "--out",
        tmp_path_factory.mktemp("cli") / "given", "--velocity-bandwidth-hz", "60",
    )  # fmt: skip
    assert given.returncode == 2
    assert "--velocity-bandwidth-hz" in given.stderr and "< 50 Hz" in given.stderr, given.stderr


def test_analyze_refuses_a_run_without_rig_record_naming_the_piston_area(tmp_path_factory):
    run = runs.get("damping-2k-no-rig", tmp_path_factory)
    out = tmp_path_factory.mktemp("cli") / "norig.analysis"
    res = run_cli("analyze", run.path, "--no-model", "--out", out)
    assert res.returncode == 2, res.stdout + res.stderr
    assert "Traceback" not in res.stderr
    said = res.stderr.lower()
    assert "piston" in said, res.stderr
    assert "--rig" in res.stderr, res.stderr  # how to give it


def test_a_recorded_daq_rate_the_samples_contradict_is_not_used_and_said(tmp_path_factory):
    """The rig record says 2000 Hz, the samples were taken at 1000 Hz (their DAQ times step by
    1 ms): the steps' rate is used, the F–V points hold the truth, and a warning names both."""
    run = runs.get("damping-1k-recorded-as-2k", tmp_path_factory)
    out = tmp_path_factory.mktemp("cli") / "rate.analysis"
    res = run_cli("analyze", run.path, "--no-model", "--no-figures", "--out", out)
    assert res.returncode == 0, res.stderr
    said = " ".join(res.stderr.split())
    assert "the run's 'rig' record gives daq_rate_Hz = 2000 Hz" in said
    assert "the steps' 1000 Hz is used" in said
    consts = pd.read_csv(out / "constants.csv").set_index("name")
    assert float(consts.loc["daq_rate", "value"]) == 1000.0
    assert "contradicts" in consts.loc["daq_rate", "source"]
    fv = pd.read_csv(out / "fv.csv")
    assert len(fv) >= 4
    misses = T.fv_misses(run, fv)
    assert not misses, misses


def test_a_point_at_a_current_off_its_command_is_not_ok(tmp_path_factory):
    """A coil 30 times slower than the bench's (0.25 s) and the current stepping between
    strokes: the first strokes after a step run at a current still on its way (1.4 s to
    within 5 mA of a 1.5 A step). They give no "ok" point: the regions wait for the measured
    current to settle, and a stroke that ends before it has no region and says why (a point
    of one would be "current off its command"). Every point that is "ok" holds the truth at
    its listed current, and the valve's true current over its window is that current."""
    run = runs.get("damping-2k-slow-coil", tmp_path_factory)
    out = tmp_path_factory.mktemp("cli") / "coil.analysis"
    res = run_cli("analyze", run.path, "--no-model", "--no-figures", "--out", out)
    assert res.returncode == 0, res.stderr
    fv = pd.read_csv(out / "fv.csv")
    off = fv[fv["status"] == "current off its command"]
    assert (abs(off["cvv_current_measured_A"] - off["cvv_current_A"]) > 0.01).all()
    ok = fv[T.claims_ok(fv)]
    assert len(ok) >= 4  # the strokes after the current settled
    misses = T.fv_misses(run, ok)
    assert not misses, misses
    for r in ok.itertuples():
        true = run.coil_current(np.array([r.t_start_s, r.t_end_s]))
        assert abs(true - r.cvv_current_A).max() <= 0.01, r
    said = " ".join(res.stderr.split())
    assert "the CVV was still settling after a current change" in said, said


def test_a_strut_transducer_offset_seen_at_rest_is_said_and_its_points_are_not_ok(
    tmp_path_factory,
):
    """p_strut reads 60 kPa high (a zero offset): at the rests between strokes, where no oil
    flows, it reads that much above the accumulator. Said with its size and its force (60 kPa
    · A), and no F–V point of the pressure drop is "ok"; the same run without the offset has
    no such warning and ok points within the truth's bar."""
    run = runs.get("damping-2k-p-strut-offset", tmp_path_factory)
    out = tmp_path_factory.mktemp("cli") / "offset.analysis"
    res = run_cli("analyze", run.path, "--no-model", "--no-figures", "--out", out)
    assert res.returncode == 0, res.stderr
    said = " ".join(res.stderr.split())
    m = re.search(r"at rest p_strut reads \+([\d.]+) kPa .* carries \+([\d.]+) N", said)
    assert m, said
    assert "a zero offset of p_strut" in said and "sensitivity error" not in said
    assert float(m.group(1)) == pytest.approx(60.0, rel=0.02)
    assert float(m.group(2)) == pytest.approx(60e3 * run.strut.area_m2, rel=0.02)
    fv = pd.read_csv(out / "fv.csv")
    pressure = fv[fv["force_source"] == "pressure"]
    assert len(pressure) >= 4
    assert not (pressure["status"] == "ok").any()
    assert pressure["status"].str.startswith("p_strut offset at rest").all()
    clean = runs.get("quiet-2k", tmp_path_factory)
    out = tmp_path_factory.mktemp("cli") / "clean.analysis"
    res = run_cli("analyze", clean.path, "--no-model", "--no-figures", "--out", out)
    assert res.returncode == 0, res.stderr
    assert "at rest p_strut reads" not in " ".join(res.stderr.split())
    fv = pd.read_csv(out / "fv.csv")
    assert T.claims_ok(fv).sum() >= 4
    assert not T.fv_misses(clean, fv[T.claims_ok(fv)])


def _analysed(name, tmp_path_factory):
    """(run, the command's result, its folder, what the terminal said in one line) of
    ``rigctl analyze`` of the truth run ``name``, as a user runs it; exit 0 asserted."""
    run = runs.get(name, tmp_path_factory)
    out = tmp_path_factory.mktemp("cli") / f"{name}.analysis"
    res = run_cli("analyze", run.path, "--no-model", "--no-figures", "--out", out)
    assert res.returncode == 0, res.stderr
    return run, res, out, " ".join(res.stderr.split())


def test_a_strut_transducer_reading_2_percent_high_is_a_sensitivity_error_not_an_offset(
    tmp_path_factory,
):
    """p_strut reads 2 % high: at the rests it reads above the accumulator by 2 % of the
    pressure, more at the rests of higher pressure. Said as a sensitivity error of that size
    (not an offset to zero), and no F–V point of the pressure drop is "ok"."""
    _run, _res, out, said = _analysed("damping-2k-p-strut-gain", tmp_path_factory)
    m = re.search(r"it grows with the pressure, \+([\d.]+)% of it", said)
    assert m, said
    assert float(m.group(1)) == pytest.approx(2.0, abs=0.1)
    assert "not a zero offset" in said and "zero the transducers" not in said
    fv = pd.read_csv(out / "fv.csv")
    assert not T.claims_ok(fv[fv["force_source"] == "pressure"]).any()


def test_segments_without_end_markers_end_where_the_next_started(tmp_path_factory):
    """Start markers only: each segment is taken to end where the next one started (said), so
    every region lies in its segment, labelled, and the ok points hold the truth; the last
    segment, which nothing followed, holds what was recorded after its start."""
    run, _res, out, said = _analysed("damping-2k-no-end-markers", tmp_path_factory)
    n = len(run.plan.segments)
    assert f"{n - 1} segment(s) have no end marker: each is taken to end where the next" in said
    assert "lies outside every recorded segment" not in said
    assert "has no constant-velocity region" not in said
    fv = pd.read_csv(out / "fv.csv")
    assert len(fv) >= 4 and fv["label"].notna().all() and fv["agrees_with_segment"].all()
    ok = fv[T.claims_ok(fv)]
    assert len(ok) >= 4 and not T.fv_misses(run, ok)


def _findings(out) -> str:
    return " ".join(" ".join(pd.read_csv(out / "findings.csv")["message"]).split())


def test_repeats_of_a_strut_whose_damping_falls_with_time_disagree_and_say_how_fast(
    tmp_path_factory,
):
    """Each condition twice, the damping force falling 0.5 % a second (30 % a minute, 2.3 %
    over the short run: oil warming fast): the repeats disagree beyond their ±, and the change
    with time is the truth's within its own ±; the same plan without the drift has repeats
    that agree (χ²/dof near 1: the points' standard errors are honest)."""
    said = {}
    for name in ("damping-2k-repeats-warming", "damping-2k-repeats"):
        run = runs.get(name, tmp_path_factory)
        out = tmp_path_factory.mktemp("cli") / f"{name}.analysis"
        res = run_cli("analyze", run.path, "--no-model", "--no-figures", "--out", out)
        assert res.returncode == 0, res.stderr
        said[name] = _findings(out)
    m = re.search(
        r"the repeats disagree beyond their standard errors: 4 conditions .* force changed by "
        r"([-+][\d.]+)% per minute \(± ([\d.]+)%\)",
        said["damping-2k-repeats-warming"],
    )
    assert m, said["damping-2k-repeats-warming"]
    rate, se = float(m.group(1)), float(m.group(2))
    assert abs(rate - (-30.0)) < max(3 * se, 1.5)
    m = re.search(r"the repeats agree within their standard errors: .* χ²/dof = ([\d.]+)",
                  said["damping-2k-repeats"])  # fmt: skip
    assert m and float(m.group(1)) < 2.5, said["damping-2k-repeats"]


def test_a_displacement_transducer_reading_3_percent_high_is_said(tmp_path_factory):
    """The displacement reads 3 % high (the setpoint channel is the command's): every
    measured velocity is 3 % above its setpoint's, said as a sensitivity or servo error with
    the ratio; the same plan read right agrees with its setpoint (an info, within 1 %)."""
    said = {}
    for name in ("damping-2k-displacement-gain", "damping-2k-repeats"):
        run = runs.get(name, tmp_path_factory)
        out = tmp_path_factory.mktemp("cli") / f"{name}.analysis"
        res = run_cli("analyze", run.path, "--no-model", "--no-figures", "--out", out)
        assert res.returncode == 0, res.stderr
        said[name] = _findings(out)
    pattern = (
        r"measured velocity against the setpoint's over \d+ constant-velocity regions: ([\d.]+)"
    )
    m = re.search(
        pattern + r" .* \(\+([\d.]+)%\): either the servo", said["damping-2k-displacement-gain"]
    )
    assert m, said["damping-2k-displacement-gain"]
    assert float(m.group(1)) == pytest.approx(1.03, abs=2e-3)
    m = re.search(pattern + r" ± [\d.e+-]+ of it: the displacement and the setpoint agree",
                  said["damping-2k-repeats"])  # fmt: skip
    assert m and abs(float(m.group(1)) - 1.0) < 0.01, said["damping-2k-repeats"]


def test_compare_of_runs_without_a_spring_stroke(tmp_path_factory):
    """Two damping envelopes with no stroke slow enough for a spring curve: the spring
    comparison is empty and said so by its table, not a traceback (an empty table's columns
    were objects, and their uncertainties' hypot failed)."""
    a = runs.get("damping-2k-repeats", tmp_path_factory)
    b = runs.get("damping-2k-repeats-warming", tmp_path_factory)
    out = tmp_path_factory.mktemp("cli") / "compare"
    res = run_cli("compare", a.path, b.path, "--out", out, "--no-model", "--no-figures")
    assert res.returncode == 0, res.stderr
    assert "Traceback" not in res.stderr
    spring = pd.read_csv(out / "compare_spring.csv")
    assert len(spring) == 0 and "diff_u[B]" in spring.columns
    fv = pd.read_csv(out / "compare_fv.csv")
    assert len(fv) >= 4 and (fv["diff_pct[B]"] < 0).all()  # B's damping fell with the warming


def test_an_accumulator_recorded_open_that_does_not_move_is_said(tmp_path_factory):
    """Both accumulators commanded and recorded open, valve 2 stuck closed: accumulator 2's
    oil side stays at its charge while accumulator 1's moves. Said, and no F–V point of "both"
    is ok (their downstream pressure would be the mean of the two); the same plan with both
    open says nothing of it and has ok points within the truth's bar."""
    _stuck, res, out, said = _analysed("damping-2k-both-valve2-stuck", tmp_path_factory)
    assert "accumulator 2 reads as closed while the valves are recorded open" in said, said
    fv = pd.read_csv(out / "fv.csv")
    assert len(fv) >= 4 and (fv["accumulators"] == "both").all()
    assert not T.claims_ok(fv).any()
    good = runs.get("damping-2k-both", tmp_path_factory)
    out = tmp_path_factory.mktemp("cli") / "both.analysis"
    res = run_cli("analyze", good.path, "--no-model", "--no-figures", "--out", out)
    assert res.returncode == 0, res.stderr
    assert "reads as closed" not in res.stderr
    fv = pd.read_csv(out / "fv.csv")
    ok = fv[T.claims_ok(fv)]
    assert len(ok) >= 4 and not T.fv_misses(good, ok)


def test_a_clock_step_with_the_counter_running_on_is_said_not_a_gap(tmp_path_factory):
    """The DAQ clock steps 5 ms forward at 2 s while the sample counter runs on: said as one
    step of the clock (no sample lost), not as lost samples; the same plan without it says
    nothing of the kind."""
    _run, res, out, said = _analysed("damping-2k-clock-step", tmp_path_factory)
    m = re.search(r"1 step\(s\) of the DAQ time off its period .* the largest \+([\d.]+) ms, "
                  r"the first at t = ([\d.]+) s\): a clock set or stepped", said)  # fmt: skip
    assert m, said
    assert float(m.group(1)) == pytest.approx(5.0, abs=0.01)
    assert float(m.group(2)) == pytest.approx(2.0, abs=0.01)
    assert "samples lost" not in said
    clean = runs.get("damping-2k-p-strut-offset", tmp_path_factory)
    out = tmp_path_factory.mktemp("cli") / "clean.analysis"
    res = run_cli("analyze", clean.path, "--no-model", "--no-figures", "--out", out)
    assert "of the DAQ time off its period" not in res.stderr


def test_a_strut_pressure_saturating_below_its_range_is_said(tmp_path_factory):
    """The strut pressure's amplifier stops at 9 MPa (its range is wider): the many readings
    at that one value, where the noise stops, are said as a saturation with the value; the
    same plan read in full says nothing of it."""
    _run, res, out, said = _analysed("damping-2k-p-strut-saturates", tmp_path_factory)
    m = re.search(r"p_strut: (\d+) readings at its largest value ([\d.e+]+) .* saturating", said)
    assert m, said
    assert float(m.group(2)) == pytest.approx(9.0e6, rel=1e-3) and int(m.group(1)) >= 20
    clean = runs.get("damping-2k-p-strut-offset", tmp_path_factory)
    out = tmp_path_factory.mktemp("cli") / "clean.analysis"
    res = run_cli("analyze", clean.path, "--no-model", "--no-figures", "--out", out)
    assert "saturating" not in res.stderr

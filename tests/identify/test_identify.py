"""`rigctl identify` on runs of the simulated bench whose true strut we set.

The rig file's [sim.truth] makes the simulated strut differ from the nominal model in every
group identified (gas charge and τ, friction, blow-off preloads, the parallel orifice). Three
short procedures excite the groups (spring strokes at three speeds with holds; friction strokes
at the peak velocity and fast cycles; F–V sweeps through the blow-off knees at two currents),
run through `rigctl run` as a user does. The identified values are compared with the truth of
the rig file (and of the run's own ``sim_truth`` record), never with an earlier output of
identify, at the tolerances of issue 11: τ ±10 %, charge pressure ±0.5 %, friction ±10 N,
blow-off opening pressure ±3 %, CVV area ±3 %; and the truth must lie in each 95 % interval.

Only [sim.truth] is set in the test's rig file (every other [sim.*] section is left out): the
simulated strut is then the reference model with the true parameters, so the identified values
can be held to the truth itself. The runs are made once per session.
"""

from __future__ import annotations

import csv
import math
import re
from pathlib import Path

import pytest

from rigctl.analysis.model_comparison import params_from_record
from rigctl.model.damping import blowoff_pressure, cvv_area
from rigctl.model.params import StrutParams
from rigctl.recording import load_run
from rigctl.rig.config import default_rig_path
from tests.conftest import run_cli
from tests.identify._procedures import SPRING_STROKES

pytestmark = pytest.mark.slow

TRUTH = {
    "acc1_charge_pressure_Pa": 6.30e6,
    "acc2_charge_pressure_Pa": 6.62e6,
    "thermal_time_constant_s": 5.2,
    "blowoff_parallel_area_m2": 1.40e-6,
    "blowoff_preload_compression_m": 0.55e-3,
    "blowoff_preload_rebound_m": 0.46e-3,
    "friction_static_compression_N": 112.0,
    "friction_static_rebound_N": 140.0,
    "friction_dynamic_compression_N": 34.0,
    "friction_dynamic_rebound_N": 74.0,
}

GAS = (
    """
name = "id-gas"
description = "Spring strokes at three speeds with holds, each accumulator"
start_mm = 0
"""
    + SPRING_STROKES
)

FRICTION = """
name = "id-friction"
description = "Slow strokes at the friction peak and fast cycles, accumulator 2"
start_mm = 0
[defaults]
accel_m_s2 = 0.5
dwell_s = 0.3
cvv_current_A = 1.5
accumulators = "2"
[[step]]
kind = "sweep"
label = "friction"
between_mm = [-10, 10]
velocity_mm_s = [5, 15]
[[step]]
kind = "cycle"
label = "dynamic friction"
between_mm = [-15, 15]
velocity_mm_s = 300
accel_m_s2 = 25.0
repeat = 2
"""

FV = """
name = "id-fv"
description = "F-V points at two CVV currents, three or more velocities each side of the knees"
start_mm = 0
[defaults]
accel_m_s2 = 30.0
dwell_s = 0.2
accumulators = "both"
[[step]]
kind = "sweep"
label = "fv"
between_mm = [-45, 45]
velocity_mm_s = [30, 50, 80, 150, 250, 350, 600, 800, 1000]
cvv_current_A = [0.0, 0.6]
order = ["accumulators", "cvv_current", "velocity"]
"""

OTHER_RIG = """
name = "id-other"
description = "A short stroke on another rig"
start_mm = 0
[defaults]
accel_m_s2 = 5.0
dwell_s = 0.2
cvv_current_A = 1.5
accumulators = "1"
[[step]]
kind = "cycle"
label = "stroke"
between_mm = [-5, 5]
velocity_mm_s = 50
"""


def _rig_file(path: Path, name: str | None = None) -> Path:
    text = default_rig_path().read_text()
    head, rest = text.split("[sim.truth]", 1)
    _, after = rest.split("\n[actuator]", 1)
    if name is not None:
        head = head.replace('name = "4S4-CVD prototype, thesis set-up 2"', f'name = "{name}"')
        assert name in head
    truth = "\n".join(f"{k} = {v!r}" for k, v in TRUTH.items())
    path.write_text(f"{head}[sim.truth]\n{truth}\n\n[actuator]{after}")
    return path


def _run(tmp: Path, name: str, procedure: str, seed: int, rig: Path) -> Path:
    """``rigctl run`` of ``procedure`` (in this interpreter, run_cli); the recorded file."""
    proc = tmp / f"{name}.toml"
    proc.write_text(procedure)
    r = run_cli(
        "run", proc, "--rig", rig, "--out", tmp / name, "--seed", str(seed), "--no-progress"
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    return sorted((tmp / name).glob("*.mcap"))[-1]


@pytest.fixture(scope="session")
def sim_runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("identify")
    rig = _rig_file(tmp / "rig.toml")
    other = _rig_file(tmp / "other-rig.toml", name="another bench")
    # one after another in this process: a subprocess would spend ~3 s of CPU importing and
    # loading the compiled model again
    return {
        "gas": _run(tmp, "gas", GAS, 3, rig),
        "friction": _run(tmp, "friction", FRICTION, 4, rig),
        "fv": _run(tmp, "fv", FV, 5, rig),
        "other": _run(tmp, "other", OTHER_RIG, 6, other),
    }


@pytest.fixture(scope="session")
def identified(sim_runs, tmp_path_factory):
    out = tmp_path_factory.mktemp("identified") / "strut.toml"
    res = run_cli("identify", sim_runs["gas"], sim_runs["friction"], sim_runs["fv"], "--out", out)
    assert res.returncode == 0, res.stderr + res.stdout
    with (out.parent / "strut.identify" / "parameters.csv").open() as fh:
        rows = {r["parameter"]: r for r in csv.DictReader(fh)}
    return out, rows, res.stdout


def _truth() -> StrutParams:
    return StrutParams().replace(TRUTH)


def test_the_runs_simulated_our_truth(sim_runs):
    # the truth is the run's own record of what it simulated, not only what the test wrote
    recorded = params_from_record(load_run(sim_runs["gas"]).metadata["sim_truth"])
    for k, v in TRUTH.items():
        assert getattr(recorded, k) == pytest.approx(v)


def _check(rows, name, true, *, rel=None, abs_=None, min_n=2):
    """``min_n``: the fewest of what the row's n counts (``n_of``) it may rest on."""
    row = rows[name]
    assert row["status"] == "identified", row
    value, low, high = float(row["value"]), float(row["ci95_low"]), float(row["ci95_high"])
    assert value == pytest.approx(true, rel=rel, abs=abs_), row
    assert low <= true <= high, row  # the truth inside the 95 % interval
    assert float(row["se"]) > 0 and int(row["n"]) >= min_n and row["runs"]


def test_gas_charge_and_thermal_time_constant(identified):
    _, rows, _ = identified
    _check(rows, "acc1_charge_pressure_Pa", TRUTH["acc1_charge_pressure_Pa"], rel=0.005)
    _check(rows, "acc2_charge_pressure_Pa", TRUTH["acc2_charge_pressure_Pa"], rel=0.005)
    _check(rows, "thermal_time_constant_s", TRUTH["thermal_time_constant_s"], rel=0.10)
    assert "kPa of the gas pressures" in rows["thermal_time_constant_s"]["residual"]


def test_friction_static_and_dynamic(identified):
    _, rows, _ = identified
    for name in (
        "friction_static_compression_N",
        "friction_static_rebound_N",
        "friction_dynamic_compression_N",
        "friction_dynamic_rebound_N",
    ):
        _check(rows, name, TRUTH[name], abs_=10.0)


def test_blowoff_opening_pressure(identified):
    _, rows, _ = identified
    truth = _truth()
    k, am = truth.blowoff_spring_rate_N_m, truth.blowoff_seat_area_m2
    for direction in ("compression", "rebound"):
        name = f"blowoff_preload_{direction}_m"
        # opening pressure, eq. 4.4 by hand: K · preload / A_m
        true_p = k * TRUTH[name] / am
        assert true_p == pytest.approx(blowoff_pressure(k, TRUTH[name], am))
        identified_p = k * float(rows[name]["value"]) / am
        assert identified_p == pytest.approx(true_p, rel=0.03)
        # n counts knees: one knee (a direction resolved at one current) carries the
        # analysis' own interval of it
        _check(rows, name, TRUTH[name], rel=0.03, min_n=1)


def test_cvv_areas(identified):
    _, rows, _ = identified
    truth = _truth()
    for current in (0.6,):
        row = rows[f"cvv_area_at_{current:g}A_m2"]
        true = float(cvv_area(current, truth))
        assert float(row["value"]) == pytest.approx(true, rel=0.03)
        assert float(row["ci95_low"]) <= true <= float(row["ci95_high"])
    _check(rows, "blowoff_parallel_area_m2", TRUTH["blowoff_parallel_area_m2"], rel=0.03)


def test_parameter_file_is_what_params_reads(identified):
    out, rows, _ = identified
    params = StrutParams.from_toml(out)
    for name, row in rows.items():
        if row["status"] == "identified" and name in StrutParams.specs():
            assert getattr(params, name) == pytest.approx(float(row["value"]))
    text = out.read_text()
    # what the runs do not determine is said, and stays nominal
    assert "cvv_area_c3_m2_A3: stays nominal" in text
    assert params.cvv_area_c3_m2_A3 == StrutParams().cvv_area_c3_m2_A3
    corr = (out.parent / "strut.identify" / "correlations.csv").read_text()
    assert "gas,acc1_charge_pressure_Pa,thermal_time_constant_s," in corr
    # the model commands take it as every other parameter file
    res = run_cli("model", "params", "--params", out)
    assert res.returncode == 0, res.stderr


def test_report_shows_each_fit(identified):
    out, rows, stdout = identified
    report = out.parent / "strut.identify" / "report.html"
    assert f"report: {report}" in stdout
    text = report.read_text()
    for group in ("gas", "friction", "blowoff", "cvv"):
        assert f"<h2>{group}: " in text
    # data, identified and nominal model, residuals: one figure pair per fit drawn
    assert "accumulator 1 gas pressure" in text and "friction of each constant-velocity" in text
    assert "F–V points at 0.6 A" in text
    assert text.count("<svg") >= 8 and "measured - identified" in text
    assert "figure not drawn" not in text
    # the table beside the figures is the parameter file's
    value = float(rows["thermal_time_constant_s"]["value"])
    assert f"<td>thermal_time_constant_s</td><td>{value:.6g}</td>" in text


def test_runs_of_another_rig_are_refused(sim_runs, tmp_path):
    out = tmp_path / "strut.toml"
    res = run_cli("identify", sim_runs["gas"], sim_runs["other"], "--out", out)
    assert res.returncode == 2
    assert "runs of another rig" in res.stderr and "another bench" in res.stderr
    assert "Traceback" not in res.stderr
    assert not out.exists()


def test_group_not_excited_is_stated_and_nothing_written(sim_runs, tmp_path):
    # the friction run has no blow-off knee: asking for blow-off only identifies nothing
    out = tmp_path / "strut.toml"
    res = run_cli("identify", sim_runs["friction"], "--only", "blowoff", "--out", out)
    assert res.returncode == 2, res.stdout
    assert "blowoff: not excited" in res.stdout
    assert "nothing identified" in res.stderr
    assert not out.exists()


def test_fix_holds_a_parameter_and_bad_fix_is_refused(gas_run, sim_runs, tmp_path):
    from rigctl.identify import Identification, _gas, write_results

    fixed = {"thermal_time_constant_s": 5.2}
    gas = _gas.identify_gas(gas_run, fixed)
    assert "thermal_time_constant_s" not in [e.name for e in gas.estimates]
    result = Identification([gas_run[0].name], gas_run[0].nominal, "test", [gas], fixed)
    out = tmp_path / "strut.toml"
    write_results(result, out)
    params = StrutParams.from_toml(out)
    assert params.thermal_time_constant_s == 5.2
    assert "fixed by --fix" in out.read_text()
    assert params.acc1_charge_pressure_Pa == pytest.approx(
        TRUTH["acc1_charge_pressure_Pa"], rel=0.005
    )
    from rigctl.errors import RigctlError
    from rigctl.identify import parse_fix

    for bad, words in (
        ("thermal_time_constant_s", "NAME=VALUE"),
        ("no_such_parameter=1", "unknown parameter"),
        ("thermal_time_constant_s=-1", "outside the parameter's range"),
        ("thermal_time_constant_s=fast", "not a number"),
    ):
        with pytest.raises(RigctlError, match=words) as info:
            parse_fix([bad])
        assert info.value.exit_code == 2
    fresh = tmp_path / "fresh.toml"  # (an existing --out is refused before anything else)
    res = run_cli("identify", sim_runs["gas"], "--fix", "tau=1", "--out", fresh)
    assert res.returncode == 2 and "unknown parameter" in res.stderr and "tau" in res.stderr
    res = run_cli("identify", sim_runs["gas"], "--only", "tyre", "--out", fresh)
    assert res.returncode == 2 and "unknown group" in res.stderr and "sv10, oil" in res.stderr


@pytest.fixture(scope="session")
def gas_run(sim_runs):
    """The spring run read and analysed once, for the tests that change the fit's settings."""
    from rigctl.identify._runs import load_runs

    runs, _ = load_runs([sim_runs["gas"]])
    return runs


def test_a_parameter_at_its_bound_stays_nominal(gas_run, monkeypatch):
    # bounds that exclude the true τ (5.2 s; nominal 6.5 s, allowed 6.0-7.0 s): the fit runs
    # to the bound, and the result says so instead of writing the bound as identified
    from rigctl.identify import _gas

    monkeypatch.setitem(_gas.BOUNDS, "thermal_time_constant_s", (6.0 / 6.5, 7.0 / 6.5))
    gas = _gas.identify_gas(gas_run, {})
    assert "thermal_time_constant_s" not in [e.name for e in gas.estimates]
    stuck = [u for u in gas.undetermined if u.name == "thermal_time_constant_s"]
    assert stuck and "bound" in stuck[0].reason and stuck[0].nominal == 6.5
    assert gas.status == "partial"


def test_a_fit_that_does_not_converge_writes_no_value(gas_run, monkeypatch):
    from rigctl.identify import _gas

    monkeypatch.setattr(_gas, "MAX_NFEV", 2)
    gas = _gas.identify_gas(gas_run, {})
    assert gas.status == "refused" and "did not converge" in gas.message
    assert gas.estimates == []


def test_zero_current_area_carries_its_standard_error(identified):
    _out, _rows, stdout = identified
    words = " ".join(stdout.split())
    assert re.search(
        r"C_d\*A_p = A_tot\(0 A\) = [\d.]+ mm2 \(SE [\d.e+-]+ mm2, \d+ points\)", words
    )


ACC1_ONLY = """
name = "id-acc1"
description = "Accumulator 1 stroked slow and fast; accumulator 2 closed and at rest throughout"
start_mm = 0
[defaults]
accel_m_s2 = 5.0
dwell_s = 2.0
cvv_current_A = 1.5
accumulators = "1"
[[step]]
kind = "cycle"
label = "accumulator 1 slow"
between_mm = [-30, 30]
velocity_mm_s = 20
[[step]]
kind = "cycle"
label = "accumulator 1 fast"
between_mm = [-30, 30]
velocity_mm_s = 200
"""


def test_a_closed_accumulator_off_its_nominal_charge_does_not_veto_the_other(sim_runs, tmp_path):
    """A run on accumulator 1 alone, accumulator 2 closed and at rest at its true charge
    (6.62 MPa against the nominal 6.5): its gas reading misses the nominal by 120 kPa, a
    constant the runs do not excite. It must not make the model 'unable to follow' the run:
    accumulator 1's charge is identified and holds the truth, accumulator 2's stays nominal."""
    from rigctl.identify import identify

    rig = sorted(sim_runs["gas"].parents[1].glob("rig.toml"))[0]
    run = _run(tmp_path, "acc1", ACC1_ONLY, 11, rig)
    result = identify([run], only=("gas",))
    (gas,) = [g for g in result.groups if g.group == "gas"]
    est = {e.name: e for e in gas.estimates}
    assert not gas.left_out, gas.left_out  # (it was left out: "the model cannot follow")
    e = est["acc1_charge_pressure_Pa"]
    assert e.low <= TRUTH["acc1_charge_pressure_Pa"] <= e.high, (e.value, e.low, e.high)
    assert "acc2_charge_pressure_Pa" in {u.name for u in gas.undetermined}


#: what each group's counts count (``Estimate.n_of``), as parameters.csv writes them
N_OF = {
    "acc1_charge_pressure_Pa": "gas-pressure readings",
    "acc2_charge_pressure_Pa": "gas-pressure readings",
    "thermal_time_constant_s": "gas-pressure readings",
    "friction_static_compression_N": "breakaways",
    "friction_static_rebound_N": "breakaways",
    "friction_dynamic_compression_N": "constant-velocity regions",
    "friction_dynamic_rebound_N": "constant-velocity regions",
    "blowoff_opening_compression_Pa": "knees",
    "blowoff_opening_rebound_Pa": "knees",
    "blowoff_preload_compression_m": "knees",
    "blowoff_preload_rebound_m": "knees",
    "blowoff_area_compression_m2": "F–V points",
    "blowoff_area_rebound_m2": "F–V points",
    "blowoff_parallel_area_m2": "F–V points",
    "cvv_area_at_0.6A_m2": "F–V points",
    # the gas and friction runs' strokes at 1.5 A, below the knee
    "cvv_area_at_1.5A_m2": "F–V points",
}


def test_each_count_says_what_it_counts(identified, sim_runs):
    """Every row of parameters.csv says what its n counts, and n is that count: the gas fit's
    readings (every 8th sample of each gas channel of the runs it used, counted in the recorded
    files), the static friction's breakaways (one per gentle stroke from rest: the friction
    run's two sweep velocities, each stroked once each way), the opening pressure's knees (at
    most one per direction and CVV current of the F–V sweep, two currents, each fitted to its
    nine velocities), the dynamic friction's constant-velocity regions (the analysis' friction
    table, faster than 40 mm/s)."""
    from rigctl.identify._runs import load_runs

    out, rows, stdout = identified
    for name, row in rows.items():
        if row["status"] == "nominal":
            assert (row["n"], row["n_of"]) == ("0", "none used (nominal)"), row
        elif row["status"] != "fixed":
            assert row["n_of"] == N_OF[name], row
            assert int(row["n"]) > 0
    assert {n for n, r in rows.items() if r["status"] != "nominal"} == set(N_OF)
    by_name = {p.name: p for p in sim_runs.values()}
    readings = 0
    for run in rows["thermal_time_constant_s"]["runs"].split(";"):
        s = load_run(by_name[run]).samples
        readings += sum(int(s[f"p_acc{k}_gas"].iloc[::8].notna().sum()) for k in (1, 2))
    assert int(rows["thermal_time_constant_s"]["n"]) == readings
    for direction in ("compression", "rebound"):
        # FRICTION: velocity_mm_s = [5, 15] at 0.5 m/s², each a stroke from rest each way
        assert int(rows[f"friction_static_{direction}_N"]["n"]) == 2
        # FV: cvv_current_A = [0.0, 0.6], accumulators "both": a knee per current at most,
        # each from the nine velocities of the sweep (less those not "ok"; two per branch at
        # least, ``MIN_POINTS_PER_BRANCH``)
        knees = int(rows[f"blowoff_opening_{direction}_Pa"]["n"])
        assert 1 <= knees <= 2 and int(rows[f"blowoff_preload_{direction}_m"]["n"]) == knees
        residual = rows[f"blowoff_opening_{direction}_Pa"]["residual"]
        points = int(re.search(r"; (\d+) F–V points in their fits", residual)[1])
        assert 6 * knees <= points <= 9 * knees  # at most the sweep's nine per knee
        if knees == 1:
            assert residual.startswith("one knee (")
        else:
            assert f"between {knees} knees (" in residual
    assert int(rows["blowoff_opening_compression_Pa"]["n"]) == 2  # both currents resolve it
    runs, _ = load_runs([sim_runs["gas"], sim_runs["friction"], sim_runs["fv"]])
    nominal = runs[0].nominal
    v_p, v_d = nominal.friction_peak_velocity_m_s, nominal.friction_decay_velocity_m_s
    for direction in ("compression", "rebound"):
        row = rows[f"friction_dynamic_{direction}_N"]
        # regions past 40 mm/s and v_p; where the runs refuse the look-up's decay (the note
        # says so: these runs' strut decays faster), only those where exp(-(v - v_p)/v_d) has
        # fallen under 1 %: v > v_p + v_d·ln 100
        slowest = max(0.04, v_p)
        if "where the decay leaves under 1%" in row["note"]:
            slowest = v_p + v_d * math.log(100.0)
        fast = 0
        for run in runs:
            fr = run.analysis.friction
            if fr is None or not len(fr):
                continue
            speed = fr["velocity_m_s"].abs()
            fast += int(((fr["direction"] == direction) & (speed > slowest)).sum())
        assert int(row["n"]) == fast > 2
        samples = int(re.search(r"; (\d+) samples in the regions", row["residual"])[1])
        assert samples > 50 * fast
        breakaways = sum(
            int(((b["direction"] == direction) & b["resolved"].astype(bool)).sum())
            for b in (r.analysis.breakaways for r in runs)
            if len(b)
        )
        assert breakaways == int(rows[f"friction_static_{direction}_N"]["n"])
        knees = sum(
            int(((k["direction"] == direction) & (k["status"] == "ok")).sum())
            for k in (r.analysis.blowoff for r in runs)
            if k is not None and len(k)
        )
        assert knees == int(rows[f"blowoff_opening_{direction}_Pa"]["n"])
    # the console's table: the count and its short form, spelled out under the table
    said = " ".join(stdout.split())
    assert "n counts: rdg = gas-pressure readings" in said
    assert re.search(r"blowoff_opening_compression_Pa .* 2 knees", stdout)
    report = (out.parent / "strut.identify" / "report.html").read_text()
    assert "<td>2 knees</td>" in report and "<td>2 breakaways</td>" in report

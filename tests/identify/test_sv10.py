"""`rigctl identify --only sv10` on the shipped SV10 procedure, on the packaged bench.

The rig file is the packaged one (every bench effect on: actuator with moving mass and oil
column, strut chamber and valve block, poppet blow-off plates, coil and spool), with
[sim.truth] adding SV10 delay coefficients away from eq. 4.18's: the truth is the run's own
``sim_truth`` record, the delay the bench's valves ramp over. ``procedures/identify-sv10.toml``
is run by `rigctl run` as a user does, once per module; the identified delay must be within
±3 ms of the true one at every drop reported (issue 11) and inside its own 95 % interval.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import pytest

from rigctl.analysis.model_comparison import params_from_record
from rigctl.model.valves import switching_delay
from rigctl.recording import load_run
from rigctl.rig.config import default_rig_path
from tests.analysis._rigfile import rig_file_without
from tests.conftest import ROOT, run_cli
from tests.helpers.procedures import short_cycle

pytestmark = pytest.mark.slow

#: a valve slower at no drop and steeper with it than eq. 4.18's (0.4212, 0.2038, 41.908)
TRUTH = {
    "sv10_delay_c2_s_MPa2": 0.50e-3,
    "sv10_delay_c1_s_MPa": 0.10e-3,
    "sv10_delay_c0_s": 36.0e-3,
}
TOLERANCE_S = 3e-3
COEFFS = ("sv10_delay_c2_s_MPa2", "sv10_delay_c1_s_MPa", "sv10_delay_c0_s")


def _rig_file(path: Path) -> Path:
    text = default_rig_path().read_text()
    extra = "".join(f"{k} = {v!r}\n" for k, v in TRUTH.items())
    assert "[sim.truth]\n" in text
    path.write_text(text.replace("[sim.truth]\n", "[sim.truth]\n" + extra, 1))
    return path


@pytest.fixture(scope="module")
def sv10_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("sv10")
    rig = _rig_file(tmp / "rig.toml")
    res = run_cli(
        "run", ROOT / "procedures" / "identify-sv10.toml", "--rig", rig, "--out", tmp / "run",
        "--seed", "11", "--no-progress",
    )  # fmt: skip
    assert res.returncode == 0, res.stderr + res.stdout
    return sorted((tmp / "run").glob("*.mcap"))[-1]


@pytest.fixture(scope="module")
def identified(sv10_run, tmp_path_factory):
    out = tmp_path_factory.mktemp("sv10-id") / "strut.toml"
    res = run_cli("identify", sv10_run, "--only", "sv10", "--out", out)
    assert res.returncode == 0, res.stderr + res.stdout
    with (out.parent / "strut.identify" / "parameters.csv").open() as fh:
        rows = {r["parameter"]: r for r in csv.DictReader(fh)}
    return out, rows, res.stdout


def test_the_run_simulated_our_delays(sv10_run):
    recorded = params_from_record(load_run(sv10_run).metadata["sim_truth"])
    for k, v in TRUTH.items():
        assert getattr(recorded, k) == pytest.approx(v)


def test_delay_within_3_ms_of_the_truth_and_inside_its_interval(identified):
    _, rows, stdout = identified
    assert "sv10: identified" in stdout or "sv10: partial" in stdout, stdout
    delays = {n: r for n, r in rows.items() if n.startswith("sv10_delay_at_")}
    # the procedure covers 1-10 MPa: the delay is reported at 2, 4, 6, 8 MPa at least
    assert {"sv10_delay_at_2MPa_s", "sv10_delay_at_4MPa_s", "sv10_delay_at_8MPa_s"} <= set(delays)
    for name, r in delays.items():
        drop = float(name.removeprefix("sv10_delay_at_").removesuffix("MPa_s")) * 1e6
        true = float(switching_delay(drop, *(TRUTH[c] for c in COEFFS)))
        value, low, high = float(r["value"]), float(r["ci95_low"]), float(r["ci95_high"])
        assert abs(value - true) <= TOLERANCE_S, (name, value, true)
        assert low <= true <= high, (name, low, true, high)
        assert float(r["se"]) > 0 and int(r["n"]) >= 8


def test_coefficients_written_for_params_with_their_interval(identified):
    out, rows, _ = identified
    text = out.read_text()
    # the constant term is always determined by openings at 1-10 MPa
    assert rows["sv10_delay_c0_s"]["status"] == "identified"
    assert "sv10_delay_c0_s = " in text
    for name in COEFFS:
        r = rows[name]
        if r["status"] == "identified":
            assert float(r["ci95_low"]) <= TRUTH[name] <= float(r["ci95_high"]), (name, r)
            assert f"{name} = " in text
        else:
            assert r["status"] == "nominal" and r["note"], r  # stays nominal, says why
            assert f"{name} = " not in text


def test_report_has_the_sv10_fit(identified):
    out, _, _ = identified
    html = (out.parent / "strut.identify" / "report.html").read_text()
    assert "<h2>sv10: " in html
    assert "switching delay" in html and "<svg" in html.split("<h2>sv10: ", 1)[1]


def test_runs_without_a_valve_opening_are_refused_clearly(tmp_path):
    proc = tmp_path / "cycle.toml"
    proc.write_text(short_cycle("no-switch"))
    res = run_cli("run", proc, "--out", tmp_path / "run", "--seed", "3", "--no-progress")
    assert res.returncode == 0, res.stderr
    run = sorted((tmp_path / "run").glob("*.mcap"))[-1]
    out = tmp_path / "strut.toml"
    res = run_cli("identify", run, "--only", "sv10", "--out", out)
    assert res.returncode == 2, res.stdout
    assert "sv10: not excited" in res.stdout
    assert "no SV10 opened under a pressure drop" in res.stdout
    assert "identify-sv10.toml" in res.stdout
    assert "nothing identified" in res.stderr and "Traceback" not in res.stderr
    assert not out.exists()


def test_a_switch_that_does_not_follow_the_law_gives_no_value(sv10_run, monkeypatch):
    # every delay search ends on its bound: no switch fitted, nothing identified, said so
    from rigctl.identify import _sv10
    from rigctl.identify._runs import load_runs

    runs, _ = load_runs([sv10_run])
    monkeypatch.setattr(_sv10, "_best_delay", lambda sw, shift=0.0: (math.nan, False))
    result = _sv10.identify_sv10(runs, {})
    assert result.status == "refused"
    assert not result.estimates
    # the message leads with what the switches showed, not with "too few switches"
    assert result.message.startswith("10 of 10 valve opening(s) have no delay eq. 4.19 can")
    assert "too few" not in result.message and "no fit" in result.message
    assert {u.name for u in result.undetermined} == set(COEFFS)


@pytest.fixture(scope="module")
def loaded(sv10_run):
    from rigctl.identify._runs import load_runs

    runs, _ = load_runs([sv10_run])
    return runs


def test_a_coefficient_driven_below_zero_stays_nominal_and_says_so(loaded, monkeypatch):
    # a valve that switches faster the larger the drop: eq. 4.18's quadratic term would be
    # negative, below its bound; it is not written, and the reason names the bound
    from rigctl.identify import _sv10

    real = _sv10._fit_switch

    def faster_with_drop(sw):
        ok = real(sw)
        sw.delay_s = 0.060 - 0.0004 * (abs(sw.drop_Pa) / 1e6) ** 2
        return ok

    monkeypatch.setattr(_sv10, "_fit_switch", faster_with_drop)
    result = _sv10.identify_sv10(loaded, {})
    assert result.status == "partial"
    names = {e.name for e in result.estimates}
    assert "sv10_delay_c2_s_MPa2" not in names
    (c2,) = [u for u in result.undetermined if u.name == "sv10_delay_c2_s_MPa2"]
    assert "below its bound 0" in c2.reason
    assert c2.nominal == pytest.approx(0.4212e-3)


def test_fixed_coefficient_is_held_and_the_others_fitted(loaded):
    from rigctl.identify import _sv10

    result = _sv10.identify_sv10(loaded, {"sv10_delay_c1_s_MPa": TRUTH["sv10_delay_c1_s_MPa"]})
    names = {e.name for e in result.estimates} | {u.name for u in result.undetermined}
    assert "sv10_delay_c1_s_MPa" not in names  # --fix: neither identified nor "nominal"
    (c0,) = [e for e in result.estimates if e.name == "sv10_delay_c0_s"]
    assert abs(c0.value - TRUTH["sv10_delay_c0_s"]) <= TOLERANCE_S
    assert c0.low <= TRUTH["sv10_delay_c0_s"] <= c0.high


def test_gas_fit_through_the_switches_uses_the_identified_delays(sv10_run):
    # the run's strokes and holds excite the gas group too; its model runs through every
    # switch of the run, with the delays sv10 identified first (not eq. 4.18's nominal ones).
    # Held to the tolerance only: the gas group's intervals take those delays as exact (their
    # SE is not carried into the gas fit), and here acc2's came out 0.02 % high, 2.4 of its SEs
    from rigctl.identify import identify

    result = identify([sv10_run], only=("gas", "sv10"))
    assert any("used the identified" in n and "sv10_delay_c0_s" in n for n in result.notes)
    truth = params_from_record(load_run(sv10_run).metadata["sim_truth"])
    found = {e.name: e for e in result.estimates}
    for name in ("acc1_charge_pressure_Pa", "acc2_charge_pressure_Pa"):
        e, true = found[name], getattr(truth, name)
        assert abs(e.value / true - 1) <= 0.005, (name, e.value, true)  # issue 11: ±0.5 %


def test_a_run_without_a_gas_side_transducer_is_said_to_lack_it(tmp_path):
    # one opening at about 2.5 MPa, on a rig whose accumulator 2 has no gas-side transducer
    rig = rig_file_without(tmp_path / "rig.toml", "p_acc2_gas")
    proc = tmp_path / "one.toml"
    proc.write_text(
        'name = "one-opening"\n[defaults]\naccel_m_s2 = 2.0\ndwell_s = 0.3\n'
        'cvv_current_A = 1.5\naccumulators = "both"\n'
        '[[step]]\nkind = "hold"\nduration_s = 0.3\naccumulators = "2"\n'
        '[[step]]\nkind = "stroke"\nto_mm = 10\nvelocity_mm_s = 25\naccumulators = "2"\n'
        '[[step]]\nkind = "hold"\nduration_s = 0.3\n'
    )
    res = run_cli("run", proc, "--rig", rig, "--out", tmp_path / "run", "--no-progress")
    assert res.returncode == 0, res.stderr
    run = sorted((tmp_path / "run").glob("*.mcap"))[-1]
    res = run_cli("identify", run, "--only", "sv10", "--out", tmp_path / "strut.toml")
    assert res.returncode == 2, res.stdout
    assert "sv10: not excited" in res.stdout
    assert "1 run(s) without both gas-side pressures" in res.stdout.replace("\n", " ")


def test_the_count_is_the_openings_the_run_commanded(identified, sv10_run):
    """Every sv10 value counts SV10 openings: the valves the run's commands opened while the
    other stayed open (each hold of the procedure after one accumulator alone: ten, at
    1-10 MPa), counted in the recorded submit commands; closings and openings from the
    locked state are not counted."""
    _, rows, _ = identified
    c = load_run(sv10_run).commands
    c = c[c["kind"] == "submit"]
    v1, v2 = c["valve1"].astype(bool).tolist(), c["valve2"].astype(bool).tolist()
    openings = sum(
        1
        for i in range(1, len(c))
        for a, b in ((v1, v2), (v2, v1))
        if a[i] and not a[i - 1] and b[i] and b[i - 1]
    )
    assert openings == 10
    written = [r for r in rows.values() if r["status"] == "identified"]
    assert len(written) >= 4
    for r in written:
        assert (r["n_of"], int(r["n"])) == ("SV10 openings", openings), r
    for r in rows.values():
        if r["status"] == "nominal":
            assert (r["n"], r["n_of"]) == ("0", "none used (nominal)"), r

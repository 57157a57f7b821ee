"""Coverage of `rigctl identify` over struts it has not seen: several seeds of the truth draw.

Each seed's rig file asks the simulated bench for a strut drawn at random around the nominal
one (``[sim] truth_draw_seed``, ``rigctl.rig.truth.draw``: charges ±3 %, τ ±35 %, friction
±30 %, blow-off and orifices ±5-10 %, the CVV curve ±5 %), with only that section under [sim]:
the bench's strut is then the reference model with the drawn parameters, behind the sensors
(noise, filters, ADC), so the drawn values are the truth to hold the identified ones to. One
short run per seed (spring strokes with holds, slow friction strokes from rest at 0.5 m/s², two
each way at 5 and 10 mm/s: the breakaways the static friction is measured from, an F–V sweep
through the blow-off knees at 0 and 0.6 A), made by `rigctl run` as a user does (in the test's own
interpreter), once per session.

What is checked, at the tolerances of issue 11 (τ ±10 %, charge pressure ±0.5 %, friction
±10 N, blow-off opening pressure ±3 %, CVV area ±3 % at each current, the parallel orifice
±3 %): every identified value of every seed within its tolerance of the truth, and the truth
inside the value's own 95 % interval in at least 90 % of all (seed, parameter) cases. The
truth is the run's own ``sim_truth`` record (checked against ``draw(seed)``), never an earlier
output of identify.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rigctl.analysis.model_comparison import params_from_record
from rigctl.model.damping import cvv_area
from rigctl.model.params import StrutParams
from rigctl.model.valves import switching_delay
from rigctl.recording import load_run
from rigctl.rig.config import default_rig_path
from rigctl.rig.truth import draw
from tests.conftest import ROOT, run_cli
from tests.identify._procedures import SPRING_STROKES

pytestmark = pytest.mark.slow

SEEDS = (1, 2, 3, 4)

#: at least this share of all (seed, parameter) intervals must hold the truth
COVERAGE = 0.90

PROCEDURE = (
    """
name = "id-coverage"
description = "Spring strokes with holds, slow friction strokes, F-V through the knees"
start_mm = 0
"""
    + SPRING_STROKES
    + """[[step]]
kind = "sweep"
label = "friction"
between_mm = [-6, 6]
velocity_mm_s = [5, 10]
accumulators = "2"
accel_m_s2 = 0.5
dwell_s = 0.3
[[step]]
kind = "sweep"
label = "fv"
between_mm = [-45, 45]
velocity_mm_s = [30, 50, 80, 150, 250, 350, 600, 800, 1000]
cvv_current_A = [0.0, 0.6]
accumulators = "both"
accel_m_s2 = 30.0
dwell_s = 0.2
order = ["accumulators", "cvv_current", "velocity"]
"""
)


def _rig_file(path: Path, seed: int) -> Path:
    """The packaged rig with [sim] reduced to a seeded truth draw (no other bench effect)."""
    text = default_rig_path().read_text()
    head, rest = text.split("\n[sim]\n", 1)
    _, after = rest.split("\n[actuator]", 1)
    path.write_text(f"{head}\n[sim]\nseed = {seed}\ntruth_draw_seed = {seed}\n\n[actuator]{after}")
    return path


@pytest.fixture(scope="session")
def coverage_runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("coverage")
    proc = tmp / "coverage.toml"
    proc.write_text(PROCEDURE)
    runs: dict[int, Path] = {}
    # one after another in this process (run_cli): the worker has the compiled model loaded,
    # and a subprocess would spend ~3 s of CPU importing and loading it again
    for seed in SEEDS:
        rig = _rig_file(tmp / f"rig-{seed}.toml", seed)
        r = run_cli(
            "run", proc, "--rig", rig, "--out", tmp / f"s{seed}", "--seed", str(seed),
            "--no-progress",
        )  # fmt: skip
        assert r.returncode == 0, r.stderr
        runs[seed] = sorted((tmp / f"s{seed}").glob("*.mcap"))[-1]
    return runs


@pytest.fixture(scope="session")
def coverage_results(coverage_runs):
    from rigctl.identify import identify

    out = {}
    for seed, path in coverage_runs.items():
        truth = params_from_record(load_run(path).metadata["sim_truth"])
        out[seed] = (identify([path]), truth)
    return out


def _true_value(name: str, truth: StrutParams, nominal: StrutParams) -> tuple[float, float]:
    """(true value of what ``name`` identifies, its tolerance) at the issue's tolerances."""
    if name.startswith(("sv10_", "oil_")):
        return _sv10_oil_true_value(name, truth)
    if name.startswith("cvv_area_at_"):
        current = float(name.removeprefix("cvv_area_at_").removesuffix("A_m2"))
        true = float(cvv_area(current, truth))
        return true, 0.03 * true
    if name.startswith("blowoff_opening_"):
        # the opening pressure itself (a table value): K·preload/A_m of the true strut, eq. 4.4
        direction = name.removeprefix("blowoff_opening_").removesuffix("_Pa")
        preload = getattr(truth, f"blowoff_preload_{direction}_m")
        true = truth.blowoff_spring_rate_N_m * preload / truth.blowoff_seat_area_m2
        return true, 0.03 * true
    true = float(getattr(truth, name))
    if name.startswith("blowoff_preload_"):
        # the opening pressure K·preload/A_m (eq. 4.4) is what the knee determines; identify
        # writes it as a preload on the nominal spring and seat: compare like with like
        p_open = truth.blowoff_spring_rate_N_m * true / truth.blowoff_seat_area_m2
        as_written = p_open * nominal.blowoff_seat_area_m2 / nominal.blowoff_spring_rate_N_m
        return as_written, 0.03 * as_written
    if name.endswith("_charge_pressure_Pa"):
        return true, 0.005 * true
    if name == "thermal_time_constant_s":
        return true, 0.10 * true
    if name.startswith("friction_"):
        return true, 10.0
    return true, 0.03 * abs(true)


def test_the_runs_simulate_the_drawn_struts(coverage_results):
    for seed, (_, truth) in coverage_results.items():
        drawn = draw(seed)
        for name, value, _spec in drawn.items():
            assert getattr(truth, name) == pytest.approx(value), (seed, name)
        assert truth != StrutParams()  # a drawn strut, not the nominal one


def _assert_within_tolerance_and_covered(results, needed, true_value, min_cases_per_seed):
    """Every seed identifies each of ``needed``; every estimate is within its tolerance of the
    truth (``true_value(name, truth, nominal)`` -> (true, tolerance)), and the truth is inside
    the estimate's own 95 % interval in at least ``COVERAGE`` of all (seed, parameter) cases."""
    cases, missed, off = 0, [], []
    for seed, (result, truth) in results.items():
        names = {e.name for e in result.estimates}
        for name in needed:
            assert name in names, (seed, name, [g.message for g in result.groups])
        for e in result.estimates:
            true, tol = true_value(e.name, truth, result.nominal)
            cases += 1
            if abs(e.value - true) > tol:
                off.append(f"seed {seed} {e.name}: {e.value:.6g} vs true {true:.6g} (±{tol:.3g})")
            if not (e.low <= true <= e.high):
                missed.append(
                    f"seed {seed} {e.name}: true {true:.6g} outside [{e.low:.6g}, {e.high:.6g}]"
                )
    assert not off, "\n".join(off)
    assert cases >= min_cases_per_seed * len(results)
    assert (cases - len(missed)) / cases >= COVERAGE, (
        f"{len(missed)} of {cases} intervals miss the truth:\n" + "\n".join(missed)
    )


def test_every_value_within_tolerance_and_intervals_cover_the_truth(coverage_results):
    # every group is identified from these runs (a group that fell out would hide here)
    needed = (
        "acc1_charge_pressure_Pa",
        "acc2_charge_pressure_Pa",
        "thermal_time_constant_s",
        "friction_static_compression_N",
        "friction_dynamic_rebound_N",
        "blowoff_preload_compression_m",
        "blowoff_preload_rebound_m",
        "blowoff_parallel_area_m2",
        "cvv_area_at_0.6A_m2",
    )
    _assert_within_tolerance_and_covered(coverage_results, needed, _true_value, 10)


# --- sv10 and oil: the shipped procedure on struts whose valves and oil are drawn too ---------

#: the SV10 delay coefficients and the oil's bulk modulus are not among ``rigctl.rig.truth``'s
#: bands; each seed's rig file draws them here (``[sim.truth]`` over the drawn strut), as
#: factors uniform in [1 − band, 1 + band]: eq. 4.18 is one valve's fit (Els 2006), another
#: valve of the type, its coil temperature and supply move the pull-in time (c0 ±15 %) and the
#: pressure terms more (c2 ±25 %, c1 ±50 %); the oil's bulk modulus is only known to lie within
#: 1.2-1.8 GPa (``StrutParams``: ±20 %)
SV10_OIL_BANDS = {
    "sv10_delay_c2_s_MPa2": 0.25,
    "sv10_delay_c1_s_MPa": 0.50,
    "sv10_delay_c0_s": 0.15,
    "oil_bulk_modulus_Pa": 0.20,
}
#: issue 11: the SV10 delay within ±3 ms; the oil compliance within ±1 % (tests/identify/
#: test_oil.py says why)
SV10_TOLERANCE_S = 3e-3
OIL_TOLERANCE = 0.01
#: the largest pressure drop of procedures/identify-sv10.toml [MPa]: the delay tolerance there
#: is what bounds the quadratic and linear terms
SV10_MAX_DROP_MPA = 10.0


def _sv10_oil_truth(seed: int) -> dict[str, float]:
    nominal = StrutParams()
    rng = np.random.default_rng(1000 + seed)
    u = rng.uniform(-1.0, 1.0, len(SV10_OIL_BANDS))
    return {
        name: float(getattr(nominal, name)) * (1.0 + band * float(ui))
        for (name, band), ui in zip(SV10_OIL_BANDS.items(), u, strict=True)
    }


def _sv10_rig_file(path: Path, seed: int) -> Path:
    _rig_file(path, seed)
    extra = "".join(f"{k} = {v!r}\n" for k, v in _sv10_oil_truth(seed).items())
    text = path.read_text().replace("\n[actuator]", f"\n[sim.truth]\n{extra}\n[actuator]", 1)
    path.write_text(text)
    return path


@pytest.fixture(scope="session")
def sv10_oil_results(tmp_path_factory):
    from rigctl.identify import identify

    tmp = tmp_path_factory.mktemp("coverage-sv10")
    proc = ROOT / "procedures" / "identify-sv10.toml"
    out = {}
    # in this process, one after another, as coverage_runs (the compiled model stays loaded)
    for seed in SEEDS:
        rig = _sv10_rig_file(tmp / f"rig-{seed}.toml", seed)
        r = run_cli(
            "run", proc, "--rig", rig, "--out", tmp / f"s{seed}", "--seed", str(seed),
            "--no-progress",
        )  # fmt: skip
        assert r.returncode == 0, r.stderr
        path = sorted((tmp / f"s{seed}").glob("*.mcap"))[-1]
        truth = params_from_record(load_run(path).metadata["sim_truth"])
        out[seed] = (identify([path], only=("sv10", "oil")), truth)
    return out


def _sv10_oil_true_value(name: str, truth: StrutParams) -> tuple[float, float]:
    """(true value of what ``name`` identifies, its tolerance)."""
    coeffs = [getattr(truth, n) for n in ("sv10_delay_c2_s_MPa2", "sv10_delay_c1_s_MPa",
                                          "sv10_delay_c0_s")]  # fmt: skip
    if name.startswith("sv10_delay_at_"):
        drop = float(name.removeprefix("sv10_delay_at_").removesuffix("MPa_s")) * 1e6
        return float(switching_delay(drop, *coeffs)), SV10_TOLERANCE_S
    if name == "sv10_delay_c0_s":
        return truth.sv10_delay_c0_s, SV10_TOLERANCE_S
    if name == "sv10_delay_c1_s_MPa":
        return truth.sv10_delay_c1_s_MPa, SV10_TOLERANCE_S / SV10_MAX_DROP_MPA
    if name == "sv10_delay_c2_s_MPa2":
        return truth.sv10_delay_c2_s_MPa2, SV10_TOLERANCE_S / SV10_MAX_DROP_MPA**2
    if name == "oil_compliance_m3_Pa":
        true = truth.oil_volume_m3 / truth.oil_bulk_modulus_Pa
        return true, OIL_TOLERANCE * true
    if name == "oil_bulk_modulus_Pa":
        # written with the nominal oil volume: the compliance is what the strokes determine
        true = StrutParams().oil_volume_m3 * truth.oil_bulk_modulus_Pa / truth.oil_volume_m3
        return true, OIL_TOLERANCE * true
    raise AssertionError(f"no truth for {name}")


def test_the_sv10_runs_simulate_the_drawn_valves_and_oil(sv10_oil_results):
    for seed, (_, truth) in sv10_oil_results.items():
        for name, value in _sv10_oil_truth(seed).items():
            assert getattr(truth, name) == pytest.approx(value), (seed, name)
            assert value != getattr(StrutParams(), name)


def test_sv10_delay_and_oil_within_tolerance_and_intervals_cover_the_truth(sv10_oil_results):
    needed = (
        "sv10_delay_c0_s",
        "sv10_delay_at_2MPa_s",
        "sv10_delay_at_4MPa_s",
        "sv10_delay_at_8MPa_s",
        "oil_bulk_modulus_Pa",
        "oil_compliance_m3_Pa",
    )
    _assert_within_tolerance_and_covered(
        sv10_oil_results, needed, lambda name, truth, _: _sv10_oil_true_value(name, truth), 6
    )


def test_gas_intervals_cover_the_truth(coverage_results):
    # the gas group on its own (its SEs carry the residuals' correlation in time: blocks as
    # long as it lasts): its intervals must hold the drawn truth as often as every group's
    gas = ("acc1_charge_pressure_Pa", "acc2_charge_pressure_Pa", "thermal_time_constant_s")
    cases, missed = 0, []
    for seed, (result, truth) in coverage_results.items():
        group = next(g for g in result.groups if g.group == "gas")
        assert group.status == "identified", (seed, group.message)
        assert {e.name for e in group.estimates} == set(gas), seed
        for e in group.estimates:
            true, _tol = _true_value(e.name, truth, result.nominal)
            cases += 1
            if not (e.low <= true <= e.high):
                missed.append(
                    f"seed {seed} {e.name}: {true:.6g} not in [{e.low:.6g}, {e.high:.6g}]"
                )
    assert cases == len(gas) * len(coverage_results)
    assert (cases - len(missed)) / cases >= COVERAGE, "\n".join(missed)

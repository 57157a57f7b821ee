"""`rigctl identify --only oil`: the oil compliance from locked strokes, on the packaged bench.

The packaged rig file (every bench effect on: the strut chamber's oil ahead of the valve block
and the rest behind it, the actuator with its moving mass and oil column) with [sim.truth]
setting the oil's bulk modulus 13 % below the model's 1.5 GPa; the truth is the run's own
``sim_truth`` record. One locked cycle (±1 mm at 1 mm/s, both SV10 closed, as the locked step
of ``procedures/spring.toml``), run once per module by `rigctl run`.

Tolerance ±1 % of the compliance V_oil/β (so of β, with V_oil nominal): the transducers' and
the LVDT's gain errors (a few 0.1 % each on a calibrated bench) move the locked slope one for
one, so 1 % is what a real bench can claim; and 1 % of the oil's compliance changes the stiffest
spring (accumulator 2 alone: gas compliance V/(n·p) ≈ 4.4e-12 m³/Pa against the oil's 2e-13)
by 0.05 %, a tenth of the charge-pressure tolerance (±0.5 %): finer would not change the model.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from rigctl.analysis.model_comparison import params_from_record
from rigctl.model.params import StrutParams
from rigctl.recording import load_run
from rigctl.rig.config import default_rig_path
from tests.conftest import run_cli
from tests.helpers.procedures import short_cycle

pytestmark = pytest.mark.slow

TRUE_BULK_MODULUS_PA = 1.30e9
#: relative tolerance of the compliance (module docstring)
TOLERANCE = 0.01

LOCKED = """
name = "locked"
description = "one locked cycle, +-1 mm at 1 mm/s, both SV10 closed"
[defaults]
accel_m_s2 = 0.1
dwell_s = 0.3
cvv_current_A = 1.5
[[step]]
kind = "cycle"
label = "locked (oil only)"
between_mm = [-1, 1]
velocity_mm_s = 1
accumulators = "none"
"""


def _rig_file(path: Path) -> Path:
    text = default_rig_path().read_text()
    assert "[sim.truth]\n" in text
    line = f"oil_bulk_modulus_Pa = {TRUE_BULK_MODULUS_PA!r}\n"
    path.write_text(text.replace("[sim.truth]\n", "[sim.truth]\n" + line, 1))
    return path


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("oil")
    rig = _rig_file(tmp / "rig.toml")
    out = {}
    for name, text in (("locked", LOCKED), ("cycle", short_cycle("unlocked"))):
        proc = tmp / f"{name}.toml"
        proc.write_text(text)
        res = run_cli("run", proc, "--rig", rig, "--out", tmp / name, "--seed", "5",
                      "--no-progress")  # fmt: skip
        assert res.returncode == 0, res.stderr + res.stdout
        out[name] = sorted((tmp / name).glob("*.mcap"))[-1]
    return out


@pytest.fixture(scope="module")
def identified(runs, tmp_path_factory):
    out = tmp_path_factory.mktemp("oil-id") / "strut.toml"
    res = run_cli("identify", runs["locked"], "--only", "oil", "--out", out)
    assert res.returncode == 0, res.stderr + res.stdout
    with (out.parent / "strut.identify" / "parameters.csv").open() as fh:
        rows = {r["parameter"]: r for r in csv.DictReader(fh)}
    return out, rows, res.stdout


def test_the_run_simulated_our_oil(runs):
    recorded = params_from_record(load_run(runs["locked"]).metadata["sim_truth"])
    assert recorded.oil_bulk_modulus_Pa == pytest.approx(TRUE_BULK_MODULUS_PA)


def test_compliance_within_1_percent_and_inside_its_interval(identified):
    out, rows, stdout = identified
    assert "oil: identified" in stdout, stdout
    nominal = StrutParams()
    true_c = nominal.oil_volume_m3 / TRUE_BULK_MODULUS_PA
    c = rows["oil_compliance_m3_Pa"]
    assert abs(float(c["value"]) / true_c - 1) <= TOLERANCE, (c["value"], true_c)
    assert float(c["ci95_low"]) <= true_c <= float(c["ci95_high"]), c
    b = rows["oil_bulk_modulus_Pa"]
    assert abs(float(b["value"]) / TRUE_BULK_MODULUS_PA - 1) <= TOLERANCE, b
    assert float(b["ci95_low"]) <= TRUE_BULK_MODULUS_PA <= float(b["ci95_high"]), b
    assert "oil_volume_m3 kept at its nominal" in b["note"]
    # what --params reads gives the model the identified compliance
    params = StrutParams.from_toml(out)
    assert params.oil_volume_m3 / params.oil_bulk_modulus_Pa == pytest.approx(
        float(c["value"]), rel=1e-9
    )


def test_report_has_the_locked_strokes(identified):
    out, _, _ = identified
    html = (out.parent / "strut.identify" / "report.html").read_text()
    section = html.split("<h2>oil: ", 1)[1]
    assert "locked strokes" in section and "<svg" in section


def test_runs_without_a_locked_stroke_are_refused_clearly(runs, tmp_path):
    out = tmp_path / "strut.toml"
    res = run_cli("identify", runs["cycle"], "--only", "oil", "--out", out)
    assert res.returncode == 2, res.stdout
    assert "oil: not excited" in res.stdout
    assert 'accumulators = "none"' in res.stdout
    assert "nothing identified" in res.stderr and "Traceback" not in res.stderr
    assert not out.exists()


def test_a_locked_stroke_whose_pressure_does_not_rise_is_refused(runs, monkeypatch):
    # a leaking valve: the pressure stays flat while the piston moves in
    from rigctl.identify import _oil
    from rigctl.identify._runs import load_runs

    loaded, _ = load_runs([runs["locked"]])
    found, _ = _oil.strokes(loaded)
    assert len(found) >= 2  # the cycle's compression and rebound strokes
    rng = np.random.default_rng(1)
    flat = [(n, x, np.full(x.size, 8e6) + rng.normal(0, 4e3, x.size), t) for n, x, _, t in found]
    monkeypatch.setattr(_oil, "strokes", lambda _runs: (flat, 0))
    result = _oil.identify_oil(loaded, {})
    assert result.status == "refused"
    assert not result.estimates
    assert "does not rise with compression" in result.message
    assert [u.name for u in result.undetermined] == ["oil_bulk_modulus_Pa"]


def test_the_count_is_the_locked_stroke_samples(identified, runs):
    """Compliance and modulus count samples: those of the locked strokes, counted here in the
    recorded file by the rule ``_oil`` states (both SV10 closed for more than 0.2 s: from 0.2 s
    after the first segment that commands both closed to the end of the last, the set point
    moving faster than 0.2 mm/s). The cycle's two 2 mm strokes at 1 mm/s less those 0.2 s:
    about 3.8 s at the DAQ rate."""
    _, rows, _ = identified
    run = load_run(runs["locked"])
    seg = run.segments
    locked = seg[~seg["valve1"].astype(bool) & ~seg["valve2"].astype(bool)]
    t = run.samples["time_s"].to_numpy()
    rate = 1.0 / float(np.median(np.diff(t)))
    speed = np.abs(np.gradient(run.samples["setpoint"].to_numpy(), 1.0 / rate))
    inside = (t > locked["t_start_s"].min() + 0.2) & (t < locked["t_end_s"].max())
    counted = int(np.sum(inside & (speed > 0.2e-3)))
    assert counted == pytest.approx(3.8 * rate, rel=0.02)
    for name in ("oil_compliance_m3_Pa", "oil_bulk_modulus_Pa"):
        assert rows[name]["n_of"] == "samples", rows[name]
        # the valves' state changes on the sample after the command: a sample either way
        assert abs(int(rows[name]["n"]) - counted) <= 2, (rows[name]["n"], counted)

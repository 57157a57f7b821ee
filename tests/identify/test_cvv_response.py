"""`rigctl identify` of the CVV's response time from `procedures/identify-cvv-step.toml`.

The simulated bench's CVV (``rigctl.rig._cvv``, ``[sim.cvv]``) lags its coil current by a
first-order spool lag we set here (27 ms, not the packaged 20 ms), behind the coil's own L/R
lag and PWM (``[sim.coil]``, on as packaged); its area curve is eq. 4.3 itself (offset 0, gain
1) so that the lag is the only difference from the model's CVV. The run is made by `rigctl run`
with the packaged procedure, the identification by `rigctl identify` as a user runs it; the
spool lag must come out within ±2 ms of the rig file's (issue 11), inside its own 95 %
interval, and the force's t10 < t63 < t90 from the command must be there with their spread.
"""

from __future__ import annotations

import csv
import re

import numpy as np
import pytest

from rigctl.recording import load_run
from rigctl.rig.config import default_rig_path
from tests.conftest import ROOT, run_cli

pytestmark = pytest.mark.slow

TRUE_LAG_MS = 27.0


def _rig(path):
    text = default_rig_path().read_text()
    head, rest = text.split("\n[sim]\n", 1)
    sim, after = rest.split("\n[actuator]", 1)
    sections = re.split(r"\n(?=\[sim\.)", "[sim]\n" + sim)
    keep = [s for s in sections if s.split("\n", 1)[0] in ("[sim]", "[sim.truth]", "[sim.coil]")]
    cvv = f"[sim.cvv]\ntime_constant_ms = {TRUE_LAG_MS}\ncurrent_offset_mA = 0.0\narea_gain = 1.0\n"
    path.write_text(head + "\n" + "\n".join(keep) + "\n" + cvv + "\n[actuator]" + after)
    return path


@pytest.fixture(scope="module")
def step_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("cvv-step")
    rig = _rig(tmp / "rig.toml")
    proc = ROOT / "procedures" / "identify-cvv-step.toml"
    res = run_cli("run", proc, "--rig", rig, "--out", tmp, "--seed", "7", "--no-progress")
    assert res.returncode == 0, res.stderr
    return sorted(tmp.glob("*.mcap"))[-1]


@pytest.fixture(scope="module")
def identified(step_run, tmp_path_factory):
    out = tmp_path_factory.mktemp("cvv-step-id") / "strut.toml"
    res = run_cli("identify", step_run, "--only", "cvv_response", "--out", out)
    assert res.returncode == 0, res.stderr + res.stdout
    with (out.parent / "strut.identify" / "parameters.csv").open() as fh:
        rows = {r["parameter"]: r for r in csv.DictReader(fh)}
    return out, rows


def test_spool_lag_and_response_times(identified):
    out, rows = identified
    lag = rows["cvv_time_constant_s"]
    assert lag["status"] == "identified"
    value = float(lag["value"])
    assert value == pytest.approx(TRUE_LAG_MS * 1e-3, abs=2e-3)
    assert float(lag["ci95_low"]) <= TRUE_LAG_MS * 1e-3 <= float(lag["ci95_high"])
    t = [float(rows[f"cvv_force_{k}_s"]["value"]) for k in ("t10", "t63", "t90")]
    assert 0 < t[0] < t[1] < t[2] < 0.25
    # the force lags the command by more than the spool alone (the coil's L/R is in front)
    assert t[1] > value
    assert all(float(rows[f"cvv_force_{k}_s"]["se"]) > 0 for k in ("t10", "t63", "t90"))
    # --params reads the lag back into the model
    from rigctl.model.params import StrutParams

    assert StrutParams.from_toml(out).cvv_time_constant_s == pytest.approx(value)
    report = (out.parent / "strut.identify" / "report.html").read_text()
    assert "step 1, 0.3 -> 1 A" in report and "time after the command [ms]" in report


def test_run_without_current_steps_is_not_excited(tmp_path):
    run = ROOT / "sample_runs" / "20261216T190053Z-spring-short.mcap"
    res = run_cli("identify", run, "--only", "cvv_response", "--out", tmp_path / "s.toml")
    assert res.returncode == 2
    assert "cvv_response: not excited" in res.stdout
    assert "identify-cvv-step.toml" in res.stdout
    assert not (tmp_path / "s.toml").exists()


def test_counts_are_the_commanded_steps_and_their_window_samples(identified, step_run):
    """The response times count CVV steps: one per current switch the run commanded (the
    procedure's two cycles of two strokes, each switching at 0 mm, opening and closing: 8);
    the spool lag counts the force samples it was fitted to, the window of every step, 40 ms
    before the command to 250 ms after it (``_cvv_step.PRE_S``/``POST_S``) at the run's DAQ
    rate."""
    _, rows = identified
    commands = load_run(step_run).commands
    switches = sum(
        1
        for actions in commands.loc[commands["kind"] == "submit", "actions"]
        if isinstance(actions, list)
        for act in actions
        if act.get("cvv_current_A") is not None
    )
    assert switches == 8
    for k in ("t10", "t63", "t90"):
        row = rows[f"cvv_force_{k}_s"]
        assert (row["n_of"], int(row["n"])) == ("CVV steps", switches)
    t = load_run(step_run).samples["time_s"].to_numpy()
    per_window = 0.29 * (1.0 / float(np.median(np.diff(t)))) + 1
    lag = rows["cvv_time_constant_s"]
    assert lag["n_of"] == "samples"
    # each window's ends fall within one sample of its 290 ms
    assert abs(int(lag["n"]) - switches * per_window) <= switches
    assert f"over {lag['n']} samples in {switches} windows" in lag["residual"]

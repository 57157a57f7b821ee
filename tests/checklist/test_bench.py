"""Checklist steps executed on the simulated bench through the RigBackend interface, read back
and checked; errors put the bench in its safe state."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest

from rigctl.checklist import Bench
from rigctl.errors import LimitExceeded, RigError
from rigctl.rig.config import default_rig_path, load_rig
from rigctl.rig.sim import SimRig
from tests.checklist._answers_data import full, write_answers
from tests.checklist._cli import run_inprocess
from tests.conftest import run_cli
from tests.helpers.coolprop import PropsSI

#: steps with a bench action: with a bench, `execute` replaces the by-hand `done`
ACTION_STEPS = (
    "piston_top",
    "oil_fill",
    "sensors_valves",
    "acc2_precharge",
    "acc2_stroke",
    "acc2_close",
    "acc1_precharge",
    "acc1_stroke",
    "acc1_close",
)
AREA_M2 = math.pi / 4 * 0.032**2


def bench_answers(accept: bool = True) -> dict[str, dict[str, Any]]:
    answers = full()
    for step in ACTION_STEPS:
        del answers[step]["done"]
        answers[step]["execute"] = True
    # the simulated strut is already charged (it does not simulate filling), so its gas
    # pressure after a charging stroke is not the pre-charge's: the operator decides
    for step in ("acc2_stroke", "acc1_stroke"):
        answers[step]["accept_mismatch"] = accept
    return answers


def run(tmp_path: Path, answers: dict, *extra: str, inprocess: bool = False):
    file = write_answers(tmp_path / "answers.toml", answers)
    out = tmp_path / "charge.json"
    args = ("checklist", "gas-charge", "--answers", file, "--out", out, "--backend", "sim", *extra)
    if inprocess:
        return run_inprocess(*args), out
    result = run_cli(*args)
    result.stderr = " ".join(result.stderr.split())
    return result, out


def steps(record: dict[str, Any]) -> dict[str, dict[str, Any]]:
    return {s["id"]: s for s in record["steps"]}


def test_moves_and_valve_switches_executed_and_read_back(tmp_path: Path):
    result, out = run(tmp_path, bench_answers())
    assert result.returncode == 0, result.stderr
    record = json.loads(out.read_text(encoding="utf-8"))
    assert record["status"] == "complete"
    assert record["backend"]["backend"] == "sim"
    s = steps(record)
    for step in ACTION_STEPS:
        action = s[step]["action"]
        assert action["executed_by"] == "rigctl", step
        assert action["status"] == "done"
        coils = next(c for c in action["checks"] if c["quantity"] == "sv10_coils")
        assert coils["ok"], (step, coils)
    # top of travel: 1 mm inside the rig's -95 mm rebound limit
    top = s["piston_top"]["action"]
    assert top["target_m"] == pytest.approx(-0.094)
    assert top["readback"]["displacement_m"] == pytest.approx(-0.094, abs=0.5e-3)
    # the charging strokes, relative to where the piston was, read back from the LVDT
    for step, stroke_mm in (("acc2_stroke", 34.31), ("acc1_stroke", 137.27)):
        action = s[step]["action"]
        assert action["target_m"] - action["start_m"] == pytest.approx(stroke_mm * 1e-3, abs=1e-5)
        assert action["stroke_m"] == pytest.approx(stroke_mm * 1e-3, abs=0.5e-3)
        moved = next(c for c in action["checks"] if c["quantity"] == "displacement")
        assert moved["ok"]
    # valve states held during the strokes: only the accumulator being set is connected
    assert (
        s["acc2_stroke"]["action"]["valve1_open"],
        s["acc2_stroke"]["action"]["valve2_open"],
    ) == (
        False,
        True,
    )
    assert s["acc1_close"]["action"]["readback"]["valve1_coil"] == 1  # valve 1 closed: energised
    # the gas-pressure check after the accumulator 2 stroke: expected from the pre-charge
    # (1.5 MPa gauge, 20 °C, in 67.59 ml) at the volume the read-back stroke left, by CoolProp
    action = s["acc2_stroke"]["action"]
    check = next(c for c in action["checks"] if c["quantity"] == "p_acc2_gas")
    v_acc = 0.04e-3 + 34.31e-3 * AREA_M2
    mass = PropsSI("D", "P", 1.5e6 + 101325, "T", 293.15, "Nitrogen") * v_acc
    volume = v_acc - action["stroke_m"] * AREA_M2
    expected = PropsSI("P", "D", mass / volume, "T", 293.15, "Nitrogen") - 101325
    assert check["expected"] == pytest.approx(expected, rel=3e-3)
    assert check["measured"] == pytest.approx(action["readback"]["pressures_Pa"]["p_acc2_gas"])
    assert check["ok"] is False  # the simulated strut was charged to 6.55 MPa beforehand
    assert s["acc2_stroke"]["answers"]["accept_mismatch"]["value"] is True
    assert "MISMATCH" in result.stdout
    # every safe state is in the record; the last one when the checklist let go of the bench
    assert record["bench_log"]["safe_states"][-1]["reason"] == "checklist finished"


def test_declined_read_back_stops_and_resume_repeats_the_same_move(tmp_path: Path):
    result, out = run(tmp_path, bench_answers(accept=False))
    assert result.returncode == 5, result.stderr
    assert "did not accept the bench read-back" in result.stderr
    assert "p_acc2_gas" in result.stderr
    record = json.loads(out.read_text(encoding="utf-8"))
    assert record["status"] == "incomplete"
    assert record["first_unfinished_step"] == "acc2_stroke"
    stroke = steps(record)["acc2_stroke"]
    assert stroke["action"]["status"] == "declined"
    assert len(stroke["declined_actions"]) == 1
    target = stroke["action"]["target_m"]
    assert "execute" not in stroke["answers"]

    answers = bench_answers(accept=True)
    file = write_answers(tmp_path / "answers.toml", answers)
    result = run_inprocess(
        "checklist", "gas-charge", "--resume", out, "--answers", file, "--backend", "sim"
    )
    assert result.returncode == 0, result.stderr
    record = json.loads(out.read_text(encoding="utf-8"))
    assert record["status"] == "complete"
    stroke = steps(record)["acc2_stroke"]
    # the same absolute target: no second stroke on top of the first
    assert stroke["action"]["target_m"] == target
    assert stroke["action"]["readback"]["displacement_m"] == pytest.approx(target, abs=0.5e-3)


def test_a_stroke_outside_the_limits_is_refused_before_anything_moves(tmp_path: Path):
    text = default_rig_path().read_text(encoding="utf-8")
    text = text.replace("displacement_max_mm = 95.0", "displacement_max_mm = 60.0")
    rig_file = tmp_path / "short.toml"
    rig_file.write_text(text, encoding="utf-8")
    result, out = run(tmp_path, bench_answers(), "--rig", rig_file, inprocess=True)
    assert result.returncode == 2
    assert "both charging strokes (171.58 mm) do not fit" in " ".join(result.stdout.split())
    assert "nothing was moved" in result.stderr
    assert "77.58 mm" in result.stderr  # -94 + 34.31 + 137.27
    record = json.loads(out.read_text(encoding="utf-8"))
    s = steps(record)
    assert record["first_unfinished_step"] == "acc1_stroke"
    assert s["acc1_stroke"]["action"]["status"] == "started"
    assert "readback" not in s["acc1_stroke"]["action"]
    assert s["piston_top"]["warnings"]


class _SpyRig(SimRig):
    """The simulated bench, remembering the safe states it was asked for."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.safe_reasons: list[str] = []

    def safe_state(self, reason: str) -> None:
        self.safe_reasons.append(reason)
        super().safe_state(reason)


def test_lost_telemetry_puts_the_bench_in_its_safe_state():
    rig = load_rig(None)
    backend = _SpyRig(rig, faults=["stall:at_s=1"])
    bench = Bench(backend, rig, no_telemetry_s=0.3)
    bench.open()
    with pytest.raises(RigError, match="no telemetry"):
        bench.move(-0.05, valve1=True, valve2=False)
    assert backend.safe_reasons
    assert "RigError" in backend.safe_reasons[0]
    bench.close()


def test_over_pressure_during_a_move_stops_it_safely():
    rig = load_rig(None)
    backend = _SpyRig(rig, faults=["over-pressure:peak_MPa=45,at_s=1"])
    bench = Bench(backend, rig)
    bench.open()
    # 45 MPa on the piston (36 kN) is beyond the actuator's 25 kN: it yields and the strut
    # pressure stays near 31 MPa, so the force limit (22 kN) is the one that trips
    with pytest.raises(LimitExceeded, match=r"(pressure|force) limit"):
        bench.move(-0.05, valve1=True, valve2=False)
    assert backend.safe_reasons and "LimitExceeded" in backend.safe_reasons[0]
    assert bench.safe_states[0]["reason"] == backend.safe_reasons[0]
    bench.close()


@pytest.mark.realtime
def test_valve_switch_over_can_on_the_virtual_bus():
    """The same actions through the CAN backend, with the simulated bench as the node on
    python-can's virtual bus."""
    from rigctl.rig.can import CanRig
    from tests.can.conftest import relaxed_rig

    # 1 s watchdogs: the in-process node shares this interpreter (relaxed_rig's docstring)
    rig = relaxed_rig()
    backend = CanRig(rig, interface="virtual", channel="checklist-test", with_sim_node=True)
    bench = Bench(backend, rig)
    here = bench.open()
    try:
        assert here.displacement_m == pytest.approx(0.0, abs=0.5e-3)
        rb = bench.set_valves(valve1=False, valve2=True)  # accumulator 2 only
        assert (rb.coil1, rb.coil2) == (1, 1)  # valve 1 energised = closed; valve 2 = open
        assert rb.setpoint_m == pytest.approx(here.setpoint_m)
        rb = bench.set_valves(valve1=True, valve2=False)
        assert (rb.coil1, rb.coil2) == (0, 0)
    finally:
        bench.close()
    assert bench.safe_states[-1]["reason"] == "checklist finished"


def test_limits_are_watched_between_actions_too():
    """While the operator works (no action running) the telemetry is still consumed and
    checked: an over-pressure then safe-states the bench at once, and the next action fails."""
    import time

    rig = load_rig(None)
    backend = _SpyRig(rig, faults=["over-pressure:peak_MPa=45,at_s=0.3"])
    bench = Bench(backend, rig)
    bench.open()
    deadline = time.monotonic() + 20.0
    while not backend.safe_reasons and time.monotonic() < deadline:
        time.sleep(0.05)
    assert backend.safe_reasons, "the keep-alive never saw the over-pressure"
    assert "between actions" in backend.safe_reasons[0]
    with pytest.raises(LimitExceeded, match=r"(pressure|force) limit"):
        bench.set_valves(valve1=True, valve2=False)
    bench.close()

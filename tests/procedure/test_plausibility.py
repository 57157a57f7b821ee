"""Live plausibility checks: each finding from data built here, and through the runner with
the simulated bench's injected faults (the bench does not know about the checks)."""

from __future__ import annotations

import numpy as np
import pytest

from rigctl.errors import RigError
from rigctl.procedure import build_plan
from rigctl.procedure._format import parse_procedure_text
from rigctl.procedure._plausibility import PlausibilityMonitor
from rigctl.procedure.runner import run_plan
from rigctl.recording import RunWriter, load_run
from rigctl.recording.schema import empty_samples
from rigctl.rig.base import RigEvent
from rigctl.rig.config import load_rig
from rigctl.rig.sim import SimRig

RIG = load_rig()
AREA = RIG.model.piston_area_m2
RATE = RIG.daq_rate_hz


def _block(n: int, k0: int = 0, seed: int = 0) -> np.ndarray:
    """Consistent live-looking samples: noise on every channel, force = p_strut·A."""
    rng = np.random.default_rng(seed + k0)
    b = empty_samples(n)
    b["daq_time_ns"] = (np.arange(k0, k0 + n) * 1e9 / RATE).astype(np.int64)
    # a slow ramp (10 mm/s): the actuator moves, so a frozen channel can be judged
    b["setpoint"] = 0.01 + 0.01 * np.arange(k0, k0 + n) / RATE
    b["displacement"] = b["setpoint"] - 1e-4
    b["displacement"] += 1e-5 * rng.standard_normal(n)
    for name in ("p_strut", "p_acc1_oil", "p_acc1_gas", "p_acc2_oil", "p_acc2_gas"):
        b[name] = 6.5e6 + 4e3 * rng.standard_normal(n)
    b["force"] = b["p_strut"] * AREA + 4.0 * rng.standard_normal(n)
    b["cvv_current"] = 0.5 + 3e-4 * rng.standard_normal(n)
    return b


def _monitor(command_A: float = 0.5) -> PlausibilityMonitor:
    m = PlausibilityMonitor(RIG)
    m.observe([RigEvent("state", 0, "", "info", {"cvv_current_A": command_A})], {})
    return m


def _run_blocks(m: PlausibilityMonitor, blocks: list[np.ndarray]) -> list:
    found = []
    for b in blocks:
        found.extend(m.check(b))
    return found


def test_live_data_raise_nothing():
    blocks = [_block(100, k0) for k0 in range(0, 4000, 100)]
    assert _run_blocks(_monitor(), blocks) == []


def test_frozen_sensor_named_with_since_when_once():
    blocks = [_block(100, k0) for k0 in range(0, 2000, 100)]
    frozen_from = 730  # sample index: 365 ms
    value = blocks[7]["force"][30]
    blocks[7]["force"][30:] = value
    for b in blocks[8:]:
        b["force"] = value
    found = _run_blocks(_monitor(), blocks)
    assert [(f.check, f.sensor, f.unsafe) for f in found] == [("frozen", "force", True)]
    f = found[0]
    assert f.since_ns == round(frozen_from / RATE * 1e9)
    # reported when it had not moved for the rig file's 50 ms
    assert f.daq_time_ns - f.since_ns == pytest.approx(50e6, abs=1e9 / RATE)
    assert "since 0.365 s" in f.message


def test_clipped_reading_is_not_frozen():
    b = _block(400)
    b["p_strut"] = 0.0  # cavitating chamber: the transducer sits at the bottom of its range
    b["force"] = -79.0 + 4.0 * np.random.default_rng(5).standard_normal(400)
    assert [f.check for f in _run_blocks(_monitor(), [b])] == []


def test_tracking_error_beyond_its_bound_is_unsafe():
    b = _block(400)
    b["setpoint"][200:] += 0.015  # 15 mm off from sample 200 on
    found = _run_blocks(_monitor(), [b])
    assert [(f.check, f.unsafe) for f in found] == [("tracking", True)]
    assert found[0].since_ns == round(200 / RATE * 1e9)
    assert found[0].daq_time_ns - found[0].since_ns >= 20e6


def test_current_not_following_its_command_is_a_warning():
    b = _block(600)
    b["cvv_current"][100:] = 0.0003  # an open coil
    found = _run_blocks(_monitor(0.5), [b])
    assert [(f.check, f.unsafe) for f in found] == [("current", False)]
    # a command change a block later: the current follows it within the bound, nothing new
    m = _monitor(0.5)
    b2 = _block(600)
    m.observe([RigEvent("state", int(b2["daq_time_ns"][300]), "", "info", {"cvv_current_A": 0.8})],
              {})  # fmt: skip
    b2["cvv_current"][300:] += 0.3
    assert m.check(b2) == []


def test_pressure_disagreeing_with_the_force_balance():
    b = _block(600)
    b["p_strut"][100:] += 2.5e6  # a transducer's zero gone: 2 kN on the piston
    found = _run_blocks(_monitor(), [b])
    assert [(f.check, f.sensor, f.unsafe) for f in found] == [
        ("force_balance", "force,p_strut", False)
    ]


HOLD = parse_procedure_text(
    'name = "strokes"\n[[step]]\nkind = "cycle"\nlabel = "cycle"\nbetween_mm = [-20, 20]\n'
    'velocity_mm_s = 100\nrepeat = 3\ncvv_current_A = 0.5\naccumulators = "1"\n',
    "strokes.toml",
)


@pytest.fixture(scope="module")
def plan():
    return build_plan(HOLD, RIG)


def test_stuck_displacement_aborts_naming_the_sensor(plan, tmp_path):
    # was: "velocity 12 m/s exceeds the limit" once the LVDT came unstuck
    bench = SimRig(RIG, faults=["stuck:channel=displacement,at_s=0.5,duration_s=0.3"])
    with bench, pytest.raises(RigError, match=r"displacement sensor frozen at .* since 0\.50"):
        run_plan(plan, bench, RunWriter(tmp_path / "stuck.mcap"))
    run = load_run(tmp_path / "stuck.mcap")
    ev = run.events
    p = ev[ev["kind"] == "plausibility"].iloc[0]
    assert p["data"]["sensor"] == "displacement" and p["data"]["unsafe"]
    assert p["data"]["since_ns"] == pytest.approx(0.5e9, abs=2e6)
    kinds = list(ev["kind"])
    assert kinds.index("plausibility") < kinds.index("abort")
    assert "limit" not in kinds


def test_open_coil_is_recorded_and_the_run_completes(plan, tmp_path):
    bench = SimRig(RIG, faults=["coil-open:at_s=1"])
    with bench:
        result = run_plan(plan, bench, RunWriter(tmp_path / "coil.mcap"))
    assert result.ok
    found = [e for e in result.events if e["kind"] == "plausibility"]
    assert [e["data"]["check"] for e in found] == ["current"]
    # from the first sample after 1 s at which a current is commanded (the approach move
    # before the cycle runs at 0 A)
    assert found[0]["data"]["since_ns"] >= 1e9


def test_drifting_pressure_sensor_breaks_the_force_balance(plan, tmp_path):
    # 100 % of 50 MPa per minute: the 1.5 kN bound (1.87 MPa on the piston) after ~2.2 s
    bench = SimRig(RIG, faults=["drift:channel=p_strut,rate_pct_min=100"])
    with bench:
        result = run_plan(plan, bench, RunWriter(tmp_path / "drift.mcap"))
    found = [e for e in result.events if e["kind"] == "plausibility"]
    assert [e["data"]["check"] for e in found] == ["force_balance"]
    assert 2.0e9 < found[0]["data"]["since_ns"] < 2.6e9

"""`rigctl checklist gas-charge` driven through a real pseudo-terminal, as an operator types.

Every test spawns ``python -m rigctl checklist gas-charge ...`` under pexpect: prompts are read
from the terminal and answers typed at them, Ctrl-C is the terminal's interrupt character and
a closed terminal is a real SIGHUP.
"""

from __future__ import annotations

import io
import json
import os
import re
import signal
import sys
import time
from pathlib import Path
from typing import Any

import pexpect
import pytest

from tests.conftest import ROOT

#: a whole charge without a bench: (text that must be on the prompt line, what to type)
FULL_CHARGE: list[tuple[str, str]] = [
    ("Done? [y/n]", "y"),  # piston_top (by hand)
    ("Vacuum at the gas side", "180"),
    ("Accumulator 1 (0.16 l): end cap", "25.01"),
    ("Accumulator 2 (0.04 l): end cap", "24.99"),
    ("Done? [y/n]", "y"),  # oil_fill: both SV10 open (by hand)
    ("still carry air bubbles?", "y"),
    ("still carry air bubbles?", "y"),
    ("still carry air bubbles?", "n"),
    ("Done? [y/n]", "y"),  # sensors_valves
    ("Gas temperature", "20"),  # acc2_precharge
    ("Pre-charge pressure", "1.5"),
    ("Done? [y/n]", "y"),  # valve 2 opened
    ("Done? [y/n]", "y"),  # acc2_stroke made by hand
    ("Stroke actually made", "34.31"),
    ("Gas temperature", "20"),
    ("Gauge pressure after the stroke", "2.6"),
    ("Gas temperature", "25"),  # acc2_charge, warm
    ("Charge pressure on the gauge", "6.61"),
    ("Done? [y/n]", "y"),  # acc2_close
    ("Done? [y/n]", "y"),  # acc1_precharge: valve 1 opened
    ("Gas temperature", "20"),
    ("Pre-charge pressure", "1.5"),
    ("Done? [y/n]", "y"),  # acc1_stroke
    ("Stroke actually made", "137.27"),
    ("Gas temperature", "20"),
    ("Gauge pressure after the stroke", "2.6"),
    ("Gas temperature", "20"),  # acc1_charge
    ("Charge pressure on the gauge", "6.5"),
    ("Done? [y/n]", "y"),  # acc1_close
    ("Was the static position adjusted?", "n"),
    ("Notes", ""),
]


def spawn(*args: str | os.PathLike[str]) -> pexpect.spawn:
    env = dict(os.environ, NO_COLOR="1", COLUMNS="200", TERM="xterm")
    child = pexpect.spawn(
        sys.executable,
        ["-m", "rigctl", "checklist", "gas-charge", *map(str, args)],
        cwd=str(ROOT),
        env=env,
        encoding="utf-8",
        dimensions=(50, 200),
        timeout=30,
    )
    # no pause before each keystroke: pexpect's default (50 ms) is for programs that turn the
    # echo off after their prompt; this one reads plain lines, and every answer waits for its
    # prompt anyway
    child.delaybeforesend = None
    # everything the operator saw, for assertions on the screen's content
    child.logfile_read = io.StringIO()
    return child


_ANSI = r"(?:\x1b\[[0-9;]*m)*"
#: time for the program to reach its blocking read after printing a prompt, where the system
#: does not show what a process waits in (see ``_reading_the_terminal``)
_SETTLE_S = 0.3
#: the number of the read system call, by machine (the first field of /proc/PID/syscall)
_READ_SYSCALL = {"x86_64": 0, "aarch64": 63}


def see(child: pexpect.spawn, text: str) -> None:
    """Wait until ``text`` is on the screen (styles such as bold may sit inside it)."""
    child.expect(_ANSI.join(re.escape(ch) for ch in text))


def answer(child: pexpect.spawn, prompt: str, text: str) -> None:
    """Wait for a prompt line containing ``prompt``, then type ``text`` and Enter."""
    see(child, prompt)
    child.expect_exact("> ")
    child.sendline(text)


def _reading_the_terminal(pid: int) -> bool | None:
    """Whether the program's main thread is blocked reading its standard input (None: this
    system does not say)."""
    number = _READ_SYSCALL.get(os.uname().machine)
    try:
        fields = Path(f"/proc/{pid}/syscall").read_text().split()
    except OSError:
        return None
    if number is None or not fields:
        return None
    # "NR ARG1 ...": the call and its file descriptor; "running" while it runs
    return fields[0] == str(number) and len(fields) > 1 and int(fields[1], 16) == 0


def interrupt(child: pexpect.spawn) -> None:
    """Ctrl-C once the program waits at its prompt.

    CPython acts on a signal between bytecodes: one that lands after the prompt is printed but
    before the blocking read begins is only seen at the next keystroke. A person never types that
    fast; a script does, so after the prompt's end wait until the program is blocked in its read
    (or, where the system does not show it, a moment).
    """
    if child.after != "> ":
        child.expect_exact("> ")
    deadline = time.monotonic() + 30
    while not (reading := _reading_the_terminal(child.pid)):
        if reading is None:
            time.sleep(_SETTLE_S)
            break
        assert time.monotonic() < deadline, "the program never waited for the answer"
        time.sleep(0.005)
    child.sendintr()


def finish(child: pexpect.spawn) -> int:
    """The program's exit code, once it has ended by itself (its output read to the end)."""
    child.expect(pexpect.EOF)
    child.wait()
    child.ptyproc.delayafterclose = 0  # ended and reaped: nothing to wait for
    child.close()
    assert child.exitstatus is not None, f"killed by signal {child.signalstatus}"
    return int(child.exitstatus)


def load(path: Path) -> dict[str, Any]:
    return json.loads(path.read_text(encoding="utf-8"))


def steps(record: dict[str, Any]) -> dict[str, dict[str, Any]]:
    return {s["id"]: s for s in record["steps"]}


def test_full_charge_at_the_terminal(tmp_path: Path):
    out = tmp_path / "charge.json"
    child = spawn("--out", out, "--operator", "J. Operator")
    child.expect_exact(str(out))  # says where the record is, before the first question
    for prompt, text in FULL_CHARGE:
        answer(child, prompt, text)
    child.expect_exact("gas-charge record complete")
    assert finish(child) == 0
    screen = child.logfile_read.getvalue()
    # the strokes computed from the rig file, and the charge's static force, were shown
    assert "charging stroke for accumulator 2" in screen
    assert "34.31 mm" in screen
    assert "137.27 mm" in screen
    assert "5.228 kN" in screen
    # once the gas temperature is in, the gauge reading to aim for at that temperature
    assert "gauge to aim for at 25.0 °C: 6.63" in screen  # CoolProp, isochoric: 6.630 MPa
    # after the warm charge: the reading and its equivalent at 20 °C, side by side
    assert "accumulator 2 charge as read at 25.0 °C (gauge): 6.610 MPa" in screen
    assert "accumulator 2 charge at 20.0 °C (gauge, BWR): 6.4" in screen
    record = load(out)
    assert record["status"] == "complete"
    assert record["operator"] == "J. Operator"
    s = steps(record)
    acc2 = s["acc2_charge"]["answers"]
    assert acc2["pressure_MPa"]["raw"] == "6.61"
    assert acc2["gas_temperature_C"]["value"] == pytest.approx(298.15)
    assert len(s["oil_fill"]["passes"]) == 3
    assert s["static_position"]["answers"]["notes"]["value"] == ""
    over = record["model_overrides"]
    assert 6.45e6 < over["acc2_charge_pressure_Pa"] < 6.52e6  # 6.61 MPa at 25 °C is ~6.5 at 20
    assert over["acc1_charge_pressure_Pa"] == pytest.approx(6.5e6)


def test_refused_values_then_corrected(tmp_path: Path):
    out = tmp_path / "charge.json"
    child = spawn("--out", out, "--operator", "J. Operator")
    answer(child, "Done? [y/n]", "y")
    answer(child, "Vacuum at the gas side", "# gauge needle sticks below 200 mbar")
    see(child, "note kept: gauge needle sticks below 200 mbar")
    answer(child, "Vacuum at the gas side", "lots")
    see(child, "refused: give a number in mbar")
    answer(child, "Vacuum at the gas side", "1500")  # no such vacuum: beyond the limits
    see(child, "refused: this cannot be a reading")
    answer(child, "Vacuum at the gas side", "0.18 bar")
    see(child, "refused: give it in mbar, not bar")
    answer(child, "Vacuum at the gas side", "260")  # plausible, but outside 150-200 mbar
    see(child, "260 mbar is outside the accepted range 150.00 to 200.00 mbar")
    answer(child, "[r/o]", "y")  # neither: asked again (it was taken for "re-enter")
    see(child, "refused: answer r or o")
    answer(child, "[r/o]", "r")
    answer(child, "Vacuum at the gas side", "175 mbar")
    answer(child, "Accumulator 1 (0.16 l): end cap", "25")
    child.expect_exact("Accumulator 2 (0.04 l): end cap")
    interrupt(child)
    assert finish(child) == 130
    record = load(out)
    vac = steps(record)["gas_vacuum"]["answers"]["vacuum_mbar"]
    assert (vac["value"], vac["raw"]) == (17500.0, "175 mbar")
    assert record["overrides"] == []
    assert "acc2_distance_mm" not in steps(record)["gas_vacuum"]["answers"]
    (note,) = steps(record)["gas_vacuum"]["notes"]
    assert note["text"] == "gauge needle sticks below 200 mbar"


def test_override_needs_a_reason_and_records_it(tmp_path: Path):
    out = tmp_path / "charge.json"
    child = spawn("--out", out, "--operator", "J. Operator")
    answer(child, "Done? [y/n]", "y")
    answer(child, "Vacuum at the gas side", "230")
    answer(child, "[r/o]", "o")
    answer(child, "Reason for accepting it", "")  # an empty reason is no reason
    see(child, "refused: an override needs a reason")
    answer(child, "Vacuum at the gas side", "230")
    answer(child, "[r/o]", "o")
    answer(child, "Reason for accepting it", "pump worn; 230 mbar is the best it does today")
    answer(child, "Accumulator 1 (0.16 l): end cap", "25")
    child.expect_exact("Accumulator 2 (0.04 l): end cap")
    interrupt(child)
    assert finish(child) == 130
    record = load(out)
    (ov,) = steps(record)["gas_vacuum"]["overrides"]
    assert ov["input"] == "vacuum_mbar"
    assert ov["value"] == 230.0
    assert ov["allowed"] == "150.00 to 200.00 mbar"
    assert ov["reason"] == "pump worn; 230 mbar is the best it does today"
    assert record["overrides"][0]["step"] == "gas_vacuum"


def test_ctrl_c_keeps_every_answer_and_resume_finishes(tmp_path: Path):
    out = tmp_path / "charge.json"
    child = spawn("--out", out, "--operator", "J. Operator")
    done = 0
    for prompt, text in FULL_CHARGE:
        if prompt == "Pre-charge pressure":  # the first one: accumulator 2
            break
        answer(child, prompt, text)
        done += 1
    child.expect_exact("Pre-charge pressure")
    child.expect_exact("> ")
    interrupt(child)
    see(child, "interrupted (Ctrl-C)")
    child.expect_exact(f"--resume {out}")
    assert finish(child) == 130
    first = load(out)
    assert list(tmp_path.glob(".*.tmp")) == []  # atomic writes leave no temporary file
    assert first["status"] == "incomplete"
    assert first["first_unfinished_step"] == "acc2_precharge"
    kept = steps(first)["acc2_precharge"]["answers"]
    assert list(kept) == ["gas_temperature_C"]
    stamp = kept["gas_temperature_C"]["time_utc"]
    vacuum_stamp = steps(first)["gas_vacuum"]["finished_utc"]

    child = spawn("--resume", out)
    child.expect_exact("resumed: earlier answers kept")
    # continues with the pre-charge pressure: the temperature is not asked again
    for prompt, text in FULL_CHARGE[done:]:
        answer(child, prompt, text)
    child.expect_exact("gas-charge record complete")
    assert finish(child) == 0
    record = load(out)
    assert record["status"] == "complete"
    assert record["operator"] == "J. Operator"
    s = steps(record)
    assert s["acc2_precharge"]["answers"]["gas_temperature_C"]["time_utc"] == stamp
    assert s["gas_vacuum"]["finished_utc"] == vacuum_stamp
    assert s["gas_vacuum"]["answers"]["vacuum_mbar"]["value"] == 18000.0
    assert [x["resumed"] for x in record["sessions"]] == [False, True]
    assert all(x["ended_utc"] for x in record["sessions"])


def test_end_of_input_keeps_the_answers(tmp_path: Path):
    out = tmp_path / "charge.json"
    child = spawn("--out", out, "--operator", "J. Operator")
    answer(child, "Done? [y/n]", "y")
    answer(child, "Vacuum at the gas side", "190")
    child.expect_exact("Accumulator 1 (0.16 l): end cap")
    child.expect_exact("> ")
    child.sendeof()
    see(child, "end of input")
    assert finish(child) == 130
    record = load(out)
    assert steps(record)["gas_vacuum"]["answers"]["vacuum_mbar"]["value"] == 19000.0


def test_closed_terminal_keeps_the_answers(tmp_path: Path):
    out = tmp_path / "charge.json"
    child = spawn("--out", out, "--operator", "J. Operator")
    answer(child, "Done? [y/n]", "y")
    answer(child, "Vacuum at the gas side", "160")
    child.expect_exact("Accumulator 1 (0.16 l): end cap")
    child.expect_exact("> ")
    child.kill(signal.SIGHUP)
    assert finish(child) == 130
    record = load(out)
    assert record["status"] == "incomplete"
    assert steps(record)["gas_vacuum"]["answers"]["vacuum_mbar"]["value"] == 16000.0
    assert record["sessions"][0]["ended_utc"] is not None


def test_operator_name_is_asked_when_not_given(tmp_path: Path):
    out = tmp_path / "charge.json"
    child = spawn("--out", out)
    answer(child, "Operator name", "")
    see(child, "refused: the record needs the operator's name")
    answer(child, "Operator name", "K. Bench")
    child.expect_exact("Done? [y/n]")
    interrupt(child)
    assert finish(child) == 130
    assert load(out)["operator"] == "K. Bench"


def test_bench_move_confirmed_interrupted_and_resumed(tmp_path: Path):
    """With a (real-time) simulated bench: the operator confirms, rigctl moves, Ctrl-C in the
    middle of the move puts the bench in its safe state; resuming goes to the same target."""
    out = tmp_path / "charge.json"
    child = spawn("--out", out, "--operator", "J. Operator", "--backend", "sim", "--realtime")
    answer(child, "Execute this on the bench now? [y/n]", "y")
    see(child, "bench: segment 0 to -94.00 mm at 5 mm/s")
    child.sendintr()  # in the middle of the move, not at a prompt
    see(child, "interrupted (Ctrl-C)")
    assert finish(child) == 130
    record = load(out)
    action = steps(record)["piston_top"]["action"]
    assert action["status"] == "started"
    assert action["target_m"] == pytest.approx(-0.094)
    reasons = [s["reason"] for s in record["bench_log"]["safe_states"]]
    assert any("KeyboardInterrupt" in r for r in reasons), reasons

    # resume (not real time, to keep the test short) and execute the move again
    child = spawn("--resume", out, "--backend", "sim")
    answer(child, "Execute this on the bench now? [y/n]", "y")
    see(child, "read-back ok")
    answer(child, "Vacuum at the gas side", "180")
    interrupt(child)
    assert finish(child) == 130
    action = steps(load(out))["piston_top"]["action"]
    assert action["status"] == "done"
    assert action["readback"]["displacement_m"] == pytest.approx(-0.094, abs=0.5e-3)


def test_bench_read_back_mismatch_is_the_operators_call(tmp_path: Path):
    """With the simulated bench: each action confirmed at the terminal, the stroke read back
    and offered as the answer, a gas-pressure mismatch shown and accepted by the operator."""
    out = tmp_path / "charge.json"
    child = spawn("--out", out, "--operator", "J. Operator", "--backend", "sim")
    answer(child, "Execute this on the bench now? [y/n]", "y")  # piston to the top
    see(child, "read-back ok")
    answer(child, "Vacuum at the gas side", "180")
    answer(child, "Accumulator 1 (0.16 l): end cap", "25")
    answer(child, "Accumulator 2 (0.04 l): end cap", "25")
    answer(child, "Execute this on the bench now? [y/n]", "y")  # both SV10 open
    answer(child, "still carry air bubbles?", "n")
    answer(child, "Execute this on the bench now? [y/n]", "y")  # both closed
    answer(child, "Gas temperature", "20")
    answer(child, "Pre-charge pressure", "1.5")
    answer(child, "Execute this on the bench now? [y/n]", "n")  # valve 2 opened by hand
    answer(child, "Done? [y/n]", "y")
    answer(child, "Execute this on the bench now? [y/n]", "y")  # the 34.31 mm stroke
    see(child, "read-back MISMATCH p_acc2_gas")
    answer(child, "Accept the reading and continue? [y/n]", "y")
    answer(child, "Stroke actually made", "")  # Enter: the stroke the bench read back
    answer(child, "Gas temperature", "20")
    child.expect_exact("Gauge pressure after the stroke")
    interrupt(child)
    assert finish(child) == 130
    screen = child.logfile_read.getvalue()
    assert "[Enter = 34.3" in screen
    s = steps(load(out))
    assert s["acc2_precharge"]["action"]["executed_by"] == "operator"
    action = s["acc2_stroke"]["action"]
    stroke = s["acc2_stroke"]["answers"]["stroke_mm"]
    assert stroke["source"] == "default"
    assert stroke["value"] == pytest.approx(action["stroke_m"], abs=1e-5)
    assert s["acc2_stroke"]["answers"]["accept_mismatch"]["value"] is True
    assert [c["ok"] for c in action["checks"]] == [True, True, False]

"""`rigctl plan` as a user runs it (a subprocess), and the procedure files we ship."""

from __future__ import annotations

import csv
import itertools
import re
import textwrap
from pathlib import Path

import pytest

from rigctl.procedure import build_plan, check_plan, load_procedure, model_unavailable

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = sorted((ROOT / "procedures").glob("*.toml"))
REQUIRED = {
    "smoke",
    "damping-envelope",
    "spring",
    "friction",
    "blowoff",
    "valve-switching",
}


def test_the_required_procedures_are_shipped():
    assert {p.stem for p in SHIPPED} >= REQUIRED


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_every_shipped_procedure_plans_cleanly(cli, path):
    result = cli("plan", path)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "OK" in result.stdout and "Traceback" not in result.stderr
    assert "total time" in result.stdout


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_shipped_procedures_say_what_they_are_for(path, rig):
    text = path.read_text()
    header = text.split("\n\n")[0]
    assert header.startswith("#")
    assert "Thesis reference" in header and "Expected duration" in header
    plan = build_plan(load_procedure(path), rig)
    assert check_plan(plan, rig, predict_peaks=False) == []


def test_smoke_is_short_and_exercises_everything(rig):
    plan = build_plan(load_procedure(ROOT / "procedures" / "smoke.toml"), rig)
    assert plan.duration_s <= 60.0
    kinds = {s.kind for s in plan.segments}
    assert {"stroke", "hold", "move"} <= kinds
    assert {s.direction for s in plan.segments} >= {"compression", "rebound"}
    assert len({s.cvv_current_A for s in plan.segments}) >= 2
    assert len({s.accumulators for s in plan.segments}) >= 2
    assert any(s.actions for s in plan.segments)


def test_damping_envelope_covers_section_4_1_5(rig):
    plan = build_plan(load_procedure(ROOT / "procedures" / "damping-envelope.toml"), rig)
    strokes = [s for s in plan.segments if s.kind == "stroke"]
    speeds = {round(abs(s.nominal_velocity_m_s), 6) for s in strokes}
    currents = sorted({s.cvv_current_A for s in strokes})
    assert min(speeds) == 0.05 and max(speeds) == 1.0
    assert currents[0] == 0.0 and currents[-1] == 1.5
    fine = [i for i in currents if 0.3 <= i <= 1.0]
    assert len(fine) >= 8 and max(b - a for a, b in itertools.pairwise(fine)) <= 0.1
    # every (velocity, current) point in both directions
    points = {(round(s.nominal_velocity_m_s, 6), s.cvv_current_A) for s in strokes}
    assert len(points) == 2 * len(speeds) * len(currents)


def test_spring_covers_every_accumulator_selection(rig):
    plan = build_plan(load_procedure(ROOT / "procedures" / "spring.toml"), rig)
    strokes = [s for s in plan.segments if s.kind == "stroke"]
    assert {s.accumulators for s in strokes} == {"1", "2", "both", "none"}
    assert max(abs(s.nominal_velocity_m_s) for s in strokes) <= 0.01  # very low velocity


def test_blowoff_has_the_cvv_closed_and_valve_switching_switches(rig):
    blow = build_plan(load_procedure(ROOT / "procedures" / "blowoff.toml"), rig)
    assert {s.cvv_current_A for s in blow.segments if s.kind == "stroke"} == {0.0}
    sw = build_plan(load_procedure(ROOT / "procedures" / "valve-switching.toml"), rig)
    switched = [s for s in sw.segments if s.actions]
    assert any((a.valve1, a.valve2) != (s.valve1, s.valve2) for s in switched for a in s.actions)


BAD = """
    name = "too-fast"
    start_mm = -40

    [[step]]
    kind = "cycle"
    label = "too fast"
    between_mm = [-40, 40]
    velocity_mm_s = 1500
    accel_m_s2 = 30

    [[step]]
    kind = "stroke"
    label = "too far"
    to_mm = 99
    velocity_mm_s = 50
"""


def test_plan_refusal_through_the_cli(cli, tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(textwrap.dedent(BAD).lstrip())
    result = cli("plan", path, "--no-model")
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    err = result.stderr
    assert "plan refused: 3 of 3 segments" in err
    assert "nothing was moved" in " ".join(err.split())  # wherever a long tmp path wraps it
    lines = [ln.strip() for ln in err.splitlines() if ln.strip().startswith("segment ")]
    # one line per offending segment, each with the step's file line and the limit
    assert len(lines) == 3
    assert lines[0].startswith("segment 0 ('too fast: compression 1500 mm/s', step 1 at ")
    assert "at line 4)" in lines[0]
    assert f"error: {path}: plan refused" in err
    assert "velocity 1500 mm/s > limit 1100 mm/s" in lines[0]
    assert "at line 11)" in lines[2] and "displacement 99 mm > limit 95 mm" in lines[2]


def test_bad_input_through_the_cli_is_one_clear_error(cli, tmp_path):
    path = tmp_path / "typo.toml"
    path.write_text('[[step]]\nkind = "hold"\nduraton_s = 2\n')
    result = cli("plan", path)
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    assert f"{path}:3: step 1.duraton_s: unknown key" in result.stderr
    assert "did you mean 'duration_s'?" in result.stderr


def test_csv_output(cli, tmp_path):
    out = tmp_path / "plan.csv"
    result = cli("plan", ROOT / "procedures" / "smoke.toml", "--csv", out, "--no-model")
    assert result.returncode == 0, result.stderr
    assert str(out) in result.stderr
    with out.open() as fh:
        rows = list(csv.DictReader(fh))
    plan = build_plan(load_procedure(ROOT / "procedures" / "smoke.toml"), _rig())
    assert len(rows) == len(plan)
    assert [float(r["duration_s"]) for r in rows] == pytest.approx(
        [s.duration_s for s in plan.segments]
    )
    assert rows[1]["direction"] == "compression"


def _rig():
    from rigctl.rig.config import load_rig

    return load_rig()


@pytest.mark.skipif(model_unavailable() is not None, reason="reference model not available")
def test_refusal_on_predicted_pressure_through_the_cli(cli, tmp_path):
    # locked strut (oil only): 10 mm compresses the oil by about 40 MPa on top of 6.5 MPa
    path = tmp_path / "locked.toml"
    path.write_text(
        textwrap.dedent(
            """
            [[step]]
            kind = "stroke"
            label = "locked"
            to_mm = 10
            velocity_mm_s = 5
            accumulators = "none"
            """
        ).lstrip()
    )
    result = cli("plan", path)
    assert result.returncode == 2, result.stdout
    assert "Traceback" not in result.stderr
    lines = [ln.strip() for ln in result.stderr.splitlines() if ln.strip().startswith("segment")]
    assert len(lines) == 1
    assert lines[0].startswith("segment 0 ('locked: compression 5 mm/s', step 1 at line 1)")
    assert "predicted pressure" in lines[0] and "> limit 35 MPa" in lines[0]
    # the table still shows what was predicted, and the verdict is not OK
    assert "peak predicted pressure" in result.stdout and "OK" not in result.stdout


def test_help_states_units(cli):
    result = cli("plan", "--help")
    assert result.returncode == 0
    for unit in ("mm/s", "compression", "kN", "MPa", "SI"):
        assert unit in result.stdout


def test_a_tighter_rig_file_refuses_the_smoke_test(cli, tmp_path):
    from rigctl.rig.config import default_rig_path

    rig_text = default_rig_path().read_text()
    assert "velocity_max_mm_s = 1100.0" in rig_text
    tight = tmp_path / "tight-rig.toml"
    tight.write_text(rig_text.replace("velocity_max_mm_s = 1100.0", "velocity_max_mm_s = 150.0"))
    smoke = ROOT / "procedures" / "smoke.toml"
    result = cli("plan", smoke, "--rig", tight, "--no-model")
    assert result.returncode == 2 and "Traceback" not in result.stderr
    plan = build_plan(load_procedure(smoke), _rig())
    too_fast = [s.index for s in plan.segments if abs(s.nominal_velocity_m_s) > 0.150]
    assert len(too_fast) == 8  # 200 and 400 mm/s, both ways, twice
    lines = [ln.strip() for ln in result.stderr.splitlines() if ln.strip().startswith("segment")]
    assert [int(ln.split()[1]) for ln in lines] == too_fast
    assert all("> limit 150 mm/s" in ln for ln in lines)


def test_brackets_in_messages_reach_the_user(cli, tmp_path):
    path = tmp_path / "single.toml"
    path.write_text('[step]\nkind = "hold"\nduration_s = 1\n')
    result = cli("plan", path)
    assert result.returncode == 2
    assert "write [[step]] (double brackets)" in result.stderr


@pytest.mark.parametrize("where", ["missing-folder/plan.csv", "."], ids=["missing", "a-folder"])
def test_csv_that_cannot_be_written_is_an_error_not_a_traceback(cli, tmp_path, where):
    result = cli(
        "plan", ROOT / "procedures" / "smoke.toml", "--no-model", "--csv", where, cwd=tmp_path
    )
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    assert "--csv: cannot write the segment table" in result.stderr


def test_a_plan_longer_than_a_day_is_refused_before_the_prediction(cli, tmp_path):
    # 1000 cycles of 80 mm each way at 1 mm/s: 160 000 s; predicting a plan that long at
    # 2 kHz would need gigabytes (a slower one died with MemoryError and a traceback).
    # (Velocities below 1 mm/s are refused on their own as a unit slip.)
    slow = tmp_path / "slow.toml"
    slow.write_text(
        'name = "slow"\n[[step]]\nkind = "cycle"\nbetween_mm = [-40, 40]\nvelocity_mm_s = 1\n'
        "repeat = 1000\n"
    )
    result = cli("plan", slow, timeout=60)
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    text = " ".join(result.stderr.split())
    assert re.search(rf"{re.escape(str(slow))}:2: step 1: the plan would take 16\d{{4}} s", text)
    assert "at most 86400 s" in text


@pytest.mark.parametrize("columns", [80, 120, 160])
def test_the_segment_table_fits_the_terminal_without_cutting_numbers(cli, columns):
    # valve-switching has changes inside segments (1.50→0.00@0mm), the widest cells we ship;
    # at 80 and 120 columns the right-hand columns used to be cut off (peak pressure, t s)
    from tests.conftest import run_cli

    result = run_cli("plan", ROOT / "procedures" / "valve-switching.toml", columns=columns)
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert max(len(line) for line in lines) <= columns
    header = next(line for line in lines if line.lstrip().startswith("#"))
    for name in ("#", "kind", "v mm/s", "stroke mm", "CVV A", "acc", "t s", "F kN", "p MPa"):
        assert name in header, (name, header)
    row12 = next(line for line in lines if line.split()[:2] == ["12", "stroke"])
    # CVV, duration, peak force and peak pressure: four numbers with two decimals at least
    # (the CVV change may sit on the cell's second line)
    assert len(re.findall(r"(?<![\d.])\d+\.\d\d(?![\d.])", row12)) >= 4, row12


def test_a_pressure_below_atmospheric_is_not_called_cavitation_the_model_leaves_out(cli):
    """The blow-off procedure's fast rebound takes the strut side below atmospheric but not
    down to the model's cavitation floor: the note gives the absolute pressure and says the
    model does not cavitate there (it said the model 'does not include' cavitation, which the
    envelope's note said it does)."""
    from rigctl.rig.config import load_rig

    r = cli("plan", ROOT / "procedures" / "blowoff.toml")
    text = " ".join(r.stdout.split())
    assert "below atmospheric" in text and "kPa abs" in text, text
    floor = load_rig().model.cavitation_pressure_Pa / 1e3
    assert f"above its cavitation floor of {floor:g} kPa abs" in text
    assert "does not include" not in text

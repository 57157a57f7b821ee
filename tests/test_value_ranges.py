"""Numbers in rig and procedure files have plausible ranges: a slipped exponent or unit is
refused before anything moves, naming the field, the value, the range and, where another
unit of the same quantity would fit, that unit. The packaged rig file and the procedures are
the starting point; each case changes one line."""

from __future__ import annotations

import re

import pytest

from rigctl.errors import ConfigError, ProcedureError
from rigctl.procedure import load_procedure
from rigctl.rig.config import default_rig_path, load_rig
from tests.conftest import ROOT, run_cli

PROTOTYPE = default_rig_path().read_text()
SMOKE = (ROOT / "procedures" / "smoke.toml").read_text()


def _edit(text: str, old: str, new: str) -> str:
    assert re.search(old, text, flags=re.M), old
    return re.sub(old, new, text, count=1, flags=re.M)


@pytest.mark.parametrize(
    ("old", "new", "field", "allowed"),
    [
        # the case: the run then aborted on a displacement of ±125 mm
        (r"^noise_mm = 0.01", "noise_mm = 1e23", "displacement.noise_mm", "0 to 25 mm"),
        (r"^offset_N = 0.0", "offset_N = 5e6", "force.offset_N", "-98000 to 98000 N"),
        (r"^filter_Hz = 256.0", "filter_Hz = 2560", "p_strut.filter_Hz", "1 to 1000 Hz"),
        (r"^stroke_max_mm = 100.0", "stroke_max_mm = 1e5", "stroke_max_mm", None),
        (r"^force_max_kN = 25.0", "force_max_kN = 25e6", "actuator.force_max_kN", None),
        (r"^rate_Hz = 2000.0", "rate_Hz = 2", "daq.rate_Hz", None),
    ],
)
def test_implausible_rig_numbers_are_refused(tmp_path, old, new, field, allowed):
    rig = tmp_path / "rig.toml"
    rig.write_text(_edit(PROTOTYPE, old, new))
    with pytest.raises(ConfigError) as caught:
        load_rig(rig)
    err = caught.value
    assert err.field is not None and err.field.endswith(field)
    assert err.line is not None and err.file is not None
    if allowed is not None:
        assert allowed in (err.allowed or "")


@pytest.mark.parametrize(
    ("old", "new", "meant"),
    [
        (r"^rate_Hz = 2000.0", "rate_Hz = 2", "rate_kHz"),
        (r"^velocity_max_mm_s = 1200.0", "velocity_max_m_s = 1200", "velocity_max_mm_s"),
        (r"^force_max_kN = 25.0", "force_max_N = 25", None),  # 25 N is in range: a bad rig
    ],
)
def test_a_refusal_names_the_unit_that_was_probably_meant(tmp_path, old, new, meant):
    rig = tmp_path / "rig.toml"
    rig.write_text(_edit(PROTOTYPE, old, new))
    if meant is None:
        # in range as written: not a unit slip (the limits then refuse it against the
        # actuator, a different message)
        with pytest.raises(ConfigError) as caught:
            load_rig(rig)
        assert "meant" not in (caught.value.hint or "")
        return
    with pytest.raises(ConfigError) as caught:
        load_rig(rig)
    assert f"was {meant} meant?" in (caught.value.hint or "")


def test_a_velocity_list_in_m_s_written_as_mm_s_is_refused_with_the_slip_named(tmp_path):
    proc = tmp_path / "slow.toml"
    proc.write_text(
        _edit(SMOKE, r"^velocity_mm_s = \[50, 200, 400\]", "velocity_mm_s = [0.05, 0.2, 0.4]")
    )
    with pytest.raises(ProcedureError) as caught:
        load_procedure(proc)
    err = caught.value
    # the line of the edited key in the file (1-based), as an editor shows it
    line = 1 + proc.read_text().splitlines().index("velocity_mm_s = [0.05, 0.2, 0.4]")
    assert err.field == "step 1.velocity_mm_s" and err.line == line
    assert "these look like m/s written as mm/s: velocity_mm_s = [50, 200, 400]" in (err.hint or "")
    # the command says the same, once, and moves nothing (exit 2)
    done = run_cli("run", proc, "--out", tmp_path / "runs")
    assert done.returncode == 2 and "look like m/s" in done.stderr
    assert "Traceback" not in done.stderr and not (tmp_path / "runs").exists()


def test_a_velocity_in_mm_s_written_as_m_s_is_refused_with_the_slip_named(tmp_path):
    proc = tmp_path / "fast.toml"
    proc.write_text(_edit(SMOKE, r"^velocity_mm_s = \[50, 200, 400\]", "velocity_m_s = 50"))
    with pytest.raises(ProcedureError) as caught:
        load_procedure(proc)
    assert "was velocity_mm_s meant?" in (caught.value.hint or "")


def test_slow_friction_velocities_are_still_accepted():
    # 2-100 mm/s: the friction procedure's own list stays valid
    proc = load_procedure(ROOT / "procedures" / "friction.toml")
    assert min(v for s in proc.steps for v in s.velocities_m_s) == pytest.approx(2e-3)

"""`rigctl model simulate | spring` refuse results outside the model's physical range.

The case that prompted it: oil compressibility off, only accumulator 2 (0.04 l) open, a 50 mm
stroke; 0.04 l of gas fills 49.74 mm of the 32 mm piston's stroke, so the stroke asks for
more oil than the gas makes room for. The model printed 4e11 Pa and a negative gas
temperature. The truths here: the geometry of the strut (gas volume = V0 - A x with the oil
incompressible) and the reference equation of state for nitrogen (CoolProp, Span et al. 2000).
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import run_cli
from tests.helpers.coolprop import PropsSI

A_PISTON = math.pi / 4 * 0.032**2
V_ACC2 = 0.04e-3  # thesis 3.4: accumulator 2 gas volume at the charge position [m³]
P_ATM = 101325.0
T_AMB = 293.15
LIMIT_PA = 100e6  # the stated pressure limit (rigctl.model.strut.GAS_PRESSURE_LIMIT_PA)

#: a 50 mm compression at 50 mm/s, 1 kHz: 0.05 mm per row
T_RAMP = np.arange(0.0, 1.0005, 1e-3)
X_RAMP = 0.05 * T_RAMP


def _input(tmp_path: Path, valve1: int = 0, valve2: int = 1) -> Path:
    path = tmp_path / "stroke.csv"
    rows = ["time_s,displacement_m,cvv_current_A,valve1,valve2"]
    rows += [f"{t:.4f},{x:.6f},0.5,{valve1},{valve2}" for t, x in zip(T_RAMP, X_RAMP, strict=True)]
    path.write_text("\n".join(rows) + "\n")
    return path


def _params(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "strut.toml"
    path.write_text(text)
    return path


def _refused(result, *needles: str) -> str:
    assert result.returncode == 2, (result.returncode, result.stdout, result.stderr)
    assert "Traceback" not in result.stderr + result.stdout
    err = " ".join(result.stderr.split())  # rich wraps at the terminal width
    for needle in needles:
        assert needle in err, (needle, err)
    return err


def _cp_pressure(mass_kg: float, volume_m3: float) -> float:
    return float(PropsSI("P", "T", T_AMB, "D", mass_kg / volume_m3, "Nitrogen"))


def test_the_reported_case_is_refused_not_printed(tmp_path: Path) -> None:
    """Energy equation on (the default), oil compressibility off, accumulator 2 alone, 50 mm."""
    out = tmp_path / "out.csv"
    params = _params(tmp_path, "oil_compressibility_enabled = false\n")
    result = run_cli(
        "model", "simulate", _input(tmp_path), "--params", params, "--csv", out
    )  # fmt: skip
    err = _refused(result, "outside the physical range", "accumulator 2", "at t = ")
    assert "49.7 mm of stroke (oil compressibility off)" in err
    assert not out.exists()
    assert result.stdout == ""
    # without --csv neither: no summary table of the numbers
    summary = run_cli("model", "simulate", _input(tmp_path), "--params", params)
    _refused(summary, "accumulator 2")
    assert summary.stdout == ""


def test_pressure_limit_row_follows_the_reference_equation_of_state(tmp_path: Path) -> None:
    """Isothermal (energy equation off) and incompressible oil: the gas volume is V0 - A x, and
    the first refused row is where nitrogen passes 100 MPa (CoolProp, within the 2.5 % the
    model's BWR is off it there)."""
    params = _params(
        tmp_path, "oil_compressibility_enabled = false\nenergy_equation_enabled = false\n"
    )
    path = _input(tmp_path)
    err = _refused(
        run_cli("model", "simulate", path, "--params", params),
        "accumulator 2: gas pressure beyond the nitrogen equation of state's validity",
        "allowed absolute gas pressure <= 100 MPa",
    )
    line = int(re.search(r"stroke\.csv:(\d+):", err).group(1))
    k = line - 2  # the header is line 1
    mass = V_ACC2 * PropsSI("D", "T", T_AMB, "P", 6.5e6 + P_ATM, "Nitrogen")
    p_here = _cp_pressure(mass, V_ACC2 - A_PISTON * X_RAMP[k])
    p_before = _cp_pressure(mass, V_ACC2 - A_PISTON * X_RAMP[k - 1])
    assert p_before < LIMIT_PA * 1.025 and p_here > LIMIT_PA * 0.975, (k, p_before, p_here)
    assert f"displacement {X_RAMP[k] * 1e3:.3f} mm" in err


def test_gas_volume_at_the_floor_is_refused_at_its_first_row(tmp_path: Path) -> None:
    """A low charge (0.1 MPa gauge) stays below the pressure limit up to the model's volume floor
    (2 % of the charge volume): the first refused row is the first whose stroke leaves the gas
    no more than that, by geometry."""
    params = _params(
        tmp_path,
        "oil_compressibility_enabled = false\nenergy_equation_enabled = false\n"
        "acc2_charge_pressure_Pa = 1e5\n",
    )
    err = _refused(
        run_cli("model", "simulate", _input(tmp_path), "--params", params),
        "accumulator 2: gas volume pushed to the model's floor",
        "allowed gas volume > 0.8 ml (2% of the charge volume)",
    )
    line = int(re.search(r"stroke\.csv:(\d+):", err).group(1))
    asked = V_ACC2 - A_PISTON * X_RAMP
    expected = int(np.argmax(asked <= 0.02 * V_ACC2 * (1 + 1e-6)))
    assert line - 2 == expected


def test_valid_strokes_still_give_numbers(tmp_path: Path) -> None:
    """The same 50 mm stroke with the oil compressible (the default) or with accumulator 1."""
    for valves, text in (((0, 1), ""), ((1, 0), "oil_compressibility_enabled = false\n")):
        out = tmp_path / "out.csv"
        result = run_cli(
            "model", "simulate", _input(tmp_path, *valves), "--params", _params(tmp_path, text),
            "--csv", out,
        )  # fmt: skip
        assert result.returncode == 0, result.stderr
        data = np.genfromtxt(out, delimiter=",", names=True)
        assert data.size == T_RAMP.size
        for name in ("p_acc1_Pa", "p_acc2_Pa"):
            assert np.all(data[name] + P_ATM <= LIMIT_PA)
        for name in ("T_gas1_K", "T_gas2_K"):
            assert np.all(data[name] > 0.0)


@pytest.mark.parametrize("process", ["isothermal", "adiabatic"])
def test_spring_curve_beyond_the_limit_is_refused(tmp_path: Path, process: str) -> None:
    params = _params(tmp_path, "oil_compressibility_enabled = false\n")
    out = tmp_path / "spring.csv"
    result = run_cli(
        "model", "spring", "--accumulators", "2", "--displacement-max-mm", "49.6",
        "--process", process, "--params", params, "--csv", out,
    )  # fmt: skip
    err = _refused(result, "accumulator 2: gas pressure beyond", "<= 100 MPa")
    assert not out.exists()
    if process == "isothermal":
        # 201 points from -30 to 49.6 mm; the first past 100 MPa by CoolProp
        x = np.linspace(-30.0, 49.6, 201) * 1e-3
        mass = V_ACC2 * PropsSI("D", "T", T_AMB, "P", 6.5e6 + P_ATM, "Nitrogen")
        x_mm = float(re.search(r"at displacement (-?[\d.]+) mm", err).group(1))
        k = int(np.argmin(np.abs(x - x_mm * 1e-3)))
        assert _cp_pressure(mass, V_ACC2 - A_PISTON * x[k]) > LIMIT_PA * 0.975
        assert _cp_pressure(mass, V_ACC2 - A_PISTON * x[k - 1]) < LIMIT_PA * 1.025


def test_spring_at_the_floor_is_refused(tmp_path: Path) -> None:
    params = _params(
        tmp_path, "oil_compressibility_enabled = false\nacc2_charge_pressure_Pa = 1e5\n"
    )
    err = _refused(
        run_cli(
            "model",
            "spring",
            "--accumulators",
            "2",
            "--displacement-min-mm",
            "0",
            "--displacement-max-mm",
            "49.6",
            "--step-mm",
            "0.1",
            "--params",
            params,
        ),
        "gas volume pushed to the model's floor",
    )
    # the first point with V0 - A x <= 2 % of V0: x >= 0.98 V0 / A = 48.74 mm -> 48.8 mm
    assert "at displacement 48.800 mm" in err


def test_temperature_at_or_below_zero_is_refused() -> None:
    """A result with a gas temperature <= 0 K (as the reported case produced) is refused, naming
    the accumulator and the sample; the other accumulator's is a closed, valid one."""
    from rigctl.errors import ModelRangeError
    from rigctl.model.strut import StrutModel

    model = StrutModel()
    state = model.initial_state(True, False)
    t = np.arange(0.0, 0.1, 1e-3)
    result, _ = model.run(state, t, 0.01 * t, 0.5, True, False)
    model.check_range(result, state)  # a valid stroke passes
    result.T_gas2[40] = -3.0
    with pytest.raises(ModelRangeError) as info:
        model.check_range(result, state)
    assert info.value.sample == 40
    assert "accumulator 2: gas temperature at or below absolute zero" in str(info.value)


def test_the_pressure_limit_is_where_the_model_eos_holds() -> None:
    """The stated limit: up to 100 MPa the model's BWR is within 2.5 % of CoolProp (250-600 K)."""
    from rigctl.model import nitrogen
    from rigctl.model.strut import GAS_PRESSURE_LIMIT_PA

    assert GAS_PRESSURE_LIMIT_PA == LIMIT_PA
    worst = 0.0
    for temp in (250.0, 293.15, 350.0, 400.0, 500.0, 600.0):
        for p in np.linspace(1e6, GAS_PRESSURE_LIMIT_PA, 12):
            rho = PropsSI("D", "T", temp, "P", p, "Nitrogen")
            worst = max(worst, abs(float(nitrogen.pressure(1 / rho, temp)) / p - 1))
    assert worst < 0.025


def test_the_help_states_the_limits_in_use():
    from rigctl.model.strut import GAS_PRESSURE_LIMIT_PA, GAS_TEMPERATURE_LIMIT_K

    for command in ("simulate", "spring"):
        text = " ".join(run_cli("model", command, "--help", columns=200).stdout.split())
        assert f"gas above {GAS_PRESSURE_LIMIT_PA / 1e6:g} MPa absolute" in text
        assert f"or {GAS_TEMPERATURE_LIMIT_K:g} K) is refused (exit 2)" in text

"""`rigctl model ...` run as a user runs it: a subprocess, real files, bad input."""

from __future__ import annotations

import csv
import io
import itertools
import math
from pathlib import Path

import pytest

from tests.conftest import run_cli

A_PISTON = math.pi / 4 * 0.032**2
CD_AP = 0.62 * 1.33e-6  # eq. 4.21


def _rows(text: str) -> list[dict[str, float]]:
    return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(io.StringIO(text))]


def _ok(result) -> None:
    assert result.returncode == 0, result.stderr
    assert "Traceback" not in result.stderr


def _refused(result, *needles: str) -> None:
    assert result.returncode != 0
    assert "Traceback" not in result.stderr + result.stdout
    for needle in needles:
        assert needle in result.stderr, (needle, result.stderr)


# --- damping ----------------------------------------------------------------------------------
def test_damping_csv_and_plot(tmp_path: Path) -> None:
    out, png = tmp_path / "d.csv", tmp_path / "d.png"
    result = run_cli(
        "model", "damping", "--current", "0", "--velocity-max", "0.5", "--step", "0.05",
        "--csv", out, "--plot", png,
    )  # fmt: skip
    _ok(result)
    assert str(out) in result.stdout and str(png) in result.stdout
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    text = out.read_text()
    assert text.splitlines()[0] == "velocity_m_s,delta_p_Pa,force_N"
    rows = _rows(text)
    assert len(rows) == 21
    assert rows[0]["velocity_m_s"] == pytest.approx(-0.5)
    assert rows[-1]["velocity_m_s"] == pytest.approx(0.5)
    by_v = {round(r["velocity_m_s"], 3): r for r in rows}
    # 0.05 m/s at 0 A is stage 1: dP = rho/2 (A_piston v / (C_d A_p))^2, rho = 870 kg/m3
    expected = 0.5 * 870 * (A_PISTON * 0.05 / CD_AP) ** 2
    assert by_v[0.05]["delta_p_Pa"] == pytest.approx(expected, rel=1e-6)
    assert by_v[0.05]["force_N"] == pytest.approx(expected * A_PISTON, rel=1e-6)
    assert by_v[-0.05]["force_N"] == pytest.approx(-expected * A_PISTON, rel=1e-6)
    assert by_v[0.0]["force_N"] == 0.0
    for r in rows:  # compression > 0 pushes back
        assert math.copysign(1, r["force_N"]) == math.copysign(1, r["velocity_m_s"]) or (
            r["velocity_m_s"] == 0
        )


def test_damping_to_stdout_and_summary() -> None:
    result = run_cli("model", "damping", "--current", "0.6", "--step", "0.25", "--csv", "-")
    _ok(result)
    rows = _rows(result.stdout)
    assert [r["velocity_m_s"] for r in rows] == [k * 0.25 for k in range(-4, 5)]
    summary = run_cli("model", "damping", "--current", "0.6")
    _ok(summary)
    assert "blow-off, compression" in summary.stdout
    assert "--csv" in summary.stdout


@pytest.mark.parametrize("bad", ["1.6", "-0.1", "nan"])
def test_damping_refuses_current_outside_range(bad: str) -> None:
    _refused(run_cli("model", "damping", "--current", bad), "--current", "1.5 A")


def test_damping_refuses_bad_step() -> None:
    _refused(run_cli("model", "damping", "--current", "0.6", "--step", "0"), "--step")


def test_damping_help_states_units() -> None:
    result = run_cli("model", "damping", "--help")
    _ok(result)
    for unit in ("[A]", "[m/s]", "velocity_m_s"):
        assert unit in result.stdout


# --- params -----------------------------------------------------------------------------------
def test_params_lists_every_parameter_and_marks_overrides(tmp_path: Path) -> None:
    from rigctl.model.params import StrutParams

    path = tmp_path / "p.toml"
    path.write_text("thermal_time_constant_s = 3.2\n", encoding="utf-8")
    result = run_cli("model", "params", "--params", path)
    _ok(result)
    for name, _value, _spec in StrutParams().items():
        assert name in result.stdout, name
    line = next(ln for ln in result.stdout.splitlines() if "thermal_time_constant_s" in ln)
    assert "*" in line and "3.2" in line
    assert "assumed:" in result.stdout and "eq. 4.21" in result.stdout


def test_params_file_errors_name_file_line_parameter_range(tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text("oil_density_kg_m3 = 870\nthermal_time_constant_s = -1\n", encoding="utf-8")
    for command in (("params",), ("damping", "--current", "0.6")):
        result = run_cli("model", *command, "--params", path)
        _refused(result, f"{path}:2", "thermal_time_constant_s", "0 <")
    typo = tmp_path / "typo.toml"
    typo.write_text("friction_enable = false\n", encoding="utf-8")
    _refused(run_cli("model", "params", "--params", typo), "typo.toml:1", "friction_enabled")


# --- spring -----------------------------------------------------------------------------------
def test_spring_csv_and_plot(tmp_path: Path) -> None:
    out, png = tmp_path / "s.csv", tmp_path / "s.png"
    result = run_cli(
        "model", "spring", "--accumulators", "2", "--displacement-min-mm", "-20",
        "--displacement-max-mm", "30", "--step-mm", "1", "--csv", out, "--plot", png,
    )  # fmt: skip
    _ok(result)
    assert png.read_bytes()[:4] == b"\x89PNG"
    text = out.read_text()
    assert text.splitlines()[0] == "displacement_m,pressure_Pa,temperature_K,force_N"
    rows = _rows(text)
    assert len(rows) == 51
    at_zero = next(r for r in rows if abs(r["displacement_m"]) < 1e-12)
    # the charge position: 6.5 MPa gauge, 6.5e6 * 8.0425e-4 m2 = 5228 N (thesis 3.4.1: "5 kN")
    assert at_zero["pressure_Pa"] == pytest.approx(6.5e6, rel=2e-3)
    assert at_zero["force_N"] == pytest.approx(6.5e6 * A_PISTON, rel=2e-3)
    forces = [r["force_N"] for r in rows]
    assert all(b > a for a, b in itertools.pairwise(forces))  # stiffens in compression
    assert all(r["temperature_K"] == pytest.approx(293.15, abs=0.01) for r in rows)


def test_spring_adiabatic_is_stiffer_and_default_summary() -> None:
    iso = _rows(run_cli("model", "spring", "--accumulators", "both", "--csv", "-").stdout)
    adi = run_cli(
        "model", "spring", "--accumulators", "both", "--process", "adiabatic", "--csv", "-"
    )
    _ok(adi)
    adia = _rows(adi.stdout)
    assert adia[-1]["force_N"] > iso[-1]["force_N"]  # compressed adiabatically: hotter, stiffer
    assert adia[-1]["temperature_K"] > 293.15 + 10
    summary = run_cli("model", "spring", "--accumulators", "1")
    _ok(summary)
    assert "--csv" in summary.stdout


def test_spring_refuses_bad_selection() -> None:
    _refused(run_cli("model", "spring", "--accumulators", "3"), "--accumulators", "both")
    _refused(run_cli("model", "spring", "--process", "polytropic"), "--process")


# --- simulate ---------------------------------------------------------------------------------
def _write_input(path: Path, rows: list[str], header: str | None = None) -> Path:
    header = header or "time_s,displacement_m,cvv_current_A,valve1,valve2"
    path.write_text(header + "\n" + "\n".join(rows) + "\n", encoding="utf-8")
    return path


def _stroke_rows(n: int = 400) -> list[str]:
    # 0.2 s at rest, then 0.1 m/s compression; valve 2 opens half way
    rows = []
    for k in range(n):
        t = k / 1000.0
        x = max(0.0, t - 0.2) * 0.1
        rows.append(f"{t:.6f},{x:.9f},0.6,1,{1 if k > n // 2 else 0}")
    return rows


def test_simulate_csv_and_plot(tmp_path: Path) -> None:
    src = _write_input(tmp_path / "in.csv", _stroke_rows())
    out, png = tmp_path / "out.csv", tmp_path / "out.png"
    result = run_cli("model", "simulate", src, "--csv", out, "--plot", png)
    _ok(result)
    assert str(out) in result.stdout
    assert png.read_bytes()[:4] == b"\x89PNG"
    text = out.read_text()
    header = text.splitlines()[0].split(",")
    assert header == [
        "time_s", "displacement_m", "velocity_m_s", "force_N", "delta_p_Pa", "p_strut_Pa",
        "p_acc1_Pa", "p_acc2_Pa", "T_gas1_K", "T_gas2_K", "q_acc1_m3_s", "q_acc2_m3_s",
        "friction_N", "cavity_volume_m3", "q_valve_m3_s",
    ]  # fmt: skip
    rows = _rows(text)
    assert len(rows) == 400
    # at rest at the charge position: 6.5 MPa on the piston
    assert rows[100]["force_N"] == pytest.approx(6.5e6 * A_PISTON, rel=2e-3)
    # compressing at 0.1 m/s: velocity, damping and friction positive
    assert rows[300]["velocity_m_s"] == pytest.approx(0.1, rel=1e-6)
    assert rows[300]["delta_p_Pa"] > 0 and rows[300]["friction_N"] > 0
    assert rows[300]["force_N"] > rows[100]["force_N"]


def test_simulate_with_velocity_column_and_summary(tmp_path: Path) -> None:
    rows = [r + ",0.0" for r in _stroke_rows(50)]
    src = _write_input(
        tmp_path / "in.csv", rows, "time_s,displacement_m,cvv_current_A,valve1,valve2,velocity_m_s"
    )
    result = run_cli("model", "simulate", src)
    _ok(result)
    assert "50 samples" in result.stdout and "--csv" in result.stdout


BAD_CSV = [
    (["0,0,0.6,1"], "time_s,displacement_m,cvv_current_A,valve1", ["valve2", "missing"]),
    (["0,0,0.6,1,0", "0.001,0,0.6,1,0", "0.001,0,0.6,1,0"], None, [":4", "time_s"]),
    (["0,0,0.6,1,0", "0.001,nan,0.6,1,0"], None, [":3", "displacement_m"]),
    (["0,0,0.6,1,0", "0.001,0,1.8,1,0"], None, [":3", "cvv_current_A", "1.5 A"]),
    (["0,0,0.6,1,0", "0.001,0,0.6,2,0"], None, [":3", "valve1"]),
    (["0,0,0.6,1,0", "0.001,abc,0.6,1,0"], None, [":3", "not a number"]),
    (["0,0,0.6,1,0", "0.001,0,0.6,1,0,7"], None, [":3", "6 values"]),
    (["0,0,0.6,1,0"], "time_s,displacement_m,cvv_current_A,valve1,valve2,force_N", ["force_N"]),
]


@pytest.mark.parametrize(("rows", "header", "needles"), [BAD_CSV[0], BAD_CSV[3]])
def test_simulate_refuses_bad_csv(
    tmp_path: Path, rows: list[str], header: str | None, needles: list[str]
) -> None:
    src = _write_input(tmp_path / "bad.csv", rows, header)
    _refused(run_cli("model", "simulate", src, "--csv", tmp_path / "o.csv"), "bad.csv", *needles)
    assert not (tmp_path / "o.csv").exists()


@pytest.mark.parametrize(("rows", "header", "needles"), BAD_CSV)
def test_simulate_input_errors_name_line_and_column(
    tmp_path: Path, rows: list[str], header: str | None, needles: list[str]
) -> None:
    """The reader behind `rigctl model simulate`, in-process: every kind of bad input."""
    from rigctl.cli.model import _read_sim_csv
    from rigctl.errors import RigctlError

    src = _write_input(tmp_path / "bad.csv", rows, header)
    with pytest.raises(RigctlError) as info:
        _read_sim_csv(src, 1.5)
    text = str(info.value)
    assert "bad.csv" in text
    for needle in needles:
        assert needle in text, (needle, text)


def test_simulate_reader_accepts_blank_lines_and_spaces(tmp_path: Path) -> None:
    from rigctl.cli.model import _read_sim_csv

    src = tmp_path / "ok.csv"
    src.write_text(
        "time_s, displacement_m, cvv_current_A, valve1, valve2\n0, 0, 0.6, 1, 0\n\n"
        "0.001, 1e-4, 0.6, 1, 1\n",
        encoding="utf-8",
    )
    data = _read_sim_csv(src, 1.5)
    assert list(data["displacement_m"]) == [0.0, 1e-4]
    assert list(data["valve2"]) == [0.0, 1.0]


def test_simulate_help_documents_columns() -> None:
    result = run_cli("model", "simulate", "--help")
    _ok(result)
    for name in ("time_s", "displacement_m", "cvv_current_A", "valve1", "velocity_m_s"):
        assert name in result.stdout


def test_params_file_applies_to_spring_and_simulate(tmp_path: Path) -> None:
    params = tmp_path / "p.toml"
    params.write_text(
        "acc2_charge_pressure_Pa = 5.0e6\nfriction_enabled = false\n", encoding="utf-8"
    )
    spring = run_cli(
        "model", "spring", "--accumulators", "2", "--displacement-min-mm", "-1",
        "--displacement-max-mm", "1", "--step-mm", "1", "--csv", "-", "--params", params,
    )  # fmt: skip
    _ok(spring)
    at_zero = _rows(spring.stdout)[1]
    assert at_zero["displacement_m"] == 0.0
    assert at_zero["force_N"] == pytest.approx(5.0e6 * A_PISTON, rel=2e-3)
    src = _write_input(tmp_path / "in.csv", _stroke_rows(300))
    sim = run_cli("model", "simulate", src, "--csv", "-", "--params", params)
    _ok(sim)
    rows = _rows(sim.stdout)
    assert all(r["friction_N"] == 0.0 for r in rows)
    assert rows[250]["velocity_m_s"] == pytest.approx(0.1, rel=1e-6)


# --- absurd ranges and figure paths: refused before any work, the allowed range named ---------


def test_spring_range_is_bounded_by_the_gas_volumes(tmp_path):
    # both accumulators: gas volume 0.16 l + 0.04 l = 200 ml on the 32 mm piston (804.2 mm2)
    # is gone after 248.7 mm of compression; a kilometre of stroke is a typing slip
    result = run_cli("model", "spring", "--displacement-max-mm", "1e6", cwd=tmp_path)
    _refused(result, "--displacement-max-mm", "248.7 mm")
    # accumulator 2 alone: (67.59 - 40) ml of room behind its floating piston -> 34.3 mm rebound
    result = run_cli(
        "model", "spring", "--accumulators", "2", "--displacement-min-mm", "-200", cwd=tmp_path
    )
    _refused(result, "--displacement-min-mm", "-34.3 <")
    _ok(run_cli("model", "spring", "--accumulators", "2", cwd=tmp_path))  # the default range


def test_damping_velocity_beyond_the_model_is_refused(tmp_path):
    _refused(
        run_cli("model", "damping", "--current", "0.5", "--velocity-max", "1000", cwd=tmp_path),
        "--velocity-max",
        "10 m/s",
    )


def test_simulate_refuses_a_displacement_jump(tmp_path):
    src = tmp_path / "jump.csv"
    src.write_text(
        "time_s,displacement_m,cvv_current_A,valve1,valve2\n"
        "0,0,0,1,0\n0.001,0,0,1,0\n0.002,5,0,1,0\n"  # 5 m in 1 ms: 5000 m/s
    )
    _refused(run_cli("model", "simulate", src, cwd=tmp_path), "jump.csv:4", "5000 m/s")


@pytest.mark.parametrize(
    ("plot", "needle"),
    [("figure.jpg", "unknown figure format"), ("figure", "no suffix"), (".", "is a folder")],
)
def test_plot_path_must_be_a_png_or_svg_file(tmp_path, plot, needle):
    result = run_cli("model", "damping", "--current", "0.5", "--plot", plot, cwd=tmp_path)
    _refused(result, "--plot", needle)
    assert not list(tmp_path.iterdir())  # nothing written (matplotlib would add .png)


def test_params_on_a_narrow_terminal_keeps_the_sources_readable(tmp_path):
    result = run_cli("model", "params", columns=80, cwd=tmp_path)
    _ok(result)
    lines = result.stdout.splitlines()
    assert max(len(line) for line in lines) <= 80
    # the source sits under the name, not squeezed into a column a few characters wide
    assert any("thesis 3.4, 4.1.3: 32 mm" in line for line in lines)


def test_damping_says_where_its_parameters_came_from(tmp_path: Path) -> None:
    """With --params the command names the file and the parameters it set (an identified
    strut.toml may set none that the damping curve uses); without, the thesis prototype's."""
    path = tmp_path / "strut.toml"
    path.write_text("friction_dynamic_rebound_N = 76.0\nblowoff_preload_rebound_m = 4e-4\n")
    result = run_cli("model", "damping", "--current", "0.6", "--params", path, "--csv", "-")
    _ok(result)
    said = " ".join(result.stderr.split())
    assert (
        f"model parameters: 2 from {path} (blowoff_preload_rebound_m, "
        "friction_dynamic_rebound_N), the others the thesis prototype's" in said
    )
    assert result.stdout.startswith("velocity_m_s,")  # stdout stays the CSV alone
    nominal = run_cli("model", "damping", "--current", "0.6")
    _ok(nominal)
    assert "model parameters: the thesis prototype's (no --params)" in nominal.stderr

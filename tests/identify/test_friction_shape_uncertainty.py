"""A stated uncertainty of the look-up's shape (v_p, v_d) carries into the static friction.

`rigctl identify RUN --params FILE` as a user runs it, on the recorded smoke run (sample_runs/),
with FILE's ``[standard_error]`` table stating σ of v_p and v_d. The truth is written here by
hand from the look-up (rigctl.model.friction, fig. 4.11) solved for F_s:

    |v| >  v_p:  F_s = F_d + (|F| − F_d)·E,  E = exp((|v| − v_p)/v_d)
                 dF_s/dv_p = −(|F| − F_d)·E / v_d
                 dF_s/dv_d = −(|F| − F_d)·E·(|v| − v_p) / v_d²
    |v| <= v_p:  F_s = |F|·v_p/|v|,  dF_s/dv_p = |F|/|v|,  dF_s/dv_d = 0

and first-order propagation, SE² = SE_stat² + (dF_s/dv_p·σ_vp)² + (dF_s/dv_d·σ_vd)², with
SE_stat the SE the same command writes without a stated σ. |F| and |v| are the region's from
the analysis' friction table, F_d the one the look-up and the F_s written imply.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import pytest

from tests.conftest import ROOT, run_cli

SMOKE = ROOT / "sample_runs" / "20261216T190022Z-smoke.mcap"
STATIC = ("friction_static_compression_N", "friction_static_rebound_N")
V_P, V_D = "friction_peak_velocity_m_s", "friction_decay_velocity_m_s"


def _identify(tmp_path: Path, name: str, params: str | None) -> dict[str, dict[str, str]]:
    args: list[str | Path] = ["identify", SMOKE, "--only", "friction"]
    if params is not None:
        path = tmp_path / f"{name}.toml"
        path.write_text(params, encoding="utf-8")
        args += ["--params", path]
    out = tmp_path / f"{name}-strut.toml"
    res = run_cli(*args, "--out", out)
    assert res.returncode == 0, res.stderr + res.stdout
    with (tmp_path / f"{name}-strut.identify" / "parameters.csv").open(encoding="utf-8") as fh:
        return {r["parameter"]: r for r in csv.DictReader(fh)}


@pytest.fixture(scope="module")
def peaks() -> dict[str, tuple[float, float]]:
    """|F| and |v| of each direction's region of largest friction (the analysis' table)."""
    from rigctl.identify._runs import load_runs

    runs, _ = load_runs([SMOKE])
    table = runs[0].analysis.friction
    out = {}
    for name, sign in zip(STATIC, (1.0, -1.0), strict=True):
        d = table[table["direction"] == name.split("_")[2]]
        row = d.iloc[int((sign * d["friction_N"]).to_numpy().argmax())]
        out[name] = (abs(float(row["friction_N"])), abs(float(row["velocity_m_s"])))
    return out


def _derivatives(f_s: float, mag: float, speed: float, v_p: float, v_d: float):
    if speed <= v_p:
        return mag / speed, 0.0
    e = math.exp((speed - v_p) / v_d)
    f_d = (f_s - mag * e) / (1.0 - e)
    return -(mag - f_d) * e / v_d, -(mag - f_d) * e * (speed - v_p) / v_d**2


def test_stated_sigmas_of_v_p_and_v_d_are_carried_into_the_static_friction(tmp_path, peaks):
    sigma_p, sigma_d = 1.5e-3, 0.012
    plain = _identify(tmp_path, "plain", None)
    stated = _identify(
        tmp_path,
        "stated",
        f"[standard_error]\n{V_P} = {sigma_p}\n{V_D} = {sigma_d}\n",
    )
    only_d = _identify(tmp_path, "only-d", f"[standard_error]\n{V_D} = {sigma_d}\n")
    for name in STATIC:
        mag, speed = peaks[name]
        f_s = float(plain[name]["value"])
        assert float(stated[name]["value"]) == f_s  # the value does not move, its SE does
        d_p, d_d = _derivatives(f_s, mag, speed, 5e-3, 0.05)  # the run's nominal v_p, v_d
        se0 = float(plain[name]["se"])
        want = math.sqrt(se0**2 + (d_p * sigma_p) ** 2 + (d_d * sigma_d) ** 2)
        assert float(stated[name]["se"]) == pytest.approx(want, rel=1e-3)
        assert want > 10 * se0  # far above v_p the shape dominates (the case of the issue)
        # the interval is the SE's, t at the Welch-Satterthwaite dof (σ exact): about 1.96
        half = (float(stated[name]["ci95_high"]) - float(stated[name]["ci95_low"])) / 2
        assert half / float(stated[name]["se"]) == pytest.approx(1.96, abs=0.01)
        want_d = math.sqrt(se0**2 + (d_d * sigma_d) ** 2)
        assert float(only_d[name]["se"]) == pytest.approx(want_d, rel=1e-3)
        # the notes say where each σ came from, or that none was stated and where
        assert (
            "not propagated: no uncertainty stated for v_p, v_d (run metadata"
            in (plain[name]["note"])
        )
        note = stated[name]["note"]
        assert "σ 1.5 mm/s, --params" in note and "stated.toml [standard_error]" in note
        assert "σ 12 mm/s" in note and "taken as uncorrelated" in note
        assert "not propagated" not in note
        assert (
            "not propagated: no uncertainty stated for v_p (the [standard_error] table"
            in (only_d[name]["note"])
        )
    # the dynamic levels do not rest on a stated σ of v_p, v_d
    for name in ("friction_dynamic_compression_N", "friction_dynamic_rebound_N"):
        assert stated[name]["se"] == plain[name]["se"]


def test_below_the_peak_velocity_only_v_p_counts(tmp_path, peaks):
    # a nominal v_p of 60 mm/s puts the 50 mm/s regions on the rising branch |F|·v_p/|v|
    values = f"{V_P} = 0.06\n"
    sigma_p, sigma_d = 4e-3, 0.02
    plain = _identify(tmp_path, "plain", values)
    stated = _identify(
        tmp_path, "stated", values + f"[standard_error]\n{V_P} = {sigma_p}\n{V_D} = {sigma_d}\n"
    )
    for name in STATIC:
        mag, speed = peaks[name]
        assert speed < 0.06
        assert float(plain[name]["value"]) == pytest.approx(mag * 0.06 / speed, rel=1e-9)
        se0 = float(plain[name]["se"])
        assert "no uncertainty stated for v_p, v_d (--params" in plain[name]["note"]
        assert "has no [standard_error] table" in plain[name]["note"]
        want = math.sqrt(se0**2 + (mag / speed * sigma_p) ** 2)
        assert float(stated[name]["se"]) == pytest.approx(want, rel=1e-3)


@pytest.mark.parametrize(
    ("line", "value", "says"),
    [
        (f"{V_P} = -0.001", "-0.001", "finite and not negative"),
        (f'{V_D} = "ten mm/s"', "ten mm/s", "must be a number"),
        (f"{V_D} = inf", "inf", "finite and not negative"),
    ],
)
def test_a_bad_standard_error_is_refused_with_file_field_value_and_range(
    tmp_path, line, value, says
):
    path = tmp_path / "strut.toml"
    path.write_text(f"thermal_time_constant_s = 6.5\n\n[standard_error]\n{line}\n")
    out = tmp_path / "out.toml"
    res = run_cli("identify", SMOKE, "--params", path, "--out", out)
    assert res.returncode == 2, res.stdout + res.stderr
    err = " ".join(res.stderr.split())
    field = line.split(" =")[0]
    assert f"strut.toml:4: standard_error.{field}" in err
    assert says in err and value in err
    assert f"0 <= SE of {field} [m/s], finite" in err
    assert "Traceback" not in res.stderr
    assert not out.exists()

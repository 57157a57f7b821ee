"""A stated uncertainty of the look-up's shape (v_p, v_d) carries into the friction levels.

`rigctl identify RUN --params FILE` as a user runs it, on the recorded smoke run (sample_runs/),
with FILE's ``[standard_error]`` table stating σ of v_p and v_d. F_s and F_d are solved jointly
from two relations linear in them (rigctl.identify._friction; tests/identify/
test_friction_joint.py checks the values written satisfy both), so the derivatives carried are
those of the joint solution, written here by hand by implicit differentiation of

    static  (region of largest friction |F_p| at |v_p|):  e_p·F_s + (1 − e_p)·F_d = |F_p|
    dynamic (fast regions, the intercept's weights w_i):  b·F_s + F_d = a,
            a = Σ w_i·|F_i|/(1 − e_i),  b = Σ w_i·e_i/(1 − e_i),  e(v) = exp(−(|v| − v_p)/v_d)

d(F_s, F_d)/dθ = A⁻¹·(dy/dθ − dA/dθ·(F_s, F_d)) with A = [[e_p, 1 − e_p], [b, 1]], y = (|F_p|, a),
de/dv_p = e/v_d, de/dv_d = e·(|v| − v_p)/v_d²; w_i the first row of the pseudo-inverse of
[1, |A·dp/dt|_i] (the intercept of the least-squares line, numpy here). Earlier the derivative
held F_d fixed (the static relation alone); with F_d solved with F_s, F_d moves with v_p, v_d
too, which the derivative of the value written includes. Below v_p the static relation,
|F|·v_p/|v| = F_s, does not involve F_d: dF_s/dv_p = |F|/|v|, dF_s/dv_d = 0.

First-order propagation, SE² = SE_stat² + (dF/dv_p·σ_vp)² + (dF/dv_d·σ_vd)², with SE_stat the
SE the same command writes without a stated σ. The static level is the region-based solve's
(``_identify_from_regions``), which identify no longer writes (it rests on the shape: it is
what this carries); identify writes the solve's dynamic level, checked to be the same.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import ROOT, run_cli
from tests.identify._friction_regions import region_solve, regions, rows_of

SMOKE = ROOT / "sample_runs" / "20261216T190022Z-smoke.mcap"
STATIC = ("friction_static_compression_N", "friction_static_rebound_N")
V_P, V_D = "friction_peak_velocity_m_s", "friction_decay_velocity_m_s"


def _identify(tmp_path: Path, name: str, params: str | None) -> dict[str, dict[str, str]]:
    """The rows of the region-based solve (``_identify_from_regions``: the relations above)
    with ``params`` as ``--params FILE``; the dynamic rows checked against what the command
    writes with the same FILE (identify writes the solve's dynamic levels; its static ones
    from the breakaways, which the smoke run's fast starts do not resolve)."""
    args: list[str | Path] = ["identify", SMOKE, "--only", "friction"]
    path = None
    if params is not None:
        path = tmp_path / f"{name}.toml"
        path.write_text(params, encoding="utf-8")
        args += ["--params", path]
    rows = rows_of(region_solve(SMOKE, params_file=path))
    out = tmp_path / f"{name}-strut.toml"
    res = run_cli(*args, "--out", out)
    assert res.returncode == 0, res.stderr + res.stdout
    with (tmp_path / f"{name}-strut.identify" / "parameters.csv").open(encoding="utf-8") as fh:
        written = {r["parameter"]: r for r in csv.DictReader(fh)}
    for n in ("friction_dynamic_compression_N", "friction_dynamic_rebound_N"):
        if rows[n]["status"] == "identified":
            assert float(written[n]["value"]) == float(rows[n]["value"])
            assert float(written[n]["se"]) == pytest.approx(float(rows[n]["se"]), rel=1e-12)
    for n in STATIC:
        assert written[n]["status"] == "nominal" and "breakaway" in written[n]["note"]
    return rows


@pytest.fixture(scope="module")
def smoke_regions() -> dict[str, list[tuple[float, float, float]]]:
    return regions(SMOKE)


@pytest.fixture(scope="module")
def peaks(smoke_regions) -> dict[str, tuple[float, float]]:
    """|F| and |v| of each direction's region of largest friction (the analysis' table)."""
    out = {}
    for name in STATIC:
        speed, mag, _ = max(smoke_regions[name.split("_")[2]], key=lambda r: r[1])
        out[name] = (mag, speed)
    return out


def _joint_derivatives(rows, f_s: float, f_d: float, v_p: float, v_d: float):
    """((dF_s/dv_p, dF_s/dv_d), (dF_d/dv_p, dF_d/dv_d)) of the joint solution (docstring) from
    one direction's regions (|v|, |F|, |A·dp/dt|)."""
    s_p = max(rows, key=lambda r: r[1])[0]
    fast = np.array([r for r in rows if r[0] >= 0.04 and r[0] > v_p])
    s, m, rate = fast[:, 0], fast[:, 1], fast[:, 2]
    w = np.linalg.pinv(np.column_stack([np.ones(len(s)), rate]))[0]
    e_p = math.exp(-(s_p - v_p) / v_d)
    e = np.exp(-(s - v_p) / v_d)
    b = float(w @ (e / (1 - e)))
    a_mat = np.array([[e_p, 1 - e_p], [b, 1.0]])
    out = []
    for de_p, de in (
        (e_p / v_d, e / v_d),
        (e_p * (s_p - v_p) / v_d**2, e * (s - v_p) / v_d**2),
    ):
        da = float(w @ (m * de / (1 - e) ** 2))
        db = float(w @ (de / (1 - e) ** 2))
        d_a = np.array([[de_p, -de_p], [db, 0.0]])
        out.append(np.linalg.solve(a_mat, np.array([0.0, da]) - d_a @ np.array([f_s, f_d])))
    (sp, dp), (sd, dd) = out
    return (float(sp), float(sd)), (float(dp), float(dd))


def test_stated_sigmas_of_v_p_and_v_d_are_carried_into_the_friction_levels(
    tmp_path, peaks, smoke_regions
):
    sigma_p, sigma_d = 1.5e-3, 0.012
    plain = _identify(tmp_path, "plain", None)
    stated = _identify(
        tmp_path,
        "stated",
        f"[standard_error]\n{V_P} = {sigma_p}\n{V_D} = {sigma_d}\n",
    )
    only_d = _identify(tmp_path, "only-d", f"[standard_error]\n{V_D} = {sigma_d}\n")
    for name in STATIC:
        direction = name.split("_")[2]
        dynamic = f"friction_dynamic_{direction}_N"
        assert peaks[name][1] > 5e-3  # the decaying branch, where F_s and F_d are coupled
        f_s, f_d = float(plain[name]["value"]), float(plain[dynamic]["value"])
        for n in (name, dynamic):  # the values do not move, their SEs do
            assert float(stated[n]["value"]) == float(plain[n]["value"])
        # the run's nominal v_p, v_d
        (s_p, s_d), (d_p, d_d) = _joint_derivatives(smoke_regions[direction], f_s, f_d, 5e-3, 0.05)
        for n, (g_p, g_d) in ((name, (s_p, s_d)), (dynamic, (d_p, d_d))):
            se0 = float(plain[n]["se"])
            want = math.sqrt(se0**2 + (g_p * sigma_p) ** 2 + (g_d * sigma_d) ** 2)
            assert float(stated[n]["se"]) == pytest.approx(want, rel=1e-3), n
            want_d = math.sqrt(se0**2 + (g_d * sigma_d) ** 2)
            assert float(only_d[n]["se"]) == pytest.approx(want_d, rel=1e-3), n
            # the interval is the SE's, t at the Welch-Satterthwaite dof (σ exact)
            half = (float(stated[n]["ci95_high"]) - float(stated[n]["ci95_low"])) / 2
            assert half / float(stated[n]["se"]) == pytest.approx(1.96, abs=0.05)
        se0 = float(plain[name]["se"])
        assert float(stated[name]["se"]) > 2 * se0  # far above v_p the shape dominates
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

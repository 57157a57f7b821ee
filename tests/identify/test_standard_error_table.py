"""`rigctl identify --out strut.toml` writes each identified value's SE machine-readably.

The parameter file's ``[standard_error]`` table (rigctl.model.params.read_standard_errors, the
reader `--params` uses) must hold exactly the SEs identify reported in its parameters.csv, for
the identified values only: a value fixed by --fix or left nominal has none. The file is then
read by the commands that take --params, as a user runs them: identify again (which says what
it does not carry) and analyze (which says it reads the table and carries none of it).
"""

from __future__ import annotations

import csv

from tests.conftest import ROOT, run_cli

SMOKE = ROOT / "sample_runs" / "20261216T190022Z-smoke.mcap"
FIXED = "friction_dynamic_rebound_N"


def test_identify_writes_its_standard_errors_and_the_readers_take_them(tmp_path, tmp_path_factory):
    """On the truth bench's breakaway run (strokes from rest at 0.5 m/s², tests/truth): its
    static friction is identified from the breakaways, so three values are written with an
    SE (the smoke run's fast starts resolve no breakaway: its static levels stay nominal)."""
    from rigctl.model.params import StrutParams, read_standard_errors
    from tests.truth import runs

    run = runs.get("breakaway-2k", tmp_path_factory).path
    out = tmp_path / "strut.toml"
    res = run_cli(
        "identify", run, "--only", "friction", "--fix", f"{FIXED}=76", "--out", out
    )  # fmt: skip
    assert res.returncode == 0, res.stderr + res.stdout
    with (tmp_path / "strut.identify" / "parameters.csv").open(encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    reported = {r["parameter"]: float(r["se"]) for r in rows if r["status"] == "identified"}
    assert set(reported) == {
        "friction_static_compression_N",
        "friction_dynamic_compression_N",
        "friction_static_rebound_N",
    }
    stated = read_standard_errors(out)
    assert stated == reported  # the same floats, every digit
    assert FIXED not in stated
    nominal = {r["parameter"] for r in rows if r["status"] == "nominal"}
    assert not nominal & set(stated)
    # the values are read as before, the table is not one of them
    params = StrutParams.from_toml(out)
    for r in rows:
        if r["status"] == "identified":
            assert getattr(params, r["parameter"]) == float(r["value"])
    assert params.friction_dynamic_rebound_N == 76.0

    again = run_cli(
        "identify", run, "--only", "friction", "--params", out, "--out", tmp_path / "b.toml"
    )  # fmt: skip
    assert again.returncode == 0, again.stderr + again.stdout
    said = " ".join(again.stderr.split())
    assert "[standard_error] states friction_dynamic_compression_N" in said
    assert "identification carries no uncertainty of these nominal values" in said

    an = run_cli(
        "analyze", run, "--no-figures", "--params", out, "--out", tmp_path / "an"
    )  # fmt: skip
    assert an.returncode == 0, an.stderr + an.stdout
    text = " ".join(an.stdout.split())
    assert (
        f"standard errors: 3 read from {out} [standard_error] (friction_static_compression_N, "
        "friction_dynamic_compression_N, friction_static_rebound_N); analyze does not carry "
        "them into its results"
    ) in text


def test_analyze_says_nothing_of_standard_errors_without_the_table(tmp_path):
    path = tmp_path / "values.toml"
    path.write_text("friction_static_compression_N = 100.0\n", encoding="utf-8")
    an = run_cli("analyze", SMOKE, "--no-figures", "--params", path, "--out", tmp_path / "an")
    assert an.returncode == 0, an.stderr + an.stdout
    assert "model parameters: 1 from" in an.stdout
    assert "standard errors" not in an.stdout

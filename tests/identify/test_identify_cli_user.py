"""`rigctl identify` as a new user first runs it: on the sample runs that ship with rigctl.

The smoke sample run (``sample_runs/``) has one CVV current switch inside a stroke: too little
to time the spool. Its spool lag must then be reported as not determined and left out of the
parameter file, not written as identified with a standard error larger than the value.
"""

from __future__ import annotations

import csv
import itertools
import re
from pathlib import Path

import pytest

from tests.conftest import ROOT, run_cli

SMOKE = ROOT / "sample_runs" / "20261216T190022Z-smoke.mcap"


def _written(toml_text: str) -> dict[str, float]:
    """The ``name = value`` lines that ``--params`` reads (comments left out)."""
    out = {}
    for line in toml_text.splitlines():
        m = re.match(r"^([A-Za-z0-9_.]+)\s*=\s*(\S+)$", line)
        if m:
            out[m.group(1)] = float(m.group(2))
    return out


def test_spool_lag_from_one_step_is_not_determined(tmp_path):
    out = tmp_path / "strut.toml"
    res = run_cli("identify", SMOKE, "--only", "cvv_response", "--only", "friction", "--out", out)
    assert res.returncode == 0, res.stderr + res.stdout
    written = _written(out.read_text())
    assert "cvv_time_constant_s" not in written
    assert "friction_dynamic_compression_N" in written
    assert "cvv_time_constant_s stays nominal: not determined by these steps" in " ".join(
        res.stdout.split()
    )
    with (tmp_path / "strut.identify" / "parameters.csv").open() as fh:
        rows = {r["parameter"]: r for r in csv.DictReader(fh)}
    assert rows["cvv_time_constant_s"]["status"] != "identified"


def test_table_fits_80_columns_with_uncertainty_and_count(tmp_path, tmp_path_factory):
    """On an 80-column terminal (or a log) every value shows in full, with its SE, its 95 %
    half-width and its count with what it counts (short form, spelled out under the table: the
    static levels count breakaways, the dynamic ones constant-velocity regions), to the
    precision of its SE. The truth bench's breakaway
    run (strokes from rest at 0.5 m/s², tests/truth): all four friction levels identified,
    the static ones from its breakaways (the smoke run's fast starts resolve none)."""
    from tests.truth import runs

    run = runs.get("breakaway-2k", tmp_path_factory)
    out = tmp_path / "strut.toml"
    res = run_cli("identify", run.path, "--only", "friction", "--out", out, columns=80)
    assert res.returncode == 0, res.stderr + res.stdout
    assert "…" not in res.stdout
    with (tmp_path / "strut.identify" / "parameters.csv").open() as fh:
        rows = [r for r in csv.DictReader(fh) if r["status"] == "identified"]
    assert len(rows) == 4
    lines = {ln.split()[0]: ln.split() for ln in res.stdout.splitlines() if ln.strip()}
    nouns = {"breakaways": "brk", "constant-velocity regions": "reg"}
    for r in rows:
        _name, value, se, half, _nominal, n, short = lines[r["parameter"]]
        assert float(value) == pytest.approx(float(r["value"]), abs=float(r["se"]) / 5)
        assert float(se) == pytest.approx(float(r["se"]), rel=0.05)
        width = (float(r["ci95_high"]) - float(r["ci95_low"])) / 2
        assert half.startswith("±")
        assert float(half[1:]) == pytest.approx(width, rel=0.05)
        assert int(n) == int(r["n"]) > 0
        kind = "static" if "_static_" in r["parameter"] else "dynamic"
        assert r["n_of"] == ("breakaways" if kind == "static" else "constant-velocity regions")
        assert short == nouns[r["n_of"]]
    said = " ".join(res.stdout.split())
    assert "n counts: brk = breakaways, reg = constant-velocity regions" in said


def test_an_aborted_run_with_an_injected_fault_is_said_to_be_so(tmp_path):
    """The sample run whose injected over-pressure tripped the force limit (exit 4): the
    identification says, in the terminal, the parameter file and the report, that the run was
    aborted and carries an injected fault, so its values are not taken for the strut's."""
    aborted = ROOT / "sample_runs" / "20261216T190220Z-smoke.mcap"
    out = tmp_path / "strut.toml"
    # its strokes are all at one speed: F_s and F_d are told apart only with one of them fixed
    fix = ("--fix", "friction_dynamic_compression_N=30", "--fix", "friction_dynamic_rebound_N=80")
    res = run_cli("identify", aborted, "--only", "friction", *fix, "--out", out, columns=200)
    assert res.returncode == 0, res.stderr + res.stdout
    said = " ".join(res.stderr.split())
    assert f"{aborted.name}: the run was aborted at 6.013 s" in said
    assert f"{aborted.name}: recorded with injected faults (over-pressure:peak_MPa=40" in said
    text = out.read_text()
    assert "# note: 20261216T190220Z-smoke.mcap: the run was aborted" in text
    report = (tmp_path / "strut.identify" / "report.html").read_text()
    assert "the run was aborted at 6.013 s" in report
    assert "recorded with injected faults" in report


def test_a_clean_run_has_no_such_note(tmp_path):
    out = tmp_path / "strut.toml"
    res = run_cli("identify", SMOKE, "--only", "friction", "--out", out, columns=200)
    assert res.returncode == 0, res.stderr + res.stdout
    assert "aborted" not in res.stderr
    assert "injected faults" not in res.stderr


def test_gas_fit_of_several_runs_gives_each_runs_misfit(tmp_path):
    """One gas fit over several runs: the message gives each run's residual RMS and count
    (the counts add up to the fit's), so a run the model does not follow can be found."""
    spring = ROOT / "sample_runs" / "20261216T190053Z-spring-short.mcap"
    out = tmp_path / "strut.toml"
    res = run_cli("identify", SMOKE, spring, "--only", "gas", "--out", out, columns=400)
    assert res.returncode == 0, res.stderr + res.stdout
    lines = res.stdout.splitlines()
    at = next(i for i, ln in enumerate(lines) if ln.startswith("gas: "))
    # the group's line and its clauses, one a line below it ("  · ...")
    clauses = itertools.takewhile(lambda ln: ln.startswith("  · "), lines[at + 1 :])
    gas = " ".join([lines[at], *clauses])
    total = int(
        re.search(r"RMS [\d.]+ kPa of the gas pressures over (\d+) gas-pressure readings", gas)[1]
    )
    per_run = dict(re.findall(r"(\S+\.mcap) RMS [\d.]+ kPa \((\d+) readings\)", gas))
    assert set(per_run) == {SMOKE.name, spring.name}
    assert sum(map(int, per_run.values())) == total


def test_a_fixed_parameter_is_said_to_be_fixed(tmp_path):
    out = tmp_path / "strut.toml"
    res = run_cli(
        "identify", SMOKE, "--only", "friction", "--fix", "friction_static_compression_N=104",
        "--out", out, columns=200,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr + res.stdout
    assert "friction_static_compression_N = 104: fixed by --fix (not identified)" in res.stdout
    assert _written(out.read_text())["friction_static_compression_N"] == 104.0


def test_static_friction_from_fast_strokes_only_is_not_determined(tmp_path):
    """The damping sample run's slowest strokes are at 0.1 m/s: its largest friction keeps
    under a quarter of the stick-slip peak (v_p 5 mm/s, v_d 50 mm/s: e = 15 %), so the static
    friction would be the nominal v_d's, not the strut's: it stays nominal, said so."""
    damping = ROOT / "sample_runs" / "20261216T190120Z-damping-short.mcap"
    out = tmp_path / "strut.toml"
    res = run_cli("identify", damping, "--only", "friction", "--out", out, columns=400)
    assert res.returncode == 0, res.stderr + res.stdout
    written = _written(out.read_text())
    for direction in ("compression", "rebound"):
        assert f"friction_static_{direction}_N" not in written
        assert f"friction_dynamic_{direction}_N" in written
        assert (
            f"friction_static_{direction}_N stays nominal: not determined by these runs"
            in res.stdout
        )


def test_nothing_determined_is_refused_with_exit_2(tmp_path):
    """--only a group that these runs excite but do not determine (one CVV step): exit 2, one
    line naming the file, no parameter file."""
    out = tmp_path / "strut.toml"
    res = run_cli("identify", SMOKE, "--only", "cvv_response", "--out", out, columns=400)
    assert res.returncode == 2, res.stderr + res.stdout
    assert "Traceback" not in res.stderr
    assert (
        f"error: {out}: nothing identified: no group asked for is excited or determined by "
        "these runs" in res.stderr
    )
    assert not out.exists()


def test_a_run_without_a_model_record_is_refused_with_identify_s_own_hint(tmp_path):
    """A run of another bench (here the independent truth bench's, which records no model):
    the refusal names the missing record and how a run gets one, not analyze's options."""
    from tests.truth import runs

    class Factory:  # tmp_path_factory's one method runs.get uses
        @staticmethod
        def getbasetemp() -> Path:
            return tmp_path

    run = runs.get("quiet-2k", Factory())
    res = run_cli("identify", run.path, "--only", "friction", "--out", tmp_path / "s.toml")
    assert res.returncode == 2, res.stderr
    said = " ".join(res.stderr.split())
    assert "model_nominal" in said and "no nominal to identify against" in said
    assert "rigctl import ... --rig FILE" in said
    assert "--no-model" not in said and "Traceback" not in said
    assert not (tmp_path / "s.toml").exists()


def test_an_existing_parameter_file_is_not_replaced_without_force(tmp_path):
    """A second identification into the same --out (say of one more group) would lose the
    values of the first: it is refused before any work, and --force replaces the file."""
    out = tmp_path / "strut.toml"
    first = run_cli("identify", SMOKE, "--only", "friction", "--out", out)
    assert first.returncode == 0, first.stderr
    written = out.read_text()
    again = run_cli("identify", SMOKE, "--only", "cvv_response", "--out", out)
    assert again.returncode == 2 and "Traceback" not in again.stderr, again.stderr
    assert "refusing to replace" in again.stderr and "--force" in again.stderr
    assert out.read_text() == written
    forced = run_cli("identify", SMOKE, "--only", "cvv_response", "--out", out, "--force")
    assert forced.returncode in (0, 2), forced.stderr  # replaced (cvv_response may refuse)
    assert "refusing to replace" not in forced.stderr

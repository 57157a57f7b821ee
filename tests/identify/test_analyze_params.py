"""`rigctl analyze RUN --params FILE`: the comparison runs on the file's values, and says so.

A sample run (recorded by the simulated bench, read back from its MCAP) analysed with a
parameter file as `rigctl identify` writes it (flat ``name = value``, comments ignored): the
constants table gives each value of the file with the file as its source, the values the file
does not set keep the run's own model record as theirs, and a bad file is refused (exit 2, the
file named, no traceback, no analysis written).
"""

from __future__ import annotations

import csv

from tests.conftest import ROOT, run_cli

RUN = ROOT / "sample_runs" / "20261216T190053Z-spring-short.mcap"


def _constants(folder):
    with (folder / "constants.csv").open() as fh:
        return {r["name"]: r for r in csv.DictReader(fh)}


def test_params_file_values_are_used_and_sourced(tmp_path):
    params = tmp_path / "strut.toml"
    params.write_text(
        "# identified (a comment, ignored)\n"
        "acc1_charge_pressure_Pa = 6.41e6\n"
        "thermal_time_constant_s = 5.1\n"
    )
    # (no figures: what is checked is the constants the comparison used)
    res = run_cli("analyze", RUN, "--params", params, "--out", tmp_path / "a", "--no-figures")
    assert res.returncode == 0, res.stderr + res.stdout
    rows = _constants(tmp_path / "a")
    assert float(rows["acc1_charge_pressure_Pa"]["value"]) == 6.41e6
    assert rows["acc1_charge_pressure_Pa"]["source"] == f"--params {params}"
    # a value the file does not set keeps the run's model record
    assert rows["acc2_charge_pressure_Pa"]["source"].startswith("run metadata")
    assert float(rows["acc2_charge_pressure_Pa"]["value"]) == 6.5e6


def test_bad_params_file_is_refused(tmp_path):
    params = tmp_path / "strut.toml"
    params.write_text("thermal_time_constant_s = -1\n")
    res = run_cli("analyze", RUN, "--params", params, "--out", tmp_path / "a")
    assert res.returncode == 2
    assert "strut.toml" in res.stderr and "thermal_time_constant_s" in res.stderr
    assert "Traceback" not in res.stderr
    assert not (tmp_path / "a" / "report.html").exists()

"""`rigctl analyze --params FILE` says in its headlines which parameters came from the file, as
`rigctl model ... --params` does, not only in constants.csv.

The truth is the parameter file the test writes: its names, and the run's own model record
as the source of the others (the sample runs carry one, metadata 'model_nominal').
"""

from __future__ import annotations

import html
import re

from tests.conftest import ROOT, run_cli

from . import _synth as S

RUN = ROOT / "sample_runs" / "20261216T190053Z-spring-short.mcap"


def _flat(text: str) -> str:
    return " ".join(text.split())


def test_terminal_and_report_headlines_name_the_file_and_its_parameters(tmp_path):
    params = tmp_path / "strut.toml"
    params.write_text("thermal_time_constant_s = 5.1\nacc1_charge_pressure_Pa = 6.41e6\n")
    out = tmp_path / "a"
    res = run_cli("analyze", RUN, "--params", params, "--out", out, "--no-figures", columns=400)
    assert res.returncode == 0, res.stderr
    said = (
        f"model parameters: 2 from {params} (acc1_charge_pressure_Pa, thermal_time_constant_s), "
        "the others from run metadata 'model_nominal'"
    )
    # the first line of the terminal headline
    assert res.stdout.splitlines()[0].strip() == said
    page = (out / "report.html").read_text()
    headline = re.search(r'<section id="headline">(.*?)</section>', page, re.S).group(1)
    assert f"<b>Parameter file:</b> {html.escape(said)}" in headline


def test_without_a_file_the_headlines_say_nothing_of_one(tmp_path):
    out = tmp_path / "a"
    res = run_cli("analyze", RUN, "--out", out, "--no-figures", columns=400)
    assert res.returncode == 0, res.stderr
    assert "model parameters" not in res.stdout
    assert "Parameter file" not in (out / "report.html").read_text()


def test_a_file_that_cannot_be_used_is_said_so(tmp_path):
    """A run with no model record, analysed without the model: the file's values have nothing
    to complete, and the headline says it was not used (not a silent drop)."""
    samples, segments = S.make_run([0.05, 0.3], stroke=0.04)
    run = S.write_mcap(samples, segments, tmp_path / "run.mcap")
    params = tmp_path / "strut.toml"
    params.write_text("thermal_time_constant_s = 5.1\n")
    res = run_cli(
        "analyze", run, "--no-model", "--params", params, "--out", tmp_path / "a",
        "--no-figures", columns=400,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert _flat(res.stdout).startswith(
        f"model parameters: {params} not used (1 given: thermal_time_constant_s)"
    )

"""The analysis report (`rigctl analyze`'s report.html) as an engineer reads it: a table of
contents, the procedure, rig and gas-charge sections from what the file (or the record given)
says, and says nothing it does not know; long tables folded away; no sideways scrolling of the
page at 1280 px.

The gas-charge record is the one `rigctl checklist gas-charge --answers` writes (with a reading
accepted outside its range, and the reason); the run stores it the way `rigctl run
--charge-record` does (``rigctl.procedure.runner.charge_metadata``). The 1280 px layout is
measured in headless Chromium where it is installed (`/usr/bin/chromium`, Debian's package); the
structure and the CSS rules are checked by parsing the HTML everywhere.
"""

from __future__ import annotations

import json
import re

import pytest

from rigctl.rig.config import default_rig_path, load_rig
from tests.checklist._answers_data import full, write_answers
from tests.conftest import run_cli

from . import _synth as S
from ._html import assert_fits, chromium, measure_in_chromium, parse

OPERATOR = "J. Doe-Smith"
REASON = "charged high on purpose for the flutter test"
#: a procedure path long enough to widen any table it sits in (no space to break at)
LONG_SOURCE = "/lab/" + "procedures-of-the-strut-test-campaign-2026-" * 8 + "damping.toml"


def _words(text: str) -> str:
    return " ".join(text.split())


@pytest.fixture(scope="module")
def reports(tmp_path_factory):
    d = tmp_path_factory.mktemp("report")
    answers = full()
    answers["acc2_charge"]["pressure_MPa"] = 6.9
    answers["acc2_charge"]["override"] = {"pressure_MPa": REASON}
    write_answers(d / "answers.toml", answers, operator=OPERATOR)
    charge = d / "charge.json"
    res = run_cli("checklist", "gas-charge", "--answers", d / "answers.toml", "--out", charge)
    assert res.returncode == 0, res.stderr
    from rigctl.procedure.runner import charge_metadata

    rig = load_rig(default_rig_path())
    samples, segments = S.make_run([0.1, 0.3], stroke=0.03)
    meta = {
        "procedure": {
            "name": "damping-check",
            "description": "two speeds, CVV 0.6 A",
            "source": LONG_SOURCE,
            "sha256": "d" * 64,
            "segments": "4",
        },
        "run": {"started_utc": "2026-12-16T10:00:00+00:00", "backend": "sim", "seed": "7"},
        "rig": {
            **rig.metadata(),
            "daq_rate_Hz": f"{S.RATE_HZ:g}",
            "piston_area_m2": f"{S.AREA_M2:.9g}",
        },
        "calibration": rig.calibration_metadata(),
        "gas_charge": charge_metadata(charge.read_text(encoding="utf-8"), rig),
    }
    full_run = S.write_mcap(samples, segments, d / "full.mcap", meta)
    bare_run = S.write_mcap(samples, segments, d / "bare.mcap")
    out = {}
    for name, run, extra in (
        ("full", full_run, ()),
        ("bare", bare_run, ()),
        # its figures would be the bare run's again: only its gas-charge section is read
        ("given", bare_run, ("--charge-record", charge, "--no-figures")),
    ):
        out[name] = d / f"{name}.analysis"
        res = run_cli("analyze", run, "--out", out[name], "--no-model", *extra, columns=200)
        assert res.returncode == 0, res.stderr
    out["record"] = json.loads(charge.read_text(encoding="utf-8"))
    out["rig"] = rig
    return out


def test_table_of_contents_links_every_section(reports):
    page = parse(reports["full"] / "report.html")
    ids = list(page.sections)
    assert page.toc == [f"#{i}" for i in ids]
    for wanted in ("headline", "findings", "procedure", "rig", "charge", "constants", "fv"):
        assert wanted in ids
    assert ids.index("procedure") < ids.index("rig") < ids.index("charge")


def test_procedure_and_rig_sections_say_what_the_file_records(reports):
    page = parse(reports["full"] / "report.html")
    proc = _words(page.sections["procedure"])
    assert "damping-check" in proc and "two speeds, CVV 0.6 A" in proc
    assert LONG_SOURCE in proc and "d" * 64 in proc
    assert "2026-12-16T10:00:00+00:00" in proc and "run: seed 7" in proc
    rig = _words(page.sections["rig"])
    meta = reports["rig"].metadata()
    assert meta["name"] in rig and meta["sha256"] in rig
    assert "limit_force_max_N" in rig
    # every sensor of the rig file's calibration record, one row each
    sensors = {k.split(".")[0] for k in reports["rig"].calibration_metadata()}
    assert all(s in rig for s in sensors)


def test_gas_charge_section_shows_operator_pressures_and_override_reasons(reports):
    record = reports["record"]
    page = parse(reports["full"] / "report.html")
    charge = _words(page.sections["charge"])
    assert f"operator {OPERATOR}" in charge
    assert "record run metadata 'gas_charge'" in charge
    assert "status complete" in charge
    assert "that rig file is the run's rig file (same sha256)" in charge
    # the override: which reading, its range, the reason
    (ov,) = record["overrides"]
    assert REASON in charge and ov["allowed"] in charge and "acc2_charge" in charge
    # pressures: each gauge pressure the record computed, as the record shows it
    for name, c in record["computed"].items():
        if c["unit"] == "Pa":
            assert name in charge and c["shown"] in charge, name
    # the charge values the model uses, in MPa, from the record
    p2 = record["model_overrides"]["acc2_charge_pressure_Pa"]
    assert f"{p2 / 1e6:.4f} MPa" in charge


def test_a_record_given_with_charge_record_is_named_as_the_source(reports):
    page = parse(reports["given"] / "report.html")
    charge = _words(page.sections["charge"])
    assert "charge.json" in charge and f"operator {OPERATOR}" in charge
    # the run records no rig hash, so whether the record's rig is the run's cannot be told
    assert "cannot tell: the run records no rig file hash" in charge


def test_absent_records_are_said_to_be_absent(reports):
    page = parse(reports["bare"] / "report.html")
    charge = _words(page.sections["charge"])
    assert charge.startswith("Gas charge No gas-charge record: the run's file has none")
    assert "operator, the charge pressures and any overridden reading are unknown" in charge
    assert OPERATOR not in charge and "MPa" not in charge
    proc = _words(page.sections["procedure"])
    assert "The file records no procedure (metadata record 'procedure' absent)" in proc
    assert "run not recorded (metadata record 'run' absent)" in proc
    rig = _words(page.sections["rig"])
    assert "The rig record names no name and no sha256" in rig
    assert "The file records no sensor calibration" in rig


def test_long_tables_fold_away_and_short_ones_do_not(reports):
    from rigctl.analysis.report import COLLAPSE_ROWS

    page = parse(reports["full"] / "report.html")
    assert page.tables and all(t["in_scroll"] for t in page.tables)
    long = [t for t in page.tables if t["rows"] - 1 > COLLAPSE_ROWS]
    short = [t for t in page.tables if t["rows"] - 1 <= COLLAPSE_ROWS]
    assert long and short
    assert all(t["in_details"] for t in long)
    assert not any(t["in_details"] for t in short)
    for det in page.details:
        m = re.search(r": (\d+) rows", str(det["summary"]))
        if m:  # a folded table says how long it is
            assert int(m.group(1)) == int(det["rows"]) - 1 or int(m.group(1)) > 200


def test_css_keeps_the_page_within_its_width(reports):
    """The rules the layout rests on, read from the page (the browser test measures them)."""
    style = parse(reports["full"] / "report.html").style.replace("\n", "")
    assert re.search(r"body\{[^}]*max-width:72em", style)  # 72em + margins < 1280 px at 16 px
    assert re.search(r"\.scroll\{[^}]*overflow-x:auto", style)
    assert re.search(r"img\{[^}]*max-width:100%", style)
    assert re.search(r"pre\{[^}]*white-space:pre-wrap", style)


@pytest.mark.skipif(chromium() is None, reason="no headless Chromium (Debian package chromium)")
@pytest.mark.parametrize("which", ["full", "bare"])
def test_no_horizontal_overflow_at_1280_px_in_chromium(reports, tmp_path, which):
    states = measure_in_chromium(reports[which] / "report.html", tmp_path)
    assert_fits(states)
    if which == "full":
        # the long procedure path makes its table wider than the page: it scrolls in its box
        assert all(s["boxes_scrolling"] >= 1 for s in states)

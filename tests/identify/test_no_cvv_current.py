"""`rigctl identify` on a run that records no CVV current (its ``cvv_current`` channel holds no
value, as an import whose map gives none writes it): it says what is missing and which groups
that affects, leaves their parameters nominal with that reason, and identifies the others; no
traceback, no warning, no current silently taken as 0 A.

The runs are hand-built (``tests/analysis/_synth``: a quadratic damper, an ideal-gas spring,
Coulomb friction of 30 N compression and 80 N rebound) and recorded as real MCAP files, with the
nominal model record of a sample run (read with the mcap library)."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest
from mcap.reader import make_reader

from tests.analysis import _synth
from tests.conftest import ROOT, run_cli

SAMPLE = ROOT / "sample_runs" / "20261216T190120Z-damping-short.mcap"


def _model_record() -> dict[str, str]:
    with SAMPLE.open("rb") as stream:
        meta = {m.name: dict(m.metadata) for m in make_reader(stream).iter_metadata()}
    return meta["model_nominal"]


def _run(path, *, current: bool, markers: bool = True):
    samples, segments = _synth.make_run([0.05, 0.1, 0.2])
    if not current:
        samples["cvv_current"] = np.nan
    if not markers:
        segments = segments.iloc[0:0]
    _synth.write_mcap(samples, segments, path, metadata={"model_nominal": _model_record()})
    return path


def _said(res) -> str:
    return " ".join((res.stdout + res.stderr).split())


def test_missing_current_is_named_with_the_groups_it_affects(tmp_path):
    run = _run(tmp_path / "imported.mcap", current=False)
    out = tmp_path / "strut.toml"
    res = run_cli(
        "identify", run, "--out", out,
        "--only", "gas", "--only", "cvv_response", "--only", "friction",
        columns=200,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    said = _said(res)
    assert "Traceback" not in said and "Warning" not in said and "KeyError" not in said
    assert "imported.mcap: no measured CVV current (its cvv_current channel holds no value" in said
    assert "not used for gas and cvv_response" in said
    assert "cvv and blowoff take the current its segments command" in said
    assert "gas: refused. no run records a measured CVV current (cvv_current channel)" in said
    assert "cvv_response: refused. no run records a measured CVV current" in said
    for name in ("acc1_charge_pressure_Pa", "thermal_time_constant_s", "cvv_time_constant_s"):
        assert f"{name} stays nominal: no run records a measured CVV current" in said
    # the friction does not need the current: identified, the hand-built strut's 30 N / 80 N
    written = tomllib.loads(out.read_text())
    assert "acc1_charge_pressure_Pa" not in written
    dyn = {k: v for k, v in written.items() if k.startswith("friction_dynamic_")}
    assert dyn["friction_dynamic_compression_N"] == pytest.approx(_synth.FRICTION_C_N, abs=2)
    assert dyn["friction_dynamic_rebound_N"] == pytest.approx(_synth.FRICTION_R_N, abs=2)


def test_without_segment_markers_the_per_current_groups_are_refused_too(tmp_path):
    run = _run(tmp_path / "bare.mcap", current=False, markers=False)
    res = run_cli(
        "identify", run, "--out", tmp_path / "s.toml",
        "--only", "cvv", "--only", "blowoff", "--only", "friction",
        columns=200,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    said = _said(res)
    assert "nor for cvv and blowoff: their points are per CVV current" in said
    for group in ("cvv", "blowoff"):
        assert (
            f"{group}: refused. no run records a CVV current (cvv_current channel or segment "
            "markers)" in said
        )


def test_a_run_with_its_current_gets_no_such_note(tmp_path):
    run = _run(tmp_path / "recorded.mcap", current=True)
    res = run_cli("identify", run, "--out", tmp_path / "s.toml", "--only", "friction")
    assert res.returncode == 0, res.stderr
    assert "no measured CVV current" not in _said(res)

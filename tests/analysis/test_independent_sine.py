"""`rigctl analyze` of crank-dyno sine tests on the independent truth bench (``tests/truth``):
the peak-velocity forces against the truth's ``sine_tests()`` (load cell minus the gas force at
the centre: damping plus friction), with load-cell spikes in the cycles and in the rest where the
static force is measured. The truth bench's sine segment records are not rigctl's own (they
lack ``sine_frequency_Hz`` and ``sine_settling_cycles``), as another tool's would be.
"""

from __future__ import annotations

import pandas as pd
import pytest

from tests.conftest import run_cli
from tests.truth import runs

#: the peak force within this fraction of the truth (the F–V bar is 2 %, 20 N)
REL_TOL = 0.002
#: and within this many of its standard errors, plus REL_TOL / 2 for what the cycles' scatter
#: cannot show (the lag alignment, the static force's position): 3 cycles are 2 dof
SE_FACTOR = 6.0


@pytest.fixture(scope="module")
def spiky(tmp_path_factory):
    run = runs.get("sine-1k-spikes", tmp_path_factory)
    out = tmp_path_factory.mktemp("sine") / "spiky.analysis"
    res = run_cli("analyze", run.path, "--no-model", "--no-figures", "--out", out)
    assert res.returncode == 0, res.stderr
    return run, out


def _pairs(run, out):
    fv = pd.read_csv(out / "sine_fv.csv")
    truth = run.sine_tests()
    by_direction = {
        d: fv[fv["direction"] == d].reset_index(drop=True) for d in ("compression", "rebound")
    }
    assert all(len(rows) == len(truth) for rows in by_direction.values()), fv
    for direction, rows in by_direction.items():
        for row, test in zip(rows.itertuples(), truth, strict=True):
            yield direction, row, test[f"{direction}_crank_N"]


def test_peak_forces_hold_the_truth_through_spikes(spiky):
    run, out = spiky
    misses = []
    for direction, row, truth in _pairs(run, out):
        dev = row.force_N - truth
        if abs(dev) > REL_TOL * abs(truth) or abs(
            dev
        ) > SE_FACTOR * row.force_sem_N + 0.5 * REL_TOL * abs(truth):
            misses.append(
                (
                    direction,
                    round(row.velocity_m_s, 3),
                    round(row.force_N, 1),
                    round(truth, 1),
                    round(row.force_sem_N, 2),
                )
            )
    assert not misses, misses


def test_the_static_force_is_robust_and_its_error_is_in_the_points(spiky):
    _, out = spiky
    static = pd.read_csv(out / "sine_static.csv")
    assert static["found"].all()
    assert (static["samples_rejected"] > 0).any()  # the rest holds spikes; they are left out
    fv = pd.read_csv(out / "sine_fv.csv")
    assert (fv["static_force_se_N"] > 0).all()
    assert (fv["force_sem_N"] >= fv["static_force_se_N"]).all()


def test_the_spikes_and_the_missing_segment_fields_are_said(spiky):
    _, out = spiky
    said = " ".join(pd.read_csv(out / "findings.csv")["message"])
    assert "spikes" in said and "the line between the clean samples" in said
    assert "do not give their frequency (sine_frequency_Hz)" in said
    assert "sine_settling_cycles" in said


def test_every_point_of_the_spiky_run_earns_its_ok(spiky):
    _, out = spiky
    fv = pd.read_csv(out / "sine_fv.csv")
    assert (fv["status"] == "ok").all(), fv[["velocity_m_s", "force_sem_N", "status"]]


def test_no_cycle_after_an_abort_is_a_measurement(tmp_path_factory):
    """The force limit trips in the third test's cycles (the actuator then holds): no cycle
    that ends after it is used or listed, the finding says how many were left out, and the
    test left with fewer than two cycles is not "ok"."""
    run = runs.get("sine-1k-abort", tmp_path_factory)
    out = tmp_path_factory.mktemp("sine") / "aborted.analysis"
    res = run_cli("analyze", run.path, "--no-model", "--no-figures", "--out", out)
    assert res.returncode == 0, res.stderr
    cycles = pd.read_csv(out / "sine_cycles.csv")
    assert run.abort_s is not None and (cycles["t_end_s"] < run.abort_s).all()
    said = " ".join(pd.read_csv(out / "findings.csv")["message"])
    assert "ending after control of the bench ended" in said, said
    fv = pd.read_csv(out / "sine_fv.csv")
    few = fv[fv["cycles"] < 2]
    assert len(few) and few["status"].str.startswith("too few cycles").all(), fv
    assert (fv.loc[fv["cycles"] >= 2, "status"] == "ok").all(), fv

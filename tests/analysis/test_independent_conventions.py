"""A run counted in other sign conventions, on the independent truth bench (``tests.truth``).

One plan (a slow spring cycle and a damping sweep) and one seed, so one noise, written three
ways: in rigctl's conventions; by a tool that counts the displacement (and setpoint, the
markers' velocities and positions) positive in extension and the force positive in tension,
and says so in its conventions record; and the same displacement without the record. Read
as rigctl's, the second was analysed mirrored with every row "ok" (every compression stroke a
rebound one, the spring rate negative) and the force's reversed sign crashed the force-scale
check. Now the record is read and the run gives rigctl's own numbers exactly; without the
record the physics tells: the pressure drop across the valve block has the opposite sign to
every velocity, and nothing is "ok".
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from rigctl.analysis.conventions import read_signs, sign_of
from rigctl.errors import AnalysisError
from rigctl.procedure.runner import SIGN_CONVENTIONS
from tests.analysis import _independent as T

#: the tables whose every column must be the same as rigctl's own convention gives them
TABLES = ("fv", "friction", "friction_summary", "breakaways", "spring", "blowoff", "regions")


def _tables(an) -> dict[str, pd.DataFrame]:
    out = {name: getattr(an, name).reset_index(drop=True) for name in TABLES}
    return out | {"headline fv": an.headline.fv, "spring rates": an.headline.spring}


def test_a_run_recorded_in_extension_and_tension_gives_rigctls_numbers(tmp_path_factory):
    _, ours = T.analysed("spring-damping-2k", tmp_path_factory)
    run, theirs = T.analysed("spring-damping-2k-extension-tension", tmp_path_factory)
    for name, table in _tables(ours).items():
        assert len(table), name
        pd.testing.assert_frame_equal(_tables(theirs)[name], table, obj=name)
    said = [f.message for f in theirs.findings if "conventions record counts" in f.message]
    assert len(said) == 2 and "read negated" in said[0], said
    # and the numbers are the truth's, by the independent suite's bars
    assert not T.fv_misses(run, theirs.fv[T.claims_ok(theirs.fv)])
    assert (theirs.fv["status"] == "ok").any()


def test_the_same_displacement_without_a_record_is_found_reversed_and_nothing_is_ok(
    tmp_path_factory,
):
    _, an = T.analysed("spring-damping-2k-extension-no-record", tmp_path_factory)
    warning = [f.message for f in an.findings if "opposite sign to their velocity" in f.message]
    assert len(warning) == 1 and "positive in extension" in warning[0]
    for name, table in _tables(an).items():
        if "status" in table.columns:
            assert not (table["status"].astype(str) == "ok").any(), name
    assert not (an.friction_summary[["static_status", "dynamic_status"]] == "ok").any().any()


@pytest.mark.parametrize(
    ("text", "sign"),
    [
        (SIGN_CONVENTIONS["displacement"], 1.0),
        (SIGN_CONVENTIONS["force"], 1.0),
        ("positive in extension (strut lengthening)", -1.0),
        ("positive in tension (the strut pulling)", -1.0),
        ("positive in compression, negative in extension", 1.0),
        ("+ = bump", 1.0),
        ("metres", None),
        ("positive in compression or extension", None),
    ],
)
def test_what_a_conventions_entry_says_is_positive(text, sign):
    assert sign_of(text) == sign


@pytest.mark.parametrize(
    ("record", "field"),
    [
        ({"displacement": "metres from the top"}, "conventions.displacement"),
        (
            {"displacement": "positive in compression", "velocity": "positive in extension"},
            "conventions.velocity",
        ),
        ({"pressure": "absolute"}, "conventions.pressure"),
    ],
)
def test_an_entry_that_cannot_be_read_is_refused_with_its_text(record, field):
    with pytest.raises(AnalysisError) as err:
        read_signs({"conventions": dict(SIGN_CONVENTIONS) | record}, None, "run.mcap")
    assert err.value.field == field
    assert next(iter(record.values())) in str(err.value)


def test_markers_whose_velocities_disagree_with_their_directions_are_refused():
    segments = pd.DataFrame(
        {
            "direction": ["compression", "rebound", "compression"],
            "nominal_velocity_m_s": [0.1, -0.1, -0.2],
        }
    )
    with pytest.raises(AnalysisError, match="2 of 3 labelled moves"):
        read_signs({"conventions": dict(SIGN_CONVENTIONS)}, segments)
    # every labelled move the other way round: markers counted in extension, read negated
    flipped = segments.assign(nominal_velocity_m_s=np.array([-0.1, 0.1, -0.2]))
    assert read_signs({"conventions": dict(SIGN_CONVENTIONS)}, flipped).segments == -1.0
    agree = segments.assign(nominal_velocity_m_s=[0.1, -0.1, 0.2])
    assert read_signs({"conventions": dict(SIGN_CONVENTIONS)}, agree).identity


def test_read_in_blocks_the_run_in_extension_and_tension_gives_the_same_points(tmp_path_factory):
    from rigctl.analysis.pipeline import AnalysisOptions, analyze_in_blocks

    _, ours = T.analysed("spring-damping-2k", tmp_path_factory)
    run, _ = T.analysed("spring-damping-2k-extension-tension", tmp_path_factory)
    blocks = analyze_in_blocks(run.path, AnalysisOptions(model=False))
    cols = ["t_start_s", "direction", "velocity_m_s", "force_N", "force_se_N", "status"]
    pd.testing.assert_frame_equal(
        blocks.fv[cols].reset_index(drop=True), ours.fv[cols].reset_index(drop=True)
    )
    friction = ["direction", "velocity_m_s", "friction_N", "status"]
    pd.testing.assert_frame_equal(
        blocks.friction[friction].reset_index(drop=True),
        ours.friction[friction].reset_index(drop=True),
    )

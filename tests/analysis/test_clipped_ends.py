"""A clipped channel's warning names the end of the sensor's range its readings sit at, in the
channel's unit (MPa, kN), and for the strut pressure at its 0 gauge low end says cavitation;
the whole run and a run read in blocks say it alike."""

from __future__ import annotations

import pytest

from tests.conftest import run_cli

from . import _synth as S

#: the sensor ranges the run's calibration record states [Pa], [N]
P_RANGE_PA = (0.0, 5e7)
FORCE_RANGE_N = (-20000.0, 20000.0)
#: readings put at the low end of p_strut's range, at the high end of the force's
N_LOW, N_HIGH = 25, 7


@pytest.fixture(scope="module")
def clipped_run(tmp_path_factory):
    samples, segments = S.make_run([0.1, 0.3], stroke=0.03)
    samples.loc[1000 : 1000 + N_LOW - 1, "p_strut"] = 0.0
    samples.loc[2000 : 2000 + N_HIGH - 1, "force"] = FORCE_RANGE_N[1]
    calibration = {
        "p_strut.range_min": repr(P_RANGE_PA[0]),
        "p_strut.range_max": repr(P_RANGE_PA[1]),
        "force.range_min": repr(FORCE_RANGE_N[0]),
        "force.range_max": repr(FORCE_RANGE_N[1]),
    }
    path = tmp_path_factory.mktemp("clip") / "clipped.mcap"
    return S.write_mcap(samples, segments, path, {"calibration": calibration})


@pytest.mark.parametrize("read", ["whole", "blocks"])
def test_the_clipped_end_is_named_with_its_unit(clipped_run, tmp_path, read):
    res = run_cli(
        "analyze", clipped_run, "--out", tmp_path / "a", "--no-model", "--no-figures",
        "--read", read, columns=400,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    said = " ".join((res.stdout + res.stderr).split())
    assert (
        f"p_strut: {N_LOW} readings at the low end of the sensor's range (0 MPa; range 0 MPa "
        "to 50 MPa)" in said
    )
    assert (
        "the strut side's pressure at or below 0 MPa gauge (atmospheric): the oil there "
        "cavitates" in said
    )
    assert (
        f"force: {N_HIGH} readings at the high end of the sensor's range (20 kN; range -20 kN "
        "to 20 kN)" in said
    )
    assert "5e+07" not in said and "[0, " not in said

"""A fault the analysis finds takes the "ok" from every row it moves, in every table, on the
independent truth bench (``tests.truth``): a p_strut zero offset (friction, static and dynamic
friction, F–V, blow-off), an accumulator oil-side offset (F–V, spring bins; not friction, not
the spring rates, an offset moving no slope), and a valve stuck closed while recorded open
(every row of "both"). The values a status gives "without it" are checked against the truth.
"""

from __future__ import annotations

import re

import numpy as np
import pandas as pd
import pytest

from rigctl.analysis.characteristics import blowoff_table
from rigctl.analysis.fv import RestReading, rest_offset_check
from tests.analysis import _independent as T

#: the runs of this file: each fault alone on the truth bench
FAULTS = (
    "damping-2k-p-strut-offset",
    "spring-damping-2k-acc1-oil-offset",
    "spring-damping-2k-both-valve2-stuck",
)
#: a spring bin's value without the offset is within this of the truth [N]: the bins' standard
#: errors are 0.2-0.5 N, the offset's 0.1 N
SPRING_OFFSET_N = 2.0
#: "...; 48.53 ± 0.35 N without it)": the value a status gives without the offset
WITHOUT = re.compile(r"; (-?[\d.]+)(?: ± [\d.e+-]+)? N without it\)")


def _without(table: pd.DataFrame, column: str) -> pd.DataFrame:
    """``table`` with ``column`` replaced by the value each status gives without the offset
    (the rows whose status gives none left out)."""
    found = table["status"].astype(str).str.extract(WITHOUT)[0].astype(float)
    return table.assign(**{column: found})[found.notna()]


@pytest.mark.parametrize("name", FAULTS)
def test_no_row_a_fault_moves_is_ok(tmp_path_factory, name):
    """Every row the analysis presents as good is within its bar of the truth, in every table,
    with the fault in the run (the rule of ``test_independent``)."""
    run, an = T.analysed(name, tmp_path_factory)
    misses = [f"fv: {m}" for m in T.fv_misses(run, an.fv[T.claims_ok(an.fv)])]
    friction = an.friction[T.claims_ok(an.friction)]
    misses += [f"friction: {m}" for m in T.friction_misses(run, friction)]
    summary = an.friction_summary
    for kind in ("static", "dynamic"):
        ok = summary[summary[f"{kind}_status"].astype(str) == "ok"]
        misses += [m for m in T.friction_summary_misses(run, ok) if m.split()[1] == kind]
    misses += [f"blowoff: {m}" for m in T.blowoff_misses(run, an.blowoff[T.claims_ok(an.blowoff)])]
    misses += [f"spring: {m}" for m in T.spring_misses(run, an.spring[T.claims_ok(an.spring)])]
    assert not misses, misses


def test_a_strut_offset_takes_the_ok_from_friction_and_says_its_value_without_it(
    tmp_path_factory,
):
    """p_strut 60 kPa high: friction (load cell − p_strut·A) carries −60 kPa·A = −61 N of it.
    No friction row, static or dynamic friction is ok; each friction row and F–V point gives
    its value without the offset, and that value is within the bar of the truth, where the
    value as measured misses it."""
    run, an = T.analysed("damping-2k-p-strut-offset", tmp_path_factory)
    friction = an.friction
    assert len(friction) >= 4 and not T.claims_ok(friction).any()
    assert friction["status"].str.startswith("p_strut offset at rest (+60 kPa: -61.1 N").all()
    assert T.friction_misses(run, friction)  # as measured: 61 N off
    assert not T.friction_misses(run, _without(friction, "friction_N"))
    assert len(_without(friction, "friction_N")) == len(friction)
    for column in ("static_status", "dynamic_status", "status"):
        assert not (an.friction_summary[column].astype(str) == "ok").any()
    fv = an.fv[an.fv["force_source"] == "pressure"]
    assert not T.fv_misses(run, _without(fv, "force_N"))
    said = " ".join(f.message for f in an.findings)
    assert "a zero offset of p_strut" in said and "friction (load cell − p_strut·A) -61.1 N" in said


def test_an_accumulator_offset_is_told_from_a_strut_offset_by_the_gas_side(tmp_path_factory):
    """p_acc1_oil 50 kPa low, p_strut and p_acc1_gas true: the oil side is named (not
    p_strut), the spring bins (p_acc1_oil·A, 51 N low as measured: within the 1 % bar of a
    6 kN bin, but 200 of their standard errors) are not ok and give their value without it
    within ``SPRING_OFFSET_N`` of the truth; friction (p_strut's) keeps its ok rows, within
    10 N of the truth; the spring rates keep their ok and are the truth's polytropic rate
    n·p0·A²/V0."""
    run, an = T.analysed("spring-damping-2k-acc1-oil-offset", tmp_path_factory)
    said = " ".join(f.message for f in an.findings)
    assert "at rest p_acc1_oil reads -50 kPa" in said and "at rest p_strut reads" not in said
    spring = an.spring[an.spring["accumulators"] == "1"]
    assert len(spring) >= 20 and not T.claims_ok(spring).any()
    assert spring["status"].str.startswith("p_acc1_oil offset at rest (-50 kPa: -50.9 N").all()
    truth = np.array([float(run.strut.spring_force(x, "1")) for x in spring["displacement_m"]])
    assert (spring["spring_force_N"] - truth < -45.0).all()  # as measured
    without = _without(spring, "spring_force_N")
    assert len(without) == len(spring)
    assert (abs(without["spring_force_N"] - truth) <= SPRING_OFFSET_N).all()
    assert T.claims_ok(an.friction).sum() >= 4
    assert not T.friction_misses(run, an.friction[T.claims_ok(an.friction)])
    s = run.strut
    p0 = float(s.spring_pressure(0.0, "1")) + s.atmospheric_Pa
    truth = s.polytropic_n * p0 * s.area_m2**2 / s.volumes("1") * 1e-3
    rates = an.headline.spring
    assert len(rates) == 2 and (rates["status"] == "ok").all(), rates
    assert (abs(rates["rate_N_mm"] - truth) <= 0.02 * truth).all(), (rates, truth)
    fv = an.fv
    assert fv["status"].str.startswith("p_acc1_oil offset at rest").all()
    assert not T.fv_misses(run, _without(fv, "force_N"))


def test_a_valve_stuck_closed_takes_the_ok_from_every_row_of_both(tmp_path_factory):
    """Valve 2 stuck closed under "both": no F–V point, friction row, spring bin or spring
    rate of "both" is ok. Their spring force is the mean of accumulator 1's moving oil side and
    accumulator 2's frozen one, so the rate is half accumulator 1's alone, far from the truth's
    "both" rate n·p0·A²/(V1 + V2)."""
    run, an = T.analysed("spring-damping-2k-both-valve2-stuck", tmp_path_factory)
    for table in (an.fv, an.friction, an.spring, an.blowoff, an.headline.spring):
        both = table[table["accumulators"] == "both"]
        assert len(both) and not T.claims_ok(both).any(), both["status"]
    assert (an.spring["status"] == "an accumulator reads closed").all()
    s = run.strut
    p0 = float(s.spring_pressure(0.0, "both")) + s.atmospheric_Pa
    truth = s.polytropic_n * p0 * s.area_m2**2 / s.volumes("both") * 1e-3
    rates = an.headline.spring["rate_N_mm"].dropna()
    assert len(rates) and (abs(rates - truth) > 0.2 * truth).all(), (rates, truth)


def _rests(**offsets: float) -> list[RestReading]:
    """Five rests at 4-6 MPa on accumulator 1, each channel reading the truth plus its offset
    [Pa] (a channel given None is not read)."""
    out = []
    for p in np.linspace(4e6, 6e6, 5):
        read = {c: p + off for c, off in offsets.items() if off is not None}
        down = read["p_acc1_oil"] if "p_acc1_oil" in read else read["p_acc1_gas"]
        out.append(RestReading(read, read["p_strut"] - down, down))
    return out


def test_the_transducer_that_disagrees_with_two_that_agree_is_named():
    """Written truths: p_strut, p_acc1_oil and p_acc1_gas at one pressure per rest, one of
    them 40 kPa off; with only two channels it cannot be told."""
    area = 1e-3  # 40 kPa → 40 N
    fault, _ = rest_offset_check(_rests(p_strut=40e3, p_acc1_oil=0.0, p_acc1_gas=0.0), area)
    assert fault is not None and fault.channels == ("p_strut",)
    assert fault.offset_Pa == pytest.approx(40e3) and fault.gain is None
    fault, _ = rest_offset_check(_rests(p_strut=0.0, p_acc1_oil=-40e3, p_acc1_gas=0.0), area)
    assert fault is not None and fault.channels == ("p_acc1_oil",)
    assert fault.offset_Pa == pytest.approx(-40e3)
    assert fault.spring_force_N("1") == pytest.approx(-40.0)
    assert fault.spring_force_N("both") == pytest.approx(-20.0)  # the mean of two oil sides
    assert fault.fv_force_N("1") == pytest.approx(40.0)
    friction = pd.DataFrame({"friction_N": [50.0], "friction_se_N": [0.1], "status": ["ok"]})
    assert fault.reasons("friction", friction) == {}
    fault, said = rest_offset_check(_rests(p_strut=40e3, p_acc1_oil=0.0, p_acc1_gas=None), area)
    assert fault is not None and fault.channels == ("p_strut", "p_acc1_oil")
    assert "cannot tell (no third transducer reads the pressure at rest" in said[0].message
    status = fault.reasons("friction", friction)["status"].iloc[0]
    assert status == "p_strut or p_acc1_oil offset at rest (+40 kPa: -40.0 N if it is p_strut's)"
    fault, said = rest_offset_check(_rests(p_strut=0.0, p_acc1_oil=0.0, p_acc1_gas=0.0), area)
    assert fault is None and not said


def test_a_blowoff_condition_without_an_ok_point_says_why():
    """Written points, none ok: the condition still has its blow-off row, with no value and a
    status that counts the points' statuses."""
    v = np.array([0.05, 0.1, 0.2, 0.3, 0.5, 0.7, 0.9])
    fv = pd.DataFrame(
        {
            "direction": "compression",
            "cvv_current_A": 0.75,
            "accumulators": "1",
            "velocity_m_s": v,
            "force_N": 3000.0 * v,
            "p_strut_fluctuation_Pa": 1e3,
            "status": ["uncertain (standard error 6 N > 5 N)"] * 5 + ["too few samples"] * 2,
        }
    )
    table, _ = blowoff_table(fv, 1e-3)
    assert len(table) == 1
    row = table.iloc[0]
    assert row["n_points"] == 0 and np.isnan(row["blowoff_force_N"])
    assert row["status"].startswith("no ok F–V point of 7 (5 'uncertain', 2 'too few samples'")

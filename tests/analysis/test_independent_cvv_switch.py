"""CVV current changes in the middle of constant-velocity strokes, on independent runs
(``tests/truth``: ``cvv_switch_plan``, 0.75 → 1.5 A in compression and back in rebound at the
charge position).

The truth is the truth bench's: the command changes when the setpoint passes x = 0
(``GeneratedRun.switches``), the valve's current follows it through the coil's L/R lag
(first order, ``Artefacts.coil_tau_s``), and ``GeneratedRun.damping_truth`` is the true
pressure-drop force averaged over any window. A first-order lag is within ``δ`` of its new
level ``τ·ln(|ΔI|/δ)`` after the step; with δ = 5 mA (half the 10 mA step that makes a new
region) and ΔI = 0.75 A that is 40 ms at τ = 8 ms.

An "ok" row is right when it is within its own ± of the truth over its own window: four of its
standard errors, or 0.5 % + 0.5 N when that is larger (the force's resolution on the
pressure channels).
"""

from __future__ import annotations

import math

import pandas as pd
import pytest

from tests.analysis import _independent as T

#: the settling band of the truth's check [A]: half the level step that starts a new region
BAND_A = 0.005


def _settled_s(run, t_switch: float, step_a: float) -> float:
    """When the valve's true current is within ``BAND_A`` of its new level for good."""
    return t_switch + run.artefacts.coil_tau_s * math.log(abs(step_a) / BAND_A)


def _misses(run, fv: pd.DataFrame) -> list[str]:
    out = []
    for r in fv[T.claims_ok(fv)].itertuples():
        truth = run.damping_truth(float(r.t_start_s), float(r.t_end_s))
        bar = max(4.0 * float(r.force_se_N), 0.005 * abs(truth) + 0.5)
        if not abs(float(r.force_N) - truth) <= bar:
            out.append(
                f"region {r.region} {r.t_start_s:.3f}-{r.t_end_s:.3f} s: {r.force_N:.2f} ± "
                f"{r.force_se_N:.2f} N against {truth:.2f} N over its window"
            )
    return out


def _too_early(run, fv: pd.DataFrame) -> list[str]:
    """Every ok row that spans a switch or starts before the valve settled after one."""
    out = []
    for t_sw, frm, to in run.switches():
        settled = _settled_s(run, t_sw, to - frm)
        for r in fv[T.claims_ok(fv)].itertuples():
            t0, t1 = float(r.t_start_s), float(r.t_end_s)
            if t0 < t_sw <= t1 or t_sw <= t0 < settled:
                out.append(
                    f"region {r.region} {t0:.4f}-{t1:.4f} s, switch {frm:g} → {to:g} A at "
                    f"{t_sw:.4f} s, settled at {settled:.4f} s"
                )
    return out


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    return T.analysed("cvv-switch-2k", tmp_path_factory)


def test_switch_in_actions_regions_start_after_settling(recorded):
    """A switch the segments' actions record: no "ok" row spans it or starts before the valve
    settled, every "ok" row is within its ± of the truth over its window, each stroke still
    has an "ok" row after its switch, and a finding states the settling rule."""
    run, an = recorded
    fv = an.fv
    assert run.switches(), "the plan must switch the current within strokes"
    assert not _too_early(run, fv), _too_early(run, fv)
    assert not _misses(run, fv), _misses(run, fv)
    ok = fv[T.claims_ok(fv)]
    for t_sw, _frm, to in run.switches():
        seg = run.segment_at(t_sw)
        assert seg is not None
        after = ok[(ok["t_start_s"] > t_sw) & (ok["t_end_s"] <= seg.t_end_s)]
        assert len(after), f"no ok row after the switch at {t_sw:.3f} s"
        assert (after["cvv_current_A"] == to).all(), after
    said = [f.message for f in an.findings if f.message.startswith("CVV settling")]
    assert len(said) == 1, said
    assert "settled" in said[0] and "cvv_time_constant_s" in said[0], said[0]


def test_switch_shown_only_by_the_measured_current(tmp_path_factory):
    """The same switches, left out of the actions: the regions are split where the measured
    current changes, none starts before it settled, and the rows after a switch (the
    recording says the stroke's first current) are not "ok" and say which current was
    measured."""
    run, an = T.analysed("cvv-switch-2k-unrecorded", tmp_path_factory)
    fv = an.fv
    assert not _too_early(run, fv), _too_early(run, fv)
    assert not _misses(run, fv), _misses(run, fv)
    for t_sw, _frm, to in run.switches():
        seg = run.segment_at(t_sw)
        assert seg is not None
        after = fv[(fv["t_start_s"] > t_sw) & (fv["t_end_s"] <= seg.t_end_s)]
        assert len(after), f"no row after the switch at {t_sw:.3f} s"
        for r in after.itertuples():
            assert r.status != "ok", r
            assert r.cvv_current_measured_A == pytest.approx(to, abs=0.01), r
            assert f"measured CVV current {to:.3f} A" in r.notes, r.notes


def test_switch_not_measured_rows_after_it_say_why(tmp_path_factory):
    """Switches the actions record on a bench that does not measure the current: when the
    valve settled is not known, so the first row after each switch is not "ok" and says why,
    and a finding counts the changes."""
    run, an = T.analysed("cvv-switch-2k-unmeasured", tmp_path_factory)
    fv = an.fv
    for t_sw, frm, to in run.switches():
        seg = run.segment_at(t_sw)
        assert seg is not None
        after = fv[(fv["t_start_s"] > t_sw) & (fv["t_end_s"] <= seg.t_end_s)]
        assert len(after), f"no row after the switch at {t_sw:.3f} s"
        first = after.iloc[0]
        assert first["status"] == "CVV settling not known", first
        assert "is not measured" in first["notes"], first["notes"]
        assert f"from {frm:.2f} to {to:.2f} A" in first["notes"], first["notes"]
    said = [f.message for f in an.findings if "whose settling is not known" in f.message]
    assert len(said) == 1, said

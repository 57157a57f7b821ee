"""The charge drift (``rest.charge_drift``) of a smoke-like run on the truth bench's thermal gas
(``tests.truth.bench.thermal_gas``: accumulator 1 an ideal gas with Newtonian heat exchange,
τ = 5.8 s; strokes to ±30 mm at 50, 200 and 400 mm/s, twice, 0.5 s at rest after each; 2 kHz
with the sensors' noise), leaking 0.5 %/s (``SMOKE_LEAK_PER_S``, the simulated bench's
``gas-leak:rate_pct_s=0.5``) and tight. The truth is the bench's λ, which shares no code with
``rigctl.model``.

At rest the measured velocity scatters past the 1 mm/s rest bar every few ms, so before the
velocity was averaged (``DRIFT_SMOOTH_S``) no rest of 0.15 s was found, the drift was not fitted
and nothing was said at all: a run losing 12 % of its gas analysed as all "ok".
"""

from __future__ import annotations

import pytest

from tests.truth.runs import SMOKE_LEAK_PER_S, get

pytestmark = pytest.mark.slow


def _charge(name, tmp_path_factory):
    from rigctl.analysis import AnalysisOptions, analyze_run
    from rigctl.analysis.rest import charge_drift

    run = get(name, tmp_path_factory)
    a = analyze_run(run.path, AnalysisOptions(model=False))
    (d1,) = [d for d in charge_drift(a.gas_rests) if d.accumulator == 1]
    said = [f.message for f in a.findings if f.topic == "charge" and "accumulator 1" in f.message]
    return d1, said, a


def test_a_leak_is_said_with_its_rate(tmp_path_factory):
    d, said, a = _charge("thermal-smoke-leak-2k", tmp_path_factory)
    assert d.n_rests >= 10 and d.drifting, d
    # the rate within 20 % of the bench's λ (the rests' settled pressures rest on a fitted τ
    # and on the piston's settling creep: a statistical SE alone would not cover that)
    assert -d.rate_per_s == pytest.approx(SMOKE_LEAK_PER_S, rel=0.2), d
    assert any("falls: a leak" in m and "%/h" in m for m in said), said
    sev = {f.severity for f in a.findings if f.topic == "charge" and "a leak" in f.message}
    assert sev == {"warning"}


def test_a_tight_charge_is_not_called_a_leak(tmp_path_factory):
    d, said, _ = _charge("thermal-smoke-2k", tmp_path_factory)
    assert d.n_rests >= 10 and not d.drifting, d
    assert any("holds through the run" in m for m in said), said

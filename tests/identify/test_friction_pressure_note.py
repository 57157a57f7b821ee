"""identify's dynamic friction says when the runs' analyses find the friction growing with the
strut pressure: the model's friction has no pressure term, so the value holds at the regions'
pressures only. The analysis' friction summaries are written in the test."""

from __future__ import annotations

import types

import numpy as np
import pandas as pd

from rigctl.identify._friction import pressure_dependence


def _run(name: str, k: float, se: float) -> types.SimpleNamespace:
    summary = pd.DataFrame(
        {
            "direction": ["compression", "rebound"],
            "pressure_slope_N_Pa": [k, np.nan],
            "pressure_slope_se_N_Pa": [se, np.nan],
            "dynamic_pressure_Pa": [6.24e6, np.nan],
        }
    )
    analysis = types.SimpleNamespace(friction_summary=summary)
    return types.SimpleNamespace(name=name, analysis=analysis)


def test_a_pressure_dependence_the_analysis_finds_is_said():
    words = pressure_dependence([_run("sweep.mcap", 3.99e-6, 0.13e-6)], "compression")
    assert "+3.99 ± 0.13 N/MPa in sweep.mcap, its level stated at 6.24 MPa" in words, words
    assert "no pressure term" in words
    assert pressure_dependence([_run("sweep.mcap", 3.99e-6, 0.13e-6)], "rebound") == ""


def test_a_slope_within_its_error_is_not():
    assert pressure_dependence([_run("sweep.mcap", -0.26e-6, 0.42e-6)], "compression") == ""

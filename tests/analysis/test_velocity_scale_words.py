"""The measured velocity against the setpoint's (``fv.velocity_scale``): the finding says what
was found, not only "agree".

Hand-made regions whose measured/setpoint ratios are known: 1 within their scatter; 1.0132
tightly (the user's damping envelope, 53 σ from 1 yet within the 2 % tolerance); 1.025 with a
scatter too wide to tell; 1.03 tightly (a sensitivity error: the warning, as before).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from rigctl.analysis.fv import VELOCITY_SCALE_TOL, velocity_scale

SPEEDS_M_S = np.array([0.05, 0.1, 0.2, 0.3, 0.4, 0.5, -0.05, -0.1, -0.2, -0.3, -0.4, -0.5])


def _regions(ratio: float, scatter: float) -> pd.DataFrame:
    """Regions at SPEEDS_M_S whose measured velocity is ``ratio`` × the setpoint's, each
    ratio off by ±``scatter`` alternately."""
    wiggle = scatter * np.where(np.arange(SPEEDS_M_S.size) % 2, 1.0, -1.0)
    return pd.DataFrame(
        {"setpoint_velocity_m_s": SPEEDS_M_S, "velocity_m_s": SPEEDS_M_S * (ratio + wiggle)}
    )


def _said(ratio: float, scatter: float) -> tuple[str, str]:
    (finding,) = velocity_scale(_regions(ratio, scatter))
    return finding.severity, finding.message


def test_a_ratio_within_its_scatter_agrees():
    severity, text = _said(1.0002, 0.001)
    assert severity == "info"
    assert text.endswith("the displacement and the setpoint agree, within its ± and the 2% "
                         "tolerance")  # fmt: skip


def test_a_ratio_many_sigma_off_but_within_the_tolerance_says_so():
    severity, text = _said(1.0132, 0.0002)
    assert VELOCITY_SCALE_TOL > 0.0132 and severity == "info"
    assert "1.0132 ± " in text
    assert "agree within the 2% tolerance" in text and "+1.3% apart" in text
    sigmas = int(text.split("% apart, ")[1].split(" σ")[0])
    assert sigmas > 3
    assert "a scale difference between the displacement transducer and the setpoint" in text
    assert not text.endswith("the displacement and the setpoint agree")


def test_a_ratio_beyond_the_tolerance_but_too_scattered_is_not_called_agreeing():
    severity, text = _said(1.025, 0.05)
    assert severity == "info"
    assert "off by more than the 2% tolerance but within 3 of its ±" in text
    assert "scatter too much to tell" in text


@pytest.mark.parametrize("ratio", [1.03, 0.97])
def test_a_ratio_beyond_the_tolerance_and_its_scatter_is_still_a_warning(ratio):
    severity, text = _said(ratio, 0.0002)
    assert severity == "warning" and "check the displacement calibration" in text

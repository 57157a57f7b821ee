"""A measured CVV current off its command by one amount at every level: a zero offset, not a
tracking error (``fv.current_offset``, ``forgive_current_offset``, ``tracking_findings``).

The tables are written here from a stated truth: regions at commanded levels whose measured
current is the command plus a stated offset (or times a stated gain) plus a region's noise of
0.2 mA (a region's mean of 3 mA-noisy samples).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from rigctl.analysis import fv as FV

OFFSET_A = 0.025
REGION_NOISE_A = 2e-4


def _table(levels: list[float], measured_of, per_level: int = 6, seed: int = 0) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    command = np.repeat(levels, per_level)
    measured = measured_of(command) + rng.normal(0.0, REGION_NOISE_A, command.size)
    tol = np.maximum(FV.TRACKING_TOL_A, FV.TRACKING_REL_TOL * command)
    off = np.abs(measured - command) > tol
    notes = [
        f"measured CVV current {m:.3f} A, commanded {c:.3f} A" if o else ""
        for m, c, o in zip(measured, command, off, strict=True)
    ]
    return pd.DataFrame(
        {
            "cvv_current_A": command,
            "cvv_current_source": "commanded",
            "cvv_current_measured_A": measured,
            "t_start_s": np.arange(command.size, dtype=float),
            "force_source": "pressure",
            "status": np.where(off, FV.OFF_COMMAND_STATUS, "ok"),
            "notes": notes,
        }
    )


def test_an_offset_read_at_0_A_too_is_the_sensor_zero_and_the_points_keep_their_current():
    fv = _table([0.0, 0.4, 1.1], lambda c: c + OFFSET_A)
    off = FV.current_offset(fv)
    assert off is not None and off.zero_level
    assert off.offset_A == pytest.approx(OFFSET_A, abs=3 * off.se_A + 1e-5)
    assert off.levels_A == (0.0, 0.4, 1.1) and off.n_regions == 18
    out = FV.forgive_current_offset(fv)
    assert (fv["status"] == FV.OFF_COMMAND_STATUS).sum() == 18
    assert (out["status"] == "ok").all()
    assert out["notes"].str.contains("the current sensor's zero offset, \\+25.0 mA").all()
    (finding,) = FV.tracking_findings(out)
    assert finding.message.startswith("CVV current sensor zero offset: the measured current ")
    assert "+25.0 ±" in finding.message and "3 levels: 0, 0.4, 1.1 A" in finding.message
    assert "tracking error in" not in finding.message


def test_without_a_0_A_level_the_offset_is_said_and_the_points_stay_off_their_command():
    """A sensor's zero and a driver's offset look alike at 0.4 and 1.1 A: the run cannot tell
    whether the valve had its command, so nothing is forgiven; the words say what it is."""
    fv = _table([0.4, 1.1], lambda c: c + OFFSET_A)
    off = FV.current_offset(fv)
    assert off is not None and not off.zero_level
    out = FV.forgive_current_offset(fv)
    assert (out["status"] == FV.OFF_COMMAND_STATUS).all()
    (finding,) = FV.tracking_findings(out)
    assert finding.message.startswith("CVV current off its command by the same +25.0 ±")
    assert "sensor or of the CVV driver, not a tracking error" in finding.message
    assert "2 levels: 0.4, 1.1 A; 12 regions" in finding.message


def test_a_difference_that_grows_with_the_current_is_no_offset():
    """A 4 % gain error: 16 mA at 0.4 A, 44 mA at 1.1 A, 0 at 0 A. Not one amount: a tracking
    error as before, nothing forgiven."""
    fv = _table([0.0, 0.4, 1.1], lambda c: 1.04 * c)
    assert FV.current_offset(fv) is None
    out = FV.forgive_current_offset(fv)
    assert (out["status"] == fv["status"]).all()
    (finding,) = FV.tracking_findings(out)
    assert finding.message.startswith("CVV current tracking error in 12 region(s)")

"""A saturated channel stays at one value; noise about a dwell at the channel's largest
position touches its top code now and then. The readings are written in the test: a 16-bit
displacement channel (3 µm steps) with 2.5 µm of noise, five dwells at its largest position, and
the same channel with its amplifier stopping at a value for 50 samples."""

from __future__ import annotations

import numpy as np
import pandas as pd

from rigctl.analysis.pipeline import SampleTally

LSB_M = 3.05e-6
RATE_HZ = 2000.0


def _frame(x: np.ndarray) -> pd.DataFrame:
    return pd.DataFrame({"time_s": np.arange(x.size) / RATE_HZ, "displacement": x})


def _dwells(rng: np.random.Generator) -> np.ndarray:
    """Five dwells at +40 mm between strokes, each 0.2 s, with 2.5 µm of noise, quantised."""
    parts = []
    for _ in range(5):
        parts.append(np.linspace(-0.04, 0.04, 800))
        parts.append(np.full(400, 0.04) + rng.normal(0.0, 2.5e-6, 400))
        parts.append(np.linspace(0.04, -0.04, 800))
    return np.round(np.concatenate(parts) / LSB_M) * LSB_M


def _saturation(tally: SampleTally) -> list[str]:
    return [f.message for f in tally.saturation_findings() if "saturating" in f.message]


def test_noise_touching_the_top_code_is_not_a_saturation():
    rng = np.random.default_rng(4)
    x = _dwells(rng)
    top = x.max()
    assert (x == top).sum() >= 20  # the count alone would call it saturated
    tally = SampleTally()
    tally.add(_frame(x))
    assert _saturation(tally) == []


def test_a_reading_that_stays_at_one_value_is_one_also_across_blocks():
    rng = np.random.default_rng(4)
    x = _dwells(rng)
    stop = x.max() + 5 * LSB_M  # the amplifier stops here, during one dwell
    k = 2000 + 800 + 150  # the second dwell
    x[k : k + 50] = stop
    for blocks in (1, 3):
        tally = SampleTally()
        for part in np.array_split(x, blocks):  # in 3: the stuck run in the first
            tally.add(_frame(part))
        said = _saturation(tally)
        assert len(said) == 1 and "50 readings" in said[0], said


def test_a_run_split_by_a_block_boundary_is_joined():
    rng = np.random.default_rng(5)
    x = _dwells(rng)
    stop = x.max() + 5 * LSB_M
    k = 3100
    x[k : k + 12] = stop  # 12 in a row, 6 in each block
    tally = SampleTally()
    tally.add(_frame(x[: k + 6]))
    tally.add(_frame(x[k + 6 :]))
    # 12 readings: fewer than the count a saturation needs, so not said either way; the run
    # itself is joined across the boundary
    assert tally.top["displacement"][3] == 12

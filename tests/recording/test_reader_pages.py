"""load_run turns numpy's huge-page hint off only while it reads, and the read is the same."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from rigctl.recording import iter_samples, load_run

RUN = Path(__file__).resolve().parents[2] / "sample_runs" / "20261216T190120Z-damping-short.mcap"

setter = pytest.importorskip("numpy._core.multiarray")._set_madvise_hugepage


@pytest.mark.parametrize("hint", [True, False])
def test_the_hint_is_set_back(hint):
    before = setter(hint)
    try:
        run = load_run(RUN)
        assert setter(hint) is hint  # returns the setting load_run left
        blocks = list(iter_samples(RUN, block_s=5.0))
        assert setter(hint) is hint
    finally:
        setter(before)
    whole = pd.concat([b.samples for b in blocks], ignore_index=True)
    np.testing.assert_array_equal(whole["force"].to_numpy(), run.samples["force"].to_numpy())

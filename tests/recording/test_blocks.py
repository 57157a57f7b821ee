"""A run in blocks: ``load_records`` (every record but the samples) and ``iter_samples`` cut at
given times with an overlap, on the recorded sample runs and on a generated one.

The truth for the generated run is the sample array its generator wrote; for the recorded runs
it is the whole read, which ``test_roundtrip`` checks against generated samples and the mcap
library's own reader.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from rigctl.errors import RecordingError
from rigctl.recording import iter_samples, load_records, load_run
from tests.recording._samples import write_run

SAMPLE_RUNS = Path(__file__).resolve().parents[2] / "sample_runs"
RUNS = sorted(SAMPLE_RUNS.glob("*.mcap"))


@pytest.mark.parametrize("path", RUNS, ids=lambda p: p.name)
def test_the_records_equal_those_of_the_whole_read(path):
    whole = load_run(path)
    records = load_records(path)
    for name in ("segments", "events", "commands", "frames"):
        pd.testing.assert_frame_equal(getattr(records, name), getattr(whole, name))
    assert whole.conditions is not None
    pd.testing.assert_frame_equal(records.conditions, whole.conditions)
    assert records.metadata == whole.metadata
    assert records.attachments == whole.attachments
    assert records.attachment_media_types == whole.attachment_media_types
    assert records.channels == whole.channels
    assert records.t0_ns == whole.t0_ns
    assert records.sample_messages == whole.sample_count  # none of these holds a sample twice
    assert records.last_sample_s == whole.samples["time_s"].iat[-1]
    assert records.chunk_count == whole.chunk_count
    assert records.log_time_offset_ns == whole.log_time_offset_ns


@pytest.mark.parametrize("path", RUNS, ids=lambda p: p.name)
def test_blocks_cut_at_segment_starts_with_an_overlap(path):
    """Each block's cores add up to the whole read; each block holds exactly the samples of
    its window widened by the overlap, as a windowed read gives them."""
    whole = load_run(path)
    starts = whole.segments["t_start_s"].dropna().to_numpy()
    overlap = 0.25
    blocks = list(iter_samples(path, cuts_s=list(starts), overlap_s=overlap))
    edges = [0.0, *[s for s in starts if 0.0 < s <= whole.samples["time_s"].iat[-1]]]
    assert [b.start_s for b in blocks] == edges
    assert [b.end_s for b in blocks] == [*edges[1:], np.inf]
    cores = pd.concat([b.samples.iloc[b.core] for b in blocks], ignore_index=True)
    pd.testing.assert_frame_equal(cores, whole.samples)
    for b in blocks:
        t = b.samples["time_s"].to_numpy()
        core = t[b.core]
        assert (core >= b.start_s).all() and (core < b.end_s).all()
        window = load_run(path, start_s=max(b.start_s - overlap, 0.0), end_s=b.end_s + overlap)
        pd.testing.assert_frame_equal(b.samples, window.samples)
        pd.testing.assert_frame_equal(b.gaps, window.gaps)
        assert b.samples["time_s"].iat[0] < b.start_s or b.start_s == 0.0  # the overlap is read


def test_cut_blocks_hold_the_generated_samples(tmp_path):
    path = tmp_path / "run.mcap"
    samples = write_run(path, 5.0)
    t = (samples["daq_time_ns"] - samples["daq_time_ns"][0]) * 1e-9
    cuts = [3.3, 1.2, -4.0, 1.2, 99.0]  # unsorted, repeated, outside the run: sorted and kept
    blocks = list(iter_samples(path, columns=["force", "seq"], cuts_s=cuts, overlap_s=0.01))
    assert [(b.start_s, b.end_s) for b in blocks] == [(0.0, 1.2), (1.2, 3.3), (3.3, np.inf)]
    for b in blocks:
        inside = (t >= max(b.start_s - 0.01, 0.0)) & (t < b.end_s + 0.01)
        np.testing.assert_array_equal(b.samples["seq"].to_numpy(), samples["seq"][inside])
        np.testing.assert_array_equal(b.samples["force"].to_numpy(), samples["force"][inside])
        own = (t >= b.start_s) & (t < b.end_s)
        np.testing.assert_array_equal(b.samples["seq"].to_numpy()[b.core], samples["seq"][own])
    records = load_records(path)
    assert records.sample_messages == len(samples)
    assert records.last_sample_s == pytest.approx(t[-1], abs=1e-12)
    # without an overlap a block's core is all of it
    plain = list(iter_samples(path, cuts_s=[2.0]))
    assert [len(b.samples.iloc[b.core]) for b in plain] == [len(b.samples) for b in plain]


def test_bad_cuts_and_overlaps_are_refused(tmp_path):
    path = tmp_path / "run.mcap"
    write_run(path, 1.0)
    with pytest.raises(RecordingError) as info:
        next(iter_samples(path, cuts_s=[0.5, float("nan")]))
    assert info.value.field == "cuts_s"
    with pytest.raises(RecordingError) as info:
        next(iter_samples(path, cuts_s=["0.5"]))  # type: ignore[list-item]
    assert info.value.field == "cuts_s"
    with pytest.raises(RecordingError) as info:
        next(iter_samples(path, overlap_s=-1.0))
    assert info.value.field == "overlap_s"
    with pytest.raises(RecordingError, match="no such file"):
        load_records(tmp_path / "missing.mcap")
    truncated = tmp_path / "truncated.mcap"
    truncated.write_bytes(path.read_bytes()[:-100])
    with pytest.raises(RecordingError, match="truncated"):
        load_records(truncated)

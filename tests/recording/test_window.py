"""Reading only what is asked: ``load_run(path, columns=..., start_s=..., end_s=...)`` and
``iter_samples``, on real run files written by ``RunWriter`` and read back.

The truth is the sample array the test generator wrote (``_samples.block``), not the reader's
own whole read: each window is compared with the rows of that array whose time from the first
sample is in it, and with the whole read's same rows and columns.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from rigctl.errors import RecordingError
from rigctl.recording import COLUMN_NAMES, RunWriter, iter_samples, load_run
from tests.recording._samples import block, host_times, write_run

SECONDS = 5.0  # five chunks of one second of DAQ time


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    path = tmp_path_factory.mktemp("window") / "run.mcap"
    samples = write_run(path, SECONDS)
    return path, samples, load_run(path)


def _truth(samples: np.ndarray, start_s: float, end_s: float) -> np.ndarray:
    t = (samples["daq_time_ns"] - samples["daq_time_ns"][0]) * 1e-9
    return samples[(t >= start_s) & (t < end_s)]


def _rows(whole: pd.DataFrame, start_s: float, end_s: float) -> pd.DataFrame:
    inside = (whole["time_s"] >= start_s) & (whole["time_s"] < end_s)
    return whole[inside].reset_index(drop=True)


@pytest.mark.parametrize(
    ("start_s", "end_s"),
    [
        (1.0, 2.0),  # exactly one chunk: both bounds on chunk boundaries
        (0.9995, 1.0005),  # the last sample of chunk 0 and the first of chunk 1
        (1.0, 1.0005),  # a single sample, the first of a chunk
        (2.25, 4.75),  # inside chunks at both ends
        (0.0, SECONDS),  # everything
        (4.9995, 100.0),  # the last sample only, window past the end
        (None, 2.25),  # open at the start: from the first sample
        (2.25, None),  # open at the end: to the last sample
    ],
)
def test_a_window_holds_exactly_the_samples_in_it(written, start_s, end_s):
    path, samples, whole = written
    run = load_run(path, start_s=start_s, end_s=end_s)
    start_s = -np.inf if start_s is None else start_s
    end_s = np.inf if end_s is None else end_s
    truth = _truth(samples, start_s, end_s)
    assert len(truth)  # the cases all hold samples
    assert run.sample_count == len(truth)
    for name in samples.dtype.names or ():
        np.testing.assert_array_equal(run.samples[name].to_numpy(), truth[name], err_msg=name)
    np.testing.assert_array_equal(run.samples["host_time_ns"].to_numpy(), host_times(truth))
    # the same origin as the whole read: time_s is the time from the run's first sample
    pd.testing.assert_frame_equal(run.samples, _rows(whole.samples, start_s, end_s))
    assert run.t0_ns == whole.t0_ns == int(samples["daq_time_ns"][0])


def test_a_window_decompresses_only_the_chunks_that_meet_it(written):
    path, _, whole = written
    assert whole.chunk_count == 5
    # [1 s, 2 s) is chunk 1; chunk 2 starts at exactly 2 s and is read for the margin
    assert load_run(path, start_s=1.0, end_s=2.0).chunk_count <= 2
    assert load_run(path, start_s=1.25, end_s=1.75).chunk_count == 1
    assert load_run(path, start_s=3.5).chunk_count == 2


def test_segment_markers_and_gaps_are_those_of_the_window(written):
    path, _, whole = written
    run = load_run(path, start_s=1.0, end_s=2.0)
    # write_run puts a start marker every 0.5 s and the previous segment's end marker with it
    assert run.segments["t_start_s"].dropna().tolist() == [1.0, 1.5]
    assert run.segments["t_end_s"].dropna().tolist() == [1.0, 1.5]
    assert run.gaps.empty and whole.gaps.empty
    assert run.metadata == whole.metadata and run.attachments == whole.attachments


@pytest.mark.parametrize(
    "columns",
    [["force"], ["p_strut", "displacement", "host_time_ns"], ["seq", "flags"], list(COLUMN_NAMES)],
)
def test_a_column_subset_equals_the_whole_reads_columns(written, columns):
    path, samples, whole = written
    run = load_run(path, columns=columns)
    expected = ["time_s", "daq_time_ns", *[c for c in columns if c != "daq_time_ns"]]
    assert list(run.samples.columns) == expected
    pd.testing.assert_frame_equal(run.samples, whole.samples[expected])
    np.testing.assert_array_equal(run.samples["daq_time_ns"].to_numpy(), samples["daq_time_ns"])
    windowed = load_run(path, columns=columns, start_s=1.5, end_s=3.25)
    pd.testing.assert_frame_equal(windowed.samples, _rows(whole.samples[expected], 1.5, 3.25))


@pytest.mark.parametrize(("start_s", "end_s"), [(2.0, 2.0), (50.0, 60.0), (-5.0, -1.0)])
def test_an_empty_window_is_an_empty_table_with_the_columns(written, start_s, end_s):
    path, _, whole = written
    run = load_run(path, columns=["force", "seq"], start_s=start_s, end_s=end_s)
    assert run.sample_count == 0 and run.segments.empty and run.gaps.empty
    assert list(run.samples.columns) == ["time_s", "daq_time_ns", "force", "seq"]
    assert dict(run.samples.dtypes) == dict(whole.samples[run.samples.columns].dtypes)
    assert run.chunk_count <= 1


def test_the_blocks_add_up_to_the_whole_read(written):
    path, _, whole = written
    blocks = list(iter_samples(path, columns=["force", "seq"], block_s=0.7))
    assert [b.start_s for b in blocks] == pytest.approx([0.7 * k for k in range(8)])
    assert all(len(b.samples) == 1400 for b in blocks[:-1]) and len(blocks[-1].samples) == 200
    joined = pd.concat([b.samples for b in blocks], ignore_index=True)
    pd.testing.assert_frame_equal(joined, whole.samples[["time_s", "daq_time_ns", "force", "seq"]])
    window = list(iter_samples(path, block_s=1.0, start_s=1.5, end_s=3.0))
    assert [(b.start_s, b.end_s) for b in window] == [(1.5, 2.5), (2.5, 3.0)]
    pd.testing.assert_frame_equal(
        pd.concat([b.samples for b in window], ignore_index=True), _rows(whole.samples, 1.5, 3.0)
    )


def test_repeated_samples_and_gaps_in_a_window_are_handled_as_in_the_whole_read(
    tmp_path, monkeypatch
):
    from rigctl.recording import _writer

    monkeypatch.setattr(_writer, "_wall_clock", lambda: 0.0)
    path = tmp_path / "twice.mcap"
    with RunWriter(path) as writer:
        # 1500-1999 come twice; 3000-3099 are lost
        for start, n in ((0, 1000), (1000, 1000), (1500, 500), (2000, 1000), (3100, 900)):
            b = block(start, n)
            writer.write_samples(b, host_times(b))
    whole = load_run(path)
    run = load_run(path, columns=["force"], start_s=0.6, end_s=1.9)
    pd.testing.assert_frame_equal(run.samples, _rows(whole.samples, 0.6, 1.9)[run.samples.columns])
    assert any("500 samples repeated" in w for w in run.warnings)
    assert whole.gaps["missing"].tolist() == [100]
    gap = load_run(path, start_s=1.4, end_s=1.6)
    assert gap.gaps["missing"].tolist() == [100] and gap.warnings == []
    assert load_run(path, start_s=0.0, end_s=0.5).warnings == []


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"columns": ["force", "pressure"]}, "columns"),
        ({"start_s": 3.0, "end_s": 1.0}, "end_s"),
        ({"start_s": float("nan")}, "start_s"),
    ],
)
def test_bad_requests_are_refused_with_the_field(written, kwargs, field):
    path, _, _ = written
    with pytest.raises(RecordingError) as info:
        load_run(path, **kwargs)
    assert info.value.field == field
    with pytest.raises(RecordingError, match="block length"):
        next(iter_samples(path, block_s=0.0))

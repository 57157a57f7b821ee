"""The compiled chunk filler against chunks built record by record with the mcap library's own
Message dataclass: every sample field lands in its row, the other records come back in file
order, and a chunk with more samples than its rows is handed back untouched past them."""

from __future__ import annotations

import numpy as np
import pytest
from mcap.data_stream import RecordBuilder
from mcap.records import Message

from rigctl.recording import _unpack
from rigctl.recording.schema import CDR_HEADER, SAMPLE_DTYPE
from tests.recording._samples import block, host_times

SAMPLES = 1
EVENTS = 2


def _message(channel: int, sequence: int, publish: int, data: bytes) -> bytes:
    builder = RecordBuilder()
    Message(
        channel_id=channel, sequence=sequence, log_time=publish, publish_time=publish, data=data
    ).write(builder)
    return bytes(builder.end())


def _chunk(samples: np.ndarray, *, event_after: tuple[int, ...] = ()) -> tuple[bytes, list[int]]:
    """The records of one chunk: each sample a Message on channel 1 (CDR header + row), an
    event Message on channel 2 after the samples listed; and the events' offsets."""
    hosts = host_times(samples)
    out, events = b"", []
    for i, row in enumerate(samples):
        out += _message(SAMPLES, i, int(hosts[i]), CDR_HEADER + row.tobytes())
        if i in event_after:
            events.append(len(out))
            out += _message(EVENTS, i, int(hosts[i]), b'{"kind": "note"}')
    return out, events


def _columns(n: int, names=(*SAMPLE_DTYPE.names, "host_time_ns")) -> dict[str, np.ndarray]:
    return {
        name: np.full(n, 7, np.int64 if name == "host_time_ns" else SAMPLE_DTYPE[name])
        for name in names
    }


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    return bool(np.array_equal(a, b, equal_nan=a.dtype.kind == "f"))


def test_every_field_lands_in_its_row_and_the_events_come_back_in_order():
    samples = block(40, 25)
    data, events = _chunk(samples, event_after=(0, 11, 24))
    columns = _columns(30)
    rows, others = _unpack.fill_chunk(data, SAMPLES, 3, 28, columns=columns)
    assert rows == 25
    assert [o.offset for o in others] == events
    assert all(bytes(o.content[:2]) == EVENTS.to_bytes(2, "little") for o in others)
    for name in SAMPLE_DTYPE.names:
        assert _same(columns[name][3:28], samples[name]), name
        assert (columns[name][:3] == 7).all() and (columns[name][28:] == 7).all(), name
    assert _same(columns["host_time_ns"][3:28], host_times(samples))


def test_only_the_columns_given_are_filled():
    samples = block(0, 10)
    data, _ = _chunk(samples, event_after=(4,))
    columns = _columns(10, ("force", "seq", "host_time_ns"))
    rows, others = _unpack.fill_chunk(data, SAMPLES, 0, 10, columns=columns)
    assert (rows, len(others)) == (10, 1)
    assert _same(columns["force"], samples["force"])
    assert _same(columns["seq"], samples["seq"])
    assert _same(columns["host_time_ns"], host_times(samples))


@pytest.mark.parametrize("event_after", [(), (8,)], ids=["samples only", "an event between"])
def test_more_samples_than_rows_writes_nothing_past_them(event_after):
    samples = block(0, 12)
    data, _ = _chunk(samples, event_after=event_after)
    columns = _columns(12)
    assert _unpack.fill_chunk(data, SAMPLES, 0, 10, columns=columns) is None
    assert (columns["seq"][10:] == 7).all()


def test_a_message_of_another_layout_on_the_samples_channel_is_handed_back():
    samples = block(0, 4)
    data, _ = _chunk(samples)
    odd = _message(SAMPLES, 9, 1, CDR_HEADER + b"\x00" * 8)  # too short for a sample row
    columns = _columns(4)
    rows, others = _unpack.fill_chunk(data + odd, SAMPLES, 0, 4, columns=columns)
    assert rows == 4 and [o.offset for o in others] == [len(data)]


def test_a_record_cut_short_is_an_error_that_says_so():
    samples = block(0, 3)
    data, _ = _chunk(samples)
    columns = _columns(3)
    with pytest.raises(ValueError, match="stray bytes"):
        _unpack.fill_chunk(data + b"\x05\x00", SAMPLES, 0, 3, columns=columns)
    with pytest.raises(ValueError, match="runs past the end"):
        cut = data + _message(EVENTS, 0, 0, b"{}")[:-1]
        _unpack.fill_chunk(cut, SAMPLES, 0, 3, columns=columns)

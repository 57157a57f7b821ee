"""A chunk's sample records copied into their columns in one compiled pass: the reader's inner loop.

A chunk of a rigctl run is almost all sample records, each a complete MCAP Message record of
one fixed length (``SAMPLE_RECORD_DTYPE``), with a segment marker, an event or a command record
among them now and then. ``split_chunk`` checks a run of them with three vectorised comparisons
and the columns are then filled one field at a time: fifteen strided copies a run, each a pass
over the chunk, with the interpreter (and the GIL) between them. Here each record is checked
(opcode, length, channel, CDR header: the same four constants) and its fields copied in one
pass, in a loop that runs without the GIL, so the reader's two threads decompress and copy on
both cores at once. Measured on a 10-minute 2 kHz run: split and copy 0.06 s of CPU per read
in numpy, 0.02 s here.

The reader uses it where numba is loaded anyway or the run is long enough to repay its import
(``SampleColumns.filler``).
"""

from __future__ import annotations

import struct

import numba
import numpy as np

from rigctl.recording._mcapio import (
    CDR_HEADER_U32,
    RECORD_PREFIX,
    SAMPLE_RECORD_DTYPE,
    SAMPLE_RECORD_LENGTH,
    Opcode,
    RawRecord,
)
from rigctl.recording.schema import SAMPLE_DTYPE

#: the sample fields in the order ``_take`` copies them; the host time (the record's
#: ``publish_time``) comes after them
FIELDS = (
    "daq_time_ns",
    "displacement",
    "force",
    "p_strut",
    "p_acc1_oil",
    "p_acc1_gas",
    "p_acc2_oil",
    "p_acc2_gas",
    "setpoint",
    "cvv_current",
    "seq",
    "valve1",
    "valve2",
    "flags",
)
if SAMPLE_DTYPE.names != FIELDS:  # the loop names each field: it must follow the schema
    raise RuntimeError(f"_unpack copies {FIELDS}; the sample schema has {SAMPLE_DTYPE.names}")

_EMPTY = {name: np.empty(0, SAMPLE_DTYPE[name]) for name in FIELDS} | {
    "host_time_ns": np.empty(0, np.int64)
}


@numba.njit(cache=True, nogil=True)
def _take(
    recs, opcode, length, channel_id, cdr, row, stop,
    daq, x, f, ps, a1o, a1g, a2o, a2g, sp, cv, seq, v1, v2, fl, host,
):  # fmt: skip
    """Copy the leading sample records of ``recs`` (those with the given constants) into rows
    ``row``... of the columns given (a column of length 0 is not kept), stopping at ``stop``;
    returns how many were copied."""
    n = min(len(recs), stop - row)
    i = 0
    while i < n:
        r = recs[i]
        if (
            r.opcode != opcode
            or r.length != length
            or r.channel_id != channel_id
            or r.cdr_header != cdr
        ):
            break
        s = r.sample
        j = row + i
        if len(daq):
            daq[j] = s.daq_time_ns
        if len(x):
            x[j] = s.displacement
        if len(f):
            f[j] = s.force
        if len(ps):
            ps[j] = s.p_strut
        if len(a1o):
            a1o[j] = s.p_acc1_oil
        if len(a1g):
            a1g[j] = s.p_acc1_gas
        if len(a2o):
            a2o[j] = s.p_acc2_oil
        if len(a2g):
            a2g[j] = s.p_acc2_gas
        if len(sp):
            sp[j] = s.setpoint
        if len(cv):
            cv[j] = s.cvv_current
        if len(seq):
            seq[j] = s.seq
        if len(v1):
            v1[j] = s.valve1
        if len(v2):
            v2[j] = s.valve2
        if len(fl):
            fl[j] = s.flags
        if len(host):
            host[j] = r.publish_time
        i += 1
    return i


#: a sample record's opcode, length, channel id and (past the sequence and times) CDR header
_SAMPLE_KEYS = struct.Struct("<BQH20xI")


def _is_sample(data: bytes | memoryview, pos: int, sample_channel_id: int) -> bool:
    """Whether a sample record starts at ``pos``."""
    if len(data) - pos < SAMPLE_RECORD_DTYPE.itemsize:
        return False
    return _SAMPLE_KEYS.unpack_from(data, pos) == (
        Opcode.MESSAGE,
        SAMPLE_RECORD_LENGTH,
        sample_channel_id,
        CDR_HEADER_U32,
    )


def fill_chunk(
    data: bytes | memoryview,
    sample_channel_id: int,
    start: int,
    stop: int,
    *,
    columns: dict[str, np.ndarray],
) -> tuple[int, list[RawRecord]] | None:
    """Copy the sample records of an uncompressed chunk into rows ``start``... of ``columns``
    (``FIELDS`` and ``host_time_ns``, any subset) and return (rows written, the other records
    in file order), as ``split_chunk`` and ``SampleColumns.put`` together do. None when the
    chunk holds more sample records than ``stop - start`` (nothing is written past ``stop``):
    the caller counts them the slow way and says so. ``ValueError`` on a broken record."""
    arrays = [columns.get(name, _EMPTY[name]) for name in (*FIELDS, "host_time_ns")]
    others: list[RawRecord] = []
    view = memoryview(data)
    end = len(data)
    item = SAMPLE_RECORD_DTYPE.itemsize
    prefix = RECORD_PREFIX.size
    pos = 0
    row = start
    while pos < end:
        if row < stop and end - pos >= item:
            recs = np.frombuffer(data, SAMPLE_RECORD_DTYPE, count=(end - pos) // item, offset=pos)
            got = _take(
                recs, int(Opcode.MESSAGE), SAMPLE_RECORD_LENGTH, sample_channel_id,
                CDR_HEADER_U32, row, stop, *arrays,
            )  # fmt: skip
            row += got
            pos += got * item
            if got:
                continue
        elif row == stop and _is_sample(data, pos, sample_channel_id):
            return None  # more sample records than the message index lists
        if end - pos < prefix:
            raise ValueError(f"{end - pos} stray bytes at the end of a chunk")
        opcode, size = RECORD_PREFIX.unpack_from(view, pos)
        if size > end - pos - prefix:
            raise ValueError(f"record (opcode 0x{opcode:02x}) runs past the end of its chunk")
        others.append(RawRecord(opcode, pos, size, view[pos + prefix : pos + prefix + size]))
        pos += prefix + size
    return row - start, others

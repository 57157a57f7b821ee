"""Raw CAN frames of a run (``--log-frames``) as a CAN log: Vector BLF or ASC.

Written through python-can's own loggers (``can.BLFWriter``, ``can.ASCWriter``), so that
CANoe, CANalyzer, SavvyCAN and ``python -m can.logconvert`` read them. Frames are written in
the order of their host time, which is the wall clock (ns since 1970-01-01 UTC) at which the
host received or sent them: the log's timestamps are absolute, as CANoe expects. Received
frames are marked Rx, the host's own frames Tx; all are on channel 1.

Identifiers above 0x7FF are written as extended (29-bit) frames; rigctl's own protocol uses
11-bit identifiers only.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from rigctl.errors import RecordingError

if TYPE_CHECKING:
    from datetime import datetime

    import can
    import pandas as pd

#: CAN log formats and their python-can writer
FORMATS = ("blf", "asc")
#: the channel every frame is written on (BLF and ASC count channels from 1)
LOG_CHANNEL = 1
_MAX_STANDARD_ID = 0x7FF


def _asc_writer(path: Path) -> can.ASCWriter:
    """python-can's ASC writer, with the milliseconds of the header dates zero-padded.

    python-can 4.6 writes the milliseconds of ``date`` and ``Begin Triggerblock`` unpadded
    (75 ms as ``:37.75``), which its own reader, and any reader of the ASC format, takes as
    750 ms: absolute times were then off by up to 0.9 s whenever a run started in the first
    tenth of a second."""
    import can

    class _PaddedASCWriter(can.ASCWriter):
        def _format_header_datetime(self, dt: datetime) -> str:
            return dt.strftime(self.FORMAT_DATE.format(f"{dt.microsecond // 1000:03d}"))

    return _PaddedASCWriter(path)


def write_can_log(frames: pd.DataFrame, path: Path, fmt: str) -> int:
    """Write the frames table of a run (``Run.frames``) to ``path`` as ``fmt``; returns the
    number of frames written. A run without frames is refused."""
    import can

    if fmt not in FORMATS:
        raise RecordingError("not a CAN log format", field="--to", value=fmt, allowed="blf, asc")
    if not len(frames):
        raise RecordingError(
            f"the run holds no raw CAN frames: nothing to write as {fmt}",
            hint="record the run with `rigctl run --backend can --log-frames`",
        )
    order = np.argsort(frames["host_time_ns"].to_numpy(np.int64), kind="stable")
    host_ns = frames["host_time_ns"].to_numpy(np.int64)[order]
    ids = frames["arbitration_id"].to_numpy(np.int64)[order]
    fd = frames["is_fd"].to_numpy(bool)[order]
    rx = (frames["direction"].to_numpy(str) == "rx")[order]
    data = frames["data"].to_numpy(object)[order]
    writer: can.io.generic.MessageWriter
    writer = can.BLFWriter(path) if fmt == "blf" else _asc_writer(path)
    try:
        for i in range(len(order)):
            payload = bytes(data[i])
            writer.on_message_received(
                can.Message(
                    timestamp=int(host_ns[i]) / 1e9,
                    arbitration_id=int(ids[i]),
                    is_extended_id=bool(ids[i] > _MAX_STANDARD_ID),
                    is_fd=bool(fd[i]),
                    bitrate_switch=bool(fd[i]),
                    is_rx=bool(rx[i]),
                    dlc=len(payload),
                    data=payload,
                    channel=LOG_CHANNEL,
                )
            )
    finally:
        writer.stop()
    return len(order)

"""Recording: one MCAP file per bench run, a vectorised reader and recovery of killed files.

* ``RunWriter(path)``: ``start``, ``add_metadata``, ``add_attachment``, ``write_samples``,
  ``write_segment``, ``write_event``, ``write_command``, ``write_frames``, ``finish``; a context
  manager that finishes the file on any way out.
* ``load_run(path) -> Run``: samples, segments, events, commands, frames (pandas), metadata,
  attachments, gaps, channels; ``load_run(path, columns=[...], start_s=..., end_s=...)`` reads
  only those columns in that window (only the chunks that meet it are decompressed).
* ``iter_samples(path, columns=[...], block_s=...)``: the samples in blocks of ``block_s``
  seconds (or cut at given times, with an overlap for filters), for runs of any length in
  bounded memory; ``load_records(path)``: every record but the samples, to plan such a pass.
* ``recover(src, dst=None) -> RecoveryReport``: rebuild a file whose writer was killed.
* ``predicted_file_bytes(samples, rate_hz=...)``: an upper estimate of a run file's size.

The sample layout and the channel conventions are in ``schema``. This package knows nothing of
the rig: the rig and the runner import it, never the other way round.

The names below are imported on first use (``rigctl.recording.load_run``): ``schema`` alone
(the rig's sample layout, the CAN protocol) needs neither the MCAP reader nor the writer.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from rigctl._lazy import lazy_exports

if TYPE_CHECKING:
    from rigctl.recording._reader import (
        COLUMN_NAMES,
        ChannelInfo,
        Run,
        RunRecords,
        SampleBlock,
        iter_samples,
        load_records,
        load_run,
    )
    from rigctl.recording._recovery import RecoveryReport, recover
    from rigctl.recording._writer import RunWriter, predicted_file_bytes

#: public name -> module that defines it (imported on first access)
_LAZY = {
    "COLUMN_NAMES": "_reader",
    "ChannelInfo": "_reader",
    "Run": "_reader",
    "RunRecords": "_reader",
    "SampleBlock": "_reader",
    "iter_samples": "_reader",
    "load_records": "_reader",
    "load_run": "_reader",
    "RecoveryReport": "_recovery",
    "recover": "_recovery",
    "RunWriter": "_writer",
    "predicted_file_bytes": "_writer",
}

__getattr__ = lazy_exports(__name__, _LAZY)


__all__ = [
    "COLUMN_NAMES",
    "ChannelInfo",
    "RecoveryReport",
    "Run",
    "RunRecords",
    "RunWriter",
    "SampleBlock",
    "iter_samples",
    "load_records",
    "load_run",
    "predicted_file_bytes",
    "recover",
]

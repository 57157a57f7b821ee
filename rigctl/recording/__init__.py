"""Recording: one MCAP file per bench run, a vectorised reader and recovery of killed files.

* ``RunWriter(path)``: ``start``, ``add_metadata``, ``add_attachment``, ``write_samples``,
  ``write_segment``, ``write_event``, ``write_command``, ``write_frames``, ``finish``; a context
  manager that finishes the file on any way out.
* ``load_run(path) -> Run``: samples, segments, events, commands, frames (pandas), metadata,
  attachments, gaps, channels.
* ``recover(src, dst=None) -> RecoveryReport``: rebuild a file whose writer was killed.
* ``predicted_file_bytes(samples, rate_hz=...)``: an upper estimate of a run file's size.

The sample layout and the channel conventions are in ``schema``. This package knows nothing of
the rig: the rig and the runner import it, never the other way round.
"""

from rigctl.recording._reader import ChannelInfo, Run, load_run
from rigctl.recording._recovery import RecoveryReport, recover
from rigctl.recording._writer import RunWriter, predicted_file_bytes

__all__ = [
    "ChannelInfo",
    "RecoveryReport",
    "Run",
    "RunWriter",
    "load_run",
    "predicted_file_bytes",
    "recover",
]

"""The packaged rig file as ``rigctl analyze --rig`` reads it, for library-level tests."""

from __future__ import annotations

from rigctl.analysis.constants import RigFile
from rigctl.cli.analyze import read_rig_file
from rigctl.rig.config import default_rig_path


def prototype_rig_file() -> RigFile:
    rig = read_rig_file(default_rig_path())
    assert rig is not None
    return rig

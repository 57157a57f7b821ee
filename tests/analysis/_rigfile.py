"""The packaged rig file as ``rigctl analyze --rig`` reads it, for library-level tests."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from rigctl.analysis.constants import RigFile
from rigctl.cli.analyze import read_rig_file
from rigctl.rig.config import default_rig_path


def prototype_rig_file() -> RigFile:
    rig = read_rig_file(default_rig_path())
    assert rig is not None
    return rig


def rig_file_with_truth(path: Path, truth: dict[str, Any]) -> Path:
    """The packaged rig file written to ``path`` with its ``[sim.truth]`` table replaced by
    ``truth``: the strut the simulated bench then runs."""
    text = default_rig_path().read_text()
    head, rest = text.split("[sim.truth]", 1)
    _, after = rest.split("\n[actuator]", 1)
    table = "\n".join(f"{k} = {v!r}" for k, v in truth.items())
    path.write_text(f"{head}[sim.truth]\n{table}\n\n[actuator]{after}")
    return path


def rig_file_without(path: Path, sensor: str) -> Path:
    """The packaged rig file written to ``path`` with sensor ``sensor`` (a channel name)
    declared not fitted (``[sensors.<sensor>] present = false``)."""
    head, rest = default_rig_path().read_text().split(f"[sensors.{sensor}]\n", 1)
    _, after = rest.split("\n\n", 1)
    path.write_text(f"{head}[sensors.{sensor}]\npresent = false\n\n{after}")
    return path

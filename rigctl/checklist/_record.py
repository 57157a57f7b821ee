"""The gas-charge record being written: a versioned JSON document written after every answer.

The format (layout, status, ``model_overrides``) and its reading are ``rigctl._charge_record``,
shared with ``rigctl run`` and the analysis; this module creates, resumes and saves a record.

Writes are atomic (a temporary file in the same folder, fsync, rename), so Ctrl-C, a closed
terminal or a crash at any moment leaves either the previous or the new record, never a torn one.
"""

from __future__ import annotations

import contextlib
import json
import os
import platform
import tempfile
from collections.abc import Iterable
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from rigctl import __version__
from rigctl._charge_record import RECORD_FORMAT, RECORD_VERSION, read, require_identity
from rigctl.checklist._steps import Step
from rigctl.errors import ChecklistError
from rigctl.rig.config import RigConfig

__all__ = ["RECORD_FORMAT", "RECORD_VERSION", "ChargeRecord", "utc_now", "write_json_atomic"]


def utc_now() -> str:
    return datetime.now(UTC).isoformat(timespec="milliseconds").replace("+00:00", "Z")


class ChargeRecord:
    """The record being written (``data`` is the JSON document) and where it goes."""

    def __init__(self, data: dict[str, Any], path: Path) -> None:
        self.data = data
        self.path = path

    # -- creation ------------------------------------------------------------------------------
    @classmethod
    def new(
        cls,
        path: Path,
        rig: RigConfig,
        steps: Iterable[Step],
        operator: str,
        backend: dict[str, str] | None = None,
        answers_file: str | None = None,
    ) -> ChargeRecord:
        data: dict[str, Any] = {
            "format": RECORD_FORMAT,
            "version": RECORD_VERSION,
            "procedure": "gas-charge (thesis 3.4.1)",
            "operator": operator,
            "rig": {"name": rig.name, "path": rig.source_path, "sha256": rig.sha256},
            "software": {"rigctl": __version__, "python": platform.python_version()},
            "backend": backend,
            "answers_file": answers_file,
            "started_utc": utc_now(),
            "ended_utc": None,
            "status": "incomplete",
            "first_unfinished_step": None,
            "reference_temperature_K": None,
            "atmospheric_pressure_Pa": None,
            "steps": [
                {
                    "id": s.id,
                    "title": s.title,
                    "thesis": s.thesis,
                    "optional": s.optional,
                    "status": "pending",
                    "started_utc": None,
                    "finished_utc": None,
                    "answers": {},
                    "passes": [],
                    "computed": {},
                    "overrides": [],
                    "action": None,
                }
                for s in steps
            ],
            "computed": {},
            "overrides": [],
            "model_overrides": {},
            "sessions": [],
        }
        return cls(data, path)

    @classmethod
    def load(cls, path: Path, steps: Iterable[Step]) -> ChargeRecord:
        """Read a record to resume it; an unreadable or foreign file is a ``ChecklistError``."""
        charge = read(path)
        require_identity(charge)
        data = charge.data
        ids = [s.id for s in steps]
        have = [s.get("id") for s in data.get("steps", [])]
        if have != ids:
            raise ChecklistError(
                "the record's steps are not this procedure's steps",
                file=path,
                field="steps",
                value=have,
                allowed=", ".join(ids),
            )
        return cls(data, path)

    # -- access --------------------------------------------------------------------------------
    def step(self, step_id: str) -> dict[str, Any]:
        for s in self.data["steps"]:
            if s["id"] == step_id:
                found: dict[str, Any] = s
                return found
        raise KeyError(step_id)

    def si_answers(self) -> dict[str, dict[str, Any]]:
        """``{step_id: {input: SI value}}`` of every answer given so far."""
        return {
            s["id"]: {name: a["value"] for name, a in s["answers"].items()}
            for s in self.data["steps"]
        }

    def first_unfinished(self) -> str | None:
        for s in self.data["steps"]:
            if s["status"] != "done":
                return str(s["id"])
        return None

    # -- writing -------------------------------------------------------------------------------
    def save(self) -> None:
        """Refresh the summary fields and write atomically."""
        nxt = self.first_unfinished()
        self.data["first_unfinished_step"] = nxt
        self.data["status"] = "complete" if nxt is None else "incomplete"
        self.data["overrides"] = [
            {"step": s["id"], **o} for s in self.data["steps"] for o in s["overrides"]
        ]
        write_json_atomic(self.path, self.data)


def write_json_atomic(path: Path, data: Any) -> None:
    """Write ``data`` as JSON to ``path`` through a temporary file and a rename."""
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
    except OSError as exc:
        raise ChecklistError(f"cannot write the record: {exc.strerror}", file=path) from None
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            json.dump(data, fh, indent=2, ensure_ascii=False)
            fh.write("\n")
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise

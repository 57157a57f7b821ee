"""Domain exceptions.

Every error a user can cause carries the facts needed to fix it: the file, the line, the field,
the value given and the range allowed. Only the CLI formats them (``rigctl.cli``); library code
raises them and never prints.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar


@dataclass
class RigctlError(Exception):
    """Base of every error rigctl reports to a user without a traceback.

    ``message`` says what is wrong in plain words; the optional fields locate it.
    """

    message: str
    file: str | Path | None = None
    line: int | None = None
    field: str | None = None
    value: Any = None
    allowed: str | None = None
    hint: str | None = None
    #: process exit code the CLI uses for this kind of error
    exit_code: ClassVar[int] = 2

    def __post_init__(self) -> None:
        super().__init__(self.message)

    def location(self) -> str:
        """``file:line`` (or whichever part is known), empty when neither is."""
        if self.file is None:
            return ""
        return f"{self.file}:{self.line}" if self.line is not None else str(self.file)

    def __str__(self) -> str:
        parts = []
        loc = self.location()
        if loc:
            parts.append(f"{loc}: ")
        if self.field is not None:
            parts.append(f"{self.field}: ")
        parts.append(self.message)
        if self.value is not None:
            parts.append(f" (got {self.value!r}")
            parts.append(f"; allowed {self.allowed})" if self.allowed else ")")
        elif self.allowed:
            parts.append(f" (allowed {self.allowed})")
        if self.hint:
            parts.append(f"\n  hint: {self.hint}")
        return "".join(parts)


class ParameterError(RigctlError):
    """A model parameter file or override is unknown, malformed or non-physical."""


class ConfigError(RigctlError):
    """A rig file is malformed or inconsistent."""


@dataclass
class ModelRangeError(RigctlError):
    """The reference model was driven outside its physical range (a gas volume pushed to zero,
    a gas temperature at or below absolute zero, a pressure beyond its equation of state):
    its numbers there mean nothing, so none are given. ``sample`` is the index of the first
    sample (or curve point) outside it."""

    sample: int | None = None


class ProcedureError(RigctlError):
    """A procedure file is malformed, or its plan is outside the rig's envelope."""


class RigError(RigctlError):
    """The bench (simulated or real) failed, faulted, or could not be reached."""

    exit_code: ClassVar[int] = 3


class LimitExceeded(RigError):
    """A safety limit was exceeded during a run (force, displacement, pressure, velocity, CVV)."""

    exit_code: ClassVar[int] = 4


class RunAborted(RigError):
    """The operator interrupted a run (Ctrl-C); the bench was put in its safe state."""

    exit_code: ClassVar[int] = 130


class RecordingError(RigctlError):
    """An MCAP run file cannot be written, read or recovered."""


class StorageError(RecordingError):
    """The run file could not be written during a run (disk full, folder removed, I/O error).

    A bench failure like any other: the bench was made safe and the file finished as far as
    the storage allowed."""

    exit_code: ClassVar[int] = 3


class AnalysisError(RigctlError):
    """A run cannot be analysed as asked (missing channel, no usable region, ...)."""


class OutputError(AnalysisError):
    """The storage failed while an analysis was written (disk full, I/O error): nothing was
    kept. A folder the user cannot write to is an ``AnalysisError`` (choose another one)."""

    exit_code: ClassVar[int] = 3


class ChecklistError(RigctlError):
    """A checklist record or answers file is malformed or inconsistent."""


class SourceDataError(RigctlError):
    """A file to import (CSV, MDF4, another logger's MCAP) cannot be read as its map says, or
    its data is inconsistent (an unparseable number, time that goes back or repeats)."""

"""The gas-charge record: one reading of the JSON document ``rigctl checklist gas-charge`` writes.

Every reader goes through here: the checklist (which writes the record and resumes it),
``rigctl run --charge-record`` (which checks it and stores it whole in the run), and the
analysis (which applies its actual charge to the reference model). A malformed record is a
``ChecklistError`` whoever reads it. This module sits beside ``rigctl._toml``, below every
layer, and imports nothing of rigctl but ``rigctl.errors``.

Layout (``format`` = ``rigctl.gas-charge-record``, ``version`` = 1)::

    operator, rig {name, path, sha256}, software {rigctl, python}, backend (or null),
    started_utc, ended_utc, status ("complete" | "incomplete"), first_unfinished_step,
    reference_temperature_K, atmospheric_pressure_Pa,
    steps: [{id, title, thesis, status ("pending" | "in_progress" | "done"), started_utc,
             finished_utc, answers {name: {value, unit, shown, raw, source, time_utc}},
             passes [{pass, answers {...}}], computed {name: {value, unit, label, shown}},
             overrides [{input, value, unit, allowed, reason, time_utc}],
             notes [{text, source, time_utc}], warnings [text],
             action {...} (bench action: start, target, read-back, checks; or by hand),
             declined_actions [...] (read-backs the operator did not accept)}],
    computed {name: {...}}   (every value known at the last write),
    overrides [{step, input, ...}]   (all of them, for a reader in a hurry),
    model_overrides {StrutParams name: SI value}   (the actual charge, CHARGE_PARAMETERS)
    sessions [{started_utc, ended_utc, resumed}]   (each sitting, interrupted or not)
    bench_log {safe_states [{time_utc, reason}], events [...]}   (with a bench connected)

Values in ``answers`` and ``computed`` are SI (``unit``); ``shown`` is what the operator saw and
``raw`` what was typed (or written in the answers file). ``model_overrides`` holds only what is
known: a record whose charge stopped halfway carries the first accumulator's values, or none.

Reading is lenient where the record says nothing (a hand-written record may carry only
``model_overrides``) and strict where it says something wrong: a ``format`` or ``version`` that is
not this one, a ``status`` other than the two, an override that is not a number.

>>> charge = parse('{"status": "incomplete", "model_overrides": {}}', "charge.json")
>>> charge.complete, charge.incomplete()
(False, "status 'incomplete'; model_overrides empty (no charge value known)")
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rigctl.errors import ChecklistError, RigctlError

RECORD_FORMAT = "rigctl.gas-charge-record"
RECORD_VERSION = 1
#: the record's overall ``status``
STATUSES = ("complete", "incomplete")

#: the ``StrutParams`` a complete record's ``model_overrides`` gives: each accumulator's charge
#: pressure (gauge, at the reference temperature) and gas volume, and that temperature
CHARGE_PARAMETERS = (
    "acc1_charge_pressure_Pa",
    "acc1_gas_volume_m3",
    "acc2_charge_pressure_Pa",
    "acc2_gas_volume_m3",
    "charge_temperature_K",
)


@dataclass(frozen=True)
class GasCharge:
    """A gas-charge record as read: the text (stored whole in a run), the document, where it
    came from, and the actual charge it gives."""

    text: str
    data: dict[str, Any]
    #: the file, or e.g. "run metadata 'gas_charge'"
    source: str
    #: ``StrutParams`` name -> SI value; empty when the record gives none
    model_overrides: dict[str, float]
    #: whether the record has a ``model_overrides`` table at all (empty or not)
    has_overrides: bool

    @property
    def status(self) -> str | None:
        """``complete``, ``incomplete``, or None when the record does not say."""
        status = self.data.get("status")
        return None if status is None else str(status)

    @property
    def complete(self) -> bool:
        return self.status == "complete"

    def incomplete(self) -> str | None:
        """What the record lacks, in words; None for a complete record."""
        if self.complete:
            return None
        parts = [
            "no status (a record from `rigctl checklist gas-charge` says complete or incomplete)"
            if self.status is None
            else f"status {self.status!r}"
        ]
        step = self.data.get("first_unfinished_step")
        if step:
            parts.append(f"first unfinished step {step!r}")
        if not self.model_overrides:
            parts.append("model_overrides empty (no charge value known)")
        else:
            missing = [n for n in CHARGE_PARAMETERS if n not in self.model_overrides]
            if missing:
                parts.append(f"model_overrides lacks {', '.join(missing)}")
        return "; ".join(parts)


def read_text(path: str | Path) -> str:
    """The record file's text; a missing or unreadable file is a ``ChecklistError``."""
    p = Path(path)
    try:
        return p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ChecklistError("gas-charge record not found", file=p) from None
    except IsADirectoryError:
        raise ChecklistError("the gas-charge record is a folder, not a JSON file", file=p) from None
    except (OSError, UnicodeDecodeError) as exc:
        why = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        raise ChecklistError(f"cannot read the gas-charge record: {why}", file=p) from None


def parse(text: str, source: str | Path) -> GasCharge:
    """The record in ``text`` (read from ``source``), checked as the module docstring says."""
    where = str(source)
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ChecklistError(
            f"the gas-charge record is not valid JSON: {exc.msg}", file=where, line=exc.lineno
        ) from None
    if not isinstance(data, dict):
        raise ChecklistError(
            "the gas-charge record must be a JSON object", file=where, value=type(data).__name__
        )
    if "format" in data and data["format"] != RECORD_FORMAT:
        raise ChecklistError(
            "not a gas-charge record",
            file=where,
            field="format",
            value=data["format"],
            allowed=RECORD_FORMAT,
        )
    if "version" in data and data["version"] != RECORD_VERSION:
        raise ChecklistError(
            "record version not supported",
            file=where,
            field="version",
            value=data["version"],
            allowed=str(RECORD_VERSION),
        )
    if "status" in data and data["status"] not in STATUSES:
        raise ChecklistError(
            "unknown record status",
            file=where,
            field="status",
            value=data["status"],
            allowed=" | ".join(STATUSES),
        )
    has = "model_overrides" in data
    overrides = data.get("model_overrides", {})
    if not isinstance(overrides, dict) or not all(
        isinstance(k, str) and _is_number(v) for k, v in overrides.items()
    ):
        raise ChecklistError(
            "model_overrides must map parameter names to numbers",
            file=where,
            field="model_overrides",
            value=overrides if not isinstance(overrides, dict) else None,
        )
    return GasCharge(text, data, where, {k: float(v) for k, v in overrides.items()}, has)


def read(path: str | Path) -> GasCharge:
    """Read and parse the record file at ``path``."""
    return parse(read_text(path), path)


def require_identity(charge: GasCharge) -> None:
    """A record to resume must say what it is: ``format`` and ``version`` present."""
    data = charge.data
    if data.get("format") != RECORD_FORMAT:
        raise ChecklistError(
            "not a gas-charge record",
            file=charge.source,
            field="format",
            value=data.get("format"),
            allowed=RECORD_FORMAT,
        )
    if data.get("version") != RECORD_VERSION:
        raise ChecklistError(
            "record version not supported",
            file=charge.source,
            field="version",
            value=data.get("version"),
            allowed=str(RECORD_VERSION),
        )


def override_rejected(charge: GasCharge, error: RigctlError) -> ChecklistError:
    """The error for an override the model refuses (``error``: the model's, e.g. an unknown
    parameter or a negative pressure), located in the record."""
    return ChecklistError(
        f"gas-charge record: {error.message}",
        file=charge.source,
        field=f"model_overrides.{error.field}" if error.field else "model_overrides",
        value=error.value,
        allowed=error.allowed,
    )


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)

"""Answers files: the checklist run unattended, for rehearsal and tests (``--answers FILE.toml``).

One table per step id, one key per input (the input's name carries its unit, as the prompt
shows it)::

    operator = "A. Tester"            # optional; --operator wins

    [gas_vacuum]
    vacuum_mbar = 180
    acc1_distance_mm = 25.02
    acc2_distance_mm = 24.98

    [oil_fill]
    done = true
    bubbles = [true, true, false]     # one answer per pass; the last must end the loop

    [acc2_charge]
    gas_temperature_C = 24.0
    pressure_MPa = 6.9
    note = "charging hose swapped after the first attempt"   # any step: text or a list
    [acc2_charge.override]             # accept an out-of-range answer, with the reason
    pressure_MPa = "gauge checked against the reference gauge"

With a bench connected, ``execute = true`` lets rigctl do a step's action and
``accept_mismatch = true`` carries on after a read-back that differs from the expected value.

Unknown step ids, unknown keys and wrong types are errors naming the file and line, raised when
the file is read, before anything moves.
"""

from __future__ import annotations

import difflib
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rigctl._toml import Table, TomlDoc
from rigctl.checklist._steps import Input, Step
from rigctl.errors import ChecklistError

_OVERRIDE_TABLE = "override"
#: a free-text note for the step, in any step's table
_NOTE_KEY = "note"


@dataclass
class _Entry:
    value: Any
    where: dict[str, Any]


@dataclass
class AnswersFile:
    path: Path
    operator: str | None
    answers: dict[str, dict[str, _Entry]] = field(default_factory=dict)
    overrides: dict[str, dict[str, _Entry]] = field(default_factory=dict)
    step_lines: dict[str, dict[str, Any]] = field(default_factory=dict)
    #: free-text notes per step (``note = "..."`` or a list of them)
    notes: dict[str, list[str]] = field(default_factory=dict)
    #: 1-based line of ``operator = ...`` (None: not given, or not found)
    operator_line: int | None = None

    @classmethod
    def load(cls, path: str | Path, steps: tuple[Step, ...]) -> AnswersFile:
        doc = TomlDoc.load(path, error=ChecklistError)
        top = doc.table()
        operator = top.string("operator", None)
        out = cls(Path(path), operator)
        if operator is not None:
            out.operator_line = doc.line_of((), "operator")
        known = {s.id for s in steps}
        for key in top.data:
            if key != "operator" and key not in known:
                close = difflib.get_close_matches(key, sorted(known), n=1)
                raise ChecklistError(
                    "unknown step",
                    file=doc.path,
                    line=_header_line(doc, key),
                    field=key,
                    allowed=", ".join(s.id for s in steps),
                    hint=f"did you mean {close[0]!r}?" if close else None,
                )
        for step in steps:
            table = top.sub(step.id)
            out.step_lines[step.id] = {
                "file": doc.path,
                "line": _header_line(doc, step.id),
                "field": step.id,
            }
            if table is None:
                continue
            inputs = {inp.name: inp for inp in step.all_inputs()}
            table.allow(*inputs, _OVERRIDE_TABLE, _NOTE_KEY)
            repeat_name = step.repeat.input.name if step.repeat else None
            out.answers[step.id] = {}
            if _NOTE_KEY in table:
                note = table.raw(_NOTE_KEY)
                notes = [note] if isinstance(note, str) else note
                if not isinstance(notes, list) or not all(isinstance(n, str) for n in notes):
                    raise table.fail(_NOTE_KEY, "must be text or a list of texts", note)
                out.notes[step.id] = [n.strip() for n in notes if n.strip()]
            for key in list(table.keys()):
                if key in (_OVERRIDE_TABLE, _NOTE_KEY) or key not in inputs:
                    continue
                out.answers[step.id][key] = _Entry(
                    _typed(table, key, inputs[key], repeated=key == repeat_name),
                    table.where(key),
                )
            overrides = table.sub(_OVERRIDE_TABLE)
            if overrides is not None:
                out.overrides[step.id] = {}
                for key in list(overrides.keys()):
                    if key not in inputs or inputs[key].kind != "number":
                        continue  # finish() below reports it with its line
                    reason = overrides.string(key)
                    if not reason.strip():
                        raise overrides.fail(key, "an override needs a reason", reason)
                    out.overrides[step.id][key] = _Entry(reason, overrides.where(key))
                overrides.finish()
            table.finish()
        top.finish()
        return out

    def get(self, step_id: str, name: str) -> _Entry | None:
        return self.answers.get(step_id, {}).get(name)

    def override(self, step_id: str, name: str) -> _Entry | None:
        return self.overrides.get(step_id, {}).get(name)


def _header_line(doc: TomlDoc, name: str) -> int | None:
    """1-based line of the ``[name]`` (or ``[name.sub]``) table header, or of ``name = {...}``."""
    pattern = re.compile(r"^\s*\[\s*[\"']?" + re.escape(name) + r"[\"']?\s*[\].]")
    inline = re.compile(r"^\s*[\"']?" + re.escape(name) + r"[\"']?\s*=")
    for i, line in enumerate(doc.text.splitlines()):
        if pattern.match(line) or inline.match(line):
            return i + 1
    return None


def _typed(table: Table, key: str, inp: Input, *, repeated: bool) -> Any:
    """Read ``key`` with the TOML type its input needs (display units, not yet SI)."""
    if repeated:
        value = table.raw(key)
        if not isinstance(value, list) or not all(isinstance(v, bool) for v in value) or not value:
            raise table.fail(key, "must be a list of true/false, one per pass", value)
        return value
    if inp.kind == "yesno":
        return table.boolean(key)
    if inp.kind == "text":
        return table.string(key)
    return table.number(key)

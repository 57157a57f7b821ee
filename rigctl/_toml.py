"""Strict reading of the TOML files people write (rig files, procedures, checklist answers).

``tomllib`` gives values but no positions, and ignores nothing: this module adds the two things a
user needs when a file is wrong, the line of the offending key and an error for every key that is
not known (a typo must never be silently ignored). Values are converted to SI exactly once, here,
through the unit suffix in the key (``velocity_mm_s``).

Usage::

    doc = TomlDoc.load(path, error=ProcedureError)
    top = doc.table()
    name = top.string("name")
    v = top.number("velocity_mm_s", scale=1e-3, minimum=0.0, maximum=1.5, unit="m/s")
    top.finish()            # unknown keys -> error naming file, line and the allowed keys
"""

from __future__ import annotations

import difflib
import math
import re
import tomllib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rigctl.errors import RigctlError

#: multiply a value given in the key's unit by this to get SI
UNIT_SCALE: dict[str, float] = {
    "m": 1.0,
    "mm": 1e-3,
    "m_s": 1.0,
    "mm_s": 1e-3,
    "m_s2": 1.0,
    "mm_s2": 1e-3,
    "s": 1.0,
    "ms": 1e-3,
    "Hz": 1.0,
    "kHz": 1e3,
    "N": 1.0,
    "kN": 1e3,
    "Pa": 1.0,
    "kPa": 1e3,
    "MPa": 1e6,
    "bar": 1e5,
    "mbar": 1e2,
    "A": 1.0,
    "K": 1.0,
    "m3": 1.0,
    "l": 1e-3,
    "ml": 1e-6,
    "kg": 1.0,
    "g": 1e-3,
}


class TomlDoc:
    """A parsed TOML file with its text kept, for error locations."""

    def __init__(self, data: dict[str, Any], path: Path | str, text: str, error: type[RigctlError]):
        self.data = data
        self.path = path
        self.text = text
        self.error = error
        self._lines = text.splitlines()

    @classmethod
    def load(cls, path: str | Path, *, error: type[RigctlError]) -> TomlDoc:
        path = Path(path)
        try:
            text = path.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise error("file not found", file=path) from None
        except IsADirectoryError:
            raise error("is a folder, not a file", file=path) from None
        except PermissionError:
            raise error("cannot read file: permission denied", file=path) from None
        except (OSError, UnicodeDecodeError) as exc:
            raise error(f"cannot read file: {exc}", file=path) from None
        return cls.parse(text, path, error=error)

    @classmethod
    def parse(cls, text: str, path: str | Path, *, error: type[RigctlError]) -> TomlDoc:
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            line = _decode_error_line(str(exc))
            raise error(f"not valid TOML: {exc}", file=path, line=line) from None
        return cls(data, path, text, error)

    def table(self) -> Table:
        return Table(self, self.data, ())

    def line_of(self, table_path: tuple[str | int, ...], key: str | None) -> int | None:
        """Best-effort 1-based line of ``key`` inside the table at ``table_path``."""
        start = 0
        names: list[str] = []
        for part in table_path:
            if isinstance(part, int):
                # the part-th occurrence of [[names]]
                header = re.compile(r"^\s*\[\[\s*" + re.escape(".".join(names)) + r"\s*\]\]")
                hits = [i for i, ln in enumerate(self._lines) if i >= start and header.match(ln)]
                if part < len(hits):
                    start = hits[part]
                continue
            names.append(part)
            header = re.compile(r"^\s*\[{1,2}\s*" + re.escape(".".join(names)) + r"\s*\]{1,2}")
            for i in range(start, len(self._lines)):
                if header.match(self._lines[i]):
                    start = i
                    break
        if key is None:
            return start + 1 if table_path else None
        pattern = re.compile(r"^\s*[\"']?" + re.escape(key) + r"[\"']?\s*=")
        inline = re.compile(r"[{,]\s*[\"']?" + re.escape(key) + r"[\"']?\s*=")
        for i in range(start, len(self._lines)):
            if i > start and table_path and re.match(r"^\s*\[", self._lines[i]):
                break
            if pattern.match(self._lines[i]) or inline.search(self._lines[i]):
                return i + 1
        return start + 1 if table_path else None


def _decode_error_line(message: str) -> int | None:
    match = re.search(r"line (\d+)", message)
    return int(match.group(1)) if match else None


def _fmt_path(path: tuple[str | int, ...], key: str | None = None) -> str:
    """The table's name as its TOML header writes it: ``step.switch`` for ``[[step.switch]]``
    inside any ``[[step]]`` (the header has no entry index)."""
    parts = (*path, key) if key is not None else path
    return ".".join(part for part in parts if isinstance(part, str))


def _fmt_field(path: tuple[str | int, ...], key: str | None = None) -> str:
    """The field of an error as the user counts: the n-th ``[[step]]`` entry of a file is
    ``step n`` (1-based, as the procedure's plan and its default labels count), e.g.
    ``step 1.duraton_s`` or ``step 2.switch 1.at_mm``; the error's line locates it in the file."""
    out = ""
    for part in (*path, key) if key is not None else path:
        if isinstance(part, int):
            out += f" {part + 1}"
        else:
            out += ("." if out else "") + part
    return out


@dataclass
class Table:
    """One TOML table, read key by key; ``finish`` rejects whatever was not read."""

    doc: TomlDoc
    data: dict[str, Any]
    path: tuple[str | int, ...]

    def __post_init__(self) -> None:
        self._seen: set[str] = set()
        #: keys accepted without being read (``allow``), for the allowed list of an error
        self._allowed: set[str] = set()

    # -- locating ------------------------------------------------------------------------------
    def where(self, key: str | None = None) -> dict[str, Any]:
        """``file``, ``line`` and ``field`` of ``key`` for an error."""
        return {
            "file": self.doc.path,
            "line": self.doc.line_of(self.path, key),
            "field": _fmt_field(self.path, key) or None,
        }

    def fail(
        self,
        key: str | None,
        message: str,
        value: Any = None,
        allowed: str | None = None,
        *,
        hint: str | None = None,
    ) -> RigctlError:
        return self.doc.error(message, value=value, allowed=allowed, hint=hint, **self.where(key))

    def __contains__(self, key: str) -> bool:
        return key in self.data

    def keys(self) -> Iterator[str]:
        return iter(self.data)

    def has_any(self, *keys: str) -> bool:
        return any(k in self.data for k in keys)

    # -- reading -------------------------------------------------------------------------------
    def raw(self, key: str, default: Any = ...) -> Any:
        self._seen.add(key)
        if key not in self.data:
            if default is ...:
                raise self.missing(key)
            return default
        return self.data[key]

    def string(
        self, key: str, default: Any = ..., *, choices: tuple[str, ...] | None = None
    ) -> Any:
        value = self.raw(key, default)
        if value is default and key not in self.data:
            return value
        if not isinstance(value, str):
            raise self.fail(
                key, "must be a string", value, " | ".join(choices) if choices else "text"
            )
        if choices is not None and value not in choices:
            raise self.fail(key, "not one of the allowed values", value, " | ".join(choices))
        return value

    def boolean(self, key: str, default: Any = ...) -> Any:
        value = self.raw(key, default)
        if key in self.data and not isinstance(value, bool):
            raise self.fail(key, "must be true or false", value, "true | false")
        return value

    def integer(
        self,
        key: str,
        default: Any = ...,
        *,
        minimum: int | None = None,
        maximum: int | None = None,
    ) -> Any:
        value = self.raw(key, default)
        if key not in self.data:
            return value
        allowed = _range_text(minimum, maximum, "")
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(key, "must be a whole number", value, allowed)
        if (minimum is not None and value < minimum) or (maximum is not None and value > maximum):
            raise self.fail(key, "value out of range", value, allowed)
        return value

    def number(
        self,
        key: str,
        default: Any = ...,
        *,
        minimum: float | None = None,
        maximum: float | None = None,
        exclusive_minimum: bool = False,
        scale: float = 1.0,
    ) -> Any:
        """A number times ``scale`` (the key's unit to SI). Bounds are in the key's unit."""
        value = self.raw(key, default)
        if key not in self.data:
            return value
        return self._number(key, value, minimum, maximum, exclusive_minimum) * scale

    def quantity(
        self,
        stem: str,
        units: tuple[str, ...],
        default_si: Any = ...,
        *,
        minimum_si: float | None = None,
        maximum_si: float | None = None,
        exclusive_minimum: bool = False,
        unit_hint: bool = True,
    ) -> Any:
        """A value given as ``<stem>_<unit>`` with any one of ``units``; returned in SI.

        Bounds are given in SI and reported in the unit the user wrote. Out of range, the
        refusal names the unit in which the number would fit (``unit_slip_hint``), unless
        ``unit_hint`` is False (bounds that come from another field of the file, which may
        be the wrong one).
        """
        present = [u for u in units if f"{stem}_{u}" in self.data]
        if len(present) > 1:
            keys = ", ".join(f"{stem}_{u}" for u in present)
            raise self.fail(f"{stem}_{present[1]}", f"given twice in different units ({keys})")
        if not present:
            for u in units:
                self._seen.add(f"{stem}_{u}")
            if default_si is ...:
                raise self.missing(
                    f"{stem}_{units[0]}", [f"{stem}_{u}" for u in units], {stem: units}
                )
            return default_si
        unit = present[0]
        key = f"{stem}_{unit}"
        scale = UNIT_SCALE[unit]
        lo = None if minimum_si is None else minimum_si / scale
        hi = None if maximum_si is None else maximum_si / scale
        try:
            value = self.number(key, minimum=lo, maximum=hi, exclusive_minimum=exclusive_minimum)
        except RigctlError as exc:
            if unit_hint and exc.message == "value out of range" and exc.hint is None:
                exc.hint = unit_slip_hint(
                    stem, unit, exc.value, minimum_si, maximum_si, exclusive_minimum
                )
            raise
        return value * scale

    def _number(
        self, key: str, value: Any, minimum: float | None, maximum: float | None, exclusive: bool
    ) -> float:
        allowed = _range_text(minimum, maximum, "", exclusive)
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.fail(key, "must be a number", value, allowed)
        value = float(value)
        if not math.isfinite(value):
            raise self.fail(key, "must be finite", value, allowed)
        if minimum is not None and (value < minimum or (exclusive and value == minimum)):
            raise self.fail(key, "value out of range", value, allowed)
        if maximum is not None and value > maximum:
            raise self.fail(key, "value out of range", value, allowed)
        return value

    def numbers(
        self,
        key: str,
        default: Any = ...,
        *,
        minimum: float | None = None,
        maximum: float | None = None,
        scale: float = 1.0,
        length: int | None = None,
    ) -> Any:
        """A list of numbers (each checked), multiplied by ``scale``."""
        value = self.raw(key, default)
        if key not in self.data:
            return value
        if not isinstance(value, list) or not value:
            raise self.fail(key, "must be a non-empty list of numbers", value)
        if length is not None and len(value) != length:
            raise self.fail(key, f"must have exactly {length} numbers", value)
        return [self._number(key, v, minimum, maximum, False) * scale for v in value]

    def sub(self, key: str, *, required: bool = False) -> Table | None:
        """The nested table ``key`` (None when absent and not required)."""
        self._seen.add(key)
        if key not in self.data:
            if required:
                raise self.fail(None, f"required table [{_fmt_path(self.path, key)}] is missing")
            return None
        value = self.data[key]
        if not isinstance(value, dict):
            raise self.fail(key, "must be a table", value)
        return Table(self.doc, value, (*self.path, key))

    def subs(self, key: str) -> list[Table]:
        """The array of tables ``[[key]]`` (empty when absent)."""
        self._seen.add(key)
        value = self.data.get(key, [])
        if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
            name = _fmt_path(self.path, key)
            err = self.fail(key, "must be an array of tables", allowed=f"[[{name}]] tables")
            if isinstance(value, dict):
                # `[step]` where `[[step]]` was meant: point at the header
                header = re.compile(r"^\s*\[\s*" + re.escape(name) + r"\s*\]")
                lines = self.doc.text.splitlines()
                err.line = next((i + 1 for i, ln in enumerate(lines) if header.match(ln)), None)
                err.hint = f"write [[{name}]] (double brackets) for each entry"
            raise err
        return [Table(self.doc, v, (*self.path, key, i)) for i, v in enumerate(value)]

    def unit_key(self, stem: str, units: tuple[str, ...]) -> tuple[str, str] | None:
        """``(key, unit)`` of the one ``<stem>_<unit>`` key present, None when there is none.

        Marks every spelling as read; giving the same quantity twice in different units is an
        error.
        """
        present = [u for u in units if f"{stem}_{u}" in self.data]
        for u in units:
            self._seen.add(f"{stem}_{u}")
        if len(present) > 1:
            keys = ", ".join(f"{stem}_{u}" for u in present)
            raise self.fail(f"{stem}_{present[1]}", f"given twice in different units ({keys})")
        if not present:
            return None
        return f"{stem}_{present[0]}", present[0]

    def missing(
        self,
        key: str,
        spellings: list[str] | None = None,
        units: dict[str, tuple[str, ...]] | None = None,
    ) -> RigctlError:
        """The error for a required ``key`` that is absent. When a key nothing has read gives
        the quantity in a unit not accepted (``units``: stem -> units), or looks like a
        misspelling of it, that key is the error (the line the user must fix)."""
        if units:
            self.check_units(units, self.unread())
        names = spellings or [key]
        for name in names:
            close = difflib.get_close_matches(name, self.unread(), n=1, cutoff=0.8)
            if close:
                return self.fail(close[0], "unknown key", hint=f"did you mean {name!r}?")
        if key not in self.data and spellings is None:
            return self.fail(key, "required key is missing")
        return self.fail(None, f"required key is missing: {key}")

    def unread(self) -> list[str]:
        """Keys present in the table that nothing has read yet, in file order."""
        return [k for k in self.data if k not in self._seen]

    def check_units(self, units: dict[str, tuple[str, ...]], keys: list[str] | None = None) -> None:
        """Reject a key that names a quantity of ``units`` (stem -> allowed units) without a
        unit or in a unit not allowed. ``keys``: the keys to look at (default: all)."""
        for key in self.data if keys is None else keys:
            for stem, allowed_units in units.items():
                spellings = " | ".join(f"{stem}_{u}" for u in allowed_units)
                if key == stem:
                    raise self.fail(key, "the key must carry its unit", allowed=spellings)
                if key.startswith(stem + "_") and key[len(stem) + 1 :] not in allowed_units:
                    unit = key[len(stem) + 1 :]
                    raise self.fail(
                        key, f"unit {unit!r} is not accepted for {stem}", allowed=spellings
                    )

    def allow(self, *names: str) -> None:
        """Count ``names`` among the keys this table accepts, read or not: the allowed list of
        an unknown key's error names every key a user may write here, not only those given."""
        self._allowed.update(names)

    def finish(self, units: dict[str, tuple[str, ...]] | None = None) -> None:
        """Reject every key that was never read: typos are errors, not silently ignored.

        ``units`` maps the quantity stems this table accepts to their allowed units, so that a
        key in a unit that is not accepted (``velocity_cm_s``) or without a unit (``velocity``)
        gets an error saying which spellings are.
        """
        self.check_units(units or {}, self.unread())
        unknown = self.unread()
        if unknown:
            key = unknown[0]
            known = sorted(self._seen | self._allowed)
            close = difflib.get_close_matches(key, known, n=1)
            err = self.fail(key, "unknown key", allowed=", ".join(known) if known else "none")
            if close:
                err.hint = f"did you mean {close[0]!r}?"
            raise err


#: units of one dimension a person may mix up (a factor of 10**3 or so between them)
_UNIT_FAMILIES: tuple[tuple[str, ...], ...] = (
    ("m", "mm"),
    ("m_s", "mm_s"),
    ("m_s2", "mm_s2"),
    ("s", "ms"),
    ("Hz", "kHz"),
    ("N", "kN"),
    ("Pa", "kPa", "MPa", "bar", "mbar"),
)


def unit_slip_hint(
    stem: str,
    unit: str,
    value: Any,
    minimum_si: float | None,
    maximum_si: float | None,
    exclusive_minimum: bool = False,
) -> str | None:
    """For a value out of range in ``unit``: the unit of its family in which the same number
    would be in range, as a hint (``velocity_m_s = 50``: "as velocity_mm_s = 50 it would be
    in range: was mm_s meant?"); None when no other unit fits."""
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        return None
    for family in _UNIT_FAMILIES:
        if unit not in family:
            continue
        for other in family:
            if other == unit:
                continue
            si = float(value) * UNIT_SCALE[other]
            low_ok = minimum_si is None or (
                si > minimum_si if exclusive_minimum else si >= minimum_si
            )
            if low_ok and (maximum_si is None or si <= maximum_si):
                return (
                    f"{value:g} {unit_text(unit)} is out of range, {value:g} "
                    f"{unit_text(other)} would not be: was {stem}_{other} meant?"
                )
    return None


def unit_text(unit: str) -> str:
    """A key's unit suffix as people write it: ``mm_s`` -> ``mm/s``, ``m_s2`` -> ``m/s²``."""
    if unit.endswith("_s2"):
        return unit[:-3] + "/s²"
    if unit.endswith("_s"):
        return unit[:-2] + "/s"
    return unit


def _range_text(
    lo: float | None, hi: float | None, unit: str, exclusive: bool = False
) -> str | None:
    if lo is None and hi is None:
        return None
    u = f" {unit}" if unit else ""
    if lo is not None and hi is not None:
        return f"{lo:g} {'<' if exclusive else '<='} value <= {hi:g}{u}"
    if lo is not None:
        return f"value {'>' if exclusive else '>='} {lo:g}{u}"
    return f"value <= {hi:g}{u}"

"""The import map: which source column is which rigctl channel, in which unit.

The format is documented for users in ``docs/import-map.md``.

A map is TOML, read strictly (``rigctl._toml``): an unknown key, table or channel name is an
error naming the map's line, and so is a unit string ``_units.UNITS`` does not know or a unit of
the wrong quantity (a force in ``mm``). Nothing here reads the source file; ``_build`` checks that
every column named exists there.

SI value of a channel = unit.to_si(raw · scale + offset): ``scale`` and ``offset`` act in the
source's own unit (``scale = -1`` flips a sign convention, ``scale = 2.5`` turns volts into mm
with ``unit = "mm"``).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path

from rigctl._toml import Table, TomlDoc
from rigctl.errors import ConfigError
from rigctl.importer._units import UNITS, Unit, known_units
from rigctl.recording.schema import PRESSURE_FIELDS

#: rigctl channel -> physical quantity of its unit ("state" for the valves: 0/1, no unit)
CHANNEL_QUANTITIES: dict[str, str] = {
    "displacement": "length",
    "force": "force",
    **{name: "pressure" for name in PRESSURE_FIELDS},
    "setpoint": "length",
    "cvv_current": "current",
    "temperature": "temperature",
    "valve1": "state",
    "valve2": "state",
}
#: what a valve column's 1 means
VALVE_STATES = ("open", "energised")
FORMATS = ("csv", "mcap", "mdf")
SUFFIX_FORMATS = {".csv": "csv", ".txt": "csv", ".mcap": "mcap", ".mf4": "mdf", ".mdf": "mdf"}
#: valve states by the accumulators connected, as procedures name them
ACCUMULATORS = {
    "1": (True, False),
    "2": (False, True),
    "both": (True, True),
    "none": (False, False),
}
TIME_FORMATS = ("iso8601",)


@dataclass(frozen=True)
class ChannelMap:
    """One rigctl channel from one source column."""

    name: str
    column: str
    unit: Unit | None  # None for a valve
    scale: float
    offset: float
    line: int | None
    #: valves: what 1 in the column means ("open" or "energised")
    states: str = ""

    def describe(self) -> str:
        if self.unit is None:
            return f"{self.column!r} (1 = {self.states})"
        text = f"{self.column!r} [{self.unit.name}]"
        if self.scale != 1.0:
            text += f" × {self.scale:g}"
        if self.offset != 0.0:
            text += f" {'+' if self.offset > 0 else '-'} {abs(self.offset):g} {self.unit.name}"
        return text


@dataclass(frozen=True)
class TimeMap:
    """The time base: a column in a time unit, ISO 8601 text, or a fixed rate."""

    column: str | None
    unit: Unit | None
    iso8601: bool
    rate_hz: float | None
    line: int | None
    #: the column is a counter that wraps at this value [its unit] (a logger's 16-bit ms
    #: counter: 65536): each fall by more than half of it is a wrap, and the wraps are added
    wrap: float | None = None

    def describe(self) -> str:
        if self.rate_hz is not None:
            return f"fixed rate {self.rate_hz:g} Hz (no time column)"
        if self.iso8601:
            return f"column {self.column!r}, ISO 8601 timestamps"
        assert self.unit is not None
        wraps = f", wrapping at {self.wrap:g} {self.unit.name}" if self.wrap is not None else ""
        return f"column {self.column!r} [{self.unit.name}]{wraps}"


@dataclass(frozen=True)
class ImportMap:
    path: Path
    text: str
    format: str | None  # None: from the source's suffix
    time: TimeMap
    channels: dict[str, ChannelMap]
    #: constant test conditions for the whole file (None where not given)
    cvv_current_A: float | None
    accumulators: str | None
    #: CSV layout
    delimiter: str
    decimal: str
    header_line: int
    skip_lines: int
    #: MCAP: the topic whose messages hold the mapped fields
    topic: str | None
    lines: dict[str, int | None] = field(default_factory=dict)

    @property
    def sha256(self) -> str:
        return hashlib.sha256(self.text.encode()).hexdigest()

    def source_format(self, source: Path) -> str:
        """The format of ``source``: the map's ``[source] format``, else the file suffix."""
        if self.format is not None:
            return self.format
        fmt = SUFFIX_FORMATS.get(source.suffix.lower())
        if fmt is None:
            raise ConfigError(
                "cannot tell the source format from the file name",
                file=source,
                value=source.suffix,
                allowed=", ".join(SUFFIX_FORMATS),
                hint=f'name it in the map: [source] format = "csv" ({self.path})',
            )
        return fmt


def _unit(table: Table, key: str, quantity: str) -> Unit:
    name = table.string(key)
    unit = UNITS.get(name)
    allowed = ", ".join(known_units(quantity))
    if unit is None:
        raise table.fail(key, "unknown unit", name, allowed)
    if unit.quantity != quantity:
        raise table.fail(
            key, f"{name!r} is a {unit.quantity} unit, not a {quantity}", name, allowed
        )
    return unit


def _column(table: Table) -> str:
    column = table.string("column")
    if not column:
        raise table.fail("column", "must name a column", column)
    return column


def load_map(path: str | Path) -> ImportMap:
    """Read and check an import map (``ConfigError`` naming the line on any mistake)."""
    doc = TomlDoc.load(path, error=ConfigError)
    top = doc.table()

    src = top.sub("source")
    fmt = delimiter = decimal = topic = None
    header_line, skip_lines = 1, 0
    if src is not None:
        fmt = src.string("format", None, choices=FORMATS)
        delimiter = src.string("delimiter", None)
        if delimiter is not None and len(delimiter) != 1 and delimiter != "\\t":
            raise src.fail("delimiter", "must be one character (or \\t for a tab)", delimiter)
        decimal = src.string("decimal", None, choices=(".", ","))
        header_line = src.integer("header_line", 1, minimum=1)
        skip_lines = src.integer("skip_lines", 0, minimum=0)
        topic = src.string("topic", None)
        src.finish()

    tt = top.sub("time", required=True)
    assert tt is not None
    time_line = doc.line_of(("time",), None)
    rate = tt.quantity("rate", ("Hz", "kHz"), None, minimum_si=0.0, exclusive_minimum=True)
    column = tt.string("column", None)
    iso = tt.string("format", None, choices=TIME_FORMATS) == "iso8601"
    unit = None
    if rate is not None:
        if column is not None or "unit" in tt or iso:
            raise tt.fail(
                "rate_Hz", "a fixed rate goes without a time column, unit or format", rate
            )
    elif column is None:
        raise tt.fail(
            None,
            '[time] needs a column (with unit = "s" or "ms", or format = "iso8601") or a '
            "fixed rate_Hz",
        )
    elif iso:
        if "unit" in tt:
            raise tt.fail("unit", "ISO 8601 timestamps carry no unit", tt.raw("unit"))
    else:
        if "unit" not in tt:
            raise tt.fail(
                None, "[time] column needs its unit", allowed='unit = "s" | "ms" | "us" | "ns"'
            )
        unit = _unit(tt, "unit", "time")
    wrap = tt.number("wrap", None, minimum=0.0, exclusive_minimum=True)
    if wrap is not None and (rate is not None or iso):
        raise tt.fail("wrap", "a wrapping counter is a time column with a unit", wrap)
    tt.finish({"rate": ("Hz", "kHz")})
    time = TimeMap(column, unit, iso, rate, time_line, wrap)

    channels: dict[str, ChannelMap] = {}
    chan = top.sub("channel", required=True)
    assert chan is not None
    for name in list(chan.keys()):
        if name not in CHANNEL_QUANTITIES:
            raise chan.fail(name, "unknown rigctl channel", name, ", ".join(CHANNEL_QUANTITIES))
        sub = chan.sub(name)
        assert sub is not None
        line = doc.line_of(("channel", name), None)
        quantity = CHANNEL_QUANTITIES[name]
        column_name = _column(sub)
        if quantity == "state":
            states = sub.string("states", choices=VALVE_STATES)
            sub.finish()
            channels[name] = ChannelMap(name, column_name, None, 1.0, 0.0, line, states)
            continue
        ch_unit = _unit(sub, "unit", quantity)
        scale = sub.number("scale", 1.0)
        if scale == 0.0:
            raise sub.fail("scale", "a scale of 0 would erase the channel", scale)
        offset = sub.number("offset", 0.0)
        sub.finish()
        channels[name] = ChannelMap(name, column_name, ch_unit, scale, offset, line)
    chan.finish()
    valves = {"valve1", "valve2"} & channels.keys()
    if len(valves) == 1:
        (given,) = valves
        raise chan.fail(
            given,
            "a valve column without the other: the valve state needs both",
            allowed="[channel.valve1] and [channel.valve2], or [conditions] accumulators",
        )
    if "displacement" not in channels:
        raise chan.fail(
            None,
            "the map has no [channel.displacement]: nothing can be analysed without the motion",
        )

    cond = top.sub("conditions")
    current = accumulators = None
    if cond is not None:
        current = cond.quantity("cvv_current", ("A", "mA"), None, minimum_si=0.0)
        accumulators = cond.string("accumulators", None, choices=tuple(ACCUMULATORS))
        cond.finish({"cvv_current": ("A", "mA")})
        if current is not None and "cvv_current" in channels:
            raise cond.fail(
                "cvv_current_A", "given both as a constant and as [channel.cvv_current]", current
            )
        if accumulators is not None and ({"valve1", "valve2"} & channels.keys()):
            raise cond.fail(
                "accumulators", "given both as a constant and as valve columns", accumulators
            )
    top.finish()

    return ImportMap(
        path=Path(path),
        text=doc.text,
        format=fmt,
        time=time,
        channels=channels,
        cvv_current_A=current,
        accumulators=accumulators,
        delimiter="\t" if delimiter == "\\t" else (delimiter or ","),
        decimal=decimal or ".",
        header_line=header_line,
        skip_lines=skip_lines,
        topic=topic,
        lines={name: ch.line for name, ch in channels.items()} | {"time": time_line},
    )

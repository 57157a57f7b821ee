"""The fixed layout of one DAQ sample, shared by the bench backends, the recorder and the reader.

One sample is one MCAP message on the ``/rig/samples`` channel, encoded as ROS 2 CDR so that
Foxglove decodes it natively (schema ``rigctl_msgs/msg/Sample``, encoding ``ros2msg``). Fields
are ordered so that CDR needs no padding: the 4-byte encapsulation header is followed by the
int64, the float64s, then the uint32 and uint8s, each at its natural alignment. A block of
samples is therefore a numpy structured array whose bytes *are* the CDR payloads, which makes
writing and reading vectorised.

A sensor that is missing or has dropped out reads NaN: never a made-up value.

Field names are lower case without units, as ROS 2 message definitions require; the unit of each
field is in ``SAMPLE_UNITS``, in the schema text's comments and in the channel metadata.
"""

from __future__ import annotations

import numpy as np

#: (field, numpy type, unit, description); the order is the wire order
SAMPLE_FIELDS: tuple[tuple[str, str, str, str], ...] = (
    ("daq_time_ns", "<i8", "ns", "DAQ clock time of the sample"),
    ("displacement", "<f8", "m", "LVDT strut displacement, + compression"),
    ("force", "<f8", "N", "load-cell force, + when the strut pushes back in compression"),
    ("p_strut", "<f8", "Pa", "strut (piston-side) oil pressure, gauge"),
    ("p_acc1_oil", "<f8", "Pa", "accumulator 1 (0.16 l) oil-side pressure, gauge"),
    ("p_acc1_gas", "<f8", "Pa", "accumulator 1 gas-side pressure, gauge"),
    ("p_acc2_oil", "<f8", "Pa", "accumulator 2 (0.04 l) oil-side pressure, gauge"),
    ("p_acc2_gas", "<f8", "Pa", "accumulator 2 gas-side pressure, gauge"),
    ("setpoint", "<f8", "m", "actuator displacement setpoint, + compression"),
    ("cvv_current", "<f8", "A", "CVV current being driven"),
    ("seq", "<u4", "", "sample sequence counter (wraps at 2**32)"),
    ("valve1", "u1", "", "SV10 valve 1 command (1 = energised)"),
    ("valve2", "u1", "", "SV10 valve 2 command (1 = energised)"),
    ("flags", "u1", "", "bit 0 sensor dropout, bit 1 stuck sensor, bit 2 limit, bit 3 fault"),
)

SAMPLE_DTYPE = np.dtype([(name, kind) for name, kind, _, _ in SAMPLE_FIELDS])
SAMPLE_UNITS: dict[str, str] = {name: unit for name, _, unit, _ in SAMPLE_FIELDS}

#: pressure channels, in the order of the five transducers of the thesis' set-up 2
PRESSURE_FIELDS: tuple[str, ...] = (
    "p_strut",
    "p_acc1_oil",
    "p_acc1_gas",
    "p_acc2_oil",
    "p_acc2_gas",
)

FLAG_DROPOUT = 1 << 0
FLAG_STUCK = 1 << 1
FLAG_LIMIT = 1 << 2
FLAG_FAULT = 1 << 3

#: CDR encapsulation header for little-endian plain CDR (ROS 2 default)
CDR_HEADER = b"\x00\x01\x00\x00"

_ROS2_TYPES = {"<i8": "int64", "<f8": "float64", "<u4": "uint32", "u1": "uint8"}

SAMPLE_SCHEMA_NAME = "rigctl_msgs/msg/Sample"
SAMPLE_SCHEMA_TEXT = "\n".join(
    f"{_ROS2_TYPES[kind]} {name}  # [{unit}] {desc}"
    if unit
    else f"{_ROS2_TYPES[kind]} {name}  # {desc}"
    for name, kind, unit, desc in SAMPLE_FIELDS
)

SAMPLES_TOPIC = "/rig/samples"


def empty_samples(n: int) -> np.ndarray:
    """A block of ``n`` samples with every sensor reading NaN and every flag clear."""
    block = np.zeros(n, dtype=SAMPLE_DTYPE)
    for name, kind, _, _ in SAMPLE_FIELDS:
        if kind == "<f8":
            block[name] = np.nan
    return block


# --- the other channels of a run file ------------------------------------------------------------
#
# Segments, events and commands are few (a handful per second at most), so they are JSON
# messages with a JSON Schema: Foxglove decodes them without a plug-in and a person can read them.
# Every record carries ``daq_time_ns`` (the DAQ time it refers to; the message's log time is
# that DAQ time on the file's time base, below). Keys that carry a physical quantity end in their
# unit (``velocity_m_s``).

SEGMENTS_TOPIC = "/rig/segments"
EVENTS_TOPIC = "/rig/events"
COMMANDS_TOPIC = "/rig/commands"
FRAMES_TOPIC = "/can/frames"
#: slow test conditions that are not sample fields (oil temperature of an imported run)
CONDITIONS_TOPIC = "/rig/conditions"

#: a segment record marks the start or the end of one plan segment; the reader joins the two
#: markers of an index into one row. (field, JSON type, unit, description)
SEGMENT_FIELDS: tuple[tuple[str, str, str, str], ...] = (
    ("daq_time_ns", "integer", "ns", "DAQ time of the marker"),
    ("index", "integer", "", "segment index in the plan"),
    ("phase", "string", "", "'start' or 'end' of the segment"),
    ("kind", "string", "", "stroke, hold, dwell, ... (as the plan names it)"),
    ("label", "string", "", "human-readable label from the procedure"),
    ("velocity_m_s", "number", "m/s", "nominal signed velocity, + compression"),
    ("cvv_current_A", "number", "A", "CVV current commanded for the segment"),
    ("valve1", "boolean", "", "accumulator 1 connected (SV10 valve 1 open)"),
    ("valve2", "boolean", "", "accumulator 2 connected (SV10 valve 2 open)"),
    ("target_m", "number", "m", "segment target displacement, + compression"),
    ("stroke_m", "number", "m", "segment stroke length"),
    ("duration_s", "number", "s", "planned duration"),
    ("group", "string", "", "procedure group the segment belongs to"),
    ("repeat", "integer", "", "repeat number within its group"),
)
SEGMENT_PHASES = ("start", "end")

#: an event: a limit, a fault, an abort, a gap, a state change or an operator note
EVENT_FIELDS: tuple[tuple[str, str, str, str], ...] = (
    ("daq_time_ns", "integer", "ns", "DAQ time of the event"),
    ("kind", "string", "", "segment_start, segment_end, limit, fault, gap, state, note, abort"),
    ("message", "string", "", "what happened, in words"),
    ("severity", "string", "", "info, warning or error"),
    ("data", "object", "", "facts of the event (unit-suffixed keys)"),
)

#: a command the host sent to the bench (segment submitted, CVV current, valves, arm, safe state)
COMMAND_FIELDS: tuple[tuple[str, str, str, str], ...] = (
    ("daq_time_ns", "integer", "ns", "DAQ time at which the command was sent"),
    ("kind", "string", "", "submit, cvv, valves, arm, safe_state, ..."),
)

#: a test condition averaged over a window of samples (written only when there is one)
CONDITION_FIELDS: tuple[tuple[str, str, str, str], ...] = (
    ("daq_time_ns", "integer", "ns", "DAQ time of the window's first sample"),
    ("window_s", "number", "s", "length of the averaging window"),
    ("samples", "integer", "", "finite readings averaged"),
    ("temperature_K", "number", "K", "oil temperature, mean over the window"),
)

_JSON_CHANNEL_FIELDS = {
    SEGMENTS_TOPIC: ("rigctl/Segment", "segment start/end marker", SEGMENT_FIELDS),
    EVENTS_TOPIC: ("rigctl/Event", "bench or run event", EVENT_FIELDS),
    COMMANDS_TOPIC: ("rigctl/Command", "command sent to the bench", COMMAND_FIELDS),
    CONDITIONS_TOPIC: ("rigctl/Condition", "test condition over a window", CONDITION_FIELDS),
}


def json_channel_schema(topic: str) -> tuple[str, dict[str, object]]:
    """(schema name, JSON Schema) of one of the JSON channels. Extra keys are allowed: the
    known ones are described so that Foxglove shows their types and units."""
    name, title, fields = _JSON_CHANNEL_FIELDS[topic]
    properties: dict[str, object] = {}
    for field, kind, unit, desc in fields:
        properties[field] = {
            "type": kind,
            "description": f"[{unit}] {desc}" if unit else desc,
        }
    required = ["daq_time_ns"] + (["index", "phase"] if topic == SEGMENTS_TOPIC else [])
    return name, {
        "title": title,
        "type": "object",
        "properties": properties,
        "required": required,
        "additionalProperties": True,
    }


def json_channel_units(topic: str) -> dict[str, str]:
    """field -> unit of the known fields of a JSON channel (for the channel metadata)."""
    return {field: unit for field, _, unit, _ in _JSON_CHANNEL_FIELDS[topic][2] if unit}


# --- raw CAN frames (optional, ``--log-frames``) -------------------------------------------------
#
# One frame per message; publish time = host time of the frame, log time = that host time on the
# DAQ clock, on the file's time base. CDR layout after the
# 4-byte header: uint32 arbitration_id @0, bool is_fd @4, bool is_rx @5, 2 bytes padding,
# uint32 data length @8, data bytes @12.

FRAME_SCHEMA_NAME = "rigctl_msgs/msg/CanFrame"
FRAME_SCHEMA_TEXT = "\n".join(
    (
        "uint32 arbitration_id  # CAN identifier (11- or 29-bit)",
        "bool is_fd  # CAN FD frame",
        "bool is_rx  # true: received from the bench; false: sent by the host",
        "uint8[] data  # frame payload (0-64 bytes)",
    )
)


# --- the time base: what a message's log time is ------------------------------------------------
#
# File layout 2 (this one): every message's ``log_time`` is its DAQ time plus one integer offset
# for the whole file, ``log_time = daq_time_ns + offset_ns``, so that log times are UTC (MCAP
# tools and Foxglove place the run on its date) while every DAQ interval stays exact; every
# message is written in log-time order (``mcap doctor --strict-message-order`` is clean). The
# offset is in the ``time_base`` metadata record, written before the first chunk. The DAQ time
# itself stays in every sample (``daq_time_ns``) and every JSON record.
#
# File layout 1 (rigctl files written before the ``time_base`` record existed): ``log_time`` is
# the DAQ time itself (the run starts near 1970-01-01), and records may come after the chunk of
# samples they belong to. Such a file has no ``time_base`` record; the reader reads it with an
# offset of 0.

TIME_BASE_METADATA = "time_base"
TIME_BASE_LAYOUT = "2"
#: the values of the record's ``log_time``: UTC on the wall clock, or the DAQ time itself
TIME_BASE_KINDS = ("utc", "daq")


def time_base_offset_ns(metadata: dict[str, dict[str, str]]) -> int:
    """``log_time - DAQ time`` [ns] of a run file, from its ``time_base`` metadata record; 0
    for a file of layout 1 (no such record: log time is DAQ time). ``ValueError`` for a record
    that does not say it."""
    record = metadata.get(TIME_BASE_METADATA)
    if record is None:
        return 0
    text = record.get("offset_ns", "")
    try:
        offset = int(text)
    except ValueError:
        raise ValueError(
            f"metadata {TIME_BASE_METADATA}.offset_ns is {text!r}, not an integer [ns]"
        ) from None
    if record.get("log_time", "") not in TIME_BASE_KINDS:
        raise ValueError(
            f"metadata {TIME_BASE_METADATA}.log_time is {record.get('log_time')!r}, "
            f"not one of {', '.join(TIME_BASE_KINDS)}"
        )
    return offset


def utc_text(ns: int) -> str:
    """ISO 8601 UTC with nanoseconds: ``2026-12-16T19:00:22.123456789Z``."""
    import datetime as _dt

    seconds, rest = divmod(int(ns), 1_000_000_000)
    moment = _dt.datetime.fromtimestamp(seconds, _dt.UTC)
    return f"{moment:%Y-%m-%dT%H:%M:%S}.{rest:09d}Z"

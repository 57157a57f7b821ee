"""The bench protocol: frames ⇄ values, with cantools and the shipped DBC. Knows nothing of a bus.

Everything here is pure: the backend and the node hand it bytes and get values back, so the
protocol is tested without python-can. The layout and its reasons are in ``_layout``; the
DBC file (``rigctl/data/rig.dbc``) is what is loaded here.

Physical values are SI (m, N, Pa, A, s); raw integers are computed here with ``numpy.rint``
(round half to even) from the DBC's scale and offset and clipped to the signal's raw range, then
packed by cantools. A value a signal cannot represent is clipped, never wrapped; NaN becomes the
signal's ``not_available`` code, and that code decodes to NaN.

Integrity: every message with a ``Crc`` byte (always its last byte) carries
CRC-8/SAE-J1850 over the frame id and the payload; a sample packet of five classic frames
carries one CRC over all of them. A frame or packet whose CRC does not match is discarded and
counted (``CorruptFrame``).
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from fractions import Fraction
from functools import cache
from importlib import resources
from typing import Any

import numpy as np

from rigctl.errors import RigError
from rigctl.recording.schema import SAMPLE_DTYPE, empty_samples
from rigctl.rig.base import SegmentAction, TrajectorySegment
from rigctl.rig.can import _layout as L

DBC_NAME = "rig.dbc"
PROTOCOL_VERSION = L.PROTOCOL_VERSION

# re-exported names of the layout other modules need
CLASSIC_SAMPLE_IDS = L.CLASSIC_SAMPLE_IDS
FD_SAMPLE_ID = L.FD_SAMPLE_ID
CONTROL_COMMANDS = L.CONTROL_COMMANDS
ACK_RESULTS = L.ACK_RESULTS
NODE_STATES = L.NODE_STATES
FAULT_CODES = L.FAULT_CODES
EVENT_KINDS = L.EVENT_KINDS
SEVERITIES = L.SEVERITIES
LIMIT_BITS = L.LIMIT_BITS
NO_SEGMENT = L.NO_SEGMENT

#: frame id -> message name, for the ids a receiver dispatches on
ID_CONTROL = 0x010
ID_HEARTBEAT = 0x011
ID_SEGMENT_HEAD = 0x020
ID_SEGMENT_TAIL = 0x021
ID_SEGMENT_ACTION = 0x022
ID_OUTPUTS = 0x023
ID_ACK = 0x080
ID_STATUS = 0x081
ID_SEGMENT_EVENT = 0x082
ID_NODE_EVENT = 0x083
ID_DAQ_INFO = 0x084
ID_DAQ_CLOCK = 0x085

#: the channels of a sample as (signal prefix, SAMPLE_DTYPE field)
_FLOAT_CHANNELS: tuple[tuple[str, str], ...] = (
    ("Displacement", "displacement"),
    ("Force", "force"),
    ("Setpoint", "setpoint"),
    ("CvvCurrent", "cvv_current"),
    *((sig, fld) for sig, fld, _ in L.PRESSURE_SIGNALS),
)
_INT_CHANNELS: tuple[tuple[str, str], ...] = (
    ("Valve1", "valve1"),
    ("Valve2", "valve2"),
    ("Flags", "flags"),
)

#: the protocol's quantisation step of each float sample field [SI]
QUANTUM: dict[str, float] = {
    "displacement": L.DISPLACEMENT_LSB_M,
    "setpoint": L.DISPLACEMENT_LSB_M,
    "force": L.FORCE_LSB_N,
    "cvv_current": L.CVV_LSB_A,
} | {fld: L.PRESSURE_LSB_PA for _, fld, _ in L.PRESSURE_SIGNALS}


class CorruptFrame(ValueError):
    """A frame or packet failed its CRC or does not decode; it is discarded and counted."""


# --- CRC ---------------------------------------------------------------------------------

_CRC8_POLY = 0x1D  # SAE J1850


def _crc8_table() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = ((crc << 1) ^ _CRC8_POLY) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        table.append(crc)
    return tuple(table)


_CRC8_TABLE = _crc8_table()


def crc8(data: bytes | Iterable[int], init: int = 0xFF) -> int:
    """CRC-8/SAE-J1850 (poly 0x1D, init 0xFF, xorout 0xFF; check("123456789") = 0x4B)."""
    crc = init
    for b in data:
        crc = _CRC8_TABLE[crc ^ b]
    return crc ^ 0xFF


def frame_crc(frame_id: int, payload: bytes) -> int:
    """The CRC of one frame: over its id (2 bytes, little endian) and ``payload`` (the frame's
    bytes without the CRC byte)."""
    return crc8(frame_id.to_bytes(2, "little") + payload)


# --- the database --------------------------------------------------------------------------


def dbc_text() -> str:
    """The shipped DBC file's text."""
    return resources.files("rigctl.data").joinpath(DBC_NAME).read_text(encoding="utf-8")


@cache
def database() -> Any:
    """The protocol as a cantools database (loaded once)."""
    import cantools  # here: cantools imports python-can (a second), `rigctl rig dbc` needs neither

    return cantools.database.load_string(dbc_text(), "dbc", strict=True)


@dataclass(frozen=True)
class _SigInfo:
    scale: float
    offset: float
    lo: int
    hi: int
    na: int | None


class Codec:
    """One message of the DBC: physical values (SI) ⇄ bytes, CRC set and checked."""

    def __init__(self, message: Any) -> None:
        self.message = message
        self.frame_id: int = message.frame_id
        self.name: str = message.name
        self.length: int = message.length
        self.has_crc = any(s.name == "Crc" for s in message.signals)
        self.info: dict[str, _SigInfo] = {}
        for s in message.signals:
            if s.is_signed:
                lo, hi = -(1 << (s.length - 1)), (1 << (s.length - 1)) - 1
            else:
                lo, hi = 0, (1 << s.length) - 1
            na = next((k for k, v in (s.choices or {}).items() if str(v) == "not_available"), None)
            if na is not None and na == hi:
                hi -= 1
            self.info[s.name] = _SigInfo(float(s.scale), float(s.offset), lo, hi, na)

    def to_raw(self, name: str, value: float) -> int:
        i = self.info[name]
        if value != value:  # NaN
            if i.na is None:
                raise ValueError(f"{self.name}.{name} has no not-available code")
            return i.na
        raw = int(np.rint((value - i.offset) / i.scale))
        return min(max(raw, i.lo), i.hi)

    def to_phys(self, name: str, raw: int) -> float:
        i = self.info[name]
        if i.na is not None and raw == i.na:
            return float("nan")
        return raw * i.scale + i.offset

    def encode_raw(self, raw: dict[str, int]) -> bytes:
        """Pack raw integers (signals not given are 0); the CRC byte is computed here."""
        values = {name: 0 for name in self.info} | raw
        data = bytearray(self.message.encode(values, scaling=False, strict=False, padding=False))
        if self.has_crc:
            data[-1] = frame_crc(self.frame_id, bytes(data[:-1]))
        return bytes(data)

    def encode(self, values: dict[str, float]) -> bytes:
        """Pack physical values (SI)."""
        return self.encode_raw({k: self.to_raw(k, v) for k, v in values.items()})

    def decode_raw(self, data: bytes, *, check_crc: bool = True) -> dict[str, int]:
        if len(data) != self.length:
            raise CorruptFrame(f"{self.name}: {len(data)} bytes, expected {self.length}")
        if check_crc and self.has_crc and data[-1] != frame_crc(self.frame_id, data[:-1]):
            raise CorruptFrame(f"{self.name}: CRC mismatch")
        out: dict[str, int] = self.message.decode(data, scaling=False, decode_choices=False)
        return out

    def decode(self, data: bytes) -> dict[str, float]:
        return {k: self.to_phys(k, v) for k, v in self.decode_raw(data).items()}


@cache
def codecs() -> dict[int, Codec]:
    """frame id -> codec, for every message of the DBC."""
    return {m.frame_id: Codec(m) for m in database().messages}


def codec(frame_id: int) -> Codec:
    return codecs()[frame_id]


# --- sample packets ------------------------------------------------------------------------


def samples_per_packet(fd: bool) -> int:
    return L.FD_SAMPLES_PER_PACKET if fd else L.CLASSIC_SAMPLES_PER_PACKET


def seq_bits(fd: bool) -> int:
    return L.FD_SEQ_BITS if fd else L.CLASSIC_SEQ_BITS


def _raw_block(samples: np.ndarray) -> dict[str, np.ndarray]:
    """Raw integer arrays of every channel of a block, vectorised (same rules as ``to_raw``)."""
    ref = codec(FD_SAMPLE_ID)
    out: dict[str, np.ndarray] = {}
    for sig, fld in _FLOAT_CHANNELS:
        i = ref.info[f"{sig}_0"]
        x = samples[fld].astype(float)
        nan = np.isnan(x)
        raw = np.rint((np.where(nan, 0.0, x) - i.offset) / i.scale)
        raw = np.clip(raw, i.lo, i.hi).astype(np.int64)
        if i.na is not None:
            raw[nan] = i.na
        out[sig] = raw
    for sig, fld in _INT_CHANNELS:
        i = ref.info[f"{sig}_0"]
        out[sig] = np.clip(samples[fld].astype(np.int64), i.lo, i.hi)
    return out


def encode_samples(samples: np.ndarray, *, fd: bool) -> list[list[tuple[int, bytes]]]:
    """Sample packets for a block of consecutive samples (``seq`` increasing by one), as a list of
    packets, each a list of (frame id, payload). The last packet may be short."""
    n = len(samples)
    per = samples_per_packet(fd)
    raw = _raw_block(samples)
    seq = samples["seq"].astype(np.int64)
    mask = (1 << seq_bits(fd)) - 1
    packets: list[list[tuple[int, bytes]]] = []
    for first in range(0, n, per):
        count = min(per, n - first)
        values: dict[str, int] = {}
        for slot in range(per):
            k = first + slot
            for sig in raw:
                if slot < count:
                    values[f"{sig}_{slot}"] = int(raw[sig][k])
                else:  # unused slot: not-available codes, zeros elsewhere
                    values[f"{sig}_{slot}"] = codec(FD_SAMPLE_ID).info[f"{sig}_0"].na or 0
        values["SeqLow"] = int(seq[first]) & mask
        if fd:
            values["Count"] = count
            packets.append([(FD_SAMPLE_ID, codec(FD_SAMPLE_ID).encode_raw(values))])
        else:
            values["Pair"] = 1 if count == 2 else 0
            packets.append(_classic_packet(values))
    return packets


def _classic_packet(values: dict[str, int]) -> list[tuple[int, bytes]]:
    frames = []
    for fid in CLASSIC_SAMPLE_IDS:
        c = codec(fid)
        frames.append((fid, c.encode_raw({k: values[k] for k in c.info if k in values})))
    fid, last = frames[-1]
    body = b"".join(d for _, d in frames[:-1]) + last[:-1]
    frames[-1] = (fid, last[:-1] + bytes([frame_crc(CLASSIC_SAMPLE_IDS[0], body)]))
    return frames


@dataclass
class SamplePacket:
    """Decoded samples of one packet: ``seq`` holds only the low ``seq_bits`` of the first
    sample's sequence number plus the slot index (the receiver unwraps it);
    ``daq_time_ns`` is not set."""

    seq_low: int
    samples: np.ndarray
    #: host time of the packet's last frame [ns]
    host_time_ns: int


def _decode_slots(c: Codec, raw: dict[str, int], count: int) -> np.ndarray:
    block = empty_samples(count)
    for slot in range(count):
        for sig, fld in _FLOAT_CHANNELS:
            block[fld][slot] = c.to_phys(f"{sig}_0", raw[f"{sig}_{slot}"])
        for sig, fld in _INT_CHANNELS:
            block[fld][slot] = raw[f"{sig}_{slot}"]
    return block


@dataclass
class PacketStats:
    packets: int = 0
    #: frames discarded because their packet was incomplete or out of order
    orphan_frames: int = 0
    #: packets (or FD frames) discarded for a CRC mismatch or undecodable content
    corrupt_packets: int = 0
    #: classic packets with one frame missing whose other sample was kept (see below)
    partial_packets: int = 0


#: which of the five classic frames (0 = 0x100 ... 4 = 0x104) hold a part of each sample slot:
#: slot 0 has its pressures 1-3 and the sequence number in 0x100, its motion in 0x101, its
#: pressures 4-5 in 0x102 and its flags in 0x104; slot 1 the sequence number in 0x100,
#: pressures 1-2 in 0x102, its motion in 0x103 and the rest in 0x104
CLASSIC_SLOT_FRAMES: tuple[frozenset[int], ...] = (frozenset({0, 1, 2, 4}), frozenset({0, 2, 3, 4}))


class SampleAssembler:
    """Reassembles sample packets from frames (classic: five frames sent in id order; FD: one
    frame). Nothing is repaired, nothing is invented.

    A complete classic packet is checked against its CRC-8. A lost frame costs only the samples
    it carries a part of: 0x101 (motion of slot 0) and 0x103 (motion of slot 1) each carry one
    sample, so when one of them is missing the other sample of the packet, all of whose frames
    arrived, is kept; the packet's CRC-8 cannot be checked then, and each of those frames rests
    on the CAN controller's own CRC-15 (``partial_packets`` counts them). A lost 0x100, 0x102 or
    0x104 carries a part of both samples and costs both. A frame out of its place, or a CRC
    mismatch, discards the packet."""

    def __init__(self) -> None:
        self.stats = PacketStats()
        self._frames: dict[int, bytes] = {}
        self._fd = codec(FD_SAMPLE_ID)
        # a merged view of the five classic codecs under the FD signal names
        self._classic = [codec(fid) for fid in CLASSIC_SAMPLE_IDS]

    def feed(self, frame_id: int, data: bytes, host_time_ns: int) -> SamplePacket | None:
        if frame_id == FD_SAMPLE_ID:
            try:
                raw = self._fd.decode_raw(data)
            except CorruptFrame:
                self.stats.corrupt_packets += 1
                return None
            count = raw["Count"]
            if not 1 <= count <= L.FD_SAMPLES_PER_PACKET:
                self.stats.corrupt_packets += 1
                return None
            self.stats.packets += 1
            return SamplePacket(raw["SeqLow"], _decode_slots(self._fd, raw, count), host_time_ns)
        k = frame_id - CLASSIC_SAMPLE_IDS[0]
        out: SamplePacket | None = None
        if k == 0 or (self._frames and k <= max(self._frames)):
            # a new packet begins: what is left of the previous one is as complete as it gets
            out = self._partial(host_time_ns)
        self._frames[k] = data
        if len(self._frames) == len(CLASSIC_SAMPLE_IDS):
            return self._complete(host_time_ns)
        if k == len(CLASSIC_SAMPLE_IDS) - 1:  # the packet's last frame: it cannot grow
            return self._partial(host_time_ns) or out
        return out

    def _complete(self, host_time_ns: int) -> SamplePacket | None:
        frames = [self._frames[k] for k in range(len(CLASSIC_SAMPLE_IDS))]
        self._frames = {}
        if any(len(f) != 8 for f in frames):
            self.stats.corrupt_packets += 1
            return None
        body = b"".join(frames)
        if body[-1] != frame_crc(CLASSIC_SAMPLE_IDS[0], body[:-1]):
            self.stats.corrupt_packets += 1
            return None
        merged = self._merge(frames)
        count = 2 if merged["Pair"] else 1
        self.stats.packets += 1
        return SamplePacket(merged["SeqLow"], _decode_slots(self._fd, merged, count), host_time_ns)

    def _partial(self, host_time_ns: int) -> SamplePacket | None:
        """The samples of an incomplete packet whose every frame arrived, else None."""
        got, self._frames = self._frames, {}
        if not got:
            return None
        if any(len(f) != 8 for f in got.values()):
            self.stats.corrupt_packets += 1
            return None
        frames = [got.get(k, bytes(8)) for k in range(len(CLASSIC_SAMPLE_IDS))]
        merged = self._merge(frames)
        count = 2 if merged["Pair"] else 1
        have = frozenset(got)
        slots = [s for s in range(count) if CLASSIC_SLOT_FRAMES[s] <= have]
        self.stats.orphan_frames += sum(
            1 for k in got if not any(k in CLASSIC_SLOT_FRAMES[s] for s in slots)
        )
        if len(slots) != 1:  # none whole (or a "packet" of one frame gone missing)
            if slots:  # both slots whole yet frames missing: not a packet we sent
                self.stats.orphan_frames += len(got)
            return None
        slot = slots[0]
        self.stats.partial_packets += 1
        one = _decode_slots(self._fd, merged, count)[slot : slot + 1].copy()
        mask = (1 << L.CLASSIC_SEQ_BITS) - 1
        return SamplePacket((merged["SeqLow"] + slot) & mask, one, host_time_ns)

    def _merge(self, frames: list[bytes]) -> dict[str, int]:
        merged: dict[str, int] = {}
        for c, f in zip(self._classic, frames, strict=True):
            merged |= c.decode_raw(f, check_crc=False)
        return merged


def unwrap(low: int, bits: int, reference: int) -> int:
    """The integer nearest to ``reference`` whose low ``bits`` bits are ``low``."""
    span = 1 << bits
    base = reference - (reference % span) + low
    if base - reference > span // 2:
        base -= span
    elif reference - base > span // 2:
        base += span
    return base


# --- commands ------------------------------------------------------------------------------


def _valve_bits(v1: bool, v2: bool) -> dict[str, int]:
    return {"Valve1": int(bool(v1)), "Valve2": int(bool(v2))}


def encode_control(command: str, counter: int) -> tuple[int, bytes]:
    code = {v: k for k, v in CONTROL_COMMANDS.items()}[command]
    return ID_CONTROL, codec(ID_CONTROL).encode_raw({"Counter": counter & 0xFF, "Command": code})


def encode_heartbeat(counter: int, ack_seq: int) -> tuple[int, bytes]:
    return ID_HEARTBEAT, codec(ID_HEARTBEAT).encode_raw(
        {"Counter": counter & 0xFF, "AckSeq": ack_seq & 0xFFFFFFFF}
    )


def encode_outputs(counter: int, cvv_current_A: float, valve1: bool, valve2: bool) -> bytes:
    c = codec(ID_OUTPUTS)
    return c.encode_raw(
        {"Counter": counter & 0xFF, "CvvCurrent": c.to_raw("CvvCurrent", cvv_current_A)}
        | _valve_bits(valve1, valve2)
    )


#: most actions one segment can carry (ActionCount is 4 bits, 15 = reserved)
MAX_ACTIONS = 14


def check_segment(segment: TrajectorySegment) -> None:
    """Refuse (``RigError``) a segment the protocol cannot carry exactly enough."""
    if segment.is_sine:
        # the segment frames carry a trapezoidal move (target, velocity and acceleration
        # limits); a gateway told those would drive a trapezoid, not the sine asked for
        raise RigError(
            "the CAN protocol has no frame for sine motion: sine steps run on the simulated "
            "bench only",
            field=f"segment {segment.index}",
            value=f"sine {segment.sine_amplitude_m * 1e3:g} mm at {segment.sine_frequency_hz:g} Hz",
            hint="run this procedure with --backend sim",
        )
    head, tail = codec(ID_SEGMENT_HEAD), codec(ID_SEGMENT_TAIL)
    checks = (
        ("index", segment.index, 0, 0xFFFE, head, "Index"),
        ("target_m", segment.target_m, None, None, head, "Target"),
        ("velocity_m_s", segment.velocity_m_s, None, None, head, "VelocityLimit"),
        ("accel_m_s2", segment.accel_m_s2, None, None, tail, "AccelLimit"),
        ("dwell_s", segment.dwell_s, None, None, tail, "Dwell"),
        ("cvv_current_A", segment.cvv_current_A, None, None, tail, "CvvCurrent"),
    )
    for fld, value, lo, hi, c, sig in checks:
        i = c.info[sig]
        mn = lo if lo is not None else i.lo * i.scale + i.offset
        mx = hi if hi is not None else i.hi * i.scale + i.offset
        if not (mn <= value <= mx) or value != value:
            raise RigError(
                "segment value outside what the CAN protocol carries",
                field=f"segment {segment.index}: {fld}",
                value=value,
                allowed=f"{mn:g} .. {mx:g}",
            )
    if len(segment.actions) > MAX_ACTIONS:
        raise RigError(
            "too many valve/CVV actions in one segment for the CAN protocol",
            field=f"segment {segment.index}: actions",
            value=len(segment.actions),
            allowed=f"at most {MAX_ACTIONS}",
        )


def encode_segment(segment: TrajectorySegment) -> list[tuple[int, bytes]]:
    """The frames of one segment: head, tail, then one frame per action."""
    check_segment(segment)
    head, tail, act = codec(ID_SEGMENT_HEAD), codec(ID_SEGMENT_TAIL), codec(ID_SEGMENT_ACTION)
    frames = [
        (
            ID_SEGMENT_HEAD,
            head.encode_raw(
                {
                    "Index": segment.index,
                    "Target": head.to_raw("Target", segment.target_m),
                    "VelocityLimit": head.to_raw("VelocityLimit", segment.velocity_m_s),
                    "ActionCount": len(segment.actions),
                }
            ),
        ),
        (
            ID_SEGMENT_TAIL,
            tail.encode_raw(
                {
                    "IndexLow": segment.index & 0xFF,
                    "AccelLimit": tail.to_raw("AccelLimit", segment.accel_m_s2),
                    "Dwell": tail.to_raw("Dwell", segment.dwell_s),
                    "CvvCurrent": tail.to_raw("CvvCurrent", segment.cvv_current_A),
                }
                | _valve_bits(segment.valve1, segment.valve2)
            ),
        ),
    ]
    for n, a in enumerate(segment.actions):
        frames.append(
            (
                ID_SEGMENT_ACTION,
                act.encode_raw(
                    {
                        "IndexLow": segment.index & 0xFF,
                        "ActionNo": n,
                        "AtPosition": act.to_raw("AtPosition", a.at_position_m),
                        "CvvCurrent": act.to_raw("CvvCurrent", a.cvv_current_A),
                    }
                    | _valve_bits(a.valve1, a.valve2)
                ),
            )
        )
    return frames


def quantise_segment(segment: TrajectorySegment) -> TrajectorySegment:
    """The segment exactly as the node will execute it (encoded and decoded)."""
    asm = SegmentAssembler()
    out = None
    for fid, data in encode_segment(segment):
        out = asm.feed(fid, data)
    assert out is not None
    return out


class SegmentError(ValueError):
    """A segment's frames are corrupt, out of order or incomplete; ``result`` is the Ack code."""

    def __init__(self, message: str, result: int, index: int) -> None:
        super().__init__(message)
        self.result = result
        self.index = index


class SegmentAssembler:
    """Node side: builds a ``TrajectorySegment`` from its head, tail and action frames."""

    def __init__(self) -> None:
        self._head: dict[str, int] | None = None
        self._tail: dict[str, int] | None = None
        self._actions: list[SegmentAction] = []

    def feed(self, frame_id: int, data: bytes) -> TrajectorySegment | None:
        """The completed segment, or None while parts are missing; ``SegmentError`` for a
        corrupt or stray frame."""
        c = codec(frame_id)
        try:
            raw = c.decode_raw(data)
        except CorruptFrame as exc:
            index = self._head["Index"] if self._head else NO_SEGMENT
            self._head = None
            raise SegmentError(str(exc), 1, index) from None
        if frame_id == ID_SEGMENT_HEAD:
            self._head, self._tail, self._actions = raw, None, []
            return None
        head = self._head
        if head is None or (raw["IndexLow"] != head["Index"] & 0xFF):
            self._head = None
            raise SegmentError("segment frame without its head", 5, NO_SEGMENT)
        if frame_id == ID_SEGMENT_TAIL:
            self._tail = raw
        elif frame_id == ID_SEGMENT_ACTION:
            if self._tail is None or raw["ActionNo"] != len(self._actions):
                self._head = None
                raise SegmentError("segment action out of order", 5, head["Index"])
            self._actions.append(
                SegmentAction(
                    at_position_m=c.to_phys("AtPosition", raw["AtPosition"]),
                    cvv_current_A=c.to_phys("CvvCurrent", raw["CvvCurrent"]),
                    valve1=bool(raw["Valve1"]),
                    valve2=bool(raw["Valve2"]),
                )
            )
        if self._tail is None or len(self._actions) < head["ActionCount"]:
            return None
        h, t = codec(ID_SEGMENT_HEAD), codec(ID_SEGMENT_TAIL)
        tail = self._tail
        seg = TrajectorySegment(
            index=head["Index"],
            target_m=h.to_phys("Target", head["Target"]),
            velocity_m_s=h.to_phys("VelocityLimit", head["VelocityLimit"]),
            accel_m_s2=t.to_phys("AccelLimit", tail["AccelLimit"]),
            dwell_s=t.to_phys("Dwell", tail["Dwell"]),
            cvv_current_A=t.to_phys("CvvCurrent", tail["CvvCurrent"]),
            valve1=bool(tail["Valve1"]),
            valve2=bool(tail["Valve2"]),
            actions=tuple(self._actions),
        )
        self._head, self._tail, self._actions = None, None, []
        return seg


# --- node messages -------------------------------------------------------------------------


@dataclass(frozen=True)
class Status:
    state: str
    queue_free: int
    fault_code: int
    limit_flags: int
    active_segment: int | None
    counter: int
    heartbeat_age_s: float

    @property
    def fault(self) -> str:
        return FAULT_CODES.get(self.fault_code, f"code {self.fault_code}")


def encode_status(status: Status) -> tuple[int, bytes]:
    code = {v: k for k, v in NODE_STATES.items()}[status.state]
    c = codec(ID_STATUS)
    return ID_STATUS, c.encode_raw(
        {
            "State": code,
            "QueueFree": min(status.queue_free, 15),
            "FaultCode": status.fault_code,
            "LimitFlags": status.limit_flags,
            "ActiveSegment": NO_SEGMENT if status.active_segment is None else status.active_segment,
            "Counter": status.counter & 0xFF,
            "HeartbeatAge": c.to_raw("HeartbeatAge", min(status.heartbeat_age_s, 1.0)),
        }
    )


def decode_status(data: bytes) -> Status:
    c = codec(ID_STATUS)
    raw = c.decode_raw(data)
    return Status(
        state=NODE_STATES.get(raw["State"], f"state {raw['State']}"),
        queue_free=raw["QueueFree"],
        fault_code=raw["FaultCode"],
        limit_flags=raw["LimitFlags"],
        active_segment=None if raw["ActiveSegment"] == NO_SEGMENT else raw["ActiveSegment"],
        counter=raw["Counter"],
        heartbeat_age_s=c.to_phys("HeartbeatAge", raw["HeartbeatAge"]),
    )


def encode_ack(acked_id: int, result: str, ref: int) -> tuple[int, bytes]:
    code = {v: k for k, v in ACK_RESULTS.items()}[result]
    return ID_ACK, codec(ID_ACK).encode_raw(
        {"AckedId": acked_id, "Result": code, "Ref": ref & 0xFFFF}
    )


def encode_segment_event(
    kind: str, index: int, seq: int, completed: bool = True
) -> tuple[int, bytes]:
    code = {v: k for k, v in L.SEGMENT_EVENT_KINDS.items()}[kind]
    return ID_SEGMENT_EVENT, codec(ID_SEGMENT_EVENT).encode_raw(
        {"Kind": code, "Completed": int(completed), "Index": index & 0xFFFF,
         "Seq": seq & 0xFFFFFFFF}
    )  # fmt: skip


#: NodeEvent Code for a state event: CVV/valves changed by a segment action
STATE_ACTION = 15


def encode_node_event(
    kind: str, severity: str, code: int, seq: int, arg: int = 0
) -> tuple[int, bytes]:
    return ID_NODE_EVENT, codec(ID_NODE_EVENT).encode_raw(
        {
            "Kind": {v: k for k, v in EVENT_KINDS.items()}[kind],
            "Severity": {v: k for k, v in SEVERITIES.items()}[severity],
            "Code": code & 0xFF,
            "Seq": seq & 0xFFFFFFFF,
            "Arg": arg & 0xFF,
        }
    )


@dataclass(frozen=True)
class DaqClockLaw:
    """daq_time_ns(seq) = epoch_ns + floor(seq * period_num / period_den), exactly."""

    epoch_ns: int
    period_num: int
    period_den: int

    @classmethod
    def for_rate(cls, rate_hz: float, epoch_ns: int = 0) -> DaqClockLaw:
        """The law of a DAQ timer at ``rate_hz`` (the period as an exact fraction of ns)."""
        period = Fraction(1_000_000_000) / Fraction(rate_hz).limit_denominator(1000)
        return cls(epoch_ns, period.numerator, period.denominator)

    def time_ns(self, seq: int) -> int:
        return self.epoch_ns + (seq * self.period_num) // self.period_den

    def times_ns(self, seq: np.ndarray) -> np.ndarray:
        s = np.asarray(seq, dtype=np.int64)
        return self.epoch_ns + (s * self.period_num) // self.period_den

    def seq_at(self, t_ns: int) -> int:
        """The first sample at or after DAQ time ``t_ns``."""
        k = -((-(t_ns - self.epoch_ns) * self.period_den) // self.period_num)
        return max(int(k), 0)


def encode_daq_info(law: DaqClockLaw) -> tuple[int, bytes]:
    return ID_DAQ_INFO, codec(ID_DAQ_INFO).encode_raw(
        {"PeriodNum": law.period_num, "PeriodDen": law.period_den}
    )


def encode_daq_clock(law: DaqClockLaw, fd: bool) -> tuple[int, bytes]:
    return ID_DAQ_CLOCK, codec(ID_DAQ_CLOCK).encode_raw(
        {"EpochNs": law.epoch_ns, "ProtocolVersion": PROTOCOL_VERSION, "Framing": int(fd)}
    )


def decode(frame_id: int, data: bytes) -> dict[str, int]:
    """Raw values of any non-sample message, CRC checked (``CorruptFrame`` otherwise)."""
    try:
        c = codecs()[frame_id]
    except KeyError:
        raise CorruptFrame(f"unknown frame id 0x{frame_id:03X}") from None
    return c.decode_raw(data)


@dataclass
class _Described:
    name: str
    frame_id: int
    length: int
    fd: bool
    signals: list[tuple[str, str, float, float, float, float]] = field(default_factory=list)


def describe() -> Iterator[_Described]:
    """Every message with (signal, unit, LSB, offset, min, max), for documentation."""
    for m in database().messages:
        d = _Described(m.name, m.frame_id, m.length, bool(m.is_fd))
        for s in m.signals:
            d.signals.append(
                (s.name, s.unit or "", float(s.scale), float(s.offset), s.minimum, s.maximum)
            )
        yield d


__all__ = [
    "QUANTUM",
    "SAMPLE_DTYPE",
    "Codec",
    "CorruptFrame",
    "SampleAssembler",
    "SamplePacket",
    "SegmentAssembler",
    "SegmentError",
    "Status",
    "codec",
    "crc8",
    "database",
    "dbc_text",
    "encode_samples",
    "encode_segment",
    "quantise_segment",
    "unwrap",
]

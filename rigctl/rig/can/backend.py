"""``CanRig``: the bench behind a CAN gateway node, through python-can (any interface).

The host side of the protocol (``rigctl.rig.can.protocol``; the DBC in ``rigctl/data``):

* ``open`` refuses a bus that cannot carry the DAQ rate (``busload.check_bus``), opens
  ``can.Bus(interface=..., channel=..., bitrate=..., fd=...)``, starts a receive thread and the
  heartbeat thread, and waits for the node's status and DAQ clock (``RigError`` if no node
  answers). With ``with_sim_node=True`` a ``node.HostedNode`` (the simulated bench as a node,
  on its own bus handle of the same channel) is opened first and started with the link;
  beyond starting and stopping it the host speaks to it only through the protocol.
* ``arm``, ``submit`` and ``safe_state`` are commands the node acknowledges; ``submit`` refuses
  what the node refuses, with its reason.
* ``poll`` hands over the samples in sequence order (``_receive.PacketOrder``, pure logic). A
  packet that arrives early is held for a short reorder window (``REORDER_HOLD_S``); a sequence
  number that never arrives is a *gap*: a ``gap`` event with the first missing sequence number
  and the count, never an invented or interpolated sample. A packet that arrives after its gap
  was declared is discarded and counted. Packets with a bad CRC are discarded and counted; a
  lost frame costs only the samples it carries a part of (``protocol.SampleAssembler``).
* Time: ``daq_time_ns`` from the node's DAQ clock law (exact); ``host_time_ns`` is when the
  packet's last frame was received (the interface's timestamp). The offset between the two
  clocks and its jitter (``_clock.fit_clock``, pure) are reported in a ``note`` event after
  the safe state, and in ``clock_stats()``.
* Watchdogs: the heartbeat (with a counter and the newest sample consumed, which is also the
  node's flow-control credit) goes out every ``heartbeat_period_s``; if telemetry stops for
  ``watchdog_s`` while the node owes samples, ``poll`` raises ``RigError``. Error frames, bus
  errors and a node that stops answering end the run the same way, with the reason.
* ``log_frames=True``: every frame received and sent is returned in ``TelemetryBlock.frames``.

Nothing here knows whether the node is simulated.
"""

from __future__ import annotations

import contextlib
import threading
import time
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any

import can
import numpy as np

from rigctl.errors import RigError
from rigctl.recording.schema import SAMPLE_DTYPE, empty_samples
from rigctl.rig.base import RawFrame, RigBackend, RigEvent, TelemetryBlock, TrajectorySegment
from rigctl.rig.can import protocol as P
from rigctl.rig.can._clock import fit_clock
from rigctl.rig.can._faults import split_faults
from rigctl.rig.can._receive import Gap, PacketOrder
from rigctl.rig.can.busload import bus_load, check_bus
from rigctl.rig.can.node import OUTPUTS_INDEX, BenchNode, HostedNode, check_interface, open_bus
from rigctl.rig.config import RigConfig

if TYPE_CHECKING:
    from rigctl.rig import BackendOptions

#: how long an early packet waits for the ones before it before they are declared lost [s]
REORDER_HOLD_S = 0.02
#: how long the host waits for the node to answer at open and for an acknowledgement [s]
ANSWER_TIMEOUT_S = 2.0
#: poll returns once this much DAQ time of samples is ready (or at its timeout with what there
#: is): blocks of a few tens of ms, as the simulated bench's, keep the runner's per-block work
#: small against the samples [s]
BATCH_S = 0.025
#: how long safe_state waits for the node's acknowledgement (it never raises) [s]
SAFE_ACK_TIMEOUT_S = 0.5
#: grace for the first samples after arming (the bench may be compiling its model) [s]
START_TIMEOUT_S = 60.0
#: the node may run this much DAQ time ahead of the host's acknowledgement, at least [s]
MIN_WINDOW_S = 0.05
#: an extra heartbeat (a fresh acknowledgement) goes out when the host has consumed this much
#: DAQ time since the last one; a host keeping pace with a real-time bench never needs it [s]
EXTRA_ACK_S = 0.025
#: error frames tolerated before the run is ended (a healthy bus has none)
MAX_ERROR_FRAMES = 0


@dataclass
class LinkStats:
    """What the host counted on the link."""

    frames_rx: int = 0
    frames_tx: int = 0
    packets: int = 0
    samples: int = 0
    lost_samples: int = 0
    gaps: int = 0
    #: packets that arrived after a later one and were put back in order
    reordered_packets: int = 0
    #: packets that arrived after their gap was declared (discarded)
    late_packets: int = 0
    corrupt_packets: int = 0
    orphan_frames: int = 0
    #: classic packets with a frame lost whose other sample was kept
    partial_packets: int = 0
    corrupt_frames: int = 0
    error_frames: int = 0


class CanRig(RigBackend):
    """The bench over CAN (see the module docstring)."""

    name = "can"
    queue_depth = 4
    accepts = frozenset(
        {"interface", "channel", "bitrate", "fd", "with_sim_node", "log_frames", "seed", "faults"}
    )

    def __init__(
        self,
        config: RigConfig,
        *,
        interface: str | None = None,
        channel: str | None = None,
        bitrate: int | None = None,
        fd: bool | None = None,
        data_bitrate: int | None = None,
        with_sim_node: bool = False,
        log_frames: bool = False,
        seed: int | None = None,
        faults: tuple[Any, ...] | list[Any] = (),
        sim_model: Any = None,
    ) -> None:
        super().__init__(config)
        c = config.can
        self.interface = c.interface if interface is None else interface
        check_interface(self.interface)  # a typo is refused before anything opens
        self.channel = c.channel if channel is None else str(channel)
        self.bitrate = c.bitrate if bitrate is None else int(bitrate)
        self.fd = c.fd if fd is None else bool(fd)
        self.data_bitrate = c.data_bitrate if data_bitrate is None else int(data_bitrate)
        self.heartbeat_period_s = c.heartbeat_period_s
        self.watchdog_s = c.watchdog_s
        self.with_sim_node = with_sim_node
        self.log_frames = log_frames
        self.seed = seed
        self.link_faults, self._bench_faults = split_faults(faults)
        if self.link_faults.any_node_fault and not with_sim_node:
            raise RigError(
                "node-side link faults need the simulated node",
                field="--fault",
                hint="add --with-sim-node, or start `rigctl rig serve-sim --fault ...`",
            )
        #: the simulated bench as a node in this process, started and stopped with the link
        self.hosted: HostedNode | None = (
            HostedNode(
                config,
                interface=self.interface,
                channel=self.channel,
                bitrate=self.bitrate,
                fd=self.fd,
                data_bitrate=self.data_bitrate,
                seed=seed,
                bench_faults=tuple(self._bench_faults),
                link_faults=self.link_faults,
                model=sim_model,
            )
            if with_sim_node
            else None
        )
        self.stats = LinkStats()
        self._bus: can.BusABC | None = None
        self._state = "new"  # new | open | armed | safe | closed
        self._lock = threading.Condition()
        self._send_lock = threading.Lock()
        self._hb_lock = threading.Lock()
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._assembler = P.SampleAssembler()
        self._law: P.DaqClockLaw | None = None
        self._framing: int | None = None
        self._status: P.Status | None = None
        self._acks: dict[tuple[int, int], str] = {}
        self._counter = 0
        self._fatal: str | None = None
        self._fatal_raised = False
        # receive side, under _lock
        self._order = PacketOrder(P.seq_bits(self.fd), REORDER_HOLD_S)
        self._ready: list[tuple[np.ndarray, np.ndarray]] = []
        self._events: list[tuple[int | None, RigEvent]] = []  # (seq it waits for, event)
        self._frames: list[RawFrame] = []
        self._last_sample_rx: float | None = None
        self._last_rx: float = 0.0
        self._armed_at: float | None = None
        self._consumed_seq = 0
        self._started = 0
        self._submitted = 0
        #: (DAQ time, host receive time) of each packet's last sample [ns]
        self._clock: list[tuple[int, int]] = []
        self._clock_reported = False
        self._hb_counter = 0
        self._hb_stall_at: float | None = None
        self.last_heartbeat_sent: float | None = None
        #: the newest sample acknowledged in a heartbeat, and when that credit was granted
        self._ack_sent = -1
        self._grant_time = 0.0
        self._rx_tick = time.monotonic()

    @classmethod
    def from_options(cls, config: RigConfig, options: BackendOptions) -> CanRig:
        """``--interface``, ``--channel``, ``--bitrate``, ``--fd`` (each defaulting to the rig
        file's ``[can]``), ``--with-sim-node``, ``--log-frames``, and for the simulated node
        ``--seed`` and ``--fault``."""
        return cls(
            config,
            interface=options.interface,
            channel=options.channel,
            bitrate=options.bitrate,
            fd=options.fd,
            with_sim_node=bool(options.with_sim_node),
            log_frames=bool(options.log_frames),
            seed=options.seed,
            faults=options.faults,
        )

    # --- lifecycle ---------------------------------------------------------------------------

    def open(self) -> None:
        if self._state == "closed":
            raise RigError("the CAN backend was closed; make a new one")
        if self._state != "new":
            return
        check_bus(
            self.config.daq_rate_hz,
            bitrate=self.bitrate,
            fd=self.fd,
            data_bitrate=self.data_bitrate if self.fd else None,
            heartbeat_period_s=self.heartbeat_period_s,
        )
        if self.hosted is not None:
            self.hosted.open()
        self._bus = open_bus(
            self.interface,
            self.channel,
            bitrate=self.bitrate,
            fd=self.fd,
            data_bitrate=self.data_bitrate,
        )
        self._state = "open"
        if self.hosted is not None:
            self.hosted.start()
        for target, name in ((self._rx_loop, "rx"), (self._heartbeat_loop, "heartbeat")):
            t = threading.Thread(target=target, name=f"rigctl-can-{name}", daemon=True)
            t.start()
            self._threads.append(t)
        self._send_control("request_info")
        deadline = time.monotonic() + ANSWER_TIMEOUT_S
        with self._lock:
            while self._law is None or self._status is None:
                left = deadline - time.monotonic()
                if left <= 0 or self._fatal:
                    break
                self._lock.wait(left)
            law, status = self._law, self._status
        if law is None or status is None:
            reason = self._fatal or f"no answer within {ANSWER_TIMEOUT_S:g} s"
            self.close()
            raise RigError(
                f"no bench node on CAN {self.interface}:{self.channel}: {reason}",
                field="--channel",
                value=self.channel,
                hint="is the gateway powered and on this bus (or use --with-sim-node)?",
            )
        if self._framing != int(self.fd):
            self.close()
            raise RigError(
                "the node uses the other sample framing",
                field="--fd",
                value=self.fd,
                allowed="fd" if self._framing else "classic",
            )

    @property
    def node(self) -> BenchNode | None:
        """The in-process node, if this backend hosts one (tests look at what it injected)."""
        return None if self.hosted is None else self.hosted.node

    def close(self) -> None:
        if self._state == "closed":
            return
        self._state = "closed"
        self._stop.set()
        for t in self._threads:
            t.join(timeout=2.0)
        self._threads.clear()
        if self.hosted is not None:
            self.hosted.stop()
        if self._bus is not None:
            self._bus.shutdown()
            self._bus = None

    def info(self) -> dict[str, str]:
        load = bus_load(
            self.config.daq_rate_hz,
            bitrate=self.bitrate,
            fd=self.fd,
            data_bitrate=self.data_bitrate if self.fd else None,
            heartbeat_period_s=self.heartbeat_period_s,
        )
        import cantools

        out = {
            "backend": self.name,
            "interface": self.interface,
            "channel": self.channel,
            "bitrate_bit_s": str(self.bitrate),
            "fd": str(self.fd).lower(),
            "data_bitrate_bit_s": str(self.data_bitrate) if self.fd else "",
            "bus_load_worst_case_pct": f"{100 * load.total:.1f}",
            "protocol_version": str(P.PROTOCOL_VERSION),
            "dbc_sha256": _sha256(P.dbc_text()),
            "heartbeat_period_s": f"{self.heartbeat_period_s:g}",
            "watchdog_s": f"{self.watchdog_s:g}",
            "python_can": can.__version__,
            "cantools": cantools.__version__,
            "with_sim_node": str(self.with_sim_node).lower(),
            "log_frames": str(self.log_frames).lower(),
        }
        if self.hosted is not None:
            out |= self.hosted.info()
        if self.link_faults.heartbeat_stall_at_s is not None:
            out["host_fault"] = f"heartbeat-stall:at_s={self.link_faults.heartbeat_stall_at_s:g}"
        return out

    # --- commands ----------------------------------------------------------------------------

    def _require_open(self) -> None:
        if self._state in ("new", "closed"):
            raise RigError(f"the CAN backend is not open (state {self._state})")

    def arm(self) -> None:
        self._require_open()
        self._raise_fatal()
        if self._state == "armed":
            return
        self._send_control("arm", wait=True)
        with self._lock:
            self._state = "armed"
            self._armed_at = time.monotonic()
            self._last_sample_rx = None
            self._submitted = self._started

    def submit(self, segment: TrajectorySegment) -> None:
        self._require_open()
        self._raise_fatal()
        if self._state != "armed":
            raise RigError("segments can be submitted only to an armed bench", value=self._state)
        if segment.index >= OUTPUTS_INDEX:
            raise RigError(
                "segment index reserved by the CAN protocol",
                field="index",
                value=segment.index,
                allowed=f"0 .. {OUTPUTS_INDEX - 1}",
            )
        with self._lock:
            if self._submitted - self._started >= self.queue_depth:
                raise RigError(
                    "segment queue full",
                    value=self._submitted - self._started + 1,
                    allowed=f"at most {self.queue_depth} queued",
                )
        frames = P.encode_segment(segment)
        key = (P.ID_SEGMENT_HEAD, segment.index & 0xFFFF)
        with self._lock:
            self._acks.pop(key, None)
        for fid, data in frames:
            self._send(fid, data)
        result = self._wait_ack(key, f"segment {segment.index}")
        if result != "ok":
            raise RigError(
                f"the node refused segment {segment.index}: {result.replace('_', ' ')}",
                field="segment",
                value=segment.index,
            )
        with self._lock:
            self._submitted += 1

    def set_outputs(self, cvv_current_A: float, valve1: bool, valve2: bool) -> None:
        """Set CVV current and valves now, while the bench holds between segments."""
        self._require_open()
        self._raise_fatal()
        self._counter = (self._counter + 1) & 0xFF
        key = (P.ID_OUTPUTS, self._counter)
        with self._lock:
            self._acks.pop(key, None)
        self._send(P.ID_OUTPUTS, P.encode_outputs(self._counter, cvv_current_A, valve1, valve2))
        result = self._wait_ack(key, "outputs")
        if result != "ok":
            raise RigError(f"the node refused the outputs command: {result.replace('_', ' ')}")

    def safe_state(self, reason: str) -> None:
        if self._state in ("new", "closed") or self._bus is None:
            return
        if self._state == "open" and self._status is None:
            return
        # the link may be gone: then the node's own watchdog safe-states the bench as soon as
        # the heartbeat stops (at close at the latest)
        acknowledged = False
        with contextlib.suppress(Exception):
            self._counter = (self._counter + 1) & 0xFF
            key = (P.ID_CONTROL, self._counter)
            self._send(*P.encode_control("safe_state", self._counter))
            deadline = time.monotonic() + SAFE_ACK_TIMEOUT_S
            with self._lock:
                while key not in self._acks and time.monotonic() < deadline and not self._fatal:
                    self._lock.wait(deadline - time.monotonic())
                acknowledged = self._acks.pop(key, None) == "ok"
        with self._lock:
            was_armed = self._state == "armed"
            if self._state in ("armed", "open"):
                self._state = "safe"
            if was_armed and not acknowledged:
                self._events.append(
                    (
                        None,
                        RigEvent(
                            "note",
                            self._time_of(self._order.next_seq),
                            f"safe state ({reason}) not acknowledged by the node; its heartbeat "
                            "watchdog puts the bench in its safe state when the host stops",
                            "warning",
                            {"source": "host", "reason": reason},
                        ),
                    )
                )
            self._lock.notify_all()

    def _send_control(self, command: str, *, wait: bool = False) -> None:
        self._counter = (self._counter + 1) & 0xFF
        key = (P.ID_CONTROL, self._counter)
        with self._lock:
            self._acks.pop(key, None)
        self._send(*P.encode_control(command, self._counter))
        if wait:
            result = self._wait_ack(key, command.replace("_", " "))
            if result != "ok":
                raise RigError(f"the node refused {command}: {result.replace('_', ' ')}")

    def _wait_ack(self, key: tuple[int, int], what: str) -> str:
        deadline = time.monotonic() + ANSWER_TIMEOUT_S
        with self._lock:
            while key not in self._acks:
                now = time.monotonic()
                self._check_watchdog(now)  # a node that stalls meanwhile is caught as such
                left = deadline - now
                if self._fatal:
                    break
                if left <= 0:
                    self._set_fatal(
                        f"no acknowledgement of {what} within {ANSWER_TIMEOUT_S:g} s: "
                        "the node stopped answering"
                    )
                    break
                self._lock.wait(min(left, self.watchdog_s / 4))
            if key in self._acks:
                return self._acks.pop(key)
        self._raise_fatal()
        raise AssertionError("unreachable")  # pragma: no cover

    def _send(self, frame_id: int, data: bytes) -> None:
        bus = self._bus
        if bus is None:
            raise RigError("the CAN bus is closed")
        fd = self.fd and len(data) > 8
        msg = can.Message(
            arbitration_id=frame_id, data=data, is_extended_id=False, is_fd=fd, bitrate_switch=fd
        )
        try:
            with self._send_lock:
                bus.send(msg, timeout=0.1)
        except can.CanError as exc:
            with self._lock:
                self._set_fatal(f"CAN bus error on send: {exc}")
            raise RigError(f"CAN bus error on send: {exc}") from None
        with self._lock:
            self.stats.frames_tx += 1
            if self.log_frames:
                self._frames.append(RawFrame(time.time_ns(), frame_id, data, fd, "tx"))

    # --- threads -----------------------------------------------------------------------------

    def _heartbeat_loop(self) -> None:
        period = self.heartbeat_period_s
        next_t = time.monotonic()
        while not self._stop.wait(max(next_t - time.monotonic(), 0.0)):
            next_t += period
            if self._heartbeat_stalled():
                if self._hb_stall_at is None:
                    self._hb_stall_at = time.monotonic()
                continue  # the injected fault: the host's heartbeat stops
            try:
                self._heartbeat()
            except RigError:
                return

    def _heartbeat_stalled(self) -> bool:
        """The injected host fault: no heartbeat from ``at_s`` after arming on."""
        stall, armed_at = self.link_faults.heartbeat_stall_at_s, self._armed_at
        return stall is not None and armed_at is not None and time.monotonic() - armed_at >= stall

    def _heartbeat(self) -> None:
        with self._hb_lock:
            self._hb_counter = (self._hb_counter + 1) & 0xFF
            ack = self._consumed_seq
            self._send(*P.encode_heartbeat(self._hb_counter, ack))
            now = time.monotonic()
            with self._lock:
                if ack > self._ack_sent:
                    self._ack_sent, self._grant_time = ack, now
            self.last_heartbeat_sent = now

    def _rx_loop(self) -> None:
        bus = self._bus
        assert bus is not None
        while not self._stop.is_set():
            try:
                msg = bus.recv(0.01)
            except can.CanError as exc:
                with self._lock:
                    self._set_fatal(f"CAN bus error: {exc}")
                return
            except Exception as exc:  # a closed or broken interface
                with self._lock:
                    if not self._stop.is_set():
                        self._set_fatal(f"CAN interface failed: {type(exc).__name__}: {exc}")
                return
            with self._lock:
                now = time.monotonic()
                if now - self._rx_tick > self.watchdog_s / 2:
                    # this thread did not run (the process was busy): whatever the node sent
                    # meanwhile is queued, so the silence is not the node's; restart the count
                    self._grant_time = max(self._grant_time, now)
                self._rx_tick = now
                if msg is not None:
                    self._on_frame(msg)
                # the reorder window runs on arrival times (the interface's timestamps): a
                # starved receive thread reads a late packet's successors before it from the
                # queue, and must not declare it lost for that; with the queue empty the wall
                # clock is the arrival time of anything still to come
                self._release(self._order.newest_arrival if msg is not None else time.time())

    def _on_frame(self, msg: can.Message) -> None:
        now = time.monotonic()
        self.stats.frames_rx += 1
        if msg.is_error_frame:
            self.stats.error_frames += 1
            if self.stats.error_frames > MAX_ERROR_FRAMES:
                self._set_fatal(f"CAN error frame on {self.interface}:{self.channel}")
            return
        if msg.is_remote_frame:
            return
        fid = msg.arbitration_id
        data = bytes(msg.data)
        host_ns = round(msg.timestamp * 1e9) if msg.timestamp else time.time_ns()
        if self.log_frames:
            self._frames.append(RawFrame(host_ns, fid, data, bool(msg.is_fd), "rx"))
        if fid in P.CLASSIC_SAMPLE_IDS or fid == P.FD_SAMPLE_ID:
            packet = self._assembler.feed(fid, data, host_ns)
            a = self._assembler.stats
            self.stats.corrupt_packets, self.stats.orphan_frames = (
                a.corrupt_packets,
                a.orphan_frames,
            )
            self.stats.partial_packets = a.partial_packets
            if packet is not None:
                self._on_packet(packet, now)
            self._last_rx = now
            return
        if fid < 0x080 or fid > 0x0FF:
            return  # a command (ours) or a frame of another node
        try:
            raw = P.decode(fid, data)
        except P.CorruptFrame:
            self.stats.corrupt_frames += 1
            return
        self._last_rx = now
        if fid == P.ID_ACK:
            self._acks[(raw["AckedId"], raw["Ref"])] = P.ACK_RESULTS.get(raw["Result"], "unknown")
        elif fid == P.ID_STATUS:
            self._on_status(P.decode_status(data))
        elif fid == P.ID_DAQ_INFO:
            epoch = self._law.epoch_ns if self._law else 0
            self._law = P.DaqClockLaw(epoch, raw["PeriodNum"], raw["PeriodDen"])
        elif fid == P.ID_DAQ_CLOCK:
            if self._law is not None:
                self._law = P.DaqClockLaw(
                    raw["EpochNs"], self._law.period_num, self._law.period_den
                )
            self._framing = raw["Framing"]
            if raw["ProtocolVersion"] != P.PROTOCOL_VERSION:
                self._set_fatal(
                    f"the node speaks protocol version {raw['ProtocolVersion']}, "
                    f"rigctl version {P.PROTOCOL_VERSION}"
                )
        elif fid == P.ID_SEGMENT_EVENT:
            self._on_segment_event(raw)
        elif fid == P.ID_NODE_EVENT:
            self._on_node_event(raw)
        self._lock.notify_all()

    def _on_status(self, status: P.Status) -> None:
        self._status = status

    def _on_segment_event(self, raw: dict[str, int]) -> None:
        seq = self._unwrap(raw["Seq"], 32)
        index = raw["Index"]
        if index == OUTPUTS_INDEX:
            return  # the node's hold segment of an Outputs command
        kind = "segment_start" if raw["Kind"] == 1 else "segment_end"
        data: dict[str, Any] = {"index": index}
        if kind == "segment_start":
            self._started += 1
            message = f"segment {index} started"
            severity = "info"
        else:
            data["completed"] = bool(raw["Completed"])
            message = f"segment {index} ended" if raw["Completed"] else (
                f"segment {index} cut short by the safe state"
            )  # fmt: skip
            severity = "info" if raw["Completed"] else "warning"
        self._events.append((seq, RigEvent(kind, 0, message, severity, data)))

    def _on_node_event(self, raw: dict[str, int]) -> None:
        seq = self._unwrap(raw["Seq"], 32)
        kind = P.EVENT_KINDS.get(raw["Kind"], "note")
        severity = P.SEVERITIES.get(raw["Severity"], "warning")
        code = raw["Code"]
        data: dict[str, Any] = {"source": "node", "code": code}
        if kind == "state":
            if code == P.STATE_ACTION:
                message = f"segment {raw['Arg']} (low 8 bits): CVV/valves changed by an action"
                data["index_low"] = raw["Arg"]
            else:
                message = f"node state: {P.NODE_STATES.get(code, code)}"
        elif kind == "fault":
            message = f"node fault: {P.FAULT_CODES.get(code, f'code {code}')}"
        elif kind == "limit":
            message = f"node limit: {P.LIMIT_BITS.get(code, f'bit {code}')}"
        else:
            message = "node note"
        # a fault the node reports is urgent: it does not wait for the samples before it
        wait = None if severity == "error" else seq
        self._events.append((wait, RigEvent(kind, self._time_of(seq), message, severity, data)))

    def _unwrap(self, low: int, bits: int) -> int:
        return self._order.unwrap(low, bits)

    def _time_of(self, seq: int | None) -> int:
        if self._law is None or seq is None:
            return 0
        return self._law.time_ns(seq)

    def _on_packet(self, packet: P.SamplePacket, now: float) -> None:
        order = self._order
        order.push(packet.seq_low, packet.samples, packet.host_time_ns, packet.host_time_ns * 1e-9)
        self._last_sample_rx = now
        self.stats.packets = order.packets
        self.stats.late_packets = order.late
        self.stats.reordered_packets = order.reordered

    def _release(self, now: float) -> None:
        """Hand over in-order samples; declare gaps once the reorder window has passed."""
        law = self._law
        if law is None:
            return
        for item in self._order.release(now):
            if isinstance(item, Gap):
                self.stats.gaps += 1
                self.stats.lost_samples += item.count
                self._events.append(
                    (
                        None,
                        RigEvent(
                            "gap",
                            law.time_ns(item.first_seq),
                            f"{item.count} samples lost on the CAN link "
                            f"(seq {item.first_seq}-{item.first_seq + item.count - 1})",
                            "warning",
                            {"first_seq": item.first_seq & 0xFFFFFFFF, "lost": item.count},
                        ),
                    )
                )
                continue
            samples, n = item.samples, len(item.samples)
            seq = np.arange(item.first_seq, item.first_seq + n, dtype=np.int64)
            samples["seq"] = (seq & 0xFFFFFFFF).astype(np.uint32)
            samples["daq_time_ns"] = law.times_ns(seq)
            self._ready.append((samples, np.full(n, item.host_time_ns, np.int64)))
            self._clock.append((int(samples["daq_time_ns"][-1]), item.host_time_ns))
            self.stats.samples += n
        self.stats.late_packets = self._order.late
        self._lock.notify_all()

    def _set_fatal(self, reason: str) -> None:
        if self._fatal is None:
            self._fatal = reason
        self._lock.notify_all()

    def _raise_fatal(self) -> None:
        if self._fatal is not None:
            self._fatal_raised = True
            raise RigError(f"CAN link: {self._fatal}")

    # --- poll --------------------------------------------------------------------------------

    def poll(self, timeout_s: float) -> TelemetryBlock:
        self._require_open()
        deadline = time.monotonic() + max(timeout_s, 0.0)
        batch = max(1, round(BATCH_S * self.config.daq_rate_hz))
        with self._lock:
            while True:
                now = time.monotonic()
                self._release(self._order.newest_arrival)  # the receive thread drains the rest
                self._check_watchdog(now)
                ready = sum(x.size for x, _ in self._ready)
                if ready >= batch or self._fatal or self._releasable_events():
                    break
                left = deadline - now
                if left <= 0:
                    break
                self._lock.wait(min(left, self.watchdog_s / 4))
            if self._fatal and not self._ready:
                self._fatal_raised = True
                fatal = self._fatal
            else:
                fatal = None
            block = self._take()
        if fatal is not None and not block.events:
            raise RigError(f"CAN link: {fatal}", hint=self._hint())
        extra = EXTRA_ACK_S * self.config.daq_rate_hz
        owed = block.samples.size and self._consumed_seq - self._ack_sent >= extra
        if owed and not self._heartbeat_stalled():
            with contextlib.suppress(RigError):
                self._heartbeat()
        return block

    def _hint(self) -> str:
        s = self.stats
        return (
            f"link counters: {s.samples} samples, {s.lost_samples} lost in {s.gaps} gaps, "
            f"{s.corrupt_packets} corrupt packets, {s.error_frames} error frames"
        )

    def _check_watchdog(self, now: float) -> None:
        """The node owes samples while it holds credit (it may run up to ``MIN_WINDOW_S`` of
        samples ahead of the newest one acknowledged); owing and silent for ``watchdog_s`` is a
        stalled or vanished node."""
        if self._fatal or self._state != "armed":
            return
        if self._last_sample_rx is None:
            if self._armed_at is not None and now - self._armed_at > START_TIMEOUT_S:
                self._set_fatal(f"no samples from the node within {START_TIMEOUT_S:g} s of arming")
            return
        received = (self._order.next_seq or 0) - 1 + self._order.held
        owes = received - self._ack_sent < MIN_WINDOW_S * self.config.daq_rate_hz
        silent = now - max(self._last_sample_rx, self._grant_time)
        if owes and silent > self.watchdog_s:
            self._set_fatal(
                f"no telemetry from the node for {silent * 1e3:.0f} ms "
                f"(watchdog {self.watchdog_s * 1e3:g} ms): the node stalled or vanished"
            )

    def _releasable_events(self) -> bool:
        return any(self._event_due(seq) for seq, _ in self._events)

    def _event_due(self, seq: int | None) -> bool:
        next_seq = self._order.next_seq
        return seq is None or (next_seq is not None and seq <= next_seq) or (
            self._fatal is not None
        )  # fmt: skip

    def _take(self) -> TelemetryBlock:
        if self._ready:
            samples = np.concatenate([s for s, _ in self._ready])
            host = np.concatenate([h for _, h in self._ready])
        else:
            samples, host = empty_samples(0), np.zeros(0, np.int64)
        self._ready.clear()
        if samples.size:
            self._consumed_seq = (self._order.next_seq or 1) - 1
        events: list[RigEvent] = []
        keep: list[tuple[int | None, RigEvent]] = []
        for seq, e in self._events:
            if self._event_due(seq):
                if seq is not None:
                    e = RigEvent(e.kind, self._time_of(seq), e.message, e.severity, e.data)
                events.append(e)
            else:
                keep.append((seq, e))
        self._events = keep
        if self._fatal and not self._fatal_raised and samples.size:
            events.append(
                RigEvent(
                    "fault",
                    int(samples["daq_time_ns"][-1]),
                    f"CAN link: {self._fatal}",
                    "error",
                    {"source": "host"},
                )
            )
            self._fatal_raised = True
        if self._state == "safe" and not self._clock_reported and self._clock:
            events.append(self._clock_event(samples))
            self._clock_reported = True
        frames, self._frames = self._frames, []
        assert samples.dtype == SAMPLE_DTYPE
        return TelemetryBlock(samples, host, events, frames if self.log_frames else [])

    # --- clocks ------------------------------------------------------------------------------

    def clock_stats(self) -> dict[str, float]:
        """How the host's receive clock relates to the DAQ clock, from every packet:
        ``host = offset + rate · daq + residual``, fitted by least squares.

        ``offset_ns``: host time at DAQ time 0; ``rate``: host seconds per DAQ second (1 for a
        real-time bench; its drift is ``drift_ppm``; a simulated bench running fast has a rate
        below 1); ``jitter_std_ns`` and ``jitter_p99_ns``: spread of the residual, the
        delivery jitter."""
        with self._lock:
            pairs = np.asarray(self._clock, dtype=np.int64).reshape(-1, 2)
        return fit_clock(pairs)

    def _clock_event(self, samples: np.ndarray) -> RigEvent:
        stats = fit_clock(np.asarray(self._clock, dtype=np.int64).reshape(-1, 2))
        data: dict[str, Any] = dict(stats) | asdict(self.stats)
        t = int(samples["daq_time_ns"][-1]) if samples.size else self._time_of(self._order.next_seq)
        return RigEvent(
            "note",
            t,
            f"CAN clocks: host receive time = {stats['rate']:.6f} x DAQ time + offset "
            f"(drift {stats['drift_ppm']:.0f} ppm), "
            f"jitter {stats['jitter_std_ns'] * 1e-6:.3f} ms std, "
            f"{stats['jitter_p99_ns'] * 1e-6:.3f} ms p99; "
            f"{self.stats.lost_samples} samples lost in {self.stats.gaps} gaps",
            "info",
            data,
        )


def _sha256(text: str) -> str:
    import hashlib

    return hashlib.sha256(text.encode()).hexdigest()

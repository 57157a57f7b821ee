"""A bench behind the CAN protocol: the gateway node, wrapping any ``RigBackend`` (the simulated
bench, ``SimRig``, in ``rigctl rig serve-sim`` and in the tests).

The node does what the lab's gateway does: it receives commands (arm, safe state, trajectory
segments, outputs, the host heartbeat), drives the bench, and streams the bench's samples and
events as telemetry frames. It runs in its own thread on its own bus handle.

* Segments are executed by the bench's own interpolator, so host timing never reaches the
  actuator. Each complete segment is acknowledged (or refused with a reason).
* Watchdog: while armed, if the host heartbeat (a *changing* counter) stops for ``watchdog_s``
  (default 100 ms), the node puts the bench in its safe state and reports fault
  "host heartbeat lost".
* Flow control: the node sends a sample only when it is at most ``window_s`` of samples ahead of
  the newest sample the host has acknowledged in its heartbeat, so a fast simulated bench never
  outruns the host's consumption; a bench in real time is paced by its DAQ anyway.
* DAQ time: the node declares the clock law (``DaqInfo``/``DaqClock``) and checks every sample
  against it; a sample off the law is a node fault, never silently re-timed.
* Link faults for tests (``rigctl.rig.can._faults``): frame loss, packet reordering, corrupted
  packets, a hung node. What was done is counted (``injected``) so tests can compare it with
  what the host detected.
"""

from __future__ import annotations

import difflib
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import can
import numpy as np

from rigctl.errors import RigctlError
from rigctl.rig.base import RigBackend, RigEvent, TelemetryBlock, TrajectorySegment
from rigctl.rig.can import protocol as P
from rigctl.rig.can._faults import LinkFaults, split_faults
from rigctl.rig.config import RigConfig

#: how often the node reports its status and its DAQ clock [s] (the DBC's cycle times)
STATUS_PERIOD_S = 0.1
INFO_PERIOD_S = 1.0
#: flow-control window: the most DAQ time the node may be ahead of the host's acknowledgement
#: (the protocol promises the host at least 50 ms: ``backend.MIN_WINDOW_S``). Small, so that a
#: fast simulated bench is never far ahead of what the host has seen when it commands
DEFAULT_WINDOW_S = 0.08
#: DAQ time the simulated bench advances per block behind the node [s]: short blocks keep the
#: node's loop (and so its answers and its watchdog) responsive
NODE_BLOCK_S = 0.01
#: longest the node's loop sleeps waiting for frames when it has nothing to send [s]
_IDLE_WAIT_S = 0.002
#: segment index the node uses for an Outputs command (a zero-length hold segment)
OUTPUTS_INDEX = 0xFFFE


@dataclass
class Injected:
    """What the node's fault injection did (for comparison with what the host detected)."""

    dropped_frames: int = 0
    #: sequence numbers of the samples whose packet lost a frame
    dropped_seqs: list[int] = field(default_factory=list)
    reordered_packets: int = 0
    #: last sequence number of each packet sent late
    reordered_seqs: list[int] = field(default_factory=list)
    corrupted_packets: int = 0
    corrupted_seqs: list[int] = field(default_factory=list)
    stalled_at: float | None = None


def _frame(frame_id: int, data: bytes, fd: bool) -> can.Message:
    return can.Message(
        arbitration_id=frame_id,
        data=data,
        is_extended_id=False,
        is_fd=fd,
        bitrate_switch=fd,
    )


class BenchNode:
    """The gateway node: ``bench`` behind the CAN protocol on ``bus`` (see module docstring)."""

    def __init__(
        self,
        bench: RigBackend,
        bus: can.BusABC,
        *,
        rate_hz: float,
        fd: bool = False,
        watchdog_s: float = 0.1,
        faults: LinkFaults | None = None,
        window_s: float = DEFAULT_WINDOW_S,
        realtime: bool = False,
        own_bus: bool = False,
    ) -> None:
        self.bench = bench
        self.bus = bus
        self.fd = fd
        self.watchdog_s = watchdog_s
        self.faults = faults or LinkFaults()
        self.realtime = realtime
        self.law = P.DaqClockLaw.for_rate(rate_hz)
        self.window = max(int(window_s * rate_hz), 4 * P.samples_per_packet(fd))
        self.injected = Injected()
        self._own_bus = own_bus
        self._rng = np.random.default_rng(self.faults.seed)
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self.stop_reason = ""
        # node state
        self.state = "idle"
        self.fault_code = 0
        self.limit_flags = 0
        self.active: int | None = None
        self._streaming = False
        self._submitted = 0
        self._started = 0
        self._armed_at: float | None = None
        self._last_hb: float | None = None
        self._hb_counter: int | None = None
        self._ack_seq: int | None = None
        self._next_seq: int | None = None  # unwrapped seq of the next sample from the bench
        self._first_seq = 0
        self._last_loop: float | None = None
        self._last_setpoint = 0.0
        self._status_counter = 0
        self._next_status = 0.0
        self._next_info = 0.0
        self._segments = P.SegmentAssembler()
        #: outgoing telemetry in order: ("packet", last seq, frames) or ("frame", id, data)
        self._out: deque[tuple[str, int, Any]] = deque()
        self._held: tuple[str, int, Any] | None = None  # a packet held back to reorder
        #: times for tests: when the watchdog fired and the heartbeat it last saw
        self.heartbeat_lost_at: float | None = None
        self.last_heartbeat_at: float | None = None

    # --- lifecycle ---------------------------------------------------------------------------

    def start(self) -> None:
        self.bench.open()
        self._thread = threading.Thread(target=self._run, name="rigctl-can-node", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=5.0)
        if self._own_bus:
            self.bus.shutdown()

    @property
    def alive(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def describe(self) -> str:
        return (
            f"{'CAN FD' if self.fd else 'classic CAN'} framing, "
            f"{1e9 * self.law.period_den / self.law.period_num:g} Hz DAQ, "
            f"heartbeat watchdog {self.watchdog_s * 1e3:g} ms"
        )

    def _run(self) -> None:
        try:
            self._send_info()
            while not self._stop.is_set():
                now = time.monotonic()
                if self._stalled(now):
                    # a hung node: hears nothing, says nothing
                    self.bus.recv(0.01)
                    continue
                busy = (self._streaming and self._credit_ok()) or bool(self._out)
                self._receive(0.0 if busy else _IDLE_WAIT_S)
                now = time.monotonic()
                self._watchdog(now)
                self._periodic(now)
                self._pump()
        except Exception as exc:  # the node dies with its reason; the host sees it go silent
            self.stop_reason = f"{type(exc).__name__}: {exc}"
        else:
            self.stop_reason = "stopped"
        finally:
            try:
                self.bench.safe_state("node stopped")
            finally:
                self.bench.close()

    def _stalled(self, now: float) -> bool:
        at = self.faults.node_stall_at_s
        if at is None or self._armed_at is None or now - self._armed_at < at:
            return False
        if self.injected.stalled_at is None:
            self.injected.stalled_at = now
        return True

    # --- receiving ---------------------------------------------------------------------------

    def _receive(self, timeout: float) -> None:
        msg = self.bus.recv(timeout)
        while msg is not None:
            if not msg.is_error_frame and not msg.is_remote_frame:
                self._handle(msg.arbitration_id, bytes(msg.data))
            msg = self.bus.recv(0.0)

    def _handle(self, frame_id: int, data: bytes) -> None:
        if frame_id in (P.ID_SEGMENT_HEAD, P.ID_SEGMENT_TAIL, P.ID_SEGMENT_ACTION):
            self._segment_frame(frame_id, data)
            return
        if frame_id not in (P.ID_CONTROL, P.ID_HEARTBEAT, P.ID_OUTPUTS):
            return  # not addressed to the node (its own telemetry echoed, other nodes)
        try:
            raw = P.decode(frame_id, data)
        except P.CorruptFrame:
            if frame_id != P.ID_HEARTBEAT:  # a corrupt heartbeat is simply not a heartbeat
                self._send(*P.encode_ack(frame_id, "crc_error", 0))
            return
        if frame_id == P.ID_HEARTBEAT:
            if raw["Counter"] != self._hb_counter:
                self._hb_counter = raw["Counter"]
                self._last_hb = self.last_heartbeat_at = time.monotonic()
                ref = self._next_seq if self._next_seq is not None else raw["AckSeq"]
                self._ack_seq = P.unwrap(raw["AckSeq"], 32, ref)
            return
        if frame_id == P.ID_OUTPUTS:
            self._outputs(raw)
            return
        command = P.CONTROL_COMMANDS.get(raw["Command"])
        counter = raw["Counter"]
        if command == "arm":
            self._arm()
        elif command in ("disarm", "safe_state"):
            self._safe("host request" if command == "safe_state" else "disarmed by the host")
        elif command == "request_info":
            self._send_info()
        else:
            self._send(*P.encode_ack(frame_id, "out_of_range", counter))
            return
        self._send(*P.encode_ack(frame_id, "ok", counter))

    def _arm(self) -> None:
        self.bench.arm()
        self.state = "armed"
        self.fault_code = 0
        self._streaming = True
        self._armed_at = self._last_hb = time.monotonic()
        self._send_info()

    def _safe(self, reason: str, fault_code: int = 0) -> None:
        self.bench.safe_state(reason)
        if fault_code and not self.fault_code:
            self.fault_code = fault_code
        self.state = "safe"
        self.active = None
        self._submitted = self._started  # the bench dropped its queue
        seq = self._next_seq or 0
        self._send(*P.encode_node_event("state", "info", 3, seq))
        self._next_status = 0.0

    def _segment_frame(self, frame_id: int, data: bytes) -> None:
        try:
            seg = self._segments.feed(frame_id, data)
        except P.SegmentError as exc:
            self._send(*P.encode_ack(P.ID_SEGMENT_HEAD, P.ACK_RESULTS[exc.result], exc.index))
            return
        if seg is not None:
            self._send(*P.encode_ack(P.ID_SEGMENT_HEAD, self._submit(seg), seg.index))

    def _submit(self, seg: TrajectorySegment) -> str:
        if self.state != "armed":
            return "not_armed"
        if self._submitted - self._started >= self.bench.queue_depth:
            return "queue_full"
        try:
            self.bench.submit(seg)
        except RigctlError:
            return "bad_state"
        self._submitted += 1
        return "ok"

    def _outputs(self, raw: dict[str, int]) -> None:
        c = P.codec(P.ID_OUTPUTS)
        hold = TrajectorySegment(
            index=OUTPUTS_INDEX,
            target_m=self._last_setpoint,
            velocity_m_s=0.0,
            accel_m_s2=1.0,
            dwell_s=0.0,
            cvv_current_A=c.to_phys("CvvCurrent", raw["CvvCurrent"]),
            valve1=bool(raw["Valve1"]),
            valve2=bool(raw["Valve2"]),
        )
        busy = self._submitted != self._started or self.active is not None
        result = "bad_state" if busy else self._submit(hold)
        self._send(*P.encode_ack(P.ID_OUTPUTS, result, raw["Counter"]))

    # --- watchdog and periodic frames --------------------------------------------------------

    def _watchdog(self, now: float) -> None:
        last_loop, self._last_loop = self._last_loop, now
        if self.state != "armed" or self._last_hb is None:
            return
        if last_loop is not None and now - last_loop > self.watchdog_s / 2:
            # the node itself did not run (host and node share a process): it cannot tell a
            # silent host from its own stall, so it restarts the count instead of tripping
            self._last_hb = max(self._last_hb, now)
        if now - self._last_hb > self.watchdog_s:
            self.heartbeat_lost_at = now
            self._safe("host heartbeat lost", fault_code=1)
            seq = self._next_seq or 0
            # urgent: not queued behind samples the host may not be taking any more
            self._send(*P.encode_node_event("fault", "error", 1, seq))

    def _periodic(self, now: float) -> None:
        if now >= self._next_status:
            self._next_status = now + STATUS_PERIOD_S
            age = 1.0 if self._last_hb is None else now - self._last_hb
            self._status_counter += 1
            running = self.state == "armed" and self.active is not None
            status = P.Status(
                state="running" if running else self.state,
                queue_free=max(self.bench.queue_depth - (self._submitted - self._started), 0),
                fault_code=self.fault_code,
                limit_flags=self.limit_flags,
                active_segment=self.active,
                counter=self._status_counter,
                heartbeat_age_s=age,
            )
            self._send(*P.encode_status(status))
        if now >= self._next_info:
            self._send_info()

    def _send_info(self) -> None:
        self._next_info = time.monotonic() + INFO_PERIOD_S
        self._send(*P.encode_daq_info(self.law))
        self._send(*P.encode_daq_clock(self.law, self.fd))

    # --- streaming ---------------------------------------------------------------------------

    def _credit_ok(self, last_seq: int | None = None) -> bool:
        if self._next_seq is None:
            return True
        # an acknowledgement from before this stream began grants the first window
        ref = max(self._first_seq - 1, -1 if self._ack_seq is None else self._ack_seq)
        seq = self._next_seq if last_seq is None else last_seq
        return seq <= ref + self.window

    def _pump(self) -> None:
        if self._streaming and not self._out and self._credit_ok():
            block = self.bench.poll(0.005 if self.realtime else 0.0)
            self._ingest(block)
        while self._out:
            kind, seq, payload = self._out[0]
            if kind == "packet" and not self._credit_ok(seq):
                return
            self._out.popleft()
            if kind == "packet":
                self._send_packet((kind, seq, payload))
            else:
                self._send(seq, payload)

    def _ingest(self, block: TelemetryBlock) -> None:
        samples = block.samples
        if samples.size:
            raw_seq = samples["seq"].astype(np.int64)
            if self._next_seq is None:
                self._first_seq = int(raw_seq[0])
                self._next_seq = self._first_seq
            base = P.unwrap(int(raw_seq[0]), 32, self._next_seq)
            seq = base + ((raw_seq - raw_seq[0]) & 0xFFFFFFFF)
            expected = self.law.times_ns(seq)
            if not np.array_equal(expected, samples["daq_time_ns"]):
                self.fault_code = self.fault_code or 4
                self._queue_frame(*P.encode_node_event("fault", "error", 4, int(seq[0])))
            # pack runs of consecutive samples (the bench may have lost some itself)
            breaks = np.flatnonzero(np.diff(seq) != 1) + 1
            per = P.samples_per_packet(self.fd)
            for run in np.split(np.arange(samples.size), breaks):
                first, last = int(seq[run[0]]), int(seq[run[-1]])
                for i, frames in enumerate(P.encode_samples(samples[run], fd=self.fd)):
                    self._out.append(("packet", min(first + per * i + per - 1, last), frames))
            self._next_seq = int(seq[-1]) + 1
            self._last_setpoint = float(samples["setpoint"][-1])
        for e in block.events:
            self._event(e)

    def _event(self, e: RigEvent) -> None:
        seq = self.law.seq_at(e.daq_time_ns)
        index = int(e.data.get("index", P.NO_SEGMENT))
        if e.kind in ("segment_start", "segment_end"):
            if e.kind == "segment_start":
                self._started += 1
                self.active = index
            else:
                self.active = None
            completed = bool(e.data.get("completed", True))
            self._queue_frame(*P.encode_segment_event(e.kind, index, seq, completed))
        elif e.kind == "state" and "cvv_current_A" in e.data:
            self._queue_frame(*P.encode_node_event("state", "info", P.STATE_ACTION, seq, index))
        elif e.kind in ("fault", "limit", "note"):
            sev = e.severity if e.severity in ("info", "warning", "error") else "warning"
            code = {"fault": 2, "limit": 3, "note": 0}[e.kind]
            if e.kind == "fault" and sev == "error":
                self.fault_code = self.fault_code or 2
            self._queue_frame(*P.encode_node_event(e.kind, sev, code, seq))
        # "gap": the host sees lost samples in the sequence numbers itself; "state" events of
        # arming and the safe state are the node's own (sent when they happen)

    def _queue_frame(self, frame_id: int, data: bytes) -> None:
        self._out.append(("frame", frame_id, data))

    def _send_packet(self, item: tuple[str, int, Any]) -> None:
        f = self.faults
        if f.reorder and self._held is None and self._rng.random() < f.reorder:
            self._held = item  # sent after the next packet
            return
        self._transmit_packet(item)
        if self._held is not None:
            held, self._held = self._held, None
            self._transmit_packet(held)
            self.injected.reordered_packets += 1
            self.injected.reordered_seqs.append(held[1])

    def _transmit_packet(self, item: tuple[str, int, Any]) -> None:
        _, last_seq, frames = item
        f = self.faults
        per = P.samples_per_packet(self.fd)
        first = last_seq - self._packet_count(frames) + 1
        seqs = list(range(first, last_seq + 1))
        assert len(seqs) <= per
        if f.corrupt and self._rng.random() < f.corrupt:
            k = int(self._rng.integers(len(frames)))
            fid, data = frames[k]
            bit = int(self._rng.integers(8 * len(data)))
            b = bytearray(data)
            b[bit // 8] ^= 1 << (bit % 8)
            frames = [*frames[:k], (fid, bytes(b)), *frames[k + 1 :]]
            self.injected.corrupted_packets += 1
            self.injected.corrupted_seqs += seqs
        dropped: set[int] = set()
        for k, (fid, data) in enumerate(frames):
            if f.loss and self._rng.random() < f.loss:
                self.injected.dropped_frames += 1
                dropped.add(k)
                continue
            self._send(fid, data)
        if dropped:
            # the samples a part of which was in a dropped frame (an FD frame holds them all)
            self.injected.dropped_seqs += [
                seq
                for slot, seq in enumerate(seqs)
                if self.fd or P.CLASSIC_SLOT_FRAMES[slot] & dropped
            ]

    def _packet_count(self, frames: list[tuple[int, bytes]]) -> int:
        if self.fd:
            return int(P.codec(P.FD_SAMPLE_ID).decode_raw(frames[0][1], check_crc=False)["Count"])
        raw = P.codec(P.CLASSIC_SAMPLE_IDS[0]).decode_raw(frames[0][1], check_crc=False)
        return 2 if raw["Pair"] else 1

    def _send(self, frame_id: int, data: bytes) -> None:
        fd = self.fd and len(data) > 8
        self.bus.send(_frame(frame_id, data, fd))


_warmed: set[tuple[float, str]] = set()


def _warm_up(bench: RigBackend) -> None:
    """Run a throw-away bench for one block, once per process and rate: its first block
    compiles the model, and a compile holds the interpreter for long enough (~1 s) to starve
    the host's heartbeat thread when node and host share one process."""
    key = (bench.config.daq_rate_hz, type(getattr(bench, "_model_override", None)).__name__)
    if key in _warmed:
        return
    bench.open()
    bench.arm()
    bench.poll(0.0)
    bench.close()
    _warmed.add(key)


def make_node(
    config: RigConfig,
    bus: can.BusABC,
    *,
    fd: bool,
    seed: int | None = None,
    faults: tuple[Any, ...] = (),
    realtime: bool = False,
    own_bus: bool = False,
    model: Any = None,
) -> BenchNode:
    """The simulated bench (``SimRig``) behind a node on ``bus``; link faults go to the node,
    bench faults to the bench. ``model``: a stand-in strut model for the bench (tests)."""
    from rigctl.rig.sim import SimRig

    link, bench_faults = split_faults(faults)
    _warm_up(SimRig(config, seed=seed, model=model, block_s=NODE_BLOCK_S))
    bench = SimRig(
        config,
        seed=seed,
        realtime=realtime,
        faults=bench_faults,
        model=model,
        block_s=NODE_BLOCK_S,
    )
    return BenchNode(
        bench,
        bus,
        rate_hz=config.daq_rate_hz,
        fd=fd,
        watchdog_s=config.can.watchdog_s,
        faults=link,
        realtime=realtime,
        own_bus=own_bus,
    )


def node_fault_specs(f: LinkFaults) -> tuple[str, ...]:
    """The node-side link faults as ``--fault`` specs for ``make_node``."""
    out = []
    if f.loss:
        out.append(f"can-loss:fraction={f.loss!r},seed={f.seed}")
    if f.reorder:
        out.append(f"can-reorder:fraction={f.reorder!r},seed={f.seed}")
    if f.corrupt:
        out.append(f"can-corrupt:fraction={f.corrupt!r},seed={f.seed}")
    if f.node_stall_at_s is not None:
        out.append(f"can-stall:at_s={f.node_stall_at_s!r}")
    return tuple(out)


class HostedNode:
    """The simulated bench as a CAN node inside this process (``--with-sim-node``), on its own
    bus handle of the host's channel (python-can's virtual bus: threads in this process).

    ``open`` makes the node (the bench warmed up, so its first compile does not stall the
    link); ``start`` lets it answer; ``stop`` ends it. The host backend starts and stops it
    and learns nothing else of it: the link between them is the CAN protocol only.
    """

    def __init__(
        self,
        config: RigConfig,
        *,
        interface: str,
        channel: str,
        bitrate: int,
        fd: bool,
        data_bitrate: int | None,
        seed: int | None,
        bench_faults: tuple[Any, ...],
        link_faults: LinkFaults,
        model: Any = None,
    ) -> None:
        self.config = config
        self._bus_args = (interface, channel, bitrate, fd, data_bitrate)
        self.seed = seed
        self.fault_specs = node_fault_specs(link_faults)
        self._faults = (*bench_faults, *self.fault_specs)
        self._model = model
        self.node: BenchNode | None = None

    def open(self) -> None:
        if self.node is not None:
            return
        interface, channel, bitrate, fd, data_bitrate = self._bus_args
        bus = open_bus(interface, channel, bitrate=bitrate, fd=fd, data_bitrate=data_bitrate)
        self.node = make_node(
            self.config,
            bus,
            fd=fd,
            seed=self.seed,
            faults=self._faults,
            own_bus=True,
            model=self._model,
        )

    def start(self) -> None:
        if self.node is not None:
            self.node.start()

    def stop(self) -> None:
        if self.node is not None:
            self.node.stop()

    def info(self) -> dict[str, str]:
        """What the run file records of the node: its faults and its bench's facts."""
        out = {"sim_node_faults": "; ".join(self.fault_specs)}
        if self.node is not None:
            out |= {f"sim_{k}": v for k, v in self.node.bench.info().items() if k != "backend"}
        return out


def check_interface(interface: str) -> None:
    """``RigctlError`` (bad input, exit 2) when python-can has no interface of this name.

    A name python-can does not know is the user's typo, not a failing bus: it is told apart
    from a bus that exists but cannot be opened (``RigError``, exit 3) before anything opens.
    """
    valid = sorted(getattr(can.interfaces, "VALID_INTERFACES", ()))
    if not valid or interface in valid:
        return  # an old python-can without the list: let can.Bus decide
    close = difflib.get_close_matches(interface, valid, n=1)
    raise RigctlError(
        "unknown python-can interface",
        field="--interface",
        value=interface,
        allowed=", ".join(valid),
        hint=f"did you mean {close[0]!r}?" if close else None,
    )


def open_bus(
    interface: str, channel: str, *, bitrate: int, fd: bool, data_bitrate: int | None
) -> can.BusABC:
    """``can.Bus`` with the rigctl options; ``RigctlError`` (bad input) for an interface
    python-can does not know, ``RigError`` with the reason if the bus cannot open."""
    from rigctl.errors import RigError

    check_interface(interface)
    kwargs: dict[str, Any] = {"interface": interface, "channel": channel, "bitrate": bitrate}
    if fd:
        kwargs["fd"] = True
        if data_bitrate:
            kwargs["data_bitrate"] = data_bitrate
    try:
        return can.Bus(**kwargs)
    except (can.CanError, OSError, ValueError, ImportError, NotImplementedError) as exc:
        raise RigError(
            f"cannot open CAN interface {interface!r} channel {channel!r}: {exc}",
            field="--interface",
            value=interface,
            hint="check the interface name, the channel and that the adapter is connected",
        ) from None


def serve(
    config: RigConfig,
    *,
    interface: str,
    channel: str,
    bitrate: int | None = None,
    fd: bool | None = None,
    seed: int | None = None,
    faults: tuple[Any, ...] = (),
    realtime: bool = True,
) -> BenchNode:
    """Start the simulated bench as a node on its own bus handle (``rigctl rig serve-sim``)."""
    from rigctl.rig.can.busload import check_bus

    use_fd = config.can.fd if fd is None else fd
    rate = config.can.bitrate if bitrate is None else bitrate
    check_bus(
        config.daq_rate_hz,
        bitrate=rate,
        fd=use_fd,
        data_bitrate=config.can.data_bitrate if use_fd else None,
        heartbeat_period_s=config.can.heartbeat_period_s,
    )
    bus = open_bus(
        interface, channel, bitrate=rate, fd=use_fd, data_bitrate=config.can.data_bitrate
    )
    node = make_node(
        config, bus, fd=use_fd, seed=seed, faults=faults, realtime=realtime, own_bus=True
    )
    node.start()
    return node

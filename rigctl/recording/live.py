"""The live view: a Foxglove WebSocket server that streams a run while it is recorded.

``LiveServer`` serves the channels of the run file with the same topics, schemas, encodings and
channel metadata (``/rig/samples`` ros2msg/CDR, ``/rig/segments``, ``/rig/events`` and
``/rig/commands`` JSON), and, when asked, ``/rig/samples/decimated``: every ``k``-th sample
(those whose ``seq`` is a multiple of ``k``, the same sample layout) for a slow link. A sample's
payload is the file's payload byte for byte; a JSON record is the file's JSON text. The
WebSocket protocol and the server are the ``foxglove-sdk`` package's (an optional extra:
``pip install 'rigctl[live]'``); the Foxglove app connects to ``ws://HOST:PORT``.

Times. A live message's log time is the run file's: ``daq_time_ns`` plus the file's one offset
(its ``time_base`` record, the host's UTC at the first sample block), so DAQ intervals stay
exact, the plots show the time of day, and a moment in the live view is the same moment in the
file. Without a file's offset, the host time of the first sample sets it. Records that come
before the first sample (the ``arm`` command) wait for it.

The run is never held up by the view. The runner hands each record over (``write_samples``,
``write_segment``, ``write_event``, ``write_command``: a ``put_nowait`` into a bounded queue of
``QUEUE_BLOCKS`` blocks, never blocking, never raising); a thread of its own encodes and sends
them. A full queue, a failed send, a client that connects late, stalls or goes away cost the
view, never the recording: what was not streamed is counted, the first failure is reported
once as a warning, and the run goes on. Each client's backlog (the SDK's per-client queue)
holds ``BACKLOG_S`` seconds of the stream at the DAQ rate, so a client that keeps up on
average loses nothing at 2 kHz even through a stall of several seconds.

Accounting. For every client the server counts the messages it sent to it on each topic (the
messages logged while the client was subscribed to that topic); ``close`` returns them as the
``live`` metadata record of the run file, and ``report`` as lines for the run summary.
"""

from __future__ import annotations

import contextlib
import json
import logging
import queue
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rigctl.errors import ConfigError
from rigctl.recording._writer import SIGN_CONVENTION, encode_json
from rigctl.recording.schema import (
    CDR_HEADER,
    COMMANDS_TOPIC,
    EVENTS_TOPIC,
    SAMPLE_DTYPE,
    SAMPLE_SCHEMA_NAME,
    SAMPLE_SCHEMA_TEXT,
    SAMPLE_UNITS,
    SAMPLES_TOPIC,
    SEGMENTS_TOPIC,
    json_channel_schema,
    json_channel_units,
)

#: what a user types to get the live view
INSTALL_HINT = "pip install 'rigctl[live]'"
#: the Foxglove app's default connection is ws://localhost:8765; loopback only unless asked
DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765
#: the WebSocket subprotocol the server speaks (what a client asks for in its handshake)
SUBPROTOCOL = "foxglove.sdk.v1"
DECIMATED_TOPIC = f"{SAMPLES_TOPIC}/decimated"
#: each client's backlog holds this much of the sample stream at the DAQ rate [s]: a client
#: may stall this long (a busy laptop, a Wi-Fi hiccup) and still lose nothing
BACKLOG_S = 10.0
#: messages per client's backlog beyond the samples: segments, events, commands (a few a second)
_BACKLOG_OTHER = 1024
#: blocks the run loop may hand over before the sending thread takes them; the bench delivers
#: 10-50 ms per block, so at real time this is 10-50 s of data
QUEUE_BLOCKS = 1024
#: how long ``close`` waits for the sending thread to send what is queued [s]
DRAIN_S = 5.0
#: how long ``stop`` keeps the server up after the run while a client is subscribed, so its
#: backlog can empty (stopping the server drops what it holds) [s]: at least LINGER_S, and as
#: long as the stream ran ahead of the wall clock (a simulated bench faster than real time),
#: at most LINGER_MAX_S
LINGER_S = 0.5
LINGER_MAX_S = 3.0
#: the loggers of the foxglove SDK's server (its warnings become the view's warnings)
_SDK_LOGGERS = ("foxglove", "tungstenite")

TIME_CONVENTION = (
    "live: log_time = daq_time_ns + the run file's time_base.offset_ns [ns] (UTC since 1970)"
)

#: the sample message: the 4-byte CDR header, then the sample's bytes (schema.SAMPLE_DTYPE)
_PAYLOAD_DTYPE = np.dtype([("cdr", "<u4"), ("sample", SAMPLE_DTYPE)])
_CDR_HEADER_U32 = int.from_bytes(CDR_HEADER, "little")


def require_sdk() -> Any:
    """The ``foxglove`` module, or ``ConfigError`` (exit 2) saying how to install it."""
    try:
        import foxglove
    except ImportError as exc:
        raise ConfigError(
            f"the live view needs the optional package foxglove-sdk ({exc.msg})",
            field="--live",
            hint=f"install it with: {INSTALL_HINT}",
        ) from None
    return foxglove


def decimation(rate_hz: float, live_rate_hz: float) -> int:
    """Keep every ``k``-th sample for a decimated stream of about ``live_rate_hz``:
    ``k = round(rate_hz / live_rate_hz)``, at least 2; ``ConfigError`` outside (0, rate_hz/2].

    >>> decimation(2000.0, 100.0)
    20
    """
    if not (0.0 < live_rate_hz <= rate_hz / 2):
        raise ConfigError(
            "the decimated live rate must be above 0 and at most half the DAQ rate",
            field="--live-rate",
            value=live_rate_hz,
            allowed=f"0 < Hz <= {rate_hz / 2:g} (DAQ rate {rate_hz:g} Hz)",
        )
    return max(2, round(rate_hz / live_rate_hz))


@dataclass
class _Client:
    """One client of the server, as the listener sees it (from its first subscription)."""

    id: int
    subscribed_utc: str
    subscribed: set[int] = field(default_factory=set)
    sent: dict[str, int] = field(default_factory=dict)
    gone: bool = False


class _Listener:
    """The SDK's server listener: keeps who is subscribed to what (called on the SDK's threads)."""

    def __init__(self, owner: LiveServer) -> None:
        self._owner = owner

    def on_subscribe(self, client: Any, channel: Any) -> None:
        self._owner._subscribe(int(client.id), int(channel.id), True)

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        self._owner._subscribe(int(client.id), int(channel.id), False)


class _SdkLog(logging.Handler):
    """The SDK's warnings and errors (a client dropped, a handshake refused), kept for the
    report instead of printed into the operator's progress display."""

    def __init__(self, owner: LiveServer) -> None:
        super().__init__(logging.WARNING)
        self._owner = owner

    def emit(self, record: logging.LogRecord) -> None:
        with contextlib.suppress(Exception):  # a log handler must not raise into the SDK
            self._owner._sdk_warning(record.getMessage())


class LiveServer:
    """A Foxglove WebSocket server for one run (see the module doc).

    ``rate_hz``: the DAQ rate (sizes the backlogs); ``host``, ``port`` (0: any free port);
    ``every``: also serve ``/rig/samples/decimated`` with every ``every``-th sample (None: not);
    ``name``: the server's name in the Foxglove app; ``warn``: called (from the sending thread)
    with the first failure of the view, in words; ``time_base``: gives the run file's
    ``log_time - DAQ time`` [ns] once the first sample fixed it (``RunWriter.log_time_offset_ns``),
    so that live and file times are the same; without it (or while it gives None) the host
    time of the first sample sets the offset.
    Lifecycle: ``start`` (binds; ``ConfigError`` if it cannot), the ``write_*`` hand-overs,
    ``close`` (sends what is queued, returns the ``live`` metadata), ``stop`` (closes the server).
    """

    def __init__(
        self,
        rate_hz: float,
        *,
        host: str = DEFAULT_HOST,
        port: int = DEFAULT_PORT,
        every: int | None = None,
        name: str = "rigctl",
        warn: Callable[[str], None] | None = None,
        time_base: Callable[[], int | None] | None = None,
    ) -> None:
        self.rate_hz = float(rate_hz)
        self.host = host
        self.requested_port = port
        self.every = every
        self.name = name
        self._warn = warn
        #: the run file's offset, when it has one (see the class doc)
        self.time_base = time_base
        #: messages per client backlog: BACKLOG_S of samples (and the decimated share), plus room
        #: for the JSON channels
        share = 1.0 + (1.0 / every if every else 0.0)
        self.backlog = int(self.rate_hz * BACKLOG_S * share) + _BACKLOG_OTHER
        self._queue: queue.Queue[tuple[str, Any, Any]] = queue.Queue(maxsize=QUEUE_BLOCKS)
        self._lock = threading.Lock()
        self._clients: dict[int, _Client] = {}
        self._subscribed = threading.Event()
        self._server: Any = None
        self._bound_port: int | None = None
        self._context: Any = None
        self._channels: dict[str, Any] = {}
        self._topic_of: dict[int, str] = {}
        self._thread: threading.Thread | None = None
        self._closing = threading.Event()
        self._offset_ns: int | None = None
        self._first_daq = self._last_daq = 0
        self._first_wall: float | None = None
        self._held: list[tuple[str, bytes, int]] = []
        #: messages handed over but not streamed (queue full, or the view failed), per topic
        self.not_streamed: dict[str, int] = {}
        #: messages the view streamed, per topic (whether or not any client was subscribed)
        self.streamed: dict[str, int] = {}
        #: the first failure of the view, in words (None: none)
        self.failure: str | None = None
        self.sdk_warnings: list[str] = []
        self._log_handler: _SdkLog | None = None
        self._closed_report: dict[str, str] | None = None

    # --- lifecycle -------------------------------------------------------------------------------

    @property
    def port(self) -> int:
        """The port the server is bound to (the one the system chose for port 0)."""
        return self._bound_port if self._bound_port is not None else self.requested_port

    @property
    def address(self) -> str:
        """``ws://HOST:PORT`` (an IPv6 address in brackets), what a client connects to."""
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"ws://{host}:{self.port}"

    def start(self) -> LiveServer:
        """Bind the server and advertise the channels; ``ConfigError`` (exit 2) when the SDK is
        missing or the address cannot be bound (the port in use, a host not of this machine)."""
        foxglove = require_sdk()
        from foxglove import Channel, Context, Schema

        self._log_handler = _SdkLog(self)
        for name in _SDK_LOGGERS:
            sdk_logger = logging.getLogger(name)
            sdk_logger.addHandler(self._log_handler)
            sdk_logger.propagate = False
        context = Context()
        try:
            self._server = foxglove.start_server(
                name=self.name,
                host=self.host,
                port=self.requested_port,
                context=context,
                server_listener=_Listener(self),
                message_backlog_size=self.backlog,
            )
        except Exception as exc:  # the SDK raises RuntimeError("FoxgloveError: ...")
            self._unhook_logging()
            why = str(exc).removeprefix("FoxgloveError: ")
            if "in use" in why:
                raise ConfigError(
                    f"cannot start the live view on {self.host}:{self.requested_port}: {why}",
                    field="--live-port",
                    value=self.requested_port,
                    hint="choose another --live-port (0 picks a free one), or stop what uses it",
                ) from None
            raise ConfigError(
                f"cannot start the live view on {self.host}:{self.requested_port}: {why}",
                field="--live-host",
                value=self.host,
                hint="an address of this computer: 127.0.0.1 (this computer only), 0.0.0.0 "
                "(every network it is on), or one of its own addresses",
            ) from None
        self._context = context
        self._bound_port = int(self._server.port)
        sample_meta = {
            "units": json.dumps(SAMPLE_UNITS),
            "sign_convention": SIGN_CONVENTION,
            "time": TIME_CONVENTION,
            "missing": "a missing or dropped-out sensor reads NaN",
        }
        schema = Schema(
            name=SAMPLE_SCHEMA_NAME, encoding="ros2msg", data=SAMPLE_SCHEMA_TEXT.encode()
        )
        topics: list[tuple[str, Any, str, dict[str, str]]] = [
            (SAMPLES_TOPIC, schema, "cdr", sample_meta)
        ]
        if self.every:
            decimated = dict(sample_meta)
            decimated["decimation"] = (
                f"every {self.every}th sample (seq a multiple of {self.every}): "
                f"{self.rate_hz / self.every:g} Hz of {self.rate_hz:g} Hz, not filtered"
            )
            topics.append((DECIMATED_TOPIC, schema, "cdr", decimated))
        for topic in (SEGMENTS_TOPIC, EVENTS_TOPIC, COMMANDS_TOPIC):
            schema_name, json_schema = json_channel_schema(topic)
            topics.append(
                (
                    topic,
                    Schema(
                        name=schema_name,
                        encoding="jsonschema",
                        data=json.dumps(json_schema).encode(),
                    ),
                    "json",
                    {
                        "units": json.dumps(json_channel_units(topic)),
                        "time": TIME_CONVENTION,
                    },
                )
            )
        for topic, topic_schema, encoding, meta in topics:
            channel = Channel(
                topic,
                schema=topic_schema,
                message_encoding=encoding,
                context=context,
                metadata=meta,
            )
            self._channels[topic] = channel
            self._topic_of[int(channel.id())] = topic
        self._thread = threading.Thread(target=self._run, name="rigctl-live", daemon=True)
        self._thread.start()
        return self

    def wait_for_client(self, timeout_s: float) -> bool:
        """Wait up to ``timeout_s`` for a client to subscribe to the samples (or the decimated
        samples); True if one did."""
        return self._subscribed.wait(timeout_s)

    def close(self, timeout_s: float = DRAIN_S) -> dict[str, dict[str, str]]:
        """Send what is queued (up to ``timeout_s``), then return the metadata for the run file:
        the ``live`` record (the address, the backlog, what was streamed and not, and each
        client's messages per topic). Idempotent."""
        if self._closed_report is not None:
            return {"live": self._closed_report}
        self._closing.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
            if self._thread.is_alive():
                self._fail(f"the live view did not finish sending within {timeout_s:g} s")
        with self._lock:
            left = self._queue.qsize()
            while True:
                try:
                    kind, _, payload = self._queue.get_nowait()
                except queue.Empty:
                    break
                n = len(payload) if kind == "samples" else 1
                self._count(self.not_streamed, _TOPICS[kind], n)
            clients = {
                str(c.id): {"subscribed_utc": c.subscribed_utc, "messages": dict(c.sent)}
                for c in self._clients.values()
            }
        if left:
            self._fail(f"{left} blocks were still queued when the run ended")
        record = {
            "address": self.address,
            "backlog_messages": str(self.backlog),
            "decimated": f"{DECIMATED_TOPIC}: every {self.every}th sample" if self.every else "",
            "streamed": json.dumps(self.streamed),
            "not_streamed": json.dumps(self.not_streamed),
            "clients": str(len(clients)),
            "messages_per_client": json.dumps(clients),
            "failure": self.failure or "",
            "sdk_warnings": json.dumps(self.sdk_warnings[:20]),
        }
        self._closed_report = record
        return {"live": record}

    def stop(self, linger_s: float | None = None) -> None:
        """Close the server, after ``linger_s`` (default: see ``LINGER_S``) if a client is still
        subscribed, so that its backlog can empty. Idempotent; never raises."""
        self.close()
        server, self._server = self._server, None
        if server is None:
            return
        with self._lock:
            subscribed = any(c.subscribed for c in self._clients.values())
        if linger_s is None:
            linger_s = min(max(LINGER_S, self._ahead_s()), LINGER_MAX_S) if subscribed else 0.0
        if linger_s > 0:
            time.sleep(linger_s)
        try:
            server.stop()
        except Exception as exc:
            self._fail(f"stopping the server failed: {exc}")
        self._unhook_logging()

    def _ahead_s(self) -> float:
        """How far the stream ran ahead of the wall clock [s]: DAQ time streamed minus the wall
        time since the first sample (0 for a bench at real time)."""
        if self._first_wall is None:
            return 0.0
        return (self._last_daq - self._first_daq) * 1e-9 - (time.monotonic() - self._first_wall)

    def report(self) -> list[str]:
        """The view in a few lines for the run summary."""
        record = self.close()["live"]
        clients = json.loads(record["messages_per_client"])
        lines = [f"live view {record['address']}: {len(clients)} client(s)"]
        for cid, info in clients.items():
            sent = info["messages"]
            detail = ", ".join(f"{n} {topic}" for topic, n in sorted(sent.items()))
            lines.append(f"  client {cid}: {sum(sent.values())} messages ({detail or 'none'})")
        missed = sum(self.not_streamed.values())
        if missed:
            lines.append(f"  {missed} messages not streamed (the run's file has them all)")
        if self.failure:
            lines.append(f"  warning: {self.failure}")
        return lines

    # --- hand-over from the run loop (never blocks, never raises) -----------------------------

    def write_samples(self, block: np.ndarray, host_time_ns: np.ndarray) -> None:
        if len(block):
            self._put("samples", np.asarray(host_time_ns)[:1].copy(), np.array(block, copy=True))

    def write_segment(self, record: Mapping[str, Any]) -> None:
        self._put("segment", None, dict(record))

    def write_event(self, record: Mapping[str, Any]) -> None:
        self._put("event", None, dict(record))

    def write_command(self, record: Mapping[str, Any]) -> None:
        self._put("command", None, dict(record))

    def _put(self, kind: str, extra: Any, payload: Any) -> None:
        try:
            if self.failure is None and not self._closing.is_set():
                self._queue.put_nowait((kind, extra, payload))
                return
        except queue.Full:
            self._fail(
                f"the live view fell behind the run ({QUEUE_BLOCKS} blocks queued); "
                "what it cannot take is not streamed"
            )
        except Exception as exc:  # nothing of the view may reach the run loop
            self._fail(f"{type(exc).__name__}: {exc}")
        n = len(payload) if kind == "samples" else 1
        with self._lock:
            self._count(self.not_streamed, _TOPICS[kind], n)

    # --- the sending thread ----------------------------------------------------------------------

    def _run(self) -> None:
        while True:
            try:
                item = self._queue.get(timeout=0.05)
            except queue.Empty:
                if self._closing.is_set():
                    self._flush_held(time.time_ns())
                    return
                continue
            kind, extra, payload = item
            try:
                if kind == "samples":
                    self._send_samples(payload, extra)
                else:
                    self._send_json(_TOPICS[kind], payload)
            except Exception as exc:
                n = len(payload) if kind == "samples" else 1
                with self._lock:
                    self._count(self.not_streamed, _TOPICS[kind], n)
                self._fail(f"sending failed: {type(exc).__name__}: {exc}")
                self._discard()
                return

    def _discard(self) -> None:
        """After a failure: count what is queued as not streamed (the run goes on)."""
        while True:
            try:
                kind, _, payload = self._queue.get_nowait()
            except queue.Empty:
                return
            n = len(payload) if kind == "samples" else 1
            with self._lock:
                self._count(self.not_streamed, _TOPICS[kind], n)

    def _send_samples(self, block: np.ndarray, host_first: np.ndarray) -> None:
        daq = block["daq_time_ns"].astype(np.int64)
        if self._offset_ns is None:
            offset = None if self.time_base is None else self.time_base()
            self._offset_ns = int(host_first[0]) - int(daq[0]) if offset is None else int(offset)
            self._first_daq, self._first_wall = int(daq[0]), time.monotonic()
            self._flush_held(None)
        self._last_daq = int(daq[-1])
        times = daq + self._offset_ns
        self._log_samples(SAMPLES_TOPIC, block, times)
        if self.every:
            keep = block["seq"] % self.every == 0
            if keep.any():
                self._log_samples(DECIMATED_TOPIC, block[keep], times[keep])

    def _log_samples(self, topic: str, block: np.ndarray, times: np.ndarray) -> None:
        channel = self._channels[topic]
        n = len(block)
        if channel.has_sinks():  # someone is subscribed: only then is there work
            payload = np.empty(n, dtype=_PAYLOAD_DTYPE)
            payload["cdr"] = _CDR_HEADER_U32
            payload["sample"] = block
            raw = payload.tobytes()
            size = _PAYLOAD_DTYPE.itemsize
            log = channel.log
            for i, t in enumerate(times.tolist()):
                log(raw[i * size : (i + 1) * size], log_time=t)
        self._sent(channel, topic, n)

    def _send_json(self, topic: str, record: dict[str, Any]) -> None:
        data = encode_json(record, topic)
        daq = record.get("daq_time_ns")
        daq_ns = int(daq) if isinstance(daq, (int, np.integer)) else 0
        if self._offset_ns is None:
            self._held.append((topic, data, daq_ns))
            return
        self._log_json(topic, data, daq_ns + self._offset_ns)

    def _flush_held(self, now_ns: int | None) -> None:
        """Send the records that waited for the first sample; with ``now_ns`` (no sample came),
        on the host clock of now."""
        held, self._held = self._held, []
        for topic, data, daq_ns in held:
            offset = self._offset_ns if self._offset_ns is not None else now_ns
            assert offset is not None
            try:
                self._log_json(topic, data, max(0, daq_ns + offset))
            except Exception as exc:
                self._fail(f"sending failed: {type(exc).__name__}: {exc}")
                return

    def _log_json(self, topic: str, data: bytes, log_time: int) -> None:
        channel = self._channels[topic]
        channel.log(data, log_time=log_time)
        self._sent(channel, topic, 1)

    def _sent(self, channel: Any, topic: str, n: int) -> None:
        cid = int(channel.id())
        with self._lock:
            self._count(self.streamed, topic, n)
            for client in self._clients.values():
                if cid in client.subscribed:
                    self._count(client.sent, topic, n)

    # --- bookkeeping -----------------------------------------------------------------------------

    @staticmethod
    def _count(table: dict[str, int], topic: str, n: int) -> None:
        table[topic] = table.get(topic, 0) + n

    def _subscribe(self, client_id: int, channel_id: int, on: bool) -> None:
        from datetime import UTC, datetime

        with self._lock:
            client = self._clients.get(client_id)
            if client is None:
                client = _Client(client_id, datetime.now(UTC).isoformat(timespec="milliseconds"))
                self._clients[client_id] = client
            if on:
                client.subscribed.add(channel_id)
            else:
                client.subscribed.discard(channel_id)
        if on and self._topic_of.get(channel_id) in (SAMPLES_TOPIC, DECIMATED_TOPIC):
            self._subscribed.set()

    def _sdk_warning(self, text: str) -> None:
        with self._lock:
            if len(self.sdk_warnings) < 100:
                self.sdk_warnings.append(text)

    def _fail(self, text: str) -> None:
        """The first failure of the view: kept, and said once; the run goes on."""
        with self._lock:
            if self.failure is not None:
                return
            self.failure = text
        if self._warn is not None:
            with contextlib.suppress(Exception):
                self._warn(f"live view: {text}; the recording goes on")

    def _unhook_logging(self) -> None:
        if self._log_handler is None:
            return
        for name in _SDK_LOGGERS:
            sdk_logger = logging.getLogger(name)
            sdk_logger.removeHandler(self._log_handler)
            sdk_logger.propagate = True
        self._log_handler = None


_TOPICS = {
    "samples": SAMPLES_TOPIC,
    "segment": SEGMENTS_TOPIC,
    "event": EVENTS_TOPIC,
    "command": COMMANDS_TOPIC,
}


# --- the Foxglove layout (docs/foxglove-layout.json) ---------------------------------------------

#: the user script of the layout's event log: Foxglove's Log panel shows ``foxglove.Log``
#: messages, so each ``/rig/events`` record becomes one (severity info/warning/error -> the log
#: level of the same name, the event's kind as the log's name); it runs in the app, on the live
#: stream and on a recorded file alike
_EVENT_LOG_SCRIPT = """\
// /rig/events as log messages for the Log panel (rigctl's Foxglove layout)
import { Input } from "./types";
import { Log } from "@foxglove/schemas";

export const inputs = ["/rig/events"];
export const output = "/foxglove_script/rig_events_log";

// rigctl's severities as foxglove.Log levels (INFO 2, WARNING 3, ERROR 4; UNKNOWN 0)
const LEVELS: Record<string, Log["level"]> = { info: 2, warning: 3, error: 4 };

export default function script(event: Input<"/rig/events">): Log {
  const e = event.message;
  return {
    timestamp: event.receiveTime,
    level: LEVELS[String(e.severity)] ?? 0,
    message: String(e.message),
    name: String(e.kind),
    file: "",
    line: 0,
  };
}
"""
EVENT_LOG_TOPIC = "/foxglove_script/rig_events_log"


def foxglove_layout() -> str:
    """The Foxglove layout of ``docs/foxglove-layout.json`` (JSON text), made with the
    foxglove-sdk's layout classes: time plots of force [N], the five pressures [Pa], the CVV
    current [A], and displacement with its setpoint [m]; the F–D loop (force against displacement,
    an XY plot); the event log (``/rig/events`` through a user script into a Log panel); the
    latest segment marker. It reads ``/rig/samples``: on a slow link, replace that topic with
    ``/rig/samples/decimated`` (``--live-rate``) in the panels' settings."""
    import foxglove.layouts as fl

    s = SAMPLES_TOPIC

    def time_plot(title: str, label: str, series: list[tuple[str, str]]) -> Any:
        return fl.PlotPanel(
            title=title,
            config=fl.PlotConfig(
                paths=[fl.PlotSeries(value=f"{s}.{name}", label=text) for name, text in series],
                x_axis_val="timestamp",
                y_axis_label=label,
                show_legend=True,
                legend_display="top",
                is_synced=True,
                time_window_mode="automatic",
            ),
        )

    force = time_plot("Force", "force [N]", [("force", "force [N], + compression")])
    pressures = time_plot(
        "Pressures",
        "pressure [Pa], gauge",
        [
            ("p_strut", "strut [Pa]"),
            ("p_acc1_oil", "accumulator 1 oil [Pa]"),
            ("p_acc1_gas", "accumulator 1 gas [Pa]"),
            ("p_acc2_oil", "accumulator 2 oil [Pa]"),
            ("p_acc2_gas", "accumulator 2 gas [Pa]"),
        ],
    )
    current = time_plot("CVV current", "current [A]", [("cvv_current", "CVV current [A]")])
    displacement = time_plot(
        "Displacement",
        "displacement [m]",
        [("displacement", "LVDT [m], + compression"), ("setpoint", "setpoint [m]")],
    )
    force_displacement = fl.PlotPanel(
        title="F–D",
        config=fl.PlotConfig(
            paths=[fl.PlotSeries(value=f"{s}.force", label="force [N]", show_line=True)],
            x_axis_val="custom",
            x_axis_path=fl.PlotXAxisPath(value=f"{s}.displacement"),
            x_axis_label="displacement [m], + compression",
            y_axis_label="force [N], + compression",
            time_range="all",
            show_legend=False,
        ),
    )
    event_log = fl.LogPanel(
        title="Events",
        config=fl.LogConfig(
            topic_to_render=EVENT_LOG_TOPIC,
            show_level=True,
            show_time=True,
            show_name=True,
        ),
    )
    segment = fl.RawMessagesPanel(
        title="Segment",
        config=fl.RawMessagesConfig(topic_path=SEGMENTS_TOPIC, expansion="all"),
    )
    layout = fl.Layout(
        content=fl.SplitContainer(
            direction="row",
            items=[
                fl.SplitItem(
                    proportion=3,
                    content=fl.SplitContainer(
                        direction="column",
                        items=[
                            fl.SplitItem(content=force),
                            fl.SplitItem(content=pressures),
                            fl.SplitItem(content=current),
                            fl.SplitItem(content=displacement),
                        ],
                    ),
                ),
                fl.SplitItem(
                    proportion=2,
                    content=fl.SplitContainer(
                        direction="column",
                        items=[
                            fl.SplitItem(proportion=3, content=force_displacement),
                            fl.SplitItem(proportion=2, content=event_log),
                            fl.SplitItem(proportion=1, content=segment),
                        ],
                    ),
                ),
            ],
        ),
        user_scripts={
            "rig-events-log": fl.UserScript(
                name="rigctl events as log", source_code=_EVENT_LOG_SCRIPT
            )
        },
    )
    return json.dumps(json.loads(layout.to_json()), indent=2, ensure_ascii=False) + "\n"


if __name__ == "__main__":  # python -m rigctl.recording.live > docs/foxglove-layout.json
    import sys

    sys.stdout.write(foxglove_layout())

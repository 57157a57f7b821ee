"""The simulated bench: a backend that behaves like the Schenck rig with a strut in it.

``SimRig`` is a real backend, not a flag: it implements ``RigBackend`` with its own DAQ clock and
runs, block by block (one ``poll`` advances ``block_s`` of DAQ time, 50 ms by default):

1. the trajectory interpolator: submitted segments executed back to back with the one
   trapezoidal profile of ``rigctl.rig.trajectory``; each segment occupies a whole number of DAQ
   samples, ``[start, start + ceil(duration · rate))``, and its ``segment_start`` and
   ``segment_end`` events are stamped with the DAQ times of those two sample instants (so one
   segment's end is the next one's start). CVV current and valve states switch at the segment's
   first sample; a ``SegmentAction`` switches them at the first sample at which the setpoint has
   passed its position;
2. the CVV current driver (``rigctl.rig._coil``, ``[sim.coil]``): the coil current lags the
   command by L/R, with PWM ripple and monitor noise; the ``cvv_current`` sample field is that
   *measured* current (the commands channel keeps the set point). The CVV (``rigctl.rig._cvv``,
   ``[sim.cvv]``): the spool lags the current, and the real area curve is not eq. 4.3;
3. actuator and strut. With any of ``[sim.blowoff]``, ``[sim.valve_block]`` or
   ``[sim.actuator]`` on (the packaged rig: all), the bench's own compiled loop
   (``rigctl.rig._bench_strut``): a valve-controlled actuator with moving mass, oil column,
   force rating and end stops, coupled sub-step by sub-step to a strut with a compressible
   strut chamber and poppet blow-off plates, on the reference model's gas spring and friction
   with the rig file's *true* parameters (``[sim.truth]``). Otherwise the servo of
   ``rigctl.rig._servo`` (the strut force of the previous block) and
   ``rigctl.model.strut.StrutModel`` with the true parameters, driven by the current at which
   eq. 4.3 gives the real area (with every effect off: the reference model exactly);
4. the sensors (``rigctl.rig._sensors``): offset, analogue low-pass, noise, 16-bit ADC,
   calibration; unfitted channels read NaN;
5. injected faults (``rigctl.rig._faults``, ``--fault SPEC``).

Time: sample ``k`` (counted from ``open``) is at exactly ``k · 1e9 / rate`` ns, in integers;
nothing in the physics reads the wall clock. By default the bench runs as fast as the computer
allows; ``realtime=True`` paces it to the wall clock (then ``poll`` waits for samples to "arrive").
The DAQ streams from ``arm`` on, and keeps streaming after ``safe_state`` (the actuator is
decelerating and then holding: that is worth recording) until ``close``. The safe state's
setpoint starts at the actuator's true position, with the velocity setpoint and actuator share
(the smaller of the two when they agree in sign, else none), and decelerates at the rig file's
``accel_max`` to a stop (clipped to the stroke), where the servo holds it: an actuator that
lagged behind its setpoint, or was pushed back beyond its force rating, is neither sent on to
where the setpoint had got nor carried further by the push.

The load cell reads the strut's force (its chamber pressure times the piston area, plus seal
friction), which is what the strut pushes on the actuator, not the actuator's own force. An
over-pressure excursion can make it read more than the actuator's rating (45 MPa on the
prototype's 8.04 cm² piston: 36 kN on a 25 kN actuator); the actuator's force then sits at its
rating (the relief of its load pressure, every sub-step) and the difference pushes it back into
rebound, ``m_a·ẍ = F_act − F_strut``, until the excursion passes and the servo brings it to the
stop. Tests read the actuator's force as ``last_actuator_force(_peak)``.

Sign convention: displacement, velocity and force positive in compression. Valve states: a
``TrajectorySegment``'s ``valve1``/``valve2`` are the *open* states (True = that accumulator is
connected); the sample fields ``valve1``/``valve2`` are the *coil* commands (1 = energised), as
the recording schema says. Valve 1 is normally open, valve 2 normally closed, so the safe state
(valve 1 open, valve 2 closed, CVV 0 A) is both coils 0.

Determinism: everything random (sensor noise, which samples a ``lost-samples`` fault drops) comes
from ``numpy.random.SeedSequence(seed)``; the same seed, rig file, faults and segments give the
same samples bit for bit at the same block size. Noise is drawn sample by sample, so it does not
depend on the block size; the servo's view of the strut force and a gas leak are updated once
per block, so those do (by far less than the noise).
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from fractions import Fraction
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
from numba import njit

from rigctl.errors import RigError
from rigctl.recording.schema import (
    FLAG_DROPOUT,
    FLAG_FAULT,
    FLAG_LIMIT,
    FLAG_STUCK,
    PRESSURE_FIELDS,
    SAMPLE_DTYPE,
    empty_samples,
)
from rigctl.rig._coil import CoilDriver
from rigctl.rig._cvv import CvvValve
from rigctl.rig._faults import (
    FAULT_KINDS,
    GRAMMAR_HELP,
    SENSOR_CHANNELS,
    Fault,
    parse_fault,
    parse_faults,
)
from rigctl.rig._sensors import SensorBank
from rigctl.rig._servo import Servo
from rigctl.rig.base import RigBackend, RigEvent, TelemetryBlock, TrajectorySegment
from rigctl.rig.config import RigConfig
from rigctl.rig.trajectory import Motion, profile

if TYPE_CHECKING:
    from rigctl.rig import BackendOptions

__all__ = ["FAULT_KINDS", "GRAMMAR_HELP", "Fault", "SimRig", "parse_fault", "parse_faults"]

#: DAQ time one fast-mode poll advances [s] (the ~10–50 ms a real gateway would batch)
DEFAULT_BLOCK_S = 0.05
#: in real-time mode a poll waits until at least this much DAQ time has accumulated [s]
_REALTIME_MIN_BLOCK_S = 0.01
#: longest stretch one real-time poll catches up in one go [s]
_REALTIME_MAX_BLOCK_S = 0.25
#: a second's worth of nanoseconds
_NS = 1_000_000_000
#: samples of a segment's setpoint evaluated in one go (the profile costs per call, not per
#: sample; about a second at 2 kHz)
_SETPOINT_CHUNK = 2048


#: the sample layout ``_pack_block`` writes, field by field (rigctl.recording.schema)
_PACKED_FIELDS = (
    "daq_time_ns",
    *SENSOR_CHANNELS,
    "setpoint",
    "cvv_current",
    "seq",
    "valve1",
    "valve2",
    "flags",
)
if SAMPLE_DTYPE.names != _PACKED_FIELDS or SENSOR_CHANNELS[2:] != PRESSURE_FIELDS:
    raise ImportError(f"rigctl.rig.sim packs {_PACKED_FIELDS}; the schema has {SAMPLE_DTYPE.names}")
#: the DAQ's limit flag: entries of ``SimRig._limits``
_L_FORCE, _L_X_MAX, _L_X_MIN, _L_CURRENT, _L_PRESSURE = range(5)


@njit(cache=True)
def _pack_block(
    block: np.ndarray,
    t_ns: np.ndarray,
    k0: int,
    readings: np.ndarray,
    setpoint: np.ndarray,
    current: np.ndarray,
    valve1_open: np.ndarray,
    valve2_open: np.ndarray,
    flags: np.ndarray,
    limits: np.ndarray,
) -> None:
    """Fill every field of the sample records ``block`` (``SAMPLE_DTYPE``): the readings (rows in
    ``SENSOR_CHANNELS`` order), setpoint, measured current, sequence counter, the SV10 *coil*
    commands (valve 1 is energised to close it, valve 2 to open it) and ``flags`` with the DAQ's
    own limit flag added: a reading beyond the rig file's limits (NaN is beyond none)."""
    for i in range(block.shape[0]):
        s = block[i]
        x = readings[0, i]
        f = readings[1, i]
        s.daq_time_ns = t_ns[i]
        s.displacement = x
        s.force = f
        s.p_strut = readings[2, i]
        s.p_acc1_oil = readings[3, i]
        s.p_acc1_gas = readings[4, i]
        s.p_acc2_oil = readings[5, i]
        s.p_acc2_gas = readings[6, i]
        s.setpoint = setpoint[i]
        s.cvv_current = current[i]
        s.seq = np.uint32((k0 + i) & 0xFFFFFFFF)
        s.valve1 = np.uint8(0 if valve1_open[i] else 1)
        s.valve2 = np.uint8(1 if valve2_open[i] else 0)
        p_max = -np.inf
        for row in range(2, 7):
            if readings[row, i] > p_max:
                p_max = readings[row, i]
        over = (
            abs(f) > limits[_L_FORCE]
            or x > limits[_L_X_MAX]
            or x < limits[_L_X_MIN]
            or current[i] > limits[_L_CURRENT]
            or p_max > limits[_L_PRESSURE]
        )
        s.flags = flags[i] | np.uint8(FLAG_LIMIT) if over else flags[i]


class StrutLike(Protocol):
    """What the bench needs of a strut model (``rigctl.model.strut.StrutModel``)."""

    def initial_state(self, valve1: bool = True, valve2: bool = False) -> Any: ...

    def run(
        self,
        state: Any,
        t: np.ndarray,
        x: np.ndarray,
        current: np.ndarray,
        valve1: np.ndarray,
        valve2: np.ndarray,
        v: np.ndarray | None = None,
    ) -> tuple[Any, Any]: ...


@dataclass
class _Running:
    """The segment being executed."""

    segment: TrajectorySegment
    profile: Motion
    start_k: int
    end_k: int
    #: (sample index, cvv, valve1 open, valve2 open) of each action, in time order
    actions: list[tuple[int, float, bool, bool]]
    #: setpoint and setpoint velocity from sample ``cache_k`` on, evaluated a chunk at a time
    cache_k: int = 0
    cache_sp: np.ndarray = field(default_factory=lambda: np.zeros(0))
    cache_v: np.ndarray = field(default_factory=lambda: np.zeros(0))


def _default_model(config: RigConfig) -> StrutLike:
    from rigctl.model.strut import StrutModel

    model: StrutLike = StrutModel(config.sim_truth)
    return model


class SimRig(RigBackend):
    """The simulated bench (see the module docstring)."""

    name = "sim"
    queue_depth = 4
    accepts = frozenset({"seed", "realtime", "faults"})

    def __init__(
        self,
        config: RigConfig,
        *,
        seed: int | None = None,
        realtime: bool = False,
        faults: Iterable[str | Fault] = (),
        block_s: float = DEFAULT_BLOCK_S,
        model: StrutLike | None = None,
    ) -> None:
        super().__init__(config)
        self.seed = config.sim_seed if seed is None else int(seed)
        if self.seed < 0:
            raise RigError("the seed must not be negative", field="--seed", value=seed)
        self.realtime = realtime
        self.faults = parse_faults(faults)
        if not 1e-3 <= block_s <= 1.0:
            raise RigError("block length out of range", value=block_s, allowed="0.001-1 s")
        self.rate = float(config.daq_rate_hz)
        # sample k is at k * _NS / rate ns exactly: keep the period as a fraction
        period = Fraction(_NS) / Fraction(self.rate).limit_denominator(1000)
        self._period_num = period.numerator
        self._period_den = period.denominator
        self.dt = 1.0 / self.rate
        self._block_n = max(1, round(block_s * self.rate))
        self._model_override = model
        self._state = "new"  # new | open | armed | safe | closed
        self._reset()

    @classmethod
    def from_options(cls, config: RigConfig, options: BackendOptions) -> SimRig:
        """``--seed`` (default: the rig file's ``[sim] seed``), ``--realtime``, ``--fault``."""
        return cls(
            config, seed=options.seed, realtime=bool(options.realtime), faults=options.faults
        )

    # --- lifecycle -------------------------------------------------------------------------

    def _reset(self) -> None:
        cfg = self.config
        self._k = 0
        self._arm_k: int | None = None
        self._queue: deque[TrajectorySegment] = deque()
        self._running: _Running | None = None
        #: position the setpoint holds when no segment runs, and the x0 of the next one
        self._hold = 0.0
        #: safe-state deceleration: (start k, start position, start velocity)
        self._stop: tuple[int, float, float] | None = None
        self._last_sp = 0.0
        self._last_sp_v = 0.0
        self._cvv = 0.0
        self._v1 = True
        self._v2 = False
        self._events: list[RigEvent] = []
        self._last_force = 0.0
        self._servo = Servo(
            dt=self.dt,
            bandwidth_hz=cfg.actuator.servo_bandwidth_hz,
            force_max=cfg.actuator.force_max_N,
            velocity_max=cfg.actuator.velocity_max_m_s,
            stroke=(cfg.actuator.stroke_min_m, cfg.actuator.stroke_max_m),
        )
        eff = cfg.sim_effects
        self._use_bench = self._model_override is None and (
            eff.blowoff is not None or eff.valve_block is not None or eff.actuator is not None
        )
        self._bench: Any = None
        lim = cfg.limits
        self._limits = np.empty(5)
        self._limits[_L_FORCE] = lim.force_max_N
        self._limits[_L_X_MAX] = lim.displacement_max_m
        self._limits[_L_X_MIN] = lim.displacement_min_m
        # the measured current: ripple and noise within the plausibility bound
        self._limits[_L_CURRENT] = lim.cvv_current_max_A + cfg.plausibility.current_error_A
        self._limits[_L_PRESSURE] = lim.pressure_max_Pa
        #: the actuator's own force over the last block [N] (bench loop only; tests read it):
        #: at each sample, and the largest in magnitude over each sample's sub-steps
        self.last_actuator_force = np.zeros(0)
        self.last_actuator_force_peak = np.zeros(0)
        self._coil = CoilDriver(eff.coil, self.rate) if eff.coil is not None else None
        # the spawned streams 0 and 1 are those of a bench without the later ones
        seeds = np.random.SeedSequence(self.seed).spawn(4)
        self._noise_rng = np.random.default_rng(seeds[0])
        self._loss_rng = np.random.default_rng(seeds[1])
        self._coil_rng = np.random.default_rng(seeds[2])
        self._spike_rng = np.random.default_rng(seeds[3])
        self._sensors = SensorBank([cfg.sensors[name] for name in SENSOR_CHANNELS], self.rate)
        self._fault_started = [False] * len(self.faults)
        self._stuck_values: dict[int, float] = {}
        self._leak_m0: dict[int, float] = {}
        self._wall0 = 0.0
        self._wall_k0 = 0

    def open(self) -> None:
        if self._state == "closed":
            raise RigError("the simulated bench was closed; make a new one")
        if self._state != "new":
            return
        from rigctl.model.damping import damping_params

        self._cvv_valve = CvvValve(
            self.config.sim_effects.cvv, damping_params(self.config.sim_truth), self.rate
        )
        if self._use_bench:
            from rigctl.rig._bench_strut import BenchStrut

            self._bench = BenchStrut(self.config)
        else:
            self._model = (
                self._model_override
                if self._model_override is not None
                else _default_model(self.config)
            )
            self._strut = self._model.initial_state(valve1=True, valve2=False)
        self._state = "open"
        self._wall0 = time.monotonic()

    def arm(self) -> None:
        if self._state in ("new", "closed"):
            raise RigError("the simulated bench is not open", hint="call open() first")
        if self._state == "armed":
            return
        self._stop = None
        x_now = self._bench.x if self._use_bench else self._servo.x
        self._hold = self._last_sp if self._arm_k is not None else x_now
        self._last_sp = self._hold
        if self._arm_k is None:
            self._arm_k = self._k
        self._state = "armed"
        self._wall0 = time.monotonic()
        self._wall_k0 = self._k
        self._event("state", "armed: servo on, tracking the current position")

    def submit(self, segment: TrajectorySegment) -> None:
        if self._state != "armed":
            raise RigError("segments can be submitted only to an armed bench", value=self._state)
        if len(self._queue) >= self.queue_depth:
            raise RigError(
                "segment queue full",
                value=len(self._queue) + 1,
                allowed=f"at most {self.queue_depth} queued",
            )
        self._queue.append(segment)

    @property
    def queued(self) -> int:
        """Segments submitted and not yet started."""
        return len(self._queue)

    @property
    def busy(self) -> bool:
        """A segment is executing or waiting."""
        return self._running is not None or bool(self._queue)

    def safe_state(self, reason: str) -> None:
        if self._state != "armed":
            # never armed, already safe or closed: nothing moves, nothing to do
            if self._state == "open":
                self._state = "safe"
            return
        # armed: decelerate the setpoint from where it is, at the actuator's acceleration limit
        self._queue.clear()
        if self._running is not None:
            self._event(
                "segment_end",
                f"segment {self._running.segment.index} cut short by the safe state",
                severity="warning",
                data={"index": self._running.segment.index, "completed": False},
            )
            self._running = None
        # decelerate from where the actuator *is* and how fast it moves, not from the setpoint:
        # an actuator held back (at its force rating, say) must not lurch to a setpoint ahead
        # and only the motion setpoint and actuator share: one pushed back against its
        # setpoint is held where it is
        x_act, v_act = self.actuator_state
        v_sp = self._last_sp_v
        v0 = math.copysign(min(abs(v_act), abs(v_sp)), v_sp) if v_act * v_sp > 0.0 else 0.0
        self._stop = (self._k, x_act, v0)
        self._cvv, self._v1, self._v2 = 0.0, True, False
        self._state = "safe"
        self._event(
            "state",
            f"safe state: actuator held, CVV 0 A, SV10 de-energised ({reason})",
            data={"reason": reason},
        )

    @property
    def actuator_state(self) -> tuple[float, float]:
        """The actuator's true position [m] and velocity [m/s] at the last sample."""
        if self._use_bench and self._bench is not None:
            return self._bench.x, self._bench.v
        return self._servo.x, self._servo.v

    def close(self) -> None:
        self._state = "closed"

    def info(self) -> dict[str, str]:
        if self._model_override is not None:
            strut = type(self._model_override).__name__
        elif self._use_bench:
            strut = "rigctl.rig._bench_strut.BenchStrut(sim_truth, sim effects)"
        else:
            strut = "rigctl.model.strut.StrutModel(sim_truth)"
        effects = {f"sim.{k}": v for k, v in self.config.sim_effects.metadata().items()}
        return {
            "backend": self.name,
            "seed": str(self.seed),
            "realtime": str(self.realtime).lower(),
            "faults": "; ".join(f.spec for f in self.faults),
            "daq_rate_Hz": f"{self.rate:g}",
            "block_s": f"{self._block_n / self.rate:g}",
            "servo_bandwidth_Hz": f"{self.config.actuator.servo_bandwidth_hz:g}",
            "strut_model": strut,
            "truth_draw_seed": ""
            if self.config.sim_truth_draw_seed is None
            else str(self.config.sim_truth_draw_seed),
        } | effects

    # --- time ------------------------------------------------------------------------------

    def time_ns(self, k: int) -> int:
        """DAQ time of sample ``k`` [ns]."""
        return (k * self._period_num) // self._period_den

    def _times_ns(self, k0: int, n: int) -> np.ndarray:
        k = np.arange(k0, k0 + n, dtype=np.int64)
        return (k * self._period_num) // self._period_den

    def _event(
        self,
        kind: str,
        message: str,
        *,
        k: int | None = None,
        severity: str = "info",
        data: dict[str, Any] | None = None,
    ) -> None:
        self._events.append(
            RigEvent(kind, self.time_ns(self._k if k is None else k), message, severity, data or {})
        )

    # --- poll ------------------------------------------------------------------------------

    def poll(self, timeout_s: float) -> TelemetryBlock:
        if self._state in ("new", "closed"):
            raise RigError("the simulated bench is not open")
        if self._arm_k is None:  # not armed yet: the DAQ is not streaming
            events, self._events = self._events, []
            if self.realtime:
                time.sleep(max(timeout_s, 0.0))
            return TelemetryBlock(empty_samples(0), np.zeros(0, np.int64), events)
        if self._stalled():
            events, self._events = self._events, []
            time.sleep(max(timeout_s, 0.0))
            return TelemetryBlock(empty_samples(0), np.zeros(0, np.int64), events)
        n = self._block_n
        if self.realtime:
            n = self._realtime_wait(timeout_s)
            if n == 0:
                events, self._events = self._events, []
                return TelemetryBlock(empty_samples(0), np.zeros(0, np.int64), events)
        return self._advance(n)

    def _stalled(self) -> bool:
        for i, f in enumerate(self.faults):
            if f.kind == "stall" and self._since_arm_s(self._k) >= f.at_s:
                if not self._fault_started[i]:
                    self._fault_started[i] = True
                    # the bench cannot say it stalled; the event is the injection's record
                    self._event(
                        "fault",
                        f"injected fault: {f.describe()}",
                        severity="warning",
                        data={"injected": True, "fault": f.spec},
                    )
                return True
        return False

    def _realtime_wait(self, timeout_s: float) -> int:
        deadline = time.monotonic() + max(timeout_s, 0.0)
        min_n = max(1, round(_REALTIME_MIN_BLOCK_S * self.rate))
        while True:
            now = time.monotonic()
            due = self._wall_k0 + math.floor((now - self._wall0) * self.rate) - self._k
            if due >= min_n or (due > 0 and now >= deadline):
                return min(due, round(_REALTIME_MAX_BLOCK_S * self.rate))
            if now >= deadline:
                return 0
            wait = (self._k + min_n - self._wall_k0) / self.rate + self._wall0 - now
            time.sleep(max(min(wait, deadline - now), 0.0))

    def _since_arm_s(self, k: int) -> float:
        return 0.0 if self._arm_k is None else (k - self._arm_k) / self.rate

    def _advance(self, n: int) -> TelemetryBlock:
        k0 = self._k
        cfg = self.config
        t_ns = self._times_ns(k0, n)
        sp, sp_v, cvv, v1, v2 = self._trajectory(k0, n)
        t_s = t_ns.astype(np.float64) * 1e-9
        flags = np.zeros(n, np.uint8)
        coil_open = self._coil_open_mask(k0, n)
        if self._coil is not None:
            i_mean, i_measured = self._coil.step(
                cvv, t_s, coil_open, self._coil_rng.standard_normal(n)
            )
        else:
            i_mean = np.where(coil_open, 0.0, cvv)
            i_measured = i_mean
        _, area = self._cvv_valve.step(i_mean)
        self._apply_leaks(k0, n)
        if self._use_bench:
            fault_w, fault_peak = self._over_pressure_profile(k0, n, flags)
            res = self._bench.run(sp, area, v1, v2, fault_w, fault_peak)
            x, force, p_strut = res.x, res.force, res.p_strut
            p_acc1, p_acc2 = res.p_acc1, res.p_acc2
            self.last_actuator_force = res.actuator_force
            self.last_actuator_force_peak = res.actuator_force_peak
        else:
            x, v = self._servo.step(sp, self._last_force)
            eff = cfg.sim_effects
            current = (
                self._cvv_valve.equivalent_current(area)
                if eff.coil is not None or eff.cvv is not None or coil_open.any()
                else cvv
            )
            result, self._strut = self._model.run(self._strut, t_s, x, current, v1, v2, v=v)
            force = np.asarray(result.force, dtype=float)
            p_strut = np.asarray(result.p_strut, dtype=float)
            p_acc1 = np.asarray(result.p_acc1, dtype=float)
            p_acc2 = np.asarray(result.p_acc2, dtype=float)
            force, p_strut = self._apply_over_pressure(k0, n, force, p_strut, flags)
        self._last_force = float(force[-1])
        # rows in SENSOR_CHANNELS order; the oil and gas sides of a floating piston are at
        # the same pressure (its seal friction is not modelled)
        true = np.empty((len(SENSOR_CHANNELS), n))
        for row, values in enumerate((x, force, p_strut, p_acc1, p_acc1, p_acc2, p_acc2)):
            true[row] = values
        # sample-major draw: the noise sequence does not depend on how samples are blocked
        noise = self._noise_rng.standard_normal((n, len(SENSOR_CHANNELS))).T
        post = self._drift_and_spikes(k0, n, true)
        readings = self._sensors.measure(true, noise, post)
        self._apply_sensor_faults(k0, n, readings, flags)
        block = np.empty(n, SAMPLE_DTYPE)
        _pack_block(block, t_ns, k0, readings, sp, i_measured, v1, v2, flags, self._limits)
        self._k = k0 + n
        self._last_sp = float(sp[-1])
        self._last_sp_v = float(sp_v[-1])
        keep = self._lost_mask(k0, n)
        if self.realtime:
            host = np.full(n, time.time_ns(), np.int64)
        else:  # the simulated host receives the block when its last sample is complete
            host = np.full(n, self.time_ns(self._k), np.int64)
        events, self._events = self._events, []
        events.sort(key=lambda e: e.daq_time_ns)
        if keep is not None:
            block, host = block[keep], host[keep]
        if not math.isfinite(self._last_force) or (
            not self._use_bench and abs(self._last_force) > cfg.actuator.force_max_N
        ):
            events.append(
                RigEvent(
                    "fault",
                    self.time_ns(self._k),
                    "actuator at its force rating: it cannot hold the setpoint",
                    "error",
                    {"force_N": self._last_force},
                )
            )
        return TelemetryBlock(block, host, events)

    # --- trajectory ------------------------------------------------------------------------

    def _start_next(self, k: int) -> None:
        seg = self._queue.popleft()
        prof = profile(self._hold, seg)
        n = max(0, math.ceil(prof.duration * self.rate - 1e-9))
        actions = []
        for act in seg.actions:
            t = prof.time_at(act.at_position_m)
            if t is None:
                continue  # the setpoint never passes it (checked by the plan)
            actions.append(
                (k + math.ceil(t * self.rate - 1e-9), act.cvv_current_A, act.valve1, act.valve2)
            )
        actions.sort(key=lambda a: a[0])
        self._running = _Running(seg, prof, k, k + n, actions)
        self._cvv, self._v1, self._v2 = seg.cvv_current_A, seg.valve1, seg.valve2
        self._event(
            "segment_start",
            f"segment {seg.index} started",
            k=k,
            data={"index": seg.index},
        )

    def _trajectory(
        self, k0: int, n: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        sp = np.empty(n)
        sp_v = np.empty(n)
        cvv = np.empty(n)
        v1 = np.empty(n, bool)
        v2 = np.empty(n, bool)
        i = 0
        while i < n:
            k = k0 + i
            if self._running is None and self._state == "armed" and self._queue:
                self._start_next(k)
            run = self._running
            if run is None:
                self._fill_idle(k, sp[i:], sp_v[i:])
                cvv[i:], v1[i:], v2[i:] = self._cvv, self._v1, self._v2
                break
            j = min(n, run.end_k - k0)
            if j > i:
                sp[i:j], sp_v[i:j] = self._setpoint(run, k, k0 + j)
                cvv[i:j], v1[i:j], v2[i:j] = self._cvv, self._v1, self._v2
                while run.actions and run.actions[0][0] < k0 + j:
                    ka, c, a1, a2 = run.actions.pop(0)
                    s = max(ka - k0, i)
                    cvv[s:j], v1[s:j], v2[s:j] = c, a1, a2
                    self._cvv, self._v1, self._v2 = c, a1, a2
                    self._event(
                        "state",
                        f"segment {run.segment.index}: CVV {c:g} A, "
                        f"valve 1 {'open' if a1 else 'closed'}, "
                        f"valve 2 {'open' if a2 else 'closed'}",
                        k=k0 + s,
                        data={"index": run.segment.index, "cvv_current_A": c},
                    )
                i = j
            if k0 + i >= run.end_k:
                self._event(
                    "segment_end",
                    f"segment {run.segment.index} ended",
                    k=run.end_k,
                    data={"index": run.segment.index, "completed": True},
                )
                self._hold = run.profile.target
                self._running = None
        # the actuator cannot be commanded past its stroke (a safe-state stop at speed near an
        # end would otherwise run on by v²/2a)
        act = self.config.actuator
        np.minimum(sp, act.stroke_max_m, out=sp)
        np.maximum(sp, act.stroke_min_m, out=sp)
        return sp, sp_v, cvv, v1, v2

    def _setpoint(self, run: _Running, ka: int, kb: int) -> tuple[np.ndarray, np.ndarray]:
        """Setpoint and its velocity of samples ``[ka, kb)`` of the running segment, from its
        profile evaluated ``_SETPOINT_CHUNK`` samples (or the rest of the segment) at a time."""
        a = ka - run.cache_k
        if a < 0 or kb - run.cache_k > run.cache_sp.shape[0]:
            kc = min(run.end_k, ka + max(kb - ka, _SETPOINT_CHUNK))
            tt = (np.arange(ka, kc) - run.start_k) / self.rate
            run.cache_k = ka
            run.cache_sp = run.profile.position(tt)
            run.cache_v = run.profile.velocity(tt)
            a = 0
        b = a + kb - ka
        return run.cache_sp[a:b], run.cache_v[a:b]

    def _fill_idle(self, k: int, sp: np.ndarray, sp_v: np.ndarray) -> None:
        if self._stop is None:
            sp[:] = self._hold
            sp_v[:] = 0.0
            return
        # safe state: decelerate at the actuator's acceleration limit, then hold
        k_stop, p0, v0 = self._stop
        a = self.config.actuator.accel_max_m_s2
        t_end = abs(v0) / a
        t = np.minimum((np.arange(k, k + sp.shape[0]) - k_stop) / self.rate, t_end)
        sign = math.copysign(1.0, v0)
        sp[:] = p0 + v0 * t - 0.5 * sign * a * t * t
        sp_v[:] = v0 - sign * a * t
        self._hold = float(p0 + v0 * t_end - 0.5 * sign * a * t_end * t_end)

    # --- faults ----------------------------------------------------------------------------

    def _window(self, f: Fault, k0: int, n: int) -> tuple[int, int]:
        """The part [i0, i1) of this block during which fault ``f`` is active."""
        assert self._arm_k is not None
        start = self._arm_k + math.ceil(f.at_s * self.rate - 1e-9)
        end = (
            self._arm_k + math.ceil(f.end_s * self.rate - 1e-9)
            if math.isfinite(f.end_s)
            else k0 + n
        )
        return max(start - k0, 0), max(min(end - k0, n), 0)

    def _start_fault(self, i: int, f: Fault, k: int) -> None:
        if self._fault_started[i]:
            return
        self._fault_started[i] = True
        self._event(
            "fault",
            f"injected fault: {f.describe()}",
            k=k,
            severity="warning",
            data={"injected": True, "fault": f.spec, "kind": f.kind},
        )

    def _apply_leaks(self, k0: int, n: int) -> None:
        for i, f in enumerate(self.faults):
            if f.kind != "gas-leak":
                continue
            # imported here: the compiled gas model loads only when a bench is opened
            from rigctl.model import gas

            i0, i1 = self._window(f, k0, n)
            if i1 <= i0:
                continue
            self._start_fault(i, f, k0 + i0)
            index = gas.GAS_MASS1 if f.acc == 1 else gas.GAS_MASS2
            # the strut state's gas vector (rigctl.model.strut.StrutState.gas); the model
            # returns a new state every block, so this one is ours to change
            state: np.ndarray = self._bench.gas if self._use_bench else self._strut.gas
            m0 = self._leak_m0.setdefault(i, float(state[index]))
            # applied once per block: the gas leaves at rate · m0 for this block's duration
            state[index] = max(state[index] - f.rate_per_s * m0 * (i1 - i0) / self.rate, 0.0)

    def _over_pressure_windows(
        self, k0: int, n: int, flags: np.ndarray
    ) -> Iterator[tuple[int, int, np.ndarray, float]]:
        """Each over-pressure excursion in this block: its sample range ``i0:i1``, its weight
        (0..1: a linear rise, the hold, a linear fall) there, and its peak [Pa gauge]. The
        samples are flagged as faulted."""
        for i, f in enumerate(self.faults):
            if f.kind != "over-pressure":
                continue
            i0, i1 = self._window(f, k0, n)
            if i1 <= i0:
                continue
            self._start_fault(i, f, k0 + i0)
            assert self._arm_k is not None
            t = (np.arange(k0 + i0, k0 + i1) - self._arm_k) / self.rate - f.at_s
            rise, hold = f.rise_s, f.duration_s
            w = np.clip(np.minimum(t / rise, (2.0 * rise + hold - t) / rise), 0.0, 1.0)
            flags[i0:i1] |= FLAG_FAULT
            yield i0, i1, w, f.peak_Pa

    def _apply_over_pressure(
        self, k0: int, n: int, force: np.ndarray, p_strut: np.ndarray, flags: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        area = self.config.sim_truth.piston_area_m2
        for i0, i1, w, peak in self._over_pressure_windows(k0, n, flags):
            extra = w * np.maximum(peak - p_strut[i0:i1], 0.0)
            p_strut = p_strut.copy()
            force = force.copy()
            p_strut[i0:i1] += extra
            force[i0:i1] += extra * area
        return force, p_strut

    def _over_pressure_profile(
        self, k0: int, n: int, flags: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """The excursions' weight (0..1) and peak [Pa gauge] per sample, for the bench loop."""
        w = np.zeros(n)
        peak = np.zeros(n)
        for i0, i1, wi, peak_Pa in self._over_pressure_windows(k0, n, flags):
            w[i0:i1] = np.maximum(w[i0:i1], wi)
            peak[i0:i1] = np.maximum(peak[i0:i1], peak_Pa)
        return w, peak

    def _drift_and_spikes(self, k0: int, n: int, true: np.ndarray) -> np.ndarray | None:
        """Drift (added to ``true``: a zero shift before the filter) and EMI spikes (returned:
        they enter after the filter) of the sensor faults, rows in ``SENSOR_CHANNELS`` order."""
        post: np.ndarray | None = None
        for i, f in enumerate(self.faults):
            if f.kind not in ("drift", "spikes"):
                continue
            row = SENSOR_CHANNELS.index(f.channel)
            cfg = self.config.sensors[f.channel]
            span = cfg.range_max - cfg.range_min
            if f.kind == "spikes":
                # drawn for every block so that the pattern does not depend on the window
                hit = self._spike_rng.random(n) < f.spikes_per_s / self.rate
                sign = np.where(self._spike_rng.random(n) < 0.5, -1.0, 1.0)
            i0, i1 = self._window(f, k0, n)
            if i1 <= i0:
                continue
            self._start_fault(i, f, k0 + i0)
            assert self._arm_k is not None
            if f.kind == "drift":
                t = (np.arange(k0 + i0, k0 + i1) - self._arm_k) / self.rate - f.at_s
                true[row, i0:i1] += f.drift_per_s * span * t
            else:
                if post is None:
                    post = np.zeros_like(true)
                sel = np.zeros(n, bool)
                sel[i0:i1] = hit[i0:i1]
                post[row, sel] += sign[sel] * f.amplitude * span
        return post

    def _coil_open_mask(self, k0: int, n: int) -> np.ndarray:
        mask = np.zeros(n, bool)
        for i, f in enumerate(self.faults):
            if f.kind != "coil-open":
                continue
            i0, i1 = self._window(f, k0, n)
            if i1 <= i0:
                continue
            self._start_fault(i, f, k0 + i0)
            mask[i0:i1] = True
        return mask

    def _apply_sensor_faults(
        self, k0: int, n: int, readings: np.ndarray, flags: np.ndarray
    ) -> None:
        """Dropouts and stuck sensors on the readings (rows in ``SENSOR_CHANNELS`` order)."""
        for i, f in enumerate(self.faults):
            if f.kind not in ("dropout", "stuck"):
                continue
            i0, i1 = self._window(f, k0, n)
            if i1 <= i0:
                continue
            self._start_fault(i, f, k0 + i0)
            row = readings[SENSOR_CHANNELS.index(f.channel)]
            if f.kind == "dropout":
                row[i0:i1] = np.nan
                flags[i0:i1] |= FLAG_DROPOUT
            else:
                value = self._stuck_values.setdefault(i, float(row[i0]))
                row[i0:i1] = value
                flags[i0:i1] |= FLAG_STUCK

    def _lost_mask(self, k0: int, n: int) -> np.ndarray | None:
        keep: np.ndarray | None = None
        for i, f in enumerate(self.faults):
            if f.kind != "lost-samples":
                continue
            # drawn for every block so that the pattern does not depend on the window
            draw = self._loss_rng.random(n)
            i0, i1 = self._window(f, k0, n)
            if i1 <= i0:
                continue
            self._start_fault(i, f, k0 + i0)
            lost = np.zeros(n, bool)
            lost[i0:i1] = draw[i0:i1] < f.fraction
            if lost.any():
                keep = ~lost if keep is None else keep & ~lost
        if keep is not None and not keep.all():
            lost_idx = np.flatnonzero(~keep)
            self._events.append(
                RigEvent(
                    "gap",
                    self.time_ns(k0 + int(lost_idx[0])),
                    f"{lost_idx.size} samples lost in transfer",
                    "warning",
                    {
                        "lost": int(lost_idx.size),
                        "first_seq": int((k0 + lost_idx[0]) & 0xFFFFFFFF),
                    },
                )
            )
            return keep
        return None

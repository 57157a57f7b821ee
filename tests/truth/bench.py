"""Recorded runs of the analytic truth strut on an imagined bench, written as real rigctl MCAP
files, with the exact truth of every characteristic.

The bench (all of it written here; nothing from ``rigctl.rig``):

* **Motion**: the plan's setpoint (``plan``), followed by the actuator with a pure servo lag
  ``SERVO_LAG_S`` (4 ms), optionally plus a servo ripple (a sine of ``servo_ripple_m`` at
  ``servo_ripple_Hz``, all the time: a servo valve's dither), which the strut's damping and
  friction feel with the rest of the motion. The physics runs on a fine grid,
  ``OVERSAMPLE_HZ`` (≥ 8 kHz) or more, an integer multiple of the DAQ rate.
* **Coil current**: the driver's current follows the command through the coil's L/R time
  constant (first order, ``COIL_TAU_S``); the valve sees that current. The DAQ records the
  *measured* current: that plus PWM ripple (a triangle of ``ripple_A_pp`` at ``ripple_Hz``,
  only while the driver is on) plus white noise (``current_noise_A`` rms, a current shunt).
* **Analogue filters**: each channel passes its own Butterworth low-pass (order and cut-off in
  ``FILTERS``), simulated exactly for the piecewise-linear interpolant of the fine grid
  (first-order-hold discretisation of the analogue transfer function). At low frequency a
  Butterworth of order n and cut-off ω_c delays by ``τ = 1 / (ω_c · sin(π / 2n))`` (its
  denominator's s-coefficient over ω_c; Butterworth polynomials have a_1 = 1/sin(π/2n)).
* **DAQ**: white noise per channel (``NOISE``), 16-bit quantisation over the sensor's range,
  readings clipped at the range ends (the displacement optionally in an encoder's coarser
  steps instead, ``displacement_step_m``); ``seq`` counts samples; ``daq_time_ns`` = k / rate.
* **Artefacts**, each switchable and seeded (``Artefacts``): load-cell spikes (EMI, one
  sample of ±2-4 kN), samples lost in transfer (``seq`` gaps, with ``gap`` events as rigctl's
  CAN backend writes them), an abort (a spike beyond the force limit trips it; the file then
  has the runner's limit and abort events, the safe-state command and the cut segment; after
  it the actuator either holds or runs away at 0.6 m/s in rebound to 70 mm), and missing
  metadata (no rig record, no calibration record, no segment markers: then no segment
  events, commands or procedure record either, as another logger's file), a skew of the
  pressures against the load cell that no record states (``pressure_skew_s``), a load cell
  whose zero drifts (``load_cell_zero_drift_N_s``) and a seal friction that changes with time
  (``friction_drift_per_s``).

Files are written with ``rigctl.recording.RunWriter`` in the layout of
``rigctl.procedure.runner``: metadata records (rig, calibration, procedure, software,
conventions, run, backend), blocks of 50 ms of samples, after each block its events and the
segment markers (the plan segment's record with ``phase`` start/end, ``velocity_m_s``, and
``completed`` on the end), submit commands ahead of the segments, the safe state at the end and
0.2 s of samples after it. Sample ``valve1``/``valve2`` are the SV10 coil commands (valve 1
normally open, valve 2 normally closed); segment ``valve1``/``valve2`` are open states.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy import signal

from tests.truth.plan import PLAN_START_S, Plan, Segment
from tests.truth.strut import SELECTIONS, TRUTH, TruthStrut, gas_pressure

SERVO_LAG_S = 0.004
COIL_TAU_S = 0.008
OVERSAMPLE_HZ = 8_000.0
BLOCK_S = 0.05
SETTLE_S = 0.2
QUEUE_DEPTH = 4

#: channel -> (Butterworth order, cut-off [Hz]); not the thesis bench's 2nd-order 400/256 Hz
FILTERS: dict[str, tuple[int, float]] = {
    "displacement": (3, 300.0),
    "force": (2, 350.0),
    "p_strut": (4, 200.0),
    "p_acc1_oil": (4, 200.0),
    "p_acc1_gas": (4, 200.0),
    "p_acc2_oil": (4, 200.0),
    "p_acc2_gas": (4, 200.0),
}
#: channel -> white noise std at the DAQ (SI)
NOISE: dict[str, float] = {
    "displacement": 5e-6,
    "force": 4.0,
    "p_strut": 3e3,
    "p_acc1_oil": 3e3,
    "p_acc1_gas": 3e3,
    "p_acc2_oil": 3e3,
    "p_acc2_gas": 3e3,
}
#: channel -> sensor range (SI)
RANGES: dict[str, tuple[float, float]] = {
    "displacement": (-0.125, 0.125),
    "force": (-50_000.0, 50_000.0),
    "p_strut": (0.0, 50e6),
    "p_acc1_oil": (0.0, 50e6),
    "p_acc1_gas": (0.0, 50e6),
    "p_acc2_oil": (0.0, 50e6),
    "p_acc2_gas": (0.0, 50e6),
}
UNITS = {"displacement": "m", "force": "N"}
#: the accumulators' pressure channels (``Artefacts.accumulator_pressures``)
ACCUMULATOR_CHANNELS = ("p_acc1_oil", "p_acc1_gas", "p_acc2_oil", "p_acc2_gas")
ADC_BITS = 16
FORCE_LIMIT_N = 22_000.0

#: the run's sign conventions, as rigctl's runner words them (this generator follows them)
CONVENTIONS: dict[str, str] = {
    "displacement": "positive in compression (strut shortening); 0 = charge position",
    "velocity": "positive in compression",
    "force": "positive when the strut pushes back in compression",
    "pressure": "gauge",
    "valve_segments": "segment valve1/valve2 = accumulator connected (valve open)",
    "valve_samples": "sample valve1/valve2 = SV10 coil energised (valve 1 normally open, "
    "valve 2 normally closed)",
    "time": "log_time = DAQ time [ns], publish_time = host receive time [ns]",
}


def butterworth_delay_s(order: int, cutoff_hz: float) -> float:
    """Low-frequency group delay [s] of an analogue Butterworth: 1 / (ω_c·sin(π/2n))."""
    return 1.0 / (2 * math.pi * cutoff_hz * math.sin(math.pi / (2 * order)))


@dataclass(frozen=True)
class Abort:
    """Trip the force limit ``fraction`` of the way through the cruise of stroke ``stroke``
    (the n-th stroke segment, 0-based; with ``kind = "sine"`` the n-th sine segment, from its
    start to its end); afterwards ``"hold"`` or ``"runaway"``."""

    stroke: int
    fraction: float = 0.5
    after: str = "hold"
    kind: str = "stroke"


@dataclass(frozen=True)
class SV10Valve:
    """An accumulator valve with a flow conductance of its own: an orifice,
    ``Q = a·f·√(2|Δp|/ρ)`` (the turbulent orifice equation, e.g. Merritt, *Hydraulic Control
    Systems*, 1967, sec. 3.2), with ``a`` = C_d·A fully open and the opening f(t) = 0 for
    ``dead_time_s`` after the command, then rising linearly to 1 over ``opening_s``. A valve
    closes at once. Only the opening of a valve onto an accumulator at another pressure, with
    the other valve open and the strut at rest, is simulated through it (``_equalise``): the
    open valve has the same orifice, the oil between them is incompressible, so the oil node's
    pressure balances the two flows; elsewhere the connected accumulators share one pressure,
    as without it."""

    area_m2: float
    dead_time_s: float = 0.0
    opening_s: float = 0.03
    oil_density_kg_m3: float = 860.0


@dataclass(frozen=True)
class Artefacts:
    """What of a real bench a run has. Defaults: sensor noise and a measured CVV current with
    1 mA rms noise and 4 mA peak-to-peak PWM ripple; no spikes, gaps or abort; all metadata."""

    noise: bool = True
    current_noise_A: float = 1e-3
    #: the coil's L/R time constant [s] (the driver's current follows its command through it)
    coil_tau_s: float = COIL_TAU_S
    ripple_A_pp: float = 4e-3
    ripple_Hz: float = 2340.0
    #: amplitude [m] and frequency [Hz] of a periodic ripple of the actuator's position (a
    #: servo valve's dither; 5 µm at 73 Hz is ±2.3 mm/s of velocity); 0: none
    servo_ripple_m: float = 0.0
    servo_ripple_Hz: float = 73.0
    spikes_per_s: float = 0.0
    spike_N: tuple[float, float] = (2000.0, 4000.0)
    gaps: int = 0
    gap_samples: tuple[int, int] = (5, 60)
    abort: Abort | None = None
    rig_record: bool = True
    #: what the strut-side pressure transducer reads above the truth [Pa] (a zero offset)
    p_strut_offset_Pa: float = 0.0
    #: what each accumulator's oil-side transducer (1, 2) reads above the truth [Pa] (a zero
    #: offset; the gas sides read true)
    p_acc_oil_offset_Pa: tuple[float, float] = (0.0, 0.0)
    #: the strut-side pressure transducer reads this times the truth (a sensitivity error) ...
    p_strut_gain: float = 1.0
    #: ... every pressure transducer this times the truth (a sensitivity entered wrongly) ...
    pressure_gain: float = 1.0
    #: ... the load cell this times the truth
    load_cell_gain: float = 1.0
    #: the piston area the rig record states [m²]; None: the strut's (a rig file copied from
    #: another strut states another)
    recorded_area_m2: float | None = None
    #: the DAQ rate the rig record states [Hz]; None: the rate the samples were taken at (a
    #: DAQ set up differently from its record states another)
    recorded_rate_hz: float | None = None
    calibration_record: bool = True
    segment_markers: bool = True
    #: False: segment start markers only (a logger that lost the end markers)
    end_markers: bool = True
    #: the damping force falls by this fraction per second of the run (oil warming)
    damping_drift_per_s: float = 0.0
    #: the displacement transducer reads this times the truth (a sensitivity error; the
    #: setpoint channel is the command's)
    displacement_gain: float = 1.0
    #: (time [s], step [s]): the DAQ clock steps by this from that time on, the sample counter
    #: running on (a clock set while recording)
    clock_step: tuple[float, float] | None = None
    #: rms [s] of a normal jitter added to every DAQ time stamp, clipped at
    #: ``STAMP_JITTER_CLIP`` periods (a logger that samples on its ADC's clock and stamps each
    #: sample in software, on arrival; the stamps stay in order); the counter and the rate
    #: record are exact; 0: exact stamps
    stamp_jitter_s: float = 0.0
    #: None: exact integer-ns stamps. A value s0 [s]: the logger keeps its stamps as float32
    #: seconds since it started, s0 before the first sample (the stamps' resolution is float32's
    #: at s0 + t: 3.8 µs at 60 s), and the file holds them converted to ns
    stamps_float32_since_s: float | None = None
    #: the strut pressure's amplifier saturates at this reading [Pa] (below its range)
    p_strut_saturates_Pa: float | None = None
    #: SV10 valve 2 never opens: where "both" is commanded (and recorded, as the runner records
    #: the commanded valve states), the strut moves on accumulator 1 alone
    valve2_stuck_closed: bool = False
    #: write a ``model_nominal`` record (the strut's geometry and charges, as a run of
    #: ``rigctl run`` carries its model; the rest left to rigctl's prototype values), which
    #: ``rigctl identify`` needs as its nominal
    model_record: bool = False
    #: keys left out of the ``model_record`` (a record of another tool, or written before they
    #: existed), e.g. ("piston_diameter_m",)
    model_record_omit: tuple[str, ...] = ()
    #: the displacement read in whole steps of this [m] (an encoder's step, after the filter
    #: and the noise) instead of the ADC's 16 bits over the range; 0: the ADC
    displacement_step_m: float = 0.0
    #: None: the strut's polytropic gas. A value τ [s]: accumulator 1 holds an *ideal* gas
    #: that exchanges heat with its wall (Newton's law of cooling, wall at the charge
    #: temperature) with this time constant, ``thermal_gas``; only selection "1" may move
    gas_time_constant_s: float | None = None
    #: fraction of accumulator 1's gas mass lost per second past its seal (a leak: m(t) =
    #: m0·exp(−λ·t)); only with ``gas_time_constant_s``
    gas_leak_per_s: float = 0.0
    #: (start, end) [°C]: an oil thermometer read as a slow channel (``/rig/conditions``, one
    #: mean every ``OIL_READING_S``, as an imported logger's), the oil warming linearly from
    #: start to end over the run; the strut's forces do not depend on it
    oil_temperature_C: tuple[float, float] | None = None
    #: None: valves without flow resistance (accumulators connect only at equal pressure). A
    #: ``SV10Valve``: an opening valve lets the pressures equalise through its orifice
    sv10_valve: SV10Valve | None = None
    #: every pressure channel reads the strut this much later [s] than the load cell, besides
    #: its filter's delay, and no record says so (a multiplexed DAQ that samples the pressures
    #: later, a transducer amplifier's own delay): a skew the calibration record does not state
    pressure_skew_s: float = 0.0
    #: the load cell's zero rises by this [N/s] from the first sample on, linearly (the early
    #: part of an amplifier's warm-up); the pressures do not drift, so friction (load cell −
    #: p_strut·A) rises by it in both directions alike
    load_cell_zero_drift_N_s: float = 0.0
    #: the seal friction's magnitude rises by this fraction per second of the run, in both
    #: directions alike (friction that changes with the oil's temperature); the load cell reads
    #: it as it is
    friction_drift_per_s: float = 0.0
    #: False: the CVV current is not measured (the channel reads NaN throughout)
    current_measured: bool = True
    #: False: no accumulator pressure transducer is fitted (p_acc*_oil and p_acc*_gas read
    #: NaN, the calibration record says ``present = false``, the rig record's sensors leave
    #: them out), as on a crank dyno that logs only the load cell, the displacement and p_strut
    accumulator_pressures: bool = True
    #: the file counts displacement (and setpoint, segment velocities and positions) positive
    #: in extension, as another tool may: the samples and markers are written negated, and the
    #: conventions record says so (``conventions_record``)
    displacement_in_extension: bool = False
    #: the file counts the force positive in tension: the load cell written negated, the
    #: conventions record says so
    force_in_tension: bool = False
    #: False: no conventions record (the file says nothing of how it counts)
    conventions_record: bool = True
    #: (amplitude [Pa], frequency [Hz]): every pressure channel picks up this sinusoid after
    #: its filter (mains hum on the transducers' signal lines), each with its own phase
    pressure_hum: tuple[float, float] | None = None


#: a stamp's jitter is clipped at this many periods (``Artefacts.stamp_jitter_s``): below a
#: half, so that consecutive stamps never swap, as a logger's do not
STAMP_JITTER_CLIP = 0.44

#: the averaging window of the oil thermometer's readings [s]
OIL_READING_S = 1.0


@dataclass
class Window:
    """A constant-velocity stretch of a measuring stroke, as the truth knows it."""

    segment: int
    t_start_s: float
    t_end_s: float
    direction: str
    velocity_m_s: float
    current_A: float
    selection: str


@dataclass
class GeneratedRun:
    """A generated file and its truth. Times are seconds from the first sample."""

    path: Path
    plan: Plan
    strut: TruthStrut
    rate_hz: float
    artefacts: Artefacts
    seed: int
    n_samples: int
    abort_s: float | None = None  # the limit event
    safe_s: float | None = None  # the safe state
    gaps: list[tuple[float, int]] = field(default_factory=list)  # (time, samples lost)
    spikes_s: list[float] = field(default_factory=list)
    channels: dict[str, np.ndarray] = field(default_factory=dict)  # the DAQ samples written
    #: (time [s] on the physics' fine grid, the connected gas volume's force: gauge pressure ×
    #: area [N]), unfiltered; ``gas_force``
    gas_path: tuple[np.ndarray, np.ndarray] | None = None
    #: "friction", "p_strut" [N, Pa]: the physics at the DAQ instants, "time_s" (``generate``)
    truth_traces: dict[str, np.ndarray] = field(default_factory=dict)

    # --- truth ------------------------------------------------------------------------------

    @property
    def duration_s(self) -> float:
        """From the first sample to the last."""
        return (self.n_samples - 1) / self.rate_hz

    def oil_temperature_K(self, t_s: float) -> float:
        """The oil temperature at ``t_s`` (``Artefacts.oil_temperature_C``: linear over the
        run); NaN without a thermometer."""
        if self.artefacts.oil_temperature_C is None:
            return math.nan
        start, end = self.artefacts.oil_temperature_C
        return 273.15 + start + (end - start) * t_s / self.duration_s

    def windows(self, kinds: Iterable[str] = ("stroke",)) -> list[Window]:
        """The constant-velocity windows of the plan's segments of ``kinds`` (strokes: the
        measurements) that ran under control: up to the limit event, in actuator time (the
        setpoint's cruise shifted by the servo lag)."""
        out = []
        for s in self.plan.segments:
            w = s.cv_window()
            if s.kind not in kinds or w is None:
                continue
            a, b = w[0] + SERVO_LAG_S, w[1] + SERVO_LAG_S
            if self.abort_s is not None:
                b = min(b, self.abort_s)
            if b <= a:
                continue
            out.append(
                Window(s.index, a, b, s.direction, s.nominal_velocity_m_s, s.current_A, s.selection)
            )
        return out

    @functools.cached_property
    def _fine(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(t, actuator velocity, valve current) on the physics' fine grid, as ``generate``
        makes them (no servo ripple, no abort)."""
        k_over = max(1, math.ceil(OVERSAMPLE_HZ / self.rate_hz))
        dt_f = 1.0 / (self.rate_hz * k_over)
        t = np.arange((self.n_samples - 1) * k_over + 1) * dt_f
        _, _, cmd, _ = _setpoint(self.plan, t)
        _, v, _, _ = _setpoint(self.plan, t - SERVO_LAG_S)
        v[t < SERVO_LAG_S] = 0.0
        alpha = math.exp(-dt_f / self.artefacts.coil_tau_s)
        cur = signal.lfilter([1 - alpha], [1, -alpha], cmd, zi=[alpha * cmd[0]])[0]
        return t, v, cur

    def coil_current(self, t_s: np.ndarray | float) -> np.ndarray:
        """The valve's true current [A] (the command through the coil's L/R lag) at ``t_s``."""
        t, _, cur = self._fine
        return np.interp(t_s, t, cur)

    def friction_truth(self, t0_s: float, t1_s: float) -> tuple[float, float]:
        """(the true seal friction [N], the true strut pressure [Pa]) averaged over the DAQ
        instants in [t0, t1] (with ``friction_pressure_N_Pa`` the friction depends on the
        pressure there, not on the velocity alone)."""
        t = self.truth_traces["time_s"]
        inside = (t >= t0_s) & (t <= t1_s)
        return (
            float(np.mean(self.truth_traces["friction"][inside])),
            float(np.mean(self.truth_traces["p_strut"][inside])),
        )

    def damping_truth(self, t0_s: float, t1_s: float) -> float:
        """The true pressure-drop force Δp·A [N] averaged over [t0, t1] (actuator time): the
        strut's damping at the actuator's velocity and the valve's current."""
        t, v, cur = self._fine
        inside = (t >= t0_s) & (t <= t1_s)
        return float(np.mean(self.strut.damping_force(v[inside], cur[inside])))

    def switches(self) -> list[tuple[float, float, float]]:
        """(time [s], from, to [A]) of the plan's mid-motion CVV current changes."""
        out = []
        for s in self.plan.segments:
            t_sw = s.switch_time_s()
            if t_sw is not None:
                out.append((t_sw, s.current_A, s.switch_current_A))
        return out

    def segment_at(self, t_s: float) -> Segment | None:
        for s in self.plan.segments:
            if s.t_start_s <= t_s < s.t_end_s:
                return s
        return None

    def window_of(
        self, t0: float, t1: float, tol_s: float = 0.015, kinds: Iterable[str] = ("stroke",)
    ) -> Window | None:
        """The window (of a segment of ``kinds``) containing [t0, t1] within ``tol_s``."""
        for w in self.windows(kinds):
            if t0 >= w.t_start_s - tol_s and t1 <= w.t_end_s + tol_s:
                return w
        return None

    def conditions(self) -> list[tuple[str, float, str]]:
        """(direction, commanded current, selection) of every measuring stroke."""
        return sorted({(w.direction, w.current_A, w.selection) for w in self.windows()})

    def gas_force(self, t_s: np.ndarray | float) -> np.ndarray:
        """The true gas spring force [N] (the connected accumulator's gauge pressure × piston
        area, no filter, no noise) at ``t_s`` (actuator time): with a thermal gas it depends on
        the gas' temperature history, not on the displacement alone."""
        assert self.gas_path is not None
        t, g = self.gas_path
        return np.interp(t_s, t, g)

    def sine_tests(self) -> list[dict[str, Any]]:
        """Per sine segment: amplitude, frequency, peak velocity, current, selection, and the
        peak-velocity F–V truth per direction: ``damping_N`` (pressure drop × area) and
        ``crank_N`` (load cell minus the gas force at the same displacement: damping plus
        friction, the crank-dyno convention)."""
        out = []
        for s in self.plan.segments:
            if s.kind != "sine":
                continue
            vp = 2 * math.pi * s.frequency_Hz * s.amplitude_m
            row: dict[str, Any] = {
                "segment": s.index,
                "amplitude_m": s.amplitude_m,
                "frequency_Hz": s.frequency_Hz,
                "peak_velocity_m_s": vp,
                "current_A": s.current_A,
                "selection": s.selection,
                "cycles": s.cycles,
                "settle_cycles": s.settle_cycles,
                "t_start_s": s.t_start_s + SERVO_LAG_S,
                "t_end_s": s.t_start_s + s.motion_s + SERVO_LAG_S,
            }
            for direction, v in (("compression", vp), ("rebound", -vp)):
                d = float(self.strut.damping_force(v, s.current_A))
                row[f"{direction}_damping_N"] = d
                row[f"{direction}_crank_N"] = d + float(self.strut.friction(v))
            out.append(row)
        return out


# --- the physics on the fine grid -----------------------------------------------------------


def _setpoint(plan: Plan, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(position, velocity, commanded current, segment index) at absolute times ``t`` (sorted)."""
    segs = plan.segments
    starts = np.array([s.t_start_s for s in segs])
    idx = np.searchsorted(starts, t, side="right") - 1
    x = np.zeros(t.shape)
    v = np.zeros(t.shape)
    cur = np.array([s.current_A for s in segs])[np.maximum(idx, 0)]
    bounds = np.searchsorted(t, np.append(starts, math.inf))
    for s, a, b in zip(segs, bounds[:-1], bounds[1:], strict=True):
        local = t[a:b] - s.t_start_s
        x[a:b], v[a:b] = s.position(local), s.velocity(local)
        t_sw = s.switch_time_s()
        if t_sw is not None:  # the command changes as the setpoint passes the position
            cur[a + int(np.searchsorted(t[a:b], t_sw)) : b] = s.switch_current_A
    return x, v, cur, idx


def _selection_codes(plan: Plan, idx: np.ndarray) -> np.ndarray:
    names = list(SELECTIONS)
    codes = np.array([names.index(s.selection) for s in plan.segments])
    return np.where(idx >= 0, codes[np.maximum(idx, 0)], codes[0])


def _gas(
    strut: TruthStrut,
    x: np.ndarray,
    sel: np.ndarray,
    t: np.ndarray | None = None,
    valve: SV10Valve | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Absolute pressures (accumulator 1, accumulator 2, connected) along the path, piecewise
    per constant selection (``strut`` module: polytropic, equal pressures when connecting)."""
    names = list(SELECTIONS)
    n = x.size
    p1, p2, pc = np.empty(n), np.empty(n), np.empty(n)
    p0 = strut.charge_pressure_Pa + strut.atmospheric_Pa
    state = {1: [p0, strut.acc1_volume_m3], 2: [p0, strut.acc2_volume_m3]}
    brk = np.flatnonzero(np.diff(sel)) + 1
    starts = np.concatenate(([0], brk))
    stops = np.concatenate((brk, [n]))
    for a, b in zip(starts, stops, strict=True):
        o1, o2 = SELECTIONS[names[int(sel[a])]]
        conn = [k for k, on in ((1, o1), (2, o2)) if on]
        if not conn:
            if np.any(np.abs(x[a:b] - x[a]) > 1e-9):
                raise ValueError("the strut moved with both accumulators closed")
            p1[a:b], p2[a:b] = state[1][0], state[2][0]
            pc[a:b] = np.nan
            continue
        ps = [state[k][0] for k in conn]
        if max(ps) - min(ps) > 1e-6 * max(ps):
            if valve is None or t is None or a == 0:
                raise ValueError("accumulators at different pressures connected")
            prev = SELECTIONS[names[int(sel[a - 1])]]
            opening = [k for k in conn if not prev[k - 1]]
            if len(conn) != 2 or len(opening) != 1:
                raise ValueError("the valve model opens one valve with the other open")
            moving = np.flatnonzero(np.abs(x[a:b] - x[a]) > 1e-9)
            rest = a + (int(moving[0]) if moving.size else b - a)
            _equalise(strut, valve, t[a:rest] - t[a], state, opening[0], p1, p2, pc, a)
            if rest == b:
                continue
            ps = [state[k][0] for k in conn]
            if max(ps) - min(ps) > 1e-6 * max(ps):
                raise ValueError("the valve model needs the strut at rest while equalising")
            a = rest
        vs = sum(state[k][1] for k in conn)
        p = gas_pressure(x[a:b], float(x[a]), ps[0], vs, strut.area_m2, strut.polytropic_n)
        pc[a:b] = p
        for k in (1, 2):
            (p1 if k == 1 else p2)[a:b] = p if k in conn else state[k][0]
        # the state at the end of the stretch, for the next switch
        for k in conn:
            state[k] = [
                float(p[-1]),
                state[k][1] * (ps[0] / float(p[-1])) ** (1 / strut.polytropic_n),
            ]
    return p1, p2, pc


def _equalise(
    strut: TruthStrut,
    valve: SV10Valve,
    tl: np.ndarray,
    state: dict[int, list[float]],
    new: int,
    p1: np.ndarray,
    p2: np.ndarray,
    pc: np.ndarray,
    a: int,
) -> None:
    """Pressures over a hold after valve ``new`` opened (``SV10Valve``), filled into ``p1``,
    ``p2``, ``pc`` from index ``a``; ``state`` updated to the end. Each accumulator keeps
    ``p·V^n``; per step the oil node's pressure balances the two orifice flows
    (g_o²·(P − p_o) = g_n²·(p_n − P) for flows g·√|Δp| at rest: P = (g_o² p_o + g_n² p_n) /
    (g_o² + g_n²)), the flow into the opening one moves volume between them, never past the
    volume at which their pressures are equal."""
    n_poly = strut.polytropic_n
    old = 3 - new
    g_full = valve.area_m2 * math.sqrt(2.0 / valve.oil_density_kg_m3)
    c = {k: state[k][0] * state[k][1] ** n_poly for k in (1, 2)}
    vol = {k: state[k][1] for k in (1, 2)}
    p = {k: state[k][0] for k in (1, 2)}
    out = {1: p1, 2: p2}
    f_all = np.clip((tl - valve.dead_time_s) / valve.opening_s, 0.0, 1.0)
    dt = float(tl[1] - tl[0]) if tl.size > 1 else 0.0
    for i, f in enumerate(f_all.tolist()):
        g_new = g_full * f
        node = (g_full**2 * p[old] + g_new**2 * p[new]) / (g_full**2 + g_new**2)
        q = g_new * math.copysign(math.sqrt(abs(node - p[new])), node - p[new])
        # the volume that would make the two pressures equal (linearised): never passed
        stiff = n_poly * (p[new] / vol[new] + p[old] / vol[old])
        dv_eq = (p[old] - p[new]) / stiff
        dv = q * dt
        if abs(dv) > abs(dv_eq):
            dv = dv_eq
        vol[new] -= dv
        vol[old] += dv
        for k in (1, 2):
            p[k] = c[k] / vol[k] ** n_poly
            out[k][a + i] = p[k]
        pc[a + i] = (g_full**2 * p[old] + g_new**2 * p[new]) / (g_full**2 + g_new**2)
    for k in (1, 2):
        state[k] = [p[k], vol[k]]


#: c_p/c_v of an ideal diatomic gas (nitrogen near room temperature), for ``thermal_gas``
GAMMA_IDEAL = 1.4


def thermal_gas(
    strut: TruthStrut,
    x: np.ndarray,
    sel: np.ndarray,
    t: np.ndarray,
    tau_s: float,
    leak_per_s: float,
    step: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Absolute pressures (accumulator 1, accumulator 2, connected) with accumulator 1 an ideal
    gas exchanging heat with its wall: the energy equation of a closed ideal gas with Newton's
    law of cooling (e.g. Çengel & Boles, *Thermodynamics*, ch. 4),

        dT/dt = (T_w − T)/τ − (γ − 1)·T·(dV/dt)/V,     V = V_1 − A·x,

    the wall at the charge temperature (the gas starts settled, T = T_w), and the gas mass
    m(t) = m0·exp(−λ·t) (a leak, ``leak_per_s`` = λ), so p = p0·(V_1/V)·(T/T_w)·exp(−λ·t).
    T is stepped every ``step`` samples of ``t`` by the exact solution of each part over the
    step, heat exchange then compression (an error of order (Δt/τ)² a step), and interpolated
    between. Accumulator 2 stays at its charge (selection "1" only)."""
    names = list(SELECTIONS)
    if any(names[int(c)] != "1" for c in np.unique(sel)):
        raise ValueError("the thermal gas is written for selection '1' only")
    p0 = strut.charge_pressure_Pa + strut.atmospheric_Pa
    v1 = strut.acc1_volume_m3
    tc, xc = t[::step], x[::step]
    vol = v1 - strut.area_m2 * xc
    decay = np.exp(-np.diff(tc) / tau_s)
    squeeze = (vol[:-1] / vol[1:]) ** (GAMMA_IDEAL - 1.0)
    rel = np.empty(tc.size)  # T / T_w
    r = 1.0
    rel[0] = r
    for k, (d, q) in enumerate(zip(decay.tolist(), squeeze.tolist(), strict=True)):
        r = (1.0 + (r - 1.0) * d) * q
        rel[k + 1] = r
    temp = np.interp(t, tc, rel)
    p = p0 * (v1 / (v1 - strut.area_m2 * x)) * temp * np.exp(-leak_per_s * t)
    return p, np.full(x.size, p0), p


@functools.lru_cache(maxsize=64)
def _discrete_butterworth(order: int, cutoff_hz: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    b, a = signal.butter(order, 2 * math.pi * cutoff_hz, analog=True)
    bd, ad, _ = signal.cont2discrete((b, a), dt, method="foh")
    return np.squeeze(bd), ad


def _butterworth(y: np.ndarray, order: int, cutoff_hz: float, dt: float) -> np.ndarray:
    """The analogue Butterworth low-pass applied to the piecewise-linear ``y`` (FOH exact),
    starting at rest at ``y[0]``."""
    bd, ad = _discrete_butterworth(order, cutoff_hz, dt)
    zi = signal.lfilter_zi(bd, ad) * y[0]
    return signal.lfilter(bd, ad, y, zi=zi)[0]


def _post_abort(
    x: np.ndarray, v: np.ndarray, t: np.ndarray, k0: int, mode: str
) -> tuple[np.ndarray, np.ndarray]:
    """Motion after the safe state at fine index ``k0``: ``hold`` decelerates at 20 m/s² and
    stands; ``runaway`` accelerates at 30 m/s² to 0.6 m/s in rebound until 70 mm, then stops."""
    x, v = x.copy(), v.copy()
    dt = float(t[1] - t[0])
    xi, vi = float(x[k0]), float(v[k0])
    for k in range(k0 + 1, t.size):
        if mode == "hold":
            vi = math.copysign(max(abs(vi) - 20.0 * dt, 0.0), vi)
        elif xi > -0.07:
            vi = max(vi - 30.0 * dt, -0.6)
        else:
            vi = min(vi + 300.0 * dt, 0.0)
        xi += vi * dt
        x[k], v[k] = xi, vi
    return x, v


def generate(
    path: str | Path,
    plan: Plan,
    rate_hz: float = 2000.0,
    artefacts: Artefacts | None = None,
    strut: TruthStrut = TRUTH,
    seed: int = 0,
) -> GeneratedRun:
    """Simulate ``plan`` on the truth strut at ``rate_hz`` and write the MCAP to ``path``."""
    art = artefacts or Artefacts()
    rng = np.random.default_rng(seed)
    k_over = max(1, math.ceil(OVERSAMPLE_HZ / rate_hz))
    dt_f = 1.0 / (rate_hz * k_over)
    abort_s = safe_s = None
    if art.abort is not None:
        strokes = [s for s in plan.segments if s.kind == art.abort.kind]
        seg = strokes[art.abort.stroke]
        w = seg.cv_window() if seg.kind == "stroke" else (seg.t_start_s, seg.t_end_s)
        assert w is not None
        # the limit trips on a DAQ sample; the safe state comes at the end of that block
        k_lim = math.ceil((w[0] + art.abort.fraction * (w[1] - w[0])) * rate_hz)
        abort_s = k_lim / rate_hz
        safe_s = (math.floor(abort_s / BLOCK_S) + 1) * BLOCK_S
        end_s = safe_s + SETTLE_S
    else:
        end_s = plan.end_s + SETTLE_S
    n = math.floor(end_s * rate_hz) + 1
    t = np.arange((n - 1) * k_over + 1) * dt_f
    sp, _, cur_cmd, idx = _setpoint(plan, t)
    x, v, _, _ = _setpoint(plan, t - SERVO_LAG_S)
    x[t < SERVO_LAG_S], v[t < SERVO_LAG_S] = 0.0, 0.0
    if art.servo_ripple_m > 0:
        w_r = 2 * math.pi * art.servo_ripple_Hz
        x = x + art.servo_ripple_m * np.sin(w_r * t)
        v = v + art.servo_ripple_m * w_r * np.cos(w_r * t)
    sel = _selection_codes(plan, idx)
    if safe_s is not None:
        k0 = round(safe_s / dt_f)
        x, v = _post_abort(x, v, t, k0, art.abort.after if art.abort else "hold")
        cur_cmd[k0:] = 0.0
        sel[k0:] = list(SELECTIONS).index("1")
        sp[k0:] = x[k0:] if art.abort and art.abort.after == "hold" else sp[k0]
    # coil: first order, exact for the steps of the command
    alpha = math.exp(-dt_f / art.coil_tau_s)
    cur = signal.lfilter([1 - alpha], [1, -alpha], cur_cmd, zi=[alpha * cur_cmd[0]])[0]
    if art.gas_time_constant_s is not None:
        p1, p2, pc = thermal_gas(
            strut, x, sel, t, art.gas_time_constant_s, art.gas_leak_per_s, k_over
        )
    elif art.valve2_stuck_closed:
        # the strut moves on accumulator 1 alone where "both" is commanded (and recorded)
        names = list(SELECTIONS)
        alone = np.where(sel == names.index("both"), names.index("1"), sel)
        p1, p2, pc = _gas(strut, x, alone)
    else:
        p1, p2, pc = _gas(strut, x, sel, t, art.sv10_valve)
    atm = strut.atmospheric_Pa
    damping = strut.damping_force(v, cur) * (1.0 - art.damping_drift_per_s * t)
    p_strut = np.where(np.isfinite(pc), pc - atm, p1 - atm) + damping / strut.area_m2
    friction = strut.friction_at(v, p_strut)
    force = strut.area_m2 * p_strut + friction * (1.0 + art.friction_drift_per_s * t)
    g1, g2 = p1 - atm, p2 - atm
    gas_path = (t, strut.area_m2 * np.where(np.isfinite(pc), pc - atm, g1))
    analogue = {
        "displacement": x,
        "force": force,
        "p_strut": p_strut,
        "p_acc1_oil": g1,
        "p_acc1_gas": g1,
        "p_acc2_oil": g2,
        "p_acc2_gas": g2,
    }
    daq: dict[str, np.ndarray] = {}
    filtered: dict[int, np.ndarray] = {}  # the oil and gas side of an accumulator read alike
    for name, y in analogue.items():
        order, fc = FILTERS[name]
        if id(y) not in filtered:
            src = y
            if name.startswith("p_") and art.pressure_skew_s:
                # y(t − skew), the first value held before the start
                src = np.interp(t - art.pressure_skew_s, t, y)
            filtered[id(y)] = _butterworth(src, order, fc, dt_f)[::k_over]
        yf = filtered[id(y)]
        if art.noise:
            yf = yf + rng.normal(0.0, NOISE[name], yf.size)
        daq[name] = yf
    daq["p_strut"] = daq["p_strut"] * art.p_strut_gain + art.p_strut_offset_Pa
    for k, off in enumerate(art.p_acc_oil_offset_Pa, start=1):
        daq[f"p_acc{k}_oil"] = daq[f"p_acc{k}_oil"] + off  # a new array: the gas side's stays
    for name in daq:
        if name.startswith("p_"):
            daq[name] = daq[name] * art.pressure_gain
    if art.pressure_hum is not None:
        amp_hum, f_hum = art.pressure_hum
        for name in sorted(n for n in daq if n.startswith("p_")):
            phase = rng.uniform(0.0, 2.0 * np.pi)
            daq[name] = daq[name] + amp_hum * np.sin(2.0 * np.pi * f_hum * t[::k_over] + phase)
    daq["force"] = daq["force"] * art.load_cell_gain
    daq["force"] = daq["force"] + art.load_cell_zero_drift_N_s * t[::k_over]
    daq["displacement"] = daq["displacement"] * art.displacement_gain
    if art.p_strut_saturates_Pa is not None:
        daq["p_strut"] = np.minimum(daq["p_strut"], art.p_strut_saturates_Pa)
    y_disp = daq["displacement"].copy()  # before the ADC: an encoder has its own step
    td = t[::k_over]
    spikes: list[float] = []
    if art.spikes_per_s > 0:
        count = rng.poisson(art.spikes_per_s * td[-1])
        ks = np.sort(rng.integers(int(0.2 * rate_hz), n - 1, count))
        amp = rng.uniform(*art.spike_N, count) * rng.choice([-1.0, 1.0], count)
        daq["force"][ks] += amp
        spikes = (ks / rate_hz).tolist()
    if abort_s is not None:
        daq["force"][k_lim] = FORCE_LIMIT_N + 6000.0  # the EMI spike that trips the limit
    for name, y in daq.items():
        lo, hi = RANGES[name]
        step = (hi - lo) / (2**ADC_BITS - 1)
        daq[name] = np.clip(lo + np.round((y - lo) / step) * step, lo, hi)
    if art.displacement_step_m > 0:
        step = art.displacement_step_m
        lo, hi = RANGES["displacement"]
        daq["displacement"] = np.clip(np.round(y_disp / step) * step, lo, hi)
    meas = cur[::k_over].copy()
    on = cur_cmd[::k_over] > 0
    phase = (td * art.ripple_Hz) % 1.0
    meas += on * art.ripple_A_pp * (2 * np.abs(2 * phase - 1) - 1) / 2
    meas += rng.normal(0.0, art.current_noise_A, n) if art.current_noise_A > 0 else 0.0
    daq["cvv_current"] = meas if art.current_measured else np.full(n, np.nan)
    if not art.accumulator_pressures:
        for name in ACCUMULATOR_CHANNELS:
            daq[name] = np.full(n, np.nan)
    daq["setpoint"] = sp[::k_over]
    names = list(SELECTIONS)
    sel_d = sel[::k_over]
    open1 = np.array([SELECTIONS[names[c]][0] for c in sel_d])
    open2 = np.array([SELECTIONS[names[c]][1] for c in sel_d])
    daq["valve1"] = (~open1).astype(np.uint8)  # coil energised = valve 1 closed
    daq["valve2"] = open2.astype(np.uint8)  # coil energised = valve 2 open
    daq["seq"] = np.arange(n, dtype=np.uint32)
    daq["daq_time_ns"] = np.arange(n, dtype=np.int64) * round(1e9 / rate_hz)
    if art.stamp_jitter_s > 0:
        clip = STAMP_JITTER_CLIP / rate_hz
        jitter = np.clip(rng.normal(0.0, art.stamp_jitter_s, n), -clip, clip)
        jitter[0] = abs(jitter[0])  # MCAP times are unsigned: the first stamp is not before 0
        daq["daq_time_ns"] += np.rint(jitter * 1e9).astype(np.int64)
    if art.stamps_float32_since_s is not None:
        s0 = art.stamps_float32_since_s
        held = (s0 + daq["daq_time_ns"] * 1e-9).astype(np.float32).astype(np.float64)
        daq["daq_time_ns"] = np.rint((held - s0) * 1e9).astype(np.int64)
    if art.clock_step is not None:
        at, by = art.clock_step
        daq["daq_time_ns"][round(at * rate_hz) :] += round(by * 1e9)
    keep = np.ones(n, dtype=bool)
    gaps: list[tuple[float, int]] = []
    if art.gaps:
        starts = np.sort(
            rng.choice(
                np.arange(int(0.3 * rate_hz), n - int(0.3 * rate_hz)), art.gaps, replace=False
            )
        )
        for k in starts:
            length = int(rng.integers(art.gap_samples[0], art.gap_samples[1] + 1))
            keep[k : k + length] = False
        runs = np.flatnonzero(np.diff(keep.astype(np.int8)) == -1) + 1
        for k in runs:
            stop = k + int(np.argmax(keep[k:]))
            gaps.append((k / rate_hz, stop - k))
    run = GeneratedRun(
        Path(path), plan, strut, rate_hz, art, seed, int(keep.sum()), abort_s, safe_s, gaps, spikes
    )
    run.channels = {k: v[keep] for k, v in daq.items()}
    run.gas_path = gas_path
    # the true friction and strut pressure at the DAQ instants (before filters and noise)
    run.truth_traces = {
        "friction": friction[::k_over][keep],
        "p_strut": p_strut[::k_over][keep],
        "time_s": td[keep],
    }
    _write(run, daq, keep)
    return run


# --- the file -------------------------------------------------------------------------------


def _calibration(rate_hz: float, absent: tuple[str, ...] = ()) -> dict[str, str]:
    out: dict[str, str] = {}
    for name, (order, fc) in FILTERS.items():
        lo, hi = RANGES[name]
        p = f"{name}."
        if name in absent:
            out[p + "present"] = "false"
            continue
        out |= {
            p + "present": "true",
            p + "unit": UNITS.get(name, "Pa"),
            p + "range_min": f"{lo:g}",
            p + "range_max": f"{hi:g}",
            p + "noise_std": f"{NOISE[name]:g}",
            p + "offset": "0",
            p + "filter_Hz": f"{fc:g}",
            p + "filter_order": str(order),
            p + "adc_bits": str(ADC_BITS),
            p + "calibration_gain": "1",
            p + "calibration_offset": "0",
        }
    return out


def _rig(
    strut: TruthStrut,
    rate_hz: float,
    area_m2: float | None = None,
    absent: tuple[str, ...] = (),
) -> dict[str, str]:
    return {
        "name": "analytic truth strut (tests/truth), 36 mm plunger",
        "source": "tests/truth/bench.py",
        "daq_rate_Hz": f"{rate_hz:g}",
        "piston_area_m2": repr(area_m2 or strut.area_m2),
        "stroke_min_m": "-0.1",
        "stroke_max_m": "0.1",
        "actuator_velocity_max_m_s": "1.2",
        "actuator_force_max_N": "25000",
        "limit_force_max_N": f"{FORCE_LIMIT_N:g}",
        "limit_displacement_min_m": "-0.095",
        "limit_displacement_max_m": "0.095",
        "limit_pressure_max_Pa": "3.5e+07",
        "limit_velocity_max_m_s": "1.1",
        "limit_cvv_current_max_A": "1.5",
        "sensors_present": ",".join(name for name in FILTERS if name not in absent),
    }


def _metadata(run: GeneratedRun) -> dict[str, dict[str, str]]:
    art = run.artefacts
    meta: dict[str, dict[str, str]] = {}
    absent = () if art.accumulator_pressures else ACCUMULATOR_CHANNELS
    if art.rig_record:
        meta["rig"] = _rig(
            run.strut, art.recorded_rate_hz or run.rate_hz, art.recorded_area_m2, absent
        )
    if art.calibration_record:
        meta["calibration"] = _calibration(run.rate_hz, absent)
    if art.segment_markers:  # without markers the file is as another logger writes it
        meta["procedure"] = {
            "name": run.plan.name,
            "description": run.plan.description,
            "source": "",
            "segments": str(len(run.plan.segments)),
            "duration_s": f"{run.plan.end_s - PLAN_START_S:.6g}",
            "start_m": "0",
        }
    if art.model_record:
        meta["model_nominal"] = {
            "piston_diameter_m": repr(run.strut.piston_diameter_m),
            "acc1_gas_volume_m3": repr(run.strut.acc1_volume_m3),
            "acc1_charge_pressure_Pa": repr(run.strut.charge_pressure_Pa),
            "acc2_gas_volume_m3": repr(run.strut.acc2_volume_m3),
            "acc2_charge_pressure_Pa": repr(run.strut.charge_pressure_Pa),
        }
        for key in art.model_record_omit:
            meta["model_nominal"].pop(key, None)
    meta["software"] = {"generator": "tests/truth (analytic truth strut)"}
    if art.conventions_record:
        meta["conventions"] = dict(CONVENTIONS)
        if art.displacement_in_extension:
            meta["conventions"] |= {
                "displacement": "positive in extension (strut lengthening); 0 = charge position",
                "velocity": "positive in extension",
            }
        if art.force_in_tension:
            meta["conventions"]["force"] = "positive in tension (the strut pulling)"
    meta["run"] = {
        "started_utc": "2026-12-01T09:00:00+00:00",
        "backend": "truth-generator",
        "seed": str(run.seed),
        "daq_rate_Hz": f"{run.rate_hz:g}",
        "planned_duration_s": f"{run.plan.end_s - PLAN_START_S:.6g}",
    }
    meta["backend"] = {"backend": "truth-generator", "seed": str(run.seed)}
    return meta


def _ns(t_s: float, rate_hz: float) -> int:
    """DAQ time [ns] of the sample at or after ``t_s``."""
    return math.ceil(t_s * rate_hz - 1e-9) * round(1e9 / rate_hz)


def _write(
    run: GeneratedRun,
    daq: dict[str, np.ndarray],
    keep: np.ndarray,
) -> None:
    from rigctl.recording import RunWriter
    from rigctl.recording.schema import SAMPLE_DTYPE, empty_samples

    art, rate = run.artefacts, run.rate_hz
    n = keep.size
    block_all = empty_samples(n)
    for name in SAMPLE_DTYPE.names:
        if name in daq:
            block_all[name] = daq[name]
    # another tool's sign conventions (``Artefacts.displacement_in_extension``, ``…_in_tension``)
    for name in ("displacement", "setpoint") if art.displacement_in_extension else ():
        block_all[name] = -block_all[name]
    if art.force_in_tension:
        block_all["force"] = -block_all["force"]
    # events (daq_time_ns, order, kind, payload) in DAQ time order
    events: list[tuple[int, int, str, dict[str, Any]]] = [
        (0, 0, "event", _event(0, "state", "armed: servo on, tracking the current position"))
    ]
    segs = run.plan.segments
    started: list[Segment] = []
    for s in segs:
        t0 = _ns(s.t_start_s, rate)
        if run.safe_s is not None and s.t_start_s >= run.safe_s:
            break
        started.append(s)
        events.append((t0, 2, "start", {"segment": s}))
        ends_at = s.t_end_s
        if run.safe_s is not None and ends_at > run.safe_s:
            continue
        events.append((_ns(ends_at, rate), 1, "end", {"segment": s, "completed": True}))
    for t_gap, lost in run.gaps:
        k = round(t_gap * rate)
        events.append(
            (
                _ns(t_gap, rate),
                3,
                "event",
                _event(
                    _ns(t_gap, rate),
                    "gap",
                    f"{lost} samples lost on the CAN link (seq {k}-{k + lost - 1})",
                    "warning",
                    {"first_seq": k, "lost": lost},
                ),
            )
        )
    if run.abort_s is not None and run.safe_s is not None:
        t_lim, t_safe = _ns(run.abort_s, rate), _ns(run.safe_s, rate)
        value = float(daq["force"][round(run.abort_s * rate)])
        reason = (
            f"limit exceeded: force {value * 1e-3:.4g} kN exceeds the limit "
            f"{FORCE_LIMIT_N * 1e-3:g} kN"
        )
        cut = started[-1]
        events += [
            (t_lim, 4, "event", _event(t_lim, "limit", reason, "error", {
                "quantity": "force", "field": "force", "value": value,
                "allowed": f"|force| <= {FORCE_LIMIT_N:g} N"})),
            (t_lim, 5, "event", _event(t_lim, "abort", f"run aborted: {reason}", "error",
                                       {"reason": reason, "cause": "limit"})),
            (t_safe - 1, 6, "command", {"daq_time_ns": t_safe - round(1e9 / rate),
                                        "kind": "safe_state", "reason": reason}),
            (t_safe, 7, "end", {"segment": cut, "completed": False}),
            (t_safe, 8, "event", _event(t_safe, "state",
                                        "safe state: actuator held, CVV 0 A, SV10 de-energised "
                                        f"({reason})", "info", {"reason": reason})),
        ]  # fmt: skip
        closed = f"run aborted: {reason}"
    else:
        t_end = _ns(run.plan.end_s, rate)
        events += [
            (t_end, 6, "command", {"daq_time_ns": t_end, "kind": "safe_state",
                                   "reason": "run complete"}),
            (t_end, 8, "event", _event(t_end, "state", "safe state: actuator held, CVV 0 A, "
                                       "SV10 de-energised (run complete)", "info",
                                       {"reason": "run complete"})),
        ]  # fmt: skip
        closed = "normally"
    # submit commands: the queue is kept QUEUE_DEPTH segments ahead of the one running
    submits: list[tuple[int, int, str, dict[str, Any]]] = []
    for i, s in enumerate(segs):
        when = 0 if i < QUEUE_DEPTH else _ns(segs[i - QUEUE_DEPTH].t_start_s, rate)
        if run.safe_s is not None and when > _ns(run.safe_s, rate):
            break
        submits.append((when, 0, "command", _submit(s, when)))
    if art.oil_temperature_C is not None:
        for start in np.arange(0.0, run.duration_s - OIL_READING_S, OIL_READING_S):
            when = _ns(float(start), rate)
            record = {
                "daq_time_ns": when,
                "window_s": OIL_READING_S,
                "samples": round(OIL_READING_S * rate),
                "temperature_K": run.oil_temperature_K(float(start) + 0.5 * OIL_READING_S),
            }
            events.append((when, 3, "condition", record))
    events = sorted(events + submits, key=lambda e: (e[0], e[1]))
    with RunWriter(run.path) as writer:
        for name, record in _metadata(run).items():
            writer.add_metadata(name, record)
        if art.segment_markers:
            writer.write_command({"daq_time_ns": 0, "kind": "arm"})
        t_ns = block_all["daq_time_ns"]
        per_block = max(1, round(BLOCK_S * rate))
        e = 0
        for a in range(0, n, per_block):
            b = min(n, a + per_block)
            part = block_all[a:b][keep[a:b]]
            last_ns = int(t_ns[b - 1])
            if part.size:
                writer.write_samples(part, np.full(part.size, last_ns + 2_000_000, np.int64))
            while e < len(events) and events[e][0] <= last_ns:
                _emit(writer, events[e], art)
                e += 1
        for ev in events[e:]:
            _emit(writer, ev, art)
        writer.finish(closed=closed[:500])


def _event(
    t_ns: int, kind: str, message: str, severity: str = "info", data: dict[str, Any] | None = None
) -> dict[str, Any]:
    return {
        "daq_time_ns": t_ns,
        "kind": kind,
        "message": message,
        "severity": severity,
        "data": dict(data or {}),
    }


def _submit(s: Segment, t_ns: int) -> dict[str, Any]:
    v1, v2 = SELECTIONS[s.selection]
    return {
        "daq_time_ns": t_ns,
        "kind": "submit",
        "index": s.index,
        "target_m": s.target_m,
        "velocity_m_s": s.speed_m_s,
        "accel_m_s2": s.accel_m_s2,
        "dwell_s": s.dwell_s,
        "cvv_current_A": s.current_A,
        "valve1": v1,
        "valve2": v2,
        "actions": s.actions(),
    }


def _emit(writer: Any, ev: tuple[int, int, str, dict[str, Any]], art: Artefacts) -> None:
    t_ns, _, what, payload = ev
    if what == "event":
        writer.write_event(payload)
    elif what == "condition":
        writer.write_condition(payload)
    elif what == "command":
        if art.segment_markers:
            writer.write_command(payload)
    elif art.segment_markers:  # a segment start or end: the bench's event and the marker
        s: Segment = payload["segment"]
        phase = what
        if phase == "end" and not art.end_markers:
            return
        if phase == "start":
            writer.write_event(_event(t_ns, "segment_start", f"segment {s.index} started",
                                      data={"index": s.index}))  # fmt: skip
        else:
            done = bool(payload["completed"])
            writer.write_event(
                _event(
                    t_ns,
                    "segment_end",
                    f"segment {s.index} ended" if done else
                    f"segment {s.index} cut short by the safe state",
                    "info" if done else "warning",
                    {"index": s.index, "completed": done},
                )
            )  # fmt: skip
        record = s.record() | {
            "daq_time_ns": t_ns,
            "phase": phase,
            "velocity_m_s": s.nominal_velocity_m_s,
        }
        if art.displacement_in_extension:  # the markers' velocities and positions too
            for key in ("nominal_velocity_m_s", "velocity_m_s", "start_m", "target_m"):
                record[key] = -float(str(record[key]))
            record["actions"] = [{**a, "at_position_m": -a["at_position_m"]} for a in s.actions()]
        if phase == "end":
            record["completed"] = bool(payload["completed"])
        writer.write_segment(record)

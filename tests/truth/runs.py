"""The generated runs the tests share, each made once per test session.

``get(name, tmp_path_factory)`` returns the ``GeneratedRun`` of one entry of ``SPECS`` (plan,
rate, artefacts, seed), writing its MCAP file into a session folder the first time. Entries are
short: the whole set is written in a few seconds.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

from tests.truth import plan as P
from tests.truth.bench import Abort, Artefacts, GeneratedRun, generate
from tests.truth.strut import TRUTH, FrictionBranch, TruthStrut

#: no noise of any kind: for checks of the physics against the formulas
QUIET = Artefacts(noise=False, current_noise_A=0.0, ripple_A_pp=0.0)
#: the realistic default: sensor noise, measured current with 1 mA noise and PWM ripple
REAL = Artefacts()


@dataclass(frozen=True)
class Spec:
    plan: Callable[[], P.Plan]
    rate_hz: float
    artefacts: Artefacts
    seed: int
    strut: TruthStrut = TRUTH


#: the truth strut with a stick-slip peak within the first few mm/s, as the thesis' fig. 4.11
#: has it (v_S 4 and 5 mm/s, not 12 and 16): a breakaway peak that lasts about 10 ms at
#: 0.5 m/s², which a misalignment of a few ms between the strokes' traces cuts into
SHARP_PEAK = replace(
    TRUTH,
    friction_compression=FrictionBranch(118.0, 52.0, 0.004),
    friction_rebound=FrictionBranch(165.0, 80.0, 0.005),
)


#: w/u_k of the "damping-2k-progressive" runs' main stages: 5 % to 95 % open over
#: u_k ∓ 2.94·0.25·u_k, about ±74 % of the knee velocity (a valve with no knee)
PROGRESSIVE_WIDTH_REL = 0.25
PROGRESSIVE = replace(
    TRUTH,
    compression=replace(TRUTH.compression, opening_width_rel=PROGRESSIVE_WIDTH_REL),
    rebound=replace(TRUTH.rebound, opening_width_rel=PROGRESSIVE_WIDTH_REL),
)


#: the thermal gas' time constant [s] and leak [1/s] of the "thermal-*" runs
THERMAL_TAU_S = 2.0
LEAK_PER_S = 5e-4

#: the truth strut with no stick-slip peak and no viscous rise: a Coulomb level from rest
#: (F_S = F_C), as on a seal whose breakaway is its sliding friction
FLAT_FRICTION = replace(
    TRUTH,
    friction_compression=FrictionBranch(48.0, 48.0, 0.012),
    friction_rebound=FrictionBranch(72.0, 72.0, 0.016),
    viscous_N_s_m=0.0,
)


#: a friction whose stick-slip tail lasts into the dynamic band: 3 N above the Coulomb level
#: at rest, 1.5 N at 0.1 m/s, 0.2 N at 0.2 m/s, nothing at 0.35 m/s (v_S 0.12 m/s), no viscous
#: rise: on one accumulator selection its magnitude falls as the pressure rate grows, which a
#: load cell lagging the pressures would give too
SLOW_TAIL = replace(
    TRUTH,
    friction_compression=FrictionBranch(51.0, 48.0, 0.12),
    friction_rebound=FrictionBranch(75.0, 72.0, 0.12),
    viscous_N_s_m=0.0,
)


#: the "*-skew" runs' pressures read this much later than the load cell [s], unrecorded
PRESSURE_SKEW_S = 0.6e-3

#: (compression, rebound) [N/Pa]: the "*-pressure-friction" runs' seal friction grows by this
#: times p_strut (4 and 6 N/MPa: +24 N and +36 N at 6 MPa over the flat 48 / 72 N)
FRICTION_PRESSURE_N_PA = (4e-6, 6e-6)
#: the flat-friction strut whose friction grows with the strut pressure
PRESSURE_FRICTION = replace(FLAT_FRICTION, friction_pressure_N_Pa=FRICTION_PRESSURE_N_PA)
#: ... and the strut whose friction's stick-slip tail still falls through the dynamic band
SLOW_TAIL_PRESSURE_FRICTION = replace(SLOW_TAIL, friction_pressure_N_Pa=FRICTION_PRESSURE_N_PA)
#: the damping sweep of the pressure-friction runs: three currents (three damping pressures at
#: each speed), speeds over the dynamic friction's band
PRESSURE_FRICTION_VELOCITIES = (0.05, 0.09, 0.13, 0.18, 0.24, 0.30, 0.37, 0.45)

#: the "friction-2k-repeats-zero-drift" run's load-cell zero rises by this [N/s] (1 N/s:
#: 3.7 N between a stroke and its repeat, 15 N over the run) ...
LOAD_CELL_DRIFT_N_S = 1.0
#: ... and the "friction-2k-repeats-friction-drift" run's friction by this fraction per second
#: (2 %/s: 3.6 N of the 48 N compression level, 5.3 N of the 72 N rebound one between repeats)
FRICTION_DRIFT_PER_S = 0.02

#: the "sine-1k-zero-drift" run's load-cell zero drift [N/s]
SINE_ZERO_DRIFT_N_S = 2.0

#: the "*-stamp-jitter*" runs' time-stamp jitter [s rms] (clipped at bench.STAMP_JITTER_CLIP)
STAMP_JITTER_S = 2e-4

#: a few fast strokes: enough for the constants that matter at speed (filter delays, area)
FAST = (0.13, 0.3, 0.55, 0.7)


def _spring_damping_plan() -> P.Plan:
    """One slow spring cycle on accumulator 1 and a damping sweep with rests between the
    strokes."""
    return P.timed(
        "truth-spring-damping",
        "spring cycle and a damping sweep",
        [
            *P.spring_plan(strokes={"1": 0.02}).segments,
            *P.damping_plan(velocities=(0.1, 0.45), currents=(0.75,), dwell_s=0.3).segments,
        ],
    )


SPECS: dict[str, Spec] = {
    "damping-1k": Spec(lambda: P.damping_plan(currents=(0.0, 1.5)), 1000.0, REAL, 1),
    "damping-2k": Spec(P.damping_plan, 2000.0, REAL, 2),
    # ... with 20 kPa of 50 Hz mains hum on every pressure channel
    "damping-2k-hum": Spec(P.damping_plan, 2000.0, Artefacts(pressure_hum=(20e3, 50.0)), 64),
    # CVV current changes in the middle of strokes: recorded in the segments' actions, shown
    # only by the measured current, and recorded but not measured
    "cvv-switch-2k": Spec(P.cvv_switch_plan, 2000.0, REAL, 41),
    "cvv-switch-2k-unrecorded": Spec(lambda: P.cvv_switch_plan(recorded=False), 2000.0, REAL, 42),
    "cvv-switch-2k-unmeasured": Spec(
        P.cvv_switch_plan, 2000.0, Artefacts(current_measured=False), 43
    ),
    # a main stage that opens progressively: no knee, no single blow-off point
    "damping-2k-progressive": Spec(P.damping_plan, 2000.0, REAL, 44, PROGRESSIVE),
    "damping-5k": Spec(lambda: P.damping_plan(currents=(0.0, 1.5)), 5000.0, REAL, 3),
    # a slow logger: 200 Hz, where rigctl's default velocity bandwidth (50 Hz) is not below a
    # quarter of the rate
    "damping-200": Spec(
        lambda: P.damping_plan(velocities=(0.05, 0.1, 0.2), currents=(0.75,)), 200.0, REAL, 41
    ),
    "damping-2k-no-markers": Spec(P.damping_plan, 2000.0, Artefacts(segment_markers=False), 4),
    "damping-2k-spikes-gaps": Spec(P.damping_plan, 2000.0, Artefacts(spikes_per_s=2.0, gaps=6), 5),
    "damping-2k-no-end-markers": Spec(
        lambda: P.damping_plan(velocities=(0.1, 0.45), currents=(0.75,)),
        2000.0,
        Artefacts(end_markers=False),
        23,
    ),
    "damping-2k-no-calibration": Spec(
        P.damping_plan, 2000.0, Artefacts(calibration_record=False), 6
    ),
    "damping-2k-no-rig": Spec(P.damping_plan, 2000.0, Artefacts(rig_record=False), 7),
    "damping-1k-recorded-as-2k": Spec(
        lambda: P.damping_plan(velocities=(0.1, 0.45), currents=(0.75,)),
        1000.0,
        Artefacts(recorded_rate_hz=2000.0),
        16,
    ),
    "abort-runaway": Spec(
        lambda: P.damping_plan(currents=(0.75, 1.5)),
        2000.0,
        Artefacts(abort=Abort(stroke=19, after="runaway")),
        8,
    ),
    "abort-hold": Spec(
        lambda: P.damping_plan(currents=(0.75, 1.5)),
        2000.0,
        Artefacts(abort=Abort(stroke=30, after="hold")),
        9,
    ),
    "damping-2k-slow-coil": Spec(
        lambda: P.damping_plan(velocities=(0.1, 0.45), currents=(0.0, 1.5, 0.4), moves=False),
        2000.0,
        Artefacts(coil_tau_s=0.25),
        17,
    ),
    "damping-2k-p-strut-offset": Spec(
        lambda: P.damping_plan(velocities=(0.1, 0.45), currents=(0.75,), dwell_s=0.3),
        2000.0,
        Artefacts(p_strut_offset_Pa=60e3),
        18,
    ),
    # the force scales: a rig record of the thesis' 32 mm piston for the 36 mm plunger, every
    # pressure transducer 3 % high, the load cell 0.5 % high
    "damping-2k-area-of-another-strut": Spec(
        lambda: P.damping_plan(velocities=(0.1, 0.45), currents=(0.75,), dwell_s=0.3),
        2000.0,
        Artefacts(recorded_area_m2=math.pi / 4 * 0.032**2),
        19,
    ),
    "damping-2k-pressure-gain": Spec(
        lambda: P.damping_plan(velocities=(0.1, 0.45), currents=(0.75,), dwell_s=0.3),
        2000.0,
        Artefacts(pressure_gain=1.03),
        20,
    ),
    "damping-2k-p-strut-gain": Spec(
        lambda: P.damping_plan(velocities=(0.1, 0.45), currents=(0.75,), dwell_s=0.3),
        2000.0,
        Artefacts(p_strut_gain=1.02),
        22,
    ),
    # each condition twice (the current's strokes again): with the oil warming, and without
    "damping-2k-repeats": Spec(
        lambda: P.damping_plan(velocities=(0.1, 0.45), currents=(0.75, 0.75)), 2000.0, REAL, 24
    ),
    "damping-2k-repeats-warming": Spec(
        lambda: P.damping_plan(velocities=(0.1, 0.45), currents=(0.75, 0.75)),
        2000.0,
        Artefacts(damping_drift_per_s=5e-3),
        25,
    ),
    "damping-2k-displacement-gain": Spec(
        lambda: P.damping_plan(velocities=(0.06, 0.1, 0.2), currents=(0.75,)),
        2000.0,
        Artefacts(displacement_gain=1.03),
        28,
    ),
    "damping-2k-both-valve2-stuck": Spec(
        lambda: P.damping_plan(velocities=(0.1, 0.45), currents=(0.75,), selection="both"),
        2000.0,
        Artefacts(valve2_stuck_closed=True),
        29,
    ),
    # one slow spring cycle and a damping sweep with rests between the strokes: accumulator
    # 1's oil-side transducer reads 50 kPa low (its gas side and p_strut read true) ...
    "spring-damping-2k-acc1-oil-offset": Spec(
        _spring_damping_plan, 2000.0, Artefacts(p_acc_oil_offset_Pa=(-50e3, 0.0)), 45
    ),
    # the same plan and noise (one seed) in rigctl's sign conventions, written by a tool that
    # counts displacement positive in extension and force in tension and says so in its
    # conventions record, and the same without the record
    "spring-damping-2k": Spec(_spring_damping_plan, 2000.0, REAL, 60),
    "spring-damping-2k-extension-tension": Spec(
        _spring_damping_plan,
        2000.0,
        Artefacts(displacement_in_extension=True, force_in_tension=True),
        60,
    ),
    "spring-damping-2k-extension-no-record": Spec(
        _spring_damping_plan,
        2000.0,
        Artefacts(displacement_in_extension=True, conventions_record=False),
        60,
    ),
    # ... and on "both" (recorded open) with valve 2 stuck closed
    "spring-damping-2k-both-valve2-stuck": Spec(
        lambda: P.timed(
            "truth-spring-damping-both",
            "spring cycle and a damping sweep on both accumulators",
            [
                *P.spring_plan(strokes={"both": 0.02}).segments,
                *P.damping_plan(
                    velocities=(0.1, 0.45), currents=(0.75,), selection="both", dwell_s=0.3
                ).segments,
            ],
        ),
        2000.0,
        Artefacts(valve2_stuck_closed=True),
        46,
    ),
    "damping-2k-both": Spec(
        lambda: P.damping_plan(velocities=(0.1, 0.45), currents=(0.75,), selection="both"),
        2000.0,
        REAL,
        30,
    ),
    # a logger that samples on its ADC's clock and stamps in software: 0.2 ms rms on 1 ms;
    # the same with a clock set while recording and samples lost; float32-second stamps at
    # 5 kHz, 60 s after the logger started (3.8 µs resolution)
    "damping-1k-stamp-jitter": Spec(
        lambda: P.damping_plan(velocities=(0.1, 0.3, 0.6), currents=(0.75,)),
        1000.0,
        Artefacts(stamp_jitter_s=STAMP_JITTER_S),
        51,
    ),
    "damping-1k-stamp-jitter-clock-step-gaps": Spec(
        lambda: P.damping_plan(velocities=(0.1, 0.3, 0.6), currents=(0.75,)),
        1000.0,
        Artefacts(stamp_jitter_s=STAMP_JITTER_S, clock_step=(2.0, 0.005), gaps=3),
        52,
    ),
    "damping-5k-float32-stamps": Spec(
        lambda: P.damping_plan(velocities=(0.1, 0.3, 0.6), currents=(0.75,)),
        5000.0,
        Artefacts(stamps_float32_since_s=60.0),
        53,
    ),
    "damping-2k-clock-step": Spec(
        lambda: P.damping_plan(velocities=(0.1, 0.45), currents=(0.75,), dwell_s=0.3),
        2000.0,
        Artefacts(clock_step=(2.0, 0.005)),
        31,
    ),
    "damping-2k-p-strut-saturates": Spec(
        lambda: P.damping_plan(velocities=(0.1, 0.45), currents=(0.75,), dwell_s=0.3),
        2000.0,
        Artefacts(p_strut_saturates_Pa=9.0e6),
        32,
    ),
    "damping-2k-load-cell-gain": Spec(
        lambda: P.damping_plan(velocities=(0.1, 0.45), currents=(0.75,), dwell_s=0.3),
        2000.0,
        Artefacts(load_cell_gain=1.005),
        21,
    ),
    "friction-2k": Spec(P.friction_plan, 2000.0, REAL, 10),
    "friction-2k-spikes": Spec(P.friction_plan, 2000.0, Artefacts(spikes_per_s=3.0), 11),
    "friction-2k-slow-tail": Spec(P.friction_plan, 2000.0, REAL, 61, SLOW_TAIL),
    # the pressures 0.6 ms late against the load cell, beyond their recorded filters' delay
    "friction-2k-flat-skew": Spec(
        P.friction_plan, 2000.0, Artefacts(pressure_skew_s=PRESSURE_SKEW_S), 31, FLAT_FRICTION
    ),
    # no filters recorded: the pressures' 4th-order 200 Hz filter lags the load cell's
    # 2nd-order 350 Hz by 1.44 ms, uncompensated
    "friction-2k-flat-no-calibration": Spec(
        P.friction_plan, 2000.0, Artefacts(calibration_record=False), 32, FLAT_FRICTION
    ),
    # a seal friction that grows with the strut pressure, on a sweep at three currents; and a
    # pure skew (0.6 ms) on the same sweep with a flat friction
    "damping-2k-pressure-friction": Spec(
        lambda: P.damping_plan(velocities=PRESSURE_FRICTION_VELOCITIES),
        2000.0,
        REAL,
        37,
        PRESSURE_FRICTION,
    ),
    "damping-2k-pressure-friction-slow-tail": Spec(
        lambda: P.damping_plan(velocities=PRESSURE_FRICTION_VELOCITIES),
        2000.0,
        REAL,
        63,
        SLOW_TAIL_PRESSURE_FRICTION,
    ),
    "damping-2k-flat-skew": Spec(
        lambda: P.damping_plan(velocities=PRESSURE_FRICTION_VELOCITIES),
        2000.0,
        Artefacts(pressure_skew_s=PRESSURE_SKEW_S),
        38,
        FLAT_FRICTION,
    ),
    # the same with two strokes each way: too few for a fit on the pressure rate
    "damping-2k-flat-two-speeds-no-calibration": Spec(
        lambda: P.damping_plan(velocities=(0.1, 0.2), currents=(1.5,)),
        2000.0,
        Artefacts(calibration_record=False),
        33,
        FLAT_FRICTION,
    ),
    # the fast friction strokes twice (on the flat-friction strut, whose level is the same at
    # every speed): repeats that agree, a load cell whose zero drifts
    # between them, a friction that changes between them
    "friction-2k-repeats": Spec(
        lambda: P.friction_plan(repeats=2), 2000.0, REAL, 34, FLAT_FRICTION
    ),
    "friction-2k-repeats-zero-drift": Spec(
        lambda: P.friction_plan(repeats=2),
        2000.0,
        Artefacts(load_cell_zero_drift_N_s=LOAD_CELL_DRIFT_N_S),
        35,
        FLAT_FRICTION,
    ),
    "friction-2k-repeats-friction-drift": Spec(
        lambda: P.friction_plan(repeats=2),
        2000.0,
        Artefacts(friction_drift_per_s=FRICTION_DRIFT_PER_S),
        36,
        FLAT_FRICTION,
    ),
    "spring-2k": Spec(P.spring_plan, 2000.0, REAL, 12),
    # ... on a bench with no accumulator pressure transducer (the load cell and p_strut only)
    "spring-2k-no-acc": Spec(P.spring_plan, 2000.0, Artefacts(accumulator_pressures=False), 12),
    # a servo valve's dither: 5 µm at 73 Hz (±2.3 mm/s), at 1 kHz, on 18 mm/s strokes and a
    # slow damping sweep
    "ripple-1k": Spec(
        lambda: P.timed(
            "truth-ripple",
            "spring cycle and a slow damping sweep",
            [
                *P.spring_plan(strokes={"1": 0.02}).segments,
                *P.damping_plan(velocities=(0.03, 0.05, 0.1), currents=(0.75,)).segments,
            ],
        ),
        1000.0,
        Artefacts(servo_ripple_m=5e-6, servo_ripple_Hz=73.0),
        24,
    ),
    # a noisy current monitor without segment markers: 12 mA rms and 50 mA peak-to-peak PWM
    # ripple at 1130 Hz (aliased to 130 Hz at 1 kHz)
    "damping-1k-no-markers-noisy-current": Spec(
        lambda: P.damping_plan(velocities=(0.05, 0.1, 0.2, 0.4), currents=(0.3, 1.2)),
        1000.0,
        Artefacts(
            segment_markers=False, current_noise_A=12e-3, ripple_A_pp=50e-3, ripple_Hz=1130.0
        ),
        25,
    ),
    # the spring cycles without segment markers, strokes cut by lost samples
    "spring-2k-no-markers-gaps": Spec(
        P.spring_plan, 2000.0, Artefacts(segment_markers=False, gaps=10, gap_samples=(3, 8)), 26
    ),
    # breakaways from strokes at 10, 30 and 100 mm/s, twice each way
    "breakaway-2k": Spec(P.breakaway_plan, 2000.0, Artefacts(model_record=True), 19, SHARP_PEAK),
    # the same strokes started at 25 m/s²: no breakaway the sensors resolve
    "breakaway-2k-fast-starts": Spec(
        lambda: P.breakaway_plan(accel=25.0), 2000.0, Artefacts(model_record=True), 22, SHARP_PEAK
    ),
    # no stick-slip peak (static = dynamic): a largest value of a noisy plateau is its noise's
    "breakaway-1k-flat": Spec(P.breakaway_plan, 1000.0, REAL, 26, FLAT_FRICTION),
    # the damping envelope's fast starts (no breakaway resolved) on that strut, with its model
    "damping-2k-flat-friction-model": Spec(
        lambda: P.damping_plan(currents=(0.75,)),
        2000.0,
        Artefacts(model_record=True),
        27,
        FLAT_FRICTION,
    ),
    # the damping envelope on the strut whose stick-slip peak decays within a few mm/s (the
    # look-up's nominal decay is 50 mm/s), with its model: beside breakaway-2k for identify
    "damping-2k-sharp-peak-model": Spec(
        lambda: P.damping_plan(currents=(0.75,)),
        2000.0,
        Artefacts(model_record=True),
        28,
        SHARP_PEAK,
    ),
    # an oil thermometer on /rig/conditions: warming 30 -> 70 °C over the run, and at 30 °C
    "damping-2k-warming": Spec(
        lambda: P.damping_plan(currents=(0.75,)),
        2000.0,
        Artefacts(oil_temperature_C=(30.0, 70.0)),
        29,
    ),
    "damping-2k-cool": Spec(
        lambda: P.damping_plan(currents=(0.75,)),
        2000.0,
        Artefacts(oil_temperature_C=(30.0, 30.0)),
        30,
    ),
    "breakaway-2k-encoder-10um": Spec(
        P.breakaway_plan, 2000.0, Artefacts(displacement_step_m=1e-5), 20, SHARP_PEAK
    ),
    "breakaway-2k-encoder-25um": Spec(
        P.breakaway_plan, 2000.0, Artefacts(displacement_step_m=2.5e-5), 21, SHARP_PEAK
    ),
    "quiet-2k": Spec(
        lambda: P.damping_plan(velocities=(0.1, 0.45), currents=(0.75,)), 2000.0, QUIET, 13
    ),
    # the quiet run with the pressures read 0.6 ms late (``pressure_skew_s``)
    "quiet-2k-pressure-skew": Spec(
        lambda: P.damping_plan(velocities=(0.1, 0.45), currents=(0.75,)),
        2000.0,
        replace(QUIET, pressure_skew_s=PRESSURE_SKEW_S),
        13,
    ),
    # an ideal gas with Newtonian heat exchange (τ = 2 s) in accumulator 1: strokes at 3 and
    # 20 mm/s (stroke time 5 τ and 0.75 τ), tight and leaking 0.05 %/s (180 %/h)
    "thermal-spring-1k": Spec(
        lambda: P.thermal_spring_plan(speeds=(0.003, 0.02)),
        1000.0,
        Artefacts(gas_time_constant_s=THERMAL_TAU_S),
        19,
    ),
    "thermal-leak-1k": Spec(
        lambda: P.thermal_spring_plan(speeds=(0.003, 0.02)),
        1000.0,
        Artefacts(gas_time_constant_s=THERMAL_TAU_S, gas_leak_per_s=LEAK_PER_S),
        20,
    ),
    # the same two with a model record (the strut's geometry and charges), which identify
    # takes as its nominal
    "thermal-spring-1k-model": Spec(
        lambda: P.thermal_spring_plan(speeds=(0.003, 0.02)),
        1000.0,
        Artefacts(gas_time_constant_s=THERMAL_TAU_S, model_record=True),
        19,
    ),
    "thermal-leak-1k-model": Spec(
        lambda: P.thermal_spring_plan(speeds=(0.003, 0.02)),
        1000.0,
        Artefacts(gas_time_constant_s=THERMAL_TAU_S, gas_leak_per_s=LEAK_PER_S, model_record=True),
        20,
    ),
    "thermal-slow-1k": Spec(
        lambda: P.thermal_spring_plan(speeds=(0.003,)),
        1000.0,
        Artefacts(gas_time_constant_s=THERMAL_TAU_S),
        21,
    ),
    "thermal-fast-1k": Spec(
        lambda: P.thermal_spring_plan(speeds=(0.02,), repeats=2),
        1000.0,
        Artefacts(gas_time_constant_s=THERMAL_TAU_S),
        22,
    ),
    # two repeated 20 mm/s cycles, the first after a 4 s rest at -L (the gas near the wall's
    # temperature), the second right after the first's rebound (0.5 s): the repeats differ by
    # their thermal history, tens of N at every displacement and in their slopes; at 2 and 5 kHz
    "thermal-repeat-2k": Spec(
        lambda: P.thermal_spring_plan(speeds=(0.02,), repeats=2, approach_dwell_s=4.0),
        2000.0,
        Artefacts(gas_time_constant_s=THERMAL_TAU_S),
        23,
    ),
    "thermal-repeat-5k": Spec(
        lambda: P.thermal_spring_plan(speeds=(0.02,), repeats=2, approach_dwell_s=4.0),
        5000.0,
        Artefacts(gas_time_constant_s=THERMAL_TAU_S),
        23,
    ),
    "sine-1k": Spec(P.sine_plan, 1000.0, REAL, 14),
    "sine-5k": Spec(P.sine_plan, 5000.0, REAL, 15),
    # load-cell spikes (10 a second, ±2-4 kN) in the cycles and in the 1 s rest at the centre
    # where the static force is measured; 4 cycles a test (1 settling)
    # the force limit trips 60 % of the way through the third test's cycles; the actuator holds
    "sine-1k-abort": Spec(
        lambda: P.sine_plan(cycles=4), 1000.0, Artefacts(abort=Abort(2, 0.6, "hold", "sine")), 17
    ),
    "sine-1k-spikes": Spec(
        lambda: P.sine_plan(cycles=4, rest_s=1.0), 1000.0, Artefacts(spikes_per_s=10.0), 16
    ),
    # accumulator 1 an ideal gas with Newtonian heat exchange (τ = 2 s): the gas force at the
    # centre crossings is not the rest's (the gas' temperature lags), and it drifts from cycle
    # to cycle; recorded with the accumulator pressures, and without them (a crank dyno's
    # channels: load cell, displacement, p_strut)
    "sine-1k-thermal": Spec(P.sine_plan, 1000.0, Artefacts(gas_time_constant_s=THERMAL_TAU_S), 44),
    # the sine tests with the load cell's zero rising from the first sample on
    "sine-1k-zero-drift": Spec(
        P.sine_plan, 1000.0, Artefacts(load_cell_zero_drift_N_s=SINE_ZERO_DRIFT_N_S), 62
    ),
    "sine-1k-thermal-no-acc": Spec(
        P.sine_plan,
        1000.0,
        Artefacts(gas_time_constant_s=THERMAL_TAU_S, accumulator_pressures=False),
        44,
    ),
}

_CACHE: dict[str, GeneratedRun] = {}


def get(name: str, tmp_path_factory: Any) -> GeneratedRun:
    """The run ``name`` of ``SPECS``, generated on first use in this session."""
    if name not in _CACHE:
        spec = SPECS[name]
        folder = tmp_path_factory.getbasetemp() / "truth-runs"
        folder.mkdir(exist_ok=True)
        _CACHE[name] = generate(
            folder / f"{name}.mcap",
            spec.plan(),
            spec.rate_hz,
            spec.artefacts,
            strut=spec.strut,
            seed=spec.seed,
        )
    return _CACHE[name]

"""The whole strut: gas spring, valve-block damping and seal friction (thesis 4.4, eq. 4.20).

Total force, positive when the strut pushes back in compression::

    F = (p_spring + ΔP_damping) · A_piston + F_friction                   (eq. 4.20 + 4.2)

``p_spring`` is the gauge oil pressure on the accumulator side of the valve block, from the gas
stepper (``rigctl.model.gas.gas_step``: BWR gas, energy equation, oil compressibility, flow split,
SV10 delay); ``ΔP_damping`` the valve block's pressure drop (``rigctl.model.damping``) at the
flow through it; ``F_friction`` the look-up of fig. 4.11 (``rigctl.model.friction``). The strut
pressure (strut side of the valve block) is ``p_strut = p_spring + ΔP``.

One sample, in this order (one compiled loop, ``_strut_loop``):

1. Piston volume change ``dV = A_piston · (x[i] − x[i−1])`` goes to the gas stepper with
   ``dt = t[i] − t[i−1]`` and the valve commands, which returns the oil pressure and updates the
   flows ``q_acc1``, ``q_acc2`` into the accumulators. Using displacement differences (not
   ``v·dt``) keeps the gas volume locked to the displacement: no drift over long runs. (A
   cavity, below, first takes its share: the gas volume is locked to displacement and cavity.)
2. Flow through the valve block: the piston flow ``A·v`` less what compressing the oil absorbs
   in this step (eq. 4.7, compliance V_oil/β): ``q_valve = A·v − (dV/dt −
   q_acc1 − q_acc2)``. With ``v`` from the displacement this is ``q_acc1 + q_acc2``. With both
   SV10 valves fully closed (locked) no oil passes the block and the damping is zero, as it
   must be: the strut is then the oil column only. (The compressed oil is taken to sit on the
   strut side of the block: the strut cylinder holds most of it.)
3. ``ΔP`` from the valve-block characteristic at the CVV current; friction at ``v``.

Cavitation (not in the thesis; ``cavitation_enabled``, ``cavitation_pressure_Pa``). The
model of eq. 4.20 has the strut pressure ``p_spring + ΔP``; in a fast rebound at low CVV current
(0 A: the CVV is shut and only ``C_d·A_p`` and the rebound blow-off path carry the flow) the
rebound pressure drop the orifices need for the piston flow exceeds the accumulator-side pressure,
and ``p_strut`` would go below absolute zero (down to −2.2 MPa gauge in the 1 m/s rebound strokes
of ``procedures/damping-envelope.toml``).
Oil cannot carry that tension: the strut chamber cavitates at about its air-release/vapour
pressure, assumed a few kPa absolute (``cavitation_pressure_Pa``, default 3 kPa; the vapour
pressure of mineral oil itself is far lower, the dissolved air comes out first). The chamber
then holds a cavity of volume ``V_c`` (state, ``StrutResult.cavity_volume``) at that floor:

* While ``p_strut`` would fall below the floor, ``p_strut`` is the floor and the valve block
  passes the flow that ``ΔP = p_floor − p_spring`` drives through it, ``Q_valve = Q(ΔP, I)``
  (the inverse of the damping characteristic, ``damping.valve_flow_core``; a bracketed solve of
  the step, ``_cavitating_step``, because ``p_spring`` itself depends on the oil that leaves the
  accumulators in the step). The gas stepper is given that valve volume, not ``A·dx``; the
  cavity takes the difference: ``dV_c = (Q_valve − A·v)·dt`` (> 0 in rebound, both negative).
  The force is then ``(p_floor − p_atm)·A + F_friction`` (−79 N plus friction at 3 kPa): no
  more than the atmosphere against a near vacuum (the rebound damping force saturates).
* A cavity fills before any oil is pushed on: each sample first tries the step with the whole
  cavity collapsed (``dV = A·dx − V_c``); if ``p_strut`` then stays above the floor the cavity
  is gone and the step is the ordinary one, otherwise the strut side stays at the floor. On the
  return stroke the pressure therefore stays at the floor, with zero damping, until piston and
  inflow together have filled the cavity: with the valve block shut (both SV10 valves closed)
  after a shift of exactly ``V_c/A``; with it open sooner, because the accumulator side (at
  several MPa) keeps driving oil through the orifices into the cavity (the floor is on the
  strut side, the orifice law does not stop at a reversal).
* Without a cavity and with ``p_strut`` above the floor the step is the one without
  cavitation, computed in the same order, so the results are identical.

Why it matters: the simulated bench runs this model as the "true" strut, so its rebound force
and strut pressure in fast strokes at low current were unphysical; with the floor the rebound
force saturates at ``(p_floor − p_atm)·A`` plus friction, a lost-motion zone appears at each
reversal out of cavitation, and the energy dissipated stays positive. What is not modelled: the
dissolved air (released gas redissolves slowly, so a real cavity may persist longer and soften
the next compression), the pressure on the strut side of the compressed oil during cavitation
(the oil compliance stays lumped at the accumulator-side pressure, as in the gas stepper), and
cavitation inside the valve orifices themselves.

Velocity. When ``v`` is not given it is the backward difference ``(x[i] − x[i−1]) / (t[i] −
t[i−1])``: causal, so running in blocks gives exactly the one-shot result, and consistent with
the volume the gas stepper was given. The first sample of a fresh state has no predecessor: it
takes the forward difference of the first two samples and their interval as its step (zero
velocity and a 1 ms step for a single sample); a first block of at least two samples makes the
block-by-block result identical to the one-shot one. The cavity volume travels in the state
(``StrutState.cavity_volume_m3``) for the same reason.

Start. :meth:`StrutModel.initial_state` is the strut at rest and in thermal equilibrium
(``ambient_temperature_K``) at ``displacement_m`` (default 0, the charge position) with the
valves settled in the given states. For a non-zero start the gas is brought there
quasi-statically (small steps over ten thermal time constants), so a simulation that starts
mid-stroke does not begin with an artificial jump. :meth:`StrutModel.simulate` starts at the
first sample's displacement with the first sample's valve states.

Valve switches in mid-stroke are the gas side's business (SV10 delay, eq. 4.18-4.19): the
commands go to ``gas_step`` sample by sample. The CVV follows its current immediately when
``cvv_time_constant_s`` is 0 (the thesis models no CVV delay, 4.3.3); otherwise the current that
sets the area (eq. 4.3) is the spool's, a first-order lag τ_v of the given (measured coil)
current, exact for a current held over each sample (zero-order hold):
``i_s[k] = i[k] + (i_s[k−1] − i[k])·exp(−(t[k] − t[k−1])/τ_v)``; a fresh state's spool
starts settled at the first sample's current, and the spool current travels in the state, so
running in blocks gives the one-shot result. (Thesis recommendation 1: the valve's response
"needs to be confirmed"; ``rigctl identify`` fits τ_v to CVV current steps.)

Physical range. :meth:`StrutModel.check_range` (``simulate(..., check=True)``), and
``check_spring_curve`` for the quasi-static curves, refuse with a ``ModelRangeError`` naming
the accumulator, the sample and the limit (``rigctl model simulate`` and ``spring`` use them)
a result in which a gas volume was pushed to the gas stepper's floor (the stroke asked for
more oil than the gas makes room for: with incompressible oil, 0.04 l of gas fills 49.7 mm of
stroke), a gas temperature fell to 0 K or below, or an absolute gas pressure passed
``GAS_PRESSURE_LIMIT_PA`` or a temperature ``GAS_TEMPERATURE_LIMIT_K`` (where the nitrogen
model stops being valid). The check reads the results only: every valid result is unchanged.
``run`` and ``simulate`` without ``check`` return every result, as the simulated bench needs
(it watches its own limits).

Units: SI throughout (s, m, m/s, A, Pa gauge, K, m³/s, m³, N); ``cavitation_pressure_Pa`` is
absolute.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from numba import njit

from rigctl.errors import ModelRangeError, ParameterError
from rigctl.model import damping, friction, gas, nitrogen, valves
from rigctl.model.damping import (
    DP_ENABLED,
    check_current,
    damping_params,
    delta_p_core,
    valve_flow_core,
)
from rigctl.model.friction import friction_force_core, friction_params
from rigctl.model.params import StrutParams

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

#: bookkeeping after the gas state: previous displacement [m], previous time [s], started flag,
#: volume of the vapour cavity on the strut side [m³]
_LAST_X = 0
_LAST_T = 1
_LAST_STARTED = 2
_LAST_CAVITY = 3
#: spool current of the CVV lag [A] (NaN: not started, settles at the first sample's current)
_LAST_SPOOL = 4
_LAST_SIZE = 5

#: rows of the loop's output array (velocity ... friction, cavity volume, valve flow; see
#: ``_strut_loop``)
N_LOOP_OUTPUTS = 13

#: the strut's own entries appended to the gas parameter vector (``gas_step`` reads only the
#: indices below ``gas.GP_SIZE``, so the packed vector serves both): the cavitation floor as a
#: gauge pressure [Pa] and the cavitation switch (1.0 on)
_GP_P_CAV = gas.GP_SIZE
_GP_CAV_ON = gas.GP_SIZE + 1
_GP_STRUT_SIZE = gas.GP_SIZE + 2

#: a cavitating step solves the strut-side pressure to the floor within this fraction of the
#: accumulator-side absolute pressure (~0.07 Pa at 6.5 MPa; the valve flow to ~1e-8)
_CAV_RTOL = 1.0e-8
#: iteration cap of that solve (bracketed; 2-3 evaluations with a valve open, in practice)
_CAV_MAX_ITER = 60
#: the bracket is considered closed below this width relative to its end points
_CAV_BRACKET_RTOL = 1.0e-15

#: step length given to the gas stepper for a fresh state's first sample when the block has only
#: one sample (no interval to take it from): the thesis' 1 kHz sampling [s]
_SINGLE_SAMPLE_DT_S = 1e-3

#: quasi-static approach to a non-zero start: steps of the ramp and of the settling, and the
#: step length as a fraction of the thermal time constant (explicit energy equation: keep << 1)
_PREROLL_RAMP_STEPS = 200
_PREROLL_SETTLE_STEPS = 200
_PREROLL_DT_TAU = 0.05

#: physical range of the model's results (``StrutModel.check_range``, ``check_spring_curve``).
#: Highest absolute gas pressure [Pa]: BWR with the constants of Addendum B stays within 2.5 %
#: of the reference equation of state for nitrogen (Span et al. 2000) up to 100 MPa over
#: 250-600 K, and is 5-12 % off at 200 MPa, 20-50 % at 1 GPa (``tests/test_model_range.py``
#: checks it against CoolProp)
GAS_PRESSURE_LIMIT_PA = 100.0e6
#: highest gas temperature [K]: eq. 4.11's ideal-gas cv0 (Jacobsen & Stewart 1973) is valid to
#: 1000 K (``nitrogen.cv0``)
GAS_TEMPERATURE_LIMIT_K = 1000.0
#: a gas volume within this fraction above the gas stepper's floor (``gas.GP_VMIN1``, a small
#: fraction of the charge volume) counts as held there: the stroke asked for less gas volume
#: than the floor, down to zero or below, and the pressure no longer follows the stroke
_FLOOR_RTOL = 1.0e-6

#: StrutResult field -> CSV column name (SI suffix)
COLUMN_NAMES: dict[str, str] = {
    "time": "time_s",
    "displacement": "displacement_m",
    "velocity": "velocity_m_s",
    "force": "force_N",
    "delta_p": "delta_p_Pa",
    "p_strut": "p_strut_Pa",
    "p_acc1": "p_acc1_Pa",
    "p_acc2": "p_acc2_Pa",
    "T_gas1": "T_gas1_K",
    "T_gas2": "T_gas2_K",
    "q_acc1": "q_acc1_m3_s",
    "q_acc2": "q_acc2_m3_s",
    "friction": "friction_N",
    "cavity_volume": "cavity_volume_m3",
    "q_valve": "q_valve_m3_s",
}


@dataclass(frozen=True)
class StrutResult:
    """One simulated time series; every field a float array of the input's length (SI)."""

    #: sample time [s]
    time: FloatArray
    #: strut displacement [m], compression > 0
    displacement: FloatArray
    #: strut velocity used [m/s], compression > 0 (given, or the backward difference)
    velocity: FloatArray
    #: total strut force [N], eq. 4.20 plus friction, positive pushing back in compression
    force: FloatArray
    #: pressure drop across the valve block [Pa], > 0 in compression
    delta_p: FloatArray
    #: oil pressure on the strut side of the valve block [Pa, gauge]
    p_strut: FloatArray
    #: gas pressure in accumulator 1 (0.16 l, valve 1) and 2 (0.04 l, valve 2) [Pa, gauge]
    p_acc1: FloatArray
    p_acc2: FloatArray
    #: gas temperatures [K]
    T_gas1: FloatArray
    T_gas2: FloatArray
    #: oil flow into accumulator 1 and 2 [m³/s], > 0 in compression
    q_acc1: FloatArray
    q_acc2: FloatArray
    #: seal friction force [N], part of ``force``
    friction: FloatArray
    #: volume of the vapour cavity in the strut chamber after the sample [m³] (0: no
    #: cavitation; > 0: the strut side is at ``cavitation_pressure_Pa``)
    cavity_volume: FloatArray
    #: flow through the valve block [m³/s], > 0 in compression (towards the accumulators): the
    #: flow the damping ``delta_p`` belongs to
    q_valve: FloatArray

    def columns(self) -> dict[str, FloatArray]:
        """The arrays under SI-suffixed column names (``time_s``, ``force_N``, ...)."""
        return {COLUMN_NAMES[f.name]: getattr(self, f.name) for f in fields(self)}

    def __len__(self) -> int:
        return int(self.time.size)

    @classmethod
    def concatenate(cls, parts: list[StrutResult]) -> StrutResult:
        """Join results of consecutive blocks into one."""
        return cls(
            **{f.name: np.concatenate([getattr(p, f.name) for p in parts]) for f in fields(cls)}
        )


@dataclass(frozen=True)
class StrutState:
    """Where a simulation stands between blocks: the gas state and the last sample.

    Treat as opaque; :meth:`StrutModel.run` never modifies the state it is given.
    """

    #: the gas stepper's state vector (index constants in ``rigctl.model.gas``)
    gas: FloatArray
    #: previous displacement [m], previous time [s], 1.0 once a sample has been run, cavity
    #: volume [m³]
    last: FloatArray

    def copy(self) -> StrutState:
        return StrutState(self.gas.copy(), self.last.copy())

    @property
    def started(self) -> bool:
        return bool(self.last[_LAST_STARTED] != 0.0)

    @property
    def cavity_volume_m3(self) -> float:
        """Volume of the vapour cavity on the strut side [m³] (0 when the oil is intact)."""
        return float(self.last[_LAST_CAVITY])


@njit(cache=True)
def _valve_flow(gas_state: FloatArray, area: float, vel: float, dV: float, dV_piston: float,
                dt: float) -> float:  # fmt: skip
    """Flow through the valve block after a gas step [m³/s], > 0 towards the accumulators.

    The piston flow ``A·v`` less what compressing the oil absorbed (``dV/dt − (q1 + q2)``),
    plus what the cavity gave up (``(dV − dV_piston)/dt``, zero without a cavity); nothing when
    both SV10 valves are shut (the oil column has nowhere to go).
    """
    if gas_state[gas.GAS_OPEN1] <= 0.0 and gas_state[gas.GAS_OPEN2] <= 0.0:
        return 0.0
    q_acc = gas_state[gas.GAS_Q1] + gas_state[gas.GAS_Q2]
    return area * vel - (dV / dt - q_acc) + (dV - dV_piston) / dt


@njit(cache=True)
def _cavity_valve_flow(gas_state: FloatArray, dV: float, dt: float) -> float:
    """Flow through the valve block in a cavitating step [m³/s]: all the oil that left the
    accumulator side, ``dV/dt`` (the strut side is at a constant pressure, so no compliance
    flow comes from there); nothing when both SV10 valves are shut."""
    if gas_state[gas.GAS_OPEN1] <= 0.0 and gas_state[gas.GAS_OPEN2] <= 0.0:
        return 0.0
    return dV / dt


@njit(cache=True)
def _cavitating_step(
    gas_state: FloatArray,
    saved: FloatArray,
    gp: FloatArray,
    dp: FloatArray,
    dt: float,
    cmd1: bool,
    cmd2: bool,
    cur: float,
    lo: float,
    p_lo: float,
) -> tuple[float, float]:
    """One step with the strut side at the cavitation floor: returns (p_oil [Pa gauge], dV [m³]).

    ``dV`` is the oil volume that enters the accumulator side (what ``gas_step`` is given,
    < 0 when oil flows to the strut), found so that ``p_oil(dV) + ΔP(dV/dt) = p_floor``: the
    valve block passes what the difference between the accumulator-side pressure and the floor
    drives through it. The residual rises monotonically with ``dV`` (more oil in: a higher
    accumulator pressure and less flow towards the strut). ``lo`` is the trial step, which
    filled every cavity (``gas_state`` holds it on entry, with oil pressure ``p_lo``); the root
    lies in ``[lo, 0]`` (0: no oil moves). The iteration is the damping inversion's fixed point
    ``dV ← Q_valve(p_floor − p_oil(dV), I)·dt``, started from the oil pressure the previous
    step's change predicts, while it contracts (by ~3e-3 per step with a valve open: the
    accumulators are soft against the orifice; 2-3 evaluations); otherwise Illinois regula
    falsi on the bracket (valve block shut, a floating piston on its stop, damping off).
    Leaves ``gas_state`` at the solution; ``saved`` is the state before the step.
    """
    p_cav = gp[_GP_P_CAV]
    tol = _CAV_RTOL * (saved[gas.GAS_P_OIL] + gp[gas.GP_P_ATM])
    a = lo
    ra = p_lo + delta_p_core(_cavity_valve_flow(gas_state, lo, dt), cur, dp) - p_cav
    if ra >= 0.0 or lo >= 0.0:
        # the trial reaches the floor once the accumulator side's own compliance is counted
        # (the cavity just fills), or the accumulator side is at the floor itself
        return p_lo, lo
    b = 0.0
    rb = 0.0
    rb_known = False
    use_fp = dp[DP_ENABLED] != 0.0
    p_est = saved[gas.GAS_P_OIL] + saved[gas.GAS_DP_OIL]
    x = valve_flow_core(p_cav - p_est, cur, dp) * dt if use_fp else b
    if not (a < x < b):
        x = b
    r_prev = abs(ra)
    side = 0
    p_oil = p_lo
    for _ in range(_CAV_MAX_ITER):
        for k in range(gas_state.size):  # not gas_state[:] = saved: its shape check
            gas_state[k] = saved[k]  # compiles numba's string formatting (~2 s)
        p_oil = gas.gas_step(gas_state, gp, x, dt, cmd1, cmd2)
        q = _cavity_valve_flow(gas_state, x, dt)
        r = p_oil + delta_p_core(q, cur, dp) - p_cav
        if abs(r) <= tol:
            break
        if r < 0.0:
            if not rb_known and x == b:
                break  # not even with no oil moving is the floor reached: no flow at all
            a, ra = x, r
            if side == -1:
                rb *= 0.5
            side = -1
        else:
            b, rb = x, r
            if side == 1:
                ra *= 0.5
            side = 1 if rb_known else 0
            rb_known = True
        if rb_known and b - a <= _CAV_BRACKET_RTOL * max(abs(a), abs(b)):
            break
        if use_fp and (q == 0.0 or abs(r) > 0.5 * r_prev):
            use_fp = False  # not contracting here: bracketed steps only
        r_prev = abs(r)
        xn = valve_flow_core(p_cav - p_oil, cur, dp) * dt if use_fp else a
        if not (use_fp and a < xn < b):
            if not rb_known:
                xn = b  # the far end first: then the bracket is known
            else:
                xn = a - ra * (b - a) / (rb - ra)
                if not (a < xn < b):
                    xn = 0.5 * (a + b)
        x = xn
    return p_oil, x


#: samples a piece of ``_strut_loop_kept`` (about 33 s at 2 kHz): its 13 outputs (7 MB) stay
#: in the cache-sized scratch, only the kept ones are written for the whole run
KEPT_PIECE = 1 << 16
#: ``StrutResult`` fields by their ``_strut_loop`` output row
OUTPUT_ROWS = {
    "velocity": 0,
    "force": 1,
    "delta_p": 2,
    "p_strut": 3,
    "p_acc1": 4,
    "p_acc2": 5,
    "T_gas1": 6,
    "T_gas2": 7,
    "q_acc1": 8,
    "q_acc2": 9,
    "friction": 10,
    "cavity_volume": 11,
    "q_valve": 12,
}


@njit(cache=True, nogil=True)
def _strut_loop_kept(
    gas_state: FloatArray,
    last: FloatArray,
    gp: FloatArray,
    dp: FloatArray,
    fp: FloatArray,
    area: float,
    t: FloatArray,
    x: FloatArray,
    v_in: FloatArray,
    has_v: bool,
    current: FloatArray,
    valve1: BoolArray,
    valve2: BoolArray,
    rows: npt.NDArray[np.int64],
    kept: FloatArray,
) -> None:
    """``_strut_loop`` over ``KEPT_PIECE`` samples at a time into one scratch block, each
    piece's output ``rows`` copied to ``kept`` (one row each): the same values as one call over
    all samples (the loop continues from ``gas_state`` and ``last`` exactly), without writing
    the outputs nobody reads for every sample."""
    n = t.size
    scratch = np.empty((N_LOOP_OUTPUTS, min(KEPT_PIECE, n)))
    for a in range(0, n, KEPT_PIECE):
        b = min(a + KEPT_PIECE, n)
        _strut_loop(
            gas_state, last, gp, dp, fp, area, t[a:b], x[a:b], v_in[a:b], has_v,
            current[a:b], valve1[a:b], valve2[a:b], scratch,
        )  # fmt: skip
        for j in range(rows.size):
            kept[j, a:b] = scratch[rows[j], : b - a]


@njit(cache=True, nogil=True)
def _spool_current(current: FloatArray, t: FloatArray, last: FloatArray, tau: float) -> FloatArray:
    """The CVV spool's current: a first-order lag ``tau`` [s] of ``current`` (module docstring);
    updates ``last[_LAST_SPOOL]``."""
    out = np.empty(current.size)
    i_s = last[_LAST_SPOOL]
    t_prev = last[_LAST_T]
    for k in range(current.size):
        if math.isnan(i_s):
            i_s = current[k]
        else:
            dt = t[k] - t_prev
            i_s = current[k] + (i_s - current[k]) * math.exp(-dt / tau)
        out[k] = i_s
        t_prev = t[k]
    last[_LAST_SPOOL] = i_s
    return out


@njit(cache=True, nogil=True)
def _strut_loop(
    gas_state: FloatArray,
    last: FloatArray,
    gp: FloatArray,
    dp: FloatArray,
    fp: FloatArray,
    area: float,
    t: FloatArray,
    x: FloatArray,
    v_in: FloatArray,
    has_v: bool,
    current: FloatArray,
    valve1: BoolArray,
    valve2: BoolArray,
    out: FloatArray,
) -> None:
    """The per-sample loop; ``out`` rows: velocity, force, delta_p, p_strut, p_acc1, p_acc2,
    T_gas1, T_gas2, q_acc1, q_acc2, friction, cavity volume, valve flow. ``gas_state`` and
    ``last`` are updated in place. ``gp`` is the gas parameter vector with the strut's
    cavitation entries (``_GP_P_CAV``, ``_GP_CAV_ON``) appended."""
    n = t.size
    x_prev: float = last[_LAST_X]
    t_prev: float = last[_LAST_T]
    started = last[_LAST_STARTED] != 0.0
    cavity: float = last[_LAST_CAVITY]
    cav_on = gp[_GP_CAV_ON] != 0.0
    p_cav: float = gp[_GP_P_CAV]
    # the gas state before each step, to redo a cavitating one (one allocation per call)
    saved = np.empty_like(gas_state)
    n_gas = gas_state.size
    first_dt: float = t[1] - t[0] if n > 1 else _SINGLE_SAMPLE_DT_S
    vel: float
    for i in range(n):
        dt: float = t[i] - t_prev if started else first_dt
        dx: float = x[i] - x_prev
        if has_v:
            vel = v_in[i]
        elif started:
            vel = dx / dt
        elif n > 1:
            vel = (x[1] - x[0]) / first_dt
        else:
            vel = 0.0
        dV_piston = area * dx
        if cav_on:
            # element by element: a slice assignment costs several times more per sample
            for k in range(n_gas):
                saved[k] = gas_state[k]
        # trial: the piston's volume, and first the cavity's (it fills before any oil moves
        # on); without a cavity this is the step of the model without cavitation
        dV = dV_piston - cavity
        p_oil = gas.gas_step(gas_state, gp, dV, dt, valve1[i], valve2[i])
        q_valve = _valve_flow(gas_state, area, vel, dV, dV_piston, dt)
        dpd = delta_p_core(q_valve, current[i], dp)
        p_strut = p_oil + dpd
        if cav_on and p_strut < p_cav:
            # the strut side cannot fall below the floor: it cavitates there, the valve block
            # passes what p_oil − p_floor drives through it and the cavity takes the rest
            p_oil, dV = _cavitating_step(
                gas_state, saved, gp, dp, dt, valve1[i], valve2[i], current[i], dV, p_oil
            )
            cavity = max(cavity + dV - dV_piston, 0.0)
            q_valve = _cavity_valve_flow(gas_state, dV, dt)
            p_strut = p_cav
            dpd = p_cav - p_oil
        else:
            cavity = 0.0
        fr = friction_force_core(vel, fp)
        out[0, i] = vel
        out[1, i] = p_strut * area + fr
        out[2, i] = dpd
        out[3, i] = p_strut
        out[4, i] = gas_state[gas.GAS_P1]
        out[5, i] = gas_state[gas.GAS_P2]
        out[6, i] = gas_state[gas.GAS_T1]
        out[7, i] = gas_state[gas.GAS_T2]
        out[8, i] = gas_state[gas.GAS_Q1]
        out[9, i] = gas_state[gas.GAS_Q2]
        out[10, i] = fr
        out[11, i] = cavity
        out[12, i] = q_valve
        x_prev = x[i]
        t_prev = t[i]
        started = True
    last[_LAST_X] = x_prev
    last[_LAST_T] = t_prev
    last[_LAST_STARTED] = 1.0 if started else 0.0
    last[_LAST_CAVITY] = cavity


#: modules whose compiled code numba builds into ``_strut_loop``. numba's on-disk cache checks
#: only the source file of the cached function itself, so an edit of a callee (gas.py, say)
#: would leave a stale ``_strut_loop`` in the cache; :func:`_drop_stale_caches` prevents it.
_COMPILED_DEPENDENCIES = (gas, nitrogen, valves, damping, friction)


def _drop_stale_caches() -> None:
    """Flush the on-disk numba caches of the loop and its callees when a callee's source changed.

    Compares a hash of the callees' sources with the one stored beside the cache; on a change,
    empties the cache indexes (numba then recompiles on first use) and stores the new hash.
    Best effort: a read-only or missing cache directory just means numba's own behaviour.
    """
    digest = hashlib.sha256()
    for module in _COMPILED_DEPENDENCIES:
        digest.update(Path(str(module.__file__)).read_bytes())
    text = digest.hexdigest()
    cache = getattr(_strut_loop, "_cache", None)
    if cache is None or not hasattr(cache, "_cache_path"):
        return
    stamp = Path(cache._cache_path) / "strut._strut_loop.deps"
    try:
        if stamp.is_file() and stamp.read_text(encoding="ascii") == text:
            return
        for module in _COMPILED_DEPENDENCIES:
            for value in vars(module).values():
                sub: Any = getattr(value, "_cache", None)
                if sub is not None and hasattr(sub, "flush") and hasattr(value, "py_func"):
                    sub.flush()
        cache.flush()
        stamp.parent.mkdir(parents=True, exist_ok=True)
        stamp.write_text(text, encoding="ascii")
    except OSError:
        return


_drop_stale_caches()


@njit(cache=True, nogil=True)
def _inputs_ok(t: FloatArray, x: FloatArray, current: FloatArray, v: FloatArray, imax: float,
               t_last: float, started: bool) -> bool:  # fmt: skip
    """One pass over a block's inputs: everything finite, the current within 0..``imax``, the
    time increasing (also from ``t_last`` when ``started``). False: :meth:`StrutModel.run`'s
    own checks then say what is wrong (the same checks, in numpy: several passes)."""
    if started and not t[0] > t_last:
        return False
    for k in range(t.size):
        c = current[k]
        if not (math.isfinite(t[k]) and math.isfinite(x[k]) and math.isfinite(v[k])):
            return False
        if not (c >= 0.0 and c <= imax):
            return False
        if k > 0 and not t[k] > t[k - 1]:
            return False
    return True


def _writable(arr: FloatArray) -> FloatArray:
    """``arr``, or a copy of it when it is read-only (a pandas column): the compiled loop is
    built for writable arrays, and each other set of argument types would be compiled again."""
    return arr if arr.flags.writeable else arr.copy()


def _as_array(name: str, value: Any, n: int, dtype: Any, *, check: bool = True) -> Any:
    arr = np.asarray(value)
    if arr.ndim == 0:
        arr = np.full(n, arr.item())
    if arr.ndim != 1 or arr.size != n:
        raise ParameterError(
            "must be a scalar or have one value per sample",
            field=name,
            value=f"shape {arr.shape}",
            allowed=f"shape ({n},)",
        )
    if dtype is np.bool_:
        return np.ascontiguousarray(arr.astype(np.bool_))
    out = _writable(np.ascontiguousarray(arr, dtype=np.float64))
    if check and not np.all(np.isfinite(out)):
        k = int(np.argmin(np.isfinite(out)))
        raise ParameterError(
            f"must be finite (sample {k})", field=name, value=float(out[k]), allowed="finite"
        )
    return out


class StrutModel:
    """The reference model of the strut for one parameter set (thesis chapter 4).

    ``simulate`` runs a whole time series; ``initial_state`` and ``run`` do the same block by
    block (the simulated bench), giving the same result as one call. The model holds no
    state of its own between calls: the state travels in :class:`StrutState`.
    """

    def __init__(self, params: StrutParams | None = None) -> None:
        self.params = params if params is not None else StrutParams()
        gp = np.zeros(_GP_STRUT_SIZE)
        gp[: gas.GP_SIZE] = gas.gas_params(self.params)
        gp[_GP_P_CAV] = self.params.cavitation_pressure_Pa - self.params.atmospheric_pressure_Pa
        gp[_GP_CAV_ON] = 1.0 if self.params.cavitation_enabled else 0.0
        self._gp = gp
        self._dp = damping_params(self.params)
        self._fp = friction_params(self.params)
        self._area = float(self.params.piston_area_m2)

    def initial_state(
        self, valve1: bool = True, valve2: bool = False, *, displacement_m: float = 0.0
    ) -> StrutState:
        """The strut at rest, gas at ambient temperature, valves settled, at ``displacement_m``.

        Defaults: the safe valve state (valve 1 open, valve 2 closed) at the charge position.
        """
        g = np.ascontiguousarray(
            gas.gas_initial_state(self.params, valve1=valve1, valve2=valve2), dtype=np.float64
        )
        last = np.zeros(_LAST_SIZE)
        state = StrutState(g, last)
        if displacement_m != 0.0:
            if not np.isfinite(displacement_m):
                raise ParameterError("must be finite", field="displacement_m", value=displacement_m)
            self._preroll(state, float(displacement_m), bool(valve1), bool(valve2))
        last[_LAST_X] = displacement_m
        last[_LAST_T] = 0.0
        last[_LAST_STARTED] = 0.0
        last[_LAST_CAVITY] = 0.0
        last[_LAST_SPOOL] = np.nan
        return state

    def _preroll(self, state: StrutState, x0: float, valve1: bool, valve2: bool) -> None:
        """Move the gas state to ``x0`` slowly enough to stay in thermal equilibrium."""
        n_ramp, n_settle = _PREROLL_RAMP_STEPS, _PREROLL_SETTLE_STEPS
        dt = _PREROLL_DT_TAU * self.params.thermal_time_constant_s
        ramp = np.linspace(0.0, x0, n_ramp + 1)[1:]
        x = np.ascontiguousarray(np.concatenate([ramp, np.full(n_settle, x0)]), dtype=np.float64)
        t = dt * np.arange(1, x.size + 1, dtype=np.float64)
        n = x.size
        out = np.empty((N_LOOP_OUTPUTS, n))
        last = np.zeros(_LAST_SIZE)
        last[_LAST_STARTED] = 1.0  # "started" at t = 0, x = 0: backward differences
        _strut_loop(
            state.gas,
            last,
            self._gp,
            self._dp,
            self._fp,
            self._area,
            t,
            x,
            np.zeros(n),
            True,
            np.zeros(n),
            np.full(n, valve1),
            np.full(n, valve2),
            out,
        )

    def run(
        self,
        state: StrutState,
        t: npt.ArrayLike,
        x: npt.ArrayLike,
        current: npt.ArrayLike,
        valve1: npt.ArrayLike,
        valve2: npt.ArrayLike,
        v: npt.ArrayLike | None = None,
    ) -> tuple[StrutResult, StrutState]:
        """Continue from ``state`` over the samples ``t`` [s], ``x`` [m] (one block).

        ``current`` [A], ``valve1``, ``valve2`` (True = open) and ``v`` [m/s] are arrays of the
        same length or scalars. ``t`` must increase, also across blocks. Returns the block's
        result and the state to continue from; ``state`` itself is not modified.

        A fresh state stands at the displacement given to :meth:`initial_state`; the first
        sample should be there too (a different ``x[0]`` is reached in one step, as a jump).
        """
        new, t_arr, x_arr, v_arr, has_v, i_arr, v1, v2 = self._prepare(
            state, t, x, current, valve1, valve2, v
        )
        n = t_arr.size
        out = np.empty((N_LOOP_OUTPUTS, n))
        _strut_loop(
            new.gas, new.last, self._gp, self._dp, self._fp, self._area,
            t_arr, x_arr, v_arr, has_v, i_arr, v1, v2, out,
        )  # fmt: skip
        result = StrutResult(
            time=t_arr.copy(),
            displacement=x_arr.copy(),
            velocity=out[0],
            force=out[1],
            delta_p=out[2],
            p_strut=out[3],
            p_acc1=out[4],
            p_acc2=out[5],
            T_gas1=out[6],
            T_gas2=out[7],
            q_acc1=out[8],
            q_acc2=out[9],
            friction=out[10],
            cavity_volume=out[11],
            q_valve=out[12],
        )
        return result, new

    def run_kept(
        self,
        state: StrutState,
        t: npt.ArrayLike,
        x: npt.ArrayLike,
        current: npt.ArrayLike,
        valve1: npt.ArrayLike,
        valve2: npt.ArrayLike,
        v: npt.ArrayLike | None = None,
        *,
        keep: Sequence[str],
    ) -> tuple[dict[str, FloatArray], StrutState]:
        """``run``, keeping only the ``StrutResult`` fields named in ``keep`` (of the model's
        outputs; not ``time`` or ``displacement``, the inputs): the same values, by name, and
        the state to continue from. For long series: the outputs not kept are never written
        for every sample (an hour at 2 kHz: 58 MB an output)."""
        unknown = [name for name in keep if name not in OUTPUT_ROWS]
        if unknown:
            raise ParameterError(
                "not a model output", field="keep", value=", ".join(unknown),
                allowed=", ".join(OUTPUT_ROWS),
            )  # fmt: skip
        new, t_arr, x_arr, v_arr, has_v, i_arr, v1, v2 = self._prepare(
            state, t, x, current, valve1, valve2, v
        )
        names = list(dict.fromkeys(keep))
        rows = np.array([OUTPUT_ROWS[name] for name in names], dtype=np.int64)
        kept = np.empty((len(names), t_arr.size))
        _strut_loop_kept(
            new.gas, new.last, self._gp, self._dp, self._fp, self._area,
            t_arr, x_arr, v_arr, has_v, i_arr, v1, v2, rows, kept,
        )  # fmt: skip
        return {name: kept[j] for j, name in enumerate(names)}, new

    def _prepare(
        self,
        state: StrutState,
        t: npt.ArrayLike,
        x: npt.ArrayLike,
        current: npt.ArrayLike,
        valve1: npt.ArrayLike,
        valve2: npt.ArrayLike,
        v: npt.ArrayLike | None,
    ) -> tuple[
        StrutState, FloatArray, FloatArray, FloatArray, bool, FloatArray, BoolArray, BoolArray
    ]:
        """The inputs of ``run`` checked and as the compiled loop takes them: (the state to
        step, t, x, v, whether v was given, the spool's current, valve1, valve2)."""
        t_arr = _writable(np.ascontiguousarray(np.asarray(t, dtype=np.float64).ravel()))
        n = t_arr.size
        if n == 0:
            raise ParameterError("no samples", field="t", allowed="at least one sample")
        has_v = v is not None
        # the values are checked in one compiled pass; only when that (or a shape) finds
        # something wrong do the checks of _check_inputs run, which say what, in their order
        try:
            x_arr = _as_array("displacement_m", x, n, np.float64, check=False)
            i_arr = _as_array("cvv_current_A", current, n, np.float64, check=False)
            v1 = _as_array("valve1", valve1, n, np.bool_)
            v2 = _as_array("valve2", valve2, n, np.bool_)
            v_arr = (
                _as_array("velocity_m_s", v, n, np.float64, check=False) if has_v else np.zeros(n)
            )
            ok = _inputs_ok(
                t_arr, x_arr, i_arr, v_arr, float(self.params.cvv_max_current_A),
                float(state.last[_LAST_T]), state.started,
            )  # fmt: skip
        except ParameterError:
            ok = False
        if not ok:
            self._check_inputs(state, t_arr, x, current, valve1, valve2, v)
        new = state.copy()
        if self.params.cvv_time_constant_s > 0.0:
            i_arr = _spool_current(i_arr, t_arr, new.last, self.params.cvv_time_constant_s)
        return new, t_arr, x_arr, v_arr, has_v, i_arr, v1, v2

    def _check_inputs(
        self,
        state: StrutState,
        t_arr: FloatArray,
        x: npt.ArrayLike,
        current: npt.ArrayLike,
        valve1: npt.ArrayLike,
        valve2: npt.ArrayLike,
        v: npt.ArrayLike | None,
    ) -> None:
        """Raise the ParameterError for the first thing wrong with a block's inputs."""
        n = t_arr.size
        _as_array("time_s", t_arr, n, np.float64)
        _as_array("displacement_m", x, n, np.float64)
        i_arr = _as_array("cvv_current_A", current, n, np.float64)
        check_current(i_arr, self.params, field="cvv_current_A")
        _as_array("valve1", valve1, n, np.bool_)
        _as_array("valve2", valve2, n, np.bool_)
        if v is not None:
            _as_array("velocity_m_s", v, n, np.float64)
        steps = np.diff(t_arr)
        if np.any(steps <= 0.0):
            k = int(np.argmax(steps <= 0.0)) + 1
            raise ParameterError(
                f"time must increase (sample {k})",
                field="time_s",
                value=float(t_arr[k]),
                allowed=f"> {t_arr[k - 1]:g} s",
            )
        if state.started and t_arr[0] <= state.last[_LAST_T]:
            raise ParameterError(
                "block starts before the previous one ended",
                field="time_s",
                value=float(t_arr[0]),
                allowed=f"> {state.last[_LAST_T]:g} s",
            )

    def simulate(
        self,
        t: npt.ArrayLike,
        x: npt.ArrayLike,
        current: npt.ArrayLike,
        valve1: npt.ArrayLike,
        valve2: npt.ArrayLike,
        v: npt.ArrayLike | None = None,
        *,
        check: bool = False,
    ) -> StrutResult:
        """The whole time series from rest at the first sample's displacement and valve states.

        Arguments as for :meth:`run`. Equivalent to ``run(initial_state(valve1[0], valve2[0],
        displacement_m=x[0]), ...)``. ``check``: refuse a result outside the physical range
        (:meth:`check_range`, ``ModelRangeError``) instead of returning it.
        """
        x_arr = np.asarray(x, dtype=np.float64).ravel()
        v1 = np.asarray(valve1).ravel()
        v2 = np.asarray(valve2).ravel()
        if x_arr.size == 0:
            raise ParameterError("no samples", field="displacement_m")
        state = self.initial_state(
            bool(v1[0]) if v1.size else True,
            bool(v2[0]) if v2.size else False,
            displacement_m=float(x_arr[0]),
        )
        result, _ = self.run(state, t, x_arr, current, valve1, valve2, v)
        if check:
            self.check_range(result, state)
        return result

    def check_range(self, result: StrutResult, state: StrutState) -> None:
        """Raise ``ModelRangeError`` for the first sample of ``result`` (a block run from
        ``state``) outside the model's physical range; the error's ``sample`` is that
        sample's index. Per accumulator, in the order of the checks at one sample: its gas
        volume held at the stepper's floor (the stroke pushed it to zero or below), a gas
        temperature at or below 0 K, an absolute gas pressure above ``GAS_PRESSURE_LIMIT_PA``,
        a gas temperature above ``GAS_TEMPERATURE_LIMIT_K``, a value that is not finite.

        The gas volumes are the block's start volumes less the oil that flowed in, sample by
        sample (``q_acc·dt``, the stepper's own volume changes over the steps it was given).
        """
        n = len(result)
        if n == 0:
            return
        t = result.time
        if state.started:
            t_before = float(state.last[_LAST_T])
        else:
            t_before = float(t[0] - (t[1] - t[0] if n > 1 else _SINGLE_SAMPLE_DT_S))
        dt = np.diff(t, prepend=t_before)
        p_atm = self.params.atmospheric_pressure_Pa
        first: tuple[int, int, int, str, str] | None = None
        first_vmin = first_charge = 0.0
        for acc, p, temp, q, vol0, vmin in (
            (1, result.p_acc1, result.T_gas1, result.q_acc1, state.gas[gas.GAS_VOL1],
             self._gp[gas.GP_VMIN1]),
            (2, result.p_acc2, result.T_gas2, result.q_acc2, state.gas[gas.GAS_VOL2],
             self._gp[gas.GP_VMIN2]),
        ):  # fmt: skip
            charge = float(getattr(self.params, f"acc{acc}_gas_volume_m3"))
            volume = vol0 - np.cumsum(q * dt)
            for rank, bad, what in (
                (0, volume <= vmin * (1.0 + _FLOOR_RTOL), _VOLUME_TEXT),
                (1, temp <= 0.0, "gas temperature at or below absolute zero"),
                (2, p + p_atm > GAS_PRESSURE_LIMIT_PA, _PRESSURE_TEXT),
                (3, temp > GAS_TEMPERATURE_LIMIT_K, _TEMPERATURE_TEXT),
                (4, ~(np.isfinite(p) & np.isfinite(temp)), "not a finite number"),
            ):
                k = int(np.argmax(bad))
                if bad[k] and (first is None or (k, rank) < (first[0], first[1])):
                    value = _range_value(rank, float(p[k] + p_atm), float(temp[k]),
                                         float(volume[k]), charge)  # fmt: skip
                    first = (k, rank, acc, f"accumulator {acc}: {what}", value)
                    first_vmin, first_charge = float(vmin), charge
        if first is None:
            return
        k, rank, acc, what, value = first
        raise ModelRangeError(
            f"model result outside the physical range: {what}, at t = {t[k]:.6g} s, "
            f"displacement {result.displacement[k] * 1e3:.3f} mm",
            sample=k,
            value=value,
            allowed=_allowed(rank, first_vmin, first_charge),
            hint=_stroke_hint(self.params, result.displacement, (acc,)),
        )


_VOLUME_TEXT = (
    "gas volume pushed to the model's floor (the stroke leaves the gas less room; the gas "
    "stepper holds it there, so its pressure no longer follows the stroke)"
)
_PRESSURE_TEXT = "gas pressure beyond the nitrogen equation of state's validity"
_TEMPERATURE_TEXT = "gas temperature beyond the nitrogen model's validity"
_RANGE_ALLOWED = (
    "",  # the volume's depends on the accumulator: _allowed
    "a gas temperature > 0 K",
    f"absolute gas pressure <= {GAS_PRESSURE_LIMIT_PA / 1e6:g} MPa",
    f"gas temperature <= {GAS_TEMPERATURE_LIMIT_K:g} K",
    "finite values",
)


def _allowed(rank: int, vmin: float, charge: float) -> str:
    """The range of check ``rank``; ``vmin`` the gas volume floor, ``charge`` the charge gas
    volume [m³]."""
    if rank == 0:
        return f"gas volume > {vmin * 1e6:.4g} ml ({vmin / charge:.0%} of the charge volume)"
    return _RANGE_ALLOWED[rank]


def _range_value(rank: int, p_abs: float, temp: float, volume: float, charge: float) -> str:
    """The offending value of check ``rank`` as a short text."""
    if rank == 0:
        return f"{volume * 1e6:.4g} ml, {volume / charge:.2%} of the {charge * 1e6:.4g} ml charge"
    if rank in (1, 3):
        return f"{temp:.6g} K"
    if rank == 2:
        return f"{p_abs / 1e6:.6g} MPa absolute"
    return f"p {p_abs:g} Pa, T {temp:g} K"


def _stroke_hint(params: StrutParams, displacement: FloatArray, accs: tuple[int, ...]) -> str:
    """The largest compression against the stroke the accumulators' charge gas fills."""
    gas_m3 = sum(getattr(params, f"acc{k}_gas_volume_m3") for k in accs)
    names = " and ".join(str(k) for k in accs)
    oil = "on" if params.oil_compressibility_enabled else "off"
    return (
        f"the stroke reaches {float(np.max(displacement)) * 1e3:.1f} mm of compression; the "
        f"charge gas of accumulator{'s' if len(accs) > 1 else ''} {names} fills "
        f"{gas_m3 / params.piston_area_m2 * 1e3:.1f} mm of stroke (oil compressibility {oil})"
    )


def check_spring_curve(
    params: StrutParams,
    accumulators: str,
    displacement_m: FloatArray,
    pressure_Pa: FloatArray,
    temperature_K: FloatArray,
) -> None:
    """Raise ``ModelRangeError`` for the first point of a quasi-static spring curve
    (``gas.spring_curve``) outside the model's physical range, as ``StrutModel.check_range``;
    the error's ``sample`` is the point's index. ``accumulators``: "1", "2", "both" or "none"
    (locked: no gas in the curve, nothing to check).

    The connected gas volume at displacement x is the charge volume less the oil pushed in,
    ``V = V0 − A·x + C_oil·(P − P0)`` (the oil compliance, when enabled, takes its share);
    with both accumulators connected, the sum is compared with the sum of their floors.
    """
    accs = {"1": (1,), "2": (2,), "both": (1, 2)}.get(accumulators, ())
    if not accs or displacement_m.size == 0:
        return
    gp = gas.gas_params(params)
    p_atm = params.atmospheric_pressure_Pa
    charge = gas.gas_initial_state(params, valve1=1 in accs, valve2=2 in accs)
    vol0 = sum(float(charge[gas.GAS_VOL1 if k == 1 else gas.GAS_VOL2]) for k in accs)
    charge_m3 = sum(float(getattr(params, f"acc{k}_gas_volume_m3")) for k in accs)
    vmin = sum(float(gp[gas.GP_VMIN1 if k == 1 else gas.GP_VMIN2]) for k in accs)
    volume = (
        vol0
        - gp[gas.GP_AREA] * displacement_m
        + gp[gas.GP_C_OIL] * (pressure_Pa - charge[gas.GAS_P_OIL])
    )
    first: tuple[int, int] | None = None
    for rank, bad in (
        (0, volume <= vmin * (1.0 + _FLOOR_RTOL)),
        (1, temperature_K <= 0.0),
        (2, pressure_Pa + p_atm > GAS_PRESSURE_LIMIT_PA),
        (3, temperature_K > GAS_TEMPERATURE_LIMIT_K),
        (4, ~(np.isfinite(pressure_Pa) & np.isfinite(temperature_K))),
    ):
        k = int(np.argmax(bad))
        if bad[k] and (first is None or (k, rank) < first):
            first = (k, rank)
    if first is None:
        return
    k, rank = first
    what = (_VOLUME_TEXT, "gas temperature at or below absolute zero", _PRESSURE_TEXT,
            _TEMPERATURE_TEXT, "not a finite number")[rank]  # fmt: skip
    names = " and ".join(str(a) for a in accs)
    raise ModelRangeError(
        f"model result outside the physical range: accumulator{'s' if len(accs) > 1 else ''} "
        f"{names}: {what}, at displacement {displacement_m[k] * 1e3:.3f} mm",
        sample=k,
        value=_range_value(
            rank,
            float(pressure_Pa[k] + p_atm),
            float(temperature_K[k]),
            float(volume[k]),
            charge_m3,
        ),
        allowed=_allowed(rank, vmin, charge_m3),
        hint=_stroke_hint(params, displacement_m, accs),
    )

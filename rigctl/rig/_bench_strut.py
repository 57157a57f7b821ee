"""The bench's own strut hydraulics and actuator: what the reference model leaves out.

The reference model (``rigctl.model.strut``) makes the valve block's pressure drop an algebraic
function of the flow (eq. 4.21) and lumps all the oil compliance on the accumulator side. The real
strut has a blow-off valve with a moving blocking plate and a strut chamber full of compressible
oil between piston and valve block, and the real bench an actuator with a moving mass, an oil
column and a servo valve. This module integrates those together, sub-stepped (``substeps`` per
DAQ sample, at most 50 µs each), in one compiled loop (``_bench_loop``); the gas spring, the SV10
valves and the friction look-up are the model's own compiled cores (``rigctl.model.gas``,
``friction``), called once per sample and once per sub-step. The sub-step's parts (actuator,
chamber, plates) are compiled into the loop (``inline="always"``) and pass their state as
scalars, so the state stays in registers over a block; ``_actuator``, ``_valve_step`` and
``_plate`` are the same parts on the packed state array, for tests.

Strut chamber (``[sim.valve_block]``): oil volume ``V_s`` with compliance ``C_s = V_s/β``
(β the true strut's bulk modulus; the model's lumped compliance is reduced by the same amount,
so the oil is not counted twice, and the rest sits on the accumulator side of the valve block:
the model instead takes its whole oil's compression flow out of the flow through the block,
as if all of it were on the strut side, which ``analysis/fig4_17.py`` quantifies)::

    C_s · dp_s/dt = A·ẋ − Q_valve(p_s − p_oil)

solved implicitly (backward Euler) per sub-step, in closed form: with the flow areas frozen over
the sub-step, ``Q = G·sign(Δ)·sqrt|Δ|`` and ``u = sign(Δ)·sqrt|Δ|`` solve
``(C_s/h)·u|u| + G·u = R`` as ``u = 2R / (G + sqrt(G² + 4·(C_s/h)·|R|))``. ``p_oil`` (the
accumulator side, from ``gas_step``) is held over the sample's sub-steps and the volume that
passed the block goes to ``gas_step`` at the sample's end. Cavitation: ``p_s`` cannot fall below
the true strut's ``cavitation_pressure_Pa``; the chamber then holds a cavity whose volume
follows the volume balance ``dV_c = Q·h + C_s·(p_floor − p_s,old) − A·ẋ·h`` until it is filled.

Blow-off valve as a poppet (``[sim.blowoff]``; thesis 4.1.5.2, fig. 4.8/4.9, recommendation 3).
One blocking plate per direction (compression: Δ > 0; rebound: Δ < 0), each a mass on the
thesis' spring (rate K, preload of the true strut's parameters)::

    m·ÿ = r·A_m·Δ − K·(y₀ + y) − c·ẏ − k_f·A_gap(y)·Δ,     0 ≤ y ≤ y_stop
    A_gap(y) = A_v · min(y / y_full, 1)

``r = pressure_area_ratio``: once oil passes the parallel orifice the pressure acts on more of
the plate than the seat area A_m, so the valve cracks at ``P_vfc / r``, below eq. 4.4 (the
thesis: "significantly lower than expected"); ``k_f·A_gap·Δ`` is the steady flow (jet) force of
a poppet, closing (Merritt, *Hydraulic Control Systems*, 1967, §5.4: ``2·C_d·C_v·cos θ``; about
0.1-0.5). Plate, spring and the chamber's oil make a lightly damped oscillator
(``sqrt(K/m)``; with 12 g and 21.99 N/mm: 215 Hz) that the flow through the gap excites: the
plate overshoots at the onset (the pressure peaks of fig. 4.9) and flutters in the opening region.
The gap passes ``A_gap·sqrt(2|Δ|/ρ)`` beside the parallel paths (``C_d·A_p`` and the CVV). The
plate hits its seat and its stop inelastically. With ``[sim.blowoff]`` off, the valve block is
eq. 4.21 (algebraic, the model's characteristic), solved in the same implicit step.

Actuator (``[sim.actuator]``; Merritt §6, the valve-controlled piston). The Zwick controller is
proportional (``K_v = 2π·servo_bandwidth_Hz``, the loop's velocity constant), the servo valve a
flow source with a flow-pressure coefficient ``K_c``, the oil column a compliance ``C_h``::

    Q_L = clamp(K_v·A_a·(r − x + ∫(r − x)dt/T_i), ±A_a·v_max) − K_c·P_L
    C_h · dP_L/dt = Q_L − A_a·ẋ,          |P_L| ≤ P_s (relief: the force rating A_a·P_s)
    m_a · ẍ = A_a·P_L − F_strut,          stroke_min ≤ x ≤ stroke_max (end stops)

with ``A_a = force rating / P_s``, ``C_h = A_a² / (m_a·ω_h²)`` (hydraulic natural frequency ω_h)
and ``K_c = 2·ζ_h·A_a·sqrt(C_h/m_a)`` (hydraulic damping ratio ζ_h). Closed loop without load:
``x/r = K_v / (s·(s²/ω_h² + 2ζ_h·s/ω_h + 1) + K_v)`` (a ramp lags by ``v/K_v``); a strut force F
costs ``K_c·F/(K_v·A_a²)`` of position, and a change of F at a reversal (the damping force
changing sign) a transient of the oil column: the transition error of fig. 4.17. The actuator
force never exceeds its rating; the end stops hold the stroke. With ``[sim.actuator]`` off the
actuator is the second-order loop of ``rigctl.rig._servo`` (force feed-forward, mass, rating),
here with the strut force of the same sub-step.

Units: SI throughout (m, m/s, Pa gauge, m³, m³/s, N, kg, s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from numba import njit

from rigctl.model import gas
from rigctl.model.damping import DP_A_PAR, DP_PVFC_C, DP_PVFC_R, damping_params
from rigctl.model.friction import friction_force_core, friction_params
from rigctl.rig._servo import ACTUATOR_MOVING_MASS_KG, SERVO_DAMPING_RATIO
from rigctl.rig.config import RigConfig

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

#: longest sub-step [s]: ω·h ≤ 0.07 for a 215 Hz plate and a 150 Hz oil column (explicit
#: oscillators lose or gain ~(ω·h)² per period: well below their own damping)
MAX_SUBSTEP_S = 50e-6

# --- packed parameters ------------------------------------------------------------------------
H_AREA = 0  # strut piston area [m²]
H_RHO = 1  # oil density [kg/m³]
H_APAR = 2  # C_d·A_p of the blow-off valve's parallel orifice [m²]
H_CS = 3  # strut chamber compliance [m³/Pa]
H_PFLOOR = 4  # cavitation floor, gauge [Pa]
H_CAV_ON = 5
H_DAMP_ON = 6
H_POP_ON = 7  # 1: poppet; 0: eq. 4.21
H_K = 8  # blow-off spring rate [N/m]
H_Y0C = 9  # preloads [m]
H_Y0R = 10
H_AM = 11  # seat area [m²]
H_RATIO = 12
H_YFULL = 13
H_YSTOP = 14
H_AVC = 15  # annular areas at full opening [m²]
H_AVR = 16
H_MPOP = 17
H_CPOP = 18
H_KFLOW = 19
H_PVFC_C = 20  # eq. 4.4 cracking pressures (eq. 4.21 branch) [Pa]
H_PVFC_R = 21
H_ACT_MODE = 22  # 1: valve-controlled actuator; 0: second-order loop with feed-forward
H_MA = 23
H_AA = 24
H_PS = 25
H_KV = 26
H_CH = 27
H_KC = 28
H_VMAX = 29
H_OMEGA = 30  # mode 0: ωn, ζ
H_ZETA = 31
H_XMIN = 32
H_XMAX = 33
H_FMAX = 34
H_NSUB = 35
H_SQ = 36  # sqrt(2/ρ)
H_TI = 37  # integral time of the position controller [s]
H_SIZE = 38

# --- state ------------------------------------------------------------------------------------
S_X = 0  # actuator = strut displacement [m]
S_V = 1  # velocity [m/s]
S_PL = 2  # actuator load pressure [Pa]
S_PS = 3  # strut chamber pressure, gauge [Pa]
S_YC = 4  # compression plate opening and speed
S_VC = 5
S_YR = 6  # rebound plate
S_VR = 7
S_CAV = 8  # cavity volume [m³]
S_R = 9  # last setpoint sample [m]
S_FX0 = 10  # displacement when an over-pressure excursion began [m]
S_FON = 11  # 1 while one is active
S_FSTRUT = 12  # strut force of the last sub-step [N]
S_INT = 13  # the controller's integral of the position error [m·s]
S_SIZE = 14

#: rows of the loop's output: x, v, force, p_strut, p_acc1, p_acc2, q_valve, y_c, y_r,
#: actuator force (last sub-step), p_oil, actuator force of largest magnitude over the sub-steps
N_OUT = 12


@njit(cache=True, inline="always")
def _gap(y: float, y_full: float, a_v: float) -> float:
    return a_v * min(y / y_full, 1.0) if y > 0.0 else 0.0


@njit(cache=True, inline="always")
def _solve_u(r: float, a: float, g: float) -> float:
    """u = sign(Δ)·sqrt|Δ| of ``a·u|u| + g·u = r`` (a, g ≥ 0, a + g > 0)."""
    if r == 0.0:
        return 0.0
    return 2.0 * r / (g + math.sqrt(g * g + 4.0 * a * abs(r)))


@njit(cache=True)
def _solve_dp(r: float, a: float, g: float) -> float:
    """Δ = u·|u| of ``_solve_u``."""
    u = _solve_u(r, a, g)
    return u * abs(u)


@njit(cache=True, inline="always")
def _flow_421(d: float, g0: float, gv: float, p_vfc: float) -> float:
    """Eq. 4.21 for signed Δ (g0 = (C_d·A_p + A_CVD)·sqrt(2/ρ), gv = A_v·sqrt(2/ρ))."""
    m = abs(d)
    q = g0 * math.sqrt(m) if m <= p_vfc else gv * math.sqrt(m - p_vfc) + g0 * math.sqrt(p_vfc)
    return q if d >= 0.0 else -q


@njit(cache=True, inline="always")
def _valve_core(
    hp: FloatArray,
    p_old: float,
    cav: float,
    y_c: float,
    y_r: float,
    p_oil: float,
    a_cvv: float,
    q_p: float,
    h: float,
) -> tuple[float, float, float, float]:
    """One implicit step of the strut chamber from pressure ``p_old`` and cavity ``cav``;
    returns (Δ, Q through the block, new chamber pressure, new cavity volume)."""
    sq = hp[H_SQ]
    cs = hp[H_CS]
    a = cs / h
    p_floor = hp[H_PFLOOR]
    cav_on = hp[H_CAV_ON] != 0.0
    if hp[H_DAMP_ON] == 0.0:
        # no damping: the block passes anything at no pressure drop
        return 0.0, q_p, p_oil, 0.0
    g_par = (hp[H_APAR] + a_cvv) * sq
    d_old = p_old - p_oil
    rhs = a * d_old + q_p
    pop = hp[H_POP_ON] != 0.0
    if cav > 0.0:
        d = p_floor - p_oil
        q = 0.0
    else:
        if pop:
            if rhs >= 0.0:
                g = g_par + _gap(y_c, hp[H_YFULL], hp[H_AVC]) * sq
            else:
                g = g_par + _gap(y_r, hp[H_YFULL], hp[H_AVR]) * sq
            u = _solve_u(rhs, a, g)
            d = u * abs(u)
            # Q = g·sign(Δ)·sqrt|Δ| = g·u: sqrt(u·u) is |u| in binary floating point
            q = g * u
        else:
            d = _solve_dp(rhs, a, g_par)
            p_vfc = hp[H_PVFC_C] if rhs >= 0.0 else hp[H_PVFC_R]
            if abs(d) > p_vfc:
                gv = (hp[H_AVC] if rhs >= 0.0 else hp[H_AVR]) * sq
                c = abs(rhs) - a * p_vfc - g_par * math.sqrt(p_vfc)
                w = 2.0 * c / (gv + math.sqrt(gv * gv + 4.0 * a * c)) if c > 0.0 else 0.0
                d = math.copysign(p_vfc + w * w, rhs)
    if pop:
        if cav > 0.0:
            if d >= 0.0:
                g = g_par + _gap(y_c, hp[H_YFULL], hp[H_AVC]) * sq
            else:
                g = g_par + _gap(y_r, hp[H_YFULL], hp[H_AVR]) * sq
            q = g * math.copysign(math.sqrt(abs(d)), d)
    else:
        p_vfc = hp[H_PVFC_C] if d >= 0.0 else hp[H_PVFC_R]
        gv = (hp[H_AVC] if d >= 0.0 else hp[H_AVR]) * sq
        q = _flow_421(d, g_par, gv, p_vfc)
    p_new = p_oil + d
    if cav_on and (cav > 0.0 or p_new < p_floor):
        if p_new < p_floor:
            p_new = p_floor
            d = p_floor - p_oil
            if pop:
                gg = g_par + _gap(y_r if d < 0.0 else y_c, hp[H_YFULL],
                                  hp[H_AVR] if d < 0.0 else hp[H_AVC]) * sq  # fmt: skip
                q = gg * math.copysign(math.sqrt(abs(d)), d)
            else:
                p_vfc = hp[H_PVFC_C] if d >= 0.0 else hp[H_PVFC_R]
                gv = (hp[H_AVC] if d >= 0.0 else hp[H_AVR]) * sq
                q = _flow_421(d, g_par, gv, p_vfc)
        cav = cav + q * h + cs * (p_new - p_old) - q_p * h
        if cav < 0.0:
            cav = 0.0  # filled: the rest compresses the oil from the next sub-step on
    return d, q, p_new, cav


@njit(cache=True)
def _valve_step(
    hp: FloatArray, st: FloatArray, p_oil: float, a_cvv: float, q_p: float, h: float
) -> tuple[float, float]:
    """``_valve_core`` on the packed state: returns (Δ, Q through the block), updates
    ``st[S_PS]`` and ``st[S_CAV]``."""
    d, q, st[S_PS], st[S_CAV] = _valve_core(
        hp, st[S_PS], st[S_CAV], st[S_YC], st[S_YR], p_oil, a_cvv, q_p, h
    )
    return d, q


@njit(cache=True, inline="always")
def _plate_core(hp: FloatArray, y: float, v: float, dp_dir: float, y0: float, a_v: float,
                h: float) -> tuple[float, float]:  # fmt: skip
    """Advance one blocking plate at opening ``y`` and speed ``v`` by ``h`` (semi-implicit
    Euler); ``dp_dir`` the pressure drop in its opening direction. Returns (y, v)."""
    f = (
        hp[H_RATIO] * hp[H_AM] * dp_dir
        - hp[H_K] * (y0 + y)
        - hp[H_CPOP] * v
        - hp[H_KFLOW] * _gap(y, hp[H_YFULL], a_v) * max(dp_dir, 0.0)
    )
    if y <= 0.0 and f <= 0.0:
        return 0.0, 0.0
    v += h * f / hp[H_MPOP]
    y += h * v
    if y <= 0.0:
        y = 0.0
        v = 0.0
    elif y >= hp[H_YSTOP]:
        y = hp[H_YSTOP]
        v = min(v, 0.0)
    return y, v


@njit(cache=True)
def _plate(hp: FloatArray, st: FloatArray, iy: int, iv: int, dp_dir: float, y0: float,
           a_v: float, h: float) -> None:  # fmt: skip
    """``_plate_core`` on the packed state (plate ``st[iy]``, ``st[iv]``)."""
    st[iy], st[iv] = _plate_core(hp, st[iy], st[iv], dp_dir, y0, a_v, h)


@njit(cache=True, inline="always")
def _actuator_core(
    hp: FloatArray,
    x: float,
    v: float,
    pl: float,
    integral: float,
    r: float,
    f_strut: float,
    h: float,
) -> tuple[float, float, float, float, float]:
    """Advance the actuator at (x, v, load pressure ``pl``, controller ``integral``) towards
    setpoint ``r`` by ``h``; returns the new (x, v, pl, integral) and its force [N]."""
    if hp[H_ACT_MODE] != 0.0:
        aa = hp[H_AA]
        e = r - x
        q_cmd = hp[H_KV] * aa * (e + integral / hp[H_TI])
        q_max = aa * hp[H_VMAX]
        if q_cmd > q_max:
            q_cmd = q_max
        elif q_cmd < -q_max:
            q_cmd = -q_max
        else:
            integral += h * e  # no wind-up while the valve is saturated
        pl += h * (q_cmd - hp[H_KC] * pl - aa * v) / hp[H_CH]
        ps = hp[H_PS]
        if pl > ps:
            pl = ps
        elif pl < -ps:
            pl = -ps
        f_act = aa * pl
    else:
        w = hp[H_OMEGA]
        f_act = hp[H_MA] * (w * w * (r - x) - 2.0 * hp[H_ZETA] * w * v) + f_strut
        fm = hp[H_FMAX]
        if f_act > fm:
            f_act = fm
        elif f_act < -fm:
            f_act = -fm
    v += h * (f_act - f_strut) / hp[H_MA]
    vm = hp[H_VMAX]
    if hp[H_ACT_MODE] == 0.0:
        if v > vm:
            v = vm
        elif v < -vm:
            v = -vm
    x += h * v
    if x > hp[H_XMAX]:
        x = hp[H_XMAX]
        v = min(v, 0.0)
    elif x < hp[H_XMIN]:
        x = hp[H_XMIN]
        v = max(v, 0.0)
    return x, v, pl, integral, f_act


@njit(cache=True)
def _actuator(hp: FloatArray, st: FloatArray, r: float, f_strut: float, h: float) -> float:
    """``_actuator_core`` on the packed state; returns the actuator's force [N]."""
    st[S_X], st[S_V], st[S_PL], st[S_INT], f_act = _actuator_core(
        hp, st[S_X], st[S_V], st[S_PL], st[S_INT], r, f_strut, h
    )
    return f_act


@njit(cache=True)
def _bench_loop(
    gas_state: FloatArray,
    gp: FloatArray,
    fp: FloatArray,
    hp: FloatArray,
    st: FloatArray,
    dt: float,
    setpoint: FloatArray,
    a_cvv: FloatArray,
    valve1: BoolArray,
    valve2: BoolArray,
    fault_w: FloatArray,
    fault_peak: FloatArray,
    out: FloatArray,
) -> None:
    """The per-sample loop (module docstring); ``out`` rows as ``N_OUT`` says. ``gas_state``
    and ``st`` are updated in place. The state lives in local variables over the block (the
    sub-step loop then touches no array), and goes back to ``st`` at the block's end."""
    n = setpoint.size
    nsub = int(hp[H_NSUB])
    h = dt / nsub
    area = hp[H_AREA]
    cs = hp[H_CS]
    pop_on = hp[H_POP_ON] != 0.0
    y0c, y0r, avc, avr = hp[H_Y0C], hp[H_Y0R], hp[H_AVC], hp[H_AVR]
    x, v, pl, integral = st[S_X], st[S_V], st[S_PL], st[S_INT]
    ps, cav = st[S_PS], st[S_CAV]
    yc, vc, yr, vr = st[S_YC], st[S_VC], st[S_YR], st[S_VR]
    r0, fx0, fon, f_strut = st[S_R], st[S_FX0], st[S_FON], st[S_FSTRUT]
    for i in range(n):
        r1 = setpoint[i]
        p_oil = gas_state[gas.GAS_P_OIL]
        dv_acc = 0.0
        f_act = 0.0
        f_peak = 0.0
        # an over-pressure excursion (a blocked passage traps the chamber's oil): the chamber
        # pressure is raised towards the peak, less what extending the strut gives back
        w = fault_w[i]
        if w > 0.0 and fon == 0.0:
            fon = 1.0
            fx0 = x
        elif w <= 0.0:
            fon = 0.0
        peak = fault_peak[i]
        a_i = a_cvv[i]
        p_x = 0.0
        for j in range(nsub):
            r = r0 + (r1 - r0) * (j + 1) / nsub
            x, v, pl, integral, f_act = _actuator_core(hp, x, v, pl, integral, r, f_strut, h)
            if abs(f_act) > abs(f_peak):
                f_peak = f_act
            q_p = area * v
            d, q, ps, cav = _valve_core(hp, ps, cav, yc, yr, p_oil, a_i, q_p, h)
            dv_acc += q * h
            if pop_on:
                yc, vc = _plate_core(hp, yc, vc, d, y0c, avc, h)
                yr, vr = _plate_core(hp, yr, vr, -d, y0r, avr, h)
            p_x = 0.0
            if w > 0.0:
                relief = area / cs * max(fx0 - x, 0.0) if cs > 0.0 else 0.0
                p_x = max(w * (peak - ps) - relief, 0.0)
            f_strut = (ps + p_x) * area + friction_force_core(v, fp)
        r0 = r1
        p_new = gas.gas_step(gas_state, gp, dv_acc, dt, valve1[i], valve2[i])
        out[0, i] = x
        out[1, i] = v
        out[2, i] = f_strut
        out[3, i] = ps + p_x
        out[4, i] = gas_state[gas.GAS_P1]
        out[5, i] = gas_state[gas.GAS_P2]
        out[6, i] = dv_acc / dt
        out[7, i] = yc
        out[8, i] = yr
        out[9, i] = f_act
        out[10, i] = p_new
        out[11, i] = f_peak
    st[S_X], st[S_V], st[S_PL], st[S_INT] = x, v, pl, integral
    st[S_PS], st[S_CAV] = ps, cav
    st[S_YC], st[S_VC], st[S_YR], st[S_VR] = yc, vc, yr, vr
    st[S_R], st[S_FX0], st[S_FON], st[S_FSTRUT] = r0, fx0, fon, f_strut


def bench_params(config: RigConfig) -> FloatArray:
    """Pack the rig file's true strut, ``[sim.*]`` effects and actuator into ``H_*``."""
    truth = config.sim_truth
    eff = config.sim_effects
    act = config.actuator
    dp = damping_params(truth)
    hp = np.zeros(H_SIZE)
    hp[H_AREA] = truth.piston_area_m2
    hp[H_RHO] = truth.oil_density_kg_m3
    hp[H_SQ] = math.sqrt(2.0 / truth.oil_density_kg_m3)
    hp[H_APAR] = dp[DP_A_PAR]
    v_s = eff.valve_block.strut_oil_volume_m3 if eff.valve_block is not None else 0.0
    hp[H_CS] = v_s / truth.oil_bulk_modulus_Pa if truth.oil_compressibility_enabled else 0.0
    hp[H_PFLOOR] = truth.cavitation_pressure_Pa - truth.atmospheric_pressure_Pa
    hp[H_CAV_ON] = 1.0 if truth.cavitation_enabled else 0.0
    hp[H_DAMP_ON] = 1.0 if truth.damping_enabled else 0.0
    hp[H_K] = truth.blowoff_spring_rate_N_m
    hp[H_Y0C] = truth.blowoff_preload_compression_m
    hp[H_Y0R] = truth.blowoff_preload_rebound_m
    hp[H_AM] = truth.blowoff_seat_area_m2
    hp[H_AVC] = truth.blowoff_area_compression_m2
    hp[H_AVR] = truth.blowoff_area_rebound_m2
    hp[H_PVFC_C] = dp[DP_PVFC_C]
    hp[H_PVFC_R] = dp[DP_PVFC_R]
    b = eff.blowoff
    if b is not None:
        hp[H_POP_ON] = 1.0
        hp[H_RATIO] = b.pressure_area_ratio
        hp[H_YFULL] = b.full_opening_m
        hp[H_YSTOP] = b.stop_m
        hp[H_MPOP] = b.mass_kg
        hp[H_CPOP] = b.damping_N_s_m
        hp[H_KFLOW] = b.flow_force_coefficient
    a = eff.actuator
    hp[H_KV] = 2.0 * math.pi * act.servo_bandwidth_hz
    hp[H_VMAX] = act.velocity_max_m_s
    hp[H_XMIN] = act.stroke_min_m
    hp[H_XMAX] = act.stroke_max_m
    hp[H_FMAX] = act.force_max_N
    hp[H_OMEGA] = 2.0 * math.pi * act.servo_bandwidth_hz
    hp[H_ZETA] = SERVO_DAMPING_RATIO
    if a is not None:
        hp[H_ACT_MODE] = 1.0
        hp[H_MA] = a.moving_mass_kg
        aa = act.force_max_N / a.supply_pressure_Pa
        hp[H_AA] = aa
        hp[H_PS] = a.supply_pressure_Pa
        w_h = 2.0 * math.pi * a.hydraulic_frequency_Hz
        ch = aa * aa / (a.moving_mass_kg * w_h * w_h)
        hp[H_CH] = ch
        hp[H_KC] = 2.0 * a.hydraulic_damping_ratio * aa * math.sqrt(ch / a.moving_mass_kg)
        hp[H_TI] = a.integral_time_s
    else:
        hp[H_MA] = ACTUATOR_MOVING_MASS_KG
    hp[H_NSUB] = max(1, math.ceil(1.0 / (config.daq_rate_hz * MAX_SUBSTEP_S) - 1e-9))
    return hp


@dataclass
class BenchResult:
    """One block of the bench strut (SI arrays, one value per sample; the actuator's force
    at the sample instant and, ``actuator_force_peak``, the largest in magnitude over the
    sample's sub-steps, signed)."""

    x: FloatArray
    v: FloatArray
    force: FloatArray
    p_strut: FloatArray
    p_acc1: FloatArray
    p_acc2: FloatArray
    q_valve: FloatArray
    plate_compression: FloatArray
    plate_rebound: FloatArray
    actuator_force: FloatArray
    actuator_force_peak: FloatArray


class BenchStrut:
    """Actuator and strut of the simulated bench, block by block (the module docstring).

    Starts at rest at displacement 0 (the charge position), the safe valve state (valve 1
    open, valve 2 closed), plates shut, the actuator carrying the static strut force.
    """

    def __init__(self, config: RigConfig) -> None:
        truth = config.sim_truth
        self.config = config
        self.hp = bench_params(config)
        self.dt = 1.0 / config.daq_rate_hz
        gp = gas.gas_params(truth)
        # the strut chamber's oil is counted here, not in the model's lumped compliance
        gp[gas.GP_C_OIL] = max(gp[gas.GP_C_OIL] - self.hp[H_CS], 0.0)
        gp[gas.GP_C_LOCK] = max(gp[gas.GP_C_LOCK] - self.hp[H_CS], 0.1 * gp[gas.GP_C_LOCK])
        self.gp = gp
        self.fp = friction_params(truth)
        self.gas = np.ascontiguousarray(
            gas.gas_initial_state(truth, valve1=True, valve2=False), dtype=np.float64
        )
        st = np.zeros(S_SIZE)
        p0 = float(self.gas[gas.GAS_P_OIL])
        st[S_PS] = p0
        f0 = p0 * self.hp[H_AREA]
        st[S_FSTRUT] = f0
        if self.hp[H_ACT_MODE] != 0.0:
            hp = self.hp
            st[S_PL] = f0 / hp[H_AA]
            # the integrator already carries the static load: K_v·A_a·I/T_i = K_c·P_L
            st[S_INT] = hp[H_KC] * st[S_PL] * hp[H_TI] / (hp[H_KV] * hp[H_AA])
        self.state = st

    @property
    def x(self) -> float:
        return float(self.state[S_X])

    @property
    def v(self) -> float:
        return float(self.state[S_V])

    def run(
        self,
        setpoint: FloatArray,
        cvv_area: FloatArray,
        valve1: BoolArray,
        valve2: BoolArray,
        fault_w: FloatArray,
        fault_peak: FloatArray,
    ) -> BenchResult:
        n = setpoint.shape[0]
        out = np.empty((N_OUT, n))
        if n:
            _bench_loop(
                self.gas,
                self.gp,
                self.fp,
                self.hp,
                self.state,
                self.dt,
                np.ascontiguousarray(setpoint, dtype=np.float64),
                np.ascontiguousarray(cvv_area, dtype=np.float64),
                np.ascontiguousarray(valve1, dtype=np.bool_),
                np.ascontiguousarray(valve2, dtype=np.bool_),
                np.ascontiguousarray(fault_w, dtype=np.float64),
                np.ascontiguousarray(fault_peak, dtype=np.float64),
                out,
            )
        x, v, force, p_strut, p_acc1, p_acc2, q_valve, y_c, y_r, f_act, _, f_peak = out
        return BenchResult(x, v, force, p_strut, p_acc1, p_acc2, q_valve, y_c, y_r, f_act, f_peak)

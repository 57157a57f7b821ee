"""Group ``cvv_response``: the CVV's response time from current steps during strokes.

Thesis recommendation 1: the proportional valve's "response time … needs to be confirmed …
the full system response need to be measured and modelled". Runs with a CVV current switch in
the middle of a constant-velocity stroke (``[[step.switch]] cvv_current_A``, e.g.
``procedures/identify-cvv-step.toml``) excite it. For each such switch the command time t_c is
the first sample at which the displacement set point has passed the switch position (where
the bench switches, ``rigctl.rig.sim``), and the window is ``[t_c − PRE_S, t_c + POST_S]``.

Two results:

* the spool lag ``cvv_time_constant_s`` (τ_v, ``rigctl.model.strut``): the model, driven by
  the run's measured displacement, the analysis' velocity (its low-pass differentiator: the
  backward difference of a noisy displacement puts ±1 kN of noise on the damping at 0.3 A),
  valve states and *measured* coil current (so the coil's own
  L/R lag is in its input, not in τ_v), is fitted to the measured force of every window by
  least squares, F_meas ≈ a_w + b_w·F_model(τ_v), with a_w, b_w per window solved linearly
  for each τ_v (they take up the force level and scale that the other groups determine; the
  timing is τ_v's alone), τ_v by a bounded scalar search (``scipy.optimize.minimize_scalar``).
  Standard error from the Gauss–Newton curvature, s²/(JᵀJ), J = ∂r/∂τ_v by central differences,
  with the AR(1) inflation of the residuals as in ``_gas``, and in quadrature the timing of the
  current against the force channel taken as uniform within ± half a DAQ sample (a shift of the
  current moves τ_v one for one): SD 1/(2·√3·rate). The model's spool follows
  ``i_s[k] = i[k] + (i_s[k−1] − i[k])·e^(−dt/τ_v)``: its t10/t63/t90 are τ_v·ln(10/9), τ_v,
  τ_v·ln 10.
* the measured response of the whole chain (coil and spool) on the force: in each window the
  force is detrended by the line through the mean before t_c (``PRE_S``, the spring's ramp)
  and scaled by the step, y = (F − F_pre)/(F_post − F_pre), F_post the mean over the last
  ``SETTLED_S`` of the window; t10, t63, t90 are the first times after t_c at which y passes
  0.1, 0.63, 0.9 (linear interpolation), each the mean over the k steps with SE SD/√k and a
  t(0.975, k − 1) interval. (The force is not linear in the area, ΔP ∝ 1/A², so these times
  depend on the currents stepped between; the table says which.)

Windows whose velocity is not constant (the stroke's cruise shorter than the window), or whose
force step is smaller than ``MIN_STEP_N``, are left out and counted in the message.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import optimize

from rigctl.identify._result import (
    CVV_STEPS,
    SAMPLES,
    Estimate,
    GroupResult,
    Undetermined,
    interval,
)
from rigctl.identify._runs import Run

#: window before and after the command time [s]
PRE_S = 0.04
POST_S = 0.25
#: the end of the window taken as settled [s]
SETTLED_S = 0.05
#: a window's velocity may vary by this fraction of its mean (constant-velocity stroke)
MAX_VELOCITY_SPREAD = 0.1
#: smallest force step for a response time [N]
MIN_STEP_N = 100.0
#: search interval of τ_v [s]
TAU_BOUNDS = (1e-4, 0.2)
#: a τ_v with a larger relative standard error is not determined by the steps (as ``_sv10``)
MAX_RELATIVE_SE = 0.5

NAME = "cvv_time_constant_s"


@dataclass
class _Window:
    run: str
    t: np.ndarray
    x: np.ndarray
    current: np.ndarray
    valve1: np.ndarray
    valve2: np.ndarray
    force: np.ndarray
    #: the analysis' velocity (its low-pass differentiator), for the model's damping
    velocity: np.ndarray
    t_cmd: float
    from_A: float
    to_A: float
    rate_hz: float


def _windows(runs: list[Run]) -> tuple[list[_Window], int]:
    out: list[_Window] = []
    skipped = 0
    for run in runs:
        seg = run.analysis.segments
        s = run.analysis.samples
        if seg is None or not len(seg) or "actions" not in seg.columns:
            continue
        if "setpoint" not in s.columns:
            continue
        t = s["time_s"].to_numpy(dtype=float)
        sp = s["setpoint"].to_numpy(dtype=float)
        vel = run.analysis.kinematics.velocity
        for row in seg.to_dict("records"):
            actions: list[Any] = row["actions"] if isinstance(row["actions"], list) else []
            for act in actions:
                if not isinstance(act, dict) or act.get("cvv_current_A") is None:
                    continue
                sign = 1.0 if float(row["target_m"]) >= float(row["start_m"]) else -1.0
                a = int(np.searchsorted(t, float(row["t_start_s"])))
                b = int(np.searchsorted(t, float(row["t_end_s"])))
                passed = np.nonzero(sign * (sp[a:b] - float(act["at_position_m"])) >= 0.0)[0]
                if not passed.size:
                    continue
                t_cmd = float(t[a + passed[0]])
                w = (t >= t_cmd - PRE_S) & (t <= t_cmd + POST_S)
                idx = np.nonzero(w)[0]
                if idx.size < 20:
                    skipped += 1
                    continue
                x = s["displacement"].to_numpy(dtype=float)[idx]
                f = s["force"].to_numpy(dtype=float)[idx]
                cur = s["cvv_current"].to_numpy(dtype=float)[idx]
                vw = vel[idx]
                if not (
                    np.isfinite(x).all()
                    and np.isfinite(f).all()
                    and np.isfinite(cur).all()
                    and np.isfinite(vw).all()
                ):
                    skipped += 1
                    continue
                # constant velocity: the slopes of the window's halves agree
                tw, half = t[idx], idx.size // 2
                v_a = float(np.polyfit(tw[:half], x[:half], 1)[0])
                v_b = float(np.polyfit(tw[half:], x[half:], 1)[0])
                vm = 0.5 * (v_a + v_b)
                if vm == 0.0 or abs(v_a - v_b) > MAX_VELOCITY_SPREAD * abs(vm):
                    skipped += 1
                    continue
                out.append(
                    _Window(
                        run.name,
                        t[idx],
                        x,
                        np.clip(cur, 0.0, run.nominal.cvv_max_current_A),
                        s["valve1"].to_numpy().astype(bool)[idx],
                        s["valve2"].to_numpy().astype(bool)[idx],
                        f,
                        vw,
                        t_cmd,
                        float(row["cvv_current_A"]),
                        float(act["cvv_current_A"]),
                        run.analysis.rate_hz,
                    )
                )
    return out, skipped


def _model_force(w: _Window, params: Any) -> np.ndarray:
    from rigctl.model.strut import StrutModel

    model = StrutModel(params)
    v1, v2 = bool(w.valve1[0]), bool(w.valve2[0])
    state = model.initial_state(valve1=v1, valve2=v2, displacement_m=float(w.x[0]))
    result, _ = model.run(
        state, w.t - w.t[0] + 1e-3, w.x, w.current, w.valve1, w.valve2, w.velocity
    )
    return np.asarray(result.force, dtype=float)


def _residuals(windows: list[_Window], nominal: Any, tau: float) -> np.ndarray:
    params = nominal.replace({NAME: float(tau)})
    out = []
    for w in windows:
        fm = _model_force(w, params)
        a = np.column_stack([np.ones(fm.size), fm])
        coef, *_ = np.linalg.lstsq(a, w.force, rcond=None)
        out.append(w.force - a @ coef)
    return np.concatenate(out)


def _lag_one(r: np.ndarray) -> float:
    d = r - r.mean()
    den = float(d @ d)
    if r.size < 3 or den == 0.0:
        return 0.0
    return min(max(float(d[1:] @ d[:-1]) / den, 0.0), 0.99)


def _crossings(w: _Window) -> tuple[float, float, float] | None:
    """t10, t63, t90 of the window's normalised force after the command [s] (docstring)."""
    t, f = w.t - w.t_cmd, w.force
    pre = t < 0
    if pre.sum() < 5:
        return None
    slope, icpt = np.polyfit(t[pre], f[pre], 1)
    d = f - (icpt + slope * t)
    post = t >= t[-1] - SETTLED_S
    step = float(np.mean(d[post]))
    if abs(step) < MIN_STEP_N:
        return None
    y = d / step
    out = []
    for level in (0.1, 0.63, 0.9):
        after = np.nonzero((t >= 0) & (y >= level))[0]
        if not after.size or after[0] == 0:
            return None
        k = int(after[0])
        y0, y1 = y[k - 1], y[k]
        out.append(float(t[k - 1] + (level - y0) / (y1 - y0) * (t[k] - t[k - 1])))
    return out[0], out[1], out[2]


def identify_cvv_response(runs: list[Run], fixed: dict[str, float]) -> GroupResult:
    """τ_v of the spool and the measured t10/t63/t90 of the force (module docstring)."""
    nominal = runs[0].nominal
    windows, skipped = _windows(runs)
    if not windows:
        return GroupResult(
            "cvv_response",
            "not excited",
            "not excited by these runs: no CVV current switch inside a constant-velocity "
            "stroke (procedures/identify-cvv-step.toml excites it)"
            + (
                f"; {skipped} switch(es) left out (stroke not at constant velocity)"
                if skipped
                else ""
            ),
            undetermined=[]
            if NAME in fixed
            else [
                Undetermined(NAME, "cvv_response", nominal.cvv_time_constant_s, "s", "not excited")
            ],
        )
    used = tuple(sorted({w.run for w in windows}))
    estimates: list[Estimate] = []
    undetermined: list[Undetermined] = []
    lines = [f"{len(windows)} current step(s)" + (f", {skipped} left out" if skipped else "")]
    if NAME not in fixed:
        sol = optimize.minimize_scalar(
            lambda tau: float(np.sum(_residuals(windows, nominal, tau) ** 2)),
            bounds=TAU_BOUNDS,
            method="bounded",
            options={"xatol": 1e-5},
        )
        tau = float(sol.x)
        lo, hi = TAU_BOUNDS
        if not sol.success or tau - lo < 1e-4 or hi - tau < 1e-3:
            undetermined.append(
                Undetermined(
                    NAME,
                    "cvv_response",
                    nominal.cvv_time_constant_s,
                    "s",
                    f"the fit ran to the end of its search interval ({tau * 1e3:.3g} ms, "
                    f"allowed {lo * 1e3:g}-{hi * 1e3:g} ms) or did not converge: the model "
                    "cannot follow these steps with a first-order spool lag; it stays nominal",
                )
            )
        else:
            r = _residuals(windows, nominal, tau)
            h = max(1e-5, 0.02 * tau)
            jac = (
                _residuals(windows, nominal, tau + h) - _residuals(windows, nominal, tau - h)
            ) / (2 * h)
            n = r.size
            s2 = float(r @ r) / (n - 1 - 2 * len(windows))
            rho = _lag_one(r)
            infl = (1 + rho) / (1 - rho)
            timing = 0.5 / (math.sqrt(3.0) * min(w.rate_hz for w in windows))
            se = math.sqrt(s2 * infl / float(jac @ jac) + timing**2)
            dof = max(int(n / infl) - 1 - 2 * len(windows), 1)
            low, high = interval(tau, se, dof)
            if not math.isfinite(se) or se > MAX_RELATIVE_SE * tau:
                undetermined.append(
                    Undetermined(
                        NAME,
                        "cvv_response",
                        nominal.cvv_time_constant_s,
                        "s",
                        f"not determined by these steps (fitted {tau * 1e3:.3g} ± "
                        f"{se * 1e3:.2g} ms, relative SE above {MAX_RELATIVE_SE:g}, over "
                        f"{len(windows)} step(s); procedures/identify-cvv-step.toml excites it)",
                    )
                )
                lines.append(f"spool lag not determined ({tau * 1e3:.3g} ± {se * 1e3:.2g} ms)")
            else:
                estimates.append(
                    Estimate(
                        NAME,
                        "cvv_response",
                        tau,
                        se,
                        low,
                        high,
                        nominal.cvv_time_constant_s,
                        "s",
                        used,
                        f"RMS {math.sqrt(s2):.1f} N of the force over {n} samples in "
                        f"{len(windows)} windows (lag-one autocorrelation {rho:.2f})",
                        n,
                        SAMPLES,
                        f"spool t10/t63/t90 = {tau * math.log(10 / 9) * 1e3:.3g}/{tau * 1e3:.3g}/"
                        f"{tau * math.log(10) * 1e3:.3g} ms behind the measured coil current; SE "
                        f"includes {timing * 1e3:.2g} ms for the current-force timing",
                    )
                )
                lines.append(f"spool lag {tau * 1e3:.3g} ms (SE {se * 1e3:.2g} ms)")
    times = [c for c in (_crossings(w) for w in windows) if c is not None]
    steps = sorted({(w.from_A, w.to_A) for w in windows})
    where = ", ".join(f"{a:g}->{b:g} A" for a, b in steps)
    if len(times) >= 2:
        arr = np.array(times)
        k = arr.shape[0]
        for j, label in enumerate(("t10", "t63", "t90")):
            mean = float(arr[:, j].mean())
            se = float(arr[:, j].std(ddof=1) / math.sqrt(k))
            low, high = interval(mean, se, k - 1)
            estimates.append(
                Estimate(
                    f"cvv_force_{label}_s",
                    "cvv_response",
                    mean,
                    se,
                    low,
                    high,
                    math.nan,
                    "s",
                    used,
                    f"SD {arr[:, j].std(ddof=1) * 1e3:.2g} ms between {k} steps ({where})",
                    k,
                    CVV_STEPS,
                    "force response from the command (coil and spool); a table value, "
                    "not a --params name",
                )
            )
        lines.append(
            "force t10/t63/t90 from the command: "
            + "/".join(f"{arr[:, j].mean() * 1e3:.3g}" for j in range(3))
            + f" ms over {k} steps"
        )
    else:
        lines.append("fewer than two steps with a force step: no measured response times")
    return GroupResult(
        "cvv_response",
        "identified" if estimates and not undetermined else ("partial" if estimates else "refused"),
        "; ".join(lines),
        estimates,
        undetermined,
        runs=used,
    )

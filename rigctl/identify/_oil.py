"""Group ``oil``: the effective oil compliance from strokes of the locked strut (eq. 4.7).

With both SV10 closed the oil between the piston and the valves is the only spring: the model
(``rigctl.model.gas``) raises the oil pressure by ΔP = A·Δx / C per step, C = V_oil / β the
oil's compliance (``oil_volume_m3`` / ``oil_bulk_modulus_Pa``). Only the ratio is seen: a
stroke that displaces A·Δx of oil cannot tell a larger volume from a softer oil. So what is
identified is C; it is written as ``oil_bulk_modulus_Pa`` = V_oil / C with ``oil_volume_m3``
kept at its nominal value (said in the note), which gives the model the same compliance.
When that nominal volume is the thesis prototype's (the run's model record lacks it, no
``--params`` gives it), β is *derived*, not measured (``Estimate.rests_on``): written for the
model, without an SE or interval, the group "partial"; the compliance is the measured value.
The piston area is the one the runs' analysis resolved (the rig record's first), as
``analyze`` uses it, not the model record's diameter.

What excites it: strokes with both valves closed (``accumulators = "none"``: the locked cycle
of ``procedures/spring.toml`` and ``procedures/identify-sv10.toml``). The samples used are
those locked for at least ``SETTLE_S`` (the valves close over their switching delay, ~42 ms,
eq. 4.18) and moving (the set point) at more than ``MIN_SPEED_M_S``; each stretch of one
direction over at least ``MIN_SPAN_M`` is a stroke. The strut-side pressure ``p_strut`` (the
strut chamber: at these speeds the damping valves' drop is a constant per stroke) against the
displacement,

    p = a_s + k·x   (a_s per stroke: the damping drop and the start pressure; k common),

is fitted with the sample time as the instrument (the slope within strokes,
k = Σ(t − t̄_s)(p − p̄_s) / Σ(t − t̄_s)(x − x̄_s)), k = A / C with A the run's piston area.
Ordinary least squares of p on x would be biased low by the LVDT's noise (0.01 mm against a
±1 mm stroke: 3e-4 relative, ten times this fit's SE on a simulated run); time is not noisy,
moves with the true displacement, and so leaves no such bias (instrumental variables, e.g.
Wooldridge, Econometric Analysis of Cross Section and Panel Data, 2010, ch. 5).
SE of k: s²·Σ(t − t̄_s)² / (Σ(t − t̄_s)(x − x̄_s))², s² the variance of p − k·x, with the
AR(1) inflation (1 + ρ₁)/(1 − ρ₁) of those residuals (the 256 Hz transducer filter makes
neighbouring samples at 2 kHz alike; as ``_gas``), dof the effective sample count less the
stroke count less one; C = A/k, SE(C) = C·SE(k)/k, and β = V_oil/C with the same relative SE.
A gain error of the pressure transducer or of the LVDT moves k one for one; it is not seen in
the data (stated in the note).
"""

from __future__ import annotations

import math

import numpy as np

from rigctl.identify._result import (
    SAMPLES,
    Estimate,
    GroupResult,
    Undetermined,
    derived,
    interval,
)
from rigctl.identify._runs import Run

GROUP = "oil"
NAME = "oil_bulk_modulus_Pa"
#: samples count once the strut has been locked this long [s] (5x the SV10 delay at no drop)
SETTLE_S = 0.2
#: a sample is in a stroke when the strut moves faster than this [m/s]
MIN_SPEED_M_S = 0.2e-3
#: smoothing of the displacement for a stroke's direction when the run has no set point [s]
SMOOTH_S = 0.05
#: a stroke spans at least this much displacement [m]
MIN_SPAN_M = 0.3e-3
#: a slope with a larger relative SE is not determined [-]
MAX_RELATIVE_SE = 0.1


def _lag_one(r: np.ndarray) -> float:
    d = r - r.mean()
    den = float(d @ d)
    if r.size < 3 or den == 0.0:
        return 0.0
    return min(max(float(d[1:] @ d[:-1]) / den, 0.0), 0.99)


def strokes(
    runs: list[Run],
) -> tuple[list[tuple[str, np.ndarray, np.ndarray, np.ndarray]], int]:
    """(run, displacement, p_strut, time) of each locked stroke; and the runs with a locked
    stretch but no strut pressure."""
    out: list[tuple[str, np.ndarray, np.ndarray, np.ndarray]] = []
    no_pressure = 0
    for run in runs:
        s = run.analysis.samples
        locked = ~s["valve1"].to_numpy().astype(bool) & ~s["valve2"].to_numpy().astype(bool)
        if not locked.any():
            continue
        if "p_strut" not in s.columns or not np.isfinite(s["p_strut"].to_numpy(float)).any():
            no_pressure += 1
            continue
        rate = float(run.analysis.rate_hz)
        settle = math.ceil(SETTLE_S * rate)
        # samples locked for at least `settle` samples in a row
        run_len = np.zeros(locked.size, dtype=int)
        count = 0
        for i, lk in enumerate(locked):
            count = count + 1 if lk else 0
            run_len[i] = count
        ok = run_len > settle
        x = s["displacement"].to_numpy(dtype=float)
        time = s["time_s"].to_numpy(dtype=float)
        p = s["p_strut"].to_numpy(dtype=float)
        # the direction from the set point (noise-free); the measured velocity's noise at
        # 1 mm/s flips its sign (the LVDT's 0.01 mm through the differentiator). Without a set
        # point (an imported run): the displacement's slope over ``SMOOTH_S``
        if "setpoint" in s.columns and np.isfinite(s["setpoint"].to_numpy(float)).all():
            ref = s["setpoint"].to_numpy(dtype=float)
        else:
            width = max(int(SMOOTH_S * rate), 1)
            ref = np.convolve(np.nan_to_num(x), np.ones(width) / width, mode="same")
        v = np.gradient(ref, 1.0 / rate)
        direction = np.where(v > MIN_SPEED_M_S, 1, np.where(v < -MIN_SPEED_M_S, -1, 0))
        use = ok & (direction != 0) & np.isfinite(x) & np.isfinite(p)
        idx = np.nonzero(use)[0]
        if not idx.size:
            continue
        # split where the samples stop being consecutive or the direction changes
        cut = np.nonzero((np.diff(idx) != 1) | (np.diff(direction[idx]) != 0))[0] + 1
        for part in np.split(idx, cut):
            if part.size < 10 or float(np.ptp(x[part])) < MIN_SPAN_M:
                continue
            out.append((run.name, x[part], p[part], time[part]))
    return out, no_pressure


def identify_oil(runs: list[Run], fixed: dict[str, float]) -> GroupResult:
    """C = V_oil/β from the locked strokes (module docstring)."""
    nominal = runs[0].nominal
    found, no_pressure = strokes(runs)
    undetermined = (
        []
        if NAME in fixed
        else [Undetermined(NAME, GROUP, nominal.oil_bulk_modulus_Pa, "Pa", "not excited")]
    )
    if not found:
        return GroupResult(
            GROUP,
            "not excited",
            "not excited by these runs: no stroke with both SV10 closed (accumulators = "
            '"none": the locked cycle of procedures/spring.toml or identify-sv10.toml)'
            + (
                f"; {no_pressure} run(s) locked but without a strut-pressure channel"
                if no_pressure
                else ""
            ),
            undetermined=undetermined,
        )
    if NAME in fixed:
        return GroupResult(GROUP, "skipped", f"{NAME} fixed by --fix")
    xs = [x - x.mean() for _, x, _, _ in found]
    ps = [p - p.mean() for _, _, p, _ in found]
    ts = [t - t.mean() for _, _, _, t in found]
    stt = float(sum(float(t @ t) for t in ts))
    stx = float(sum(float(t @ x) for t, x in zip(ts, xs, strict=True)))
    k = float(sum(float(t @ p) for t, p in zip(ts, ps, strict=True))) / stx
    r = np.concatenate([p - k * x for x, p in zip(xs, ps, strict=True)])
    n = r.size
    s2 = float(r @ r) / (n - len(found) - 1)
    rho = _lag_one(r)
    infl = (1 + rho) / (1 - rho)
    se_k = math.sqrt(s2 * infl * stt) / abs(stx)
    dof = max(int(n / infl) - len(found) - 1, 1)
    used = tuple(sorted({name for name, _, _, _ in found}))
    area = piston_area(runs)
    span = max(float(np.ptp(x)) for _, x, _, _ in found)
    resid = (
        f"RMS {math.sqrt(s2) / 1e3:.2g} kPa of p_strut about the line (with the LVDT's noise "
        f"times the slope) over {n} samples in "
        f"{len(found)} locked strokes (lag-one autocorrelation {rho:.2f})"
    )
    if k <= 0.0 or se_k / k > MAX_RELATIVE_SE:
        return GroupResult(
            GROUP,
            "refused",
            f"{len(found)} locked stroke(s), but the pressure does not rise with compression "
            f"as a locked strut's does (slope {k / 1e9:.3g} ± {se_k / 1e9:.2g} MPa/mm): "
            "not a locked stroke, or the valves leak",
            undetermined=[
                Undetermined(NAME, GROUP, nominal.oil_bulk_modulus_Pa, "Pa", "slope not determined")
            ],
            runs=used,
        )
    comp = area / k
    comp_se = comp * se_k / k
    beta = nominal.oil_volume_m3 / comp
    beta_se = beta * se_k / k
    c_lo, c_hi = interval(comp, comp_se, dof)
    b_lo, b_hi = interval(beta, beta_se, dof)
    nom_c = nominal.oil_volume_m3 / nominal.oil_bulk_modulus_Pa
    caveat = "a gain error of p_strut or of the LVDT moves it one for one (not seen in the data)"
    rests_on = runs[0].rests_on("oil_volume_m3")
    bulk = Estimate(
        NAME, GROUP, beta, beta_se, b_lo, b_hi, nominal.oil_bulk_modulus_Pa, "Pa", used,
        resid, n, SAMPLES,
        f"from the compliance V_oil/beta with oil_volume_m3 kept at its nominal "
        f"{nominal.oil_volume_m3 * 1e3:g} l (only the ratio is seen); {caveat}",
    )  # fmt: skip
    # with the thesis' oil volume, beta is that volume over the measured compliance: written
    # so that --params gives the model the measured V_oil/beta, not as a measured modulus
    bulk = derived(
        bulk,
        rests_on,
        f"the runs determine only oil_compliance_m3_Pa = V_oil/beta (its relative SE "
        f"{se_k / k:.2%} would be beta's were the oil volume exact); give the strut's oil "
        "volume (its model record, or --params FILE with oil_volume_m3) for a measured beta",
    )
    estimates = [
        bulk,
        Estimate(
            "oil_compliance_m3_Pa", GROUP, comp, comp_se, c_lo, c_hi, nom_c, "m3/Pa", used,
            resid, n, SAMPLES,
            f"locked pressure rate {k / 1e9:.4g} MPa/mm over strokes of up to "
            f"{span * 1e3:.2g} mm; a table value (V_oil/beta), not a --params name",
        ),
    ]  # fmt: skip
    message = (
        f"{len(found)} locked stroke(s): {k / 1e9:.4g} ± {se_k / 1e9:.2g} MPa/mm, compliance "
        f"{comp:.4g} m3/Pa (nominal {nom_c:.4g}), with the piston area {area * 1e6:.4g} mm² "
        f"({runs[0].analysis.constants.source_of('piston_area')})"
    )
    if rests_on:
        message += (
            f"; {NAME} is derived, not measured: V_oil/compliance with the thesis prototype's "
            f"oil volume {nominal.oil_volume_m3 * 1e3:g} l (the runs give none)"
        )
    return GroupResult(
        GROUP,
        "partial" if rests_on else "identified",
        message,
        estimates,
        runs=used,
    )


def piston_area(runs: list[Run]) -> float:
    """The piston area [m²] the runs' analysis resolved (``resolve_constants``: the rig
    record's, else the model record's own diameter): every run of one identification has the
    same (``_runs.RIG_IDENTITY``)."""
    return float(runs[0].analysis.piston_area_m2)

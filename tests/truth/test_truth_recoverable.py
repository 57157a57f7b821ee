"""The accuracy bars can be met from what the files contain: a plain extraction written here
(no rigctl.analysis), told where the strokes are and which filters the calibration record
declares, recovers the truth within a fraction of each bar from the noisy, filtered, quantised
samples. So a test of the analysis that fails on these runs fails because of the analysis.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from rigctl.recording import load_run
from tests.truth import plan as P
from tests.truth import runs
from tests.truth.bench import GeneratedRun
from tests.truth.strut import TRUTH

#: cut from the start / end of a stroke's cruise: the 4th-order 200 Hz pressure filter settles
SETTLE_S, END_S = 0.02, 0.005


def _delay(meta: dict[str, dict[str, str]], channel: str) -> float:
    cal = meta["calibration"]
    order = int(cal[f"{channel}.filter_order"])
    fc = float(cal[f"{channel}.filter_Hz"])
    return 1.0 / (2 * math.pi * fc * math.sin(math.pi / (2 * order)))


def _aligned(run: GeneratedRun) -> dict[str, np.ndarray]:
    """Channels at true time: each advanced by its declared filter delay."""
    r = load_run(run.path)
    s = r.samples
    t = s["time_s"].to_numpy()
    out = {"t": t}
    for name in ("displacement", "force", "p_strut", "p_acc1_oil", "p_acc2_oil"):
        out[name] = np.interp(t + _delay(r.metadata, name), t, s[name].to_numpy())
    return out


def _points(run: GeneratedRun, ch: dict[str, np.ndarray]) -> list[dict[str, float]]:
    pts = []
    for w in run.windows():
        m = (ch["t"] > w.t_start_s + SETTLE_S) & (ch["t"] < w.t_end_s - END_S)
        tt, x = ch["t"][m], ch["displacement"][m]
        v = float(np.polyfit(tt, x, 1)[0])
        dp = ch["p_strut"][m] - ch["p_acc1_oil"][m]
        fric = ch["force"][m] - TRUTH.area_m2 * ch["p_strut"][m]
        pts.append(
            {
                "direction": w.direction,
                "current": w.current_A,
                "v": v,
                "force": float(np.mean(dp)) * TRUTH.area_m2,
                "friction": float(np.mean(fric)),
            }
        )
    return pts


@pytest.mark.parametrize("name", ["damping-1k", "damping-2k", "damping-5k"])
def test_fv_and_friction_recoverable_to_a_quarter_of_the_bar(tmp_path_factory, name):
    run = runs.get(name, tmp_path_factory)
    pts = _points(run, _aligned(run))
    assert len(pts) == len(run.windows())
    for p in pts:
        truth = float(TRUTH.damping_force(p["v"], p["current"]))
        assert abs(p["force"] - truth) <= 0.25 * max(0.02 * abs(truth), 20.0), p
        assert abs(p["friction"] - float(TRUTH.friction(p["v"]))) <= 2.5, p


def _knee_fit(u: np.ndarray, f: np.ndarray) -> tuple[float, float]:
    """Two continuous quadratic regimes with a free break (least squares over a fine grid)."""

    def sse(b: float) -> tuple[float, np.ndarray]:
        lo, hi = np.minimum(u, b), np.maximum(u - b, 0.0)
        x = np.column_stack([lo, lo * lo, hi, hi * hi])
        c, *_ = np.linalg.lstsq(x, f, rcond=None)
        return float(np.sum((f - x @ c) ** 2)), c

    order = np.argsort(u)
    grid = np.linspace(u[order[2]], u[order[-3]], 2000)
    b = float(grid[int(np.argmin([sse(g)[0] for g in grid]))])
    c = sse(b)[1]
    return b, float(c[0] * b + c[1] * b * b)


def test_blowoff_knee_recoverable_within_half_the_bar(tmp_path_factory):
    run = runs.get("damping-2k", tmp_path_factory)
    pts = _points(run, _aligned(run))
    for direction, sign in (("compression", 1.0), ("rebound", -1.0)):
        for cur in P.DAMPING_CURRENTS:
            sel = [p for p in pts if p["direction"] == direction and p["current"] == cur]
            u = np.array([sign * p["v"] for p in sel])
            f = np.array([sign * p["force"] for p in sel])
            ub, fb = _knee_fit(u, f)
            fk, uk = TRUTH.knee(direction, cur)
            assert ub == pytest.approx(abs(uk), rel=0.015), (direction, cur)
            assert fb == pytest.approx(abs(fk), rel=0.015), (direction, cur)


def test_static_and_dynamic_friction_recoverable(tmp_path_factory):
    """The breakaway level from the slow strokes (a 20 ms running mean, its extreme) and the
    Coulomb level from the strokes at 0.2 m/s and faster (less the viscous term's few N)."""
    run = runs.get("friction-2k", tmp_path_factory)
    ch = _aligned(run)
    fric = ch["force"] - TRUTH.area_m2 * ch["p_strut"]
    k = round(0.02 * run.rate_hz)
    smooth = np.convolve(fric, np.ones(k) / k, mode="same")
    for direction in ("compression", "rebound"):
        slow = [w for w in run.windows() if w.direction == direction and abs(w.velocity_m_s) < 0.01]
        m = np.zeros(ch["t"].size, dtype=bool)
        for w in slow:
            m |= (ch["t"] > w.t_start_s) & (ch["t"] < w.t_end_s)
        peak = smooth[m].max() if direction == "compression" else smooth[m].min()
        assert peak == pytest.approx(TRUTH.friction_static(direction), abs=4.0)
        fast = [p for p in _points(run, ch) if p["direction"] == direction and abs(p["v"]) >= 0.2]
        level = np.median([p["friction"] for p in fast])
        assert level == pytest.approx(TRUTH.friction_dynamic(direction), abs=5.0)


def test_spring_recoverable_sample_by_sample_to_a_quarter_of_the_bar(tmp_path_factory):
    run = runs.get("spring-2k", tmp_path_factory)
    ch = _aligned(run)
    for sel in ("1", "2", "both"):
        for w in (w for w in run.windows() if w.selection == sel):
            m = (ch["t"] > w.t_start_s + SETTLE_S) & (ch["t"] < w.t_end_s - END_S)
            p = ch["p_acc2_oil"] if sel == "2" else ch["p_acc1_oil"]
            measured = TRUTH.area_m2 * p[m]
            truth = TRUTH.spring_force(ch["displacement"][m], sel)
            err = measured / truth - 1  # per sample: noise only, no bias
            assert np.max(np.abs(err)) < 0.0025 and abs(np.mean(err)) < 1e-4, sel


@pytest.mark.parametrize("name", ["sine-1k", "sine-5k"])
def test_sine_peak_velocity_fv_recoverable(tmp_path_factory, name):
    """Crank-dyno practice: the force at the instants of peak velocity of the settled cycles,
    as pressure drop × area and as load cell minus the gas force there, against the truth of
    ``sine_tests()``, within half the F–V bar."""
    run = runs.get(name, tmp_path_factory)
    r = load_run(run.path)
    s = r.samples
    t = s["time_s"].to_numpy()

    def at(channel: str, when: np.ndarray) -> np.ndarray:
        return np.interp(when + _delay(r.metadata, channel), t, s[channel].to_numpy())

    for row in run.sine_tests():
        f = row["frequency_Hz"]
        k = np.arange(row["settle_cycles"], row["cycles"])
        for direction, phase in (("compression", 0.25), ("rebound", 0.75)):
            when = row["t_start_s"] + (k + phase) / f
            dp = (at("p_strut", when) - at("p_acc1_oil", when)) * TRUTH.area_m2
            crank = at("force", when) - at("p_acc1_oil", when) * TRUTH.area_m2
            for value, key in ((dp, "damping_N"), (crank, "crank_N")):
                truth = row[f"{direction}_{key}"]
                bar = max(0.02 * abs(truth), 20.0)
                assert abs(float(np.mean(value)) - truth) <= 0.5 * bar, (row, direction, key)

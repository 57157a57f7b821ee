"""A crank-dyno test written the way a lab's logger writes it, with a known analytic damper.

The damper is not the rigctl model: a static gas force, a linear spring about the centre and an
asymmetric damping law ``F_d = c1 v + c2 v |v|`` with separate coefficients in compression and
rebound. Each speed point is a rest at the centre (where a crank dyno measures the gas force),
a half-cosine move to the rebound end, a rest, then ``cycles`` sine cycles
``x = x0 + A (1 - cos ωt)``, ``ω = v_peak / A``. Nothing here imports rigctl.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

F_STATIC_N = 5200.0
K_SPRING_N_M = 26e3  # ≈ 26 N/mm: the prototype's accumulator 1 at 6.5 MPa
C1 = {"compression": 1500.0, "rebound": 2500.0}  # N s/m
C2 = {"compression": 3000.0, "rebound": 5000.0}  # N s²/m²
AMPLITUDE_M = 0.02
CENTRE_M = 0.005


def damping_force(v: np.ndarray) -> np.ndarray:
    """The damper's force [N] at velocity v [m/s] (+ compression), without static and spring."""
    v = np.asarray(v, dtype=float)
    comp = C1["compression"] * v + C2["compression"] * v * np.abs(v)
    reb = C1["rebound"] * v + C2["rebound"] * v * np.abs(v)
    return np.where(v >= 0, comp, reb)


def motion(
    speeds: list[float], rate_hz: float, cycles: int = 4, rest_s: float = 0.6
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Time [s], displacement [m] and velocity [m/s] of the whole test."""
    a, c = AMPLITUDE_M, CENTRE_M
    dt = 1.0 / rate_hz
    xs, vs = [], []

    def rest(x: float, seconds: float) -> None:
        n = round(seconds * rate_hz)
        xs.append(np.full(n, x))
        vs.append(np.zeros(n))

    def half_cosine(x_from: float, x_to: float, seconds: float) -> None:
        n = round(seconds * rate_hz)
        tt = np.arange(n) * dt
        w = np.pi / seconds
        xs.append(x_from + (x_to - x_from) * 0.5 * (1 - np.cos(w * tt)))
        vs.append((x_to - x_from) * 0.5 * w * np.sin(w * tt))

    for vp in speeds:
        rest(c, rest_s)
        half_cosine(c, c - a, 0.4)
        rest(c - a, 0.2)
        omega = vp / a
        n = round(cycles * 2 * np.pi / omega * rate_hz)
        tt = np.arange(n) * dt
        xs.append(c - a + a * (1 - np.cos(omega * tt)))
        vs.append(a * omega * np.sin(omega * tt))
        rest(c - a, 0.2)
        half_cosine(c - a, c, 0.4)
    rest(c, rest_s)
    x, v = np.concatenate(xs), np.concatenate(vs)
    return np.arange(x.size) * dt, x, v


def dyno_frame(
    speeds: list[float],
    rate_hz: float,
    *,
    seed: int = 0,
    noise_x_m: float = 1e-5,
    noise_f_n: float = 5.0,
    temperature: bool = True,
    cycles: int = 4,
    warming_K_min: float = 2.0,
    thinning_per_K: float = 0.0,
) -> pd.DataFrame:
    """The logger's table: ``Time [s]``, ``Pos [mm]``, ``Load [kN]`` counted positive in
    tension (so the map needs scale = -1), ``Oil T [degC]`` rising from 40 °C by
    ``warming_K_min``; the damping force falls by ``thinning_per_K`` (a fraction) per kelvin
    above 40 °C, as warm oil thins."""
    rng = np.random.default_rng(seed)
    t, x, v = motion(speeds, rate_hz, cycles)
    temp_c = 40.0 + t * (warming_K_min / 60.0)
    thin = 1.0 - thinning_per_K * (temp_c - 40.0)
    f = F_STATIC_N + K_SPRING_N_M * (x - CENTRE_M) + thin * damping_force(v)
    frame = {
        "Time [s]": t,
        "Pos [mm]": (x + rng.normal(0, noise_x_m, x.size)) * 1e3,
        "Load [kN]": -(f + rng.normal(0, noise_f_n, x.size)) * 1e-3,
    }
    if temperature:
        frame["Oil T [degC]"] = temp_c
    return pd.DataFrame(frame)


MAP_TOML = """\
[time]
column = "Time [s]"
unit = "s"

[channel.displacement]
column = "Pos [mm]"
unit = "mm"

[channel.force]
column = "Load [kN]"
unit = "kN"
scale = -1                  # the logger counts tension positive

[channel.temperature]
column = "Oil T [degC]"
unit = "degC"

[conditions]
cvv_current_A = 0.6
accumulators = "1"
"""

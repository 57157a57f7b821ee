"""Can a cheaper equation of state bring the strut model to 10 000 samples in 1 ms?

``benchmarks/model_speed.py`` times ``StrutModel.run`` on the thesis 4.3.2 case (10 000 samples,
both accumulators, BWR with the energy equation). Its gas step is most of the time. This script
builds the same model in this process with the EOS calls of the gas step's hot path
(``gas._end_state_impl``: ``nitrogen.heating_parts_inv_s``, ``pressure_parts_inv_s``,
``pressure_derivs_inv_s``) bound to other implementations, everything else unchanged, and times
``StrutModel.run`` of each, interleaved, CPU medians (``time.process_time``):

* ``exact``: BWR as the model has it (rebuilt here uncompiled-cached like the others);
* ``table-T``: BWR's volume terms exact; cv0(T) (Planck-Einstein exponential and polynomial)
  and T⁻³ from a cubic Hermite table on a 1 K grid: no division 1/T, no exp(−N9/T);
* ``table-TV``: table-T and exp(−γ/v²) from a cubic Hermite table in 1/v (step 1 kg/m³);
* ``ideal``: P = R·T/v, cv constant: a zero-cost EOS, the energy equation kept (the floor of
  any EOS in this stepper; its forces are those of another gas, not a candidate);
* ``ideal-isothermal``: the same without the energy equation (the floor of the stepper).

It prints the tables' accuracy against the exact functions over the operating domain
(0.5-30 MPa, 200-450 K), each variant's largest force difference from ``exact`` on the case,
the medians, their ratio to ``exact`` and the ratio that 1 ms needs. Nothing here is used by
the model; it answers whether tabulating the EOS is worth doing.

    .venv/bin/python benchmarks/gas_eos_floor.py [--repeats N]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
import types
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numba
import numpy as np

from rigctl.model import gas as G
from rigctl.model import nitrogen as N
from rigctl.model import strut as S
from rigctl.model.params import StrutParams

N_SAMPLES = 10_000
RATE_HZ = 1000.0
VELOCITY_M_S = 0.01
X_START_M = -0.05
CVV_CURRENT_A = 0.6
TARGET_S = 1e-3
#: the operating domain the tables must cover (issue 11)
P_RANGE_PA = (0.5e6, 30e6)
T_RANGE_K = (200.0, 450.0)

_GAS_IMPORT = "from rigctl.model import nitrogen as n2\n"
_STRUT_IMPORT = "from rigctl.model import damping, friction, gas, nitrogen, valves\n"

R = N.R_SPECIFIC
#: cv of the zero-cost stand-in [J/(kg K)] (nitrogen near 300 K)
CV_IDEAL = 743.0


# --- cubic Hermite tables ---------------------------------------------------------------------
def hermite(f: np.ndarray, d: np.ndarray, h: float) -> np.ndarray:
    """Coefficients (c0..c3 per interval, in t = (x − x_k)/h) of the cubic Hermite interpolant
    of values ``f`` and derivatives ``d`` on a uniform grid of step ``h``."""
    c0 = f[:-1]
    c1 = d[:-1] * h
    c2 = 3.0 * (f[1:] - f[:-1]) - (2.0 * d[:-1] + d[1:]) * h
    c3 = 2.0 * (f[:-1] - f[1:]) + (d[:-1] + d[1:]) * h
    return np.stack([c0, c1, c2, c3], axis=1)


def _cv0(t: np.ndarray) -> np.ndarray:
    return np.array([N.cv0_s(float(x)) for x in t])


def _dcv0(t: np.ndarray) -> np.ndarray:
    """d cv0/dT of eq. 4.11 written out (Planck-Einstein term and polynomial)."""
    y = N._N9 / t
    ey = np.exp(y)
    # d/dT [y² eʸ/(eʸ − 1)²] with dy/dT = −y/T
    dpe_dy = (2 * y * ey * (ey - 1) - y * y * ey * (ey + 1)) / (ey - 1) ** 3
    dpoly = -3 * N._N1 / t**4 - 2 * N._N2 / t**3 - N._N3 / t**2
    dpoly += N._N5 + 2 * N._N6 * t + 3 * N._N7 * t**2
    return R * (dpoly + N._N8 * dpe_dy * (-y / t))


T0_K, HT_K = 150.0, 1.0
_TG = T0_K + HT_K * np.arange(351)
TAB_T = np.ascontiguousarray(
    np.concatenate(
        [hermite(_cv0(_TG), _dcv0(_TG), HT_K), hermite(_TG**-3.0, -3.0 * _TG**-4.0, HT_K)], axis=1
    )
)
_INV_HT = 1.0 / HT_K

HIV = 1.0
_IVG = HIV * np.arange(1001)
_E = np.exp(-N.GAMMA * _IVG**2)
TAB_E = np.ascontiguousarray(hermite(_E, -2.0 * N.GAMMA * _IVG * _E, HIV))
_INV_HIV = 1.0 / HIV


@numba.njit(inline="always")
def table_t(T: float) -> tuple[float, float]:
    x = (T - T0_K) * _INV_HT
    k = int(x)
    u = x - k
    c = TAB_T[k]
    return (
        c[0] + u * (c[1] + u * (c[2] + u * c[3])),
        c[4] + u * (c[5] + u * (c[6] + u * c[7])),
    )


@numba.njit(inline="always")
def table_e(iv: float) -> float:
    x = iv * _INV_HIV
    k = int(x)
    u = x - k
    c = TAB_E[k]
    return c[0] + u * (c[1] + u * (c[2] + u * c[3]))


@numba.njit(inline="always")
def _heating(iv: float, T: float, e: float) -> tuple[float, float, float, float]:
    """``heating_parts_inv_s`` with cv0 and T⁻³ from ``TAB_T`` (scale factor 1)."""
    iv2 = iv * iv
    iv3 = iv2 * iv
    g = N.GAMMA * iv2
    cv0, it3 = table_t(T)
    p_t = R * iv + (N.B0 * R + 2.0 * N.C0 * it3) * iv2 + N.b * R * iv3
    p_t -= 2.0 * N.C * (1.0 + g) * e * iv3 * it3
    cv = cv0 + 6.0 * it3 * (N.C0 * iv - N.C / N.GAMMA)
    cv += 3.0 * N.C * it3 * (2.0 / N.GAMMA + iv2) * e
    return p_t, cv, g, e


@numba.njit(inline="always")
def heating_table_t(iv: float, T: float, iT: float) -> tuple[float, float, float, float]:
    return _heating(iv, T, N.exp_neg_s(N.GAMMA * iv * iv))


@numba.njit(inline="always")
def heating_table_tv(iv: float, T: float, iT: float) -> tuple[float, float, float, float]:
    return _heating(iv, T, table_e(iv))


@numba.njit(inline="always")
def heating_ideal(iv: float, T: float, iT: float) -> tuple[float, float, float, float]:
    return R * iv, CV_IDEAL, N.GAMMA * iv * iv, 1.0


@numba.njit(inline="always")
def parts_ideal(iv: float, e: float) -> tuple[float, float, float, float, float, float]:
    return R * iv, 0.0, 0.0, -R * iv * iv, 0.0, 0.0


@numba.njit(inline="always")
def derivs_ideal(iv: float, T: float, iT: float, e: float) -> tuple[float, float, float]:
    return T * R * iv, -T * R * iv * iv, R * iv


# --- the model, rebuilt with another EOS --------------------------------------------------------
def _eos(overrides: dict[str, Any]) -> types.ModuleType:
    ns = types.ModuleType("eos_variant")
    ns.__dict__.update({k: v for k, v in vars(N).items() if not k.startswith("__")})
    ns.__file__ = N.__file__
    ns.__dict__.update(overrides)
    return ns


def _module(name: str, path: str, source: str, bind: dict[str, Any]) -> types.ModuleType:
    mod = types.ModuleType(name)
    mod.__file__ = path
    mod.__dict__.update(bind)
    sys.modules[name] = mod
    exec(compile(source.replace("cache=True", "cache=False"), path, "exec"), mod.__dict__)
    return mod


def build(name: str, eos: types.ModuleType) -> types.ModuleType:
    """rigctl.model.strut over a rigctl.model.gas whose ``n2`` is ``eos``."""
    gas_src = Path(G.__file__).read_text(encoding="utf-8")
    strut_src = Path(S.__file__).read_text(encoding="utf-8")
    if _GAS_IMPORT not in gas_src or _STRUT_IMPORT not in strut_src:
        raise SystemExit("gas.py / strut.py import their callees differently now: update this")
    gas_mod = _module(
        f"_eos_gas_{name}", G.__file__, gas_src.replace(_GAS_IMPORT, "n2 = _EOS\n"), {"_EOS": eos}
    )
    strut_src = strut_src.replace(
        _STRUT_IMPORT, "from rigctl.model import damping, friction, nitrogen, valves\ngas = _GAS\n"
    )
    return _module(f"_eos_strut_{name}", S.__file__, strut_src, {"_GAS": gas_mod})


VARIANTS: dict[str, tuple[dict[str, Any], bool]] = {
    "exact": ({}, True),
    "table-T": ({"heating_parts_inv_s": heating_table_t}, True),
    "table-TV": ({"heating_parts_inv_s": heating_table_tv}, True),
    "ideal": (
        {
            "heating_parts_inv_s": heating_ideal,
            "pressure_parts_inv_s": parts_ideal,
            "pressure_derivs_inv_s": derivs_ideal,
        },
        True,
    ),
    "ideal-isothermal": (
        {
            "heating_parts_inv_s": heating_ideal,
            "pressure_parts_inv_s": parts_ideal,
            "pressure_derivs_inv_s": derivs_ideal,
        },
        False,
    ),
}


def table_accuracy() -> None:
    """The tables against the exact functions over the operating domain."""
    t = np.linspace(*T_RANGE_K, 25_001)
    cv0, it3 = (np.array(v) for v in zip(*(table_t.py_func(float(x)) for x in t), strict=True))
    print(
        f"table-T over {T_RANGE_K[0]:g}-{T_RANGE_K[1]:g} K: max |d cv0/cv0| "
        f"{np.max(np.abs(cv0 / _cv0(t) - 1)):.1e}, max |d T^-3 / T^-3| "
        f"{np.max(np.abs(it3 * t**3 - 1)):.1e}"
    )
    corners = [N.specific_volume_s(p, T) for p in P_RANGE_PA for T in T_RANGE_K]
    iv = np.linspace(1 / max(corners), 1 / min(corners), 25_001)
    e = np.array([table_e.py_func(float(x)) for x in iv])
    exact = np.exp(-N.GAMMA * iv**2)
    # P with e from the table against eq. 4.14 at the domain's temperatures: e enters only the
    # c term, C (1 + γ/v²) e / (v³ T²)
    worst = 0.0
    for T in np.linspace(*T_RANGE_K, 11):
        v = 1 / iv
        p = np.array([N.pressure_s(float(x), float(T)) for x in v])
        dp = N.C * (1 + N.GAMMA * iv**2) * (e - exact) * iv**3 / T**2
        worst = max(worst, float(np.max(np.abs(dp / p))))
    print(
        f"table-TV over 1/v {iv[0]:.3g}-{iv[-1]:.3g} kg/m3 (0.5-30 MPa, 200-450 K): max "
        f"|de/e| {np.max(np.abs(e / exact - 1)):.1e}, max |dP/P| from it {worst:.1e}"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=31)
    args = parser.parse_args(argv)
    table_accuracy()
    t = np.arange(N_SAMPLES) / RATE_HZ
    x = X_START_M + VELOCITY_M_S * t
    runs: dict[str, Callable[[], Any]] = {}
    forces: dict[str, np.ndarray] = {}
    for name, (overrides, energy) in VARIANTS.items():
        t0 = time.process_time()
        strut = build(name, _eos(overrides))
        model = strut.StrutModel(StrutParams(energy_equation_enabled=energy))
        state = model.initial_state(valve1=True, valve2=True, displacement_m=X_START_M)

        def run(model: Any = model, state: Any = state) -> Any:
            return model.run(state, t, x, CVV_CURRENT_A, True, True)

        forces[name] = run()[0].force
        print(f"{name}: built and compiled in {time.process_time() - t0:.1f} s CPU", flush=True)
        runs[name] = run
    times: dict[str, list[float]] = {k: [] for k in runs}
    for _ in range(args.repeats):
        for k, fn in runs.items():
            t0 = time.process_time()
            fn()
            times[k].append(time.process_time() - t0)
    load = os.getloadavg()
    print(f"load average (1/5/15 min): {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    base = statistics.median(times["exact"])
    print(
        f"StrutModel.run, {N_SAMPLES} samples, CPU medians of {args.repeats} (interleaved); "
        f"1 ms needs a ratio <= {TARGET_S / base:.2f} to exact here"
    )
    for k, v in times.items():
        med = statistics.median(v)
        df = float(np.max(np.abs(forces[k] - forces["exact"]) / np.abs(forces["exact"])))
        print(
            f"  {k:17s} {med * 1e3:6.3f} ms (best {min(v) * 1e3:.3f}), ratio {med / base:.2f}, "
            f"max |dF/F| vs exact {df:.1e}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""How fast is the full strut model? Compiled loop against the same loop as plain Python.

The case of thesis 4.3.2: 10 000 samples at 1 kHz of a constant-velocity stroke, the full model
(flow split with both SV10 valves open, BWR gas with the energy equation, oil compressibility,
valve-block damping, friction). The thesis needed 0.9 s for it (13 min with Newton's method).

Two timings in the same run, each the median CPU time (user + sys of this process,
``time.process_time``: fairer than wall time on a shared machine) of several repeats after a
warm-up:

* ``StrutModel.run`` (the public call: input checks plus the compiled ``@njit`` loop);
* the same per-sample loop run as plain Python: ``_strut_loop.py_func`` with every compiled
  function it calls (gas stepper, BWR, damping, friction cores) replaced by its own ``py_func``,
  recursively, so no compiled code runs in the baseline; the compiled model's inline exp(−x)
  (``nitrogen.exp_neg_s``) is ``math.exp`` there, as a Python version would have it (its
  table and polynomial run in Python would slow the baseline and flatter the ratio).

Targets: at most 1 ms (issue 11: the fits of ``rigctl identify`` need many model evaluations;
issue 2 asked for 10 ms), and at least 50 times the Python loop, both judged on the medians
(the best time is printed too: on a shared, loaded machine the median can be twice it). Also
the parts alone over the same samples (the gas stepper, the damping and friction cores; the rest
of the loop and ``run``'s own checks by difference): what bounds the whole. Prints the load
average, and samples per second last; exits 1 when a target is missed.

    .venv/bin/python benchmarks/model_speed.py [--repeats N] [--python-repeats N]
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import time
import types
from collections.abc import Callable
from typing import Any

import numpy as np

N_SAMPLES = 10_000
RATE_HZ = 1000.0
#: 10 mm/s from -50 mm to +50 mm: one constant-velocity stroke of 10 s
VELOCITY_M_S = 0.01
X_START_M = -0.05
CVV_CURRENT_A = 0.6
THESIS_S = 0.9
TARGET_S = 1e-3
TARGET_RATIO = 50.0


def _exp_neg(x: float) -> float:
    return math.exp(-x)


#: compiled helpers whose plain-Python form would be a slow way to a value that Python has a
#: library call for: the baseline uses the call, as a Python version of the model would
#: (``nitrogen.exp_neg_s`` is exp(−x) to 2 ulp, a table and a polynomial in Python)
PYTHON_EQUIVALENTS: dict[str, Callable[[float], float]] = {"exp_neg_s": _exp_neg}


def pure_python(func: Any, memo: dict[int, Callable[..., Any]] | None = None) -> Any:
    """``func`` (a numba dispatcher) as plain Python, with its compiled callees replaced too."""
    from numba.core.registry import CPUDispatcher

    memo = {} if memo is None else memo
    key = id(func)
    if key in memo:
        return memo[key]
    py = func.py_func
    new_globals = dict(py.__globals__)
    clone = types.FunctionType(py.__code__, new_globals, py.__name__, py.__defaults__)
    memo[key] = clone
    for name in py.__code__.co_names:
        value = new_globals.get(name)
        if name in PYTHON_EQUIVALENTS:
            new_globals[name] = PYTHON_EQUIVALENTS[name]
        elif isinstance(value, CPUDispatcher):
            new_globals[name] = pure_python(value, memo)
        elif isinstance(value, types.ModuleType):
            new_globals[name] = _module_proxy(value, memo)
    return clone


def _module_proxy(module: types.ModuleType, memo: dict[int, Callable[..., Any]]) -> Any:
    """A stand-in for ``module`` whose compiled functions are plain Python."""
    from numba.core.registry import CPUDispatcher

    proxy = types.SimpleNamespace()
    for name, value in vars(module).items():
        if name in PYTHON_EQUIVALENTS:
            setattr(proxy, name, PYTHON_EQUIVALENTS[name])
        else:
            setattr(
                proxy,
                name,
                pure_python(value, memo) if isinstance(value, CPUDispatcher) else value,
            )
    return proxy


def timings(fn: Callable[[], Any], repeats: int) -> tuple[float, float]:
    """(median, best) CPU time of ``repeats`` calls [s]."""
    times = []
    for _ in range(repeats):
        t0 = time.process_time()
        fn()
        times.append(time.process_time() - t0)
    return statistics.median(times), min(times)


def interleaved(fns: tuple[Callable[[], Any], ...], repeats: int) -> list[tuple[float, float]]:
    """(median, best) CPU time of each of ``fns`` [s], called in turn ``repeats`` times."""
    times: list[list[float]] = [[] for _ in fns]
    for _ in range(repeats):
        for k, fn in enumerate(fns):
            t0 = time.process_time()
            fn()
            times[k].append(time.process_time() - t0)
    return [(statistics.median(t), min(t)) for t in times]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=21, help="repeats of the compiled model")
    parser.add_argument("--python-repeats", type=int, default=3, help="repeats of the Python loop")
    args = parser.parse_args(argv)

    from rigctl.model import strut
    from rigctl.model.params import StrutParams

    params = StrutParams()
    assert params.energy_equation_enabled and params.oil_compressibility_enabled
    model = strut.StrutModel(params)
    t = np.arange(N_SAMPLES) / RATE_HZ
    x = X_START_M + VELOCITY_M_S * t
    state0 = model.initial_state(valve1=True, valve2=True, displacement_m=X_START_M)

    def compiled() -> Any:
        return model.run(state0, t, x, CVV_CURRENT_A, True, True)

    n = t.size
    cur = np.full(n, CVV_CURRENT_A)
    v1 = np.ones(n, dtype=np.bool_)
    v2 = np.ones(n, dtype=np.bool_)
    loop_py = pure_python(strut._strut_loop)

    def loop_args() -> tuple[Any, ...]:
        s = state0.copy()
        return (s.gas, s.last, model._gp, model._dp, model._fp, model._area,
                t, x, np.zeros(n), False, cur, v1, v2,
                np.empty((strut.N_LOOP_OUTPUTS, n)))  # fmt: skip

    def compiled_loop() -> Any:
        return strut._strut_loop(*loop_args())

    def python_loop() -> Any:
        return loop_py(*loop_args())

    result, _ = compiled()  # warm-up (and compile, if the cache is cold)
    compiled_loop()
    # the same equations: the Python loop must give the same force
    out_py = np.empty((strut.N_LOOP_OUTPUTS, n))
    args_py = list(loop_args())
    args_py[-1] = out_py
    loop_py(*args_py)
    same = np.allclose(out_py[1], result.force, rtol=1e-9, atol=1e-6)

    # the parts, each alone over the same samples (what bounds the whole): the gas stepper
    # driven by the same volume steps, the damping and friction cores over the same flows
    from rigctl.model import damping, friction, gas

    gp = np.ascontiguousarray(model._gp[: gas.GP_SIZE])
    dv = np.diff(x, prepend=x[0]) * model._area
    dt = 1.0 / RATE_HZ
    q = dv / dt
    p_out = np.empty(n)

    def gas_only() -> Any:
        gas._run(state0.gas.copy(), gp, dv, dt, v1, v2, p_out)

    def damping_only() -> Any:
        return damping._delta_p_many(q, cur, model._dp)

    def friction_only() -> Any:
        return friction._friction_many(q / model._area, model._fp)

    for f in (gas_only, damping_only, friction_only):
        f()

    # interleaved, repeat by repeat: a burst of load then shifts every figure alike, and the
    # differences (the rest of the loop, run's own work) stay meaningful
    (t_model, best_model), (t_loop, _), (t_gas, _), (t_damp, _), (t_fric, _) = interleaved(
        (compiled, compiled_loop, gas_only, damping_only, friction_only), args.repeats
    )
    t_python, _ = timings(python_loop, args.python_repeats)
    ratio = t_python / t_loop

    print(f"case: {n} samples at {RATE_HZ:g} Hz, {VELOCITY_M_S * 1e3:g} mm/s stroke, "
          f"both accumulators (flow split), energy equation, CVV {CVV_CURRENT_A:g} A")  # fmt: skip
    print(f"force range: {result.force.min():.0f} .. {result.force.max():.0f} N; "
          f"Python loop gives the same force: {same}")  # fmt: skip
    load = os.getloadavg()
    print(f"load average (1/5/15 min): {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}; CPU times")
    print(f"StrutModel.run (compiled, median of {args.repeats}): {t_model * 1e3:.3f} ms "
          f"(best {best_model * 1e3:.3f} ms)")  # fmt: skip
    print(f"compiled loop alone (median of {args.repeats}):     {t_loop * 1e3:.3f} ms")
    print(f"  parts alone, per sample (medians): gas stepper {t_gas / n * 1e9:.0f} ns, damping "
          f"{t_damp / n * 1e9:.0f} ns, friction {t_fric / n * 1e9:.0f} ns; the rest of the loop "
          f"{(t_loop - t_gas - t_damp - t_fric) / n * 1e9:.0f} ns; run's input checks and "
          f"result {(t_model - t_loop) / n * 1e9:.0f} ns")  # fmt: skip
    print(f"same loop as plain Python (median of {args.python_repeats}):    {t_python:.3f} s")
    print(f"speed-up over the Python loop: {ratio:.0f}x (target >= {TARGET_RATIO:g}x)")
    print(f"thesis (secant flow split): {THESIS_S:g} s -> {THESIS_S / t_model:.0f}x faster "
          f"(target: <= {TARGET_S * 1e3:g} ms)")  # fmt: skip
    ok = t_model <= TARGET_S and ratio >= TARGET_RATIO and same
    if not ok:
        print("TARGET MISSED", file=sys.stderr)
    print(f"samples per second: {n / t_model:,.0f}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())

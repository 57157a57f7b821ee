"""Compile the model and the simulated bench once, before the tests: ``python -m tests._warm_up``.

The strut model and the bench are numba functions compiled on first use and cached on disk
(``cache=True``, under ``rigctl/**/__pycache__``). On a fresh clone there is no cache yet, and
every process that starts before one is written compiles them all again (~30 s of CPU each):
both pytest workers and each ``rigctl run`` a fixture starts side by side. ``make test`` runs
this first (beside mypy), and the test session's controller runs it before it starts its workers
(``pytest_sessionstart`` in ``tests/conftest.py``; with the cache in place it only loads it).

It runs what a user runs: ``rigctl plan`` (the model's peak prediction) and ``rigctl run`` of a
short procedure on the simulated bench (the bench, the plan check and the recording), in this
interpreter, and fails if either fails; then ``rigctl analyze`` of that run and of the short
sample runs (the analysis' compiled statistics and its model comparison), and the model's array
functions once each.
The same procedure runs a second time on the rig with ``[sim]`` reduced to its seed: the servo
and the CVV of a bench whose strut is the reference model (the accuracy and identification
runs, the CAN bench of the real-time tests). The bench with ``[sim.*]`` hydraulic effects is
left out: only the tests of those effects use it, in one module.
"""

from __future__ import annotations

import sys
import tempfile
import textwrap
from pathlib import Path

#: a few strokes both ways, a valve change and a CVV change: every compiled path of a run
PROCEDURE = textwrap.dedent(
    """
    name = "warm-up"
    description = "Compile the model and the bench: two short strokes each way"
    start_mm = 0
    [defaults]
    accel_m_s2 = 20.0
    dwell_s = 0.05
    cvv_current_A = 0.6
    accumulators = "1"
    [[step]]
    kind = "sweep"
    label = "strokes"
    between_mm = [-5, 5]
    velocity_mm_s = [100]
    [[step]]
    kind = "hold"
    label = "valves"
    duration_s = 0.05
    cvv_current_A = 1.2
    accumulators = "both"
    """
).lstrip()


def warm_up() -> None:
    """Plan and run the short procedure; raise ``RuntimeError`` with the output if either fails."""
    from tests.helpers.cli import ROOT, run_cli

    with tempfile.TemporaryDirectory(prefix="rigctl-warm-up-") as d:
        proc = Path(d) / "warm-up.toml"
        proc.write_text(PROCEDURE, encoding="utf-8")
        _run(run_cli, "plan", proc)
        _run(run_cli, "run", proc, "--out", Path(d) / "runs", "--no-progress")
        (run,) = (Path(d) / "runs").glob("*.mcap")
        # the analysis' compiled statistics and the model comparison (figures: no numba), on
        # this run and on the sample runs of a spring and a damping procedure
        samples = sorted((ROOT / "sample_runs").glob("*-short.mcap"))
        for k, path in enumerate([run, *samples]):
            _run(run_cli, "analyze", path, "--out", Path(d) / f"analysis{k}", "--no-figures")
        rig = _model_only_rig(Path(d) / "rig.toml")
        _run(run_cli, "run", proc, "--rig", rig, "--out", Path(d) / "runs", "--no-progress")
    _model_arrays()


def _model_only_rig(path: Path) -> Path:
    """The packaged rig with [sim] reduced to its seed: the servo drives the reference model."""
    from rigctl.rig.config import default_rig_path

    text = default_rig_path().read_text(encoding="utf-8")
    head, rest = text.split("\n[sim]\n", 1)
    _, after = rest.split("\n[actuator]", 1)
    path.write_text(f"{head}\n[sim]\nseed = 1\n\n[actuator]{after}", encoding="utf-8")
    return path


def _run(run_cli, *args) -> None:  # type: ignore[no-untyped-def]
    result = run_cli(*args)
    if result.returncode != 0:
        raise RuntimeError(
            f"rigctl {args[0]} of the warm-up procedure exited {result.returncode}:\n"
            f"{result.stdout}{result.stderr}"
        )


def _model_arrays() -> None:
    """The model's array functions, each once (the tests call them directly), and the CVV's
    inversion of eq. 4.3 (the simulated bench with a CVV lag or an open coil)."""
    import numpy as np

    from rigctl.model import nitrogen
    from rigctl.model.damping import cvv_area, damping_force, damping_params, delta_p, valve_flow
    from rigctl.model.friction import friction_force
    from rigctl.model.gas import spring_curve
    from rigctl.model.params import StrutParams
    from rigctl.rig._cvv import CvvValve

    params = StrutParams()
    v, t = np.array([1e-3, 2e-3]), np.array([293.15, 300.0])
    for f in (nitrogen.pressure, nitrogen.dp_dv, nitrogen.dp_dT, nitrogen.cv):
        f(v, t)
    nitrogen.cv0(t)
    nitrogen.specific_volume(np.array([5e6, 6e6]), t)
    nitrogen.temperature_rate(v, t, np.array([1e-4, -1e-4]), t, np.array([5.0, 5.0]))
    speed, current = np.array([-0.5, 0.5]), np.array([0.0, 1.0])
    damping_force(speed, current, params)
    delta_p(speed * 1e-3, current, params)
    cvv_area(current, params)
    valve_flow(np.array([-1e6, 1e6]), current, params)
    friction_force(speed, params)
    spring_curve(params, "both", "isothermal", np.linspace(-0.02, 0.02, 5))
    CvvValve(None, damping_params(params), 1000.0).equivalent_current(np.array([0.0, 1e-6]))


if __name__ == "__main__":
    try:
        warm_up()
    except RuntimeError as e:
        print(e, file=sys.stderr)
        sys.exit(1)

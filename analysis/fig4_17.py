"""Worked study: the thesis' model-versus-measurement comparison (fig. 4.17) from a bench run.

Runs ``analysis/fig4_17.toml`` on the simulated bench (or takes a recorded run), analyses it with
``rigctl.analysis`` and draws fig. 4.17: (a) the gas spring of the 0.04 l accumulator from a slow
cycle, measured against the reference model's isothermal and energy-equation curves; (b)-(d)
force–displacement loops at 0.5 m/s for three CVV currents with the model driven by the
measured displacement, and the energy each loop dissipates.

    .venv/bin/python analysis/fig4_17.py                  # simulate the run, then analyse it
    .venv/bin/python analysis/fig4_17.py RUN.mcap         # analyse a recorded run
    .venv/bin/python analysis/fig4_17.py --out DIR --charge-record charge.json

Writes DIR/fig4_17.png, DIR/fig4_17_loops.csv and DIR/fig4_17_spring.csv (SI units) and
prints the comparison. Default DIR: analysis/out/ (not committed).

The simulated bench runs a strut and a bench that are not the reference model (the rig file's
``[sim.*]`` sections, listed in the run's ``backend`` metadata and printed first): the CVV's
coil and spool lag and its real area curve, blow-off plates with mass (cracking below eq. 4.4,
fluttering), a compressible strut chamber and a valve-controlled actuator. So the comparison
measures what the thesis measured, a model against a strut it does not describe exactly; the
force residual is printed apart for the cruise (|v| ≥ 90 % of 0.5 m/s) and the transitions
at the reversals (10-90 %: the actuator decelerating and accelerating), where the thesis saw
the model "lack in the prediction of the transition".

What makes the loops differ (seed 1, the packaged rig; loop energy, model against bench, at
0.4 / 0.7 / 1.0 A; each ``[sim.*]`` section switched off in turn with ``enabled = false``, or
left on alone). Every effect on: +21.6 / −18.3 / −13.2 %. Every effect off (the bench runs the
reference model with the ``[sim.truth]`` parameters): −0.1 / −0.5 / −1.0 %, so the true
strut's parameters alone hardly move the loops. The effects do not add up linearly; in order of
their share:

* the CVV (``[sim.cvv]``: the real area curve opens 10 mA later with 2 % less area than eq. 4.3,
  the spool lags 20 ms): without it +10.3 / −3.5 / −1.9 %, alone +5.1 / −11.9 / −8.8 %. The real
  valve passes less than eq. 4.3 says at a current, so the strut damps harder than the model
  predicts: the largest part of the −18 and −13 %.
* the blow-off poppet (``[sim.blowoff]``: cracks at P_vfc / 1.1, flutters): without it
  +13.4 / −19.5 / −13.2 %. It is the +8 points at 0.4 A, where the CVV's smaller area drives
  the pressure drop to blow-off and the real valve opens 9 % earlier than eq. 4.4: the strut
  dissipates less than the model there, and nothing at the softer settings.
* where the oil's compliance sits. The model takes the compression flow of its whole oil
  volume out of the flow through the valve block (``rigctl.model.strut``: ``A·v`` less the oil
  compression), as if all of it were between piston and valve block; the bench puts the strut
  chamber (``[sim.valve_block]``, 120 ml) there and the rest on the accumulator side, so more
  oil passes its valves at the same velocity. The bench's own loop with a 0 ml chamber (the
  blow-off or the actuator alone): −1 / −9 / −6 %; with the 120 ml chamber alone:
  +1.9 / −3.6 / −1.9 %; every effect but the chamber: +10.6 / −22.8 / −17.1 %. So the chamber
  brings the bench's 0.7 and 1.0 A loops about 4 points closer to the model, and at 0.4 A it
  is half of the +22 % (with the 0.4 A loop at blow-off, its oil and the poppet plate make
  the oscillator that flutters there, ``rigctl.rig._bench_strut``).
* the actuator (``[sim.actuator]``): without it +20.7 / −18.2 / −12.8 %. The model is driven
  by the measured displacement, so the actuator's lag does not enter the loop energy; it shows
  in the force residual of the transitions.
* the coil (``[sim.coil]``) alone: −0.1 / −0.5 / −1.0 %, as with every effect off (the model
  is driven by the measured current, which carries the coil's L/R lag); without it
  +16.7 / −15.1 / −10.2 %: only together with the spool's own lag, which the model lacks, does
  it move the loops, by 3 to 5 points.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
PROCEDURE = HERE / "fig4_17.toml"


def simulate(out: Path, seed: int) -> Path:
    """Run the study's procedure on the simulated bench; the new run file."""
    runs = out / "runs"
    before = set(runs.glob("*.mcap")) if runs.exists() else set()
    subprocess.run(
        [
            sys.executable,
            "-m",
            "rigctl",
            "run",
            str(PROCEDURE),
            "--out",
            str(runs),
            "--seed",
            str(seed),
            "--no-progress",
        ],
        check=True,
    )
    (run,) = set(runs.glob("*.mcap")) - before
    return run


def main() -> int:
    ap = argparse.ArgumentParser(description="Reproduce thesis fig. 4.17 from a run.")
    ap.add_argument("run", nargs="?", type=Path, help="recorded run (default: simulate one)")
    ap.add_argument("--out", type=Path, default=HERE / "out", help="output folder")
    ap.add_argument("--seed", type=int, default=1, help="seed of the simulated bench")
    ap.add_argument("--charge-record", type=Path, help="gas-charge record (actual charge)")
    args = ap.parse_args()

    from rigctl.analysis.pipeline import AnalysisOptions, analyze_run
    from rigctl.analysis.plots.analysis import figure_4_17

    args.out.mkdir(parents=True, exist_ok=True)
    run = args.run or simulate(args.out, args.seed)
    charge = args.charge_record.read_text() if args.charge_record else None
    an = analyze_run(
        run, AnalysisOptions(charge_record=charge, charge_source=str(args.charge_record or ""))
    )
    fig = figure_4_17(an, args.out / "fig4_17.png")
    loops = an.loops[an.loops["status"] == "ok"].drop(columns=["start", "stop"])
    loops.to_csv(args.out / "fig4_17_loops.csv", index=False)
    an.spring.to_csv(args.out / "fig4_17_spring.csv", index=False)

    print(f"run: {run}")
    backend = an.metadata.get("backend", {})
    effects = sorted(
        {k.split(".")[1] for k, v in backend.items() if k.endswith(".enabled") and v == "true"}
    )
    print(
        "simulated bench effects the model does not have: "
        + (", ".join(effects) if effects else "none (the bench ran the reference model)")
    )
    for w in an.warnings:
        print(f"warning: {w.topic}: {w.message}")
    sp = an.spring.dropna(subset=["spring_force_N", "model_energy_N"])
    if len(sp):
        err = (sp["spring_force_N"] / sp["model_energy_N"] - 1) * 100
        print(
            f"(a) spring: measured vs model (energy equation): mean {err.mean():+.2f} %, "
            f"largest {err.abs().max():.2f} % over {len(sp)} bins of 2 mm"
        )
    for r in loops.itertuples():
        print(
            f"loop {r.speed_m_s:g} m/s, {r.cvv_current_A:.2f} A: dissipated {r.energy_J:.1f} J "
            f"per cycle, model {r.model_energy_J:.1f} J "
            f"({(r.model_energy_J / r.energy_J - 1) * 100:+.1f} %)"
        )
    if an.comparison is not None:
        c = an.comparison
        row = c[(c.scope == "samples") & (c.quantity == "force") & (c.segment_kind == "stroke")]
        if len(row):
            print(
                f"force over the strokes: RMS {row.rms_N.iat[0]:.0f} N "
                f"({row.nrms.iat[0] * 100:.2f} % of the range), max {row.max_abs_N.iat[0]:.0f} N"
            )
    _transition_residual(an)
    print(f"figure: {fig}")
    return 0


def _transition_residual(an: object) -> None:
    """RMS of measured − model force in the 0.5 m/s strokes: cruise against transitions."""
    model = getattr(an, "model", None)
    if model is None:
        return
    samples = an.samples  # type: ignore[attr-defined]
    segs = an.segments  # type: ignore[attr-defined]
    v = np.asarray(an.kinematics.velocity, dtype=float)  # type: ignore[attr-defined]
    t = samples["time_s"].to_numpy(dtype=float)
    fast = segs[(segs["kind"] == "stroke") & (segs["velocity_m_s"].abs() > 0.4)]
    inside = np.zeros(t.size, bool)
    for r in fast.itertuples():
        inside |= (t >= r.t_start_s) & (t < r.t_end_s)
    resid = samples["force"].to_numpy(dtype=float) - model.force
    ok = inside & model.scored & np.isfinite(resid) & np.isfinite(v)
    v_nom = float(fast["velocity_m_s"].abs().median()) if len(fast) else 0.5
    for name, sel in (
        ("cruise", ok & (np.abs(v) >= 0.9 * v_nom)),
        ("transitions", ok & (np.abs(v) > 0.1 * v_nom) & (np.abs(v) < 0.9 * v_nom)),
    ):
        n = int(sel.sum())
        if n:
            rms = float(np.sqrt(np.mean(resid[sel] ** 2)))
            print(f"force residual, {name}: RMS {rms:.0f} N over {n} samples")


if __name__ == "__main__":
    sys.exit(main())

"""Figures of ``rigctl analyze`` and ``rigctl compare`` (thesis fig. 4.7-4.11, 4.17, 4.18).

Each function takes an ``Analysis`` (or several) and a path, writes one figure and returns the
path. Long time series are decimated to ``MAX_POINTS`` for drawing only (every number in the
tables comes from all samples).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rigctl.analysis.characteristics import valve_velocity
from rigctl.analysis.findings import iter_rows
from rigctl.analysis.plots._mpl import COMPRESSION, REBOUND, new_figure, save

#: most points drawn per line (files stay small, drawing stays fast for a one-hour run)
MAX_POINTS = 20_000
#: at most this many force–displacement cycles are drawn
MAX_LOOPS = 6
#: the model's loop is drawn as means over this many samples (25 ms at 2 kHz: well above the
#: 50 Hz velocity bandwidth's noise, well below a cycle), see ``loops``
MODEL_BLOCK = 50
#: ... but with at least this many points per drawn cycle (a fast cycle is a few hundred samples)
MODEL_MIN_POINTS = 200
#: the branch arrows span this fraction of the stroke either side of mid-stroke ...
ARROW_FRACTION = 0.15
#: ... and sit this fraction of the force axis off the trace
ARROW_OFFSET = 0.05


def _amps(current_A: float) -> str:
    """A CVV current [A] to 0.01 A; a tiny negative reading shows as 0.00 A, never -0.00 A."""
    return f"{round(float(current_A), 2) + 0.0:.2f} A"  # + 0.0 turns -0.0 into 0.0


def _accs(accumulators: Any) -> str:
    """The accumulator selection ("1", "2", "both", "none") in words for a legend or title."""
    return {"both": "both acc.", "none": "no acc. (locked)"}.get(
        str(accumulators), f"acc. {accumulators}"
    )


def _stride(n: int) -> int:
    return max(1, n // MAX_POINTS)


def _current_colours(currents: Sequence[float]) -> dict[float, Any]:
    import matplotlib

    cmap = matplotlib.colormaps["viridis"]
    uniq = sorted(set(currents))
    return {c: cmap(i / max(len(uniq) - 1, 1)) for i, c in enumerate(uniq)}


def fv_envelope(an: Any, path: Path) -> Path:
    """Damping force against velocity for every CVV current (fig. 4.7), model dashed."""
    fig, ax = new_figure()
    fv = an.fv[np.isfinite(an.fv["force_N"])] if len(an.fv) else an.fv
    if len(fv):
        cur = fv["cvv_current_A"].round(2)
        colours = _current_colours(list(cur))
        for (c, accs), grp in fv.groupby([cur, "accumulators"]):
            g = grp.assign(vq=valve_velocity(grp)).sort_values("vq")
            ax.errorbar(
                g["vq"],
                g["force_N"] / 1e3,
                yerr=g["force_pressure_std_N"].fillna(0) / 1e3,
                fmt="o",
                ms=4,
                color=colours[c],
                label=f"{_amps(c)}, {_accs(accs)}",
            )
            if an.model is not None:
                from rigctl.model.damping import damping_force

                params = an.model.setup.params
                lo, hi = float(g["vq"].min()), float(g["vq"].max())
                for a, b in ((min(lo, 0.0), 0.0), (0.0, max(hi, 0.0))):
                    if b > a:
                        v = np.linspace(a, b, 200)
                        c_ok = min(max(float(c), 0.0), params.cvv_max_current_A)
                        ax.plot(
                            v, damping_force(v, c_ok, params) / 1e3, "--", color=colours[c], lw=1
                        )
        ax.legend(fontsize=7, ncol=2, title="CVV current (model dashed)", loc="best")
    ax.axhline(0, color="k", lw=0.5)
    ax.axvline(0, color="k", lw=0.5)
    ax.set_xlabel("valve-flow velocity q/A_piston [m/s]  (+ compression; oil compression removed)")
    ax.set_ylabel("damping force [kN]")
    ax.set_title("Damping envelope (thesis fig. 4.7)")
    return save(fig, path)


def blowoff(an: Any, path: Path) -> Path:
    """Blow-off force against CVV current, both directions (fig. 4.8)."""
    fig, ax = new_figure(6, 4)
    b = an.blowoff[an.blowoff["status"] == "ok"] if len(an.blowoff) else an.blowoff
    for direction, colour in (("compression", COMPRESSION), ("rebound", REBOUND)):
        d = b[b["direction"] == direction] if len(b) else b
        if len(d):
            ax.plot(
                d["cvv_current_A"],
                np.abs(d["blowoff_force_N"]) / 1e3,
                "o-",
                color=colour,
                label=direction,
            )
    if len(b):
        ax.legend()
    else:
        ax.text(0.5, 0.5, "no blow-off point resolved", ha="center", transform=ax.transAxes)
    ax.set_xlabel("CVV current [A]")
    ax.set_ylabel("|blow-off force| [kN]")
    ax.set_title("Blow-off points (thesis fig. 4.8)")
    return save(fig, path)


def flutter(an: Any, path: Path) -> Path:
    """Pressure fluctuation against speed, blow-off speeds marked (fig. 4.9)."""
    fig, ax = new_figure(6, 4)
    fv = an.fv
    for direction, colour in (("compression", COMPRESSION), ("rebound", REBOUND)):
        d = fv[fv["direction"] == direction] if len(fv) else fv
        if len(d):
            ax.plot(
                np.abs(d["velocity_m_s"]),
                d["p_strut_fluctuation_Pa"] / 1e3,
                "o",
                color=colour,
                ms=4,
                label=direction,
            )
    b = an.blowoff[an.blowoff["status"] == "ok"] if len(an.blowoff) else an.blowoff
    for r in iter_rows(b):
        ax.axvline(
            abs(r.blowoff_velocity_m_s),
            color=COMPRESSION if r.direction == "compression" else REBOUND,
            ls=":",
            lw=1,
        )
    ax.set_xlabel("|velocity| [m/s]")
    ax.set_ylabel("pressure-drop fluctuation (std) [kPa]")
    ax.set_title("Fluctuation near blow-off (thesis fig. 4.9); dotted: blow-off")
    if len(fv):
        ax.legend()
    return save(fig, path)


def friction(an: Any, path: Path) -> Path:
    """Friction against velocity per region, static and dynamic values (fig. 4.11)."""
    fig, ax = new_figure(6, 4)
    fr = an.friction
    if len(fr):
        for direction, colour in (("compression", COMPRESSION), ("rebound", REBOUND)):
            d = fr[fr["direction"] == direction]
            ax.errorbar(
                d["velocity_m_s"],
                d["friction_N"],
                yerr=d["friction_std_N"],
                fmt="o",
                ms=4,
                color=colour,
                label=direction,
            )
        for r in iter_rows(an.friction_summary):
            colour = COMPRESSION if r.direction == "compression" else REBOUND
            if np.isfinite(r.dynamic_N):
                ax.axhline(r.dynamic_N, color=colour, ls="--", lw=1)
        if an.model is not None:
            from rigctl.model.friction import friction_force

            v = np.linspace(fr["velocity_m_s"].min(), fr["velocity_m_s"].max(), 400)
            ax.plot(v, friction_force(v, an.model.setup.params), "k-", lw=0.8, label="model")
        ax.set_xscale("symlog", linthresh=0.01)
        ax.legend()
    ax.set_xlabel("velocity [m/s]")
    ax.set_ylabel("friction [N]  (load cell - p_strut · A)")
    ax.set_title("Friction (thesis fig. 4.11); dashed: dynamic value")
    return save(fig, path)


def spring(an: Any, path: Path) -> Path:
    """Spring force against displacement per accumulator selection, model overlaid
    (fig. 4.17a, 4.18)."""
    fig, ax = new_figure(6, 4.5)
    sp = an.spring
    if len(sp):
        for (accs, direction), d in sp.groupby(["accumulators", "direction"]):
            d = d.sort_values("displacement_m")
            colour = COMPRESSION if direction == "compression" else REBOUND
            ax.plot(
                d["displacement_m"] * 1e3,
                d["spring_force_N"] / 1e3,
                ".",
                color=colour,
                label=f"{accs} {direction} (p_acc · A)",
            )
            if d["model_energy_N"].notna().any():
                ax.plot(
                    d["displacement_m"] * 1e3,
                    d["model_energy_N"] / 1e3,
                    "-",
                    color=colour,
                    lw=1,
                    label=f"{accs} model, energy eq.",
                )
        if an.model is not None:
            # fig. 4.18: the isothermal characteristic of every selection over the measured span
            from rigctl.model.gas import spring_curve

            xs = np.linspace(sp["displacement_m"].min(), sp["displacement_m"].max(), 60)
            selections: tuple[tuple[Any, str], ...] = (("1", ":"), ("2", "--"), ("both", "-."))
            for accs, style in selections:
                curve = spring_curve(an.model.setup.params, accs, "isothermal", xs)
                ax.plot(
                    xs * 1e3,
                    np.asarray(curve["force_N"]) / 1e3,
                    style,
                    color="0.4",
                    lw=0.8,
                    label=f"model, isothermal, accumulators {accs}",
                )
        ax.legend(fontsize=6)
    else:
        ax.text(0.5, 0.5, "no slow region: no spring curve", ha="center", transform=ax.transAxes)
    ax.set_xlabel("displacement [mm]  (+ compression)")
    ax.set_ylabel("spring force [kN]")
    ax.set_title(
        "Gas spring (thesis fig. 4.17a, 4.18): measured, model with energy equation "
        "(solid), isothermal (grey)",
        fontsize=8,
    )
    return save(fig, path)


def _block_mean(y: np.ndarray, n: int) -> np.ndarray:
    """Means of ``y`` over consecutive blocks of ``n`` samples (the last block may be short)."""
    if n <= 1 or len(y) == 0:
        return y
    edges = np.arange(0, len(y), n)
    sums = np.add.reduceat(y, edges)
    counts = np.diff(np.append(edges, len(y)))
    return sums / counts


def _branch_arrows(ax: Any, x_mm: np.ndarray, f_kN: np.ndarray, v: np.ndarray) -> None:
    """Arrows beside the cycle: compression (x rising) above it, rebound (x falling) below.

    Each arrow follows the block means of its branch over ``ARROW_FRACTION`` of the stroke
    either side of mid-stroke (so sensor noise does not turn it), shifted off the trace by
    ``ARROW_OFFSET`` of the force axis so that both stay readable when the loop is thin; the
    branch name is written at the arrow's head.
    """
    ok = np.isfinite(x_mm) & np.isfinite(f_kN) & np.isfinite(v)
    if ok.sum() < 4:
        return
    lo, hi = float(x_mm[ok].min()), float(x_mm[ok].max())
    mid, span = 0.5 * (lo + hi), hi - lo
    y0, y1 = ax.get_ylim()  # after the curves are drawn: the span the reader sees
    shift = ARROW_OFFSET * (y1 - y0)
    for sign, name, colour in ((1.0, "compression", COMPRESSION), (-1.0, "rebound", REBOUND)):
        on = ok & (sign * v > 0)
        near = on & (np.abs(x_mm - mid) < ARROW_FRACTION * span)
        tail = near & (sign * (x_mm - mid) < 0)
        head = near & (sign * (x_mm - mid) > 0)
        if not (tail.any() and head.any()):
            continue
        xy_tail = (float(x_mm[tail].mean()), float(f_kN[tail].mean()) + sign * shift)
        xy_head = (float(x_mm[head].mean()), float(f_kN[head].mean()) + sign * shift)
        ax.annotate(
            "",
            xy=xy_head,
            xytext=xy_tail,
            arrowprops={"arrowstyle": "-|>", "color": colour, "lw": 1.5, "mutation_scale": 12},
            zorder=4,
        )
        ax.annotate(
            name,
            xy=xy_head,
            xytext=(3 * sign, 0),
            textcoords="offset points",
            ha="left" if sign > 0 else "right",
            va="center",
            fontsize=7,
            color=colour,
            zorder=4,
        )


def loops(an: Any, path: Path) -> Path:
    """Force–displacement cycles with the model overlaid (fig. 4.17b-d).

    Measured: solid blue, every drawn sample. Model: dashed black; it is driven by the measured
    (noisy) velocity, so at low speed its raw trace is a scribble in which the dashes vanish and
    which reads as a solid black line; it is drawn as means over blocks of ``MODEL_BLOCK``
    samples (drawing only: the energies in the titles use every sample). Arrows mark the
    compression (displacement rising) and rebound branches.
    """
    lp = an.loops[an.loops["status"] == "ok"] if len(an.loops) else an.loops
    n = max(1, min(len(lp), MAX_LOOPS))
    cols = min(n, 3)
    rows = (n + cols - 1) // cols
    fig, axes = new_figure(4.0 * cols, 3.4 * rows, nrows=rows, ncols=cols, squeeze=False)
    x = an.samples["displacement"].to_numpy()
    f = an.samples["force"].to_numpy()
    v = an.kinematics.velocity
    if len(lp) == 0:
        axes[0][0].text(0.5, 0.5, "no closed cycle", ha="center", transform=axes[0][0].transAxes)
    # spread the drawn cycles over the conditions rather than the first few
    pick: Any = np.unique(np.linspace(0, len(lp) - 1, n).round().astype(int)) if len(lp) else []
    for k, i in enumerate(pick):
        r = lp.iloc[int(i)]
        ax = axes[k // cols][k % cols]
        a, b = int(r["start"]), int(r["stop"])
        s = _stride(b - a)
        ax.plot(x[a:b:s] * 1e3, f[a:b:s] / 1e3, "-", color=COMPRESSION, lw=0.8, label="measured")
        if an.model is not None:
            block = max(s, min(MODEL_BLOCK, (b - a) // MODEL_MIN_POINTS))
            ax.plot(
                _block_mean(x[a:b], block) * 1e3,
                _block_mean(an.model.force[a:b], block) / 1e3,
                "--",
                color="k",
                lw=1.2,
                label="model",
                zorder=3,
            )
        _branch_arrows(ax, x[a:b] * 1e3, f[a:b] / 1e3, v[a:b])
        model_e = (
            f" (model {r['model_energy_J']:.1f} J)" if np.isfinite(r["model_energy_J"]) else ""
        )
        ax.set_title(
            f"{r['speed_m_s']:.3g} m/s, {_amps(r['cvv_current_A'])}, "
            f"{_accs(r['accumulators'])}\n"
            f"dissipated {r['energy_J']:.1f} J per cycle{model_e}",
            fontsize=8,
        )
        ax.set_xlabel("displacement [mm] (compression > 0)")
        ax.set_ylabel("force [kN] (compression > 0)")
        if k == 0:
            ax.legend(fontsize=7, loc="best")
    for k in range(len(pick), rows * cols):
        axes[k // cols][k % cols].set_visible(k == 0 and len(pick) == 0)
    return save(fig, path)


def residuals(an: Any, path: Path) -> Path:
    """Model residuals: force over time, and F–V points against the model."""
    fig, axes = new_figure(9, 4, ncols=2)
    t = an.samples["time_s"].to_numpy()
    f = an.samples["force"].to_numpy()
    ax = axes[0]
    if an.model is not None:
        res = np.where(an.model.scored, f - an.model.force, np.nan)
        s = _stride(t.size)
        ax.plot(t[::s], res[::s], ",", color="k")
        ax.set_title("measured - model force (scored samples)")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("residual [N]")
    ax = axes[1]
    if an.model_fv is not None and len(an.fv):
        for direction, colour in (("compression", COMPRESSION), ("rebound", REBOUND)):
            m = (an.fv["direction"] == direction).to_numpy()
            ax.plot(
                an.fv["velocity_m_s"].to_numpy()[m],
                (an.fv["force_N"].to_numpy() - an.model_fv)[m],
                "o",
                color=colour,
                ms=4,
                label=direction,
            )
        ax.legend()
        ax.set_title("F–V points: measured - model")
    ax.axhline(0, color="k", lw=0.5)
    ax.set_xlabel("velocity [m/s]")
    ax.set_ylabel("residual [N]")
    return save(fig, path)


def overview(an: Any, path: Path) -> Path:
    """Displacement and velocity over the run, constant-velocity regions shaded."""
    fig, axes = new_figure(9, 4.5, nrows=2, sharex=True)
    t = an.samples["time_s"].to_numpy()
    s = _stride(t.size)
    axes[0].plot(t[::s], an.samples["displacement"].to_numpy()[::s] * 1e3, lw=0.7)
    axes[0].set_ylabel("displacement [mm]")
    axes[1].plot(t[::s], an.kinematics.velocity[::s], lw=0.7)
    axes[1].set_ylabel("velocity [m/s]")
    axes[1].set_xlabel("time [s]")
    for r in an.regions.head(500).itertuples(index=False):
        colour = COMPRESSION if r.direction == "compression" else REBOUND
        axes[1].axvspan(r.t_start_s, r.t_end_s, color=colour, alpha=0.2, lw=0)
    axes[0].set_title("Run overview: constant-velocity regions shaded")
    return save(fig, path)


def write_all(an: Any, out_dir: Path, fmt: str) -> dict[str, Path]:
    """Every figure of one analysis, by name."""
    figures = {
        "overview": overview,
        "fv_envelope": fv_envelope,
        "blowoff": blowoff,
        "flutter": flutter,
        "friction": friction,
        "spring": spring,
        "loops": loops,
    }
    if an.model is not None:
        figures["residuals"] = residuals
    return {name: fn(an, out_dir / f"{name}.{fmt}") for name, fn in figures.items()}


def compare_fv(analyses: Sequence[Any], names: Sequence[str], path: Path) -> Path:
    """F–V points of several runs overlaid."""
    fig, ax = new_figure()
    markers = "os^vD<>p*h"
    for k, (an, name) in enumerate(zip(analyses, names, strict=True)):
        fv = an.fv[np.isfinite(an.fv["force_N"])] if len(an.fv) else an.fv
        ax.plot(
            fv["velocity_m_s"],
            fv["force_N"] / 1e3,
            markers[k % len(markers)],
            ms=4,
            label=name,
            alpha=0.8,
        )
    ax.legend(fontsize=7)
    ax.set_xlabel("velocity [m/s]")
    ax.set_ylabel("damping force [kN]")
    ax.set_title("F–V points of the compared runs")
    return save(fig, path)


def compare_spring(analyses: Sequence[Any], names: Sequence[str], path: Path) -> Path:
    """Spring curves of several runs overlaid."""
    fig, ax = new_figure(6, 4.5)
    for an, name in zip(analyses, names, strict=True):
        sp = an.spring
        for (accs, direction), d in sp.groupby(["accumulators", "direction"]) if len(sp) else []:
            d = d.sort_values("displacement_m")
            ax.plot(
                d["displacement_m"] * 1e3,
                d["spring_force_N"] / 1e3,
                ".-",
                ms=3,
                lw=0.7,
                label=f"{name}: {accs} {direction}",
            )
    ax.legend(fontsize=6)
    ax.set_xlabel("displacement [mm]")
    ax.set_ylabel("spring force [kN]")
    ax.set_title("Spring curves of the compared runs")
    return save(fig, path)


def figure_4_17(an: Any, path: Path, speed_m_s: float = 0.5) -> Path:
    """The thesis' model-versus-measurement figure 4.17: (a) the gas spring from the slow
    strokes with the model's isothermal and energy-equation curves, (b)-(d) force–displacement
    loops at ``speed_m_s`` for up to three CVV currents with the model driven by the measured
    displacement."""
    fig, axes = new_figure(10, 7.5, nrows=2, ncols=2, squeeze=False)
    ax = axes[0][0]
    sp = an.spring
    if len(sp):
        for (accs, direction), d in sp.groupby(["accumulators", "direction"]):
            d = d.sort_values("displacement_m")
            colour = COMPRESSION if direction == "compression" else REBOUND
            ax.plot(
                d["displacement_m"] * 1e3,
                d["spring_force_N"] / 1e3,
                "o",
                ms=3,
                color=colour,
                label=f"measured, acc {accs}, {direction}",
            )
            if d["model_energy_N"].notna().any():
                ax.plot(
                    d["displacement_m"] * 1e3,
                    d["model_energy_N"] / 1e3,
                    "-",
                    color=colour,
                    lw=1,
                    label="model, energy equation",
                )
        iso = sp.sort_values("displacement_m")
        if iso["model_isothermal_N"].notna().any():
            ax.plot(
                iso["displacement_m"] * 1e3,
                iso["model_isothermal_N"] / 1e3,
                "k:",
                lw=1,
                label="model, isothermal",
            )
        ax.legend(fontsize=6)
    ax.set_title("(a) gas spring, slow strokes", fontsize=9)
    ax.set_xlabel("displacement [mm]")
    ax.set_ylabel("force [kN]")
    lp = an.loops
    lp = lp[(lp["status"] == "ok") & np.isclose(lp["speed_m_s"], speed_m_s)] if len(lp) else lp
    picked = lp.drop_duplicates("cvv_current_A").head(3) if len(lp) else lp
    x = an.samples["displacement"].to_numpy()
    f = an.samples["force"].to_numpy()
    for k, ax in enumerate((axes[0][1], axes[1][0], axes[1][1])):
        letter = "bcd"[k]
        if k >= len(picked):
            ax.set_visible(False)
            continue
        r = picked.iloc[k]
        a, b = int(r["start"]), int(r["stop"])
        ax.plot(x[a:b] * 1e3, f[a:b] / 1e3, "-", color=COMPRESSION, lw=1.2, label="measured")
        if an.model is not None:
            ax.plot(x[a:b] * 1e3, an.model.force[a:b] / 1e3, "--", color="k", lw=1, label="model")
        ax.set_title(
            f"({letter}) {speed_m_s:g} m/s, CVV {_amps(r['cvv_current_A'])}: "
            f"{r['energy_J']:.0f} J per cycle (model {r['model_energy_J']:.0f} J)",
            fontsize=9,
        )
        ax.set_xlabel("displacement [mm]")
        ax.set_ylabel("force [kN]")
        ax.legend(fontsize=7)
    return save(fig, path)

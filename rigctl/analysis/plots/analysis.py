"""Figures of ``rigctl analyze`` and ``rigctl compare`` (thesis fig. 4.7-4.11, 4.17, 4.18).

Each function takes an ``Analysis`` (or several) and a path, writes one figure and returns the
path. Long time series are decimated to ``MAX_POINTS`` for drawing only (every number in the
tables comes from all samples).
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rigctl.analysis.characteristics import valve_velocity
from rigctl.analysis.findings import iter_rows
from rigctl.analysis.plots import _parallel
from rigctl.analysis.plots._mpl import COMPRESSION, CURRENT_CMAP, REBOUND, new_figure, save
from rigctl.model.damping import damping_force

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
    cmap = CURRENT_CMAP
    uniq = sorted(set(currents))
    return {c: cmap(i / max(len(uniq) - 1, 1)) for i, c in enumerate(uniq)}


#: accumulator selections get these markers in the F–V figure (one colour per current)
_ACC_MARKERS = {"1": "o", "2": "s", "both": "D", "none": "^"}
#: with at most this many curves per panel the F–V figure has a legend; above, a colour bar
MAX_LEGEND_CURRENTS = 8


def pick_currents(levels: Sequence[float], wanted: Sequence[float] | None) -> list[float]:
    """The measured levels to draw: all, or the nearest level to each current ``wanted``."""
    uniq = sorted(set(levels))
    if not wanted or not uniq:
        return uniq
    arr = np.asarray(uniq)
    return sorted({float(arr[int(np.argmin(np.abs(arr - w)))]) for w in wanted})


def fv_envelope(an: Any, path: Path) -> Path:
    """Damping force against velocity (fig. 4.7): a compression and a rebound panel, |F| over
    |v|, one colour per CVV current (a colour bar above ``MAX_LEGEND_CURRENTS``), a marker per
    accumulator selection, the model as a smooth curve per current over each panel's measured
    velocity span. ``an.plot_currents_A`` draws a subset (the nearest measured levels)."""
    import matplotlib as mpl

    from rigctl.analysis.headline import amps, current_levels, force_title

    fig, axes = new_figure(10, 4.6, ncols=2, sharey=True)
    fv = an.fv[np.isfinite(an.fv["force_N"])] if len(an.fv) else an.fv
    res = an.constants.current_resolution_A
    title = "Damping envelope (thesis fig. 4.7)"
    if len(fv):
        fv = fv.assign(
            level=current_levels(fv["cvv_current_A"].to_numpy(), res),
            vq=np.abs(valve_velocity(fv)),
            f_abs=np.abs(fv["force_N"].to_numpy(dtype=float)),
        )
        # grouped by the commanded level, labelled with the current as measured (headline too)
        measured = fv["cvv_current_measured_A"] if "cvv_current_measured_A" in fv else fv["level"]
        as_measured = measured.groupby(fv["level"]).median().to_dict()
        all_levels = sorted(set(fv["level"].dropna()))
        shown = pick_currents(all_levels, getattr(an, "plot_currents_A", None))
        fv = fv[fv["level"].isin(shown)]
        if len(shown) < len(all_levels):
            title += f": {len(shown)} of {len(all_levels)} currents"
        cmap = CURRENT_CMAP
        lo, hi = (min(shown), max(shown)) if shown else (0.0, 1.0)
        norm = mpl.colors.Normalize(lo, hi if hi > lo else lo + 1.0)
        params = an.model.setup.params if an.model is not None else None
        legend = len(shown) <= MAX_LEGEND_CURRENTS
        for ax, direction in zip(axes, ("compression", "rebound"), strict=True):
            d = fv[fv["direction"] == direction]
            for (level, accs), g in d.groupby(["level", "accumulators"]):
                g = g.sort_values("vq")
                colour = cmap(norm(level))
                ax.errorbar(
                    g["vq"],
                    g["f_abs"] / 1e3,
                    yerr=g["force_pressure_std_N"].fillna(0) / 1e3,
                    fmt=_ACC_MARKERS.get(str(accs), "o"),
                    ms=3.5,
                    color=colour,
                    lw=0,
                    elinewidth=0.8,
                    label=(
                        f"{amps(as_measured.get(level, level), res)} A, {_accs(accs)}"
                        if legend
                        else None
                    ),
                )
                if params is not None and len(g):
                    # the model's own curve over the measured span, not a line through points
                    v = np.linspace(0.0, float(g["vq"].max()), 200)
                    sign = 1.0 if direction == "compression" else -1.0
                    current = min(max(float(level), 0.0), params.cvv_max_current_A)
                    model = np.abs(damping_force(sign * v, current, params))
                    ax.plot(v, model / 1e3, "-", color=colour, lw=0.9, alpha=0.8)
            ax.set_title(direction)
            ax.set_xlabel("|valve-flow velocity| q/A_piston [m/s]")
            ax.set_xlim(left=0.0)
            ax.set_ylim(bottom=0.0)
        axes[0].set_ylabel("|damping force| [kN]")
        title += f"\nforce: {force_title(an.fv)}"
        if legend and shown:
            axes[1].legend(fontsize=7, title="model: solid lines", loc="upper left")
        elif shown:
            cax = axes[1].inset_axes((1.03, 0.0, 0.035, 1.0))
            bar = fig.colorbar(mpl.cm.ScalarMappable(norm=norm, cmap=cmap), cax=cax)
            bar.set_label("CVV current [A] (model: solid lines)")
    else:
        axes[0].text(0.5, 0.5, "no F–V point", ha="center", transform=axes[0].transAxes)
    fig.suptitle(title, fontsize=10)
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
            v = d["velocity_m_s"].to_numpy(dtype=float)
            y = d["friction_N"].to_numpy(dtype=float)
            err = d["friction_std_N"].to_numpy(dtype=float)
            # the error bars as one line broken by NaN (one path through the symlog scale,
            # not one per point as errorbar's collection), the points on top
            bars_x = np.column_stack((v, v, np.full(v.size, np.nan))).ravel()
            bars_y = np.column_stack((y - err, y + err, np.full(v.size, np.nan))).ravel()
            ax.plot(bars_x, bars_y, "-", color=colour, lw=1.0)
            ax.plot(v, y, "o", ms=4, color=colour)
            # the legend entry errorbar draws (point with bar), from an empty errorbar
            ax.errorbar([], [], yerr=[], fmt="o", ms=4, color=colour, label=direction)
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


#: one colour per accumulator selection in the spring figure (tab10, readable on white)
SELECTION_COLOURS = {"1": "#1f77b4", "both": "#2ca02c", "2": "#d62728", "none": "#7f7f7f"}


def spring(an: Any, path: Path) -> Path:
    """Spring force against displacement per accumulator selection (fig. 4.17a, 4.18): one
    colour per selection; compression dots, rebound crosses; the model (energy equation, solid;
    isothermal, dotted) in the selection's colour over that selection's measured span only."""
    fig, ax = new_figure(7, 4.8)
    sp = an.spring
    if len(sp):
        for accs, sel in sp.groupby("accumulators", sort=False):
            colour = SELECTION_COLOURS.get(str(accs), "k")
            force = sel["spring_force_N"].where(
                np.isfinite(sel["spring_force_N"]), sel["loadcell_force_N"]
            )
            for direction, d in sel.assign(force=force).groupby("direction"):
                d = d.sort_values("displacement_m")
                ax.plot(
                    d["displacement_m"] * 1e3,
                    d["force"] / 1e3,
                    "." if direction == "compression" else "x",
                    ms=4,
                    color=colour,
                    label=f"{_accs(accs)}, {direction}",
                )
                if d["model_energy_N"].notna().any():
                    ax.plot(
                        d["displacement_m"] * 1e3,
                        d["model_energy_N"] / 1e3,
                        "-",
                        color=colour,
                        lw=0.9,
                    )
            if an.model is not None and str(accs) in ("1", "2", "both"):
                from rigctl.model.gas import spring_curve

                # fig. 4.18: the isothermal characteristic, clipped to this selection's span
                x = sel["displacement_m"].to_numpy()
                xs = np.linspace(float(np.nanmin(x)), float(np.nanmax(x)), 60)
                selection: Any = str(accs)
                curve = spring_curve(an.model.setup.params, selection, "isothermal", xs)
                ax.plot(xs * 1e3, np.asarray(curve["force_N"]) / 1e3, ":", color=colour, lw=1.2)
        handles, labels = ax.get_legend_handles_labels()
        if an.model is not None:
            from matplotlib.lines import Line2D

            handles += [
                Line2D([], [], color="k", lw=0.9, ls="-"),
                Line2D([], [], color="k", lw=1.2, ls=":"),
            ]
            labels += ["model, energy equation", "model, isothermal"]
        ax.legend(handles, labels, fontsize=7, loc="upper left")
    else:
        ax.text(0.5, 0.5, "no slow region: no spring curve", ha="center", transform=ax.transAxes)
    ax.set_xlabel("displacement [mm]  (+ compression)")
    ax.set_ylabel("spring force [kN]  (p_acc · A; load cell where missing)")
    ax.set_title("Gas spring (thesis fig. 4.17a, 4.18)")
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
    drawn = an.traces()  # the drawn samples only (every s-th of the whole residual)
    ax = axes[0]
    if drawn.residual is not None:
        ax.plot(drawn.time_s, drawn.residual, ",", color="k")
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
    drawn = an.traces()
    axes[0].plot(drawn.time_s, drawn.displacement * 1e3, lw=0.7)
    axes[0].set_ylabel("displacement [mm]")
    axes[1].plot(drawn.time_s, drawn.velocity, lw=0.7)
    axes[1].set_ylabel("velocity [m/s]")
    axes[1].set_xlabel("time [s]")
    _shade_spans(axes[1], an.regions)
    axes[0].set_title("Run overview: constant-velocity regions shaded")
    return save(fig, path)


def _shade_spans(ax: Any, regions: Any) -> None:
    """Each region shaded over the full height of ``ax`` (as ``axvspan``), compression and
    rebound one collection each: two artists, not one per region."""
    from matplotlib.collections import PolyCollection
    from matplotlib.transforms import blended_transform_factory

    if not len(regions):
        return
    t0 = regions["t_start_s"].to_numpy(dtype=float)
    t1 = regions["t_end_s"].to_numpy(dtype=float)
    comp = (regions["direction"] == "compression").to_numpy()
    trans = blended_transform_factory(ax.transData, ax.transAxes)
    for sel, colour in ((comp, COMPRESSION), (~comp, REBOUND)):
        if not sel.any():
            continue
        a, b = t0[sel], t1[sel]
        verts = np.stack(
            [
                np.column_stack((a, np.zeros(a.size))),
                np.column_stack((a, np.ones(a.size))),
                np.column_stack((b, np.ones(a.size))),
                np.column_stack((b, np.zeros(a.size))),
            ],
            axis=1,
        )
        ax.add_collection(
            PolyCollection(
                list(verts), facecolors=colour, alpha=0.2, linewidths=0, transform=trans
            ),
            autolim=False,
        )


#: each figure's share of the time drawing them all takes (CPU seconds for an hour's analysis),
#: to share the figures between two processes (``_parallel.draw``); the tables written meanwhile
#: count ``TABLES_COST``
FIGURE_COST = {
    "overview": 0.42,
    "fv_envelope": 0.67,
    "blowoff": 0.2,
    "flutter": 0.2,
    "friction": 0.25,
    "spring": 0.3,
    "loops": 1.2,
    "residuals": 0.36,
    "sine_fv": 0.4,
    "sine_loops": 0.8,
}
TABLES_COST = 0.37


def write_all(
    an: Any,
    out_dir: Path,
    fmt: str,
    *,
    processes: int = 1,
    meanwhile: Callable[[], None] | None = None,
) -> dict[str, Path]:
    """Every figure of one analysis, by name. ``processes=2``: a share of them drawn in a
    forked child where that is safe (``_parallel.draw``), the files and their content the
    same; ``meanwhile`` (writing the tables) is called here while the child draws."""
    figures = {
        "overview": overview,
        "fv_envelope": fv_envelope,
        "blowoff": blowoff,
        "flutter": flutter,
        "friction": friction,
        "spring": spring,
        "loops": loops,
    }
    if getattr(an, "in_blocks", False):  # read in blocks: no samples to draw the cycles from
        del figures["loops"]
    if an.model is not None:
        figures["residuals"] = residuals
    sine = getattr(an, "sine", None)
    if sine is not None and len(sine.points):
        from rigctl.analysis.plots.sine import sine_fv, sine_loops

        figures["sine_fv"] = sine_fv
        figures["sine_loops"] = sine_loops
    drawings = {
        name: functools.partial(fn, an, out_dir / f"{name}.{fmt}") for name, fn in figures.items()
    }
    return _parallel.draw(
        drawings,
        FIGURE_COST,
        processes=processes,
        meanwhile=meanwhile,
        meanwhile_cost=TABLES_COST,
    )


#: one marker per compared run (A, B, C, ...), drawn hollow so that no run hides another
RUN_MARKERS = "osD^v<>ph*"
#: ... and a line style per run for the lines joining a run's points at one current
RUN_LINES = ("-", "--", ":", "-.")


def _run_style(k: int) -> tuple[str, str]:
    return RUN_MARKERS[k % len(RUN_MARKERS)], RUN_LINES[k % len(RUN_LINES)]


def _two_legends(ax: Any, colours: dict[float, Any], infos: Sequence[Any], first: int = 0) -> None:
    """A legend of the currents (colours) and one of the runs (markers), outside the axes;
    ``infos`` are the runs from the ``first``-th (their markers by their place in the
    comparison)."""
    from matplotlib.lines import Line2D

    currents = [
        Line2D([], [], color=c, marker="s", lw=0, ms=6, label=_amps(i))
        for i, c in sorted(colours.items())
    ]
    runs = [
        Line2D(
            [],
            [],
            color="0.3",
            marker=_run_style(k)[0],
            ls=_run_style(k)[1],
            mfc="none",
            lw=0.8,
            label=_short(r.legend),
        )
        for k, r in enumerate(infos, start=first)
    ]
    top = ax.legend(
        handles=currents,
        title="CVV current",
        fontsize=7,
        loc="upper left",
        bbox_to_anchor=(1.02, 1),
    )
    ax.add_artist(top)
    ax.legend(handles=runs, title="run", fontsize=7, loc="lower left", bbox_to_anchor=(1.02, 0))


#: legend entries are cut to this many characters (compare_runs.csv has the whole label)
LEGEND_CHARS = 48


def _short(text: str) -> str:
    """A run's legend entry, cut to ``LEGEND_CHARS``; a ``$`` in a label is a dollar sign, not
    the start of matplotlib's math text."""
    short = text if len(text) <= LEGEND_CHARS else text[: LEGEND_CHARS - 1] + "…"
    return short.replace("$", r"\$")


def _panels(accs: Sequence[Any], width: float = 11.0) -> tuple[Any, Any]:
    """A row of (compression, rebound) panels per accumulator selection."""
    fig, axes = new_figure(
        width,
        3.6 * max(len(accs), 1) + 0.6,
        nrows=max(len(accs), 1),
        ncols=2,
        squeeze=False,
        sharex="col",
    )
    return fig, axes


def compare_fv(analyses: Sequence[Any], infos: Sequence[Any], path: Path) -> Path:
    """F–V points of several runs overlaid: |F| over |v| (piston velocity, as the comparison
    matches them), a panel per direction and a row per accumulator selection, one colour per
    CVV current (to 10 mA, as compared), one hollow marker and line style per run."""
    fvs = []
    for an in analyses:
        fv = an.fv[np.isfinite(an.fv["force_N"])] if len(an.fv) else an.fv
        fvs.append(fv.assign(current=fv["cvv_current_A"].astype(float).round(2)) if len(fv) else fv)
    currents = sorted({float(c) for fv in fvs if len(fv) for c in fv["current"]})
    accs = sorted({str(a) for fv in fvs if len(fv) for a in fv["accumulators"]})
    colours = _current_colours(currents)
    fig, axes = _panels(accs)
    for row, acc in enumerate(accs):
        for col, direction in enumerate(("compression", "rebound")):
            ax = axes[row][col]
            for k, fv in enumerate(fvs):
                if not len(fv):
                    continue
                marker, line = _run_style(k)
                d = fv[(fv["direction"] == direction) & (fv["accumulators"].astype(str) == acc)]
                for current, g in d.groupby("current"):
                    g = g.sort_values("velocity_m_s", key=np.abs)
                    ax.plot(
                        np.abs(g["velocity_m_s"]),
                        np.abs(g["force_N"]) / 1e3,
                        marker=marker,
                        ls=line,
                        lw=0.8,
                        ms=5,
                        mfc="none",
                        mew=1.1,
                        color=colours[float(current)],
                    )
            ax.set_title(f"{direction}, {_accs(acc)}", fontsize=9)
            ax.set_xlim(left=0.0)
            ax.set_ylim(bottom=0.0)
            ax.grid(alpha=0.3)
        axes[row][0].set_ylabel("|damping force| [kN]")
    if accs:
        for ax in axes[-1]:
            ax.set_xlabel("|piston velocity| [m/s]")
        _two_legends(axes[0][1], colours, infos)
    else:
        axes[0][0].text(0.5, 0.5, "no F–V point", ha="center", transform=axes[0][0].transAxes)
    fig.suptitle("F–V points of the compared runs", fontsize=10)
    return save(fig, path)


def compare_fv_diff(table: Any, infos: Sequence[Any], path: Path) -> Path:
    """The F–V differences to the reference (``compare_fv.csv``): F_X − F_A [N] over |v|, error
    bars ± u_d, a panel per direction, a row per accumulator selection, one colour per current,
    one marker per run (the reference is the zero line)."""
    ref = infos[0]
    if len(table) and len(infos) > 1:
        # only the conditions that some run matched
        matched = np.zeros(len(table), dtype=bool)
        for r in infos[1:]:
            matched |= np.isfinite(table[f"diff_N[{r.key}]"].to_numpy(dtype=float))
        table = table[matched]
    has = len(table) > 0 and len(infos) > 1
    accs = sorted({str(a) for a in table["accumulators"]}) if has else []
    currents = sorted({float(c) for c in table["cvv_current_A"]}) if has else []
    colours = _current_colours(currents)
    fig, axes = _panels(accs)
    for row, acc in enumerate(accs):
        for col, direction in enumerate(("compression", "rebound")):
            ax = axes[row][col]
            ax.axhline(0.0, color="0.4", lw=0.8)
            d = table[
                (table["direction"] == direction) & (table["accumulators"].astype(str) == acc)
            ]
            for k, r in enumerate(infos[1:], start=1):
                marker, line = _run_style(k)
                for current, g in d.groupby("cvv_current_A"):
                    g = g[np.isfinite(g[f"diff_N[{r.key}]"])]
                    if not len(g):
                        continue
                    g = g.sort_values("velocity_m_s", key=np.abs)
                    ax.errorbar(
                        np.abs(g["velocity_m_s"]),
                        g[f"diff_N[{r.key}]"],
                        yerr=g[f"diff_u_N[{r.key}]"].fillna(0.0),
                        marker=marker,
                        ls=line,
                        lw=0.8,
                        ms=5,
                        mfc="none",
                        mew=1.1,
                        elinewidth=0.8,
                        capsize=2,
                        color=colours[float(current)],
                    )
            ax.set_title(f"{direction}, {_accs(acc)}", fontsize=9)
            ax.set_xlim(left=0.0)
            ax.grid(alpha=0.3)
        axes[row][0].set_ylabel(f"F − F[{ref.key}] [N]")
    if accs:
        for ax in axes[-1]:
            ax.set_xlabel("|piston velocity| [m/s]")
        _two_legends(axes[0][1], colours, infos[1:], first=1)
    else:
        axes[0][0].text(
            0.5, 0.5, "no matched F–V point", ha="center", transform=axes[0][0].transAxes
        )
    fig.suptitle(
        f"F–V force of each run less the reference's ({_short(ref.legend)}), ± u", fontsize=10
    )
    return save(fig, path)


def _spring_colours(pairs: Sequence[tuple[str, str]]) -> dict[tuple[str, str], Any]:
    import matplotlib

    cmap = matplotlib.colormaps["tab10"]
    return {p: cmap(i % 10) for i, p in enumerate(sorted(set(pairs)))}


def compare_spring(analyses: Sequence[Any], infos: Sequence[Any], path: Path) -> Path:
    """Spring curves of several runs overlaid: one colour per accumulator selection and
    direction, one hollow marker and line style per run."""
    from matplotlib.lines import Line2D

    fig, ax = new_figure(8, 4.5)
    pairs = [
        (str(a), str(d))
        for an in analyses
        if len(an.spring)
        for a, d in zip(an.spring["accumulators"], an.spring["direction"], strict=True)
    ]
    colours = _spring_colours(pairs)
    for k, an in enumerate(analyses):
        sp = an.spring
        marker, line = _run_style(k)
        for (accs, direction), d in sp.groupby(["accumulators", "direction"]) if len(sp) else []:
            d = d.sort_values("displacement_m")
            ax.plot(
                d["displacement_m"] * 1e3,
                d["spring_force_N"] / 1e3,
                marker=marker,
                ls=line,
                ms=3.5,
                mfc="none",
                lw=0.7,
                color=colours[(str(accs), str(direction))],
            )
    if colours:
        what = [
            Line2D([], [], color=c, marker="s", lw=0, label=f"{_accs(a)}, {d}")
            for (a, d), c in colours.items()
        ]
        first = ax.legend(handles=what, fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1))
        ax.add_artist(first)
        runs = [
            Line2D(
                [],
                [],
                color="0.3",
                marker=_run_style(k)[0],
                ls=_run_style(k)[1],
                mfc="none",
                label=_short(r.legend),
            )
            for k, r in enumerate(infos)
        ]
        ax.legend(handles=runs, title="run", fontsize=7, loc="lower left", bbox_to_anchor=(1.02, 0))
    else:
        ax.text(0.5, 0.5, "no spring curve", ha="center", transform=ax.transAxes)
    ax.set_xlabel("displacement [mm]")
    ax.set_ylabel("spring force [kN]")
    ax.set_title("Spring curves of the compared runs")
    return save(fig, path)


def compare_spring_diff(table: Any, infos: Sequence[Any], path: Path) -> Path:
    """Spring force of each run less the reference's per displacement bin
    (``compare_spring.csv``), ± u."""
    fig, ax = new_figure(8, 4.5)
    ref = infos[0]
    ax.axhline(0.0, color="0.4", lw=0.8)
    has = len(table) > 0 and len(infos) > 1
    pairs = (
        [(str(a), str(d)) for a, d in zip(table["accumulators"], table["direction"], strict=True)]
        if has
        else []
    )
    colours = _spring_colours(pairs)
    drawn = False
    for k, r in enumerate(infos[1:], start=1):
        marker, line = _run_style(k)
        for (accs, direction), d in table.groupby(["accumulators", "direction"]) if has else []:
            d = d[np.isfinite(d[f"diff[{r.key}]"].astype(float))].sort_values("bin_m")
            if not len(d):
                continue
            drawn = True
            ax.errorbar(
                d["bin_m"] * 1e3,
                d[f"diff[{r.key}]"],
                yerr=d[f"diff_u[{r.key}]"].astype(float).fillna(0.0),
                marker=marker,
                ls=line,
                ms=3.5,
                mfc="none",
                lw=0.7,
                elinewidth=0.7,
                color=colours[(str(accs), str(direction))],
                label=f"{r.key}: {_accs(accs)}, {direction}",
            )
    if drawn:
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1))
    else:
        ax.text(0.5, 0.5, "no spring bin in two runs", ha="center", transform=ax.transAxes)
    ax.set_xlabel("displacement bin [mm]")
    ax.set_ylabel(f"F − F[{ref.key}] [N]")
    ax.set_title(
        f"Spring force of each run less the reference's\n({_short(ref.legend)}), ± u",
        fontsize=10,
    )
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

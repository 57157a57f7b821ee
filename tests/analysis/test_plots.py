"""The figures say what their legends say: colours, line styles, labels, files written.

Each figure is drawn from a real analysis of a real MCAP file; ``save`` is wrapped so the test
can read the finished figure (its lines, legends, labels) before it is freed.
"""

from __future__ import annotations

import matplotlib.colors as mcolors
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import rigctl.analysis.plots.analysis as P
import rigctl.analysis.plots.model as PM
import rigctl.analysis.plots.sine as PS
from rigctl.analysis.pipeline import AnalysisOptions, analyze_run
from rigctl.analysis.plots import _mpl
from rigctl.model.params import StrutParams

from . import _synth as S


@pytest.fixture(scope="module")
def noisy_run(tmp_path_factory):
    # slow, noisy cycles at a CVV current that reads a hair below zero (an offset of the
    # current sensor): the case where a noisy trace looked black and the legend said -0.00 A
    d = tmp_path_factory.mktemp("plots")
    samples, segments = S.make_run([0.01, 0.3], stroke=0.04, noise_f=150.0, current=0.0)
    samples["cvv_current"] = samples["cvv_current"] - 0.002
    # the run records the model it is compared with (the thesis prototype's parameters)
    model = {name: repr(value) for name, value, _ in StrutParams().items()}
    path = S.write_mcap(samples, segments, d / "noisy.mcap", {"model_nominal": model})
    return analyze_run(path, AnalysisOptions(model=True))


@pytest.fixture
def captured(monkeypatch):
    """The figures passed to ``save``, in order (they are still written)."""
    figs = []
    real = _mpl.save

    def keep(fig, path):
        figs.append(fig)
        return real(fig, path)

    monkeypatch.setattr(P, "save", keep)
    monkeypatch.setattr(PM, "save", keep)
    monkeypatch.setattr(PS, "save", keep)
    return figs


def _legend_texts(ax):
    leg = ax.get_legend()
    return [t.get_text() for t in leg.get_texts()] if leg is not None else []


def test_loops_measured_is_solid_blue_model_dashed_black(noisy_run, captured, tmp_path):
    written = P.loops(noisy_run, tmp_path / "loops.png")
    assert written == tmp_path / "loops.png" and written.read_bytes()[:4] == b"\x89PNG"
    (fig,) = captured
    axes = [ax for ax in fig.axes if ax.get_visible() and ax.lines]
    assert len(axes) == 2
    for ax in axes:
        by_label = {ln.get_label(): ln for ln in ax.lines}
        meas, model = by_label["measured"], by_label["model"]
        assert mcolors.to_hex(meas.get_color()) == _mpl.COMPRESSION
        assert meas.get_linestyle() == "-"
        assert mcolors.to_hex(model.get_color()) == "#000000"
        assert model.get_linestyle() == "--"
        # the drawn model is smooth enough for its dashes to show: its point-to-point force
        # steps are small against the loop's force span (the raw noisy trace is not)
        fy = np.asarray(model.get_ydata(), dtype=float)
        steps = np.abs(np.diff(fy))
        assert np.median(steps) < 0.01 * (fy.max() - fy.min())
        assert ax.get_xlabel() == "displacement [mm] (compression > 0)"
        notes = {t.get_text() for t in ax.texts}
        assert {"compression", "rebound"} <= notes
    assert _legend_texts(axes[0]) == ["measured", "model"]


def test_compression_arrow_points_to_rising_displacement(noisy_run, captured, tmp_path):
    P.loops(noisy_run, tmp_path / "loops.png")
    ax = next(ax for ax in captured[0].axes if ax.lines)
    arrows = {}
    for t in ax.texts:
        if t.get_text() == "" and t.arrow_patch is not None:
            (x_head, _), (x_tail, _) = t.xy, t.xyann
            arrows[mcolors.to_hex(t.arrow_patch.get_edgecolor())] = x_head - x_tail
    assert arrows[_mpl.COMPRESSION] > 0  # compression: displacement rising
    assert arrows[_mpl.REBOUND] < 0


def test_fv_envelope_never_shows_negative_zero_current(noisy_run, captured, tmp_path):
    P.fv_envelope(noisy_run, tmp_path / "fv.png")
    labels = [t for ax in captured[0].axes for t in _legend_texts(ax)]
    assert labels and all("-0.000" not in s for s in labels), labels
    # the current as measured, to the driver's 1 mA: the sensor's -2 mA offset shows
    assert labels[0].startswith("-0.002 A")


@pytest.fixture(scope="module")
def many_currents(tmp_path_factory):
    """A real MCAP run of 19 CVV currents, two speeds each way, with its model record."""
    import pandas as pd

    parts, segs = [], []
    t0, k0 = 0.0, 0
    for i, current in enumerate(np.round(np.linspace(0.0, 1.5, 19), 3)):
        samples, segments = S.make_run([0.2, 0.5], stroke=0.03, current=float(current), seed=i)
        n = len(samples)
        samples["daq_time_ns"] += round(t0 * 1e9)
        samples["time_s"] += t0
        samples["seq"] = np.arange(k0, k0 + n, dtype=np.uint32)
        segments[["t_start_s", "t_end_s"]] += t0
        segments["index"] += sum(len(s) for s in segs)
        parts.append(samples)
        segs.append(segments)
        t0 += n / S.RATE_HZ
        k0 += n
    model = {name: repr(value) for name, value, _ in StrutParams().items()}
    path = S.write_mcap(
        pd.concat(parts, ignore_index=True),
        pd.concat(segs, ignore_index=True),
        tmp_path_factory.mktemp("currents") / "currents.mcap",
        {"model_nominal": model},
    )
    return analyze_run(path, AnalysisOptions(model=True))


def test_fv_envelope_at_19_currents_has_two_panels_a_colour_bar_and_smooth_models(
    many_currents, captured, tmp_path
):
    P.fv_envelope(many_currents, tmp_path / "fv.png")
    (fig,) = captured
    panels = [ax for ax in fig.axes if ax.get_title() in ("compression", "rebound")]
    assert [ax.get_title() for ax in panels] == ["compression", "rebound"]
    # 19 legend entries are unreadable: a colour bar names the currents instead
    assert all(ax.get_legend() is None for ax in panels)
    bars = [ax for panel in panels for ax in panel.child_axes]
    assert len(bars) == 1 and "CVV current [A]" in bars[0].get_ylabel()
    for ax in panels:
        measured = [ln for ln in ax.lines if ln.get_linestyle() == "None"]
        models = [ln for ln in ax.lines if ln.get_linestyle() == "-"]
        assert len(models) == 19  # one model curve per current, not a line through points
        reach = {}
        for ln in measured:
            key = mcolors.to_hex(ln.get_color())
            reach[key] = max(reach.get(key, 0.0), float(np.max(ln.get_xdata())))
        for ln in models:
            x = np.asarray(ln.get_xdata(), dtype=float)
            assert len(x) >= 100 and np.all(np.diff(x) > 0) and x.min() == 0.0
            # over that current's measured span only
            assert x.max() == pytest.approx(reach[mcolors.to_hex(ln.get_color())])
        assert ax.get_ylim()[0] == 0.0
    colours = {mcolors.to_hex(ln.get_color()) for ln in panels[0].lines}
    assert len(colours) == 19


def test_fv_envelope_draws_a_subset_of_currents_when_asked(many_currents, captured, tmp_path):
    from dataclasses import replace

    subset = replace(many_currents, plot_currents_A=(0.0, 0.74, 1.5))
    P.fv_envelope(subset, tmp_path / "fv.png")
    (fig,) = captured
    assert "3 of 19 currents" in fig._suptitle.get_text()
    labels = [t for ax in fig.axes for t in _legend_texts(ax)]
    # the nearest measured levels: 0.75 A is the closest to 0.74 A
    assert [t.split(",")[0] for t in labels] == ["0.000 A", "0.750 A", "1.500 A"]


@given(st.floats(min_value=-0.004999, max_value=0.0, allow_nan=False))
def test_a_current_that_rounds_to_zero_is_never_negative_zero(current):
    assert P._amps(current) == "0.00 A"


def _sim_columns():
    t = np.linspace(0.0, 2.0, 401)
    x = 0.03 * np.sin(2 * np.pi * t)
    return {
        "time_s": t,
        "displacement_m": x,
        "velocity_m_s": 0.03 * 2 * np.pi * np.cos(2 * np.pi * t),
        "force_N": 5e3 + 1e5 * x,
        "friction_N": 50 * np.sign(np.cos(2 * np.pi * t)),
        "p_strut_Pa": 6.5e6 + 1e8 * x,
        "p_acc1_Pa": 6.5e6 + 0.9e8 * x,
        "p_acc2_Pa": np.full_like(t, 6.5e6),
        "T_gas1_K": 293.15 + 600 * x,
        "T_gas2_K": np.full_like(t, 293.15),
    }


def test_simulation_top_panel_has_a_legend_and_no_legend_covers_a_curve(captured, tmp_path):
    PM.plot_simulation(_sim_columns(), tmp_path / "sim.png")
    (fig,) = captured
    fig.canvas.draw()
    top = fig.axes[0]
    assert _legend_texts(top) == ["displacement", "velocity (right axis)"]
    for ax in fig.axes:
        leg = ax.get_legend()
        if leg is None:
            continue
        # every legend lies right of every plotting area: it covers no curve
        box = leg.get_window_extent()
        assert all(box.x0 >= other.get_window_extent().x1 for other in fig.axes)


@pytest.mark.parametrize("name", ["sim", "sim.svg"])
def test_plot_functions_return_the_path_written(tmp_path, name):
    asked = tmp_path / name
    written = PM.plot_simulation(_sim_columns(), asked)
    assert written.is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == [written.name]
    assert written.suffix in (".png", ".svg")


def test_spring_is_one_colour_per_selection_with_models_clipped(noisy_run, captured, tmp_path):
    P.spring(noisy_run, tmp_path / "spring.png")
    (fig,) = captured
    (ax,) = fig.axes
    colour = P.SELECTION_COLOURS["2"]  # the hand-built run connects accumulator 2 alone
    drawn = [ln for ln in ax.lines if len(ln.get_xdata())]
    assert drawn and {mcolors.to_hex(ln.get_color()) for ln in drawn} == {colour}
    measured = np.concatenate(
        [np.asarray(ln.get_xdata(), dtype=float) for ln in drawn if ln.get_marker() in (".", "x")]
    )
    for ln in drawn:
        if ln.get_linestyle() in ("-", ":"):
            x = np.asarray(ln.get_xdata(), dtype=float)
            assert measured.min() - 1e-9 <= x.min() and x.max() <= measured.max() + 1e-9
    labels = _legend_texts(ax)
    assert "acc. 2, compression" in labels and "model, isothermal" in labels


@pytest.fixture(scope="module")
def sine_run(tmp_path_factory):
    """A crank-dyno test of an analytic damper (``tests.importer._dyno``, no rigctl code) at
    three speeds, imported from the lab's CSV and analysed."""
    from pathlib import Path

    from rigctl.importer import import_run
    from tests.importer import _dyno as D

    d = tmp_path_factory.mktemp("sine_plots")
    D.dyno_frame([0.1, 0.4, 1.0], 1000.0, seed=3, cycles=3).to_csv(d / "dyno.csv", index=False)
    (d / "map.toml").write_text(D.MAP_TOML)
    rig = Path(__file__).parents[2] / "rigctl" / "data" / "prototype.toml"
    import_run(d / "dyno.csv", d / "map.toml", rig, d / "dyno.mcap")
    return analyze_run(d / "dyno.mcap", AnalysisOptions(model=False))


def test_sine_figures_are_written_and_in_the_report(sine_run, tmp_path):
    import base64

    from rigctl.analysis.report import write_analysis

    files = write_analysis(sine_run, tmp_path / "an")
    html = (tmp_path / "an" / "report.html").read_text()
    for name in ("sine_fv", "sine_loops"):
        png = files[f"plot:{name}"]
        assert png == tmp_path / "an" / f"{name}.png" and png.read_bytes()[:4] == b"\x89PNG"
        assert base64.b64encode(png.read_bytes()).decode() in html
    assert (tmp_path / "an" / "sine_fv.csv").exists()


def test_no_sine_figures_without_sine_points(noisy_run, tmp_path):
    assert noisy_run.sine is None or not len(noisy_run.sine.points)
    written = P.write_all(noisy_run, tmp_path, "png")
    assert "sine_fv" not in written and "sine_loops" not in written
    assert not (tmp_path / "sine_fv.png").exists()


def test_sine_fv_draws_the_table(sine_run, captured, tmp_path):
    PS.sine_fv(sine_run, tmp_path / "fv.png")
    (fig,) = captured
    (ax,) = fig.axes
    pts = sine_run.sine.points
    assert len(pts) == 6 and set(pts["direction"]) == {"compression", "rebound"}
    assert ax.get_xlabel() == "peak velocity [m/s] (compression > 0)"
    assert "(compression > 0)" in ax.get_ylabel()
    assert {"compression", "rebound"} <= {t.get_text() for t in ax.texts}
    drawn = {c.get_label(): c for c in ax.containers}
    assert len(drawn) == 2  # one current, one accumulator selection, two directions
    for direction in ("compression", "rebound"):
        (label,) = [k for k in drawn if k.endswith(direction)]
        assert label.startswith("0.60 A")
        table = pts[pts["direction"] == direction].sort_values("velocity_m_s")
        data_line, _, bars = drawn[label].lines
        xy = np.asarray(data_line.get_xydata(), dtype=float)
        np.testing.assert_allclose(xy[:, 0], table["velocity_m_s"].to_numpy(dtype=float))
        np.testing.assert_allclose(xy[:, 1], table["force_N"].to_numpy(dtype=float) / 1e3)
        # vertical bars: ±force_std_N; horizontal: ±velocity_std_m_s
        assert len(bars) == 2
        for col in bars:
            seg = np.asarray(col.get_segments())
            if np.allclose(seg[:, 0, 0], seg[:, 1, 0]):
                half = (seg[:, 1, 1] - seg[:, 0, 1]) / 2 * 1e3
                np.testing.assert_allclose(np.abs(half), table["force_std_N"], rtol=1e-9)
            else:
                half = (seg[:, 1, 0] - seg[:, 0, 0]) / 2
                np.testing.assert_allclose(np.abs(half), table["velocity_std_m_s"], rtol=1e-9)
        assert (table["force_std_N"] > 0).all() and (table["cycles"] >= 2).all()


def test_sine_loops_draw_the_loops_table(sine_run, captured, tmp_path):
    PS.sine_loops(sine_run, tmp_path / "loops.png")
    (fig,) = captured
    fd, fv = fig.axes  # one current: a column of F–D over F–V
    assert fd.get_xlabel() == "displacement [mm] (compression > 0)"
    assert fv.get_xlabel() == "velocity [m/s] (compression > 0)"
    assert fd.get_ylabel() == fv.get_ylabel() == "force [kN] (compression > 0)"
    loops, pts = sine_run.sine.loops, sine_run.sine.points
    comp = pts[pts["direction"] == "compression"].set_index("point")
    colours = set()
    for ax, col, scale in ((fd, "displacement_m", 1e3), (fv, "velocity_m_s", 1.0)):
        lines = [ln for ln in ax.lines if not ln.get_label().startswith("_")]
        assert len(lines) == 3
        for ln, (point, g) in zip(lines, loops.groupby("point", sort=True), strict=True):
            assert ln.get_label() == f"{comp.loc[point, 'velocity_m_s']:.3g} m/s"
            xy = np.asarray(ln.get_xydata(), dtype=float)
            np.testing.assert_allclose(xy[:, 0], g[col].to_numpy(dtype=float) * scale)
            np.testing.assert_allclose(xy[:, 1], g["force_N"].to_numpy(dtype=float) / 1e3)
            colours.add(mcolors.to_hex(ln.get_color()))
        assert {"compression", "rebound"} <= {t.get_text().split(" ")[0] for t in ax.texts}
    assert len(colours) == 3  # one colour per speed, the same in both rows


def test_a_figure_is_drawn_once_when_saved_and_keeps_its_layout(tmp_path, monkeypatch):
    """``save`` lays a figure out (tight_layout) and draws it into the file once: not a second
    time for the placeholder layout engine tight_layout leaves behind. A figure with a layout of
    its own (constrained) keeps it, and the file is the same PNG either way."""
    import matplotlib.figure
    import matplotlib.pyplot as plt

    drawn = []
    real = matplotlib.figure.Figure.draw
    monkeypatch.setattr(
        matplotlib.figure.Figure, "draw", lambda fig, r: drawn.append(fig) or real(fig, r)
    )

    def figure(**layout):
        fig, ax = _mpl.new_figure(**layout)
        ax.plot([0.0, 1.0], [0.0, 1500.0], label="compression")
        ax.set_xlabel("velocity [m/s]")
        ax.set_ylabel("force [N]")
        ax.legend()
        return fig

    fig = figure()
    _mpl.save(fig, tmp_path / "tight.png")
    assert drawn == [fig]
    # the layout tight_layout gives the same figure (in the house style, as save draws it),
    # and no layout engine left behind
    same = figure()
    with plt.rc_context(_mpl.STYLE):
        same.tight_layout()
        assert vars(fig.subplotpars) == vars(same.subplotpars)
        same.savefig(tmp_path / "reference.png")
    assert fig.subplotpars.top > plt.rcParams["figure.subplot.top"]  # laid out, not default
    assert fig.get_layout_engine() is None
    assert (tmp_path / "tight.png").read_bytes() == (tmp_path / "reference.png").read_bytes()
    drawn.clear()
    own = figure(layout="constrained")
    _mpl.save(own, tmp_path / "constrained.png")
    assert own.get_layout_engine() is not None and own in drawn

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

"""`rigctl compare` as a user reads it: runs keyed A, B, C with labels and a legend, headers that
fit a 120-column terminal, differences to the reference with their uncertainty, per-current
overlays, and a warning when the runs come from different rigs (or a file does not say).

The runs are hand-built MCAP files (``_synth``: a quadratic damper F = C·v·|v|, not the
reference model); run B's strut damps ``SCALE_B`` times as hard, so its F–V difference to A is
(SCALE_B - 1)·C·v·|v|, a formula of the generator, not of the code under test.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from tests.conftest import run_cli

from . import _synth as S
from ._html import assert_fits, chromium, measure_in_chromium, parse

#: run B's damping relative to run A's
SCALE_B = 1.05
VELOCITIES = [0.1, 0.3, 0.5]
RIG = {"name": "bench 1", "sha256": "a" * 64}
OTHER_RIG = {"name": "bench 2 (Aachen)", "sha256": "b" * 64}


def _meta(procedure: str, start: str, rig: dict[str, str] | None) -> dict[str, dict[str, str]]:
    base = {"daq_rate_Hz": f"{S.RATE_HZ:g}", "piston_area_m2": f"{S.AREA_M2:.9g}"}
    return {
        "procedure": {"name": procedure, "segments": str(2 * len(VELOCITIES))},
        "run": {"started_utc": start},
        "rig": {**base, **(rig or {})},
    }


def _scaled(samples: pd.DataFrame, scale: float) -> pd.DataFrame:
    """The same motion with the damping force times ``scale`` (strut pressure and load cell)."""
    x = samples["setpoint"].to_numpy()
    v = np.r_[0.0, np.diff(x)] * S.RATE_HZ  # the generator's exact velocity (x = cumsum(v)·dt)
    extra = (scale - 1.0) * S.damping(v)
    return samples.assign(
        p_strut=samples["p_strut"] + extra / S.AREA_M2, force=samples["force"] + extra
    )


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    d = tmp_path_factory.mktemp("compare")
    a_s, seg = S.make_run(VELOCITIES, stroke=0.04, seed=1)
    b_s, _ = S.make_run(VELOCITIES, stroke=0.04, seed=2)
    c_s, c_seg = S.make_run(VELOCITIES, stroke=0.04, seed=3, current=1.0)
    return {
        "d": d,
        "a": S.write_mcap(
            a_s,
            seg,
            d / "long-name-before-20261216.mcap",
            _meta("damping", "2026-12-16T10:00:00+00:00", RIG),
        ),
        "b": S.write_mcap(
            _scaled(b_s, SCALE_B),
            seg,
            d / "long-name-after-20261216.mcap",
            _meta("damping", "2026-12-16T11:30:05+00:00", RIG),
        ),
        "c": S.write_mcap(
            c_s, c_seg, d / "c.mcap", _meta("damping-1A", "2026-12-16T12:00:00+00:00", RIG)
        ),
        "other_rig": S.write_mcap(
            b_s, seg, d / "other.mcap", _meta("damping", "2026-12-17T09:00:00+00:00", OTHER_RIG)
        ),
        "rig_file_changed": S.write_mcap(
            b_s,
            seg,
            d / "changed.mcap",
            _meta("damping", "2026-12-17T10:00:00+00:00", {**RIG, "sha256": "c" * 64}),
        ),
        "no_rig": S.write_mcap(b_s, seg, d / "norig.mcap"),
    }


@pytest.fixture(scope="module")
def three(runs):
    """A, B, C compared once (shared by the tests that read its output)."""
    out = runs["d"] / "abc"
    res = run_cli("compare", runs["a"], runs["b"], runs["c"], "--out", out, columns=120)
    assert res.returncode == 0, res.stderr
    return res, out


def test_runs_get_keys_and_labels_from_procedure_and_start(three):
    res, out = three
    legend = pd.read_csv(out / "compare_runs.csv")
    assert list(legend["key"]) == ["A", "B", "C"]
    assert list(legend["label"]) == [
        "damping 2026-12-16 10:00:00 UTC",
        "damping 2026-12-16 11:30:05 UTC",
        "damping-1A 2026-12-16 12:00:00 UTC",
    ]
    assert set(legend["label_source"]) == {"procedure + start (file metadata)"}
    assert list(legend["reference"]) == [True, False, False]
    # the terminal shows the legend: key, label, file
    for key, label in zip(legend["key"], legend["label"], strict=True):
        assert re.search(rf"^{key}\s+{re.escape(label)}", res.stdout, re.M), res.stdout
    assert "long-name-before-20261216.mcap" in res.stdout
    # column names carry the key, never the file name
    fv = pd.read_csv(out / "compare_fv.csv")
    assert not [c for c in fv.columns if "long-name" in c]
    for col in ("force_N[A]", "force_u_N[A]", "n[A]", "diff_N[B]", "diff_u_N[B]", "diff_pct[C]"):
        assert col in fv.columns, fv.columns


def test_headers_are_whole_at_120_columns(three):
    res, _ = three
    lines = res.stdout.splitlines()
    assert all(len(line) <= 120 for line in lines), max(map(len, lines))
    head = next(i for i, line in enumerate(lines) if "direction" in line)
    header = lines[head]
    for text in ("I [A]", "v [mm/s]", "F A [N]", "F B [N]", "F C [N]", "ΔF B [N]", "ΔF C [N]"):
        assert text in header, header
    assert "±u(ΔF B)" in header  # the uncertainty of the difference, not of B's force
    assert "…" not in res.stdout
    # a difference beyond 3 of its uncertainty is marked, and the caption says what * means
    said = " ".join(res.stdout.split())
    assert "* beyond 3 of it" in said
    from rigctl.cli.analyze import MAX_SUMMARY_ROWS

    shown = pd.read_csv(three[1] / "compare_fv.csv").head(MAX_SUMMARY_ROWS)
    marked = sum(
        int((shown[f"diff_N[{k}]"].abs() > 3 * shown[f"diff_u_N[{k}]"]).sum()) for k in "BC"
    )
    body = "\n".join(line for line in lines[head + 1 :] if line.startswith("│"))
    assert body.count(" *") == marked, (marked, body)


def test_many_runs_leave_columns_to_the_csv_and_say_so(runs):
    files = [runs["a"], runs["b"], runs["c"], runs["b"], runs["a"]]
    out = runs["d"] / "five"
    res = run_cli("compare", *files, "--out", out, columns=120)
    assert res.returncode == 0, res.stderr
    assert all(len(line) <= 120 for line in res.stdout.splitlines())
    assert "…" not in res.stdout
    assert "left out to fit the terminal: all in compare_fv.csv" in " ".join(res.stdout.split())
    # one file given twice: the labels stay distinct
    legend = pd.read_csv(out / "compare_runs.csv")
    assert legend["label"].is_unique
    assert list(legend["key"]) == ["A", "B", "C", "D", "E"]


def test_differences_match_the_generators_damping_ratio(three):
    _, out = three
    fv = pd.read_csv(out / "compare_fv.csv")
    matched = fv[np.isfinite(fv["diff_N[B]"])]
    assert len(matched) == 2 * len(VELOCITIES)
    v = matched["velocity_m_s"].to_numpy()
    truth = (SCALE_B - 1.0) * S.damping(v)
    u = matched["diff_u_N[B]"].to_numpy()
    assert np.all(u > 0) and np.all(np.isfinite(u))
    # samples used: some, and no more than the generator's constant-velocity phase holds
    cruise = (0.04 - v**2 / S.ACCEL) / np.abs(v) * S.RATE_HZ
    for key in "AB":
        assert np.all((matched[f"n[{key}]"] > 0.3 * cruise) & (matched[f"n[{key}]"] <= cruise + 1))
    # within the stated uncertainty, plus what the runs' slightly different velocities give
    # (dF/dv = 2 C |v| times 0.1 % of v)
    slack = 2 * S.C_DAMP * np.abs(v) * 1e-3 * np.abs(v)
    assert np.all(np.abs(matched["diff_N[B]"] - truth) <= 4 * u + slack), (
        matched["diff_N[B]"] - truth
    ).to_list()
    pct = matched["diff_pct[B]"].to_numpy()
    # + in both directions: B's force is larger in magnitude
    f_a = np.abs(matched["force_N[A]"].to_numpy())
    assert np.all(np.abs(pct - 100 * (SCALE_B - 1.0)) <= 100 * (4 * u + slack) / f_a), pct
    # C ran at another current: nothing of A matches it, and its points are listed, not dropped
    assert fv["diff_N[C]"].isna().all()
    assert (np.isfinite(fv["force_N[C]"])).sum() == 2 * len(VELOCITIES)
    # friction and spring are the same strut in A and B: their differences are zero within u
    fr = pd.read_csv(out / "compare_friction.csv")
    assert np.all(np.abs(fr["diff[B]"]) <= 4 * fr["diff_u[B]"] + 1.0), fr


def test_labels_given_with_label(runs):
    out = runs["d"] / "labelled"
    res = run_cli(
        "compare",
        runs["a"],
        runs["b"],
        "--label",
        "before",
        "--label",
        "after rework [$2_b]",
        "--out",
        out,
        columns=120,
    )
    assert res.returncode == 0, res.stderr
    legend = pd.read_csv(out / "compare_runs.csv")
    assert list(legend["label"]) == ["before", "after rework [$2_b]"]
    assert set(legend["label_source"]) == {"--label"}
    assert "after rework [$2_b]" in (out / "compare.html").read_text(encoding="utf-8")
    assert "after rework [$2_b]" in res.stdout  # the legend, not read as rich markup


@pytest.mark.parametrize(
    ("labels", "message"),
    [
        (["only one"], "given 1 time(s) for 2 runs"),
        (["same", "same"], "two runs with one label cannot be told apart"),
        (["ok", "  "], "a label must be printable text"),
        (["ok", "x" * 61], "a label must be printable text"),
    ],
)
def test_bad_labels_are_refused_before_any_work(runs, tmp_path, labels, message):
    args = [a for lab in labels for a in ("--label", lab)]
    res = run_cli("compare", runs["a"], runs["b"], *args, "--out", tmp_path / "o", columns=200)
    assert res.returncode == 2, res.stderr
    assert res.stderr.startswith("error:") and "--label" in res.stderr
    assert message in " ".join(res.stderr.split())
    assert "Traceback" not in res.stderr
    assert not (tmp_path / "o").exists()


def _warnings(res) -> list[str]:
    text = " ".join(res.stderr.split())
    return re.findall(r"warning: (.*?)(?= warning: | run [A-Z]+: |$)", text)


def test_runs_of_one_rig_give_no_rig_warning(three):
    res, out = three
    assert "rig" not in " ".join(_warnings(res))
    page = (out / "compare.html").read_text(encoding="utf-8")
    assert "All 3 runs record one rig: 'bench 1'" in page


def test_runs_of_different_rigs_are_warned_about(runs, tmp_path):
    # the rig warnings are said before any figure is drawn, and in the page either way: no
    # figures in these three (this module's figures: the overlay test below; their files and
    # page: tests/analysis/test_compare_no_figures.py)
    res = run_cli(
        "compare", runs["a"], runs["other_rig"], "--out", tmp_path / "o", "--no-figures",
        columns=200,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    (w,) = _warnings(res)
    assert w.startswith("the runs come from different rigs:"), w
    assert "A: 'bench 1' (sha256 aaaaaaaaaaaa…)" in w and "B: 'bench 2 (Aachen)'" in w
    page = (tmp_path / "o" / "compare.html").read_text(encoding="utf-8")
    assert "the runs come from different rigs" in page


def test_one_rig_name_with_another_rig_file_is_warned_about(runs, tmp_path):
    res = run_cli(
        "compare", runs["a"], runs["rig_file_changed"], "--out", tmp_path / "o", "--no-figures",
        columns=200,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    (w,) = _warnings(res)
    assert "different rig files of the rig" in w and "sha256 cccccccccccc…" in w, w


def test_a_file_that_does_not_say_its_rig_cannot_be_placed(runs, tmp_path):
    res = run_cli(
        "compare", runs["a"], runs["no_rig"], "--out", tmp_path / "o", "--no-figures",
        columns=200,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    (w,) = _warnings(res)
    assert w.startswith("cannot tell whether run B (norig.mcap) comes from the same rig"), w
    assert "records no rig name or rig file hash" in w
    # nor its procedure or start: its label is the file name, and the legend says why
    legend = pd.read_csv(tmp_path / "o" / "compare_runs.csv")
    assert legend["label"].iat[1] == "norig"
    assert legend["label_source"].iat[1] == (
        "file name (the file records no procedure name and start time)"
    )
    assert legend["rig_name"].iat[1] == "(not recorded)"


def _short(text: str) -> str:
    return (text if len(text) <= 48 else text[:47] + "…").replace("$", "\\$")


def test_overlay_has_one_colour_per_current_and_one_marker_per_run(runs, monkeypatch):
    """The figure as drawn: every line of the F–V overlay, its colour and its marker."""
    from rigctl.analysis import compare_runs, pipeline
    from rigctl.analysis.plots import analysis as plots

    analyses = [pipeline.analyze_run(runs[k], pipeline.AnalysisOptions(model=False)) for k in "abc"]
    infos = compare_runs.run_infos(analyses, [runs[k] for k in "abc"])
    drawn = {}
    monkeypatch.setattr(plots, "save", lambda fig, path: drawn.setdefault("fig", fig) and path)
    plots.compare_fv(analyses, infos, Path("unused.png"))
    fig = drawn["fig"]
    lines = [ln for ax in fig.axes for ln in ax.get_lines() if len(ln.get_xdata())]
    # 3 runs x 2 directions, each run at its one current
    assert len(lines) == 6
    styles = {(ln.get_marker(), tuple(np.round(ln.get_color(), 3))) for ln in lines}
    markers = {m for m, _ in styles}
    colours = {c for _, c in styles}
    assert len(markers) == 3  # A, B, C
    assert len(colours) == 2  # 0.6 A (A and B) and 1.0 A (C)
    assert all(ln.get_markerfacecolor() == "none" for ln in lines)  # hollow: none hides another
    from matplotlib.legend import Legend

    legends = {
        leg.get_title().get_text(): [t.get_text() for t in leg.get_texts()]
        for ax in fig.axes
        for leg in ax.get_children()
        if isinstance(leg, Legend)
    }
    assert legends["CVV current"] == ["0.60 A", "1.00 A"]
    assert legends["run"] == [_short(r.legend) for r in infos]
    import matplotlib.pyplot as plt

    plt.close(fig)


def test_compare_page_has_contents_and_boxed_tables(three):
    _, out = three
    page = parse(out / "compare.html")
    assert page.toc == [f"#{i}" for i in page.sections]
    assert {"runs", "fv", "blowoff", "friction", "spring", "run-A", "run-C"} <= set(page.sections)
    assert page.tables and all(t["in_scroll"] for t in page.tables)
    assert "A (reference)" in " ".join(page.sections["runs"].split())


@pytest.mark.skipif(chromium() is None, reason="no headless Chromium (Debian package chromium)")
def test_compare_page_fits_1280_px_in_chromium(three, tmp_path):
    _, out = three
    states = measure_in_chromium(out / "compare.html", tmp_path)
    assert_fits(states)

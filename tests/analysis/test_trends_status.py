"""`rigctl batch trends` judges only the values that are "ok", each by its own status.

A hand-made characteristics dataset of six runs' friction summaries, as `rigctl batch analyze`
writes them: five runs whose dynamic compression friction is ok (36 ± 1 N) and one run stopped
early whose value rests on one region ("too few: 1 region(s) < 3", 60.8 ± 0.11 N, the case of
a Ctrl-C'd smoke run). Every run's static friction is "not resolved" and has no value; the
row's joint ``status`` starts with that static status. The truth is the rule itself: the
not-ok value is shown with its own (dynamic) status and never enters the median, the spread or
the flags; the ok values keep their "ok" whatever the static status next to them says.
"""

from __future__ import annotations

import html

import numpy as np
import pandas as pd
import pytest
from matplotlib.figure import Figure

from rigctl.analysis.trends import trends, write_trends
from tests.conftest import run_cli

T0 = pd.Timestamp("2026-12-01T08:00Z")
OK_N = (35.0, 36.0, 37.0, 36.5, 35.5)
SHORT_N, SHORT_U = 60.8246315, 0.109573058
STATIC = "not resolved: all 1 of them start faster than 1 m/s²"
TOO_FEW = "too few: 1 region(s) < 3"


def _dataset() -> pd.DataFrame:
    rows = []
    for i, value in enumerate((*OK_N, SHORT_N)):
        short = value == SHORT_N
        dynamic_status = TOO_FEW if short else "ok"
        rows.append(
            {"run_id": f"run{i}", "file": f"run{i}.mcap", "rig": "bench", "procedure": "smoke",
             "started_utc": T0 + pd.Timedelta(hours=i), "characteristic": "friction_summary",
             "direction": "compression", "static_N": np.nan, "static_se_N": np.nan,
             "static_n_breakaways": 0, "static_status": STATIC, "dynamic_N": value,
             "dynamic_se_N": SHORT_U if short else 1.0, "dynamic_n_regions": 1 if short else 4,
             "dynamic_status": dynamic_status,
             "status": f"static: {STATIC}" + (f"; dynamic: {TOO_FEW}" if short else "")}
        )  # fmt: skip
    return pd.DataFrame(rows)


def test_a_value_that_is_not_ok_is_shown_with_its_own_status_and_not_judged():
    pts, series = trends(_dataset())
    dyn = pts[pts["series"] == "dynamic friction: compression"].set_index("run_id")
    assert len(dyn) == 6
    # each row's status is the status of its value, not the static one beside it
    assert (dyn.loc[[f"run{i}" for i in range(5)], "run_status"] == "ok").all()
    assert dyn.loc["run5", "run_status"] == TOO_FEW
    assert list(dyn["ok"]) == [True] * 5 + [False]
    # the short run is far outside the others (|z| about 24 were it judged), yet never flagged
    assert np.isnan(dyn.loc["run5", "z"]) and not dyn.loc["run5", "flagged"]
    assert not dyn["flagged"].any()
    row = series[series["series"] == "dynamic friction: compression"].iloc[0]
    assert row["median"] == pytest.approx(np.median(OK_N))
    assert row["n_runs"] == 5 and row["n_not_ok"] == 1
    assert "1 value(s) not ok left out" in row["judgement"]


def test_the_page_and_the_figure_mark_the_value_not_ok(tmp_path, monkeypatch):
    legends: list[str] = []
    savefig = Figure.savefig

    def record(fig, path, *args, **kwargs):
        for ax in fig.axes:
            _, labels = ax.get_legend_handles_labels()
            legends.extend(labels)
        savefig(fig, path, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", record)
    files = write_trends(_dataset(), tmp_path)
    assert "not ok (not judged)" in legends
    page = files["html"].read_text()
    assert "1 value(s) not ok" in page and html.escape(TOO_FEW) in page
    points = pd.read_csv(files["trends"])
    assert points.loc[points["run_id"] == "run5", "run_status"].tolist() == [TOO_FEW]


def test_the_command_says_how_many_values_were_left_out(tmp_path):
    (tmp_path / "characteristics").mkdir()
    _dataset().to_parquet(tmp_path / "characteristics" / "part-0.parquet")
    r = run_cli("batch", "trends", tmp_path, "--out", tmp_path / "t")
    assert r.returncode == 0, r.stderr
    text = " ".join(r.stdout.split())
    assert "1 value(s) not ok (status in trends.csv) shown but left out" in text
    assert "outside the spread" not in text

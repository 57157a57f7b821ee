"""`rigctl batch trends` figures: the figure title (suptitle) stays clear of every panel, its
title and tick labels included, for a group of one row and one of many rows (20 series of the
force at reference velocity: 2 velocities x 2 directions x 5 currents)."""

from __future__ import annotations

import os

import pandas as pd
import pytest
from matplotlib.figure import Figure

from tests.conftest import run_cli

T0 = pd.Timestamp("2026-12-01T08:00Z")
CURRENTS_A = (0.0, 0.3, 0.6, 0.9, 1.2)


def _dataset(folder, runs: int) -> None:
    """A characteristics dataset as `rigctl batch analyze` writes it, by hand: friction (two
    series, one row of panels) and F-V headline forces (20 series, seven rows)."""
    rows = []
    for i in range(runs):
        run = {
            "run_id": f"run{i}",
            "rig": "bench",
            "procedure": "p",
            "file": f"run{i}.mcap",
            "started_utc": T0 + pd.Timedelta(hours=i),
        }
        for d in ("compression", "rebound"):
            rows.append(
                {**run, "characteristic": "friction_summary", "direction": d,
                 "static_N": 100.0 + i, "static_se_N": 2.0, "static_n_breakaways": 4}
            )  # fmt: skip
            for c in CURRENTS_A:
                for v in (0.05, 0.5):
                    rows.append(
                        {**run, "characteristic": "headline_fv", "direction": d,
                         "reference_velocity_m_s": v, "cvv_current_A": c, "accumulators": "1+2",
                         "force_N": 1000.0 + 100 * c + i, "force_u_N": 5.0, "n_samples": 100}
                    )  # fmt: skip
    (folder / "characteristics").mkdir(parents=True)
    pd.DataFrame(rows).to_parquet(folder / "characteristics" / "part-0.parquet")


@pytest.mark.skipif(
    os.environ.get("RIGCTL_TEST_CLI") == "process",
    reason="reads the figures' geometry in this interpreter, as the command draws them",
)
def test_the_figure_title_does_not_overlap_any_panel(tmp_path, monkeypatch):
    _dataset(tmp_path, runs=3)
    drawn: dict[str, tuple] = {}
    savefig = Figure.savefig

    def record(fig, path, *args, **kwargs):
        savefig(fig, path, *args, **kwargs)  # draws the figure with its layout
        renderer = fig.canvas.get_renderer()
        title = fig.get_suptitle() and fig._suptitle.get_window_extent(renderer)
        panels = [ax.get_tightbbox(renderer) for ax in fig.axes if ax.get_visible()]
        drawn[os.path.basename(str(path))] = (title, panels)

    monkeypatch.setattr(Figure, "savefig", record)
    res = run_cli("batch", "trends", tmp_path)
    assert res.returncode == 0, res.stderr
    assert set(drawn) == {"bench-static-friction.png", "bench-force-at-reference-velocity.png"}
    assert len(drawn["bench-force-at-reference-velocity.png"][1]) == 20
    for name, (title, panels) in drawn.items():
        assert title, name
        for k, panel in enumerate(panels):
            # the panel's box with its title, labels and ticks, not only its plotting area
            assert not title.overlaps(panel), (name, k, title, panel)
            assert title.y0 >= panel.y1, (name, k)

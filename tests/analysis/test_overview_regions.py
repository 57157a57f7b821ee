"""The overview figure shades every constant-velocity region, not only the first 500.

A hand-built run of 600 strokes (``_synth``: 300 cycles at 0.2 and 0.3 m/s), analysed by
`rigctl analyze` as a user runs it: the SVG overview holds one shaded span per region in
regions.csv, compression and rebound one collection each, and the generator's 600 strokes
are 600 regions.
"""

from __future__ import annotations

import re

import pandas as pd

from tests.conftest import run_cli

from . import _synth as S

N_CYCLES = 300


def _collections(svg: str) -> list[int]:
    """The number of paths of each PolyCollection group of an SVG written by matplotlib."""
    counts = []
    for m in re.finditer(r'<g id="PolyCollection_\d+">(.*?)</g>', svg, re.S):
        counts.append(m.group(1).count("<path"))
    return counts


def test_every_region_is_shaded(tmp_path):
    samples, segments = S.make_run([0.2, 0.3] * (N_CYCLES // 2), stroke=0.02, dwell=0.05)
    run = S.write_mcap(samples, segments, tmp_path / "many.mcap")
    out = tmp_path / "a"
    res = run_cli("analyze", run, "--no-model", "--format", "svg", "--out", out)
    assert res.returncode == 0, res.stderr
    regions = pd.read_csv(out / "regions.csv")
    assert len(regions) == 2 * N_CYCLES
    counts = _collections((out / "overview.svg").read_text())
    assert len(counts) == 2  # one collection per direction
    assert sum(counts) == len(regions)
    assert sorted(counts) == sorted(regions["direction"].value_counts())

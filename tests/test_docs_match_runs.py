"""What the docs say a procedure does is what it does: the sample smoke run's row of
sample_runs/README.md names every stroke speed the run holds, and the comment over each
sweep step of procedures/smoke.toml counts its velocities and repeats as the step does."""

from __future__ import annotations

import re
import tomllib

from rigctl.recording import load_run
from tests.conftest import ROOT

SMOKE_RUN = ROOT / "sample_runs" / "20261216T190022Z-smoke.mcap"
SMOKE = ROOT / "procedures" / "smoke.toml"
#: how the comments count
WORDS = {1: "one", 2: "two", 3: "three", 4: "four", 5: "five"}


def test_the_smoke_runs_row_names_every_stroke_speed():
    row = next(
        line
        for line in (ROOT / "sample_runs" / "README.md").read_text().splitlines()
        if line.startswith(f"| `{SMOKE_RUN.name}`")
    )
    seg = load_run(SMOKE_RUN).segments
    strokes = seg[seg["kind"].isin(["stroke", "cycle"])]
    speeds = {round(abs(v) * 1e3) for v in strokes["velocity_m_s"]}
    named = {int(n) for n in re.findall(r"(\d+)(?=(?:,| and)[^|]*?mm/s| mm/s)", row)}
    assert speeds == named, (speeds, named, row)


def test_the_sweep_comment_counts_as_the_step_does():
    text = SMOKE.read_text()
    steps = tomllib.loads(text)["step"]
    blocks = text.split("[[step]]")[:-1]  # the text before each step: its comment is last
    for step, before in zip(steps, blocks, strict=True):
        if step["kind"] != "sweep":
            continue
        lines = before.rstrip().splitlines()
        k = len(lines)
        while k and lines[k - 1].startswith("#"):  # the comment right above the step
            k -= 1
        comment = " ".join(line.lstrip("# ") for line in lines[k:])
        n, repeat = len(step["velocity_mm_s"]), step.get("repeat", 1)
        assert f"{WORDS[n]} velocities" in comment, comment
        assert f"each {WORDS[repeat]} compression and {WORDS[repeat]} rebound" in comment

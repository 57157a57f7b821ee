"""The shortcuts that make long runs faster and leaner give what the plain computation gives."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from rigctl.analysis.conditioning import _bandwidth, condition_channels
from rigctl.analysis.fv import _median
from rigctl.analysis.model_comparison import segment_kind_of_samples
from rigctl.analysis.pipeline import analyze_run, analyze_samples
from rigctl.recording import load_run

SAMPLE_RUNS = Path(__file__).resolve().parents[2] / "sample_runs"


def _sg_derivative(window: int, polyorder: int, dt: float) -> np.ndarray:
    """Savitzky–Golay first-derivative coefficients from their definition: the slope at the
    centre of the least-squares polynomial through the window (Schafer 2011, eq. 3)."""
    half = window // 2
    k = np.arange(-half, half + 1, dtype=float)
    vander = np.vander(k, polyorder + 1, increasing=True)  # columns 1, k, k^2, ...
    pinv = np.linalg.pinv(vander)
    return pinv[1] / dt  # the k^1 coefficient of the fit, per second


@pytest.mark.parametrize(
    ("window", "rate_hz", "f_max"),
    [(25, 2000.0, 400.0), (41, 2000.0, None), (81, 2000.0, 400.0), (13, 1000.0, None)],
)
def test_bandwidth_is_the_first_grid_frequency_below_minus_3_db(window, rate_hz, f_max):
    dt = 1.0 / rate_hz
    h = _sg_derivative(window, 2, dt)
    half = window // 2
    k = np.arange(-half, half + 1)
    top = rate_hz / 2 if f_max is None else min(f_max, rate_hz / 2)
    f = np.linspace(top / 2000.0, top, 2000)
    # the DTFT of the coefficients against the ideal differentiator's gain 2πf
    gain = np.abs(
        np.cos(2 * np.pi * np.outer(f, k) * dt) @ h
        + 1j * (np.sin(2 * np.pi * np.outer(f, k) * dt) @ h)
    ) / (2 * np.pi * f)
    first = f[np.argmax(gain < 1 / math.sqrt(2))]
    assert _bandwidth(window, 2, rate_hz, f_max) == pytest.approx(first, abs=top / 2000.0)


def test_median_is_numpys_for_odd_even_and_nan():
    rng = np.random.default_rng(5)
    for n in [1, 2, 3, 4, 5, 10, 11, 999, 1000]:
        for _ in range(20):
            a = np.round(rng.normal(size=n), 1)  # repeated values too
            assert _median(a) == np.median(a)
            a[rng.integers(0, n)] = np.nan
            assert math.isnan(_median(a))


def test_segment_kind_codes_later_segment_wins():
    t = np.arange(10.0)
    segments = pd.DataFrame(
        {"t_start_s": [0.0, 2.0, 5.0], "t_end_s": [6.0, 3.0, np.nan], "kind": ["a", "b", "a"]}
    )
    codes, names = segment_kind_of_samples(t, segments)
    kinds = [names[c] for c in codes]
    # 0-6 a, then 2-3 b over it, then 5 to the last sample a again (no end marker)
    assert kinds == ["a", "a", "b", "b", "a", "a", "a", "a", "a", "a"]
    codes, names = segment_kind_of_samples(t, pd.DataFrame())
    assert names == [""] and not codes.any()


def test_unchanged_channels_are_not_copied():
    run = load_run(SAMPLE_RUNS / "20261216T190120Z-damping-short.mcap")
    out, _ = condition_channels(run.samples, 1000.0, filters={}, ranges={})
    for name in ("force", "displacement", "p_strut"):
        assert np.shares_memory(out[name].to_numpy(), run.samples[name].to_numpy())
    lo, hi = np.nanmin(run.samples["force"]), np.nanmax(run.samples["force"])
    out, _ = condition_channels(run.samples, 1000.0, filters={}, ranges={"force": (lo, hi)})
    assert not np.shares_memory(out["force"].to_numpy(), run.samples["force"].to_numpy())
    assert np.isnan(out["force"].to_numpy()).sum() >= 2  # both range ends read as clipped


BLOCK_RUNS = [
    "20261216T190022Z-smoke.mcap",
    "20261216T190053Z-spring-short.mcap",
    "20261216T190120Z-damping-short.mcap",
    "20261216T190151Z-damping-short.mcap",  # 77 gaps
]


@pytest.fixture(scope="module")
def whole_analyses():
    return {name: analyze_run(SAMPLE_RUNS / name) for name in BLOCK_RUNS}


def test_analyze_run_equals_analyze_samples_of_the_loaded_tables(whole_analyses):
    name = "20261216T190151Z-damping-short.mcap"
    path = SAMPLE_RUNS / name
    run = load_run(path)
    whole = analyze_samples(
        run.samples,
        run.segments,
        run.metadata,
        events=run.events,
        commands=run.commands,
        gaps=run.gaps,
        reader_warnings=list(run.warnings),
        path=path,
        conditions=run.conditions,
    )
    handed_over = whole_analyses[name]  # analyze_run(path), made once for the module
    pd.testing.assert_frame_equal(handed_over.samples, whole.samples, check_exact=True)
    for name, table in whole.tables().items():
        pd.testing.assert_frame_equal(handed_over.tables()[name], table, check_exact=True)
    assert len(run.samples) == len(whole.samples)  # the caller's table is left as it was


# --- a run in blocks gives the whole run's numbers ----------------------------------------------


def _blocks(path: Path, consts, bandwidth_hz: float, cuts_s):
    from rigctl.analysis.pipeline import block_overlap_s
    from rigctl.recording import iter_samples

    overlap = block_overlap_s(consts, bandwidth_hz)
    return lambda: iter_samples(
        path, columns=["displacement", "seq"], cuts_s=cuts_s, overlap_s=overlap
    )


@pytest.mark.parametrize(
    "name", ["20261216T190120Z-damping-short.mcap", "20261216T190151Z-damping-short.mcap"]
)
def test_the_noise_of_a_run_in_blocks_is_that_of_the_whole_run(whole_analyses, name):
    """Blocks cut at every segment start (the second run has gaps: 77 of them)."""
    from rigctl.analysis.pipeline import AnalysisOptions, streamed_noise

    path = SAMPLE_RUNS / name
    whole = whole_analyses[name]  # analyze_run(path), made once for the module
    starts = list(load_run(path).segments["t_start_s"])
    bw = AnalysisOptions().bandwidth_hz
    blocks = _blocks(path, whole.constants, bw, starts)
    assert len(list(blocks())) == len(starts) + 1  # the first block is before the first start
    noise = streamed_noise(blocks, whole.constants, bw)
    assert noise == (whole.kinematics.noise_std_m_s, whole.kinematics.displacement_noise_m)


def test_the_noise_of_a_long_run_in_blocks_is_that_of_the_whole_run(tmp_path):
    """More residuals than the estimate takes whole: the whole run takes every k-th, and so
    must the blocks (k from their number, known only after a first pass)."""
    from rigctl.analysis.conditioning import condition_channels, kinematics
    from rigctl.analysis.constants import resolve_constants
    from rigctl.analysis.pipeline import _NOISE_WHOLE, AnalysisOptions, streamed_noise
    from rigctl.recording import RunWriter
    from rigctl.recording.schema import empty_samples

    rate = 2000.0
    n = 460_000  # 230 s: more than _NOISE_WHOLE residuals
    assert n > _NOISE_WHOLE
    rng = np.random.default_rng(3)
    path = tmp_path / "long.mcap"
    with RunWriter(path) as writer:
        writer.add_metadata("rig", {"daq_rate_Hz": "2000", "piston_area_m2": "0.0008"})
        for start in range(0, n, 10_000):
            b = empty_samples(10_000)
            seq = np.arange(start, start + 10_000)
            t = seq / rate
            b["seq"] = seq
            b["daq_time_ns"] = seq * 500_000
            b["displacement"] = 0.04 * np.sin(2 * np.pi * 0.2 * t) + rng.normal(0, 1e-5, t.size)
            if start == 200_000:
                b = b[b["seq"] % 5000 != 17]  # a few samples lost: blocks break there
            writer.write_samples(b, b["daq_time_ns"] + 1_000_000)
    run = load_run(path)
    consts = resolve_constants(run.metadata, run.samples["daq_time_ns"].to_numpy(), model=False)
    conditioned, _ = condition_channels(
        run.samples,
        consts.rate_hz,
        filters={k: (c.cutoff_hz, c.order) for k, c in consts.filters.items()},
        ranges=consts.ranges,
    )
    bw = AnalysisOptions().bandwidth_hz
    whole = kinematics(conditioned, consts.rate_hz, bw)
    # cuts an odd number of samples apart: the k-th residuals of a block do not start at its first
    blocks = _blocks(path, consts, bw, list(np.arange(7.0, 230.0, 13.0) + 0.0005))
    noise = streamed_noise(blocks, consts, bw)
    assert noise == (whole.noise_std_m_s, whole.displacement_noise_m)
    assert noise[1] == pytest.approx(1e-5, rel=0.3)  # the generator's noise, roughly


@pytest.mark.parametrize(("block_s", "model_piece"), [(0.5, None), (5.0, None), (5.0, 1000)])
@pytest.mark.parametrize("name", BLOCK_RUNS)
def test_a_run_in_blocks_has_the_regions_fv_points_and_blowoff_of_the_whole_run(
    whole_analyses, name, block_s, model_piece, monkeypatch
):
    """Recorded runs cut into blocks at segment starts: every row of the regions, F–V,
    blow-off, friction, loops and model comparison tables equals the whole-run analysis' (as
    ``rigctl analyze`` computes it), and so are the samples the figures draw; ``model_piece``:
    the model driven over a block in pieces of that many samples."""
    from rigctl.analysis import pipeline
    from rigctl.analysis.pipeline import characterise_in_blocks

    if model_piece is not None:
        monkeypatch.setattr(pipeline, "MODEL_PIECE_SAMPLES", model_piece)
        # the figures draw every 13th sample or so: not from each block's first
        monkeypatch.setattr(pipeline, "DRAWN_POINTS", 997)
    whole = whole_analyses[name]
    blocks = characterise_in_blocks(SAMPLE_RUNS / name, block_s=block_s)
    assert len(blocks.blocks) >= 3  # really in blocks
    # one block and its overlaps held at a time
    t_end = float(whole.samples["time_s"].iat[-1])
    longest = max(min(end, t_end) - start for start, end in blocks.blocks)
    held = whole.rate_hz * (longest + 2 * blocks.overlap_s)
    assert blocks.largest_block_samples <= held + 2 < len(whole.samples)
    assert len(whole.regions) and len(whole.fv)
    pd.testing.assert_frame_equal(blocks.regions, whole.regions, check_exact=True)
    pd.testing.assert_frame_equal(blocks.fv, whole.fv, check_exact=True)
    pd.testing.assert_frame_equal(blocks.blowoff, whole.blowoff, check_exact=True)
    pd.testing.assert_frame_equal(blocks.gaps, whole.gaps, check_exact=True)
    pd.testing.assert_frame_equal(blocks.friction, whole.friction, check_exact=True)
    pd.testing.assert_frame_equal(blocks.loops, whole.loops, check_exact=True)
    pd.testing.assert_frame_equal(blocks.friction_summary, whole.friction_summary, check_exact=True)
    pd.testing.assert_frame_equal(blocks.spring, whole.spring, check_exact=True)
    assert blocks.data_findings == whole.findings[: len(blocks.data_findings)]
    assert blocks.all_findings == whole.findings
    assert whole.comparison is not None and blocks.comparison is not None
    pd.testing.assert_frame_equal(blocks.comparison, whole.comparison, check_exact=True)
    drawn, whole_drawn = blocks.drawn, whole.traces()
    assert whole_drawn.residual is not None and drawn.residual is not None
    for name_ in ("time_s", "displacement", "residual"):
        np.testing.assert_array_equal(getattr(drawn, name_), getattr(whole_drawn, name_))
    # the last half window of a contiguous stretch (before a gap, at the end) is the edge
    # fit, a matrix product over every stretch of the samples at hand: its rounding depends on
    # how many there are (conditioning.smooth_derivative: "to rounding")
    np.testing.assert_allclose(drawn.velocity, whole_drawn.velocity, rtol=1e-12, atol=1e-15)
    bridged = [f for f in whole.findings if f.topic == "model" and "bridged" in f.message]
    assert [f for f in blocks.findings if f.topic == "model"] == bridged
    assert (blocks.noise_std_m_s, blocks.displacement_noise_m) == (
        whole.kinematics.noise_std_m_s,
        whole.kinematics.displacement_noise_m,
    )
    timed = [f for f in whole.findings if f.topic in ("regions", "loops") and f.t_s is not None]
    assert [f for f in blocks.findings if f.t_s is not None] == timed


BLOCK_TABLES = ("regions", "fv", "blowoff", "friction", "friction_summary", "loops", "spring")


@pytest.mark.parametrize(
    ("name", "model"),
    [
        ("20261216T190220Z-smoke.mcap", True),  # aborted at a force limit 6 s in
        ("20261216T190120Z-damping-short.mcap", False),
    ],
)
def test_an_aborted_run_and_one_without_the_model_in_blocks_are_the_whole_run(name, model):
    from rigctl.analysis.pipeline import AnalysisOptions, characterise_in_blocks

    options = AnalysisOptions(model=model)
    whole = analyze_run(SAMPLE_RUNS / name, options)
    blocks = characterise_in_blocks(SAMPLE_RUNS / name, options, block_s=0.5)
    assert len(blocks.blocks) >= 3
    for table in BLOCK_TABLES:
        pd.testing.assert_frame_equal(
            getattr(blocks, table), getattr(whole, table), check_exact=True, obj=table
        )
    assert blocks.all_findings == whole.findings
    if model:
        assert whole.comparison is not None and blocks.comparison is not None
        pd.testing.assert_frame_equal(blocks.comparison, whole.comparison, check_exact=True)
    else:
        assert whole.comparison is None and blocks.comparison is None
        assert blocks.drawn.residual is None


def test_a_run_that_cannot_be_cut_is_refused_with_the_reason(tmp_path):
    from rigctl.analysis.pipeline import characterise_in_blocks
    from rigctl.errors import AnalysisError
    from rigctl.recording import RunWriter
    from rigctl.recording.schema import empty_samples

    def write(path: Path, rig: dict[str, str], segments: bool) -> Path:
        with RunWriter(path) as writer:
            writer.add_metadata("rig", rig)
            b = empty_samples(2000)
            b["seq"] = np.arange(2000)
            b["daq_time_ns"] = np.arange(2000) * 1_000_000
            b["displacement"] = 0.0
            if segments:
                writer.write_segment({"daq_time_ns": 0, "index": 0, "phase": "start"})
            writer.write_samples(b, b["daq_time_ns"])
        return path

    area = {"piston_area_m2": "0.0008"}
    no_rate = write(tmp_path / "no-rate.mcap", area, True)
    with pytest.raises(AnalysisError, match="DAQ rate recorded") as info:
        characterise_in_blocks(no_rate)
    assert info.value.field == "daq_rate_Hz"
    no_segments = write(tmp_path / "no-segments.mcap", {**area, "daq_rate_Hz": "1000"}, False)
    with pytest.raises(AnalysisError, match="segment markers"):
        characterise_in_blocks(no_segments)
    with pytest.raises(AnalysisError, match="block length") as info:
        characterise_in_blocks(SAMPLE_RUNS / BLOCK_RUNS[0], block_s=0.0)
    assert info.value.field == "block_s"


def _strokes(path: Path, flagged_s: float | None) -> Path:
    """Constant-velocity strokes at 1 kHz, one segment each: ±0.1 m/s for 0.6 s, force
    proportional to velocity, optionally one sample flagged at a limit at ``flagged_s``."""
    from rigctl.recording import RunWriter
    from rigctl.recording.schema import FLAG_LIMIT, empty_samples

    rate, stroke_s, area = 1000, 0.6, 8e-4
    rng = np.random.default_rng(11)
    n_stroke = round(stroke_s * rate)
    x = 0.0
    with RunWriter(path) as writer:
        writer.add_metadata("rig", {"daq_rate_Hz": str(rate), "piston_area_m2": repr(area)})
        for k in range(12):
            v = 0.1 * (-1) ** k
            i = np.arange(k * n_stroke, (k + 1) * n_stroke)
            b = empty_samples(i.size)
            b["seq"] = i
            b["daq_time_ns"] = i * 1_000_000
            noise = rng.normal(0, 2e-6, i.size)
            b["displacement"] = x + v * np.arange(1, i.size + 1) / rate + noise
            x += v * i.size / rate
            force = 1500.0 * v / 0.1 + rng.normal(0, 5.0, i.size)
            b["force"] = force
            b["p_strut"] = force / area
            b["cvv_current"] = 0.6
            if flagged_s is not None:
                b["flags"][b["daq_time_ns"] == round(flagged_s * 1e9)] = FLAG_LIMIT
            record = {"index": k, "kind": "stroke", "velocity_m_s": v, "cvv_current_A": 0.6}
            t = int(b["daq_time_ns"][0])
            writer.write_segment({**record, "phase": "start", "daq_time_ns": t})
            writer.write_samples(b, b["daq_time_ns"])
            writer.write_segment({**record, "phase": "end", "daq_time_ns": t + i.size * 1_000_000})
    return path


def test_a_limit_flag_in_one_block_ends_the_measurements_of_every_later_block(tmp_path):
    """One sample flagged at a limit ends control for the rest of the run: the later blocks,
    which do not hold that sample, give no region either."""
    from rigctl.analysis.pipeline import AnalysisOptions, characterise_in_blocks

    options = AnalysisOptions(model=False)
    plain = analyze_run(_strokes(tmp_path / "plain.mcap", None), options)
    assert len(plain.regions) == 12  # one per stroke
    path = _strokes(tmp_path / "flagged.mcap", 2.5)
    whole = analyze_run(path, options)
    assert whole.regions["t_end_s"].max() < 2.5 < plain.regions["t_end_s"].max()
    blocks = characterise_in_blocks(path, options, block_s=1.0)
    assert len(blocks.blocks) >= 4 and blocks.blocks[0][1] < 2.5 < blocks.blocks[-1][0]
    pd.testing.assert_frame_equal(blocks.regions, whole.regions, check_exact=True)
    pd.testing.assert_frame_equal(blocks.fv, whole.fv, check_exact=True)

"""What a run read in blocks says of its data (``characterise_in_blocks``' ``data_findings``)
is what the whole run's analysis says first: gaps, dropouts, lost and partly missing
channels, clipped readings, the filter alignment."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rigctl.analysis.pipeline import AnalysisOptions, analyze_run, characterise_in_blocks

RATE_HZ = 1000
AREA_M2 = 8e-4
FORCE_RANGE_N = (-5000.0, 5000.0)
#: the sensors fitted (rig record), each with a 400 Hz 2nd-order low-pass (calibration)
FILTERED = ("displacement", "force", "p_strut", "p_acc1_oil", "p_acc2_gas")


def _faulty_strokes(path: Path) -> Path:
    """±0.1 m/s strokes at 1 kHz, one segment each, with what a bench gets wrong: the force
    at its sensor's range end in one stroke (clipped), p_acc1_oil NaN in two strokes,
    p_acc2_gas never recorded (NaN throughout), samples flagged dropout, and 30 samples lost
    (a gap in the sequence)."""
    from rigctl.recording import RunWriter
    from rigctl.recording.schema import FLAG_DROPOUT, empty_samples

    rng = np.random.default_rng(4)
    n_stroke = 600
    x = 0.0
    lo, hi = FORCE_RANGE_N
    with RunWriter(path) as writer:
        writer.add_metadata(
            "rig",
            {
                "daq_rate_Hz": str(RATE_HZ),
                "piston_area_m2": repr(AREA_M2),
                "sensors_present": ",".join(FILTERED),
            },
        )
        writer.add_metadata(
            "calibration",
            {
                "force.range_min": repr(lo),
                "force.range_max": repr(hi),
                **{f"{name}.filter_Hz": "400" for name in FILTERED},
                **{f"{name}.filter_order": "2" for name in FILTERED},
            },
        )
        for k in range(12):
            v = 0.1 * (-1) ** k
            i = np.arange(k * n_stroke, (k + 1) * n_stroke)
            if k == 11:
                i = np.delete(i, np.s_[300:330])  # lost on the way
            b = empty_samples(i.size)
            b["seq"] = i
            b["daq_time_ns"] = i * (1_000_000_000 // RATE_HZ)
            b["displacement"] = x + v * (i - k * n_stroke + 1) / RATE_HZ
            x += v * n_stroke / RATE_HZ
            force = 1500.0 * v / 0.1 + rng.normal(0, 5.0, i.size)
            if k == 3:
                force[100:140] = hi  # at the end of its range
            b["force"] = force
            b["p_strut"] = force / AREA_M2
            b["p_acc1_oil"] = 6.5e6 + rng.normal(0, 1e3, i.size)
            if k in (5, 9):
                b["p_acc1_oil"][::7] = np.nan
            b["cvv_current"] = 0.6
            if k == 10:
                b["flags"][200:260] = FLAG_DROPOUT
            record = {"index": k, "kind": "stroke", "velocity_m_s": v, "cvv_current_A": 0.6}
            t = int(b["daq_time_ns"][0])
            writer.write_segment({**record, "phase": "start", "daq_time_ns": t})
            writer.write_samples(b, b["daq_time_ns"])
            writer.write_segment(
                {**record, "phase": "end", "daq_time_ns": int(b["daq_time_ns"][-1]) + 1_000_000}
            )
    return path


def test_a_faulty_run_in_blocks_says_what_the_whole_run_says_of_its_data(tmp_path):
    path = _faulty_strokes(tmp_path / "faulty.mcap")
    options = AnalysisOptions(model=False)
    whole = analyze_run(path, options)
    blocks = characterise_in_blocks(path, options, block_s=1.0)
    assert len(blocks.blocks) >= 4
    said = blocks.data_findings
    assert said == whole.findings[: len(said)]
    assert blocks.all_findings == whole.findings
    text = "\n".join(f.message for f in said)
    # each fault is said, with its count (the generator's)
    assert "1 gap(s) in the sample sequence, 30 samples lost" in text
    assert "60 samples flagged sensor dropout" in text
    assert "force: 40 readings at the high end of the sensor's range" in text
    assert f"p_acc1_oil: {2 * -(-600 // 7)} samples NaN" in text
    assert "p_acc2_gas: missing for the whole run (NaN)" in text
    assert "p_acc2_oil: no sensor fitted (the run's calibration record says so" in text
    assert "channels advanced by their filter's group delay: displacement" in text


def test_a_run_without_a_displacement_is_refused_in_blocks_as_whole(tmp_path):
    """Every displacement NaN: both reads refuse it with the same error (nothing written)."""
    from rigctl.recording import RunWriter
    from rigctl.recording.schema import empty_samples
    from tests.conftest import run_cli

    path = tmp_path / "no-x.mcap"
    with RunWriter(path) as writer:
        writer.add_metadata("rig", {"daq_rate_Hz": str(RATE_HZ), "piston_area_m2": "8e-4"})
        for k in range(4):
            i = np.arange(k * 600, (k + 1) * 600)
            b = empty_samples(i.size)
            b["seq"] = i
            b["daq_time_ns"] = i * 1_000_000
            b["displacement"] = np.nan
            b["force"] = 1.0
            b["cvv_current"] = 0.6
            record = {"index": k, "kind": "stroke", "velocity_m_s": 0.1, "cvv_current_A": 0.6}
            writer.write_segment({**record, "phase": "start", "daq_time_ns": int(i[0]) * 1_000_000})
            writer.write_samples(b, b["daq_time_ns"])
            writer.write_segment({**record, "phase": "end", "daq_time_ns": int(i[-1]) * 1_000_000})
    said = []
    for read in ("whole", "blocks"):
        out = run_cli("analyze", path, "--no-model", "--read", read, "--out", tmp_path / read)
        assert out.returncode == 2 and not (tmp_path / read).exists()
        said.append(" ".join(out.stderr.split()).split("error: ")[-1])
    assert said[0] == said[1]
    assert "the displacement channel has no valid sample" in said[0]

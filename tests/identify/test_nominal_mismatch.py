"""Runs whose nominal models differ are refused by `rigctl identify` with both values, each
rounded to the digits that tell them apart, where each came from, and what to do (identify
them apart, or one nominal model for all with --params)."""

from __future__ import annotations

from pathlib import Path

from tests.analysis import _synth as S
from tests.conftest import ROOT, run_cli

SMOKE = ROOT / "sample_runs" / "20261216T190022Z-smoke.mcap"
#: a gas volume as a charge record computes it: 0.16 l and a little more
CHARGED_VOLUME_M3 = 0.00016005629734035237


def _run(tmp_path: Path, name: str, gas_volume: str | None) -> Path:
    from rigctl.recording import load_run

    samples, segments = S.make_run([0.1, 0.3], stroke=0.03)
    smoke = load_run(SMOKE).metadata
    meta = {k: dict(smoke[k]) for k in ("rig", "conventions", "model_nominal")}
    meta["rig"]["daq_rate_Hz"] = f"{S.RATE_HZ:g}"
    if gas_volume is not None:
        meta["model_nominal"]["acc1_gas_volume_m3"] = gas_volume
    return S.write_mcap(samples, segments, tmp_path / f"{name}.mcap", meta)


def test_differing_nominal_values_are_named_rounded_with_their_sources(tmp_path):
    first = _run(tmp_path, "first", repr(CHARGED_VOLUME_M3))
    second = _run(tmp_path, "second", None)
    out = tmp_path / "strut.toml"
    res = run_cli("identify", first, second, "--only", "friction", "--out", out, columns=400)
    assert res.returncode == 2, res.stderr + res.stdout
    said = " ".join(res.stderr.split())
    assert f"{second}: acc1_gas_volume_m3: the run's nominal model differs" in said
    # the fewest digits that tell them apart, not the float's repr
    assert "0.00016 m3 here (run metadata 'model_nominal')" in said
    assert "0.0001601 m3 in first.mcap (run metadata 'model_nominal')" in said
    assert "0.00016005629734035237" not in said and "allowed" not in said
    assert "identify these runs apart" in said and "--params FILE" in said
    assert "Traceback" not in said and not out.exists()

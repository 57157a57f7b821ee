"""`rigctl recover` of a file cut before its first complete chunk of samples: nothing to save,
said as such, exit 2, and no file written (a file of no samples is no run: analyze refuses
it); the source is left as it was. One chunk kept is a recovery as before."""

from __future__ import annotations

from mcap.reader import make_reader

from tests.conftest import ROOT, run_cli

SMOKE = ROOT / "sample_runs" / "20261216T190022Z-smoke.mcap"


def _first_chunk(path):
    with open(path, "rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    first = min(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    return first.chunk_start_offset, first.chunk_length


def test_a_recovery_that_keeps_no_sample_writes_nothing_and_says_so(tmp_path):
    start, length = _first_chunk(SMOKE)
    data = SMOKE.read_bytes()
    for cut_at in (3000, start + length // 2):  # in the metadata; inside the first chunk
        cut = tmp_path / f"cut{cut_at}.mcap"
        cut.write_bytes(data[:cut_at])
        out = tmp_path / f"cut{cut_at}.recovered.mcap"
        res = run_cli("recover", cut, columns=400)
        assert res.returncode == 2, res.stdout + res.stderr
        said = " ".join(res.stderr.split())
        assert f"{cut}: nothing to recover: no complete chunk of samples" in said
        assert "no file written, the source is unchanged" in said and "Traceback" not in said
        assert not out.exists() and not list(tmp_path.glob("*.partial"))
        assert cut.read_bytes() == data[:cut_at]

    cut = tmp_path / "one-chunk.mcap"
    cut.write_bytes(data[: start + length + length // 2])
    res = run_cli("recover", cut, columns=400)
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "one-chunk.recovered.mcap").is_file()

"""`rigctl runs index` and `rigctl runs list` as a user runs them, on the sample runs in a
folder tree, a file cut in half and a long file; the truth is each file read back with the mcap
library (its summary statistics and metadata records), and the bytes the process read
(``rchar`` of /proc/self/io, counted by the kernel) show that no samples were read."""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader

from tests.conftest import ROOT, run_cli
from tests.recording._samples import write_run

SAMPLES = ROOT / "sample_runs"
FILES = {
    "bench-a/20261216T190022Z-smoke.mcap": "completed",
    "bench-a/20261216T190053Z-spring-short.mcap": "completed",
    "bench-a/2026-12/20261216T190120Z-damping-short.mcap": "completed",
    "bench-b/20261216T190151Z-damping-short.mcap": "completed",
    "bench-b/20261216T190220Z-smoke.mcap": "aborted",
}
#: seconds of 2 kHz samples in the long file (random values: they do not compress)
LONG_S = 60.0


def _rchar() -> int:
    """Bytes this process has read through read(2) and its kin, as the kernel counts them."""
    for line in Path("/proc/self/io").read_text().splitlines():
        if line.startswith("rchar:"):
            return int(line.split()[1])
    raise AssertionError("no rchar in /proc/self/io")


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    root = tmp_path_factory.mktemp("catalogue") / "runs"
    for name in FILES:
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(SAMPLES / Path(name).name, root / name)
    data = (SAMPLES / "20261216T190053Z-spring-short.mcap").read_bytes()
    (root / "bench-b" / "cut.mcap").write_bytes(data[: len(data) // 2])
    return root


def _truth(path: Path) -> dict:
    with path.open("rb") as stream:
        reader = make_reader(stream)
        stats = reader.get_summary().statistics
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    return {
        "procedure": meta["procedure"]["name"],
        "rig": meta["rig"]["name"],
        "started_utc": meta["run"]["started_utc"],
        "duration_s": (stats.message_end_time - stats.message_start_time) * 1e-9,
        "closed": meta["recording"]["closed"],
        "samples": int(meta["recording"]["samples"]),
    }


@pytest.fixture(scope="module")
def indexed(folder):
    r = run_cli("runs", "index", folder)
    assert r.returncode == 0, r.stderr
    return folder, r


def test_index_holds_each_files_metadata(indexed):
    import pandas as pd

    folder, r = indexed
    assert "6 run(s)" in r.stdout and "6 read, 0 unchanged" in " ".join(r.stdout.split())
    table = pd.read_parquet(folder / "catalogue.parquet")
    assert sorted(table["file"]) == sorted([*FILES, "bench-b/cut.mcap"])
    for name, result in FILES.items():
        row = table[table["file"] == name].iloc[0]
        truth = _truth(folder / name)
        assert row["procedure"] == truth["procedure"]
        assert row["rig"] == truth["rig"]
        assert row["started_utc"] == pd.Timestamp(truth["started_utc"])
        assert row["duration_s"] == pytest.approx(truth["duration_s"])
        assert row["samples"] == truth["samples"]
        assert row["result"].startswith(result)
        if result == "aborted":
            assert truth["closed"].endswith(row["result"].removeprefix("aborted:"))
        assert row["size_bytes"] == (folder / name).stat().st_size
    cut = table[table["file"] == "bench-b/cut.mcap"].iloc[0]
    assert cut["result"].startswith("unfinished") and pd.isna(cut["started_utc"])


def test_list_filters_by_procedure_date_rig_and_result(indexed):
    folder, _ = indexed

    def files(*args):
        r = run_cli("runs", "list", folder, "--json", *args)
        assert r.returncode == 0, r.stderr
        return sorted(e["file"] for e in json.loads(r.stdout))

    damping = [n for n in FILES if "damping" in n]
    assert files("--procedure", "damping-short") == sorted(damping)
    assert files("--procedure", "SMOKE", "--result", "aborted") == [
        "bench-b/20261216T190220Z-smoke.mcap"
    ]
    assert files("--result", "unfinished") == ["bench-b/cut.mcap"]
    # start times: 19:00:22 ... 19:02:20 UTC on 2026-12-16
    assert files("--since", "2026-12-16T19:01:30Z") == sorted(
        n for n in FILES if n.split("/")[-1] >= "20261216T190151Z"
    )
    assert files("--since", "2026-12-17") == []
    assert files("--since", "2026-12-16", "--until", "2026-12-16") == sorted(FILES)
    assert files("--rig", "4S4-CVD*", "--procedure", "spring-*") == [
        "bench-a/20261216T190053Z-spring-short.mcap"
    ]
    assert files("--operator", "nobody") == []
    r = run_cli("runs", "list", folder, "--procedure", "damping-short")
    assert r.returncode == 0 and "2 of 6 run(s)" in r.stdout


def test_reindex_reads_only_new_and_changed_files(indexed, tmp_path):
    import os

    folder, _ = indexed
    copy = tmp_path / "runs"
    shutil.copytree(folder, copy)  # with the catalogue; sizes and times kept
    r = run_cli("runs", "index", copy)
    assert "0 read, 6 unchanged, 0 gone" in " ".join(r.stdout.split()), r.stdout
    (copy / "bench-b" / "cut.mcap").unlink()
    shutil.copy(SAMPLES / "20261216T190120Z-damping-short.mcap", copy / "new.mcap")
    touched = copy / "bench-b" / "20261216T190151Z-damping-short.mcap"
    os.utime(touched, ns=(time.time_ns(), time.time_ns()))
    r = run_cli("runs", "index", copy)
    assert "6 run(s)" in r.stdout and "2 read, 4 unchanged, 1 gone" in " ".join(r.stdout.split())
    r = run_cli("runs", "index", copy, "--rebuild")
    assert "6 read, 0 unchanged" in " ".join(r.stdout.split())


def test_index_reads_no_samples_of_a_long_file(folder, tmp_path):
    long_dir = tmp_path / "long"
    long_dir.mkdir()
    path = long_dir / "long.mcap"
    samples = write_run(path, seconds=LONG_S, block_size=2000)
    size = path.stat().st_size
    assert size > 10e6, size  # random samples: about 100 bytes each
    run_cli("runs", "index", folder, "--catalogue", tmp_path / "warm.parquet")  # imports done
    before, t0 = _rchar(), time.perf_counter()
    r = run_cli("runs", "index", long_dir)
    read, seconds = _rchar() - before, time.perf_counter() - t0
    assert r.returncode == 0, r.stderr
    # the footer, summary (one chunk index per second) and metadata: kilobytes, not the file
    assert read < 0.02 * size, (read, size)
    r = run_cli("runs", "list", long_dir, "--json")
    (entry,) = json.loads(r.stdout)
    assert entry["samples"] is None or entry["samples"] == len(samples)
    assert entry["procedure"] == "smoke"
    print(f"index of a {size / 1e6:.1f} MB file: {read / 1e3:.1f} kB read, {seconds:.2f} s")


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["list", "{folder}", "--since", "yesterday-ish"], ["--since", "not a date", "YYYY-MM-DD"]),
        (["list", "{folder}", "--result", "crashed"], ["--result", "completed, aborted"]),
        (
            ["list", "{folder}", "--since", "2026-12-02", "--until", "2026-12-01"],
            ["--until", "ends before it starts"],
        ),
        (["list", "{empty}"], ["no run catalogue", "rigctl runs index"]),
        (["index", "{missing}"], ["does not exist"]),
        (["index", "{folder}", "--catalogue", "{empty}"], ["is a folder"]),
    ],
)
def test_bad_input_is_a_clear_error(indexed, tmp_path, args, words):
    folder, _ = indexed
    names = {"folder": folder, "empty": tmp_path, "missing": tmp_path / "nope"}
    r = run_cli("runs", *[a.format(**names) for a in args])
    assert r.returncode == 2, r.stdout + r.stderr
    assert "Traceback" not in r.stderr
    text = " ".join(r.stderr.split())
    for word in words:
        assert word in text, text


def test_without_pyarrow_the_catalogue_says_what_to_install(folder, tmp_path, monkeypatch):
    """The catalogue is Parquet, and pyarrow is an optional part of rigctl: a user without it
    is told what to install (it was a traceback), in a new interpreter that cannot import it."""
    from tests.helpers.cli import run_cli_process

    runs, written = tmp_path / "runs", tmp_path / "written"
    shutil.copytree(folder, runs)
    shutil.copytree(folder, written)
    assert run_cli("runs", "index", written).returncode == 0  # a catalogue to read
    shadow = tmp_path / "shadow" / "pyarrow"
    shadow.mkdir(parents=True)  # a package that cannot be imported, first on the path
    (shadow / "__init__.py").write_text("raise ImportError('no pyarrow here')\n")
    monkeypatch.setenv("PYTHONPATH", str(tmp_path / "shadow"))
    for args in (("runs", "index", runs), ("runs", "list", written)):
        r = run_cli_process(*args)
        assert r.returncode == 2, (args, r.stdout + r.stderr)
        assert "pip install 'rigctl[parquet]'" in r.stderr and "Traceback" not in r.stderr


def test_a_recovered_file_is_listed_as_recovered_with_what_it_kept(tmp_path):
    """A writer killed mid-run, its file recovered: the catalogue reads the recovered file as
    recovered, with the samples it kept (it read 'unfinished (rigctl recover)', no samples)."""
    from rigctl.recording import RunWriter, recover
    from rigctl.recording.catalogue import row
    from tests.recording._samples import block, host_times

    killed = tmp_path / "killed.mcap"
    writer = RunWriter(killed).start()
    writer.add_metadata("run", {"started_utc": "2026-12-25T09:47:24+00:00"})
    for start in range(0, 6_000, 100):
        b = block(start, 100)
        writer.write_samples(b, host_times(b))
    assert writer._file is not None
    writer._file.close()  # no summary, no footer: as on disk after a SIGKILL
    report = recover(killed, tmp_path / "killed.recovered.mcap")
    got = row(report.destination, tmp_path)
    assert got["result"].startswith("recovered: writer killed"), got
    assert got["samples"] == report.samples_kept > 0, got

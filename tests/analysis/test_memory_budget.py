"""``rigctl analyze --read auto``'s default memory budget: half the memory this process may
still take (the machine's available memory, a container's limit, an address-space limit), at
least 2 GB; the read in blocks says which budget it was over and where that came from."""

from __future__ import annotations

import resource
import subprocess
import sys
from pathlib import Path

from rigctl.cli.analyze import MEMORY_BUDGET_GB, available_memory_gb, default_budget
from tests.conftest import run_cli

SAMPLE_RUNS = Path(__file__).resolve().parents[2] / "sample_runs"


def _mem_available_gb() -> float:
    for line in Path("/proc/meminfo").read_text().splitlines():
        name, value, *_ = line.split()
        if name == "MemAvailable:":
            return int(value) * 1024 / 1e9
    raise AssertionError("no MemAvailable in /proc/meminfo")


def test_the_default_is_half_the_available_memory_and_says_so():
    before = _mem_available_gb()
    budget, source = default_budget()
    after = _mem_available_gb()
    available = available_memory_gb()
    assert available is not None
    assert min(before, after) * 0.95 <= available <= max(before, after) * 1.05
    # read a moment apart: the available memory may have moved meanwhile
    assert abs(budget - max(MEMORY_BUDGET_GB, 0.5 * available)) <= 0.05 * available
    if budget > MEMORY_BUDGET_GB:
        assert source.startswith("half the ") and source.endswith(" GB of memory available")


def test_an_address_space_limit_leaves_the_least_budget():
    limit = 3 * 2**30

    def cap() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))

    code = (
        "from rigctl.cli.analyze import available_memory_gb, default_budget; "
        "print(available_memory_gb()); print(*default_budget(), sep='\\n')"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, preexec_fn=cap, timeout=120
    )
    assert proc.returncode == 0, proc.stderr
    available, budget, source = proc.stdout.splitlines()
    assert 0 < float(available) < limit / 1e9  # the limit less what the process already maps
    assert float(budget) == MEMORY_BUDGET_GB
    assert source.startswith("the least budget; half the ")


def test_a_budget_given_is_named_as_the_source(tmp_path):
    run = SAMPLE_RUNS / "20261216T190053Z-spring-short.mcap"
    out = run_cli("analyze", run, "--out", tmp_path / "a", "--no-figures",
                  "--memory-budget-gb", "0.001")  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert "over the 0.001 GB budget (--memory-budget-gb)" in " ".join(out.stderr.split())

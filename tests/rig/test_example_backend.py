"""A backend from another package (``examples/rigctl-backend-example``), found by its entry
point in the group ``rigctl.backends`` like ``sim`` and ``can``, held to the same contract
suite, and driven by ``rigctl run`` as a user runs it."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from rigctl.recording import load_run
from rigctl.rig import BackendOptions, open_backend, registered_backends
from rigctl.rig.config import load_rig
from tests.checklist._cli import run_inprocess
from tests.conftest import ROOT
from tests.helpers.example_backend import dist_info
from tests.rig.backend_contract import BackendContract

#: 2 × 10 mm strokes at 50 mm/s, with a CVV current and accumulator 2 only
STROKES = """
name = "example-strokes"
[[step]]
kind = "cycle"
label = "strokes"
between_mm = [-5, 5]
velocity_mm_s = 50
accel_m_s2 = 2.0
cvv_current_A = 0.4
accumulators = "2"
"""


@pytest.fixture
def example_path(tmp_path_factory):
    """The example package discoverable in this process (and the entries for a subprocess),
    for one test."""
    entries = dist_info(tmp_path_factory.mktemp("site"))
    sys.path[:0] = entries
    try:
        yield entries
    finally:
        for entry in entries:
            sys.path.remove(entry)


def test_found_by_the_same_registry_as_the_built_in_ones(example_path):
    found = registered_backends()
    assert found["example"] == "rigctl_backend_example:ExampleRig"
    assert list(found)[:2] == ["sim", "can"]


def test_unknown_without_the_package():
    assert "example" not in registered_backends()
    result = run_inprocess("run", ROOT / "procedures" / "smoke.toml", "--backend", "example")
    assert result.returncode == 2
    assert "unknown backend (got 'example'; allowed sim | can" in result.stderr


class TestExampleRigContract(BackendContract):
    @pytest.fixture
    def make_backend(self, example_path):
        rig = load_rig()
        return lambda: open_backend("example", rig, BackendOptions())


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--interface", "virtual"],
         "--interface: CAN options, they apply only to --backend can (got 'example')"),
        (["--seed", "3"],
         "--seed: not an option of the 'example' backend (it takes --backend-option)"),
        (["--backend-option", "colour=red"],
         "unknown setting of the 'example' backend (got 'colour'; allowed stiffness_N_mm, "
         "bandwidth_Hz)"),
        (["--backend-option", "stiffness_N_mm=soft"], "stiffness_N_mm: not a number in range"),
    ],
)  # fmt: skip
def test_its_options_are_checked_like_any_backend(example_path, tmp_path, args, message):
    out = tmp_path / "runs"
    smoke = ROOT / "procedures" / "smoke.toml"
    result = run_inprocess("run", smoke, "--backend", "example", *args, "--out", out)
    assert result.returncode == 2, result.stderr
    assert message in result.stderr
    assert not out.exists()


def test_rigctl_run_drives_it(example_path, tmp_path):
    procedure = tmp_path / "strokes.toml"
    procedure.write_text(STROKES)
    out = tmp_path / "runs"
    env = dict(
        os.environ,
        PYTHONPATH=os.pathsep.join([*example_path, os.environ.get("PYTHONPATH", "")]),
        COLUMNS="160",
        NO_COLOR="1",
    )
    proc = subprocess.run(
        [sys.executable, "-m", "rigctl", "run", procedure, "--out", out, "--no-progress",
         "--backend", "example", "--backend-option", "stiffness_N_mm=30"],
        capture_output=True, text=True, timeout=300, env=env, cwd=tmp_path,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    run = load_run(next(out.glob("*.mcap")))
    assert run.metadata["backend"]["backend"] == "example"
    assert run.metadata["backend"]["stiffness_N_mm"] == "30"
    s = run.samples
    # the stand-in strut is the linear spring asked for: 30 N/mm
    moving = np.abs(s["displacement"]) > 1e-3
    assert np.allclose(s["force"][moving] / s["displacement"][moving], 30e3)
    # the strokes reached their ends (within the position loop's lag) ...
    assert s["displacement"].max() == pytest.approx(0.005, abs=0.5e-3)
    assert s["displacement"].min() == pytest.approx(-0.005, abs=0.5e-3)
    # ... with the commanded CVV current and accumulator 2 only (coil 1 energised = closed)
    strokes = s[s["cvv_current"] > 0]
    assert len(strokes) > 0.3 * len(s)
    assert (strokes["valve1"] == 1).all() and (strokes["valve2"] == 1).all()
    assert set(run.segments["kind"]) >= {"stroke"}

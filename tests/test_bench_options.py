"""One way to open a bench: `rigctl run` and `rigctl checklist gas-charge` take the same bench
options with the same help, refuse the same mistakes with the same words, and make their
backend through `rigctl.rig.open_backend`."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
import typer

from rigctl.errors import ConfigError
from rigctl.rig import BackendOptions, backend_class, open_backend
from rigctl.rig.config import load_rig
from tests.checklist._cli import run_inprocess
from tests.conftest import ROOT

SMOKE = ROOT / "procedures" / "smoke.toml"
COMMANDS = {"run": ("run", SMOKE), "checklist": ("checklist", "gas-charge")}
#: the bench options both commands have
SHARED = (
    "--seed",
    "--realtime",
    "--interface",
    "--channel",
    "--bitrate",
    "--fd",
    "--with-sim-node",
    "--backend-option",
)


def _params(*path: str) -> dict[str, Any]:
    """The options of the command at ``path``, as the command line parser sees them (typer
    builds on its own copy of click: looked at through the objects' interface)."""
    from rigctl.cli import app

    command: Any = typer.main.get_command(app)
    for name in path:
        command = command.get_command(None, name)
        assert command is not None, name
    return {opt: p for p in command.params for opt in p.opts}


def test_both_commands_declare_the_bench_options_alike():
    run = _params("run")
    checklist = _params("checklist", "gas-charge")
    for opt in SHARED:
        a, b = run[opt], checklist[opt]
        assert (a.help, a.opts, a.secondary_opts, a.is_flag) == (
            b.help,
            b.opts,
            b.secondary_opts,
            b.is_flag,
        ), opt
    assert "--no-fd" in checklist["--fd"].secondary_opts


@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--backend", "teleport"],
         "--backend: unknown backend (got 'teleport'; allowed sim | can"),
        (["--backend", "sim", "--interface", "virtual"],
         "--interface: CAN options, they apply only to --backend can (got 'sim')"),
        (["--backend", "sim", "--fd"], "--fd: CAN options, they apply only to --backend can"),
        (["--backend", "sim", "--with-sim-node", "--bitrate", "500000"],
         "--bitrate, --with-sim-node: CAN options, they apply only to --backend can"),
        (["--backend", "can", "--realtime"], "--realtime: not an option of the 'can' backend"),
        (["--backend", "sim", "--backend-option", "port=7"],
         "--backend-option: not an option of the 'sim' backend"),
        (["--backend", "sim", "--backend-option", "port"], "a backend option is KEY=VALUE"),
    ],
)  # fmt: skip
def test_the_same_mistake_is_the_same_error_in_both(tmp_path, command, args, message):
    result = run_inprocess(*COMMANDS[command], *args, "--out", tmp_path / "out")
    assert result.returncode == 2, result.stderr
    assert message in result.stderr
    assert not (tmp_path / "out").exists()


def test_bench_options_without_a_bench_are_refused_by_the_checklist(tmp_path: Path):
    out = tmp_path / "charge.json"
    result = run_inprocess("checklist", "gas-charge", "--channel", "can1", "--out", out)
    assert result.returncode == 2
    assert "--channel: bench options, they need --backend" in result.stderr
    assert not out.exists()


def test_each_backend_builds_itself_from_its_options():
    rig = load_rig()
    sim = open_backend("sim", rig, BackendOptions(seed=11, realtime=True, faults=("stall",)))
    assert (sim.info()["seed"], sim.info()["realtime"], sim.info()["faults"]) == (
        "11",
        "true",
        "stall",
    )
    can = open_backend("can", rig, BackendOptions(interface="virtual", channel="x", fd=True))
    info = can.info()
    assert (info["interface"], info["channel"], info["fd"]) == ("virtual", "x", "true")
    # what is not given comes from the rig file
    assert info["bitrate_bit_s"] == str(rig.can.bitrate)
    # the built-in backends take what their classes declare
    assert backend_class("sim").accepts == {"seed", "realtime", "faults"}
    with pytest.raises(ConfigError, match="unknown backend"):
        open_backend("teleport", rig)

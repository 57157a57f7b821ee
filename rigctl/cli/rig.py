"""`rigctl rig ...`: the CAN protocol of the bench (DBC, bus load) and the simulated CAN node."""

from __future__ import annotations

from pathlib import Path

import typer

from rigctl.errors import RigctlError

rig_app = typer.Typer(
    name="rig",
    no_args_is_help=True,
    help=(
        "The bench's CAN side: the protocol as a DBC file, the bus load a DAQ rate costs, and "
        "the simulated bench as a CAN node."
    ),
)


@rig_app.command("dbc")
def dbc(
    out: Path | None = typer.Option(  # noqa: B008 (typer's idiom)
        None,
        "--out",
        help="Write the DBC file here instead of printing it to stdout.",
        dir_okay=False,
    ),
) -> None:
    """Print (or write) the bench protocol as a DBC file: every signal with its unit (SI: m, N,
    Pa, A, s, ns), scale and range, for cantools, SavvyCAN or CANoe."""
    from rigctl.rig.can.protocol import dbc_text

    text = dbc_text()
    if out is None:
        typer.echo(text, nl=False)
        return
    try:
        out.write_text(text, encoding="utf-8")
    except OSError as exc:
        # the path is the user's choice: a folder that does not exist, no permission or a
        # read-only file system is bad input (exit 2), not a bench failure
        reason = exc.strerror or type(exc).__name__
        raise RigctlError(
            f"cannot write the DBC file here: {reason.lower()}",
            file=out,
            field="--out",
            hint="choose a path in an existing folder you can write to",
        ) from None
    from rigctl.cli import console

    console.print(f"DBC written to {out}")


@rig_app.command("busload")
def busload(
    rate: float = typer.Option(
        2000.0, "--rate", help="DAQ sample rate \\[Hz].", min=1.0, max=100_000.0
    ),
    bitrate: int = typer.Option(
        1_000_000,
        "--bitrate",
        help="Nominal (arbitration) bitrate \\[bit/s].",
        min=10_000,
        max=1_000_000,
    ),
    fd: bool = typer.Option(
        False, "--fd/--classic", help="CAN FD with bit-rate switching, or classic CAN."
    ),
    data_bitrate: int = typer.Option(
        5_000_000,
        "--data-bitrate",
        help="CAN FD data-phase bitrate \\[bit/s] (used with --fd).",
        min=1_000_000,
        max=8_000_000,
    ),
    heartbeat_period: float = typer.Option(
        20.0, "--heartbeat-period-ms", help="Host heartbeat period \\[ms].", min=1.0, max=1000.0
    ),
) -> None:
    """Worst-case bus load of the bench protocol at a DAQ rate: per frame type and total, for
    the bus asked and for the other framing, with a verdict (limit 70 % of bus time).

    Exits 1 when the asked configuration does not fit."""
    from rich.table import Table

    from rigctl.cli import console
    from rigctl.rig.can.busload import LOAD_LIMIT, bus_load, max_rate

    asked = bus_load(
        rate,
        bitrate=bitrate,
        fd=fd,
        data_bitrate=data_bitrate if fd else None,
        heartbeat_period_s=heartbeat_period * 1e-3,
    )
    other = bus_load(
        rate,
        bitrate=bitrate,
        fd=not fd,
        data_bitrate=None if fd else data_bitrate,
        heartbeat_period_s=heartbeat_period * 1e-3,
    )
    for load in (asked, other):
        table = Table(title=load.describe_bus(), title_justify="left")
        table.add_column("traffic")
        table.add_column("frame ids")
        table.add_column("bytes", justify="right")
        table.add_column("frames/s", justify="right")
        table.add_column("µs/frame", justify="right")
        table.add_column("load %", justify="right")
        for row in load.rows:
            table.add_row(
                row.name,
                row.frame_ids,
                str(row.n_bytes),
                f"{row.frames_per_s:.1f}",
                f"{row.frame_time_s * 1e6:.1f}",
                f"{100 * row.load:.2f}",
            )
        table.add_row("total", "", "", "", "", f"{100 * load.total:.2f}", style="bold")
        console.print(table)
        best = max_rate(
            bitrate=load.bitrate,
            fd=load.fd,
            data_bitrate=load.data_bitrate,
            heartbeat_period_s=heartbeat_period * 1e-3,
        )
        console.print(
            f"{load.verdict()}; at most {best:.0f} Hz within {100 * LOAD_LIMIT:.0f} %\n",
            highlight=False,
        )
    console.print(f"verdict: {asked.verdict()}", highlight=False)
    if not asked.fits:
        raise typer.Exit(1)


@rig_app.command("serve-sim")
def serve_sim(
    interface: str = typer.Option(
        "virtual", "--interface", help="python-can interface (virtual, socketcan, pcan, ...)."
    ),
    channel: str = typer.Option("bench", "--channel", help="python-can channel (e.g. can0)."),
    rig: Path | None = typer.Option(  # noqa: B008 (typer's idiom)
        None, "--rig", help="Rig file (TOML); default: the packaged prototype.", dir_okay=False
    ),
    seed: int | None = typer.Option(
        None, "--seed", help="Seed of the simulated bench (default: the rig file's).", min=0
    ),
    fault: list[str] = typer.Option(  # noqa: B008 (typer's idiom)
        [],
        "--fault",
        metavar="SPEC",
        help="Inject a fault (repeatable): a bench fault (see `rigctl run --help`) or a link "
        "fault: can-loss:fraction=F, can-reorder:fraction=F, can-corrupt:fraction=F, "
        "can-stall[:at_s=T] (T in seconds after arming).",
    ),
    bitrate: int | None = typer.Option(
        None,
        "--bitrate",
        help="Nominal bitrate \\[bit/s] (default: the rig file's \\[can] table).",
        min=1,
    ),
    fd: bool | None = typer.Option(
        None,
        "--fd/--classic",
        help="CAN FD or classic frames (default: the rig file's \\[can] table).",
    ),
    fast: bool = typer.Option(
        False,
        "--fast/--realtime",
        help="Run the bench as fast as the host consumes samples (flow control) instead of at "
        "the DAQ's real pace.",
    ),
) -> None:
    """Run the simulated bench as a CAN node speaking the bench protocol, until Ctrl-C.

    Units on the bus are those of the DBC (`rigctl rig dbc`)."""
    import time

    from rigctl.cli import console, err_console
    from rigctl.rig.can.node import serve
    from rigctl.rig.config import load_rig

    config = load_rig(rig)
    node = serve(
        config,
        interface=interface,
        channel=channel,
        bitrate=bitrate,
        fd=fd,
        seed=seed,
        faults=tuple(fault),
        realtime=not fast,
    )
    try:
        console.print(
            f"simulated bench on {interface}:{channel} ({node.describe()}); Ctrl-C to stop",
            highlight=False,
        )
        while node.alive:
            time.sleep(0.2)
        err_console.print(f"node stopped: {node.stop_reason}", highlight=False)
        raise typer.Exit(3)
    except KeyboardInterrupt:
        console.print("stopping: bench to its safe state")
    finally:
        node.stop()


def register(app: typer.Typer) -> None:
    """Add this module's commands to the top-level app."""
    app.add_typer(rig_app, name="rig")

"""The bench options, declared once for every command that opens a bench; the command
class that shows a list parameter's type in the help (``ListParamsCommand``).

``rigctl run`` and ``rigctl checklist gas-charge`` take the same options with the same help, and
turn them into one ``rigctl.rig.BackendOptions`` (``bench_options``) for
``rigctl.rig.open_backend``, which refuses what the chosen backend does not take (``--interface``
without ``--backend can``) the same way for both. A command declares a parameter with one of the
types below and its default::

    def run(..., interface: Interface = None, fd: Fd = None, ...) -> None:
        options = bench_options(interface=interface, fd=fd, ...)
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, get_args

import typer
from typer.core import TyperArgument, TyperCommand, TyperOption

from rigctl.errors import ConfigError
from rigctl.rig import BackendOptions

#: the backends, for the help of --backend (a package may register more: docs/backends.md)
BACKENDS_HELP = (
    "sim (simulated bench), can (CAN gateway), or a backend another installed package "
    "registers (docs/backends.md)."
)

Seed = Annotated[
    int | None,
    typer.Option(
        "--seed",
        min=0,
        metavar="N",
        help="Seed of the simulated bench's noise (default: the rig file's).",
    ),
]
Realtime = Annotated[
    bool,
    typer.Option(
        "--realtime",
        help="Pace the simulated bench to the wall clock (default: as fast as it computes).",
    ),
]
Faults = Annotated[
    list[str] | None,
    typer.Option(
        "--fault",
        metavar="SPEC",
        help="Inject a fault into the simulated bench (repeatable). SPEC is "
        "KIND[:KEY=VALUE,...]; times in s of DAQ time since arming. The kinds and their keys "
        "are listed above.",
    ),
]
Interface = Annotated[
    str | None,
    typer.Option(
        "--interface",
        help="CAN: python-can interface (socketcan, virtual, ...). Default: rig file.",
    ),
]
Channel = Annotated[
    str | None,
    typer.Option("--channel", help="CAN: channel (can0, a virtual bus name). Default: rig file."),
]
Bitrate = Annotated[
    int | None,
    typer.Option("--bitrate", help="CAN: nominal bitrate in bit/s. Default: rig file."),
]
Fd = Annotated[
    bool | None,
    typer.Option("--fd/--no-fd", help="CAN: use CAN FD frames. Default: rig file."),
]
WithSimNode = Annotated[
    bool,
    typer.Option(
        "--with-sim-node",
        help="CAN: run the simulated bench as a CAN node in this process (virtual bus).",
    ),
]
LogFrames = Annotated[
    bool,
    typer.Option("--log-frames", help="CAN: also record every raw frame in the MCAP file."),
]
BackendSettings = Annotated[
    list[str] | None,
    typer.Option(
        "--backend-option",
        metavar="KEY=VALUE",
        help="A setting of the chosen backend itself (repeatable), for a backend another "
        "package provides: an address, a port (docs/backends.md). sim and can take none.",
    ),
]


class ListParamsCommand(TyperCommand):
    """A command whose list parameters show their element's type in the help, as a single
    parameter shows its type (typer shows the annotation, ``<list[Path]>``): a variadic
    argument ``<path>...`` (``RUN.mcap <path>...``), a repeatable option ``<str>`` (one value
    each time it is given). Declared with ``app.command(NAME, cls=ListParamsCommand)``."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        for param in self.params:
            if not isinstance(param, TyperArgument | TyperOption):
                continue
            if not param.type_descriptor.is_list:
                continue
            if isinstance(param, TyperOption) and param.metavar is not None:
                continue  # its metavar (NAME=VALUE) shows what it takes
            desc = param.type_descriptor
            (element,) = get_args(desc.annotation)
            if isinstance(element, type) and issubclass(element, Path):
                label = desc.path_type  # what a single path shows: path, file, directory
            else:
                label = getattr(element, "__name__", str(element))
            variadic = isinstance(param, TyperArgument) and param.nargs == -1
            shown = f"<{label}>..." if variadic else f"<{label}>"
            param.display_type_rich = _shows(shown)  # type: ignore[method-assign]


def _shows(text: str) -> Any:
    def display_type_rich(ctx: Any) -> str:
        return text

    return display_type_rich


def parse_settings(items: list[str] | None) -> dict[str, str]:
    """``--backend-option KEY=VALUE`` items as a mapping; a malformed or repeated key is
    refused."""
    settings: dict[str, str] = {}
    for item in items or ():
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ConfigError("a backend option is KEY=VALUE", field="--backend-option", value=item)
        if key in settings:
            raise ConfigError(
                f"backend option {key!r} given twice, as {settings[key]!r} and {value!r}",
                field="--backend-option",
                value=item,
                hint=f"give --backend-option {key}=VALUE once",
            )
        settings[key] = value
    return settings


def bench_options(
    *,
    seed: int | None = None,
    realtime: bool = False,
    faults: list[str] | None = None,
    interface: str | None = None,
    channel: str | None = None,
    bitrate: int | None = None,
    fd: bool | None = None,
    with_sim_node: bool = False,
    log_frames: bool = False,
    settings: list[str] | None = None,
) -> BackendOptions:
    """The bench options as the user gave them (flags not given are ``None``)."""
    return BackendOptions(
        seed=seed,
        realtime=realtime or None,
        faults=tuple(faults or ()),
        interface=interface,
        channel=channel,
        bitrate=bitrate,
        fd=fd,
        with_sim_node=with_sim_node or None,
        log_frames=log_frames or None,
        settings=parse_settings(settings),
    )


# --- the live view (`rigctl run --live`) ---------------------------------------------------------


def _port_in_range(value: int | None) -> int | None:
    """A TCP port, 0 to 65535 (checked here, not by typer's ``max=``: its range would widen
    the help's metavar column until 80-column help cuts option names)."""
    if value is not None and not 0 <= value <= 65535:
        raise typer.BadParameter(f"{value} is not a TCP port (allowed: 0 to 65535)")
    return value


Live = Annotated[
    bool,
    typer.Option(
        "--live",
        help="Stream the run live to Foxglove (a Foxglove WebSocket server; the same channels "
        "as the file). Needs: pip install 'rigctl\\[live]'. Layout and how-to: docs/live-view.md.",
    ),
]
LivePort = Annotated[
    int | None,
    typer.Option(
        "--live-port",
        metavar="N",
        callback=_port_in_range,
        help="Port of the live view, 0 to 65535 (default 8765, Foxglove's; 0: a free port, "
        "printed).",
    ),
]
LiveHost = Annotated[
    str | None,
    typer.Option(
        "--live-host",
        metavar="ADDRESS",
        help="Address the live view listens on (default 127.0.0.1: this computer only; "
        "0.0.0.0 lets other computers connect, without any authentication).",
    ),
]
LiveRate = Annotated[
    float | None,
    typer.Option(
        "--live-rate",
        metavar="HZ",
        help="Also stream every k-th sample, k = DAQ rate / HZ rounded, on a decimated topic "
        "beside /rig/samples, for a slow link (picked, not filtered; docs/live-view.md).",
    ),
]
LiveWait = Annotated[
    float | None,
    typer.Option(
        "--live-wait",
        min=0.0,
        metavar="S",
        help="Before the bench moves, wait up to S seconds for a client to subscribe to the "
        "samples, so it sees the whole run (the run starts anyway after S, with a warning).",
    ),
]

"""Bench backends, found by name and imported only when asked (``--backend NAME``).

Two backends come with rigctl: ``sim`` (the simulated bench, ``rigctl.rig.sim.SimRig``) and
``can`` (a bench behind a CAN gateway node, ``rigctl.rig.can.CanRig``). Any other package can
add one, the way python-can finds its interfaces: an entry point in the group
``rigctl.backends`` whose name is the backend's name and whose value is its class::

    [project.entry-points."rigctl.backends"]
    mybench = "mybench_rigctl.backend:MyBenchRig"

The class is a ``rigctl.rig.base.RigBackend``; ``docs/backends.md`` shows a whole example
package (``examples/rigctl-backend-example``) and the contract suite it must pass.

Every backend is made through one call, ``open_backend(name, rig, options)``: the name is looked
up (built-in first, then the entry points), the options the user gave are checked against the
ones the backend declares (``RigBackend.accepts``), and the backend builds itself from them
(``RigBackend.from_options``). Nothing is connected yet: ``open()`` (or ``with backend:``)
connects.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING, Any

from rigctl.errors import ConfigError, RigError

if TYPE_CHECKING:
    from rigctl.rig.base import RigBackend
    from rigctl.rig.config import RigConfig

#: the entry-point group in which other packages register backends
ENTRY_POINT_GROUP = "rigctl.backends"

#: the backends that come with rigctl: name -> "module:class"; a module is imported only when
#: its backend is used
BACKENDS: dict[str, str] = {
    "sim": "rigctl.rig.sim:SimRig",
    "can": "rigctl.rig.can:CanRig",
}


@dataclass(frozen=True)
class BackendOptions:
    """What the user said about the bench, as given: ``None`` (or empty) is "not given", and
    the backend then takes its own default or the rig file's (and says so in ``info()``).

    The named options are those of rigctl's command line (``rigctl.cli._options``); a
    backend's own settings (an address, a port) come as ``settings``
    (``--backend-option KEY=VALUE``, strings as typed).
    """

    #: noise seed of a simulated bench (``--seed``)
    seed: int | None = None
    #: pace a simulated bench to the wall clock (``--realtime``)
    realtime: bool | None = None
    #: fault specs to inject (``--fault``)
    faults: tuple[str, ...] = ()
    #: python-can interface, channel, nominal bitrate [bit/s], CAN FD (``--interface`` ...)
    interface: str | None = None
    channel: str | None = None
    bitrate: int | None = None
    fd: bool | None = None
    #: run the simulated bench as a CAN node in this process (``--with-sim-node``)
    with_sim_node: bool | None = None
    #: return every raw bus frame with the telemetry (``--log-frames``)
    log_frames: bool | None = None
    #: the backend's own settings (``--backend-option KEY=VALUE``)
    settings: Mapping[str, str] = field(default_factory=dict)

    def given(self) -> list[str]:
        """Names of the options the user gave (``False`` counts as not given for a flag that
        cannot be negated on the command line)."""
        names = []
        for f in fields(self):
            value = getattr(self, f.name)
            if value is None or value == () or value == {}:
                continue
            if f.name in _FLAGS and value is False:
                continue
            names.append(f.name)
        return names


#: options that are plain flags on the command line (no ``--no-...`` form): False = not given
_FLAGS = frozenset({"realtime", "with_sim_node", "log_frames"})

#: how each option is spelled on the command line, for messages
OPTION_FLAGS: dict[str, str] = {
    "seed": "--seed",
    "realtime": "--realtime",
    "faults": "--fault",
    "interface": "--interface",
    "channel": "--channel",
    "bitrate": "--bitrate",
    "fd": "--fd",
    "with_sim_node": "--with-sim-node",
    "log_frames": "--log-frames",
    "settings": "--backend-option",
}


def registered_backends() -> dict[str, str]:
    """Every backend that can be asked for: name -> ``"module:class"``, rigctl's own first.

    A package's entry point that claims a built-in name (``sim``, ``can``) does not replace it:
    ``--backend sim`` always means rigctl's simulated bench.
    """
    from importlib.metadata import entry_points  # here: ~40 ms to import, at every start-up

    found = dict(BACKENDS)
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        found.setdefault(ep.name, ep.value)
    return found


def backend_class(name: str) -> type[RigBackend]:
    """The backend class registered as ``name``.

    An unknown name is bad input (``ConfigError``, naming the backends there are); a backend
    whose package or dependency is not installed, or whose entry point does not name a
    ``RigBackend``, is a ``RigError`` that says what to install or fix.
    """
    from rigctl.rig.base import RigBackend

    known = registered_backends()
    try:
        target = known[name]
    except KeyError:
        raise ConfigError(
            "unknown backend", field="--backend", value=name, allowed=" | ".join(known)
        ) from None
    module_name, _, class_name = target.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name and not exc.name.startswith("rigctl."):
            raise RigError(
                f"the {name!r} backend needs the Python package {exc.name!r}",
                hint=f"install it: pip install {exc.name}",
            ) from None
        raise
    cls: Any = module
    for part in class_name.split("."):
        cls = getattr(cls, part, None)
    if not (isinstance(cls, type) and issubclass(cls, RigBackend)):
        raise RigError(
            f"the {name!r} backend's entry point does not name a RigBackend class",
            field=ENTRY_POINT_GROUP,
            value=target,
            hint="the entry point's value is 'module:Class', Class a rigctl.rig.base.RigBackend",
        )
    return cls


def open_backend(name: str, rig: RigConfig, options: BackendOptions | None = None) -> RigBackend:
    """The backend ``name`` for the bench described by ``rig``, built from ``options``.

    Options the backend does not take are refused (``ConfigError``: ``--interface`` with the
    simulated bench is a mistake, not something to ignore), before anything is built. The
    backend is not connected yet: use it as a context manager, or call ``open()``.
    """
    options = options or BackendOptions()
    cls = backend_class(name)
    foreign = [n for n in options.given() if n not in cls.accepts]
    if foreign:
        flags = ", ".join(OPTION_FLAGS[n] for n in foreign)
        if CAN_OPTIONS.issuperset(foreign) and not CAN_OPTIONS & cls.accepts:
            message = f"{flags}: CAN options, they apply only to --backend can"
        else:
            takes = ", ".join(OPTION_FLAGS[n] for n in sorted(cls.accepts)) or "no options"
            message = f"{flags}: not an option of the {name!r} backend (it takes {takes})"
        raise ConfigError(message, field="--backend", value=name)
    return cls.from_options(rig, options)


#: the options only a CAN bus has
CAN_OPTIONS = frozenset({"interface", "channel", "bitrate", "fd", "with_sim_node", "log_frames"})


__all__ = [
    "BACKENDS",
    "CAN_OPTIONS",
    "ENTRY_POINT_GROUP",
    "OPTION_FLAGS",
    "BackendOptions",
    "backend_class",
    "open_backend",
    "registered_backends",
]

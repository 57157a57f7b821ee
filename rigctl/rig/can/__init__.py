"""The ``can`` backend: the bench behind a CAN gateway node, through python-can.

``CanRig`` is the backend (``--backend can``); ``protocol`` turns frames into values and back
with cantools and the shipped DBC (``rigctl/data/rig.dbc``); ``busload`` says what a DAQ rate
costs on a bus; ``node.BenchNode`` puts a bench (the simulated one in ``rigctl rig serve-sim``
and in the tests) behind the protocol. Only this package imports python-can.

The names below are imported on first use (``rigctl.rig.can.CanRig``): python-can takes about
a second to import (it brings its MF4 logger's asammdf and pandas), which ``rigctl rig dbc``
and ``rigctl rig busload``, using only the protocol's layout, need not pay.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from rigctl._lazy import lazy_exports

if TYPE_CHECKING:
    from rigctl.rig.can.backend import CanRig, LinkStats
    from rigctl.rig.can.busload import BusLoad, bus_load, check_bus
    from rigctl.rig.can.node import BenchNode

#: public name -> module that defines it (imported on first access)
_LAZY = {
    "CanRig": "backend",
    "LinkStats": "backend",
    "BusLoad": "busload",
    "bus_load": "busload",
    "check_bus": "busload",
    "BenchNode": "node",
}

__getattr__ = lazy_exports(__name__, _LAZY)


__all__ = ["BenchNode", "BusLoad", "CanRig", "LinkStats", "bus_load", "check_bus"]

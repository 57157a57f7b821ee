"""rigctl: data acquisition and analysis for a hydro-pneumatic suspension strut bench.

``__version__`` is read from the installed package's metadata on first use: importing
``importlib.metadata`` costs every ``rigctl`` process about 40 ms (``rigctl --help`` a seventh
of its start-up), and only the commands that write a file or ``--version`` need the number.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    __version__: str


def __getattr__(name: str) -> str:
    if name == "__version__":
        from importlib.metadata import PackageNotFoundError, version

        try:
            value = version("rigctl")
        except PackageNotFoundError:  # running from a source tree that was never installed
            value = "0+unknown"
        globals()["__version__"] = value
        return value
    raise AttributeError(f"module 'rigctl' has no attribute {name!r}")


__all__ = ["__version__"]

"""CoolProp (the reference equation of state for nitrogen, Span et al. 2000), imported on first use.

Importing CoolProp takes ~4 s of CPU; imported at the top of a test module, every pytest worker
pays it while collecting, whether or not it runs that module's tests. ``CP`` stands for
``CoolProp.CoolProp`` and ``PropsSI`` for its function; the import happens at the first call.
"""

from __future__ import annotations

from typing import Any


class _CoolProp:
    """``CoolProp.CoolProp``, imported when an attribute is first read."""

    def __getattr__(self, name: str) -> Any:
        if name.startswith("_"):
            # what pytest's collection looks up on every module-level object (the fixture
            # markers): CoolProp's own names are public, and importing it here would make
            # every worker pay the import while collecting
            raise AttributeError(name)
        import CoolProp.CoolProp

        return getattr(CoolProp.CoolProp, name)


CP = _CoolProp()


def PropsSI(*args: Any) -> Any:
    """``CoolProp.CoolProp.PropsSI(*args)``."""
    return CP.PropsSI(*args)

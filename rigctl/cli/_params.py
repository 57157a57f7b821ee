"""What a ``--params`` file leaves nominal, said plainly by every command that takes one: a
parameter the file does not give keeps the nominal value (the run's model record, the rig
file or the thesis prototype's), which a user who left a key out (or misremembered one) would
otherwise only see by reading the list of the names it did give."""

from __future__ import annotations

from collections.abc import Iterable


def nominal_text(file: str, given: Iterable[str], source: str) -> str:
    """``nominal, because FILE does not give them: N values from SOURCE: a, b, ...``: the
    model parameters not in ``given`` (the names FILE sets), in declaration order."""
    from rigctl.model.params import StrutParams

    have = set(given)
    rest = [name for name in StrutParams.specs() if name not in have]
    if not rest:
        return f"nominal values: none ({file} gives every model parameter)"
    return (
        f"nominal, because {file} does not give them: {len(rest)} value(s) from {source}: "
        + ", ".join(rest)
    )

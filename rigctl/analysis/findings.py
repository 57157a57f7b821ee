"""What the analysis wants its reader to know, and the table helpers every stage shares.

A ``Finding`` is a gap, a disagreement or a fallback met on the way from samples to results; the
stages return them beside their tables, the report lists them.

A ``Fault`` is a finding about a sensor, a constant or a valve that results rest on (a force
scale off, a transducer's offset at rest, an accumulator that reads closed while recorded
open). It names the tables it affects, and per row the reason it moves that row; ``demote``
takes the "ok" from those rows, with the reason as their status. One rule for every such check:
the check finds the fault, the tables are built as if it were not there (a knee is still fitted
on points the fault moves, so its value can be read beside its reason), and then every affected
row of every table loses its "ok". Nothing here computes the faults.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any, Protocol

import pandas as pd


@dataclass(frozen=True)
class Finding:
    """Something the analysis wants the reader to know: a gap, a disagreement, a fallback."""

    severity: str  # "warning" | "info"
    topic: str  # "gap", "regions", "channel", "fv", "model", ...
    message: str
    t_s: float | None = None


def iter_rows(df: pd.DataFrame) -> Any:
    """``df.itertuples(index=False)``, typed loosely: the rows mix str, float and int columns."""
    return df.itertuples(index=False)


#: the tables a fault may name: F–V points, blow-off rows, friction rows, the friction summary
#: (its ``static_status``, ``dynamic_status`` and ``status``) and the spring bins (the spring
#: rates, the headline's values, follow from these tables' statuses)
FAULT_TABLES = ("fv", "blowoff", "friction", "friction_summary", "spring")


class Fault(Protocol):
    """A finding that results rest on (module docstring)."""

    def reasons(self, table: str, frame: pd.DataFrame) -> dict[str, pd.Series]:
        """Per status column of ``frame`` (a table of ``FAULT_TABLES``), the reason of each
        row the fault moves ("" for a row it leaves alone); no entry for a table it does not
        affect."""
        ...


def demote(faults: Iterable[Fault | None], table: str, frame: pd.DataFrame) -> pd.DataFrame:
    """``frame`` (the table named ``table``) with every "ok" the ``faults`` move replaced by
    their reason; the first fault that names a row gives its status (a row already not "ok"
    keeps its own)."""
    if not len(frame):
        return frame
    for fault in faults:
        if fault is None:
            continue
        for column, reason in fault.reasons(table, frame).items():
            if column not in frame.columns:
                continue
            reason = reason.reindex(frame.index).fillna("").astype(str)
            hit = (frame[column].astype(str) == "ok") & (reason != "")
            if hit.any():
                frame = frame.assign(**{column: frame[column].where(~hit, reason)})
    return frame

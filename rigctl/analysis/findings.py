"""What the analysis wants its reader to know, and the table helper every stage shares.

A ``Finding`` is a gap, a disagreement or a fallback met on the way from samples to results; the
stages return them beside their tables, the report lists them. Nothing here computes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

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

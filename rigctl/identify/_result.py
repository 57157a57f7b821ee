"""What identification returns: one estimate per parameter, one result per group."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import pandas as pd
from scipy import stats

#: the groups, in the order they are identified and written
GROUPS = ("gas", "friction", "blowoff", "cvv", "cvv_response", "sv10", "oil")

#: confidence level of every interval written
CONFIDENCE = 0.95


@dataclass(frozen=True)
class Estimate:
    """One identified parameter (a ``StrutParams`` field), with its uncertainty.

    ``se``: standard error; ``low``/``high``: the 95 % interval value ± t(0.975, dof)·se (NaN
    when the spread is unknown, ``note`` says why); ``runs``: the run files it came from;
    ``residual``: what the fit left (RMS, units, sample count), in words.
    """

    name: str
    group: str
    value: float
    se: float
    low: float
    high: float
    nominal: float
    unit: str
    runs: tuple[str, ...]
    residual: str
    n: int
    note: str = ""


@dataclass(frozen=True)
class Undetermined:
    """A parameter of a group that these runs do not determine: it stays at its nominal value."""

    name: str
    group: str
    nominal: float
    unit: str
    reason: str


@dataclass(frozen=True)
class LeftOut:
    """A run that excites a group but that its fit left out, and why: ``rms`` its residual in
    words, ``estimates`` what the run alone gives, (name, value, se, unit) per parameter."""

    run: str
    reason: str
    rms: str
    estimates: tuple[tuple[str, float, float, str], ...] = ()


@dataclass
class GroupResult:
    """The outcome of one group: ``status`` is one of identified, partial, inconsistent (the
    runs disagree beyond their uncertainties), not excited, refused, skipped (``--only``);
    ``message`` says why in words a user can act on."""

    group: str
    status: str
    message: str
    estimates: list[Estimate] = field(default_factory=list)
    undetermined: list[Undetermined] = field(default_factory=list)
    #: parameter x parameter correlation of the estimates (empty when not from a joint fit)
    correlation: pd.DataFrame = field(default_factory=pd.DataFrame)
    #: the runs the group used (file names)
    runs: tuple[str, ...] = ()
    #: runs that excite the group but were left out of its fit, each with the reason
    left_out: list[LeftOut] = field(default_factory=list)


def t_quantile(dof: int) -> float:
    """Two-sided Student-t quantile for ``CONFIDENCE`` with ``dof`` degrees of freedom."""
    if dof < 1:
        return math.nan
    return float(stats.t.ppf(0.5 + CONFIDENCE / 2, dof))


def interval(value: float, se: float, dof: int) -> tuple[float, float]:
    """value ± t·se (NaN, NaN when se or dof is unknown)."""
    t = t_quantile(dof)
    if not (math.isfinite(se) and math.isfinite(t)):
        return math.nan, math.nan
    return value - t * se, value + t * se

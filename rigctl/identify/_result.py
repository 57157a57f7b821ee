"""What identification returns: one estimate per parameter, one result per group."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import pandas as pd
from scipy import stats

#: the groups, in the order they are identified and written
GROUPS = ("gas", "friction", "blowoff", "cvv", "cvv_response", "sv10", "oil")

#: confidence level of every interval written
CONFIDENCE = 0.95

# What an estimate's count ``n`` counts (``Estimate.n_of``): the units its standard error and
# degrees of freedom rest on, a plural noun each. The groups count different things (a gas
# fit over 16 000 readings, an opening pressure from 2 knees), and a bare "n" next to another
# says nothing of which value rests on more.
#: the DAQ samples of one channel a fit's residuals are taken at
SAMPLES = "samples"
#: the gas-side pressure readings of the gas fit: every ``_gas.DECIMATE``-th sample of each
#: accumulator's gas channel (two channels: up to two readings a sample)
GAS_READINGS = "gas-pressure readings"
#: the analysis' steady F–V points (one per constant-velocity region of a sweep)
FV_POINTS = "F–V points"
#: the analysis' blow-off knees (one per direction, CVV current and accumulator selection)
KNEES = "knees"
#: the analysis' resolved breakaways (one per stroke started from rest)
BREAKAWAYS = "breakaways"
#: the analysis' constant-velocity regions of the friction table
REGIONS = "constant-velocity regions"
#: the CVV currents an area was measured at
CVV_CURRENTS = "CVV currents"
#: CVV current switches inside a constant-velocity stroke
CVV_STEPS = "CVV steps"
#: SV10 valves opened under a pressure drop whose transient follows the valve law
SV10_OPENINGS = "SV10 openings"
#: each count's short form for the console's table (80 columns: "16630 gas-pressure readings"
#: would not fit beside the value, SE, interval and nominal); the CLI spells out under the
#: table the ones it used
N_OF_SHORT = {
    SAMPLES: "smp",
    GAS_READINGS: "rdg",
    FV_POINTS: "pts",
    KNEES: "knees",
    BREAKAWAYS: "brk",
    REGIONS: "reg",
    CVV_CURRENTS: "cur",
    CVV_STEPS: "steps",
    SV10_OPENINGS: "open",
}
#: the count of a parameter left at its nominal value (``Undetermined``): n = 0, no
#: observation of these runs went into it
NOMINAL_N_OF = "none used (nominal)"


@dataclass(frozen=True)
class Estimate:
    """One identified parameter (a ``StrutParams`` field), with its uncertainty.

    ``se``: standard error; ``low``/``high``: the 95 % interval value ± t(0.975, dof)·se (NaN
    when the spread is unknown, ``note`` says why); ``runs``: the run files it came from;
    ``residual``: what the fit left (RMS, units, sample count), in words; ``n``: the count
    the SE and interval rest on, ``n_of`` what it counts (a plural noun: ``SAMPLES``,
    ``FV_POINTS``, ``KNEES``, ...), so that "12 F–V points" and "16 630 gas-pressure readings"
    are not read as the same kind of n.

    ``rests_on``: the nominal constants the value is computed with that are the thesis
    prototype's, not the run's or the user's (``Run.prototype``), in words (name = value,
    source). Such a value is *derived*, not measured: the data determine another quantity (the
    oil compliance V_oil/β, the blow-off opening pressure) and the value is that quantity
    converted with a number nobody measured on this strut. It has no SE and no interval (the
    prototype value's own uncertainty is unknown), its ``status`` says "derived", and the
    quantity the data do determine is an estimate of its own beside it.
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
    n_of: str
    note: str = ""
    rests_on: tuple[str, ...] = ()

    @property
    def status(self) -> str:
        """ "identified" (from the data, with the run's or the user's constants) or "derived"
        (converted with a thesis prototype value, ``rests_on``)."""
        return "derived" if self.rests_on else "identified"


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


def derived(estimate: Estimate, rests_on: Sequence[str], conditional: str) -> Estimate:
    """``estimate`` as a value derived with the thesis prototype constants ``rests_on``
    (``Estimate``): its SE and interval dropped, ``conditional`` (what they would be were those
    constants exact) and what to give for a measured value said in its note."""
    if not rests_on:
        return estimate
    note = f"derived, not measured: rests on {'; '.join(rests_on)}; {conditional}" + (
        f"; {estimate.note}" if estimate.note else ""
    )
    return replace(
        estimate,
        se=math.nan,
        low=math.nan,
        high=math.nan,
        note=note,
        rests_on=tuple(rests_on),
    )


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

"""One recorded run in, every characteristic out: ``analyze_run`` (no files, no printing).

Order of the work (each step's method is in its module): clipped readings out and channels
aligned for their filter delays and the velocity (``conditioning``), constant-velocity regions
(``regions``), friction, F–V points at the valve-flow velocity (``fv``), blow-off and flutter
(``characteristics``), the reference model driven by the measurement and its error figures
(``model_comparison``), spring curves
and force–displacement loops.

A run too long to hold whole is analysed block by block with ``analyze_in_blocks``
(``characterise_in_blocks``: regions, F–V points, blow-off, friction, force–displacement
loops, the spring table, the model comparison, gaps, every finding and the samples the
overview and residual figures draw, equal to ``analyze_run``'s, in memory of one block and
the result tables; the spring table's per-bin median goes through a scratch file,
``spring_stream``); the sine steps, the loops figure and the samples of ``--mat`` still need
the whole run.

Everything the reader must know about the data (gaps, missing channels, an aborted run,
disagreements between data and markers, fallbacks) is collected as ``Finding``s in
``Analysis.findings``; the report shows them first.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from rigctl.analysis import characteristics as C
from rigctl.analysis import model_comparison as M
from rigctl.analysis import sine as S
from rigctl.analysis._ripple import RippleLine
from rigctl.analysis.conditioning import (
    DEFAULT_VELOCITY_BANDWIDTH_HZ,
    Kinematics,
    clipped_finding,
    condition_channels,
    kinematics,
)
from rigctl.analysis.constants import Constant, Constants, RigFile, resolve_constants
from rigctl.analysis.conventions import read_signs, segments_to_rigctl, to_rigctl
from rigctl.analysis.findings import Finding, demote, iter_rows
from rigctl.analysis.force_scale import (
    RegionSlope,
    force_scale_check,
    region_slopes,
)
from rigctl.analysis.friction_drift import friction_repeats
from rigctl.analysis.fv import (
    RestReading,
    accumulator_check,
    attach_temperature,
    direction_check,
    forgive_current_offset,
    fv_points,
    pressure_lines,
    repeat_scatter,
    rest_drops,
    rest_offset_check,
    tracking_findings,
    velocity_scale,
)
from rigctl.analysis.headline import (
    Headline,
    ThermalTime,
    headline,
    spring_rate_findings,
    spring_rates,
)
from rigctl.analysis.regions import (
    CvvSettling,
    RegionSettings,
    _stroke_mask,
    current_level_noise,
    end_of_control,
    find_regions_two_pass,
    match_segments,
    measurement_mask,
    plateaus_outside_phase,
    region_explainer,
    velocity_ripple,
)
from rigctl.analysis.rest import GasRest, ValveHistory, check_charge, gas_rests
from rigctl.analysis.spring_stream import SpringStream
from rigctl.errors import AnalysisError
from rigctl.model.params import StrutParams
from rigctl.recording.schema import FLAG_DROPOUT, FLAG_LIMIT, PRESSURE_FIELDS

#: fewest samples worth analysing (one differentiator window and a margin)
MIN_SAMPLES = 100
#: list at most this many individual gaps; the rest are summarised
MAX_LISTED_GAPS = 10
#: the headline's reference velocities [m/s] unless the user names others (a spread over the
#: thesis' 0.05-1 m/s test range, fig. 4.7)
REFERENCE_VELOCITIES_M_S = (0.05, 0.1, 0.3, 0.5, 1.0)

Progress = Callable[[str], None]

#: samples drawn per time series of the run's overview and residual figures: every s-th,
#: s = n // DRAWN_POINTS (drawing only, every number uses every sample; as many as
#: ``plots.analysis.MAX_POINTS`` per line of the other figures)
DRAWN_POINTS = 20_000


def drawn_stride(n: int) -> int:
    """The step s of the samples drawn of a run of ``n`` samples (``DRAWN_POINTS``)."""
    return max(1, n // DRAWN_POINTS)


@dataclass
class Drawn:
    """The samples the run's overview and residual figures draw: every ``drawn_stride``-th of
    time, conditioned displacement, velocity and, with the model, measured - model force
    where scored (NaN elsewhere)."""

    time_s: np.ndarray
    displacement: np.ndarray
    velocity: np.ndarray
    residual: np.ndarray | None


#: ``AnalysisOptions.bandwidth_source`` of rigctl's own default (it alone gives way to a slow
#: DAQ rate: ``effective_bandwidth``)
DEFAULT_BANDWIDTH_SOURCE = "rigctl default"


@dataclass
class AnalysisOptions:
    """How to analyse. Physical constants are not options: they come from the run's records or
    ``rig_file`` (``rigctl.analysis.constants``)."""

    bandwidth_hz: float = DEFAULT_VELOCITY_BANDWIDTH_HZ
    regions: RegionSettings = field(default_factory=RegionSettings)
    model: bool = True
    #: gas-charge record text (JSON) and where it came from
    charge_record: str | None = None
    charge_source: str = ""
    #: the rig file the user named (``--rig FILE``); it wins over the run's records
    rig_file: RigFile | None = None
    #: a parameter file (``--params FILE``); its values win over the model of the run/rig file
    params_file: str | None = None
    #: where ``bandwidth_hz`` came from (the provenance table says)
    bandwidth_source: str = DEFAULT_BANDWIDTH_SOURCE
    #: velocities [m/s] of the headline's force table, and where they came from
    reference_velocities_m_s: tuple[float, ...] = REFERENCE_VELOCITIES_M_S
    reference_source: str = "rigctl default"
    #: CVV currents [A] the F–V figure shows (nearest measured level); None: all
    plot_currents_A: tuple[float, ...] | None = None


@dataclass
class Analysis:
    """Everything ``analyze_run`` found. Tables are pandas frames in SI units."""

    path: Path | None
    samples: pd.DataFrame
    segments: pd.DataFrame
    metadata: dict[str, dict[str, str]]
    rate_hz: float
    piston_area_m2: float
    constants: Constants
    headline: Headline
    plot_currents_A: tuple[float, ...] | None
    kinematics: Kinematics
    regions: pd.DataFrame
    fv: pd.DataFrame
    blowoff: pd.DataFrame
    friction: pd.DataFrame
    friction_summary: pd.DataFrame
    spring: pd.DataFrame
    loops: pd.DataFrame
    comparison: pd.DataFrame | None
    model: M.ModelRun | None
    model_fv: np.ndarray | None
    findings: list[Finding]
    gaps: pd.DataFrame
    timings_s: dict[str, float] = field(default_factory=dict)
    #: one row per onset of motion (``characteristics.breakaway_peaks``): the breakaways the
    #: static friction is the median of
    breakaways: pd.DataFrame = field(
        default_factory=lambda: pd.DataFrame(columns=C.BREAKAWAY_COLUMNS)
    )
    #: each accumulator's gas reading at every rest (``rest.gas_rests``): what the charge
    #: drift (``rest.charge_drift``) is read from
    gas_rests: list[GasRest] = field(default_factory=list)
    #: sinusoidal tests (``analysis.sine``); None when the run has no sine motion
    sine: S.SineResult | None = None
    #: the samples the figures draw, when gathered in blocks (None: from ``samples``)
    drawn: Drawn | None = None
    #: read in blocks (``analyze_in_blocks``): ``samples`` is empty, the model's outputs
    #: per sample are not kept; the run's sample count and duration [s]
    in_blocks: bool = False
    run_samples: int = 0
    run_duration_s: float = math.nan

    @property
    def n_samples(self) -> int:
        """The run's samples analysed."""
        return self.run_samples if self.in_blocks else len(self.samples)

    @property
    def duration_s(self) -> float:
        """``time_s`` of the run's last sample (NaN without samples)."""
        if self.in_blocks:
            return self.run_duration_s
        return float(self.samples["time_s"].iat[-1]) if len(self.samples) else math.nan

    def traces(self) -> Drawn:
        """The samples the overview and residual figures draw (``Drawn``)."""
        if self.drawn is not None:
            return self.drawn
        s = drawn_stride(len(self.samples))
        force = self.samples["force"].to_numpy()[::s]
        return Drawn(
            time_s=self.samples["time_s"].to_numpy()[::s],
            displacement=self.samples["displacement"].to_numpy()[::s],
            velocity=self.kinematics.velocity[::s],
            residual=np.where(self.model.scored[::s], force - self.model.force[::s], np.nan)
            if self.model is not None
            else None,
        )

    @property
    def warnings(self) -> list[Finding]:
        return [f for f in self.findings if f.severity == "warning"]

    def tables(self) -> dict[str, pd.DataFrame]:
        """The CSV tables by file stem."""
        out = {
            "fv": self.fv,
            "regions": self.regions,
            "blowoff": self.blowoff,
            "friction": self.friction,
            "friction_summary": self.friction_summary,
            "breakaways": self.breakaways,
            "spring": self.spring,
            "loops": self.loops,
            "findings": findings_table(self.findings),
            "headline_fv": self.headline.fv,
            "spring_rate": self.headline.spring,
            "constants": pd.DataFrame(
                self.constants.table_rows(), columns=["name", "value", "unit", "source", "used_for"]
            ),
        }
        if self.comparison is not None:
            out["comparison"] = self.comparison
        if self.sine is not None:
            out |= self.sine.tables()
        return out


def findings_table(findings: list[Finding]) -> pd.DataFrame:
    return pd.DataFrame(
        [
            {"severity": f.severity, "topic": f.topic, "t_s": f.t_s, "message": f.message}
            for f in findings
        ],
        columns=["severity", "topic", "t_s", "message"],
    )


def valve_open_states(
    samples: pd.DataFrame, metadata: dict[str, dict[str, str]]
) -> tuple[pd.DataFrame, Finding | None]:
    """Samples whose ``valve1``/``valve2`` are the *open* states (True = accumulator connected).

    The recording stores the SV10 coil commands (schema: 1 = energised; the run's
    ``conventions.valve_samples`` says so): valve 1 is normally open, so open = not energised;
    valve 2 is normally closed, so open = energised. The coil values are kept as
    ``valve1_coil``/``valve2_coil``. A run whose conventions record says the samples already
    hold open states is taken as it is.
    """
    convention = metadata.get("conventions", {}).get("valve_samples", "")
    c1 = samples["valve1"].to_numpy()
    c2 = samples["valve2"].to_numpy()
    if convention and "energised" not in convention and "open" in convention:
        return samples.assign(valve1=c1.astype(bool), valve2=c2.astype(bool)), None
    note = None
    if not convention:
        note = Finding(
            "info",
            "recording",
            "no valve convention recorded: sample valve1/valve2 read as SV10 coil commands "
            "(1 = energised), as the sample schema defines them",
        )
    return (
        samples.assign(valve1=c1 == 0, valve2=c2 != 0, valve1_coil=c1, valve2_coil=c2),
        note,
    )


def planned_segments(metadata: dict[str, dict[str, str]]) -> int | None:
    """The plan's segment count from the run's ``procedure`` record (None when not recorded)."""
    try:
        value = int(metadata.get("procedure", {}).get("segments", ""))
    except ValueError:
        return None
    return value if value >= 0 else None


def normalise_segments(segments: pd.DataFrame | None) -> pd.DataFrame:
    """Segments with ``nominal_velocity_m_s`` (the record may call it ``velocity_m_s``), and
    an end for every segment whose end marker is missing but whose successor started: the
    runner starts a segment where the last one ended, so it ended at its successor's start
    (``end_inferred`` True; ``_plan_findings`` says so). A segment nothing followed keeps no
    end: the run ended inside it."""
    if segments is None:
        return pd.DataFrame()
    seg = segments.copy()
    if "nominal_velocity_m_s" not in seg.columns and "velocity_m_s" in seg.columns:
        seg["nominal_velocity_m_s"] = seg["velocity_m_s"]
    for col, default in (("kind", ""), ("label", ""), ("group", ""), ("repeat", -1)):
        if col not in seg.columns:
            seg[col] = default
    if len(seg) and {"t_start_s", "t_end_s"} <= set(seg.columns):
        start = seg["t_start_s"].to_numpy(dtype=float)
        end = seg["t_end_s"].to_numpy(dtype=float)
        following = np.r_[start[1:], np.nan]
        inferred = ~np.isfinite(end) & np.isfinite(following) & (following >= start)
        seg["t_end_s"] = np.where(inferred, following, end)
        seg["end_inferred"] = inferred
    return seg


def run_findings(
    samples: pd.DataFrame,
    segments: pd.DataFrame,
    events: pd.DataFrame | None,
    gaps: pd.DataFrame | None,
    reader_warnings: list[str],
    planned_segments: int | None = None,
) -> list[Finding]:
    """What the data itself says about its completeness: gaps, dropouts, aborts, and how much of
    the plan ran (``planned_segments``: the procedure record's segment count; a run killed and
    recovered has segment records only for those that started)."""
    dropouts = None
    if "flags" in samples.columns:
        dropouts = int(((samples["flags"].to_numpy() & FLAG_DROPOUT) != 0).sum())
    return counted_run_findings(
        len(samples), dropouts, segments, events, gaps, reader_warnings, planned_segments
    )


def counted_run_findings(
    n: int,
    dropouts: int | None,
    segments: pd.DataFrame,
    events: pd.DataFrame | None,
    gaps: pd.DataFrame | None,
    reader_warnings: list[str],
    planned_segments: int | None = None,
) -> list[Finding]:
    """``run_findings`` from the run's sample count ``n`` and its samples flagged dropout
    (None: the run has no flags channel), as a run read in blocks counts them
    (``SampleTally``)."""
    out: list[Finding] = [Finding("warning", "recording", w) for w in reader_warnings]
    if gaps is not None and len(gaps):
        lost = int(gaps["missing"].clip(lower=0).sum()) if "missing" in gaps.columns else 0
        out.append(
            Finding(
                "warning",
                "gap",
                f"{len(gaps)} gap(s) in the sample sequence, {lost} samples lost "
                f"({100.0 * lost / max(n + lost, 1):.3g} %): no velocity, region or loop spans a "
                "gap",
            )
        )
        for r in gaps.head(MAX_LISTED_GAPS).itertuples(index=False):
            out.append(
                Finding(
                    "warning",
                    "gap",
                    f"gap after t = {float(getattr(r, 't_s', math.nan)):.4f} s: "
                    f"{int(getattr(r, 'missing', 0))} samples missing",
                    float(getattr(r, "t_s", math.nan)),
                )
            )
    if dropouts:
        out.append(Finding("warning", "channel", f"{dropouts} samples flagged sensor dropout"))
    if events is not None and len(events) and "kind" in events.columns:
        for r in iter_rows(events):
            kind = str(getattr(r, "kind", ""))
            if kind in ("abort", "limit", "fault"):
                out.append(
                    Finding(
                        "warning",
                        "run",
                        f"{kind} at t = {float(getattr(r, 't_s', math.nan)):.3f} s: "
                        f"{getattr(r, 'message', '')}",
                        float(getattr(r, "t_s", math.nan)),
                    )
                )
    out += _plan_findings(segments, planned_segments)
    return out


def _plan_findings(segments: pd.DataFrame, planned: int | None) -> list[Finding]:
    """How much of the plan ran: segments never started, and the one the run ended in."""
    started = len(segments)
    unfinished = pd.DataFrame()
    if started and "t_end_s" in segments.columns:
        unfinished = segments[~np.isfinite(segments["t_end_s"].to_numpy(dtype=float))]
    never = planned - started if planned is not None and planned > started else 0
    inferred = int(segments["end_inferred"].sum()) if "end_inferred" in segments.columns else 0
    said = (
        [
            Finding(
                "warning",
                "run",
                f"{inferred} segment(s) have no end marker: each is taken to end where the next "
                "one started (the runner starts a segment where the last ended)",
            )
        ]
        if inferred
        else []
    )
    if not len(unfinished) and not never:
        return said
    parts = []
    if len(unfinished):
        first = unfinished.iloc[0]
        parts.append(
            f"the run ended inside segment {int(first.get('index', -1))} "
            f"({first.get('label', '')}): {len(unfinished)} segment(s) started and not finished"
        )
    if planned is not None:
        parts.append(
            f"{never} of {planned} planned segments never ran"
            + (f" (the last recorded is #{_last_index(segments)})" if started else "")
        )
    else:
        parts.append("the run records no planned segment count (procedure record)")
    return [
        *said,
        Finding("warning", "run", "; ".join(parts) + "; the analysis covers what was recorded"),
    ]


def _last_index(segments: pd.DataFrame) -> int:
    if "index" in segments.columns and len(segments):
        return int(pd.to_numeric(segments["index"], errors="coerce").max())
    return len(segments) - 1


def sensor_findings(
    samples: pd.DataFrame,
    present: frozenset[str] | None,
    rate_hz: float = 0.0,
    ranges: dict[str, tuple[float, float]] | None = None,
) -> list[Finding]:
    """Channels lost or partly missing. A channel NaN throughout is a warning (a sensor lost)
    unless ``present`` (``rigctl.analysis.constants``) says no sensor is fitted there. With
    ``rate_hz``, the steps of the DAQ clock off its period where the sample counter ran on; a
    noisy channel stopped at its largest value below its range (``ranges``) (``SampleTally``)."""
    tally = SampleTally(ranges=dict(ranges or {}), rate_hz=rate_hz)
    tally.add(samples)
    return tally.sensor_findings(present)


#: the channels whose loss ``sensor_findings`` reports
CHECKED_CHANNELS = ("displacement", "force", *PRESSURE_FIELDS)


#: a noisy channel reading its largest value this many times has saturated there (noise alone
#: reaches a 16-bit ADC's top code of a run once or a few times) ...
SATURATED_READINGS = 20
#: ... when it reads it this many times in a row somewhere: a saturated sensor stays at its
#: value while the signal is beyond it, whereas noise about a dwell at the channel's largest
#: position touches the top code now and then (k times in a row with probability p^k, p the
#: share of top-code readings there, under ½ for noise of an LSB or more: an independent run
#: read one top code 20 times over five dwells, never 10 in a row)
SATURATED_RUN = 10
#: whether a channel is noisy is read from this many samples of each block added
NOISE_PROBE = 20_000


@dataclass
class SampleTally:
    """What the findings about the data need of every recorded sample, summed over the run's
    samples given in order, a block at a time (``add``): their count, those flagged dropout,
    and per checked channel the NaN readings and the time of the first; per channel with a
    sensor range (``ranges``), the readings clipped at its ends (``conditioning``'s rule) and
    the time of the first."""

    ranges: dict[str, tuple[float, float]] = field(default_factory=dict)
    n: int = 0
    dropouts: int | None = None
    columns: tuple[str, ...] | None = None
    nan: dict[str, int] = field(default_factory=dict)
    first_nan_s: dict[str, float] = field(default_factory=dict)
    clipped: dict[str, int] = field(default_factory=dict)
    #: of ``clipped``, the readings at the low end of the range
    clipped_low: dict[str, int] = field(default_factory=dict)
    first_clipped_s: dict[str, float] = field(default_factory=dict)
    #: the DAQ rate [Hz] the clock's steps are judged by (0: not judged)
    rate_hz: float = 0.0
    #: steps of the DAQ time off the period by more than conditioning.PERIOD_TOLERANCE where
    #: the sample counter went on by one (the clock's, not lost samples), the largest [s]
    #: signed, the time of the first; and Σ(Δt − period)² [ns²] over the steps with the counter
    #: on by one, and their count (their rms: the time stamps' jitter)
    clock_steps: int = 0
    largest_clock_step_s: float = 0.0
    first_clock_step_s: float = math.nan
    _last: tuple[int, int] | None = None
    _jitter_ss: float = 0.0
    _jitter_n: int = 0
    #: per sensor channel: its largest reading, how many readings equal it, the time of the
    #: first, the longest run of consecutive readings at it and the run the last block ended
    #: in; and whether its readings are noisy anywhere (second differences with a spread): a
    #: noisy channel that reads its largest value many times, many in a row, has stopped there
    top: dict[str, tuple[float, int, float, int, int]] = field(default_factory=dict)
    noisy: set[str] = field(default_factory=set)

    def add(self, samples: pd.DataFrame) -> None:
        """The next samples of the run (recorded values, before conditioning)."""
        from rigctl.analysis.conditioning import CLIP_FRACTION, SENSOR_CHANNELS

        if self.columns is None:
            self.columns = tuple(samples.columns)
        self.n += len(samples)
        if self.rate_hz > 0 and {"daq_time_ns", "seq"} <= set(samples.columns) and len(samples):
            self._add_clock(samples)
        if "flags" in samples.columns:
            drop = (samples["flags"].to_numpy() & FLAG_DROPOUT) != 0
            self.dropouts = (self.dropouts or 0) + int(drop.sum())
        t = samples["time_s"].to_numpy() if "time_s" in samples.columns else None
        for name in CHECKED_CHANNELS:
            if name in samples.columns:
                bad = ~np.isfinite(samples[name].to_numpy(dtype=float))
                self._count(self.nan, self.first_nan_s, name, bad, t)
        for name in SENSOR_CHANNELS:
            if name in samples.columns:
                self._add_top(name, samples[name].to_numpy(dtype=float), t)
            if name in samples.columns and name in self.ranges:
                lo, hi = self.ranges[name]
                y = samples[name].to_numpy(dtype=float)
                margin = CLIP_FRACTION * (hi - lo)
                at_low = np.isfinite(y) & (y <= lo + margin)
                hit = at_low | (np.isfinite(y) & (y >= hi - margin))
                self._count(self.clipped, self.first_clipped_s, name, hit, t)
                self.clipped_low[name] = self.clipped_low.get(name, 0) + int(at_low.sum())

    def _add_top(self, name: str, y: np.ndarray, t: np.ndarray | None) -> None:
        """Track the channel's largest reading and its count (``top``, ``noisy``)."""
        finite = y[np.isfinite(y)]
        if finite.size < 3:
            return
        if name not in self.noisy:
            # noise shows in the second differences of any stretch (a ramp or a hold has
            # none): the first NOISE_PROBE samples of the block tell
            d2 = np.diff(finite[:NOISE_PROBE], 2)
            if d2.size and float(np.median(np.abs(d2 - np.median(d2)))) > 0:
                self.noisy.add(name)
        m = float(finite.max())
        at = y == m
        first = float(t[np.argmax(at)]) if t is not None else math.nan
        # the runs of readings at the top, from their indices (a few among millions)
        idx = np.flatnonzero(at)
        cut = np.flatnonzero(np.diff(idx) != 1)
        lengths = idx[np.r_[cut, idx.size - 1]] - idx[np.r_[0, cut + 1]] + 1
        trailing = int(lengths[-1]) if idx[-1] == at.size - 1 else 0
        old = self.top.get(name)
        if old is None or m > old[0]:
            self.top[name] = (m, int(at.sum()), first, int(lengths.max()), trailing)
        elif m == old[0]:
            # a run at the top that the last block ended in goes on into this one
            joined = old[4] + int(lengths[0]) if at[0] else 0
            if trailing == at.size:  # the whole block at the top
                trailing = old[4] + at.size
            longest = max(old[3], int(lengths.max()), joined)
            self.top[name] = (m, old[1] + int(at.sum()), old[2], longest, trailing)
        elif old is not None:
            self.top[name] = (*old[:4], 0)  # the last block's run at the top ended

    def saturation_findings(self) -> list[Finding]:
        """A noisy channel (``noisy``) that reads its largest value ``SATURATED_READINGS`` times
        or more, ``SATURATED_RUN`` of them in a row somewhere, has stopped there: a sensor or
        its amplifier saturating (below its declared
        range, which the clipping check covers). A warning: the regions where it saturates have
        a flat reading, their forces are wrong and their points are only as good as their
        statuses say (the readings are not left out: a saturation level below the range is
        known only at the end of the run)."""
        out = []
        for name, (value, k, first, longest, _) in self.top.items():
            if name not in self.noisy or k < SATURATED_READINGS or longest < SATURATED_RUN:
                continue
            lo, hi = self.ranges.get(name, (math.nan, math.nan))
            if math.isfinite(hi) and value >= hi - 1e-3 * (hi - lo):
                continue  # at the declared range's end: the clipping check says it
            declared = f" (its declared range ends at {hi:g})" if math.isfinite(hi) else ""
            out.append(
                Finding(
                    "warning",
                    "channel",
                    f"{name}: {k} readings at its largest value {value:g}{declared}, first at "
                    f"t = {first:.3f} s, where its noise stops: a sensor or its amplifier "
                    "saturating there. Whatever rests on those readings (the forces and "
                    "points of the regions that reach it) is wrong: check the transducer's "
                    "range and its amplifier's",
                    first,
                )
            )
        return out

    def _add_clock(self, samples: pd.DataFrame) -> None:
        """Count the clock's steps off its period (the counter going on by one)."""
        from rigctl.analysis.conditioning import PERIOD_TOLERANCE

        t = samples["daq_time_ns"].to_numpy(dtype=np.int64)
        seq = samples["seq"].to_numpy().astype(np.uint32)
        if self._last is not None:
            t = np.r_[self._last[0], t]
            seq = np.r_[np.uint32(self._last[1]), seq]
        self._last = (int(t[-1]), int(seq[-1]))
        if t.size < 2:
            return
        period = 1e9 / self.rate_hz
        dt = np.diff(t).astype(float)
        on = np.diff(seq) == 1
        off = on & (np.abs(dt - period) > PERIOD_TOLERANCE * period)
        self._jitter_ss += float(np.sum((dt[on] - period) ** 2))
        self._jitter_n += int(on.sum())
        k = int(off.sum())
        if not k:
            return
        self.clock_steps += k
        worst = float((dt[off] - period)[np.argmax(np.abs(dt[off] - period))]) / 1e9
        if abs(worst) > abs(self.largest_clock_step_s):
            self.largest_clock_step_s = worst
        if not math.isfinite(self.first_clock_step_s) and "time_s" in samples.columns:
            times = samples["time_s"].to_numpy(dtype=float)
            where = int(np.argmax(off)) - (1 if len(times) < t.size else 0)
            self.first_clock_step_s = float(times[max(where, 0)])

    def clock_findings(self) -> list[Finding]:
        """What the clock's steps off its period mean (``add``): each ends a contiguous block,
        so no velocity or region spans it; many small ones are a logger's jittering time
        stamps, a few large ones a clock that was set while the counter ran on."""
        from rigctl.analysis.conditioning import PERIOD_TOLERANCE

        k = self.clock_steps
        if not k:
            return []
        rms = math.sqrt(self._jitter_ss / self._jitter_n) if self._jitter_n else 0.0
        share = k / max(self.n - 1, 1)
        what = (
            f"time stamps that jitter ({rms / 1e3:.3g} µs rms about the period): if the "
            "logger samples at a fixed rate and only its time stamps "
            "jitter, import it with [time] rate_Hz instead of its time column"
            if share > 0.01
            else "a clock set or stepped while the sample counter ran on (no sample was lost)"
        )
        return [
            Finding(
                "warning",
                "gap",
                f"{k} step(s) of the DAQ time off its period ({1e3 / self.rate_hz:.4g} ms) by "
                f"more than {PERIOD_TOLERANCE:.0%} where the sample counter went on by one "
                f"({share:.2%} of the steps; the largest {self.largest_clock_step_s * 1e3:+.4g} "
                f"ms, the first at t = {self.first_clock_step_s:.3f} s): {what}. Each ends a "
                "contiguous block: no velocity, region or loop spans one",
                self.first_clock_step_s if math.isfinite(self.first_clock_step_s) else None,
            )
        ]

    @staticmethod
    def _count(
        counts: dict[str, int],
        first: dict[str, float],
        name: str,
        hit: np.ndarray,
        t: np.ndarray | None,
    ) -> None:
        k = int(hit.sum())
        counts[name] = counts.get(name, 0) + k
        if k and name not in first and t is not None:
            first[name] = float(t[np.argmax(hit)])

    def sensor_findings(self, present: frozenset[str] | None) -> list[Finding]:
        """``sensor_findings`` of the samples added."""
        out: list[Finding] = []
        n = self.n
        for name in CHECKED_CHANNELS:
            if self.columns is None or name not in self.columns:
                out.append(Finding("warning", "channel", f"{name}: not recorded"))
                continue
            k = self.nan.get(name, 0)
            if present is not None and name not in present:
                if k < n:
                    out.append(
                        Finding(
                            "warning",
                            "channel",
                            f"{name}: declared not fitted, yet {n - k} samples hold values; "
                            "they are not used",
                        )
                    )
                else:
                    out.append(
                        Finding(
                            "info",
                            "channel",
                            f"{name}: no sensor fitted (the run's calibration record says so; "
                            "an imported run's: no such column in its source)",
                        )
                    )
            elif k == n and n:
                out.append(
                    Finding("warning", "channel", f"{name}: missing for the whole run (NaN)")
                )
            elif k:
                first = self.first_nan_s[name]
                out.append(
                    Finding(
                        "warning",
                        "channel",
                        f"{name}: {k} samples NaN ({100.0 * k / n:.3g} %), first at "
                        f"t = {first:.3f} s; those samples are left out",
                        first,
                    )
                )
        return out + self.clock_findings() + self.saturation_findings()

    def conditioning_findings(self, filters: dict[str, tuple[float, int]]) -> list[Finding]:
        """The findings of ``conditioning.condition_channels`` over the samples added: the
        readings clipped per channel, then the channels advanced by their filter delay."""
        from rigctl.analysis.conditioning import SENSOR_CHANNELS, butterworth_group_delay_s

        out: list[Finding] = []
        delays: list[str] = []
        for name in SENSOR_CHANNELS:
            if self.columns is None or name not in self.columns:
                continue
            k = self.clipped.get(name, 0)
            if name in self.ranges and k:
                out.append(
                    clipped_finding(
                        name,
                        k,
                        self.ranges[name],
                        self.first_clipped_s[name],
                        self.clipped_low.get(name, 0),
                    )
                )
            if name in filters:
                fc, order = filters[name]
                delay = butterworth_group_delay_s(fc, int(order))
                delays.append(f"{name} {delay * 1e3:.2f} ms")
        if delays:
            out.append(
                Finding(
                    "info",
                    "channel",
                    "channels advanced by their filter's group delay: " + ", ".join(delays),
                )
            )
        return out


def _stamp_time_base(
    samples: pd.DataFrame, consts: Constants
) -> tuple[pd.DataFrame, list[Finding]]:
    """The samples on the sample counter's time base where their DAQ time stamps jitter about
    a uniform clock (``timebase.stamp_time_base``: ``daq_time_ns`` and ``time_s`` replaced, on
    the same origin as the segment markers'), with the finding that says so; else as they are."""
    from rigctl.analysis.timebase import stamp_time_base

    t_ns = samples["daq_time_ns"].to_numpy()
    tb = stamp_time_base(t_ns, samples["seq"].to_numpy(), consts.rate_hz)
    if tb is None:
        return samples, []
    t0 = int(t_ns[0]) - round(float(samples["time_s"].iloc[0]) * 1e9)
    samples = samples.assign(daq_time_ns=tb.time_ns, time_s=(tb.time_ns - t0) * 1e-9)
    source = next((c.source for c in consts.table if c.name == "daq_rate"), "the run")
    return samples, [Finding("info", "gap", tb.describe(source), None)]


def analyze_samples(
    samples: pd.DataFrame,
    segments: pd.DataFrame | None,
    metadata: dict[str, dict[str, str]],
    *,
    events: pd.DataFrame | None = None,
    commands: pd.DataFrame | None = None,
    gaps: pd.DataFrame | None = None,
    reader_warnings: list[str] | None = None,
    path: Path | None = None,
    options: AnalysisOptions | None = None,
    progress: Progress | None = None,
    conditions: pd.DataFrame | None = None,
) -> Analysis:
    """The analysis of already loaded tables (``analyze_run`` loads them from a file)."""
    return _analyze(
        [samples],
        segments,
        metadata,
        events=events,
        commands=commands,
        gaps=gaps,
        reader_warnings=reader_warnings,
        path=path,
        options=options,
        progress=progress,
        conditions=conditions,
    )


class _Beside:
    """One call run on a thread of its own beside the caller's work: ``start(fn, *args)``,
    ``result()`` waits for it (and raises what it raised). Leaving the ``with`` waits for a
    call still running: no thread outlives the analysis, also when the analysis fails."""

    def __init__(self) -> None:
        self._pool: Any = None
        self._future: Any = None

    def __enter__(self) -> _Beside:
        return self

    def __exit__(self, *exc: object) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True)

    def start(self, fn: Callable[..., Any], *args: Any) -> None:
        from concurrent.futures import ThreadPoolExecutor

        self._pool = ThreadPoolExecutor(1, thread_name_prefix="rigctl-model")
        self._future = self._pool.submit(fn, *args)

    def result(self) -> Any:
        if self._future is None:
            raise RuntimeError("nothing was started beside")
        return self._future.result()


def _analyze(held: list[pd.DataFrame], *args: Any, **kwargs: Any) -> Analysis:
    """``analyze_samples`` of the one table in ``held``, taken out of it: when the caller keeps
    no other reference (``analyze_run``), the recorded channels are freed as soon as their
    conditioned copies exist (for an hour at 2 kHz, 58 MB a channel)."""
    with _Beside() as beside:
        return _analyze_beside(beside, held, *args, **kwargs)


def _analyze_beside(
    beside: _Beside,
    held: list[pd.DataFrame],
    segments: pd.DataFrame | None,
    metadata: dict[str, dict[str, str]],
    *,
    events: pd.DataFrame | None = None,
    commands: pd.DataFrame | None = None,
    gaps: pd.DataFrame | None = None,
    reader_warnings: list[str] | None = None,
    path: Path | None = None,
    options: AnalysisOptions | None = None,
    progress: Progress | None = None,
    conditions: pd.DataFrame | None = None,
) -> Analysis:
    """``_analyze``, the reference model driven ``beside`` the regions and characteristics."""
    import time

    samples = held.pop()

    opt = options or AnalysisOptions()
    say = progress or (lambda _step: None)
    timings: dict[str, float] = {}
    clock = time.perf_counter()

    def lap(name: str) -> None:
        nonlocal clock
        now = time.perf_counter()
        timings[name] = now - clock
        clock = now

    if len(samples) < MIN_SAMPLES:
        raise AnalysisError(
            "too few samples to analyse", file=path, value=len(samples), allowed=f">= {MIN_SAMPLES}"
        )
    for name in ("displacement", "daq_time_ns", "seq", "valve1", "valve2", "cvv_current"):
        if name not in samples.columns:
            raise AnalysisError("a required sample channel is missing", file=path, field=name)
    if not np.isfinite(samples["displacement"].to_numpy(dtype=float)).any():
        raise AnalysisError(
            "the displacement channel has no valid sample: nothing can be extracted",
            file=path,
            field="displacement",
        )
    if "time_s" not in samples.columns:
        t_ns = samples["daq_time_ns"].to_numpy()
        samples = samples.assign(time_s=(t_ns - t_ns[0]) * 1e-9)
    seg = normalise_segments(segments)
    # the displacement, force and the markers in rigctl's sign convention (refused where the
    # run's conventions record cannot be read)
    signs = read_signs(metadata, seg, path)
    samples, seg = to_rigctl(samples, signs), segments_to_rigctl(seg, signs)
    findings = run_findings(
        samples, seg, events, gaps, reader_warnings or [], planned_segments(metadata)
    )
    findings += signs.findings
    samples, note = valve_open_states(samples, metadata)
    if note is not None:
        findings.append(note)

    say("constants")
    # every constant from the run's records or the rig file named, with its source; refused
    # (AnalysisError) when a result needs one neither gives
    consts = resolve_constants(
        metadata,
        samples["daq_time_ns"].to_numpy(),
        rig_file=opt.rig_file,
        model=opt.model,
        charge_record=opt.charge_record,
        charge_source=opt.charge_source,
        params_file=opt.params_file,
        run_path=path,
        seq=samples["seq"].to_numpy(),
    )
    findings += consts.findings
    findings += [Finding("warning", "constants", text) for text in consts.skipped]
    samples, f = _stamp_time_base(samples, consts)
    findings += f
    findings += sensor_findings(samples, consts.present, consts.rate_hz, consts.ranges)
    params = consts.params
    area = consts.piston_area_m2
    rate = consts.rate_hz
    opt, f = effective_bandwidth(opt, rate)
    findings += f
    samples, f = condition_channels(
        samples,
        rate,
        filters={name: (c.cutoff_hz, c.order) for name, c in consts.filters.items()},
        ranges=consts.ranges,
    )
    findings += f
    # unknown compliance: no correction (consts.skipped says so), the piston velocity stands
    compliance = consts.oil_compliance_m3_Pa or 0.0

    say("velocity")
    kin = kinematics(samples, rate, opt.bandwidth_hz)
    lap("velocity")
    model_on = opt.model and params is not None
    has_current = bool(np.isfinite(samples["cvv_current"].to_numpy(dtype=float)).any())
    if model_on and has_current and params is not None:
        # the model is driven by the inputs alone (displacement, velocity, current, valves): it
        # runs on another core while the regions and characteristics are found (its compiled
        # loop does not hold the GIL); its findings are taken where they always were
        setup = M.ModelSetup(params, consts.params_source, dict(consts.charge.overrides))
        beside.start(M.run_model, samples, kin.velocity, kin.block, setup, rate)
    say("constant-velocity regions")
    measurable = measurement_mask(
        samples,
        seg,
        events,
        commands,
        consts.cvv_time_constant_s,
        consts.cvv_time_constant_source,
    )
    findings += measurable.findings
    if not measurable.from_markers and has_current:
        # the regions are split at levels of the measured current: say what noise set them
        levels = current_level_noise(samples["cvv_current"].to_numpy(dtype=float), rate)
        findings.append(Finding("info", "regions", levels.describe()))
    ripple = velocity_ripple(kin)
    if ripple is not None:
        findings.append(Finding("info", "regions", ripple.describe()))
    regions, _slow_kin = find_regions_two_pass(samples, kin, opt.regions, measurable, ripple)
    say("sine cycles")
    sine = S.analyze_sine(
        samples,
        seg,
        kin.velocity,
        conditions,
        controlled_until_s=measurable.controlled_until_s,
        piston_area_m2=area,
    )
    if sine is not None:
        findings += sine.findings
        regions = S.without_sine_regions(regions, sine)
    regions, f = match_segments(
        regions, seg, region_explainer(samples, kin, opt.regions, measurable, ripple)
    )
    findings += f
    findings += plateaus_outside_phase(samples, kin, seg, opt.regions, measurable, ripple)
    if len(regions) == 0:
        findings.append(
            Finding("warning", "regions", "no constant-velocity region found: no F–V points")
        )
    lap("regions")

    say("friction")
    controlled = samples["time_s"].to_numpy(dtype=float) < measurable.controlled_until_s
    friction, friction_summary, f, breakaways = C.friction_and_breakaways(
        samples,
        regions,
        area,
        kin.velocity,
        controlled,
        delays_compensated=bool(consts.filters),
        fitted=consts.present,
    )
    findings += f
    say("force–velocity points")
    from rigctl.model.friction import friction_force

    friction_model = None
    if consts.friction_params is not None:
        known = consts.friction_params

        def friction_model(v: np.ndarray) -> np.ndarray:
            return friction_force(v, known)

    fv, f = fv_points(samples, regions, area, friction_model, compliance)
    findings += f
    drops = rest_drops(samples, kin.velocity, rate, _segment_starts(seg), range(len(samples)))
    offset, f = rest_offset_check(drops, area)
    findings += f + repeat_scatter(fv) + velocity_scale(fv)
    closed, f = accumulator_check(fv)
    findings += f
    reversed_, f = direction_check(fv)
    findings += f
    findings += pressure_lines(samples, kin.block, rate, area)
    scale, f = force_scale_check(
        region_slopes(samples, regions, area), area, consts.source_of("piston_area")
    )
    findings += f
    # what the checks found takes the "ok" from every row it moves, once the tables are made
    # (a knee is fitted on the points as measured, and its status says what moves it)
    faults = (reversed_, offset, closed, scale)
    say("blow-off")
    blowoff, f = C.blowoff_table(fv, area)
    findings += f
    fv, blowoff = demote(faults, "fv", fv), demote(faults, "blowoff", blowoff)
    fv = attach_temperature(fv, conditions)
    friction = demote(faults, "friction", friction)
    friction_summary = demote(faults, "friction_summary", friction_summary)
    lap("characteristics")

    model_run = None
    comparison = None
    model_fv = None
    if model_on and not has_current:
        model_on = False
        findings.append(
            Finding(
                "warning",
                "model",
                "reference model not run: the run has no CVV current (an imported run whose "
                "map gives none); the comparison is unavailable",
            )
        )
    if model_on and params is not None:
        say("reference model")
        model_run, f = beside.result()  # started when the velocity was known
        findings += f
        # what happened after the end of control is not a measurement: not scored either
        model_run.scored = model_run.scored & controlled
        findings.append(Finding("info", "model", f"model parameters: {setup.source}"))
        findings.append(Finding("info", "charge", consts.charge.summary))
        lap("model")
        model_fv = M.model_fv(fv, setup.params)
        comparison = M.comparison_table(samples, seg, fv, model_run, area)
        lap("comparison")

    say("spring and loops")
    iso = _isothermal_curves(params if model_on else None, findings)
    spring, f = C.spring_table(
        samples, regions, area, model_run.spring_force if model_run else None, iso
    )
    spring = demote(faults, "spring", spring)
    findings += f
    rests = gas_rests(
        samples, kin.velocity, rate, _segment_starts(seg), range(len(samples)), metadata
    )
    spring, f = check_charge(spring, rests)
    findings += f
    loops, f = C.loop_table(samples, seg, model_run.force if model_run else None)
    findings += f
    lap("spring_loops")
    consts.table += _setting_rows(opt)
    strokes = C.spring_strokes(samples, regions, area)
    top = headline(fv, spring, consts, opt.reference_velocities_m_s, strokes, blowoff)
    findings += spring_rate_findings(top.spring)
    return Analysis(
        path=path,
        samples=samples,
        segments=seg,
        metadata=metadata,
        rate_hz=rate,
        piston_area_m2=area,
        constants=consts,
        headline=top,
        plot_currents_A=opt.plot_currents_A,
        kinematics=kin,
        regions=regions,
        fv=fv,
        blowoff=blowoff,
        friction=friction,
        friction_summary=friction_summary,
        breakaways=breakaways,
        spring=spring,
        loops=loops,
        comparison=comparison,
        model=model_run,
        model_fv=model_fv,
        findings=findings,
        gaps=gaps if gaps is not None else pd.DataFrame(),
        timings_s=timings,
        gas_rests=rests,
        sine=sine,
    )


def _isothermal_curves(params: StrutParams | None, findings: list[Finding]) -> dict[str, Any]:
    """accumulators -> callable(displacement) -> isothermal spring force [N] (model.gas)."""
    if params is None:
        return {}
    try:
        from rigctl.model.gas import spring_curve
    except ImportError:
        findings.append(Finding("info", "model", "model spring curves unavailable"))
        return {}

    def curve(accs: Any) -> Callable[[np.ndarray], np.ndarray]:
        def fn(x: np.ndarray) -> np.ndarray:
            return _spring_force(spring_curve(params, accs, "isothermal", np.asarray(x)))

        return fn

    return {accs: curve(accs) for accs in ("1", "2", "both")}


def _spring_force(result: Any) -> np.ndarray:
    """The force array of whatever ``spring_curve`` returns (an array or a table with force)."""
    for name in ("force", "force_N"):
        if hasattr(result, name):
            return np.asarray(getattr(result, name), dtype=float)
        if isinstance(result, dict | pd.DataFrame) and name in result:
            return np.asarray(result[name], dtype=float)
    return np.asarray(result, dtype=float)


def analyze_run(
    path: str | Path, options: AnalysisOptions | None = None, progress: Progress | None = None
) -> Analysis:
    """Load ``path`` (MCAP, ``rigctl.recording.load_run``) and analyse it.

    ``RecordingError`` for an unreadable file, ``AnalysisError`` when nothing can be extracted.
    """
    from rigctl.recording import load_run

    say = progress or (lambda _step: None)
    say("loading the run")
    run = load_run(path)
    held = [run.samples]
    run.samples = run.samples.iloc[:0]  # the analysis holds the only reference to the table
    return _analyze(
        held,
        run.segments,
        run.metadata,
        events=run.events,
        commands=run.commands,
        gaps=run.gaps,
        reader_warnings=list(getattr(run, "warnings", []) or []),
        path=Path(path),
        options=options,
        progress=progress,
        conditions=run.conditions,
    )


# --- long runs in blocks ---------------------------------------------------------------------

#: residuals ``conditioning._displacement_noise`` takes whole; above, every k-th of them so that
#: about ``_NOISE_SUBSAMPLE`` are left (the same numbers as there: the same subsample)
_NOISE_WHOLE = 400_000
_NOISE_SUBSAMPLE = 200_000
#: samples read beyond each side of a block: the differentiator's half window (its edge
#: samples are fitted differently), and the delay shift of the filter alignment
_BLOCK_MARGIN_WINDOWS = 2


def block_overlap_s(consts: Constants, bandwidth_hz: float) -> float:
    """Overlap [s] on each side of a block so that its own samples are conditioned and
    differentiated as in the whole run: the slow pass' differentiator window (the longest
    one), twice, plus the largest filter delay."""
    from rigctl.analysis.conditioning import butterworth_group_delay_s, design_differentiator
    from rigctl.analysis.regions import SLOW_PASS_BANDWIDTH_FRACTION

    rate = consts.rate_hz
    slow = design_differentiator(rate, bandwidth_hz * SLOW_PASS_BANDWIDTH_FRACTION)
    delay = max(
        (butterworth_group_delay_s(c.cutoff_hz, int(c.order)) for c in consts.filters.values()),
        default=0.0,
    )
    return _BLOCK_MARGIN_WINDOWS * slow.window / rate + delay + 2.0 / rate


def streamed_noise(
    blocks: Callable[[], Iterator[Any]],
    consts: Constants,
    bandwidth_hz: float,
) -> tuple[float, float]:
    """(velocity noise [m/s], displacement noise [m]) of a whole run, as ``kinematics`` gives
    them for the run in one piece, from its samples in blocks with an overlap
    (``rigctl.recording.iter_samples``; ``blocks()`` starts a pass).

    The displacement of each block is conditioned and fitted as ``kinematics`` does; the
    residuals of its own rows are those of the whole run at the same places. The whole-run
    estimate is the MAD of every residual, or of every k-th when there are more than
    ``_NOISE_WHOLE`` (k from their number): a first pass keeps them while they are few, and
    when they turn out more, a second pass takes every k-th. Memory: at most ``_NOISE_WHOLE``
    residuals besides one block.
    """
    from rigctl.analysis.conditioning import (
        block_ids,
        condition_channels,
        design_differentiator,
        smooth_derivative,
    )

    rate = consts.rate_hz
    diff = design_differentiator(rate, bandwidth_hz)
    filters = {name: (c.cutoff_hz, c.order) for name, c in consts.filters.items()}
    ranges = {k: v for k, v in consts.ranges.items() if k == "displacement"}

    def residuals() -> Iterator[np.ndarray]:
        for block in blocks():
            samples, _ = condition_channels(block.samples, rate, filters=filters, ranges=ranges)
            x = samples["displacement"].to_numpy(dtype=float)
            t = samples["daq_time_ns"].to_numpy()
            ids = block_ids(t, samples["seq"].to_numpy(), np.isfinite(x), rate)
            smooth = smooth_derivative(x, ids, diff, 0)[block.core]
            own = x[block.core]
            yield (own - smooth)[np.isfinite(smooth)]

    kept: list[np.ndarray] = []
    count = 0
    for r in residuals():
        count += r.size
        if count <= _NOISE_WHOLE:
            kept.append(r)
        else:
            kept = []
    if count == 0:
        return 0.0, 0.0
    if count > _NOISE_WHOLE:
        step = count // _NOISE_SUBSAMPLE
        at = 0  # index of this block's first residual in the whole run's
        for r in residuals():
            first = (-at) % step
            kept.append(r[first::step])
            at += r.size
    resid = np.concatenate(kept)
    noise_x = float(1.4826 * np.median(np.abs(resid - np.median(resid))))
    return noise_x * diff.noise_gain(), noise_x


@dataclass
class BlockCharacteristics:
    """The constant-velocity regions, F–V points, blow-off, friction and model comparison of a
    whole run, computed block by block (``characterise_in_blocks``): equal to those tables of
    ``analyze_run``, in memory that holds one block of samples at a time."""

    path: Path
    constants: Constants
    #: the whole run's velocity and displacement noise (``streamed_noise``)
    noise_std_m_s: float
    displacement_noise_m: float
    #: (start, end) [s of ``time_s``] of each block, and the overlap read on each side [s]
    blocks: list[tuple[float, float]]
    overlap_s: float
    regions: pd.DataFrame
    fv: pd.DataFrame
    blowoff: pd.DataFrame
    friction: pd.DataFrame
    friction_summary: pd.DataFrame
    #: one row per onset of motion (``Analysis.breakaways``)
    breakaways: pd.DataFrame
    loops: pd.DataFrame
    #: the spring table (``spring_stream``: equal to ``characteristics.spring_table``'s)
    spring: pd.DataFrame
    #: its bins per stroke (equal to ``characteristics.spring_strokes``'), the spring rates'
    spring_strokes: pd.DataFrame
    #: each accumulator's gas reading at every rest (``Analysis.gas_rests``)
    gas_rests: list[GasRest]
    #: the model comparison (None when the model is not run: ``analyze_run`` says why)
    comparison: pd.DataFrame | None
    #: the samples the overview and residual figures draw (``Analysis.traces``)
    drawn: Drawn
    #: those of matching the regions to the segments, of friction and of the model's
    #: bridging (the other steps' are not gathered yet)
    findings: list[Finding]
    #: what the data says of itself, as ``analyze_run``'s findings begin (``run_findings``,
    #: the valve convention, the constants, ``sensor_findings``, the conditioning's), from
    #: sums over the samples (``SampleTally``); the reader's warnings are those of the blocks'
    #: reads
    data_findings: list[Finding]
    #: every finding of ``analyze_run``, in its order
    all_findings: list[Finding]
    #: the jumps of the sample counter (``Run.gaps`` of the whole read)
    gaps: pd.DataFrame
    #: most samples held at once (one block with its overlaps)
    largest_block_samples: int
    #: the run's samples and the ``time_s`` of its last
    n_samples: int = 0
    duration_s: float = math.nan
    #: the model as driven (None when not run)
    model_setup: M.ModelSetup | None = None


#: a block is at least this long [s] unless the run ends first (``characterise_in_blocks``)
DEFAULT_BLOCK_S = 600.0
#: samples of a block the reference model is driven over per call, each continuing the last
#: (its outputs of 13 channels are held for these only; as ``procedure``'s plan check does)
MODEL_PIECE_SAMPLES = 200_000


def _ripple_findings(ripples: list[RippleLine], blocks: int) -> list[Finding]:
    """What a run read in blocks says of its ripple: the whole run's finding when one block
    holds it all, else the strongest block's line and in how many blocks one was found (each
    block's steadiness test averages over its own line's period)."""
    if not ripples:
        return []
    strongest = max(ripples, key=lambda r: r.ratio)
    text = strongest.describe()
    if blocks > 1:
        f = [r.frequency_hz for r in ripples]
        text += (
            f"; found in {len(ripples)} of {blocks} blocks, each judged by its own line "
            f"({min(f):.1f}-{max(f):.1f} Hz)"
        )
    return [Finding("info", "regions", text)]


def block_cuts(segments: pd.DataFrame, block_s: float) -> list[float]:
    """Block boundaries [s]: segment starts, each at least ``block_s`` after the one before
    (and after 0), so that every segment lies in one block; not inside a force–displacement
    cycle (``characteristics.loop_cycles``: two strokes), so that every cycle does too."""
    starts = np.sort(_segment_starts(segments))
    inside = [
        (float(s1["t_start_s"]), float(s2["t_start_s"])) for s1, s2 in C.loop_cycles(segments)
    ]
    cycle_start = np.array([a for a, _ in inside])
    cycle_second = np.array([b for _, b in inside])
    cuts: list[float] = []
    last = 0.0
    for start in starts.tolist():
        # the last cycle starting before this start: is the start its second stroke's (or
        # between its strokes)?
        k = int(np.searchsorted(cycle_start, start, side="left")) - 1
        if k >= 0 and start <= cycle_second[k]:
            continue
        if start - last >= block_s:
            cuts.append(start)
            last = start
    return cuts


def _segment_starts(segments: pd.DataFrame) -> np.ndarray:
    if "t_start_s" not in segments.columns:
        return np.zeros(0)
    t = segments["t_start_s"].to_numpy(dtype=float)
    return t[np.isfinite(t)]


def characterise_in_blocks(
    path: str | Path,
    options: AnalysisOptions | None = None,
    *,
    block_s: float = DEFAULT_BLOCK_S,
    progress: Progress | None = None,
) -> BlockCharacteristics:
    """The regions, F–V points, blow-off, friction, spring table and model comparison of the
    run file ``path`` as ``analyze_run`` finds them, read and computed in blocks cut at segment
    starts (``block_cuts``), so that a run of any length needs the memory of one block besides the
    result tables (and the breakaway traces of the friction summary, 70 ms per region).

    Three passes over the file: its records (``load_records``); the displacement for the
    whole run's noise estimate, the first sample flagged limit/fault and whether any CVV
    current is recorded (``streamed_noise``; twice for a long run); then each block with an
    overlap on each side (``block_overlap_s``), conditioned, differentiated and searched for
    regions as the whole run is, keeping the regions that start in the block's own rows (read
    ``BREAKAWAY_MAX_S`` longer on each side for the onsets of motion before them); the
    reference model continues from block to block (``model_comparison.run_model``) and its
    error figures accumulate (``ComparisonStats``). ``AnalysisError`` for a run that records
    no DAQ rate (it would come from the mean step of every sample), no segment markers, sine
    segments (their analysis is not done in blocks yet), DAQ time stamps that jitter about
    the sample clock (their time base is fitted to the whole run: ``timebase``), a block
    length that is not positive, a region that runs past the samples read for its block or
    missing model inputs longer than the overlap (then a whole-run analysis is needed);
    ``RecordingError`` for an unreadable file.
    """
    from dataclasses import replace

    from rigctl.recording import iter_samples, load_records, load_run
    from rigctl.recording.schema import FLAG_FAULT

    opt = options or AnalysisOptions()
    say = progress or (lambda _step: None)
    path = Path(path)
    if not (isinstance(block_s, int | float) and math.isfinite(block_s) and block_s > 0):
        raise AnalysisError(
            "block length must be positive", field="block_s", value=block_s, allowed="> 0 [s]"
        )
    say("reading the records")
    records = load_records(path)
    metadata = records.metadata
    rig_rate = opt.rig_file.rig.get("daq_rate_Hz", "") if opt.rig_file is not None else ""
    if not (_positive(rig_rate) or _positive(metadata.get("rig", {}).get("daq_rate_Hz", ""))):
        raise AnalysisError(
            "a run analysed in blocks needs its DAQ rate recorded (rig record daq_rate_Hz or "
            "--rig FILE): the mean step of every sample would need the whole run",
            file=path,
            field="daq_rate_Hz",
        )
    seg = normalise_segments(records.segments)
    signs = read_signs(metadata, seg, path)
    seg = segments_to_rigctl(seg, signs)
    if not len(_segment_starts(seg)):
        raise AnalysisError(
            "a run analysed in blocks needs segment markers: blocks are cut at segment starts",
            file=path,
        )
    if "kind" in seg.columns and (seg["kind"].astype(str) == "sine").any():
        raise AnalysisError(
            "sine segments are not analysed in blocks yet: analyse the run whole", file=path
        )
    # the DAQ times of the first seconds, to check the recorded rate by (resolve_constants)
    head = load_run(path, columns=["seq"], end_s=RATE_CHECK_S).samples
    first = head["daq_time_ns"].to_numpy()
    consts = resolve_constants(
        metadata,
        first,
        rig_file=opt.rig_file,
        model=opt.model,
        charge_record=opt.charge_record,
        charge_source=opt.charge_source,
        params_file=opt.params_file,
        run_path=path,
        seq=head["seq"].to_numpy(),
    )
    rate, area = consts.rate_hz, consts.piston_area_m2
    from rigctl.analysis.timebase import stamp_time_base

    if stamp_time_base(first, head["seq"].to_numpy(), rate) is not None:
        # the counter's line is fitted to the whole run's stamps (timebase): blocks fitted
        # apart would each have their own
        raise AnalysisError(
            "the run's DAQ time stamps jitter about its sample clock (a logger stamping in "
            "software): its time base is fitted to the whole run's stamps, which the analysis "
            "in blocks does not hold: analyse it whole (--read whole)",
            file=path,
            field="daq_time_ns",
        )
    opt, bandwidth_findings = effective_bandwidth(opt, rate)
    filters = {name: (c.cutoff_hz, c.order) for name, c in consts.filters.items()}
    overlap = block_overlap_s(consts, opt.bandwidth_hz)
    # the rows read beyond that are the whole run's; a block's regions look for the onset of
    # motion up to BREAKAWAY_MAX_S before them
    lookback = C.BREAKAWAY_MAX_S + C.BREAKAWAY_PRE_S
    cuts = block_cuts(seg, block_s)
    cycles = C.loop_cycles(seg)
    cycle_starts = np.array([float(s1["t_start_s"]) for s1, _ in cycles])

    say("noise")
    first_flag = [math.inf]  # time_s of the first sample flagged limit/fault
    any_current = [False]  # whether the run has a finite CVV current (the model needs one)
    n_samples = [0]  # the run's samples (the figures draw every drawn_stride(n)-th)

    first_row: list[pd.DataFrame] = []  # the run's first sample (DAQ and run time)
    valid_x = [0]  # samples with a displacement

    def noise_blocks() -> Iterator[Any]:
        # a long run is read twice (streamed_noise): each pass counts afresh
        n_samples[0] = 0
        valid_x[0] = 0
        for block in iter_samples(
            path,
            columns=["displacement", "seq", "flags", "cvv_current"],
            cuts_s=cuts,
            overlap_s=overlap,
        ):
            flags = block.samples["flags"].to_numpy()[block.core].astype(np.int64)
            hit = (flags & (FLAG_LIMIT | FLAG_FAULT)) != 0
            if hit.any():
                t_hit = float(block.samples["time_s"].to_numpy()[block.core][np.argmax(hit)])
                first_flag[0] = min(first_flag[0], t_hit)
            current = block.samples["cvv_current"].to_numpy(dtype=float)[block.core]
            any_current[0] = any_current[0] or bool(np.isfinite(current).any())
            n_samples[0] += current.size
            valid_x[0] += int(
                np.isfinite(block.samples["displacement"].to_numpy()[block.core]).sum()
            )
            if not first_row:
                first_row.append(block.samples.iloc[block.core][["daq_time_ns", "time_s"]].head(1))
            yield block

    noise_v, noise_x = streamed_noise(noise_blocks, consts, opt.bandwidth_hz)
    # refused as the whole run's analysis refuses it
    if n_samples[0] < MIN_SAMPLES:
        raise AnalysisError(
            "too few samples to analyse", file=path, value=n_samples[0],
            allowed=f">= {MIN_SAMPLES}",
        )  # fmt: skip
    if not valid_x[0]:
        raise AnalysisError(
            "the displacement channel has no valid sample: nothing can be extracted",
            file=path,
            field="displacement",
        )

    friction_model = None
    if consts.friction_params is not None:
        from rigctl.model.friction import friction_force

        known = consts.friction_params

        def friction_model(v: np.ndarray) -> np.ndarray:
            return friction_force(v, known)

    compliance = consts.oil_compliance_m3_Pa or 0.0
    # the end of control as the whole run's measurement_mask finds it: the events' and
    # commands' (timed from the run's first sample) and the first sample flagged
    flagged = pd.DataFrame(
        {"time_s": [first_flag[0]], "flags": [FLAG_LIMIT]}
        if math.isfinite(first_flag[0])
        else {"time_s": [], "flags": []}
    )
    head = first_row[0] if first_row else pd.DataFrame({"daq_time_ns": [0], "time_s": [0.0]})
    until, until_reason = end_of_control(
        records.events,
        records.commands,
        pd.concat([head.assign(flags=0), flagged], ignore_index=True),
        seg,
    )
    lost_after = 0  # samples at or after the end of control
    cut_loses = False  # whether any of them lies in a stroke's constant-velocity phase
    fv_channel_notes: list[Finding] = []
    positioning: list[Finding] = []
    ripples: list[RippleLine] = []  # the blocks' ripple lines (velocity_ripple)
    settled: CvvSettling | None = None  # the CVV settling of every block, for one finding
    last_t = math.nan
    model_on = opt.model and consts.params is not None and any_current[0]
    setup = (
        M.ModelSetup(consts.params, consts.params_source, dict(consts.charge.overrides))
        if model_on and consts.params is not None
        else None
    )
    compared = M.ComparisonStats(seg, area) if setup is not None else None
    carry: M.ModelCarry | None = None
    spring = SpringStream(area)
    tally = SampleTally(ranges=dict(consts.ranges), rate_hz=consts.rate_hz)
    reader_warnings: list[str] = []
    regions_parts: list[pd.DataFrame] = []
    fv_parts: list[pd.DataFrame] = []
    gaps_parts: list[pd.DataFrame] = []
    friction_parts: list[pd.DataFrame] = []
    # the friction channels missing from every block are missing from the run
    friction_lacks = set(C.FRICTION_CHANNELS)
    loop_parts: list[pd.DataFrame] = []
    n_cycles = 0
    stride = drawn_stride(n_samples[0])
    drawn_parts: list[tuple[np.ndarray, ...]] = []
    onsets = C.BreakawayTraces.empty()
    model_findings: list[Finding] = []
    spans: list[tuple[float, float]] = []
    before = 0  # samples of the whole run before the block's own rows
    drops: list[RestReading] = []  # the pressures at each rest (fv.rest_drops)
    slopes: list[RegionSlope] = []  # the load cell on p_strut·A, per region (force_scale)
    rests: list[GasRest] = []  # each accumulator's gas reading at each rest (rest.gas_rests)
    valves_seen = ValveHistory()  # the valves followed through the blocks (rest.gas_rests)
    n_regions = 0
    largest = 0
    for k, block in enumerate(iter_samples(path, cuts_s=cuts, overlap_s=overlap + lookback)):
        say(f"block {block.start_s:.0f}-{block.end_s:.0f} s")
        samples = to_rigctl(block.samples, signs)
        own = range(len(samples))[block.core]
        largest = max(largest, len(samples))
        final = k == len(cuts)
        tally.add(samples.iloc[block.core])
        if len(own):
            last_t = float(samples["time_s"].iat[own.stop - 1])
        reader_warnings += [w for w in block.warnings if w not in reader_warnings]
        samples, _ = valve_open_states(samples, metadata)
        samples, _ = condition_channels(samples, rate, filters=filters, ranges=consts.ranges)
        kin = replace(
            kinematics(samples, rate, opt.bandwidth_hz),
            noise_std_m_s=noise_v,
            displacement_noise_m=noise_x,
        )
        drops += rest_drops(samples, kin.velocity, rate, _segment_starts(seg), own)
        rests += gas_rests(
            samples, kin.velocity, rate, _segment_starts(seg), own, metadata, valves_seen
        )
        measurable = measurement_mask(
            samples,
            seg,
            records.events,
            records.commands,
            consts.cvv_time_constant_s,
            consts.cvv_time_constant_source,
        )
        t = samples["time_s"].to_numpy(dtype=float)
        # a flag in another block ends control there too, as in the whole run
        measurable = replace(measurable, allowed=measurable.allowed & (t < first_flag[0]))
        if measurable.settling is not None:
            mine_settling = measurable.settling.within(own.start, own.stop)
            settled = mine_settling if settled is None else settled.merged(mine_settling)
        if k == 0:
            # which segments are not measured: from the segments alone, the same in any block
            positioning = [
                g for g in measurable.findings if g.message.startswith("segments that position")
            ]
        t_own = t[block.core]
        past = ~(t_own < until)
        lost_after += int(past.sum())
        cut_loses = cut_loses or bool((_stroke_mask(seg, t_own) & past).any())
        # each block's own ripple line (one block of a long run has hundreds of pieces)
        ripple = velocity_ripple(kin)
        if ripple is not None:
            ripples.append(ripple)
        found, _ = find_regions_two_pass(samples, kin, opt.regions, measurable, ripple)
        starts = found["start"].to_numpy()
        mine = found[(starts >= own.start) & (starts < own.stop)].reset_index(drop=True)
        edge = len(samples) - kin.differentiator.window
        if len(mine) and int(mine["stop"].max()) > edge and own.stop < len(samples):
            raise AnalysisError(
                "a constant-velocity region runs past the samples read for its block (at "
                f"t = {float(mine['t_start_s'].iat[-1]):.3f} s): analyse the run whole or "
                "with longer blocks",
                file=path,
                field="block_s",
                value=block_s,
            )
        # the F–V points need the segment of each region; the findings of matching (a
        # segment without a region, ...) come from all regions together below
        matched, _ = match_segments(mine, seg)
        # the current's offset is judged on the whole run's regions (below)
        points, f = fv_points(
            samples, matched, area, friction_model, compliance, judge_offset=False
        )
        # a missing channel is said once, at its first region; the counts are the whole run's
        # (below)
        seen = {g.message for g in fv_channel_notes}
        fv_channel_notes += [g for g in f if g.topic == "channel" and g.message not in seen]
        points["region"] = points["region"].to_numpy() + n_regions
        shift = before - own.start
        # the rows from here on are conditioned and differentiated as in the whole run
        trusted = int(np.searchsorted(t, t[0] + overlap)) if shift else 0
        controlled = t < min(measurable.controlled_until_s, first_flag[0])
        friction_lacks &= set(C.missing_friction_channels(samples))
        friction_parts.append(
            C.friction_rows(
                samples,
                matched,
                area,
                first_region=n_regions,
            )
        )
        slopes += region_slopes(samples, matched, area, first_region=n_regions)
        C.breakaway_traces(
            C.friction_trace(samples, area),
            matched,
            kin.velocity,
            controlled,
            into=onsets,
            offset=shift,
            first_row=trusted,
            pressure_force=C.pressure_force(samples, area),
        )
        if setup is not None and compared is not None:
            reach = max(own.stop, int(np.searchsorted(t, t[-1] - overlap)))
            model_force = np.full(len(samples), np.nan)
            model_spring = np.full(len(samples), np.nan)
            scored = np.zeros(len(samples), dtype=bool)
            # in pieces, each continuing the last: the model's outputs of a piece at a time
            for p0 in range(own.start, own.stop, MODEL_PIECE_SAMPLES):
                piece = slice(p0, min(p0 + MODEL_PIECE_SAMPLES, own.stop))
                part, f = M.run_model(
                    samples,
                    kin.velocity,
                    kin.block,
                    setup,
                    rate,
                    core=piece,
                    reach=reach,
                    carry=carry,
                    final=final and piece.stop == own.stop,
                    read_ends_run=final,
                )
                model_findings += f
                carry = part.carry
                part.scored = part.scored & controlled[piece]
                compared.add(samples.iloc[piece], part)
                model_force[piece] = part.force
                model_spring[piece] = part.spring_force
                scored[piece] = part.scored
                del part
        # the samples the figures draw: the run's every stride-th
        pick = np.arange(own.start + (-before) % stride, own.stop, stride)
        force = samples["force"].to_numpy()[pick]
        drawn_parts.append(
            (
                t[pick],
                samples["displacement"].to_numpy()[pick],
                kin.velocity[pick],
                np.where(scored[pick], force - model_force[pick], np.nan)
                if setup is not None
                else np.zeros(0),
            )
        )
        # the cycles that start in the block's own rows (a cut is never inside one; the last
        # may end on the first sample after them)
        lo = 0 if k == 0 else int(np.searchsorted(cycle_starts, block.start_s, side="left"))
        hi = int(np.searchsorted(cycle_starts, block.end_s, side="left"))
        mine_cycles = cycles[lo:hi]
        ends = [
            int(np.searchsorted(t, float(s2["t_end_s"]), side="right")) for _, s2 in mine_cycles
        ]
        # and the slow regions, whose model spring force the spring table averages
        slow_stops = C.spring_regions(matched)["stop"].tolist() if len(matched) else []
        tail = max([own.stop, *ends, *slow_stops])
        if setup is not None and carry is not None and tail > own.stop:
            # the model over those samples too, continued from the block's end
            after, _ = M.run_model(
                samples,
                kin.velocity,
                kin.block,
                setup,
                rate,
                core=slice(own.stop, tail),
                reach=max(reach, tail),
                carry=carry,
                final=final,
            )
            model_force[own.stop : tail] = after.force
            model_spring[own.stop : tail] = after.spring_force
        spring.add(samples, matched, model_spring if setup is not None else None)
        loop_parts.append(
            C.loop_rows(
                samples,
                mine_cycles,
                model_force if setup is not None else None,
                first_cycle=n_cycles,
                offset=shift,
            )
        )
        n_cycles += len(mine_cycles)
        mine["start"] = mine["start"].to_numpy() + shift
        mine["stop"] = mine["stop"].to_numpy() + shift
        regions_parts.append(mine)
        # a jump belongs to the block that holds the sample before it
        jump_t = block.gaps["t_s"].to_numpy(dtype=float)
        gaps_parts.append(
            block.gaps[(jump_t >= block.start_s) & (jump_t < block.end_s)].reset_index(drop=True)
        )
        fv_parts.append(points)
        n_regions += len(mine)
        before += len(own)
        spans.append((block.start_s, block.end_s))
        del samples, kin, measurable, block
    regions, findings = match_segments(_concat(regions_parts), seg)
    match_findings = list(findings)
    fv = forgive_current_offset(_concat(fv_parts))
    offset, rest_findings = rest_offset_check(drops, area)
    rest_findings += repeat_scatter(fv) + velocity_scale(fv)
    closed, f = accumulator_check(fv)
    rest_findings += f
    reversed_, f = direction_check(fv)
    rest_findings += f
    scale, scale_findings = force_scale_check(slopes, area, consts.source_of("piston_area"))
    faults = (reversed_, offset, closed, scale)  # as analyze_run's
    blowoff, blowoff_findings = C.blowoff_table(fv, area)
    fv, blowoff = demote(faults, "fv", fv), demote(faults, "blowoff", blowoff)
    friction = _concat(friction_parts)
    breakaways = C.breakaway_table(onsets if len(regions) else None)
    friction_summary, f = C.friction_summary(
        friction,
        breakaways,
        True,
        bool(len(regions)),
        missing=tuple(c for c in C.FRICTION_CHANNELS if c in friction_lacks),
        fitted=consts.present,
    )
    friction, skew_findings = C.friction_skew(friction, delays_compensated=bool(consts.filters))
    friction_summary, lag_findings = C.static_lag(
        friction_summary, breakaways, friction, delays_compensated=bool(consts.filters)
    )
    f += skew_findings + lag_findings
    friction, friction_summary, repeat_findings = friction_repeats(
        friction, friction_summary, regions
    )
    f += repeat_findings
    friction = demote(faults, "friction", friction)
    friction_summary = demote(faults, "friction_summary", friction_summary)
    loops = _concat(loop_parts) if cycles else pd.DataFrame(columns=C.LOOP_COLUMNS)
    friction_findings = list(f)
    loop_findings = C.loop_findings(loops)
    findings += f + model_findings + loop_findings
    comparison = compared.table(fv) if compared is not None else None
    gaps = _concat(gaps_parts)
    data_findings = counted_run_findings(
        tally.n, tally.dropouts, seg, records.events, gaps, reader_warnings,
        planned_segments(metadata),
    )  # fmt: skip
    _, note = valve_open_states(pd.DataFrame({"valve1": [], "valve2": []}), metadata)
    data_findings += signs.findings
    data_findings += [note] if note is not None else []
    data_findings += consts.findings
    data_findings += [Finding("warning", "constants", text) for text in consts.skipped]
    data_findings += tally.sensor_findings(consts.present)
    data_findings += bandwidth_findings
    data_findings += tally.conditioning_findings(filters)
    # every finding, in the order of analyze_run's
    said = list(data_findings)
    if math.isfinite(until) and cut_loses:
        said.append(
            Finding(
                "warning",
                "regions",
                f"control ended ({until_reason}): the {lost_after} samples after it are not "
                "measurements and give no region",
                until,
            )
        )
    said += positioning
    said += settled.findings() if settled is not None else []
    said += _ripple_findings(ripples, len(cuts) + 1)
    said += match_findings
    if len(regions) == 0:
        said.append(
            Finding("warning", "regions", "no constant-velocity region found: no F–V points")
        )
    said += friction_findings
    said += fv_channel_notes + fv_summary_findings(fv)
    said += rest_findings
    said += scale_findings
    said += blowoff_findings
    if opt.model and consts.params is not None and not any_current[0]:
        said.append(
            Finding(
                "warning",
                "model",
                "reference model not run: the run has no CVV current (an imported run whose "
                "map gives none); the comparison is unavailable",
            )
        )
    if setup is not None:
        said += model_findings
        said.append(Finding("info", "model", f"model parameters: {setup.source}"))
        said.append(Finding("info", "charge", consts.charge.summary))
    iso = _isothermal_curves(consts.params if setup is not None else None, said)
    spring_tab, f = spring.table(iso)
    spring_tab = demote(faults, "spring", spring_tab)
    findings += f
    said += f
    # the whole run's order: the spring table's, the charge's, the loops' findings
    spring_tab, f = check_charge(spring_tab, rests)
    findings += f
    said += f + loop_findings
    columns = [np.concatenate(c) for c in zip(*drawn_parts, strict=True)]
    drawn = Drawn(
        time_s=columns[0],
        displacement=columns[1],
        velocity=columns[2],
        residual=columns[3] if setup is not None else None,
    )
    # the spring rates' findings, as the whole run's headline gives them (last)
    spring_strokes = spring.strokes()
    said += spring_rate_findings(spring_rates(spring_tab, ThermalTime.of(consts), spring_strokes))
    return BlockCharacteristics(
        path=path,
        constants=consts,
        noise_std_m_s=noise_v,
        displacement_noise_m=noise_x,
        blocks=spans,
        overlap_s=overlap + lookback,
        regions=regions,
        fv=fv,
        blowoff=blowoff,
        friction=friction,
        friction_summary=friction_summary,
        breakaways=breakaways,
        loops=loops,
        spring=spring_tab,
        spring_strokes=spring_strokes,
        gas_rests=rests,
        comparison=comparison,
        drawn=drawn,
        findings=findings,
        data_findings=data_findings,
        all_findings=said,
        gaps=gaps,
        largest_block_samples=largest,
        n_samples=tally.n,
        duration_s=last_t,
        model_setup=setup,
    )


#: an analysis in blocks checks the recorded DAQ rate by the steps of this many seconds of DAQ
#: times at the start of the run (a whole analysis by every step)
RATE_CHECK_S = 10.0


def analyze_in_blocks(
    path: str | Path,
    options: AnalysisOptions | None = None,
    progress: Progress | None = None,
    *,
    block_s: float = DEFAULT_BLOCK_S,
) -> Analysis:
    """``analyze_run`` of a run read block by block (``characterise_in_blocks``): the same
    tables, findings and headline, in memory of one block and the result tables.

    What it does not give: the samples (``Analysis.samples`` is empty, ``in_blocks`` is set),
    the velocity and the model's outputs per sample (``kinematics`` and ``model`` hold the
    differentiator, the noise figures and the model's setup only), so the force–displacement
    loops figure and ``--mat`` need the whole run. ``AnalysisError`` as
    ``characterise_in_blocks`` (sine segments, no DAQ rate recorded, no segment markers, ...).
    """
    from rigctl.analysis.conditioning import design_differentiator

    opt = options or AnalysisOptions()
    path = Path(path)
    b = characterise_in_blocks(path, opt, block_s=block_s, progress=progress)
    from rigctl.recording import load_records

    records = load_records(path)
    consts = b.constants
    opt, _ = effective_bandwidth(opt, consts.rate_hz)  # said by characterise_in_blocks
    consts.table += _setting_rows(opt)
    kin = Kinematics(
        velocity=np.zeros(0),
        block=np.zeros(0, np.int64),
        differentiator=design_differentiator(consts.rate_hz, opt.bandwidth_hz),
        noise_std_m_s=b.noise_std_m_s,
        displacement_noise_m=b.displacement_noise_m,
    )
    model = None
    model_fv = None
    if b.model_setup is not None:
        empty = np.zeros(0)
        model = M.ModelRun(empty, empty, empty, empty, empty, np.zeros(0, bool), b.model_setup)
        model_fv = M.model_fv(b.fv, b.model_setup.params)
    top = headline(
        b.fv, b.spring, consts, opt.reference_velocities_m_s, b.spring_strokes, b.blowoff
    )
    return Analysis(
        path=path,
        samples=pd.DataFrame(),
        segments=normalise_segments(records.segments),
        metadata=records.metadata,
        rate_hz=consts.rate_hz,
        piston_area_m2=consts.piston_area_m2,
        constants=consts,
        headline=top,
        plot_currents_A=opt.plot_currents_A,
        kinematics=kin,
        regions=b.regions,
        fv=attach_temperature(b.fv, records.conditions),
        blowoff=b.blowoff,
        friction=b.friction,
        friction_summary=b.friction_summary,
        breakaways=b.breakaways,
        spring=b.spring,
        gas_rests=b.gas_rests,
        loops=b.loops,
        comparison=b.comparison,
        model=model,
        model_fv=model_fv,
        findings=b.all_findings,
        gaps=b.gaps,
        drawn=b.drawn,
        in_blocks=True,
        run_samples=b.n_samples,
        run_duration_s=b.duration_s,
    )


#: the default velocity bandwidth of a run whose DAQ rate is too slow for
#: ``DEFAULT_VELOCITY_BANDWIDTH_HZ`` (the differentiator needs a bandwidth below a quarter of the
#: rate): this fraction of the rate, the ratio the default has at 500 Hz (50 Hz), so a slow
#: logger's velocity is as smooth relative to its rate as a 500 Hz run's
LOW_RATE_BANDWIDTH_FRACTION = 0.1


def effective_bandwidth(
    opt: AnalysisOptions, rate_hz: float
) -> tuple[AnalysisOptions, list[Finding]]:
    """``opt`` with the velocity bandwidth this run's DAQ rate allows, and what was said.

    Only rigctl's own default gives way: at a rate of 200 Hz or less the default 50 Hz is not
    below a quarter of it, and the bandwidth becomes ``LOW_RATE_BANDWIDTH_FRACTION`` of the rate,
    its source and a finding saying so. A bandwidth the user gave is kept, and refused by the
    differentiator's design with the allowed range when the rate does not allow it."""
    from dataclasses import replace

    if opt.bandwidth_source != DEFAULT_BANDWIDTH_SOURCE or opt.bandwidth_hz < rate_hz / 4:
        return opt, []
    bandwidth = LOW_RATE_BANDWIDTH_FRACTION * rate_hz
    source = (
        f"rigctl default for a {rate_hz:g} Hz DAQ rate ({LOW_RATE_BANDWIDTH_FRACTION:g} of "
        f"the rate; {DEFAULT_VELOCITY_BANDWIDTH_HZ:g} Hz needs a rate above "
        f"{4 * DEFAULT_VELOCITY_BANDWIDTH_HZ:g} Hz)"
    )
    said = Finding(
        "info",
        "velocity",
        f"velocity bandwidth {bandwidth:g} Hz: the default {DEFAULT_VELOCITY_BANDWIDTH_HZ:g} Hz "
        f"is not below a quarter of this run's {rate_hz:g} Hz DAQ rate, so "
        f"{LOW_RATE_BANDWIDTH_FRACTION:g} of the rate is used (--velocity-bandwidth-hz sets it, "
        f"below {rate_hz / 4:g} Hz)",
    )
    return replace(opt, bandwidth_hz=bandwidth, bandwidth_source=source), [said]


def _setting_rows(opt: AnalysisOptions) -> list[Constant]:
    """The analysis settings the constants table lists after the constants."""
    return [
        Constant(
            "velocity_bandwidth",
            opt.bandwidth_hz,
            "Hz",
            opt.bandwidth_source,
            "velocity differentiation (an analysis setting)",
        ),
        Constant(
            "reference_velocities",
            ", ".join(f"{v:g}" for v in opt.reference_velocities_m_s),
            "m/s",
            opt.reference_source,
            "headline force table (an analysis setting)",
        ),
    ]


def fv_summary_findings(fv: pd.DataFrame) -> list[Finding]:
    """The run-wide findings ``fv.fv_points`` ends with, from the F–V table of every region:
    the regions whose measured CVV current differs from the commanded one beyond its
    tolerance (the worst of them), and the force samples rejected as outliers."""
    from rigctl.analysis.fv import OUTLIER_SIGMAS

    out: list[Finding] = []
    if not len(fv):
        return out
    out += tracking_findings(fv)
    rejected = int(fv["n_rejected"].sum())
    if rejected:
        out.append(
            Finding(
                "info",
                "fv",
                f"{rejected} force samples rejected as outliers (further than "
                f"{OUTLIER_SIGMAS:g} robust σ from their region's line)",
            )
        )
    return out


def _concat(parts: list[pd.DataFrame]) -> pd.DataFrame:
    """The blocks' tables one after the other (the first block's columns when all are empty)."""
    filled = [p for p in parts if len(p)]
    if not filled:
        return parts[0].iloc[:0].reset_index(drop=True) if parts else pd.DataFrame()
    return pd.concat(filled, ignore_index=True)


def _positive(text: str) -> bool:
    try:
        value = float(text)
    except (TypeError, ValueError):
        return False
    return math.isfinite(value) and value > 0

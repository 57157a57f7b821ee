"""Each accumulator's gas pressure at rest at the charge position, before the first motion.

Displacement 0 is the charge position: there each accumulator's gas fills its design volume,
so a gas-side pressure read at rest there is the accumulator's charge pressure at the gas'
present temperature (thesis 3.4.1: the accumulators are charged with the floating piston at
the bottom). A run starts at rest: the strut has stood still long enough for the gas to take
the ambient temperature, which ``rigctl run`` holds before the first segment. The window is
therefore every sample before the first segment marker starts, and only while the strut is
within ``REST_POSITION_TOL_M`` of the charge position and moves by less than
``REST_SPREAD_M`` over it. Across runs this value falls when an accumulator's gas leaks past
its seal (a trend ``rigctl batch trends`` shows).

Value: the median of the gas-side sensor (``p_acc1_gas``, ``p_acc2_gas``) over the window.
Uncertainty: the standard error std/√n_eff, with n_eff = min(n, duration · 2 · f_c) the
independent samples the sensor's low-pass (cut-off f_c from the run's ``calibration`` record,
``<channel>.filter_Hz``) allows; without a recorded filter every sample is taken as
independent, and the table says which.

An accumulator is ``ok`` when its sensor read in the whole window and it was either isolated
(its SV10 closed) or the only one connected: with both connected at different charges the
oil moves into the lower-charged one and both read a shared pressure, not their charges.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import pandas as pd

from rigctl.analysis.findings import Finding

#: the strut is at the charge position when its displacement is within this of 0 [m]
REST_POSITION_TOL_M = 1e-3
#: ... and at rest when its displacement spans less than this over the window [m]
REST_SPREAD_M = 0.2e-3
#: fewest samples of the window worth a value
MIN_REST_SAMPLES = 20
#: accumulator number -> gas-side pressure channel, valve column (open states)
ACCUMULATORS = {1: ("p_acc1_gas", "valve1"), 2: ("p_acc2_gas", "valve2")}
#: the sample columns this module reads (``load_run(columns=...)``)
COLUMNS = ("displacement", "p_acc1_gas", "p_acc2_gas", "valve1", "valve2")

REST_COLUMNS = [
    "accumulator",
    "sensor",
    "connected",
    "pressure_Pa",
    "pressure_u_Pa",
    "pressure_std_Pa",
    "n_samples",
    "n_effective",
    "uncertainty_basis",
    "displacement_m",
    "window_start_s",
    "window_end_s",
    "status",
]


def _cutoff_hz(metadata: dict[str, dict[str, str]], channel: str) -> float | None:
    text = metadata.get("calibration", {}).get(f"{channel}.filter_Hz", "")
    try:
        value = float(text)
    except ValueError:
        return None
    return value if math.isfinite(value) and value > 0 else None


def first_motion_s(segments: pd.DataFrame | None) -> float | None:
    """Start [s, run time] of the first segment marker; None without markers."""
    if segments is None or segments.empty or "t_start_s" not in segments.columns:
        return None
    starts = pd.to_numeric(segments["t_start_s"], errors="coerce").dropna()
    return float(starts.min()) if len(starts) else None


def rest_pressures(
    samples: pd.DataFrame, first_motion: float | None, metadata: dict[str, dict[str, str]]
) -> pd.DataFrame:
    """One row per accumulator (``REST_COLUMNS``): its gas pressure at rest at the charge
    position before ``first_motion`` [s, run time], with uncertainty, counts and status.

    ``samples`` holds ``time_s`` and ``COLUMNS`` (valves as the recording stores them, SV10
    coil commands unless the run's conventions say otherwise)."""
    from rigctl.analysis.pipeline import valve_open_states

    rows: list[dict[str, Any]] = []
    if first_motion is None:
        why = "no segment markers: the start of motion is not known"
        return _refused(why)
    window = samples[samples["time_s"] < first_motion]
    n = len(window)
    if n < MIN_REST_SAMPLES:
        return _refused(
            f"too short: {n} sample(s) before the first motion (needs {MIN_REST_SAMPLES})"
        )
    x = window["displacement"].to_numpy(dtype=float)
    x_mid = float(np.nanmedian(x)) if np.isfinite(x).any() else math.nan
    spread = float(np.nanmax(x) - np.nanmin(x)) if np.isfinite(x).any() else math.nan
    t0, t1 = float(window["time_s"].iloc[0]), float(window["time_s"].iloc[-1])
    where = ""
    if not math.isfinite(x_mid):
        where = "no displacement reading before the first motion"
    elif abs(x_mid) > REST_POSITION_TOL_M:
        where = (
            f"not at the charge position: x = {x_mid * 1e3:.2f} mm before the first motion "
            f"(allowed ±{REST_POSITION_TOL_M * 1e3:g} mm)"
        )
    elif spread > REST_SPREAD_M:
        where = (
            f"not at rest: x spans {spread * 1e3:.2f} mm before the first motion "
            f"(allowed {REST_SPREAD_M * 1e3:g} mm)"
        )
    opened, _ = valve_open_states(window, metadata)
    connected = {
        k: bool(np.all(opened[valve].to_numpy(dtype=bool)))
        for k, (_, valve) in ACCUMULATORS.items()
    }
    for k, (channel, _) in ACCUMULATORS.items():
        row: dict[str, Any] = dict.fromkeys(REST_COLUMNS, math.nan)
        row.update(
            accumulator=k,
            sensor=channel,
            connected=connected[k],
            n_samples=n,
            displacement_m=x_mid,
            window_start_s=t0,
            window_end_s=t1,
            uncertainty_basis="",
        )
        p = window[channel].to_numpy(dtype=float) if channel in window.columns else np.array([])
        good = p[np.isfinite(p)]
        if where:
            row["status"] = where
        elif good.size < n:
            row["status"] = (
                f"no reading: {channel} read {good.size} of {n} samples before the first motion"
            )
        else:
            fc = _cutoff_hz(metadata, channel)
            duration = (t1 - t0) + (t1 - t0) / max(n - 1, 1)
            if fc is not None:
                n_eff = float(np.clip(duration * 2.0 * fc, 1.0, n))
                basis = f"std / √n_eff, n_eff = duration · 2 · {fc:g} Hz ({channel} filter)"
            else:
                n_eff = float(n)
                basis = "std / √n (no filter recorded: samples taken as independent)"
            std = float(np.std(good, ddof=1))
            row.update(
                pressure_Pa=float(np.median(good)),
                pressure_std_Pa=std,
                pressure_u_Pa=std / math.sqrt(n_eff),
                n_effective=n_eff,
                uncertainty_basis=basis,
            )
            other = connected[3 - k]
            if connected[k] and other:
                row["status"] = (
                    "both accumulators connected: the reading is their shared pressure, "
                    "not this accumulator's charge"
                )
            else:
                row["status"] = "ok"
        rows.append(row)
    return pd.DataFrame(rows, columns=REST_COLUMNS)


def _refused(why: str) -> pd.DataFrame:
    rows = []
    for k, (channel, _) in ACCUMULATORS.items():
        row: dict[str, Any] = dict.fromkeys(REST_COLUMNS, math.nan)
        row.update(accumulator=k, sensor=channel, n_samples=0, uncertainty_basis="", status=why)
        rows.append(row)
    return pd.DataFrame(rows, columns=REST_COLUMNS)


# --- the charge through the run: a drift (a leak) ----------------------------------------------
#
# Every rest of the run (fv.rest_windows: the piston still, the valves unchanged) gives, per
# accumulator with a gas-side sensor, its pressure p at the rest's middle and its rate dp/dt
# (a least-squares line over the rest). A closed gas at rest only relaxes toward the wall's
# temperature, with the thermal time constant τ (Newton's law of cooling; an ideal gas at fixed
# volume: p' = (p_∞ − p)/τ), so p_∞ = p + τ·dp/dt is the pressure it settles to: the charge at
# that position and the wall's temperature, whatever stroke came before. A leak (gas mass
# m = m0·e^(−λt)) lowers p_∞ by λ per second. Over the rests i, in groups g of one position
# (``DRIFT_GROUP_M``) and one valve state,
#
#     ln p_i = a_g − λ·t_i − τ·(dp/dt)_i / p_i + c·(x_i − x̄_g),
#
# a linear least-squares fit (weights from each rest's standard error; the covariance scaled by
# the residual's χ²/dof when above 1). τ is fitted with λ (it is the strut's, not a nominal
# value); a rest at a position met once fixes only its own a_g.
#
# One position and valve state is not enough to make two rests comparable once a valve has
# switched: a closed accumulator keeps the oil (and so the gas volume) it held when its valve
# closed, while the other moves on, and what it held depends on where the piston was and on
# both gases' temperatures at that moment (the valve also closes 30-50 ms after its coil, during
# the next stroke when one starts at once); a valve that opens onto the other accumulator joins
# two gases at different temperatures, whose shared pressure then relaxes with two time
# constants, not the one τ above. So a group is also one *history* (``GasRest.history``,
# ``ValveHistory``): for an accumulator closed at the rest, the closing it has been closed
# since (its gas volume is fixed from then on, whatever the piston does, so its rests within
# one closed interval are comparable at any position and ``c`` is not used for them); for a
# connected one, the last valve change before the rest. Rests before any valve change are
# history-free. A rest that a position and history meets once is not comparable with any
# other; when fewer than ``DRIFT_MIN_RESTS`` are, the charge is "not judged" and the finding
# says so (a run that switches the valves at every stroke is judged across runs, in
# ``batch trends``' rest pressures at the charge position). The charge is "drifting" when
# |λ| exceeds ``DRIFT_SIGMAS`` standard uncertainties and changes the charge by more than
# ``DRIFT_MIN_REL`` over the rests' span: then the spring bins and rates of the selections that
# include the accumulator are not ok (``CHARGE_DRIFT_STATUS``).

#: rests closer than this in displacement [m] are one position (a servo holds a target to
#: µm; the gas pressure changes by about 30 kPa per mm, so ``c`` takes up what is left)
DRIFT_GROUP_M = 1e-3
#: a rest's gas reading needs at least this many samples
DRIFT_MIN_SAMPLES = 50
#: fewest rests, and positions met at least twice, a drift is judged from
DRIFT_MIN_RESTS = 4
#: the drift is resolved beyond this many standard uncertainties ...
DRIFT_SIGMAS = 3.0
#: ... and only counts when it changes the charge by more than this fraction over the rests'
#: span (0.5 %: a transducer's stability over a run; below it the spring is not moved beyond
#: the 2 % "ok" bar of a rate)
DRIFT_MIN_REL = 0.005
#: status of a spring bin or rate that rests on a drifting charge
CHARGE_DRIFT_STATUS = "gas charge drifting"


@dataclass(frozen=True)
class GasRest:
    """One accumulator's gas-side reading over one rest."""

    accumulator: int
    t_s: float  # the rest's middle [s, run time]
    x_m: float  # displacement (median)
    valves: tuple[int, int]
    p_Pa: float  # the line's value at the middle
    p_u_Pa: float
    slope_Pa_s: float
    slope_u_Pa_s: float
    n: int
    #: the readings' SD about the line [Pa]: the transducer's noise (and what of the gas'
    #: relaxation a line does not follow), an upper bound on the noise where none is stated
    std_Pa: float = math.nan
    #: what the accumulator's oil content rests on besides the position (``ValveHistory.key``):
    #: rests are compared only within one history; () is history-free
    history: tuple[Any, ...] = ()


#: a closed accumulator's closing: "since the start" (never connected: it holds its charge)
SINCE_START = "start"


@dataclass
class ValveHistory:
    """The valves' open states through the run, followed in time order (the analysis in
    blocks passes one through every block): for each accumulator the time [s, run time] of the
    closing it has been closed since, ``SINCE_START`` when it has been closed since the start,
    None while connected."""

    closed_since: dict[int, float | str | None] = field(default_factory=dict)
    #: the open states of the last sample followed, and its time
    state: tuple[bool, bool] | None = None
    t_done: float = -math.inf
    #: the time [s, run time] of the last valve change followed; None before any
    last_change: float | None = None

    def follow(self, t: np.ndarray, o1: np.ndarray, o2: np.ndarray, upto: int) -> None:
        """Take in the samples before row ``upto`` that are later than those followed."""
        start = int(np.searchsorted(t, self.t_done, side="right"))
        if upto > start:
            a1, a2 = o1[start:upto].astype(bool), o2[start:upto].astype(bool)
            if self.state is None:
                first = (bool(a1[0]), bool(a2[0]))
                self.closed_since = {
                    k: (None if first[k - 1] else SINCE_START) for k in ACCUMULATORS
                }
                self.state = first
            # only the samples where a valve changes move the history (an hour holds millions
            # of samples and a few hundred changes)
            before1 = np.concatenate(([self.state[0]], a1[:-1]))
            before2 = np.concatenate(([self.state[1]], a2[:-1]))
            for j in np.flatnonzero((a1 != before1) | (a2 != before2)).tolist():
                now = (bool(a1[j]), bool(a2[j]))
                for k in ACCUMULATORS:
                    if now[k - 1] != self.state[k - 1]:
                        self.closed_since[k] = None if now[k - 1] else float(t[start + j])
                        self.last_change = float(t[start + j])
                self.state = now
            self.t_done = float(t[upto - 1])

    def key(self, k: int) -> tuple[Any, ...]:
        """Accumulator ``k``'s history at the present state (see the section comment)."""
        assert self.state is not None
        if not self.state[k - 1]:
            since = self.closed_since[k]
            return () if since == SINCE_START else ("closed", since)
        return () if self.last_change is None else ("since", self.last_change)


def gas_rests(
    samples: pd.DataFrame,
    velocity: np.ndarray,
    rate_hz: float,
    split_s: np.ndarray,
    rows: range,
    metadata: dict[str, dict[str, str]],
    history: ValveHistory | None = None,
) -> list[GasRest]:
    """Each accumulator's gas reading at every rest that starts in ``rows`` (as
    ``fv.rest_drops`` finds rests; the analysis in blocks gets the same ones), with the
    history it rests on (``history``: the valves followed so far, carried from block to block;
    a new one for a whole run). ``valve1``/``valve2`` are open states
    (``pipeline.valve_open_states``)."""
    from rigctl.analysis.fv import rest_windows

    out: list[GasRest] = []
    hist = history if history is not None else ValveHistory()
    if not len(samples) or "displacement" not in samples.columns:
        return out
    t = samples["time_s"].to_numpy(dtype=float)
    x = samples["displacement"].to_numpy(dtype=float)
    v1 = samples["valve1"].to_numpy() if "valve1" in samples.columns else np.zeros(len(t))
    v2 = samples["valve2"].to_numpy() if "valve2" in samples.columns else np.zeros(len(t))
    channels = {
        k: samples[ch].to_numpy(dtype=float)
        for k, (ch, _) in ACCUMULATORS.items()
        if ch in samples.columns
    }
    if not channels:
        return out
    still = np.abs(velocity) < _rest_speed()
    o1, o2 = v1.astype(bool), v2.astype(bool)
    for a, b in rest_windows(t, still, rate_hz, split_s, rows):
        hist.follow(t, o1, o2, a + 1)
        if (v1[a:b] != v1[a]).any() or (v2[a:b] != v2[a]).any():
            continue
        tt = t[a:b]
        mid = 0.5 * (tt[0] + tt[-1])
        for k, p in channels.items():
            y = p[a:b]
            ok = np.isfinite(y)
            if ok.sum() < DRIFT_MIN_SAMPLES:
                continue
            fc = _cutoff_hz(metadata, ACCUMULATORS[k][0])
            where = (float(np.nanmedian(x[a:b])), (int(v1[a]), int(v2[a])))
            out.append(replace(_line(k, tt[ok] - mid, y[ok], mid, where, fc), history=hist.key(k)))
    hist.follow(t, o1, o2, rows.stop)
    return out


def _rest_speed() -> float:
    from rigctl.analysis.fv import REST_SPEED_M_S

    return REST_SPEED_M_S


def _line(
    k: int,
    dt: np.ndarray,
    y: np.ndarray,
    mid: float,
    where: tuple[float, tuple[int, int]],
    fc: float | None,
) -> GasRest:
    """The least-squares line of ``y`` over ``dt`` (s from the middle): value and slope with
    their standard errors, n_eff = min(n, duration · 2 · f_c) (``rest_pressures``' rule)."""
    n = y.size
    sxx = float(np.sum((dt - dt.mean()) ** 2))
    slope = float(np.sum((dt - dt.mean()) * (y - y.mean())) / sxx) if sxx > 0 else 0.0
    value = float(y.mean() - slope * dt.mean())
    resid = y - (value + slope * dt)
    std = float(np.sqrt(np.sum(resid**2) / max(n - 2, 1)))
    duration = float(dt[-1] - dt[0]) * n / max(n - 1, 1)
    n_eff = float(np.clip(duration * 2.0 * fc, 2.0, n)) if fc else float(n)
    inflate = math.sqrt(n / n_eff)
    return GasRest(
        k,
        mid,
        where[0],
        where[1],
        value,
        std / math.sqrt(n) * inflate,
        slope,
        (std / math.sqrt(sxx) if sxx > 0 else math.inf) * inflate,
        n,
        std,
    )


@dataclass(frozen=True)
class ChargeDrift:
    """One accumulator's charge through the run (the fit above)."""

    accumulator: int
    rate_per_s: float  # −λ: the charge's relative change per second (negative: it falls)
    rate_u_per_s: float
    tau_s: float
    tau_u_s: float
    p_Pa: float  # the settled charge at the first group's position, at the first rest
    n_rests: int
    span_s: float
    drifting: bool
    note: str  # why it was not judged, when not

    @property
    def kpa_per_min(self) -> float:
        return self.rate_per_s * self.p_Pa * 60.0 / 1e3

    @property
    def pct_per_h(self) -> float:
        return self.rate_per_s * 100.0 * 3600.0


def charge_drift(rests: list[GasRest]) -> list[ChargeDrift]:
    """Per accumulator with rests: the fit of the section comment."""
    out = []
    for k in sorted({r.accumulator for r in rests}):
        rs = sorted((r for r in rests if r.accumulator == k), key=lambda r: r.t_s)
        out.append(_drift_of(k, rs))
    return out


def _drift_of(k: int, rs: list[GasRest]) -> ChargeDrift:
    nan = math.nan
    # a closed accumulator's volume does not follow the piston: its rests group by history
    connected = [bool(r.valves[k - 1]) for r in rs]
    keys = [
        (round(r.x_m / DRIFT_GROUP_M) if on else None, *r.valves, r.history)
        for r, on in zip(rs, connected, strict=True)
    ]
    groups = sorted(set(keys), key=keys.index)
    counts = [keys.count(g) for g in groups]
    span = rs[-1].t_s - rs[0].t_s if rs else 0.0

    def refuse(why: str) -> ChargeDrift:
        return ChargeDrift(k, nan, nan, nan, nan, nan, len(rs), span, False, why)

    repeated = sum(c for c in counts if c >= 2)
    if len(rs) < DRIFT_MIN_RESTS or repeated < DRIFT_MIN_RESTS:
        return refuse(
            f"{len(rs)} rest(s), {repeated} comparable with another (at one position with no "
            "valve change between them, or, closed, within one closed interval; needs "
            f"{DRIFT_MIN_RESTS}): a closed accumulator keeps the oil it held when its valve "
            "closed and an opening valve joins gases at different temperatures, so rests "
            "either side of a valve change are not compared"
        )
    p = np.array([r.p_Pa for r in rs])
    if not (p > 0).all():
        return refuse("a rest's gas pressure is not positive (a gauge reading near 0?)")
    y = np.log(p)
    sy = np.array([r.p_u_Pa for r in rs]) / p
    t = np.array([r.t_s for r in rs]) - rs[0].t_s
    z = np.array([r.slope_Pa_s for r in rs]) / p
    gi = np.array([groups.index(g) for g in keys])
    x = np.where(connected, [r.x_m for r in rs], 0.0)
    xm = np.array([x[gi == j].mean() for j in range(len(groups))])[gi]
    cols = [(gi == j).astype(float) for j in range(len(groups))] + [-t, -z]
    if np.ptp(x - xm) > 1e-6:
        cols.append(x - xm)
    design = np.column_stack(cols)
    w = 1.0 / np.maximum(sy, 1e-12)
    wd, wy = design * w[:, None], y * w
    dof = len(y) - design.shape[1]
    if dof < 1 or np.linalg.matrix_rank(wd) < design.shape[1]:
        return refuse(f"the rests do not separate a drift from the gas' temperature ({dof} dof)")
    coef, *_ = np.linalg.lstsq(wd, wy, rcond=None)
    resid = wy - wd @ coef
    chi2 = float(resid @ resid) / dof
    cov = np.linalg.inv(wd.T @ wd) * max(1.0, chi2)
    j = len(groups)
    lam, lam_u = float(coef[j]), math.sqrt(float(cov[j, j]))
    tau, tau_u = float(coef[j + 1]), math.sqrt(float(cov[j + 1, j + 1]))
    settled = float(np.exp(coef[gi[0]]))
    drifting = abs(lam) > DRIFT_SIGMAS * lam_u and abs(lam) * span > DRIFT_MIN_REL
    return ChargeDrift(k, -lam, lam_u, tau, tau_u, settled, len(rs), span, drifting, "")


def drift_findings(drifts: list[ChargeDrift]) -> list[Finding]:
    """A warning per drifting accumulator, with the rate; an info per accumulator judged tight
    or not judged (and why)."""
    out = []
    for d in drifts:
        if d.note:
            out.append(
                Finding(
                    "info",
                    "charge",
                    f"accumulator {d.accumulator}: its gas charge through the run is not "
                    f"judged: {d.note}",
                )
            )
            continue
        said = (
            f"{d.kpa_per_min:+.4g} kPa/min ({d.pct_per_h:+.4g} %/h, ± "
            f"{d.rate_u_per_s * 360000:.2g} %/h) over {d.n_rests} rests in {d.span_s:.0f} s, "
            f"each rest's settled pressure p + τ·dp/dt compared at one position and valve history "
            + (
                f"(τ = {d.tau_s:.3g} ± {d.tau_u_s:.2g} s fitted with it)"
                if d.tau_s > 2.0 * d.tau_u_s
                else f"(τ fitted with it is not determined, {d.tau_s:.2g} ± {d.tau_u_s:.2g} s: "
                "the rests hardly relax, so the settled pressure is nearly the pressure itself)"
            )
        )
        if d.drifting:
            # the settled pressure at one position is the gas' mass over its volume there: gas
            # lost, or the accumulator's oil changed (oil passing a closed SV10 valve moves the
            # floating piston), or its temperature (the wall) changed
            what = (
                "falls: a leak (gas escaping, or oil leaving it past a closed valve)"
                if d.rate_per_s < 0
                else "rises (oil entering it past a closed valve, or its wall warming)"
            )
            out.append(
                Finding(
                    "warning",
                    "charge",
                    f"accumulator {d.accumulator}: the gas charge {what}, {said}; the spring "
                    f"bins and rates with it connected are not ok ('{CHARGE_DRIFT_STATUS}')",
                )
            )
        else:
            out.append(
                Finding(
                    "info",
                    "charge",
                    f"accumulator {d.accumulator}: the gas charge holds through the run "
                    f"within {DRIFT_SIGMAS:g} σ or {DRIFT_MIN_REL:.1%}: {said}",
                )
            )
    falling = [d.accumulator for d in drifts if d.drifting and not d.note and d.rate_per_s < 0]
    rising = [d.accumulator for d in drifts if d.drifting and not d.note and d.rate_per_s > 0]
    if falling and rising:
        out.append(
            Finding(
                "warning",
                "charge",
                f"accumulator {falling[0]}'s settled pressure falls while accumulator "
                f"{rising[0]}'s rises: oil passing from one to the other through a closed SV10 "
                "valve (a valve that leaks when closed) does that; a gas leak would not raise "
                "the other's",
            )
        )
    return out


#: accumulator -> the spring selections that include it
_SELECTIONS_WITH = {1: ("1", "both"), 2: ("2", "both")}


def mark_drifting(spring: pd.DataFrame, drifts: list[ChargeDrift]) -> pd.DataFrame:
    """The spring table with the ok bins of a drifting accumulator's selections not ok."""
    hit = [s for d in drifts if d.drifting for s in _SELECTIONS_WITH[d.accumulator]]
    if not hit or not len(spring):
        return spring
    m = spring["accumulators"].astype(str).isin(hit) & (spring["status"].astype(str) == "ok")
    return spring.assign(status=spring["status"].where(~m, CHARGE_DRIFT_STATUS))


def check_charge(spring: pd.DataFrame, rests: list[GasRest]) -> tuple[pd.DataFrame, list[Finding]]:
    """``charge_drift`` of the rests, its findings and the spring table marked by it."""
    drifts = charge_drift(rests)
    return mark_drifting(spring, drifts), drift_findings(drifts)

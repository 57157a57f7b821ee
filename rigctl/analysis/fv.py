"""Force–velocity points: one per constant-velocity region.

This module is pure numpy/pandas (import-linter forbids matplotlib here). It follows the thesis'
recipe for one force–velocity point (section 3.3, steps 1-5):

1. differentiate the displacement numerically to obtain the velocity;
2. find the regions of constant velocity;
3. average the pressure readings over each region;
4. F = (P_2 - P_1) · A_piston (eq. 3.2), here P_2 = strut pressure and P_1 = the oil-side
   pressure of the connected accumulator(s), i.e. the pressure drop across the valve block;
5. one point per region, for every velocity.


Step 1 is ``rigctl.analysis.conditioning``, step 2 ``rigctl.analysis.regions``; this module does
steps 3-5.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from rigctl.analysis.findings import Finding, iter_rows


def accumulator_label(valve1: bool, valve2: bool) -> str:
    """Accumulator selection, as procedure files name it: "1" (0.16 l), "2" (0.04 l), "both",
    "none" (locked: oil only)."""
    return {(True, False): "1", (False, True): "2", (True, True): "both"}.get(
        (bool(valve1), bool(valve2)), "none"
    )


@dataclass
class ChannelView:
    """The sample channels the F–V extraction needs, as arrays, with per-channel presence."""

    force: np.ndarray
    p_strut: np.ndarray
    p_acc1_oil: np.ndarray
    p_acc2_oil: np.ndarray
    p_acc1_gas: np.ndarray
    p_acc2_gas: np.ndarray
    displacement: np.ndarray
    current: np.ndarray
    valve1: np.ndarray
    valve2: np.ndarray

    @classmethod
    def of(cls, samples: pd.DataFrame) -> ChannelView:
        def col(name: str) -> np.ndarray:
            if name not in samples.columns:
                return np.full(len(samples), np.nan)
            return samples[name].to_numpy(dtype=float)

        return cls(
            force=col("force"),
            p_strut=col("p_strut"),
            p_acc1_oil=col("p_acc1_oil"),
            p_acc2_oil=col("p_acc2_oil"),
            p_acc1_gas=col("p_acc1_gas"),
            p_acc2_gas=col("p_acc2_gas"),
            displacement=col("displacement"),
            current=col("cvv_current"),
            valve1=samples["valve1"].to_numpy().astype(bool),
            valve2=samples["valve2"].to_numpy().astype(bool),
        )


@dataclass
class DownstreamPressure:
    """Oil pressure on the accumulator side of the valve block over one region."""

    values: np.ndarray  # [Pa], NaN where unknown
    source: str  # which channels were used
    notes: list[str] = field(default_factory=list)


def downstream_pressure(ch: ChannelView, a: int, b: int) -> DownstreamPressure:
    """p_1 of eq. 3.2 over samples a:b: the connected accumulator(s)' oil-side pressure.

    Both accumulators open: their mean (they are joined downstream of the valve block; the flow
    split of eq. 4.15-4.17 makes them differ only by the SV10 passages' loss). A missing oil-side
    channel falls back to the same accumulator's gas-side pressure: the floating piston's friction
    is negligible (thesis 4.2.1, fig. 4.12), and the fallback is reported.
    """
    v1, v2 = bool(ch.valve1[a]), bool(ch.valve2[a])
    parts: list[np.ndarray] = []
    names: list[str] = []
    notes: list[str] = []
    for on, oil, gas, name in (
        (v1, ch.p_acc1_oil, ch.p_acc1_gas, "acc1"),
        (v2, ch.p_acc2_oil, ch.p_acc2_gas, "acc2"),
    ):
        if not on:
            continue
        o = oil[a:b]
        if np.isfinite(o).mean() >= 0.9:
            parts.append(o)
            names.append(f"p_{name}_oil")
        elif np.isfinite(gas[a:b]).mean() >= 0.9:
            parts.append(gas[a:b])
            names.append(f"p_{name}_gas")
            notes.append(f"p_{name}_oil missing: used p_{name}_gas (floating piston, fig. 4.12)")
        else:
            notes.append(f"p_{name}_oil and p_{name}_gas missing")
            parts.append(np.full(b - a, np.nan))
            names.append(f"p_{name}_oil")
    if not parts:
        return DownstreamPressure(np.full(b - a, np.nan), "none (both valves closed)", notes)
    values = np.mean(np.vstack(parts), axis=0)
    return DownstreamPressure(values, "+".join(names), notes)


FV_COLUMNS = [
    "region",
    "segment",
    "kind",
    "label",
    "group",
    "repeat",
    "direction",
    "cvv_current_A",
    "valve1",
    "valve2",
    "accumulators",
    "velocity_m_s",
    "velocity_std_m_s",
    "valve_velocity_m_s",
    "p_strut_rate_Pa_s",
    "nominal_velocity_m_s",
    "t_start_s",
    "t_end_s",
    "n_samples",
    "displacement_mean_m",
    "force_pressure_N",
    "force_pressure_std_N",
    "force_loadcell_N",
    "force_loadcell_std_N",
    "force_N",
    "force_source",
    "friction_N",
    "p_strut_mean_Pa",
    "p_downstream_mean_Pa",
    "p_strut_fluctuation_Pa",
    "agrees_with_segment",
    "notes",
]


def fv_points(
    samples: pd.DataFrame,
    regions: pd.DataFrame,
    piston_area_m2: float,
    friction_model: Callable[[np.ndarray], np.ndarray] | None = None,
    oil_compliance_m3_Pa: float = 0.0,
    *,
    vectorised: bool = True,
) -> tuple[pd.DataFrame, list[Finding]]:
    """One force–velocity point per region (module docstring, steps 3-5).

    ``vectorised``: regions with every channel present go through prefix sums (one pass over
    the run, for hour-long runs); False computes every region on its own (same numbers).

    ``valve_velocity_m_s`` is the flow through the valve block divided by the piston area: the
    piston's displacement rate less what the oil between piston and valve block takes up as it
    is compressed, ``v - (V_oil/β)·(dp_strut/dt)/A_piston`` (eq. 4.7; ``oil_compliance_m3_Pa`` =
    V_oil/β [m³/Pa] of the run's model, 0 when compressibility is off). The valve's
    characteristic ΔP(q) is a function of that flow; on a stiff spring (the 0.04 l accumulator)
    the pressure rises by tens of MPa/s during a stroke and the two velocities differ by several
    per cent. ``p_strut_rate_Pa_s`` is the least-squares slope of the strut pressure over the
    region.

    ``force_pressure_N`` = mean of (p_strut - p_downstream) · A_piston (eq. 3.2).
    ``force_loadcell_N`` = mean of (F_loadcell - p_downstream · A_piston) - F_friction(v): the
    load cell measures the whole strut force (eq. 4.20 plus friction), the downstream pressure
    times the piston area is the gas spring's share, and ``friction_model(v)`` [N] (the reference
    model's friction look-up, fig. 4.11, at the region's velocity) is removed. It does not use
    the strut pressure, so it stands when that channel is missing; it is as good as the friction
    look-up (the measured friction of ``characteristics.friction_tables`` checks it). Without a
    friction model the friction stays in (noted). ``force_N`` is the pressure value when
    available, else the load-cell value.
    ``p_strut_fluctuation_Pa`` is the std of the pressure drop (of the strut pressure when the
    downstream pressure is unknown) about its linear trend over the region: the flutter
    indicator of fig. 4.9.
    """
    ch = ChannelView.of(samples)
    findings: list[Finding] = []
    rows = []
    missing_reported: set[str] = set()
    # a region touching a clipped pressure reading has no valid pressure force
    clip_cols = [
        f"{name}_clipped"
        for name in ("p_strut", "p_acc1_oil", "p_acc2_oil", "p_acc1_gas", "p_acc2_gas")
        if f"{name}_clipped" in samples.columns
    ]
    samples_clip = {c: samples[c].to_numpy(dtype=bool) for c in clip_cols}
    friction_all = (
        np.asarray(friction_model(regions["velocity_m_s"].to_numpy(dtype=float)), dtype=float)
        if friction_model is not None and len(regions)
        else None
    )
    fast, clean = _fv_fast(
        ch, regions, samples_clip, piston_area_m2, friction_all, oil_compliance_m3_Pa
    )
    for i, r in enumerate(iter_rows(regions)):
        if clean[i]:
            continue
        a, b = int(r.start), int(r.stop)
        notes: list[str] = []
        down = downstream_pressure(ch, a, b)
        notes += down.notes
        for note in down.notes:
            if note not in missing_reported:
                missing_reported.add(note)
                findings.append(Finding("warning", "channel", note, float(r.t_start_s)))
        ps = ch.p_strut[a:b]
        f = ch.force[a:b]
        dp_force = (ps - down.values) * piston_area_m2
        ok_p = np.isfinite(dp_force)
        clipped = [c for c in clip_cols if samples_clip[c][a:b].any()]
        if clipped:
            notes.append(
                "clipped at the sensor range: " + ", ".join(c[: -len("_clipped")] for c in clipped)
            )
        if ok_p.mean() >= 0.9 and not clipped:
            fp = float(np.mean(dp_force[ok_p]))
            fp_std = float(np.std(dp_force[ok_p]))
        else:
            fp = fp_std = math.nan
            if down.source.startswith("none"):
                notes.append("both valves closed: no flow through the valve block")
            elif not np.isfinite(ps).any():
                notes.append("p_strut missing")
        direction = str(r.direction)
        fr = float(friction_all[i]) if friction_all is not None else None
        lc = f - down.values * piston_area_m2
        ok_l = np.isfinite(lc)
        if ok_l.mean() >= 0.9:
            fl = float(np.mean(lc[ok_l]))
            fl_std = float(np.std(lc[ok_l]))
            if fr is not None and math.isfinite(fr):
                fl -= fr
            else:
                notes.append("load-cell force includes friction (no friction estimate)")
        else:
            fl = fl_std = math.nan
        if math.isfinite(fp):
            force, source = fp, "pressure"
        elif math.isfinite(fl):
            force, source = fl, "loadcell"
        else:
            force, source = math.nan, "none"
        friction = f - ps * piston_area_m2
        ok_f = np.isfinite(friction)
        fric = float(np.mean(friction[ok_f])) if ok_f.mean() >= 0.9 else math.nan
        # pressure drop when the downstream side is known (the spring's rise cancels), else p_strut
        dp = ps - down.values
        if np.isfinite(dp).mean() >= 0.9:
            fluct = _detrended_std(dp)
        elif np.isfinite(ps).mean() >= 0.9:
            fluct = _detrended_std(ps)
        else:
            fluct = math.nan
        rate = _slope_per_s(ps, piston_rate_hz(r))
        v_valve = float(r.velocity_m_s)
        if math.isfinite(rate):
            v_valve -= oil_compliance_m3_Pa * rate / piston_area_m2
        cur = ch.current[a:b]
        rows.append(
            {
                "region": i,
                "segment": int(getattr(r, "segment", -1)),
                "kind": str(getattr(r, "kind", "")),
                "label": str(getattr(r, "label", "")),
                "group": str(getattr(r, "group", "")),
                "repeat": int(getattr(r, "repeat", -1)),
                "direction": direction,
                "cvv_current_A": float(np.nanmedian(cur)) if np.isfinite(cur).any() else math.nan,
                "valve1": bool(ch.valve1[a]),
                "valve2": bool(ch.valve2[a]),
                "accumulators": accumulator_label(ch.valve1[a], ch.valve2[a]),
                "velocity_m_s": float(r.velocity_m_s),
                "velocity_std_m_s": float(r.velocity_std_m_s),
                "valve_velocity_m_s": v_valve,
                "p_strut_rate_Pa_s": rate,
                "nominal_velocity_m_s": float(getattr(r, "nominal_velocity_m_s", math.nan)),
                "t_start_s": float(r.t_start_s),
                "t_end_s": float(r.t_end_s),
                "n_samples": int(r.n_samples),
                "displacement_mean_m": float(np.nanmean(ch.displacement[a:b])),
                "force_pressure_N": fp,
                "force_pressure_std_N": fp_std,
                "force_loadcell_N": fl,
                "force_loadcell_std_N": fl_std,
                "force_N": force,
                "force_source": source,
                "friction_N": fric,
                "p_strut_mean_Pa": float(np.nanmean(ps)) if np.isfinite(ps).any() else math.nan,
                "p_downstream_mean_Pa": float(np.nanmean(down.values))
                if np.isfinite(down.values).any()
                else math.nan,
                "p_strut_fluctuation_Pa": fluct,
                "agrees_with_segment": bool(getattr(r, "agrees", True)),
                "notes": "; ".join(notes),
            }
        )
    slow = pd.DataFrame(rows, columns=FV_COLUMNS)
    parts = [p for p in (fast, slow) if len(p)]
    if not parts:
        return pd.DataFrame(columns=FV_COLUMNS), findings
    out = pd.concat(parts, ignore_index=True) if len(parts) > 1 else parts[0]
    return out.sort_values("region").reset_index(drop=True)[FV_COLUMNS], findings


class RangeStats:
    """Sums of one channel over many sample ranges [a, b) in one pass (``np.add.reduceat``), for
    their mean, std and least-squares line.

    Values are taken about a reference (the channel's median) so that the sums of squares keep
    their precision. The ranges must be sorted and must not overlap (regions never do). A range
    with a NaN gets NaN statistics; ``count`` says how many of its samples are finite.
    """

    def __init__(
        self,
        y: np.ndarray,
        a: np.ndarray,
        b: np.ndarray,
        with_std: bool = True,
        with_slope: bool = False,
    ) -> None:
        n = y.size
        sub = y[:: max(1, n // 20_000)]
        sub = sub[np.isfinite(sub)]
        self.ref = float(np.median(sub)) if sub.size else 0.0
        self.a, self.b = a, b
        self.length = (b - a).astype(float)
        idx = np.empty(2 * a.size, dtype=np.int64)
        idx[0::2], idx[1::2] = a, b

        def sums(values: np.ndarray) -> np.ndarray:
            ext = np.concatenate((values, np.zeros(1, dtype=values.dtype)))
            return np.add.reduceat(ext, idx)[0::2].astype(float)

        yc = y - self.ref
        self.count = sums(np.isfinite(y).astype(np.int32)) if a.size else np.zeros(0)
        self.s1 = sums(yc) if a.size else np.zeros(0)
        self.s2 = sums(yc * yc) if a.size and (with_std or with_slope) else None
        self.sk = sums(np.arange(n, dtype=float) * yc) if a.size and with_slope else None

    def mean_std(self) -> tuple[np.ndarray, np.ndarray]:
        """Mean and (population) std of each range."""
        n = self.length
        m1 = self.s1 / n
        if self.s2 is None:
            return self.ref + m1, np.full(n.size, np.nan)
        var = self.s2 / n - m1 * m1
        return self.ref + m1, np.sqrt(np.maximum(var, 0.0))

    def line(self) -> tuple[np.ndarray, np.ndarray]:
        """(slope per sample, std about the line) of each range."""
        assert self.sk is not None and self.s2 is not None
        n = self.length
        m1 = self.s1 / n
        kbar = 0.5 * (self.a + self.b - 1)
        skk = n * (n * n - 1) / 12.0
        sky = self.sk - kbar * self.s1
        with np.errstate(invalid="ignore", divide="ignore"):
            slope = np.where(n >= 3, sky / skk, np.nan)
            var = self.s2 / n - m1 * m1 - slope * slope * skk / n
        return slope, np.where(n >= 3, np.sqrt(np.maximum(var, 0.0)), np.nan)


def _fv_fast(
    ch: ChannelView,
    regions: pd.DataFrame,
    clip: Mapping[str, np.ndarray],
    area: float,
    friction_all: np.ndarray | None,
    compliance: float,
) -> tuple[pd.DataFrame, np.ndarray]:
    """F–V points of the *clean* regions (every needed channel finite, nothing clipped, a valve
    open, oil-side pressures present) by prefix sums: the same numbers as the per-region path,
    in one pass over the run. Returns the rows and which regions they cover."""
    m = len(regions)
    clean = np.zeros(m, dtype=bool)
    if m == 0 or friction_all is None:
        return pd.DataFrame(columns=FV_COLUMNS), clean
    a = regions["start"].to_numpy(dtype=np.int64)
    b = regions["stop"].to_numpy(dtype=np.int64)
    v1 = ch.valve1[a]
    v2 = ch.valve2[a]
    down = np.where(
        ch.valve1 & ch.valve2,
        0.5 * (ch.p_acc1_oil + ch.p_acc2_oil),
        np.where(ch.valve1, ch.p_acc1_oil, np.where(ch.valve2, ch.p_acc2_oil, np.nan)),
    )
    dp = ch.p_strut - down
    length = (b - a).astype(float)
    every = (
        np.isfinite(dp)
        & np.isfinite(ch.force)
        & np.isfinite(ch.displacement)
        & np.isfinite(ch.current)
    )
    idx = np.empty(2 * m, dtype=np.int64)
    idx[0::2], idx[1::2] = a, b
    count = np.add.reduceat(np.concatenate((every.astype(np.int32), [0])), idx)[0::2]
    clean = (v1 | v2) & (length >= 3) & (count == length)
    for mask in clip.values():
        hits = np.add.reduceat(np.concatenate((mask.astype(np.int32), [0])), idx)[0::2]
        clean &= hits == 0
    if not clean.any():
        return pd.DataFrame(columns=FV_COLUMNS), clean
    a, b = a[clean], b[clean]
    sub = regions[clean]
    dp_stats = RangeStats(dp, a, b, with_slope=True)
    dp_mean, dp_std = dp_stats.mean_std()
    _, dp_detr = dp_stats.line()
    ps_stats = RangeStats(ch.p_strut, a, b, with_slope=True)
    ps_mean, _ = ps_stats.mean_std()
    ps_slope, _ = ps_stats.line()
    lc_mean, lc_std = RangeStats(ch.force - down * area, a, b).mean_std()
    fr_mean, _ = RangeStats(ch.force - ch.p_strut * area, a, b, with_std=False).mean_std()
    down_mean, _ = RangeStats(down, a, b, with_std=False).mean_std()
    x_mean, _ = RangeStats(ch.displacement, a, b, with_std=False).mean_std()
    cur_mean, _ = RangeStats(ch.current, a, b, with_std=False).mean_std()
    t0 = sub["t_start_s"].to_numpy(dtype=float)
    t1 = sub["t_end_s"].to_numpy(dtype=float)
    n = sub["n_samples"].to_numpy(dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):
        rate_hz = np.where(t1 > t0, (n - 1) / (t1 - t0), np.nan)
    rate = ps_slope * rate_hz
    v = sub["velocity_m_s"].to_numpy(dtype=float)
    fp = dp_mean * area
    fl = lc_mean - friction_all[clean]

    def col(name: str, default: Any) -> Any:
        return sub[name].to_numpy() if name in sub.columns else np.full(len(sub), default)

    out = pd.DataFrame(
        {
            "region": np.nonzero(clean)[0],
            "segment": col("segment", -1).astype(np.int64),
            "kind": col("kind", "").astype(str),
            "label": col("label", "").astype(str),
            "group": col("group", "").astype(str),
            "repeat": col("repeat", -1).astype(np.int64),
            "direction": sub["direction"].to_numpy().astype(str),
            "cvv_current_A": cur_mean,
            "valve1": v1[clean],
            "valve2": v2[clean],
            "accumulators": [
                accumulator_label(p, q) for p, q in zip(v1[clean], v2[clean], strict=True)
            ],
            "velocity_m_s": v,
            "velocity_std_m_s": sub["velocity_std_m_s"].to_numpy(dtype=float),
            "valve_velocity_m_s": np.where(np.isfinite(rate), v - compliance * rate / area, v),
            "p_strut_rate_Pa_s": rate,
            "nominal_velocity_m_s": col("nominal_velocity_m_s", math.nan).astype(float),
            "t_start_s": t0,
            "t_end_s": t1,
            "n_samples": n.astype(np.int64),
            "displacement_mean_m": x_mean,
            "force_pressure_N": fp,
            "force_pressure_std_N": dp_std * area,
            "force_loadcell_N": fl,
            "force_loadcell_std_N": lc_std,
            "force_N": fp,
            "force_source": "pressure",
            "friction_N": fr_mean,
            "p_strut_mean_Pa": ps_mean,
            "p_downstream_mean_Pa": down_mean,
            "p_strut_fluctuation_Pa": dp_detr,
            "agrees_with_segment": col("agrees", True).astype(bool),
            "notes": "",
        }
    )
    return out[FV_COLUMNS], clean


def piston_rate_hz(region: Any) -> float:
    """Sample rate [Hz] of a region row (from its sample count and times)."""
    span = float(region.t_end_s) - float(region.t_start_s)
    return (int(region.n_samples) - 1) / span if span > 0 else math.nan


def _line_fit(y: np.ndarray) -> tuple[float, float]:
    """(slope per sample, std about the line) of ``y`` over its sample index; NaN if too few.

    All finite: closed forms for an even index (Σ(k - k̄)² = n(n² - 1)/12), one pass over y.
    """
    n = y.size
    finite = np.isfinite(y)
    if finite.all():
        if n < 3:
            return math.nan, math.nan
        k = np.arange(n, dtype=float) - 0.5 * (n - 1)
        ym = float(y.mean())
        skk = n * (n * n - 1) / 12.0
        slope = float(k @ y) / skk
        var = float(np.mean((y - ym) ** 2)) - slope * slope * skk / n
        return slope, math.sqrt(max(var, 0.0))
    if finite.sum() < 3:
        return math.nan, math.nan
    k = np.arange(n, dtype=float)[finite]
    yy = y[finite]
    kc = k - k.mean()
    slope = float(kc @ (yy - yy.mean())) / float(kc @ kc)
    return slope, float(np.std(yy - yy.mean() - slope * kc))


def _slope_per_s(y: np.ndarray, rate_hz: float) -> float:
    """Least-squares slope of ``y`` per second over evenly spaced samples; NaN if too few."""
    if not math.isfinite(rate_hz):
        return math.nan
    return _line_fit(y)[0] * rate_hz


def _detrended_std(y: np.ndarray) -> float:
    """Std of ``y`` about its least-squares line (the spring's slow pressure rise removed)."""
    return _line_fit(y)[1]

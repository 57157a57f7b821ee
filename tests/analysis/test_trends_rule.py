"""The rules of `rigctl batch trends` against independent implementations: scipy's median
absolute deviation (scaled to a normal standard deviation) for the spread, and an exact line
for the Theil–Sen slope."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import median_abs_deviation

from rigctl.analysis.trends import MIN_RUNS, Z_FLAG, judge, trend

DAY_S = 86400.0


def test_the_spread_is_the_normal_scaled_mad_and_one_far_run_is_flagged():
    values = np.array([10.0, 10.1, 9.9, 10.0, 10.2, 13.0])
    z, median, spread, text = judge(values, np.zeros(values.size))
    assert median == np.median(values)
    # scipy's 'normal' scale is 1/Φ⁻¹(3/4) = 1.4826...
    assert spread == pytest.approx(median_abs_deviation(values, scale="normal"), rel=1e-4)
    np.testing.assert_allclose(z, (values - median) / spread)
    assert list(np.abs(z) > Z_FLAG) == [False] * 5 + [True]
    assert text.startswith("1 of 6 runs outside the spread")


def test_a_run_is_not_flagged_by_less_than_its_own_uncertainty():
    values = np.array([10.0, 10.1, 9.9, 10.0, 10.2, 13.0])
    z, _, spread, text = judge(values, np.full(values.size, 1.0))
    assert z[-1] == pytest.approx((13.0 - 10.05) / np.hypot(spread, 1.0))
    assert not (np.abs(z) > Z_FLAG).any() and text.startswith("all 6 runs within")


def test_fewer_runs_than_the_minimum_are_not_judged():
    values = np.array([1.0, 1.0, 1.0, 50.0])[: MIN_RUNS - 1]
    z, _, _, text = judge(values, np.zeros(values.size))
    assert np.isnan(z).all()
    assert text == f"not enough runs to judge: {values.size} run(s), {MIN_RUNS} needed"
    assert trend(np.arange(values.size) * DAY_S, values, np.zeros(values.size))["trend"].startswith(
        "not enough runs"
    )


def test_a_steady_loss_is_a_falling_trend_with_its_slope():
    t = np.array([0.0, 1.0, 2.5, 4.0, 7.0, 9.0]) * DAY_S
    values = 6.5 - 0.01 * t / DAY_S  # 10 kPa a day, in MPa
    out = trend(t, values, np.full(t.size, 0.001))
    assert out["trend"] == "falling"
    assert out["slope_per_day"] == pytest.approx(-0.01)
    assert out["change_over_span"] == pytest.approx(-0.09)
    assert out["slope_high_per_day"] < 0


def test_a_drift_within_one_runs_uncertainty_is_not_a_trend():
    t = np.arange(6) * DAY_S
    values = 100.0 + 0.01 * np.arange(6)  # 0.05 over the span, each run ±0.4
    out = trend(t, values, np.full(6, 0.4))
    assert out["trend"].startswith("no trend (a change of +0.05, values over 0.05, is within")


def test_a_slope_from_runs_close_in_time_is_not_extrapolated_into_a_trend():
    # one run, then five a second apart a minute later: their 0.02/s drift over the 84 s span
    # would be a change of 1.1, but the values only span 0.12 (each ±0.38)
    t = np.array([0.0, 79.0, 80.0, 81.0, 83.0, 84.0])
    values = np.array([-147.805, -147.836, -147.862, -147.892, -147.901, -147.922])
    out = trend(t, values, np.full(6, 0.38))
    assert abs(out["change_over_span"]) > 1.96 * 0.38
    assert out["trend"].startswith("no trend")


def test_start_times_in_any_unit_give_the_same_trend():
    import pandas as pd

    from rigctl.analysis.trends import trends

    rows = []
    for i, p in enumerate([6.50, 6.47, 6.44, 6.41, 6.38, 6.35]):
        for k in (1, 2):
            rows.append(
                {
                    "run_id": f"r{i}",
                    "file": f"r{i}.mcap",
                    "rig": "bench",
                    "procedure": "leak",
                    "started_utc": pd.Timestamp("2026-12-01", tz="UTC") + pd.Timedelta(days=i),
                    "characteristic": "rest_pressure",
                    "accumulator": k,
                    "pressure_Pa": (p if k == 1 else 6.55) * 1e6,
                    "pressure_u_Pa": 800.0,
                    "n_samples": 50,
                    "status": "ok",
                }
            )
    data = pd.DataFrame(rows)
    got = []
    for unit in ("ns", "us", "ms", "s"):
        frame = data.assign(started_utc=data["started_utc"].astype(f"datetime64[{unit}, UTC]"))
        _, series = trends(frame)
        acc1 = series[series["series"].str.endswith("accumulator 1")].iloc[0]
        got.append((acc1["trend"], round(acc1["slope_per_day"], 6), acc1["span_days"]))
    assert got == [("falling", -0.03, 5.0)] * 4


def test_one_low_run_is_not_a_trend():
    t = np.arange(6) * DAY_S
    values = np.array([6.55, 6.55, 6.55, 6.55, 6.20, 6.55])
    assert trend(t, values, np.full(6, 0.0006))["trend"].startswith("no trend")


def test_a_rebound_force_growing_in_magnitude_is_called_rising_in_magnitude():
    """Rebound friction signed by the convention (rebound negative): -70 N on day 0 to -91 N
    on day 7, 3 N/day more. The words say what the magnitude does; the slope keeps its sign."""
    days = np.arange(8.0)
    values = -(70.0 + 3.0 * days)
    out = trend(days * 86400.0, values, np.full(days.size, 0.3))
    assert out["trend"].startswith("rising in magnitude"), out["trend"]
    assert out["slope_per_day"] == pytest.approx(-3.0)
    # a rebound force shrinking in magnitude, and a positive series, as before
    assert trend(days * 86400.0, values[::-1], np.full(8, 0.3))["trend"].startswith(
        "falling in magnitude"
    )
    assert trend(days * 86400.0, -values, np.full(8, 0.3))["trend"] == "rising"

"""The model's CVV lag (``cvv_time_constant_s``): a current step reaches the area like a
first-order lag, e^(−t/τ) (the textbook step response), and blocks give the one-shot result."""

from __future__ import annotations

import numpy as np
import pytest

from rigctl.model.params import StrutParams
from rigctl.model.strut import StrutModel

TAU = 0.02
RATE = 2000.0


def _stroke(n: int = 800):
    t = np.arange(n) / RATE
    x = -0.02 + 0.2 * t  # 0.2 m/s compression
    i = np.where(t < 0.1, 0.3, 0.9)  # a current step at 0.1 s
    return t, x, i


def test_step_response_is_the_first_order_lag():
    t, x, i = _stroke()
    lagged = StrutModel(StrutParams(cvv_time_constant_s=TAU))
    at_once = StrutModel(StrutParams())
    s0 = lagged.initial_state(True, True, displacement_m=x[0])
    f_lag = lagged.run(s0, t, x, i, True, True)[0].force
    # the spool current of a step held from t = 0.1 s: 0.9 − 0.6·e^(−(t − 0.1)/τ); the step is
    # seen at the first sample after 0.1 s, so the lag starts from the sample before it
    k = int(np.argmax(t >= 0.1))
    i_s = np.where(t < 0.1, 0.3, 0.9 - 0.6 * np.exp(-(t - t[k - 1]) / TAU))
    s1 = at_once.initial_state(True, True, displacement_m=x[0])
    f_ref = at_once.run(s1, t, x, i_s, True, True)[0].force
    assert np.allclose(f_lag, f_ref, rtol=1e-9, atol=1e-6)
    # and the lag matters: 1 τ after the step the force is far from the no-lag one
    f_now = at_once.run(s1, t, x, i, True, True)[0].force
    j = k + int(TAU * RATE)
    assert abs(f_lag[j] - f_now[j]) > 100.0


def test_blocks_give_the_one_shot_result():
    t, x, i = _stroke()
    model = StrutModel(StrutParams(cvv_time_constant_s=TAU))
    s = model.initial_state(True, True, displacement_m=x[0])
    whole = model.run(s, t, x, i, True, True)[0].force
    parts = []
    for a, b in ((0, 190), (190, 230), (230, 800)):
        r, s = model.run(s, t[a:b], x[a:b], i[a:b], True, True)
        parts.append(r.force)
    assert np.concatenate(parts) == pytest.approx(whole, rel=1e-12, abs=1e-9)

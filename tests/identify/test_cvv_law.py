"""The eq. 4.3 cubic is recovered from areas at five currents (the thesis' coefficients)."""

from __future__ import annotations

import pytest

from rigctl.identify._cvv import _Area, _cubic
from rigctl.model.params import StrutParams

#: thesis eq. 4.3, A(I) = c3·I³ + c2·I² + c1·I + c0 [m², A]
THESIS = (-5.044e-6, 1.1997e-5, 5.065e-8, -3.33e-8)


def test_cubic_through_areas_at_five_currents_gives_eq_4_3():
    currents = (0.3, 0.6, 0.9, 1.2, 1.5)
    c3, c2, c1, c0 = THESIS
    rows = [
        _Area(i, c3 * i**3 + c2 * i**2 + c1 * i + c0, 1e-9, 8, 0.0, ("run.mcap",)) for i in currents
    ]
    est = _cubic(rows, StrutParams())
    assert [e.name for e in est] == [
        "cvv_area_c3_m2_A3",
        "cvv_area_c2_m2_A2",
        "cvv_area_c1_m2_A",
        "cvv_area_c0_m2",
    ]
    for e, true in zip(est, THESIS, strict=True):
        assert e.value == pytest.approx(true, abs=1e-12)
        assert e.se > 0 and e.low < true < e.high

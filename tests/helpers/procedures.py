"""Procedure texts for tests that need a real run but not a long one."""

from __future__ import annotations


def short_cycle(name: str, *, half_stroke_mm: float = 5.0) -> str:
    """One constant-velocity cycle at 100 mm/s over ±``half_stroke_mm``, CVV 0.6 A,
    accumulator 1: about 1.5 s of bench time for the default ±5 mm."""
    return f"""
name = "{name}"
description = "one cycle at 100 mm/s over +-{half_stroke_mm:g} mm, CVV 0.6 A, accumulator 1"

[defaults]
accel_m_s2 = 5.0
dwell_s = 0.1
cvv_current_A = 0.6
accumulators = "1"

[[step]]
kind = "cycle"
label = "0.6 A, accumulator 1"
between_mm = [{-half_stroke_mm:g}, {half_stroke_mm:g}]
velocity_mm_s = 100
"""

"""Procedure text the identify tests share."""

#: the gas group's strokes: accumulator 1 slow and fast, accumulator 2, with 2 s holds
#: (the defaults and steps of a procedure; each test gives its own name and description)
SPRING_STROKES = """\
[defaults]
accel_m_s2 = 5.0
dwell_s = 2.0
cvv_current_A = 1.5
[[step]]
kind = "cycle"
label = "accumulator 1 slow"
between_mm = [-30, 30]
velocity_mm_s = 20
accumulators = "1"
[[step]]
kind = "cycle"
label = "accumulator 1 fast"
between_mm = [-30, 30]
velocity_mm_s = 200
accumulators = "1"
[[step]]
kind = "cycle"
label = "accumulator 2"
between_mm = [-8, 8]
velocity_mm_s = 50
accumulators = "2"
"""

"""The pre-run check: the whole plan against the rig's envelope, and the reference model's
predicted peak force and pressure against the rig's limits. Nothing moves.

Each ``Violation`` names the segment (index, label, the procedure line of the step that made it),
the quantity, the planned or predicted value and the limit. ``require_within_envelope`` raises
``PlanRefused`` (a ``ProcedureError``) listing them one line per segment.

Predictions drive the nominal model (``rig.model``, not the simulated bench's "true" strut) with
the plan's setpoint at the DAQ rate. They are a rehearsal, not a guarantee: the real strut
differs from the nominal model, which is why the runner checks every sample again.
"""

from __future__ import annotations

import importlib
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rigctl.errors import ProcedureError
from rigctl.procedure._format import load_procedure
from rigctl.procedure._plan import Plan, PlanSegment, build_plan
from rigctl.rig.config import RigConfig

#: a measuring stroke must cruise at its nominal velocity over at least this fraction of its
#: length: the analysis finds constant-velocity regions in the data (thesis 3.3, step 2) and
#: excludes the reversal transients
MIN_CRUISE_FRACTION = 0.2

#: quantity -> (display unit, scale from SI to it)
_DISPLAY: dict[str, tuple[str, float]] = {
    "displacement": ("mm", 1e3),
    "velocity": ("mm/s", 1e3),
    "acceleration": ("m/s²", 1.0),
    "cvv current": ("A", 1.0),
    "force": ("kN", 1e-3),
    "pressure": ("MPa", 1e-6),
    "constant-velocity length": ("mm", 1e3),
}


@dataclass(frozen=True)
class Violation:
    """One segment outside one limit. ``value`` and ``limit`` are SI."""

    segment: int
    label: str
    step: int
    line: int | None
    file: str
    quantity: str
    value: float
    limit: float
    #: "above" (value > limit), "below" (value < limit) or "short" (too little cruise)
    relation: str
    #: True when ``value`` is a reference-model prediction, False when it is planned
    predicted: bool = False

    def describe(self) -> str:
        """The quantity, value and limit in engineering units, e.g. ``velocity 1200 mm/s >
        limit 1100 mm/s``."""
        unit, scale = _DISPLAY[self.quantity]
        what = "predicted " if self.predicted else ""
        val, lim = self.value * scale, self.limit * scale
        if self.relation == "short":
            return (
                f"constant-velocity part {val:.3g} {unit} is shorter than "
                f"{MIN_CRUISE_FRACTION:.0%} of the stroke ({lim:.3g} {unit}): "
                "lengthen the stroke or raise accel_m_s2"
            )
        op = ">" if self.relation == "above" else "<"
        return f"{what}{self.quantity} {val:.4g} {unit} {op} limit {lim:.4g} {unit}"

    def where(self, *, with_file: bool = True) -> str:
        """``segment 3 ('label', step 2 at FILE:LINE)``; without the file: ``line LINE``."""
        line = "" if self.line is None else str(self.line)
        loc = (f"{self.file}:{line}" if line else self.file) if with_file else f"line {line}"
        return f"segment {self.segment} ({self.label!r}, step {self.step} at {loc})"

    def __str__(self) -> str:
        return f"{self.where()}: {self.describe()}"


@dataclass
class PlanRefused(ProcedureError):
    """The plan is outside the rig's envelope or limits; nothing was moved."""

    violations: tuple[Violation, ...] = ()

    def lines(self) -> list[str]:
        """One line per offending segment, every violated quantity of it on that line."""
        by_segment: dict[int, list[Violation]] = {}
        for v in self.violations:
            by_segment.setdefault(v.segment, []).append(v)
        # the file is named once, in the error's first line
        return [
            f"{vs[0].where(with_file=False)}: " + "; ".join(v.describe() for v in vs)
            for vs in by_segment.values()
        ]

    def __str__(self) -> str:
        return "\n".join([super().__str__(), *(f"  {line}" for line in self.lines())])


@dataclass
class Prediction:
    """Peak force and pressure the nominal reference model predicts, per plan segment (SI)."""

    dt_s: float
    n_samples: int
    elapsed_s: float
    #: max |force| per segment [N]
    force_peak_N: np.ndarray
    #: max of strut and accumulator pressures per segment [Pa]
    pressure_peak_Pa: np.ndarray
    #: min strut pressure per segment [Pa] (below about 0 the oil would cavitate)
    pressure_min_Pa: np.ndarray
    series: dict[str, np.ndarray] = field(default_factory=dict, repr=False)

    @property
    def force_max_N(self) -> float:
        return float(np.max(self.force_peak_N)) if self.force_peak_N.size else 0.0

    @property
    def pressure_max_Pa(self) -> float:
        return float(np.max(self.pressure_peak_Pa)) if self.pressure_peak_Pa.size else 0.0

    @property
    def force_max_segment(self) -> int:
        return int(np.argmax(self.force_peak_N))

    @property
    def pressure_max_segment(self) -> int:
        return int(np.argmax(self.pressure_peak_Pa))


_MODEL_MODULE = "rigctl.model.strut"


def model_unavailable() -> str | None:
    """Why the reference model (``rigctl.model.strut``) cannot be used, or None when it can."""
    try:
        module = importlib.import_module(_MODEL_MODULE)
    except ImportError as exc:
        return f"cannot import {_MODEL_MODULE}: {exc}"
    if not hasattr(module, "StrutModel"):
        return f"{_MODEL_MODULE} has no StrutModel"
    return None


def model_available() -> bool:
    """Whether the reference model (``rigctl.model.strut``) can be used for predictions."""
    return model_unavailable() is None


#: samples of setpoint per call of the compiled model in :func:`predict` (0.1-0.2 s of CPU)
PREDICT_BLOCK_SAMPLES = 200_000


def predict(
    plan: Plan, rig: RigConfig, dt: float | None = None, *, keep_series: bool = False
) -> Prediction | None:
    """Drive the nominal model ``rig.model`` with the plan's setpoint sampled every ``dt``
    (default: the DAQ period, the rate the model is built and tested for) and reduce its
    force and pressures to per-segment peaks. None when the model is not installed."""
    if not model_available():
        return None
    strut = importlib.import_module(_MODEL_MODULE)
    if dt is None:
        dt = 1.0 / rig.daq_rate_hz
    t0 = time.perf_counter()
    sp = plan.setpoint(dt)
    model = strut.StrutModel(rig.model)
    n = sp.t.size
    force = np.empty(n)
    p_strut = np.empty(n)
    p_max = np.empty(n)
    state = model.initial_state(
        bool(sp.valve1[0]), bool(sp.valve2[0]), displacement_m=float(sp.x[0])
    )
    # in blocks, each continuing from the last one's state (the same samples as one call): a
    # Ctrl-C is seen between blocks, not only after hours of setpoint have been simulated
    for i0 in range(0, n, PREDICT_BLOCK_SAMPLES):
        i1 = min(i0 + PREDICT_BLOCK_SAMPLES, n)
        part = slice(i0, i1)
        result, state = model.run(
            state,
            sp.t[part],
            sp.x[part],
            sp.current[part],
            sp.valve1[part],
            sp.valve2[part],
            v=sp.v[part],
        )
        force[part] = result.force
        p_strut[part] = result.p_strut
        np.maximum(result.p_strut, np.maximum(result.p_acc1, result.p_acc2), out=p_max[part])
    starts = plan.sample_starts(sp.t.size, dt)
    # a segment shorter than dt owns no sample of its own: it takes the next one
    starts = np.minimum(starts, sp.t.size - 1)
    f_peak = np.maximum.reduceat(np.abs(force), starts)
    p_peak = np.maximum.reduceat(p_max, starts)
    p_low = np.minimum.reduceat(p_strut, starts)
    elapsed = time.perf_counter() - t0
    series: dict[str, np.ndarray] = {}
    if keep_series:
        series = {"t": sp.t, "x": sp.x, "force": force, "p_strut": p_strut, "p_max": p_max}
    return Prediction(dt, int(sp.t.size), elapsed, f_peak, p_peak, p_low, series)


def check_plan(
    plan: Plan,
    rig: RigConfig,
    *,
    prediction: Prediction | None = None,
    predict_peaks: bool = True,
) -> list[Violation]:
    """Every way the plan leaves the rig's envelope or limits, in segment order.

    Checked per segment: start and target displacement against the displacement limits (the
    trapezoidal profile never overshoots its end points), velocity against the lower of the
    velocity limit and the actuator's, acceleration against the actuator's, the CVV current
    (also of actions inside the segment) against its limit, that a measuring stroke cruises at
    its velocity over at least ``MIN_CRUISE_FRACTION`` of its length, and, from the reference
    model (``prediction``, computed here when not given and ``predict_peaks``), the peak force
    and pressure against their limits.
    """
    lim, act = rig.limits, rig.actuator
    v_max = min(lim.velocity_max_m_s, act.velocity_max_m_s)
    out: list[Violation] = []
    if prediction is None and predict_peaks:
        prediction = predict(plan, rig)
    for i, seg in enumerate(plan.segments):

        def add(
            quantity: str,
            value: float,
            limit: float,
            relation: str,
            predicted: bool = False,
            seg: PlanSegment = seg,
        ) -> None:
            out.append(
                Violation(
                    segment=seg.index,
                    label=seg.label,
                    step=seg.step,
                    line=seg.line,
                    file=plan.source_path,
                    quantity=quantity,
                    value=float(value),
                    limit=float(limit),
                    relation=relation,
                    predicted=predicted,
                )
            )

        for x in (seg.start_m, seg.target_m, *seg.extent_m):
            if x > lim.displacement_max_m:
                add("displacement", x, lim.displacement_max_m, "above")
                break
            if x < lim.displacement_min_m:
                add("displacement", x, lim.displacement_min_m, "below")
                break
        speed = abs(seg.segment.velocity_m_s)
        if seg.kind != "hold" and speed > v_max:
            add("velocity", speed, v_max, "above")
        if seg.kind != "hold" and seg.accel_m_s2 > act.accel_max_m_s2:
            add("acceleration", seg.accel_m_s2, act.accel_max_m_s2, "above")
        currents = [seg.cvv_current_A, *(a.cvv_current_A for a in seg.actions)]
        if max(currents) > lim.cvv_current_max_A:
            add("cvv current", max(currents), lim.cvv_current_max_A, "above")
        if seg.kind == "stroke":
            cruise = seg.profile.v_peak * seg.profile.t_cruise
            if cruise < MIN_CRUISE_FRACTION * seg.stroke_m:
                add("constant-velocity length", cruise, MIN_CRUISE_FRACTION * seg.stroke_m, "short")
        if prediction is not None:
            if prediction.force_peak_N[i] > lim.force_max_N:
                add("force", prediction.force_peak_N[i], lim.force_max_N, "above", True)
            if prediction.pressure_peak_Pa[i] > lim.pressure_max_Pa:
                add("pressure", prediction.pressure_peak_Pa[i], lim.pressure_max_Pa, "above", True)
    return out


def require_within_envelope(
    plan: Plan,
    rig: RigConfig,
    *,
    prediction: Prediction | None = None,
    predict_peaks: bool = True,
) -> None:
    """Raise ``PlanRefused`` (one line per offending segment) when ``check_plan`` finds
    anything; return quietly otherwise."""
    violations = check_plan(plan, rig, prediction=prediction, predict_peaks=predict_peaks)
    if violations:
        raise refusal(plan, violations)


def refusal(plan: Plan, violations: list[Violation]) -> PlanRefused:
    """The ``PlanRefused`` error for ``violations`` of ``plan``."""
    n_seg = len({v.segment for v in violations})
    return PlanRefused(
        f"plan refused: {n_seg} of {len(plan)} segments outside the rig's envelope; "
        "nothing was moved",
        file=plan.source_path,
        violations=tuple(violations),
    )


def validate(
    path: str | Path,
    rig: RigConfig,
    *,
    predict_peaks: bool = True,
    progress: Callable[[str], Any] | None = None,
) -> Plan:
    """Load, expand and check a procedure for ``rig``: the plan, or ``ProcedureError``."""
    if progress:
        progress("reading procedure")
    procedure = load_procedure(path)
    plan = build_plan(procedure, rig)
    if progress:
        progress("checking the plan")
    require_within_envelope(plan, rig, predict_peaks=predict_peaks)
    return plan

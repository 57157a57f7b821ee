"""Where every physical constant of an analysis comes from: the run's metadata, the rig file the
user names (``rigctl analyze --rig FILE``) or the gas-charge record, and nothing else.

``resolve_constants`` reads them once, before any work, into ``Constants``: the values the
extraction is given as explicit arguments, and ``Constants.table`` (name, value, unit, source,
what it is used for), which the report and ``constants.csv`` show. Nothing falls back to the
thesis prototype in silence:

* a constant a result cannot do without (the piston area for every force; the strut's
  parameters for the reference model) that neither source gives is an ``AnalysisError``
  (exit 2) naming it and how to give it;
* a correction that can be left out (the filter-delay alignment of the channels, the
  oil-compliance correction of the valve-flow velocity, flagging readings at a sensor's range
  end, the friction look-up removed from the load-cell force) is left out when its constants
  are unknown, and ``Constants.skipped`` says so for the report's headline.

A parameter the run's model record lacks is filled in with the thesis prototype's for the
reference model only (its source says so); it is never taken for the record's own: the piston
area comes from the record's ``piston_diameter_m`` only when the record holds it (else the
refusal above), and the oil compliance and friction corrections are left out when the record
lacks one of their parameters.

Precedence: the rig file the user names wins over the run's records (an explicit choice, like
``--charge-record`` over the run's own charge record); where both give a value and they differ,
a finding says so (for the sensors: which are fitted, each filter and range). The DAQ rate is
the exception: it is not a constant of the rig but what the samples were taken at, the run's
own data (its 'rig' record, and the steps of its DAQ times),
which no rig file can change: the run's rate is used, and a rig file that gives another is
reported (a warning naming the file, ``[daq] rate_Hz``, both rates and the one used) instead
of silently making every velocity wrong by their ratio. A rig file's ``[model]`` table that
leaves a parameter out means the thesis prototype value (``rigctl/data/prototype.toml``); the
source column says that too.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rigctl._charge_record import CHARGE_PARAMETERS, GasCharge, override_rejected
from rigctl._charge_record import parse as parse_charge_record
from rigctl.analysis._robust import majority_median
from rigctl.analysis.findings import Finding
from rigctl.errors import AnalysisError, ChecklistError, RigctlError
from rigctl.model.params import PROTOTYPE_VALUES_KEY, StrutParams

#: the sensor channels, in the order the rig file and the calibration record list them
SENSOR_CHANNELS = (
    "displacement",
    "force",
    "p_strut",
    "p_acc1_oil",
    "p_acc1_gas",
    "p_acc2_oil",
    "p_acc2_gas",
)
#: metadata records holding the strut's nominal parameters, in order of preference
MODEL_RECORDS = ("model", "model_nominal")
#: the friction look-up's parameters (fig. 4.11), removed from the load-cell force
FRICTION_PARAMS = (
    "friction_enabled",
    "friction_static_compression_N",
    "friction_static_rebound_N",
    "friction_dynamic_compression_N",
    "friction_dynamic_rebound_N",
    "friction_peak_velocity_m_s",
    "friction_decay_velocity_m_s",
)
#: the rig record's piston area and the model record's diameter agree within this fraction: both
#: are written from one rig file with 9 significant digits, so more is a contradiction
AREA_REL_TOL = 1e-6
#: the oil compliance V_oil/β of the valve-flow velocity (eq. 4.7)
OIL_PARAMS = ("oil_compressibility_enabled", "oil_volume_m3", "oil_bulk_modulus_Pa")
#: the bench protocol carries the CVV current in steps of 1 mA (``rigctl/data/rig.dbc``,
#: CvvCurrent signals): the resolution currents are printed to when a run records none
PROTOCOL_CURRENT_RESOLUTION_A = 1e-3
PROTOCOL_CURRENT_SOURCE = "bench protocol (rig.dbc: CvvCurrent in 1 mA steps)"

RIG_HINT = "give the rig file the run was made on: rigctl analyze RUN --rig FILE"

#: how a model parameter's source begins when neither the run's model record nor the rig file's
#: [model] table gives it (``rigctl/data/prototype.toml``)
PROTOTYPE_SOURCE = "thesis prototype value"

#: a rig file's DAQ rate agrees with the steps of a run's DAQ times (when the run records no
#: rate) within this fraction: a DAQ clock is good to well under 0.1 %, and a rate off by this
#: much moves every velocity by as much
DAQ_STEP_REL_TOL = 1e-3


@dataclass(frozen=True)
class Constant:
    """One row of the provenance table."""

    name: str
    value: Any
    unit: str
    source: str
    used_for: str


@dataclass(frozen=True)
class RigFile:
    """What ``--rig FILE`` gives, in the form a run records it (``RigConfig.metadata()``,
    ``RigConfig.calibration_metadata()``) plus the nominal model and which of its parameters
    the file's ``[model]`` table sets."""

    path: str
    rig: Mapping[str, str]
    calibration: Mapping[str, str]
    model: StrutParams
    model_keys: frozenset[str] = frozenset()

    @property
    def source(self) -> str:
        return f"--rig {self.path}"

    def model_source(self, name: str) -> str:
        if name in self.model_keys:
            return f"{self.source} [model]"
        return f"{self.source} ({PROTOTYPE_SOURCE}: its [model] does not set it)"


@dataclass(frozen=True)
class ChannelFilter:
    """A sensor's analogue low-pass, as recorded: Butterworth cut-off [Hz] and order."""

    cutoff_hz: float
    order: int


@dataclass
class ChargeUse:
    """Which gas-charge values the model uses, and from where."""

    #: the record's source ("run metadata 'gas_charge'", a path), None without a record
    source: str | None
    #: the record's status ("complete", "incomplete", "" when it has none)
    status: str
    #: the StrutParams overrides taken from the record
    overrides: dict[str, float]
    #: what the report says about it, in one sentence
    summary: str
    #: the record itself (operator, pressures, overrides: the report's gas-charge section)
    record: GasCharge | None = None


@dataclass(frozen=True)
class ParamsFileUse:
    """The parameter file given with ``--params``: which parameters it set, and where the
    others came from (None: not used, the run has no parameters for the rest)."""

    file: str
    names: tuple[str, ...]
    others: str | None


@dataclass
class Constants:
    """The resolved constants (SI) and where each came from."""

    piston_area_m2: float
    rate_hz: float
    #: per channel, its filter; only when every fitted channel's filter is known (else empty)
    filters: dict[str, ChannelFilter]
    #: per channel, its range (low, high) [SI]; channels without a recorded range are absent
    ranges: dict[str, tuple[float, float]]
    #: the channels with a sensor fitted; None when neither source says
    present: frozenset[str] | None
    #: the strut's parameters (nominal, with the charge record applied); None when unknown
    params: StrutParams | None
    params_source: str
    #: V_oil/β [m³/Pa] for the valve-flow velocity; None when unknown (correction skipped)
    oil_compliance_m3_Pa: float | None
    current_resolution_A: float
    charge: ChargeUse
    table: list[Constant] = field(default_factory=list)
    #: corrections left out for want of a constant, in words (the report's headline)
    skipped: list[str] = field(default_factory=list)
    findings: list[Finding] = field(default_factory=list)
    #: the ``--params`` file and the parameters it set (the headlines say so)
    params_file: ParamsFileUse | None = None
    #: per strut parameter, where its value came from (empty without ``params``)
    param_sources: dict[str, str] = field(default_factory=dict)
    #: the friction look-up is known (from the run's model record or the rig file, none of its
    #: parameters filled in): it is removed from the load-cell force
    friction_known: bool = False
    #: the CVV spool's lag behind the coil current [s] (``cvv_time_constant_s``) when the run's
    #: model record, the rig file or ``--params`` states it; None when only the thesis
    #: prototype's value would give it (the settling after a current change then rests on the
    #: measured current alone, ``rigctl.analysis.regions``)
    cvv_time_constant_s: float | None = None
    cvv_time_constant_source: str = ""

    @property
    def friction_params(self) -> StrutParams | None:
        """The parameters whose friction look-up is removed from the load-cell force (None:
        it is not known, the force keeps its friction)."""
        return self.params if self.friction_known else None

    def source_of(self, name: str) -> str:
        """Where the constant ``name`` of the table came from ("" when the table has none)."""
        return next((c.source for c in self.table if c.name == name), "")

    def table_rows(self) -> list[dict[str, Any]]:
        return [
            {
                "name": c.name,
                "value": c.value,
                "unit": c.unit,
                "source": c.source,
                "used_for": c.used_for,
            }
            for c in self.table
        ]


def _float(record: Mapping[str, str] | None, key: str) -> float:
    if not record or key not in record:
        return math.nan
    try:
        return float(record[key])
    except ValueError:
        return math.nan


def _parse(value: str) -> Any:
    text = value.strip()
    if text.lower() in ("true", "false"):
        return text.lower() == "true"
    try:
        return float(text)
    except ValueError:
        return text


def model_from_record(record: Mapping[str, str]) -> tuple[StrutParams, list[str]]:
    """StrutParams from a metadata record of ``name -> str(value)``, and the parameters the
    record lacks (a run written before they existed; they keep the package's thesis value, and
    their source says so). Unknown keys are ignored (a record may carry descriptive entries)."""
    specs = StrutParams.specs()
    missing = [name for name in specs if name not in record]
    try:
        params = StrutParams().replace({k: _parse(v) for k, v in record.items() if k in specs})
    except RigctlError as exc:
        raise AnalysisError(
            f"the run's model record is invalid: {exc.message}",
            field=exc.field,
            value=exc.value,
            allowed=exc.allowed,
        ) from None
    return params, missing


def _charge(
    metadata: Mapping[str, Mapping[str, str]], text: str | None, where: str
) -> GasCharge | None:
    """The charge record (``rigctl._charge_record``): the one given, else the run's own; a
    record without a ``model_overrides`` table is refused (it cannot say what was charged)."""
    if text is None and "json" in metadata.get("gas_charge", {}):
        text, where = metadata["gas_charge"]["json"], "run metadata 'gas_charge'"
    if text is None:
        return None
    charge = parse_charge_record(text, where)
    if not charge.has_overrides:
        raise ChecklistError(
            "gas-charge record has no model_overrides table",
            file=where,
            field="model_overrides",
            hint="write it with `rigctl checklist gas-charge`",
        )
    return charge


def resolve_constants(
    metadata: Mapping[str, Mapping[str, str]],
    time_ns: np.ndarray,
    *,
    rig_file: RigFile | None = None,
    model: bool = True,
    charge_record: str | None = None,
    charge_source: str = "",
    params_file: str | None = None,
    run_path: str | Path | None = None,
    seq: np.ndarray | None = None,
) -> Constants:
    """Every constant of the analysis, with its source (module docstring).

    ``run_path``: the run's file, which a refusal names.
    ``params_file``: a parameter file (``--params``, e.g. written by ``rigctl identify``) whose
    values win over the run's model and the charge record; each says it came from there.
    ``time_ns``: the samples' DAQ times, for the rate of a run that records none; ``seq``
    their sample counter, which tells the steps over lost samples (``mean_step_ns``).
    ``model``: the reference model is wanted (its parameters are then required).
    ``AnalysisError`` (exit 2) for a required constant that no source gives.
    """
    table: list[Constant] = []
    skipped: list[str] = []
    findings: list[Finding] = []
    run_rig = metadata.get("rig", {})
    run_cal = metadata.get("calibration", {})

    def row(name: str, value: Any, unit: str, source: str, used_for: str) -> None:
        table.append(Constant(name, value, unit, source, used_for))

    def disagree(name: str, run_value: Any, used: Any, unit: str) -> None:
        if rig_file is None:
            return
        findings.append(
            Finding(
                "warning",
                "constants",
                f"{name}: the run records {run_value:g} {unit}, {rig_file.source} gives "
                f"{used:g} {unit}; the rig file's value is used",
            )
        )

    # --- the strut's parameters (the model, oil compliance, friction look-up) ------------------
    record_name = next((n for n in MODEL_RECORDS if metadata.get(n)), None)
    params: StrutParams | None = None
    param_source: dict[str, str] = {}
    #: the model record, when it holds the piston diameter itself (not filled in)
    from_record: set[str] = set()
    if rig_file is not None:
        params = rig_file.model
        param_source = {name: rig_file.model_source(name) for name in StrutParams.specs()}
        params_source = f"{rig_file.source} [model]"
    elif record_name is not None:
        params, lacking = model_from_record(metadata[record_name])
        if "piston_diameter_m" not in lacking:
            from_record.add(record_name)
        where = f"run metadata '{record_name}'"
        param_source = dict.fromkeys(StrutParams.specs(), where)
        listed = metadata[record_name].get(PROTOTYPE_VALUES_KEY, "")
        for name in (n.strip() for n in listed.split(",")):
            if name in param_source:  # written by the recorder, from its rig file's default
                param_source[name] = (
                    f"{where}: {PROTOTYPE_SOURCE} (the rig file it was recorded with does not "
                    "set it)"
                )
        for name in lacking:
            param_source[name] = f"{PROTOTYPE_SOURCE} (not in the run's '{record_name}')"
        if lacking:
            findings.append(
                Finding(
                    "info",
                    "constants",
                    f"the run's '{record_name}' record lacks {', '.join(lacking)}: "
                    "the thesis prototype values are used",
                )
            )
        params_source = where
    else:
        params_source = "none: the run has no model record and no --rig FILE was given"
    if model and params is None:
        raise AnalysisError(
            "the reference model needs the strut's parameters: the run has no model record "
            "(metadata 'model_nominal')",
            file=run_path,
            field="model_nominal",
            hint="give them with --rig FILE (its [model] table), or leave the comparison out "
            "with --no-model",
        )

    # --- piston area: every force from a pressure -----------------------------------------
    area_run = _float(run_rig, "piston_area_m2")
    if rig_file is not None:
        area = _float(rig_file.rig, "piston_area_m2")
        area_source = rig_file.model_source("piston_diameter_m")
        if math.isfinite(area_run) and not math.isclose(area_run, area, rel_tol=1e-6):
            disagree("piston area", area_run * 1e6, area * 1e6, "mm²")
    elif math.isfinite(area_run) and area_run > 0:
        area, area_source = area_run, "run metadata 'rig'"
        if (
            params is not None
            and record_name in from_record
            and not math.isclose(area_run, params.piston_area_m2, rel_tol=AREA_REL_TOL)
        ):
            findings.append(
                Finding(
                    "warning",
                    "constants",
                    f"piston area: the run's 'rig' record gives piston_area_m2 = "
                    f"{area_run * 1e6:.4g} mm², its '{record_name}' record piston_diameter_m = "
                    f"{params.piston_diameter_m * 1e3:.4g} mm ({params.piston_area_m2 * 1e6:.4g} "
                    "mm²); the rig record's area is used for every force from a pressure, the "
                    "model record's for the reference model",
                )
            )
    elif params is not None and record_name is not None and record_name in from_record:
        # only a diameter the record holds: one it lacks is the thesis' 32 mm, not the run's
        area = params.piston_area_m2
        area_source = f"run metadata '{record_name}' (piston_diameter_m)"
    else:
        raise AnalysisError(
            f"the piston area is not known: {_area_missing(run_rig, record_name)}; every "
            "force from a pressure needs it, and the thesis prototype's 32 mm is not assumed",
            file=run_path,
            field="piston_area_m2",
            hint=RIG_HINT,
        )
    row("piston_area", area, "m2", area_source, "every force from a pressure (eq. 3.2)")

    # --- DAQ rate: the run's own (module docstring) ----------------------------------------
    try:
        rate, rate_source = _daq_rate(run_rig, time_ns, rig_file, seq)
    except _RecordedRateContradicted as bad:
        # the samples' own clock says when they were taken; a record that says otherwise is
        # wrong, and taking it would scale every velocity, filter and delay by the ratio
        rate = bad.stepped
        rate_source = (
            "mean step of the samples' DAQ times; not run metadata 'rig''s "
            f"{bad.recorded:g} Hz, which contradicts them"
        )
        ratio = bad.recorded / bad.stepped
        findings.append(
            Finding(
                "warning",
                "constants",
                f"DAQ rate: the run's 'rig' record gives daq_rate_Hz = {bad.recorded:g} Hz, "
                f"but its DAQ times step by {bad.step_ns / 1e6:.6g} ms (their mean step: "
                f"{bad.stepped:.6g} Hz); the steps' {bad.stepped:.6g} Hz is "
                f"used (the record's would scale every velocity by {ratio:.6f}, "
                f"{(ratio - 1) * 100:+.3g} %); check the DAQ's rate setting",
            )
        )
    rate_rig = _float(rig_file.rig, "daq_rate_Hz") if rig_file is not None else math.nan
    if (
        rig_file is not None
        and rate_rig > 0  # NaN when the rig file gives none
        and rate_source != rig_file.source
        and not math.isclose(rate_rig, rate, rel_tol=DAQ_STEP_REL_TOL)
    ):
        findings.append(
            Finding(
                "warning",
                "constants",
                f"DAQ rate: {rig_file.path} gives [daq] rate_Hz = {rate_rig:g} Hz, the run "
                f"was recorded at {rate:g} Hz ({rate_source}); the run's {rate:g} Hz is "
                f"used (the rig file's would scale every velocity by "
                f"{rate_rig / rate:.6f}); is {rig_file.path} the rig file of this run?",
            )
        )
        rate_source += f"; not {rig_file.source}'s {rate_rig:g} Hz, which contradicts it"
    row("daq_rate", rate, "Hz", rate_source, "velocity, contiguity, filter delays")

    # --- sensors: which are fitted, their filters and ranges -------------------------------
    cal = dict(rig_file.calibration) if rig_file is not None else dict(run_cal)
    cal_source = (
        f"{rig_file.source} [sensors]" if rig_file is not None else "run metadata 'calibration'"
    )
    present = _present(cal, rig_file.rig if rig_file is not None else run_rig)
    if rig_file is not None:
        findings += _sensor_disagreements(run_cal, run_rig, cal, present, rig_file.source)
    if present is None:
        row(
            "sensors_fitted",
            "unknown",
            "",
            "none: the run has no rig or calibration record",
            "a channel that reads NaN throughout is reported as lost",
        )
    else:
        row(
            "sensors_fitted",
            ", ".join(c for c in SENSOR_CHANNELS if c in present) or "none",
            "",
            cal_source if cal else "run metadata 'rig' (sensors_present)",
            "which channels exist (an absent one is not a lost one)",
        )
    fitted = [c for c in SENSOR_CHANNELS if present is None or c in present]
    filters: dict[str, ChannelFilter] = {}
    unknown_filter: list[str] = []
    for name in fitted:
        fc, order = _float(cal, f"{name}.filter_Hz"), _float(cal, f"{name}.filter_order")
        if math.isfinite(fc) and fc > 0 and math.isfinite(order) and order >= 1:
            filters[name] = ChannelFilter(fc, int(order))
            row(f"{name}.filter_cutoff", fc, "Hz", cal_source, "filter-delay alignment")
            row(f"{name}.filter_order", int(order), "", cal_source, "filter-delay alignment")
        else:
            unknown_filter.append(name)
    if unknown_filter:
        # aligning some channels and not others skews them against each other: all or none
        filters = {}
        what = (
            "the run has no calibration record"
            if not cal
            else f"no filter recorded for {', '.join(unknown_filter)}"
        )
        skipped.append(
            f"channel filter delays not compensated: {what} ({RIG_HINT}); the pressures then "
            "lag the load cell by their filters' unknown delays (0.9 ms on the thesis bench, "
            "several ms behind a 50 Hz filter), which reads as friction that grows with the "
            "pressure rate"
        )
    ranges: dict[str, tuple[float, float]] = {}
    unknown_range: list[str] = []
    for name in fitted:
        lo, hi = _float(cal, f"{name}.range_min"), _float(cal, f"{name}.range_max")
        if math.isfinite(lo) and math.isfinite(hi) and hi > lo:
            ranges[name] = (lo, hi)
            row(f"{name}.range", f"[{lo:g}, {hi:g}]", _unit(name), cal_source, "clipped readings")
        else:
            unknown_range.append(name)
    if unknown_range:
        skipped.append(
            "readings at the end of a sensor's range not flagged for "
            f"{', '.join(unknown_range)}: no range recorded ({RIG_HINT})"
        )

    # --- charge record ---------------------------------------------------------------------
    record = _charge(metadata, charge_record, charge_source)
    charge = ChargeUse(None, "", {}, "no gas-charge record: the model uses the nominal charge")
    if record is not None:
        status = record.status or ""
        overrides = dict(record.model_overrides)
        if params is not None and overrides:
            try:
                params = params.replace(overrides, file=record.source)
            except RigctlError as exc:
                raise override_rejected(record, exc) from None
        for name in overrides:
            state = f" ({status})" if status else ""
            param_source[name] = f"charge record {record.source}{state}"
        charge = ChargeUse(record.source, status, overrides, "", record)
        charge.summary = _charge_summary(charge, record)
        if not record.complete:
            findings.append(Finding("warning", "charge", charge.summary))
        if overrides:
            params_source += f", charge values from {record.source}"
    file_use: ParamsFileUse | None = None
    if params_file is not None:
        from rigctl.model.params import read_param_file

        names = tuple(sorted(read_param_file(params_file)[0]))
        file_use = ParamsFileUse(str(params_file), names, params_source if params else None)
    if params_file is not None and params is not None:
        params = StrutParams.from_toml(params_file, base=params)
        for name in names:
            param_source[name] = f"--params {params_file}"
        params_source += f", values of --params {params_file}"
    if params is not None:
        for name in CHARGE_PARAMETERS:
            spec = StrutParams.specs()[name]
            row(name, getattr(params, name), spec.unit, param_source[name], "reference model")

    # --- oil compliance and the friction look-up -------------------------------------------
    # corrections that can be left out: with a constant the run's model record lacks (filled
    # in with the thesis prototype's, e.g. its 0.3 l of oil) they are left out and said so,
    # not applied with a value the run never gave
    compliance: float | None = None
    friction_known = params is not None
    oil_lacking = _filled_in(params, param_source, OIL_PARAMS, "oil_compressibility_enabled")
    friction_lacking = _filled_in(params, param_source, FRICTION_PARAMS, "friction_enabled")
    if params is not None and oil_lacking:
        skipped.append(
            "F–V velocity is the piston velocity, not the valve-flow velocity: the run's "
            f"'{record_name}' record lacks {', '.join(oil_lacking)} of the oil compliance "
            f"(the thesis prototype's is not assumed; {RIG_HINT})"
        )
    if params is not None and friction_lacking:
        friction_known = False
        skipped.append(
            "the load-cell force estimate keeps the friction: the run's "
            f"'{record_name}' record lacks {', '.join(friction_lacking)} of the friction "
            f"look-up (the thesis prototype's is not assumed; {RIG_HINT})"
        )
    if params is not None:
        if oil_lacking:
            for name in OIL_PARAMS:
                spec = StrutParams.specs()[name]
                row(name, getattr(params, name), spec.unit, param_source[name], "not used")
        elif params.oil_compressibility_enabled:
            compliance = params.oil_volume_m3 / params.oil_bulk_modulus_Pa
            for name in ("oil_volume_m3", "oil_bulk_modulus_Pa"):
                spec = StrutParams.specs()[name]
                row(name, getattr(params, name), spec.unit, param_source[name], "valve velocity")
        else:
            compliance = 0.0
            row(
                "oil_compressibility_enabled",
                False,
                "",
                param_source["oil_compressibility_enabled"],
                "valve velocity = piston velocity",
            )
        for name in FRICTION_PARAMS:
            spec = StrutParams.specs()[name]
            row(
                name,
                getattr(params, name),
                spec.unit,
                param_source[name],
                "friction look-up removed from the load-cell force"
                if friction_known
                else "not used",
            )
    else:
        skipped.append(
            "F–V velocity is the piston velocity, not the valve-flow velocity: the oil "
            f"compliance (oil volume and bulk modulus) is unknown ({RIG_HINT})"
        )
        skipped.append(
            "the load-cell force estimate keeps the friction: no friction look-up is known "
            f"({RIG_HINT})"
        )

    # --- the CVV's response: the settling after a current change ---------------------------
    spool_tau: float | None = None
    spool_source = ""
    if params is not None:
        spool_source = param_source["cvv_time_constant_s"]
        stated = PROTOTYPE_SOURCE not in spool_source
        if stated:
            spool_tau = float(params.cvv_time_constant_s)
        row(
            "cvv_time_constant_s",
            params.cvv_time_constant_s,
            "s",
            spool_source,
            "the CVV's settling after a current change (regions)"
            if stated
            else "not used: the thesis prototype's value is not this valve's; the settling "
            "after a current change rests on the measured current alone",
        )

    # --- CVV current resolution (how currents are printed) ---------------------------------
    res = _float(run_rig, "cvv_current_resolution_A")
    if rig_file is not None and math.isfinite(_float(rig_file.rig, "cvv_current_resolution_A")):
        res, res_source = _float(rig_file.rig, "cvv_current_resolution_A"), rig_file.source
    elif math.isfinite(res) and res > 0:
        res_source = "run metadata 'rig'"
    else:
        res, res_source = PROTOCOL_CURRENT_RESOLUTION_A, PROTOCOL_CURRENT_SOURCE
    row("cvv_current_resolution", res, "A", res_source, "currents as printed")

    return Constants(
        piston_area_m2=area,
        rate_hz=rate,
        filters=filters,
        ranges=ranges,
        present=present,
        params=params,
        params_source=params_source,
        param_sources=dict(param_source) if params is not None else {},
        oil_compliance_m3_Pa=compliance,
        current_resolution_A=res,
        charge=charge,
        table=table,
        skipped=skipped,
        findings=findings,
        params_file=file_use,
        friction_known=friction_known and params is not None,
        cvv_time_constant_s=spool_tau,
        cvv_time_constant_source=spool_source,
    )


def _filled_in(
    params: StrutParams | None, sources: Mapping[str, str], names: Sequence[str], switch: str
) -> list[str]:
    """Those of ``names`` (a correction's parameters, ``switch`` the one that turns it on) that
    the run's model record lacks and no other source gave: filled in with the thesis
    prototype's value (their source begins with ``PROTOTYPE_SOURCE``). When the switch is given
    and off, the others are not needed."""
    if params is None:
        return []
    filled = [n for n in names if sources.get(n, "").startswith(PROTOTYPE_SOURCE)]
    if switch not in filled and not getattr(params, switch):
        return []
    return filled


def _area_missing(run_rig: Mapping[str, str], record_name: str | None) -> str:
    """Which records were looked in for the piston area, and what each lacks, in words."""
    rig = (
        "the run has no 'rig' record"
        if not run_rig
        else "the run's 'rig' record has no valid piston_area_m2"
        if "piston_area_m2" in run_rig
        else "the run's 'rig' record has no piston_area_m2"
    )
    if record_name is None:
        return f"{rig} and no model record (metadata 'model_nominal')"
    return f"{rig}, and its '{record_name}' record has no piston_diameter_m"


class _RecordedRateContradicted(Exception):
    """The run's 'rig' record gives a DAQ rate its own DAQ times do not step at."""

    def __init__(self, recorded: float, stepped: float, step_ns: float) -> None:
        super().__init__(recorded, stepped)
        self.recorded, self.stepped, self.step_ns = recorded, stepped, step_ns


#: without a sample counter, a step of the DAQ times longer than this many median steps (or not
#: positive) is taken as a gap and left out of the mean step: one lost sample makes a step of
#: two periods
GAP_STEPS = 1.5
#: with a sample counter, a step where it went on by one and the time by more than this many
#: median steps (or not forward) is a clock jump, left out of the mean step: stamps that jitter
#: or are rounded keep their steps within one period of it
JUMP_STEPS = 2.0


def mean_step_ns(time_ns: np.ndarray, seq: np.ndarray | None = None) -> float:
    """The DAQ times' mean step [ns] over their regular steps: (Σ Δt) / count. With the
    sample counter ``seq``, the steps where it went on by one, less clock jumps (not forward,
    or longer than ``JUMP_STEPS`` median steps); without it, the steps up to ``GAP_STEPS``
    median steps.

    Within a stretch without gaps Σ Δt is the span from its first to its last time, so the mean
    step is good to the times' resolution over the whole stretch: stamps rounded to float32
    (3.8 µs at t = 60 s) or jittering by 0.2 ms give the period to parts in 10⁷ over a minute.
    Their median step is not: the steps of rounded stamps take a few values, and the median is
    one of them (0.200271 ms for 0.2 ms stamped in float32 seconds, 0.13 % off)."""
    steps: np.ndarray = np.diff(np.asarray(time_ns, dtype=np.int64)).astype(float)
    if steps.size == 0:
        return math.nan
    if seq is not None and len(seq) == len(time_ns):
        on = np.diff(np.asarray(seq, dtype=np.uint32)) == 1  # wraps as the counter does
        median = majority_median(steps[on]) if on.any() else math.nan
        regular = on & (steps > 0) & (steps <= JUMP_STEPS * median)
    else:
        median = majority_median(steps)
        regular = (steps > 0) & (steps <= GAP_STEPS * median)
    if not regular.any():
        return math.nan
    return float(steps[regular].sum()) / int(regular.sum())


def _daq_rate(
    run_rig: Mapping[str, str],
    time_ns: np.ndarray,
    rig_file: RigFile | None,
    seq: np.ndarray | None = None,
) -> tuple[float, str]:
    """(rate [Hz], its source): the rate the run records, where the mean step of its DAQ times
    (``mean_step_ns``) agrees (within ``DAQ_STEP_REL_TOL``; ``_RecordedRateContradicted``
    where it does not); without one, the rig file's where it agrees with that step, else the
    rate that step gives."""
    rate_run = _float(run_rig, "daq_rate_Hz")
    if math.isfinite(rate_run) and rate_run > 0:
        if time_ns.size < 2:  # no times to check it by (the analysis in blocks gives none)
            return rate_run, "run metadata 'rig'"
        step = mean_step_ns(time_ns, seq)
        if not step > 0:
            raise AnalysisError("DAQ time does not increase", field="daq_time_ns")
        if math.isclose(rate_run, 1e9 / step, rel_tol=DAQ_STEP_REL_TOL):
            return rate_run, "run metadata 'rig'"
        raise _RecordedRateContradicted(rate_run, 1e9 / step, step)
    if time_ns.size < 2:
        raise AnalysisError("too few samples to find the DAQ rate", value=int(time_ns.size))
    step = mean_step_ns(time_ns, seq)
    if not step > 0:
        raise AnalysisError("DAQ time does not increase", field="daq_time_ns")
    rate_rig = _float(rig_file.rig, "daq_rate_Hz") if rig_file is not None else math.nan
    if (
        rig_file is not None
        and rate_rig > 0  # NaN when the rig file gives none
        and math.isclose(rate_rig, 1e9 / step, rel_tol=DAQ_STEP_REL_TOL)
    ):
        return rate_rig, rig_file.source
    return 1e9 / step, "mean step of the samples' DAQ times"


def _unit(channel: str) -> str:
    return {"displacement": "m", "force": "N"}.get(channel, "Pa")


def _present(cal: Mapping[str, str], rig: Mapping[str, str]) -> frozenset[str] | None:
    """The fitted channels: from the calibration record's ``<name>.present``, else the rig
    record's ``sensors_present``; None when neither says."""
    flags = {c: cal.get(f"{c}.present") for c in SENSOR_CHANNELS}
    if all(v is not None for v in flags.values()):
        return frozenset(c for c, v in flags.items() if str(v).lower() == "true")
    listed = rig.get("sensors_present")
    if listed is not None:
        return frozenset(s for s in listed.split(",") if s)
    return None


#: the calibration record's per-sensor keys that ``--rig FILE`` replaces, with their meaning
SENSOR_RECORD_KEYS = {
    "filter_Hz": ("filter cut-off", "Hz"),
    "filter_order": ("filter order", ""),
    "range_min": ("range minimum", ""),  # in the channel's unit
    "range_max": ("range maximum", ""),
}


def _sensor_disagreements(
    run_cal: Mapping[str, str],
    run_rig: Mapping[str, str],
    cal: Mapping[str, str],
    present: frozenset[str] | None,
    source: str,
) -> list[Finding]:
    """Where the run's own sensor records (its calibration record, its rig record's
    ``sensors_present``) say otherwise than the rig file given, which wins (module docstring,
    "Precedence"): one warning per difference, naming both values."""
    out: list[Finding] = []
    run_present = _present(run_cal, run_rig)
    if run_present is not None and present is not None and run_present != present:
        parts = []
        if present - run_present:
            parts.append(
                f"{', '.join(c for c in SENSOR_CHANNELS if c in present - run_present)} fitted "
                "by the rig file and not by the run's records (such a channel then reads as "
                "lost)"
            )
        if run_present - present:
            parts.append(
                f"{', '.join(c for c in SENSOR_CHANNELS if c in run_present - present)} fitted "
                "by the run's records and not by the rig file (its readings are then not used)"
            )
        out.append(
            Finding(
                "warning",
                "constants",
                f"sensors fitted: {'; '.join(parts)}; {source}'s list is used: is it the rig "
                "file of this run?",
            )
        )
    if not run_cal:
        return out
    for name in SENSOR_CHANNELS:
        if present is not None and name not in present:
            continue
        for key, (what, unit) in SENSOR_RECORD_KEYS.items():
            ran, given = _float(run_cal, f"{name}.{key}"), _float(cal, f"{name}.{key}")
            if math.isfinite(ran) and math.isfinite(given) and ran != given:
                u = f" {_unit(name)}" if key.startswith("range") else f" {unit}" if unit else ""
                out.append(
                    Finding(
                        "warning",
                        "constants",
                        f"{name} {what}: the run's calibration record gives {ran:g}{u}, "
                        f"{source} gives {given:g}{u}; the rig file's value is used",
                    )
                )
    return out


def _charge_summary(charge: ChargeUse, record: GasCharge) -> str:
    """One sentence: which charge values the model uses and why (the record's status)."""
    values = _values_text(charge.overrides.items())
    lacking = record.incomplete()
    head = (
        f"gas-charge record {charge.source} (complete)"
        if lacking is None
        else f"gas-charge record {charge.source} is incomplete ({lacking})"
    )
    if not charge.overrides:
        return f"{head}: it holds no charge values; the model uses the nominal charge"
    rest = [n for n in CHARGE_PARAMETERS if n not in charge.overrides]
    tail = f"; nominal for {', '.join(rest)}" if rest else ""
    return f"{head}: the model uses {values}{tail}"


def _values_text(items: Iterable[tuple[str, float]]) -> str:
    out = []
    for name, value in items:
        if name.endswith("_Pa"):
            out.append(f"{name} = {value / 1e6:.4g} MPa")
        elif name.endswith("_m3"):
            out.append(f"{name} = {value * 1e3:.4g} l")
        elif name.endswith("_K"):
            out.append(f"{name} = {value:.5g} K")
        else:
            out.append(f"{name} = {value:g}")
    return ", ".join(out)

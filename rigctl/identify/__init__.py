"""Identification: the strut's own model parameters from its bench runs (``rigctl identify``).

Each group of parameters is identified from the runs that excite it, from the analysis' public
results (``rigctl.analysis.pipeline.analyze_run``) and, for the gas spring, the reference model
driven by the measured inputs:

* ``gas``: ``acc{1,2}_charge_pressure_Pa`` and ``thermal_time_constant_s``, from the gas
  pressures of spring runs (``_gas``);
* ``friction``: ``friction_{static,dynamic}_{compression,rebound}_N``, from the friction table
  (``_friction``);
* ``blowoff``: ``blowoff_preload_{compression,rebound}_m`` (the opening pressure of eq. 4.4),
  from the blow-off knees (``_blowoff``);
* ``cvv``: the effective area at each CVV current (a table) and ``blowoff_parallel_area_m2``
  from the F–V points below blow-off by the orifice law (``_cvv``);
* ``cvv_response``: ``cvv_time_constant_s`` (the spool's lag behind the coil current) and the
  measured t10/t63/t90 of the force, from CVV current switches inside constant-velocity
  strokes (``_cvv_step``);
* ``sv10``: ``sv10_delay_{c2,c1,c0}`` (eq. 4.18, the switching delay against the pressure drop)
  and the delay at round drops, from valves opened onto an accumulator at another pressure
  (``_sv10``);
* ``oil``: ``oil_bulk_modulus_Pa`` (the compliance V_oil/β, with V_oil nominal), from strokes of
  the locked strut (``_oil``).

A value converted with a nominal constant that is the thesis prototype's, not the run's or the
user's (the oil volume for β, the blow-off spring and seat for the preload), is *derived*, not
identified (``Estimate.rests_on``): written so that ``--params`` gives the model what was
measured, but without an SE or interval, marked so in every output, and beside the quantity the
data do determine (the compliance, the opening pressure), which carries them.

The sv10 and oil groups are identified first: the other groups' models (the gas fit drives the
strut model through every valve switch and locked stroke of its runs) use their values.

Every identified value carries its standard error, its 95 % interval, the runs it came from and
the residual of its fit (``Estimate``); a parameter the runs do not determine stays nominal and
is listed with the reason (``Undetermined``). ``write_results`` writes the parameter file that
``--params`` reads (``StrutParams.from_toml``: flat ``name = value``, then the standard error of
each identified value in a ``[standard_error]`` table, ``read_standard_errors``; everything else
is TOML comments) and, in ``<out>.identify/``, every value as CSV (``parameters.csv``: group,
parameter, status, value, unit, se, ci95_low, ci95_high, nominal, runs, residual, n, n_of, note;
``n`` the count the value's SE rests on and ``n_of`` what it counts), the correlations and
``report.html`` (each fit: data, identified and nominal model, residuals; ``_report``).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from rigctl.errors import ParameterError
from rigctl.identify._blowoff import identify_blowoff
from rigctl.identify._cvv import identify_cvv
from rigctl.identify._cvv_step import NAME as CVV_LAG_NAME
from rigctl.identify._cvv_step import identify_cvv_response
from rigctl.identify._friction import identify_friction
from rigctl.identify._gas import PARAMETERS as GAS_PARAMETERS
from rigctl.identify._gas import identify_gas
from rigctl.identify._oil import identify_oil
from rigctl.identify._result import (
    CONFIDENCE,
    GROUPS,
    N_OF_SHORT,
    NOMINAL_N_OF,
    Estimate,
    GroupResult,
    Undetermined,
)
from rigctl.identify._runs import IdentifyError, Run, load_runs
from rigctl.identify._sv10 import identify_sv10
from rigctl.model.params import STANDARD_ERROR_TABLE, StrutParams, read_standard_errors

__all__ = [
    "CONFIDENCE",
    "GROUPS",
    "NOMINAL_N_OF",
    "N_OF_SHORT",
    "Estimate",
    "GroupResult",
    "Identification",
    "IdentifyError",
    "Undetermined",
    "companion_dir",
    "identify",
    "parse_fix",
    "write_results",
    "written_standard_errors",
]

#: groups identified before the others, whose values (and --fix values of their parameters)
#: the later groups' models use: a gas fit through SV10 switches and locked strokes with the
#: nominal delays and oil read a drawn strut's charge 0.3-0.4 of its tolerance off, with the
#: identified ones within 0.01 (tests/identify/test_coverage.py's struts, seed 1). Their SEs
#: are not carried into the later fits: those take them as exact
FIRST = ("sv10", "oil")
_PRIOR_PARAMETERS = (
    "sv10_delay_c2_s_MPa2",
    "sv10_delay_c1_s_MPa",
    "sv10_delay_c0_s",
    "oil_bulk_modulus_Pa",
)

#: the groups that read the measured CVV current (the samples' ``cvv_current``), and why: a
#: run that records none (an imported run whose map gives no current channel) is not used by
#: them, and the output says so, instead of a current taken as 0 A (the hardest damping)
MEASURED_CURRENT = {
    "gas": "its model is driven by the measured current, the damping of every stroke",
    "cvv_response": "it times the spool against the measured coil current at each switch",
}
#: the groups whose points each need a CVV current: the commanded one of the segment markers,
#: else the measured one (``rigctl.analysis.regions``)
POINT_CURRENT = ("cvv", "blowoff")
#: the parameters of the groups of ``MEASURED_CURRENT``, left nominal without a current
_CURRENT_PARAMETERS = {"gas": GAS_PARAMETERS, "cvv_response": (CVV_LAG_NAME,)}

_IDENTIFIERS: dict[str, Callable[[list[Run], dict[str, float]], GroupResult]] = {
    "gas": identify_gas,
    "friction": identify_friction,
    "blowoff": identify_blowoff,
    "cvv": identify_cvv,
    "cvv_response": identify_cvv_response,
    "sv10": identify_sv10,
    "oil": identify_oil,
}


@dataclass
class Identification:
    """The result of one ``identify`` call."""

    runs: list[str]
    nominal: StrutParams
    nominal_source: str
    groups: list[GroupResult]
    fixed: dict[str, float]
    notes: list[str] = field(default_factory=list)
    #: the analysed runs (for the report's figures; not written)
    loaded: list[Run] = field(default_factory=list, repr=False)

    @property
    def estimates(self) -> list[Estimate]:
        return [e for g in self.groups for e in g.estimates]


def parse_fix(items: Sequence[str]) -> dict[str, float]:
    """``NAME=VALUE`` strings -> {name: value}; names and ranges those of ``StrutParams``.

    A name given twice with different values is refused (naming both), not the last taken."""
    specs = StrutParams.specs()
    out: dict[str, float] = {}
    for item in items:
        name, sep, text = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise IdentifyError(
                "--fix takes NAME=VALUE",
                field="--fix",
                value=item,
                allowed="e.g. --fix thermal_time_constant_s=6.5",
            )
        if name not in specs:
            raise ParameterError(
                "unknown parameter (`rigctl model params` lists them)", field="--fix", value=name
            )
        try:
            value = float(text)
        except ValueError:
            raise IdentifyError(
                "not a number", field=f"--fix {name}", value=text, allowed=specs[name].allowed()
            ) from None
        refused = specs[name].refusal(value)
        if refused is not None:
            problem, allowed, hint = refused
            if not specs[name].check(value):
                problem = "outside the parameter's range"
            raise ParameterError(
                problem, field=f"--fix {name}", value=value, allowed=allowed, hint=hint
            )
        if name in out and out[name] != value:
            raise IdentifyError(
                f"given twice, as {out[name]!r} and {value!r}: which one to hold is ambiguous",
                field=f"--fix {name}",
                value=item,
                hint=f"give --fix {name}=VALUE once",
            )
        out[name] = value
    return out


def identify(
    paths: Sequence[Path],
    *,
    fix: dict[str, float] | None = None,
    only: Sequence[str] = (),
    progress: Callable[[str], None] | None = None,
    params: Path | None = None,
) -> Identification:
    """Identify every group (or those in ``only``) from ``paths`` (module docstring).

    ``params``: a parameter file whose values the nominal model takes (over the runs' model
    records) and whose ``[standard_error]`` table states uncertainties of nominal values that
    the groups carry into their estimates (v_p and v_d into the friction levels, ``_friction``).

    ``FIRST`` (sv10, oil) are identified before the others, whose models then use their values;
    the groups are returned in ``GROUPS`` order."""
    for g in only:
        if g not in GROUPS:
            raise IdentifyError("unknown group", field="--only", value=g, allowed=", ".join(GROUPS))
    fixed = dict(fix or {})
    runs, notes = load_runs(list(paths), progress, params)
    no_measured, no_current = _without_current(runs, notes)
    say = progress or (lambda _s: None)
    done: dict[str, GroupResult] = {}
    #: values of the groups identified first, for the models of the groups after them
    prior = {k: v for k, v in fixed.items() if k in _PRIOR_PARAMETERS}
    derived_first: set[str] = set()
    for name in (*FIRST, *(g for g in GROUPS if g not in FIRST)):
        if only and name not in only:
            done[name] = GroupResult(name, "skipped", "not asked for (--only)")
            continue
        identifier = _IDENTIFIERS.get(name)
        if identifier is None:
            done[name] = GroupResult(
                name,
                "not available",
                "this group is not identified yet by this version: its parameters stay nominal",
            )
            continue
        say(f"identifying {name}")
        group_runs = runs
        if name in MEASURED_CURRENT:
            group_runs = [r for r in runs if r.name not in no_measured]
        elif name in POINT_CURRENT:
            group_runs = [r for r in runs if r.name not in no_current]
        if not group_runs:
            done[name] = _no_current_result(name, runs)
            continue
        if name not in FIRST and prior:
            group_runs = [replace(r, nominal=r.nominal.replace(prior)) for r in group_runs]
        done[name] = identifier(group_runs, fixed)
        if name in FIRST:
            prior.update(
                {e.name: e.value for e in done[name].estimates if e.name in _PRIOR_PARAMETERS}
            )
            derived_first.update(e.name for e in done[name].estimates if e.status == "derived")
    identified_first = sorted(k for k in prior if k not in fixed)
    if identified_first:
        words = [
            f"{k} (derived: rests on a thesis prototype value)" if k in derived_first else k
            for k in identified_first
        ]
        notes.append(
            "the models of the other groups (the gas fit drives it through every valve switch "
            "and locked stroke) used the identified " + ", ".join(words)
        )
    return Identification(
        [r.name for r in runs],
        runs[0].nominal,
        runs[0].nominal_source,
        [done[name] for name in GROUPS],
        fixed,
        notes,
        runs,
    )


def _measured_current(run: Run) -> bool:
    s = run.analysis.samples
    if "cvv_current" not in s.columns:
        return False
    return bool(np.isfinite(s["cvv_current"].to_numpy(dtype=float)).any())


def _commanded_current(run: Run) -> bool:
    seg = run.analysis.segments
    if "cvv_current_A" not in seg.columns:
        return False
    return bool(np.isfinite(seg["cvv_current_A"].to_numpy(dtype=float)).any())


def _without_current(runs: list[Run], notes: list[str]) -> tuple[set[str], set[str]]:
    """The runs without a measured CVV current, and those without any (neither measured nor
    commanded by segment markers); a note for each, naming the groups it is not used for."""
    no_measured: set[str] = set()
    no_current: set[str] = set()
    for run in runs:
        if _measured_current(run):
            continue
        no_measured.add(run.name)
        why = "; ".join(f"{g}: {reason}" for g, reason in MEASURED_CURRENT.items())
        note = (
            f"{run.name}: no measured CVV current (its cvv_current channel holds no value, "
            "e.g. an imported run whose map gives none): not used for "
            f"{' and '.join(MEASURED_CURRENT)} ({why})"
        )
        if _commanded_current(run):
            note += f"; {' and '.join(POINT_CURRENT)} take the current its segments command"
        else:
            no_current.add(run.name)
            note += (
                f"; nor for {' and '.join(POINT_CURRENT)}: their points are per CVV current "
                "and no segment of the run commands one either"
            )
        notes.append(note)
    return no_measured, no_current


def _no_current_result(name: str, runs: list[Run]) -> GroupResult:
    """The group's result when none of ``runs`` records the CVV current it needs."""
    if name in MEASURED_CURRENT:
        what, where, reason = "a measured CVV current", "channel", MEASURED_CURRENT[name]
    else:
        what, where, reason = "a CVV current", "channel or segment markers", "its points are per"
        reason += " CVV current"
    message = (
        f"no run records {what} (cvv_current {where}): {reason}; record or import the current "
        "to identify it"
    )
    nominal = runs[0].nominal
    specs = nominal.specs()
    undetermined = [
        Undetermined(p, name, float(getattr(nominal, p)), specs[p].unit, f"no run records {what}")
        for p in _CURRENT_PARAMETERS.get(name, ())
    ]
    return GroupResult(name, "refused", message, undetermined=undetermined)


def companion_dir(out: Path) -> Path:
    """``strut.toml`` -> ``strut.identify/`` (the tables beside the parameter file)."""
    return out.with_name(out.stem + ".identify")


def _g(value: float) -> str:
    return "n/a" if not math.isfinite(value) else f"{value:.6g}"


def written_standard_errors(result: Identification) -> dict[str, float]:
    """{name: SE} of the identified values the parameter file carries (``--params`` names),
    for its ``[standard_error]`` table: values with a finite SE; not the fixed or nominal."""
    return {
        e.name: e.se
        for e in result.estimates
        if e.name in StrutParams.specs() and math.isfinite(e.se) and e.se >= 0
    }


def write_results(result: Identification, out: Path) -> list[Path]:
    """Write the parameter file and its companion tables; returns the paths written.

    The parameter file is read back with ``StrutParams.from_toml`` before this returns: what is
    written is what ``--params`` accepts.
    """
    if not result.estimates and not result.fixed:
        raise IdentifyError(
            "nothing identified: no group asked for is excited or determined by these runs "
            "(see the groups above); no parameter file written",
            file=out,
        )
    out = Path(out)
    lines = [
        "# Strut parameters identified by `rigctl identify`, "
        + datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        f"# from {len(result.runs)} run(s): " + ", ".join(result.runs),
        f"# nominal model: {result.nominal_source} of {result.runs[0]}",
        "# Read by --params (flat `name = value`); the comments are for people and are ignored.",
        f"# Each value: standard error (SE), {CONFIDENCE:.0%} interval, runs, fit residual.",
        "# A parameter not written here keeps its nominal value (the reasons are listed).",
        f"# Every value as CSV and the correlations: {companion_dir(out).name}/",
    ]
    lines += [f"# note: {n}" for n in result.notes]
    for name, value in result.fixed.items():
        lines += ["", f"# {name}: fixed by --fix (not identified)", f"{name} = {value!r}"]
    for g in result.groups:
        lines += ["", f"# --- {g.group}: {g.status}. {g.message}"]
        for e in g.estimates:
            if e.rests_on:  # the value the model needs, not a measurement (Estimate)
                lines.append(
                    f"# {e.name}: no SE, no interval; "
                    f"nominal {_g(e.nominal)} {e.unit}; runs: {', '.join(e.runs)}; {e.note}"
                )
            else:
                lines.append(
                    f"# {e.name}: SE {_g(e.se)} {e.unit}, {CONFIDENCE:.0%} interval "
                    f"[{_g(e.low)}, {_g(e.high)}] {e.unit}, nominal {_g(e.nominal)} {e.unit}; "
                    f"runs: {', '.join(e.runs)}; residual: {e.residual}"
                    + (f"; {e.note}" if e.note else "")
                )
            if e.name in StrutParams.specs():
                lines.append(f"{e.name} = {e.value!r}")
            else:  # a table value (e.g. the CVV area at one current): no --params name
                lines.append(f"#   {e.name} = {e.value!r}  (table value, not read by --params)")
        for u in g.undetermined:
            lines.append(f"# {u.name}: stays nominal ({_g(u.nominal)} {u.unit}): {u.reason}")
        for x in g.left_out:
            alone = ", ".join(f"{n} {_g(v)} (SE {_g(s)}) {u}" for n, v, s, u in x.estimates)
            lines.append(
                f"# left out of the {g.group} fit: {x.run}: {x.reason}; {x.rms}"
                + (f"; the run alone gives {alone}" if alone else "")
            )
    standard_errors = written_standard_errors(result)
    if standard_errors:
        # a TOML table takes every line after its header: it comes last
        lines += [
            "",
            "# The standard error of each identified value above, same name and unit, as",
            "# `--params` reads it (rigctl.model.params.read_standard_errors); a fixed or nominal",
            "# value has none, nor one whose SE is unknown (n/a above).",
            f"[{STANDARD_ERROR_TABLE}]",
        ]
        lines += [f"{name} = {se!r}" for name, se in standard_errors.items()]
    out.parent.mkdir(parents=True, exist_ok=True)
    # written beside, read back as --params will, then moved over any older file: a failure
    # leaves the old file as it was
    tmp = out.with_name(out.name + ".partial")
    tmp.write_text("\n".join(lines) + "\n", encoding="utf-8")
    try:
        StrutParams.from_toml(tmp)
        read_standard_errors(tmp)
    except ParameterError:
        tmp.unlink()
        raise
    tmp.replace(out)
    comp = companion_dir(out)
    comp.mkdir(exist_ok=True)
    params_csv = comp / "parameters.csv"
    with params_csv.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(
            [
                "group", "parameter", "status", "value", "unit", "se", "ci95_low", "ci95_high",
                "nominal", "runs", "residual", "n", "n_of", "note",
            ]
        )  # fmt: skip
        for name, value in result.fixed.items():
            w.writerow(
                ["", name, "fixed", repr(value), "", "", "", "", "", "", "", "", "", "--fix"]
            )
        for g in result.groups:
            for e in g.estimates:
                w.writerow(
                    [
                        g.group, e.name, e.status, repr(e.value), e.unit, repr(e.se),
                        repr(e.low), repr(e.high), repr(e.nominal), ";".join(e.runs),
                        e.residual, e.n, e.n_of, e.note,
                    ]
                )  # fmt: skip
            for u in g.undetermined:
                w.writerow(
                    [g.group, u.name, "nominal", repr(u.nominal), u.unit, "", "", "",
                     repr(u.nominal), "", "", 0, NOMINAL_N_OF, u.reason]
                )  # fmt: skip
    corr_csv = comp / "correlations.csv"
    with corr_csv.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["group", "parameter_a", "parameter_b", "correlation"])
        for g in result.groups:
            c = g.correlation
            for a in c.index:
                for b in c.columns:
                    w.writerow([g.group, a, b, repr(float(c.loc[a, b]))])
    written = [out, params_csv, corr_csv]
    if result.loaded:
        from rigctl.identify._report import write_report

        written.append(write_report(result, result.loaded, comp / "report.html"))
    return written

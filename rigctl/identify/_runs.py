"""The runs identification reads: analysed once each, all from one rig and one strut."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rigctl.analysis.constants import PROTOTYPE_SOURCE, resolve_constants
from rigctl.analysis.pipeline import Analysis, AnalysisOptions, analyze_run
from rigctl.errors import AnalysisError, RigctlError
from rigctl.model.params import NOMINAL_STANDARD_ERRORS, StrutParams

#: rig metadata that must agree between the runs of one identification: the same bench and
#: strut geometry (a different rig file hash alone is allowed and reported: a rig file is edited)
RIG_IDENTITY = ("name", "piston_area_m2")


#: nominal values whose stated standard error (``--params FILE`` [standard_error]) a group
#: carries into its estimates: the friction look-up's shape, into the friction levels
CARRIED_STANDARD_ERRORS = NOMINAL_STANDARD_ERRORS


class IdentifyError(RigctlError):
    """The runs given cannot be identified together, or a --fix / --only is malformed."""


@dataclass
class Run:
    """One analysed run and the nominal model it was recorded against (with the values of
    ``--params FILE`` where one is given); ``stated_se``: the standard errors of nominal values
    that FILE's ``[standard_error]`` table states, ``params_file`` FILE (None without one)."""

    path: Path
    analysis: Analysis
    nominal: StrutParams
    nominal_source: str
    stated_se: Mapping[str, float] = field(default_factory=dict)
    params_file: str | None = None
    #: the nominal values that are the thesis prototype's, not the run's or the user's (the
    #: run's model record lacks them and no --params gives them): name -> its source, in words
    prototype: Mapping[str, str] = field(default_factory=dict)
    #: where each nominal value came from (``Constants.param_sources``: the model record, the
    #: gas-charge record, --params FILE, the thesis prototype)
    sources: Mapping[str, str] = field(default_factory=dict)

    @property
    def name(self) -> str:
        return self.path.name

    def rests_on(self, *names: str) -> list[str]:
        """Of ``names`` (nominal values a result is computed with), those that are thesis
        prototype values, as "name = value unit (source)" (``Estimate.rests_on``)."""
        specs = StrutParams.specs()
        return [
            f"{n} = {getattr(self.nominal, n):g} {specs[n].unit}".rstrip()
            + f", the {self.prototype[n]}"
            for n in names
            if n in self.prototype
        ]


def load_runs(
    paths: Sequence[Path],
    progress: Callable[[str], None] | None = None,
    params_file: Path | None = None,
) -> tuple[list[Run], list[str]]:
    """Check the runs come from one rig, then analyse each (no model comparison).

    ``params_file``: a parameter file whose values the nominal model takes over the runs' model
    records (as ``rigctl analyze --params``) and whose ``[standard_error]`` table states the
    uncertainties of nominal values (``rigctl.model.params.read_standard_errors``).

    Returns the runs and notes (e.g. a rig file edited between runs). ``IdentifyError`` for
    runs of different rigs, or whose nominal models differ (the prior would be ambiguous),
    before any run is analysed.
    """
    from rigctl.recording import load_run

    if not paths:
        raise IdentifyError("no run given", allowed="one or more RUN.mcap files")
    notes: list[str] = []
    stated: dict[str, float] = {}
    if params_file is not None:
        from rigctl.model.params import read_standard_errors

        stated = read_standard_errors(params_file)  # a bad file is refused before any run
        unused = sorted(n for n in stated if n not in CARRIED_STANDARD_ERRORS)
        if unused:
            notes.append(
                f"--params {params_file} [standard_error] states {', '.join(unused)}: "
                "identification carries no uncertainty of these nominal values (only of "
                + ", ".join(CARRIED_STANDARD_ERRORS)
                + ", into the friction levels)"
            )
    say = progress or (lambda _s: None)
    loaded = []
    seen: set[Path] = set()
    for path in paths:
        path = Path(path)
        if path.resolve() in seen:
            raise IdentifyError("the same run is given twice", file=path)
        seen.add(path.resolve())
        say(f"reading {path.name}")
        loaded.append((path, load_run(path)))
        notes += _run_notes(path, loaded[-1][1])
    runs = [_pending(path, rec, params_file) for path, rec in loaded]
    for pending in runs:
        notes += [f"{pending.name}: {text}" for text in pending.warnings]
    _check_one_rig(runs, notes)
    out: list[Run] = []
    del loaded  # the analysis reads each file itself
    for pending in runs:
        say(f"analysing {pending.name}")
        analysis = analyze_run(pending.path, AnalysisOptions(model=False))
        out.append(
            Run(
                pending.path,
                analysis,
                pending.nominal,
                pending.source,
                stated,
                None if params_file is None else str(params_file),
                pending.prototype,
                pending.sources,
            )
        )
    return out, notes


def _run_notes(path: Path, rec: Any) -> list[str]:
    """What the run's events and backend record say about it that its values depend on: an
    abort (the samples after it are the bench's safe state) and injected faults (the values
    then describe the faulted bench, not the strut)."""
    notes = []
    events = rec.events
    if len(events) and "kind" in events:
        for _, ev in events[events["kind"] == "abort"].iterrows():
            notes.append(
                f"{path.name}: the run was aborted at {float(ev['t_s']):.3f} s ({ev['message']}); "
                "its segments after the abort are the bench's safe state"
            )
    faults = rec.metadata.get("backend", {}).get("faults", "")
    if faults:
        notes.append(
            f"{path.name}: recorded with injected faults ({faults}): what is identified from "
            "it describes the faulted bench, not the strut"
        )
    return notes


def _pending(path: Path, rec: Any, params_file: Path | None = None) -> _Pending:
    """The run's nominal model (its model record, with its gas-charge record applied, and the
    values of ``params_file``)."""
    try:
        consts = resolve_constants(
            rec.metadata,
            rec.samples["daq_time_ns"].to_numpy(),
            model=True,
            seq=rec.samples["seq"].to_numpy() if "seq" in rec.samples.columns else None,
            params_file=None if params_file is None else str(params_file),
        )
    except AnalysisError as exc:
        if exc.field == "piston_area_m2":
            raise IdentifyError(
                exc.message,
                file=path,
                field=exc.field,
                hint="a run recorded by `rigctl run` carries it; a run of another bench gets "
                "it when imported with the rig file of the strut (`rigctl import ... --rig "
                "FILE`)",
            ) from None
        if exc.field != "model_nominal":
            raise
        # the analysis' own hint names its options (--rig, --no-model), which identify has not
        raise IdentifyError(
            "the run records no model of the strut (metadata 'model_nominal'): there is no "
            "nominal to identify against",
            file=path,
            field="model_nominal",
            hint="runs recorded by `rigctl run` carry it; a run of another bench gets it when "
            "imported with the rig file of the strut (`rigctl import ... --rig FILE`, its "
            "[model] table)",
        ) from None
    if consts.params is None:
        raise IdentifyError(
            "the run records no model of the strut: there is no nominal to identify against",
            file=path,
            field="model_nominal",
        )
    # a model record that leaves parameters out: those are the thesis prototype's, and every
    # "nominal" that rests on them says so (the header of the parameter file, the messages)
    prototype = {
        name: src
        for name, src in consts.param_sources.items()
        if str(src).startswith(PROTOTYPE_SOURCE)
    }
    source = consts.params_source
    if prototype:
        source += f" (thesis prototype values where it gives none: {', '.join(prototype)})"
    # what the constants contradict (the rig record's piston area against the model record's
    # diameter): identification uses the analysis' resolution, and says so
    warnings = [
        f.message for f in consts.findings if f.severity == "warning" and f.topic == "constants"
    ]
    sources = {name: str(src) for name, src in consts.param_sources.items()}
    return _Pending(path, rec.metadata, consts.params, source, prototype, warnings, sources)


@dataclass
class _Pending:
    path: Path
    metadata: dict[str, dict[str, str]]
    nominal: StrutParams
    source: str
    prototype: dict[str, str] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    #: where each nominal value came from (``Constants.param_sources``)
    sources: dict[str, str] = field(default_factory=dict)

    @property
    def name(self) -> str:
        return self.path.name


#: the most significant digits ``_apart`` shows (a float's repr needs 17 at most)
_MAX_DIGITS = 17
#: the fewest it shows
_MIN_DIGITS = 4


def _apart(a: float, b: float) -> tuple[str, str]:
    """``a`` and ``b`` with the fewest significant digits (4 at least) that tell them apart."""
    digits = _MIN_DIGITS
    while digits < _MAX_DIGITS and f"{a:.{digits}g}" == f"{b:.{digits}g}":
        digits += 1
    return f"{a:.{digits}g}", f"{b:.{digits}g}"


def _check_one_rig(runs: list[_Pending], notes: list[str]) -> None:
    first = runs[0]
    rig0 = first.metadata.get("rig", {})
    for run in runs[1:]:
        rig = run.metadata.get("rig", {})
        for key in RIG_IDENTITY:
            if rig.get(key) != rig0.get(key):
                raise IdentifyError(
                    "runs of another rig: identification needs the runs of one strut on one "
                    f"bench ({first.name} has {key} = {rig0.get(key)!r})",
                    file=run.path,
                    field=f"rig.{key}",
                    value=rig.get(key),
                    allowed=repr(rig0.get(key)),
                )
        if rig.get("sha256") != rig0.get("sha256"):
            notes.append(
                f"{run.name}: recorded with a different rig file than {first.name} "
                "(same rig name and piston; the file was edited between the runs)"
            )
        diff = [
            n
            for n, value, _spec in run.nominal.items()
            if getattr(first.nominal, n) != value and not n.endswith("_charge_pressure_Pa")
        ]
        if diff:
            name = diff[0]
            unit = run.nominal.specs()[name].unit
            mine, theirs = _apart(getattr(run.nominal, name), getattr(first.nominal, name))
            raise IdentifyError(
                f"the run's nominal model differs from that of the first run: "
                f"{mine} {unit} here ({run.sources.get(name, run.source)}), {theirs} {unit} "
                f"in {first.name} ({first.sources.get(name, first.source)})"
                + (f"; {', '.join(diff[1:])} differ too" if len(diff) > 1 else "")
                + "; identification needs one nominal model for all its runs",
                file=run.path,
                field=name,
                hint="identify these runs apart, or give one nominal model for all of them with "
                "--params FILE (its values win over each run's records)",
            )

"""How a run counts its displacement, velocity, force and pressures, and bringing it to rigctl's.

rigctl analyses displacement, velocity and force positive in compression (the strut shortening,
the strut pushing back) and gauge pressures; its own runs say so in their ``conventions``
record (``rigctl.procedure.runner.SIGN_CONVENTIONS``), and ``rigctl import`` converts another
logger's columns to it. A file written by other software in rigctl's schema may count otherwise
and say so in the same record ("displacement": "positive in extension", "force": "positive in
tension"). Read as if it were rigctl's, such a run is analysed mirrored: every compression
stroke a rebound one, every friction and spring rate of the wrong sign, each of them "ok".

``read_signs`` reads the record's ``displacement``, ``velocity``, ``force`` and ``pressure``
entries. Each sign entry is read from what it says is positive (the words before any
"negative"): compression, shortening, bump, pushing (rigctl's) or extension, lengthening,
rebound, tension, pulling (the reverse). The velocity is the displacement's rate, so its entry
must agree with the displacement's. An entry that names neither, or both, or a velocity that
contradicts the displacement, or absolute pressures (which need the ambient pressure, a
constant the run does not give), is refused with the entry's text: the analysis would rest on
a guess. A run without the record (or without an entry) is read as the sample schema defines
its channels, and a finding says so.

The samples are then brought to rigctl's convention (``to_rigctl``): displacement and setpoint
negated where the displacement is counted in extension, the force where it is counted in
tension. The segment markers carry their own ``direction`` ("compression" / "rebound"), which
says how their velocities and positions are counted whatever the record says: a run whose
labelled moves all have velocities of the opposite sign to their direction has its segments'
velocities and positions negated too (``segments_to_rigctl``), one with some of each is refused.
"""

from __future__ import annotations

import contextlib
import math
import re
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import pandas as pd

from rigctl.analysis.findings import Finding
from rigctl.errors import AnalysisError

#: what rigctl's convention calls positive, by entry: displacement and velocity positive in
#: compression, the force positive when the strut pushes back in compression
RIGCTL_WORDS = ("compression", "shortening", "bump", "jounce", "push", "pushes", "pushing")
#: ... and what the reverse calls positive
REVERSE_WORDS = (
    "extension",
    "lengthening",
    "rebound",
    "droop",
    "tension",
    "pull",
    "pulls",
    "pulling",
)
#: the sample columns counted like the displacement, and like the force
DISPLACEMENT_COLUMNS = ("displacement", "setpoint")
FORCE_COLUMNS = ("force",)
#: the segment columns counted like the displacement (velocities and positions)
SEGMENT_COLUMNS = ("nominal_velocity_m_s", "velocity_m_s", "start_m", "target_m")
#: what rigctl's convention is, for the messages
RIGCTL_DISPLACEMENT = "positive in compression (strut shortening)"
RIGCTL_FORCE = "positive when the strut pushes back in compression"
RECORD = "conventions"


@dataclass(frozen=True)
class Signs:
    """The factors that bring the run's channels to rigctl's convention (+1 or −1), and what
    the reader must know about them."""

    displacement: float = 1.0
    force: float = 1.0
    segments: float = 1.0
    findings: list[Finding] = field(default_factory=list)

    @property
    def identity(self) -> bool:
        return self.displacement == self.force == self.segments == 1.0


def sign_of(text: str) -> float | None:
    """+1 when ``text`` calls rigctl's direction positive, −1 the reverse, None when it names
    neither or both (module docstring). Only the words before a "negative" count: "positive in
    compression, negative in extension" is rigctl's."""
    said = text.lower().split("negative")[0]
    words = set(re.findall(r"[a-z]+", said))
    ours, reverse = bool(words & set(RIGCTL_WORDS)), bool(words & set(REVERSE_WORDS))
    if ours == reverse:
        return None
    return 1.0 if ours else -1.0


def read_signs(
    metadata: dict[str, dict[str, str]], segments: pd.DataFrame | None, path: Any = None
) -> Signs:
    """The run's signs (module docstring); ``AnalysisError`` for an entry that cannot be read."""
    record = metadata.get(RECORD)
    findings: list[Finding] = []
    if not record:
        findings.append(
            Finding(
                "info",
                "recording",
                "no conventions record: displacement and velocity read as "
                f"{RIGCTL_DISPLACEMENT}, force as {RIGCTL_FORCE}, pressures as gauge, as the "
                "sample schema defines them",
            )
        )
        return Signs(segments=_segment_sign(segments, 1.0, path), findings=findings)

    def entry(name: str, rigctl: str) -> float:
        text = str(record.get(name, "") or "")
        if not text:
            findings.append(
                Finding(
                    "info",
                    "recording",
                    f"the conventions record has no {name} entry: read as {rigctl}, as the "
                    "sample schema defines it",
                )
            )
            return 1.0
        sign = sign_of(text)
        if sign is None:
            raise AnalysisError(
                f"the run's conventions record gives the {name} as {text!r}, which says neither "
                "that compression nor that extension is positive",
                file=path,
                field=f"{RECORD}.{name}",
                allowed=f"{rigctl}, or its reverse",
                hint="import the file with a map that states each channel's sign "
                "(rigctl import --map, scale = -1 for a reversed one)",
            )
        return sign

    displacement = entry("displacement", RIGCTL_DISPLACEMENT)
    velocity_text = str(record.get("velocity", "") or "")
    if velocity_text:
        velocity = sign_of(velocity_text)
        if velocity != displacement:
            raise AnalysisError(
                f"the run's conventions record counts the velocity {velocity_text!r} and the "
                f"displacement {record.get('displacement', '')!r}: the velocity is the "
                "displacement's rate, so the two must count the same direction positive",
                file=path,
                field=f"{RECORD}.velocity",
                allowed="the displacement's direction",
            )
    force = entry("force", RIGCTL_FORCE)
    pressure = str(record.get("pressure", "") or "")
    if "absolute" in pressure.lower():
        raise AnalysisError(
            f"the run's conventions record gives the pressures as {pressure!r}: rigctl "
            "analyses gauge pressures, and the ambient pressure to subtract is a constant the "
            "run does not give",
            file=path,
            field=f"{RECORD}.pressure",
            allowed="gauge",
            hint="import the file with a map that subtracts the ambient pressure "
            "(rigctl import --map, offset)",
        )
    for name, sign, text in (
        ("displacement and setpoint", displacement, record.get("displacement", "")),
        ("force", force, record.get("force", "")),
    ):
        if sign < 0:
            findings.append(
                Finding(
                    "info",
                    "recording",
                    f"the run's conventions record counts the {name.split(' ')[0]} "
                    f"{text!r}: its {name} are read negated, to rigctl's "
                    + (RIGCTL_FORCE if name == "force" else RIGCTL_DISPLACEMENT),
                )
            )
    segments_sign = _segment_sign(segments, displacement, path)
    if segments_sign < 0:
        findings.append(
            Finding(
                "info",
                "recording",
                "the segment markers count their velocities and positions positive in "
                "extension (each labelled move's velocity has the opposite sign of its "
                "direction): read negated",
            )
        )
    return Signs(displacement, force, segments_sign, findings)


def _segment_sign(segments: pd.DataFrame | None, fallback: float, path: Any) -> float:
    """+1 when the labelled moves' velocities have their directions' signs, −1 when all have
    the opposite, ``fallback`` (the record's) with no labelled move; ``AnalysisError`` for a
    mix."""
    if segments is None or not len(segments) or "direction" not in segments.columns:
        return fallback
    column = next((c for c in SEGMENT_COLUMNS[:2] if c in segments.columns), None)
    if column is None:
        return fallback
    direction = segments["direction"].astype(str).str.lower().to_numpy()
    velocity = pd.to_numeric(segments[column], errors="coerce").to_numpy(dtype=float)
    labelled = [
        (1.0 if d == "compression" else -1.0, v)
        for d, v in zip(direction, velocity, strict=True)
        if d in ("compression", "rebound") and math.isfinite(v) and v != 0.0
    ]
    if not labelled:
        return fallback
    agree = sum(1 for s, v in labelled if s * v > 0)
    if agree == len(labelled):
        return 1.0
    if agree == 0:
        return -1.0
    raise AnalysisError(
        f"the segment markers' velocities have their direction's sign in {agree} of "
        f"{len(labelled)} labelled moves and the opposite in the others: which way they count "
        "cannot be told",
        file=path,
        field=f"segments.{column}",
        allowed="every labelled move the sign of its direction, or every one the opposite",
    )


def _negated(frame: pd.DataFrame, columns: Iterable[str]) -> dict[str, Any]:
    return {c: -pd.to_numeric(frame[c], errors="coerce") for c in columns if c in frame.columns}


def to_rigctl(samples: pd.DataFrame, signs: Signs) -> pd.DataFrame:
    """``samples`` with the displacement, setpoint and force in rigctl's convention."""
    columns = (DISPLACEMENT_COLUMNS if signs.displacement < 0 else ()) + (
        FORCE_COLUMNS if signs.force < 0 else ()
    )
    change = _negated(samples, columns)
    return samples.assign(**change) if change else samples


def segments_to_rigctl(segments: pd.DataFrame, signs: Signs) -> pd.DataFrame:
    """``segments`` with their velocities, positions and actions' positions in rigctl's
    convention."""
    if signs.segments > 0 or not len(segments):
        return segments
    out = segments.assign(**_negated(segments, SEGMENT_COLUMNS))
    if "actions" in out.columns:
        out["actions"] = [_negated_actions(a) for a in out["actions"]]
    return out


def _negated_actions(actions: Any) -> Any:
    if not isinstance(actions, list | tuple):
        return actions
    out = []
    for act in actions:
        if isinstance(act, dict) and "at_position_m" in act:
            with contextlib.suppress(TypeError, ValueError):
                act = {**act, "at_position_m": -float(act["at_position_m"])}
        out.append(act)
    return out

"""Several analysed runs side by side (``rigctl compare``): the same characteristics, and their
differences against the first run (the reference, e.g. "before" a change).

F–V points are matched by direction, CVV current (to 10 mA), accumulator selection and velocity
(within ``VELOCITY_MATCH_REL`` of each other, the nominal velocity when recorded); spring bins by
accumulator selection, direction and displacement bin; blow-off and friction by their keys. A
point of one run with no partner in another is listed with an empty partner, not dropped.
"""

from __future__ import annotations

import html
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from rigctl.analysis.findings import iter_rows
from rigctl.analysis.report import _CSS, _embed, findings_html, html_table, write_tables
from rigctl.errors import AnalysisError

#: two F–V points are "the same velocity" within this fraction
VELOCITY_MATCH_REL = 0.05


def _fv_key(fv: pd.DataFrame) -> pd.DataFrame:
    v = fv["nominal_velocity_m_s"].where(
        np.isfinite(fv["nominal_velocity_m_s"]), fv["velocity_m_s"]
    )
    out = pd.DataFrame(
        {
            "direction": fv["direction"],
            "cvv_current_A": fv["cvv_current_A"].round(2),
            "accumulators": fv["accumulators"],
            "velocity_key_m_s": v,
            "velocity_m_s": fv["velocity_m_s"],
            "force_N": fv["force_N"],
        }
    )
    # repeated strokes at one condition: their mean
    return (
        out.groupby(["direction", "cvv_current_A", "accumulators", "velocity_key_m_s"])
        .agg(
            velocity_m_s=("velocity_m_s", "mean"),
            force_N=("force_N", "mean"),
            n=("force_N", "size"),
        )
        .reset_index()
    )


def fv_differences(analyses: Sequence[Any], names: Sequence[str]) -> pd.DataFrame:
    """One row per F–V condition of the reference run (first) and of the others' unmatched ones:
    the force of every run, and each run's difference to the reference [N] and [%]."""
    keys = [_fv_key(an.fv) for an in analyses]
    ref = keys[0]
    rows = []
    used: list[set[int]] = [set() for _ in analyses]
    for i, r in enumerate(iter_rows(ref)):
        row: dict[str, Any] = {
            "direction": r.direction,
            "cvv_current_A": r.cvv_current_A,
            "accumulators": r.accumulators,
            "velocity_m_s": r.velocity_m_s,
            f"force_N[{names[0]}]": r.force_N,
        }
        used[0].add(i)
        for k in range(1, len(analyses)):
            j = _match(keys[k], r, used[k])
            f = float(keys[k]["force_N"].iat[j]) if j is not None else math.nan
            row[f"force_N[{names[k]}]"] = f
            row[f"diff_N[{names[k]}]"] = f - r.force_N
            row[f"diff_pct[{names[k]}]"] = (
                100.0 * (f - r.force_N) / abs(r.force_N) if r.force_N else math.nan
            )
        rows.append(row)
    for k in range(1, len(analyses)):
        for j, r in enumerate(iter_rows(keys[k])):
            if j in used[k]:
                continue
            row = {
                "direction": r.direction,
                "cvv_current_A": r.cvv_current_A,
                "accumulators": r.accumulators,
                "velocity_m_s": r.velocity_m_s,
                f"force_N[{names[0]}]": math.nan,
                f"force_N[{names[k]}]": r.force_N,
            }
            rows.append(row)
    return pd.DataFrame(rows)


def _match(table: pd.DataFrame, r: Any, used: set[int]) -> int | None:
    """Position of the unused row of ``table`` at r's condition and nearest velocity (within
    VELOCITY_MATCH_REL), or None."""
    same = (
        (table["direction"] == r.direction).to_numpy()
        & (table["cvv_current_A"] == r.cvv_current_A).to_numpy()
        & (table["accumulators"] == r.accumulators).to_numpy()
    )
    key = table["velocity_key_m_s"].to_numpy(dtype=float)
    rel = np.abs(key - r.velocity_key_m_s) / max(abs(r.velocity_key_m_s), 1e-9)
    ok = same & (rel <= VELOCITY_MATCH_REL)
    ok[list(used)] = False
    if not ok.any():
        return None
    j = int(np.argmin(np.where(ok, rel, np.inf)))
    used.add(j)
    return j


def keyed_differences(
    tables: Sequence[pd.DataFrame], names: Sequence[str], keys: list[str], value: str
) -> pd.DataFrame:
    """Outer join of ``value`` by ``keys`` over the runs, with differences to the first."""
    merged: Any = None
    for t, name in zip(tables, names, strict=True):
        if len(t) == 0 or value not in t.columns:
            part = pd.DataFrame(columns=[*keys, f"{value}[{name}]"])
        else:
            part = t[[*keys, value]].copy()
            for k in keys:
                if part[k].dtype.kind == "f":
                    part[k] = part[k].round(4)
            part = part.groupby(keys, as_index=False).agg({value: "mean"})
            part = part.rename(columns={value: f"{value}[{name}]"})
        merged = part if merged is None else merged.merge(part, on=keys, how="outer")
    assert merged is not None
    ref = f"{value}[{names[0]}]"
    for name in names[1:]:
        merged[f"diff[{name}]"] = merged[f"{value}[{name}]"] - merged[ref]
    return merged


def compare_tables(analyses: Sequence[Any], names: Sequence[str]) -> dict[str, pd.DataFrame]:
    if len(analyses) < 2:
        raise AnalysisError("compare needs at least two runs", value=len(analyses), allowed=">= 2")
    spring = []
    for an in analyses:
        sp = an.spring.copy()
        if len(sp):
            sp["bin_m"] = (sp["displacement_m"] / 2e-3).round() * 2e-3
        else:
            sp["bin_m"] = []
        spring.append(sp)
    return {
        "compare_fv": fv_differences(analyses, names),
        "compare_blowoff": keyed_differences(
            [an.blowoff for an in analyses],
            names,
            ["direction", "cvv_current_A", "accumulators"],
            "blowoff_force_N",
        ),
        "compare_friction": keyed_differences(
            [an.friction_summary for an in analyses], names, ["direction"], "dynamic_N"
        ),
        "compare_spring": keyed_differences(
            spring, names, ["accumulators", "direction", "bin_m"], "spring_force_N"
        ),
    }


def write_compare(
    analyses: Sequence[Any], names: Sequence[str], out_dir: Path, fmt: str = "png"
) -> dict[str, Path]:
    """Tables, overlay figures and ``compare.html`` into ``out_dir``."""
    from rigctl.analysis.plots.analysis import compare_fv, compare_spring

    out_dir.mkdir(parents=True, exist_ok=True)
    tables = compare_tables(analyses, names)
    # each run's constants and their sources, side by side (the runs may differ in them)
    tables["compare_constants"] = pd.concat(
        [
            an.tables()["constants"].assign(run=name)
            for an, name in zip(analyses, names, strict=True)
        ],
        ignore_index=True,
    )
    files = dict(write_tables(tables, out_dir))
    figs = {
        "compare_fv": compare_fv(analyses, names, out_dir / f"compare_fv.{fmt}"),
        "compare_spring": compare_spring(analyses, names, out_dir / f"compare_spring.{fmt}"),
    }
    files.update({f"plot:{k}": v for k, v in figs.items()})
    parts = ['<h1>Comparison of runs</h1><p class="small">Reference: the first run. SI units.</p>']
    for an, name in zip(analyses, names, strict=True):
        parts.append(f"<h2>{html.escape(name)}: findings</h2>{findings_html(an.findings)}")
        parts.append(
            f"<h3>{html.escape(name)}: where each constant came from</h3>"
            + html_table(an.tables()["constants"])
        )
    parts += [
        "<h2>F–V points</h2>",
        _embed(figs["compare_fv"]),
        html_table(tables["compare_fv"]),
        "<h2>Blow-off</h2>",
        html_table(tables["compare_blowoff"]),
        "<h2>Dynamic friction</h2>",
        html_table(tables["compare_friction"]),
        "<h2>Spring</h2>",
        _embed(figs["compare_spring"]),
        html_table(tables["compare_spring"]),
    ]
    page = (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8"><title>rigctl compare'
        f"</title><style>{_CSS}</style></head><body>{''.join(parts)}</body></html>\n"
    )
    path = out_dir / "compare.html"
    path.write_text(page, encoding="utf-8")
    files["report"] = path
    return files

"""`rigctl plan`: validate and expand a procedure, predict its peaks, and say whether it may run.

Nothing moves. The verdict is the same check `rigctl run` makes before it arms the bench.
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from rigctl.cli import console, err_console

#: a segment whose lowest predicted strut pressure is within this of the model's cavitation
#: floor cavitates (the model holds p_strut exactly at the floor then) [Pa]
_FLOOR_MARGIN_PA = 1.0

if TYPE_CHECKING:
    from rigctl.procedure import Plan, Prediction


def plan(
    procedure: Annotated[
        Path,
        typer.Argument(help="Procedure file (TOML, unit-suffixed keys; see procedures/README.md)."),
    ],
    rig_file: Annotated[
        Path | None,
        typer.Option(
            "--rig",
            help="Rig file (TOML). Default: rigctl.toml's rig, else the packaged thesis prototype.",
        ),
    ] = None,
    csv_path: Annotated[
        Path | None,
        typer.Option(
            "--csv",
            help=(
                "Also write the segment table as CSV (SI: m, m/s, m/s², s, A, N, Pa; "
                "velocity + in compression). '-' writes to stdout."
            ),
        ),
    ] = None,
    no_model: Annotated[
        bool,
        typer.Option(
            "--no-model",
            help="Skip the reference-model prediction of peak force and pressure (envelope only).",
        ),
    ] = False,
) -> None:
    """Expand PROCEDURE into its segments and check them against the rig, without moving.

    Prints each segment (index, kind, nominal velocity in mm/s, + compression, stroke in mm,
    direction, CVV current in A, accumulators connected, duration in s, and the reference
    model's predicted peak force in kN and pressure in MPa), the total time and a verdict.
    Exits non-zero, with one line per offending segment, when the plan leaves the rig's
    envelope (displacement, velocity, acceleration, CVV current) or the predicted force or
    pressure exceeds the rig's limits.
    """
    from rigctl.cli._defaults import pick

    rig_file = pick("rig", rig_file, none="the packaged thesis prototype")
    import numpy as np

    from rigctl.procedure import (
        build_plan,
        check_plan,
        load_procedure,
        model_unavailable,
        predict,
        refusal,
    )
    from rigctl.rig.config import load_rig

    rig = load_rig(rig_file)
    proc = load_procedure(procedure)
    the_plan = build_plan(proc, rig)
    prediction = None
    model_note = ""
    if no_model:
        model_note = "prediction skipped (--no-model)"
    elif (why := model_unavailable()) is not None:
        model_note = f"prediction not available ({why}): force and pressure are not checked"
    else:
        with err_console.status("predicting peak force and pressure with the reference model"):
            prediction = predict(the_plan, rig)
    violations = check_plan(the_plan, rig, prediction=prediction, predict_peaks=False)
    bad = {v.segment for v in violations}

    _print_table(the_plan, prediction, bad)
    console.print(
        f"[bold]{the_plan.name}[/]: {len(the_plan)} segments, total time "
        f"{the_plan.duration_s:.1f} s ({the_plan.duration_s / 60:.1f} min), rig {rig.name!r}"
    )
    lim = rig.limits
    if prediction is not None:
        fi, pi = prediction.force_max_segment, prediction.pressure_max_segment
        console.print(
            f"peak predicted force {prediction.force_max_N / 1e3:.2f} kN (segment {fi}; "
            f"limit {lim.force_max_N / 1e3:g} kN), peak predicted pressure "
            f"{prediction.pressure_max_Pa / 1e6:.2f} MPa (segment {pi}; limit "
            f"{lim.pressure_max_Pa / 1e6:g} MPa); nominal model at "
            f"{1 / prediction.dt_s:g} Hz, {prediction.n_samples} samples in "
            f"{prediction.elapsed_s:.2f} s"
        )
        low = prediction.pressure_min_Pa
        # while the oil cavitates the model holds p_strut exactly at its floor (gauge here)
        floor = rig.model.cavitation_pressure_Pa - rig.model.atmospheric_pressure_Pa
        cavitating = low <= floor + _FLOOR_MARGIN_PA
        if low.size and rig.model.cavitation_enabled and bool(cavitating.any()):
            first = int(np.argmax(cavitating))
            console.print(
                f"note: the model predicts cavitation in {int(np.sum(cavitating))} segments "
                f"(first in segment {first}): the strut side sits at its "
                f"{rig.model.cavitation_pressure_Pa / 1e3:g} kPa abs floor there, so the "
                "rebound force is capped and builds again only once the cavity has closed; "
                "forces in those strokes are less certain"
            )
        elif low.size and float(low.min()) < 0.0:
            worst = int(np.argmin(low))
            absolute = low[worst] + rig.model.atmospheric_pressure_Pa
            below = (
                f"note: the model predicts a strut pressure below atmospheric in "
                f"{int(np.sum(low < 0.0))} segments (lowest {low[worst] / 1e6:.2f} MPa gauge, "
                f"{absolute / 1e3:.0f} kPa abs, segment {worst})"
            )
            if rig.model.cavitation_enabled:
                tail = (
                    ": above its cavitation floor of "
                    f"{rig.model.cavitation_pressure_Pa / 1e3:g} kPa abs, so the model does not "
                    "cavitate there, but air dissolved in the oil may come out of it; forces in "
                    "those rebound strokes are less certain"
                )
            else:
                tail = (
                    ": the oil may cavitate there, and this rig's model has cavitation off; "
                    "forces in those rebound strokes are less certain"
                )
            console.print(below + tail)
    else:
        console.print(model_note)

    if csv_path is not None:
        _write_csv(the_plan, prediction, csv_path)

    if violations:
        raise refusal(the_plan, violations)
    verdict = "within the rig's envelope" + (
        " and limits" if prediction is not None else " (limits on force and pressure unchecked)"
    )
    console.print(f"[bold green]OK[/]: plan is {verdict}; nothing was moved")


#: fewest characters the label column gets; with less room the label is left out
_LABEL_MIN_WIDTH = 16
#: characters between two columns (rich's padding of one on each side and the box's blank
#: separator), and the two blank box edges
_COLUMN_GAP = 3
_TABLE_EDGES = 2


def _print_table(the_plan: Plan, prediction: Prediction | None, bad: set[int]) -> None:
    """The segment table, fitted to the terminal: the numbers are never cut.

    With too little room the table gives way in this order: the label column goes, then the
    direction column (the sign of v says it), then a change inside a segment
    (``0.60→1.20@0mm``) moves to a second line of its cell.
    """
    from rich import box
    from rich.table import Table

    from rigctl.procedure import accumulators_of

    headers = (
        ("#", "right"),
        ("kind", "left"),
        ("v mm/s", "right"),
        ("stroke mm", "right"),
        ("direction", "left"),
        ("CVV A", "right"),
        ("acc", "left"),
        ("t s", "right"),
        ("F kN", "right"),
        ("p MPa", "right"),
    )
    direction_col, cvv_col, acc_col = 4, 5, 6
    rows: list[tuple[list[str], list[str], str | None]] = []
    for i, s in enumerate(the_plan.segments):
        cvv, acc = [f"{s.cvv_current_A:.2f}"], [s.accumulators]
        state = (s.cvv_current_A, s.accumulators)
        for x in s.actions:  # changes inside the segment, at a position
            now = (x.cvv_current_A, accumulators_of(x.valve1, x.valve2))
            where = f"@{x.at_position_m * 1e3:g}mm"
            if now[0] != state[0]:
                cvv.append(f"→{now[0]:.2f}{where}")
            if now[1] != state[1]:
                acc.append(f"→{now[1]}{where}")
            state = now
        force = pressure = ""
        if prediction is not None:
            force = f"{prediction.force_peak_N[i] / 1e3:.2f}"
            pressure = f"{prediction.pressure_peak_Pa[i] / 1e6:.2f}"
        cells = [
            str(s.index),
            s.kind,
            _velocity_cell(s),
            f"{s.stroke_m * 1e3:.1f}" if s.kind != "hold" else "",
            s.direction,
            "".join(cvv),
            "".join(acc),
            f"{s.duration_s:.2f}",
            force,
            pressure,
            s.label,
        ]
        split_cells = list(cells)
        split_cells[cvv_col], split_cells[acc_col] = "\n".join(cvv), "\n".join(acc)
        rows.append((cells, split_cells, "bold red" if s.index in bad else None))

    keep = [k for k in range(len(headers)) if prediction is not None or k < 8]

    def widths(columns: list[int], broken: bool) -> list[int]:
        out = []
        for k in columns:
            texts = [(b if broken else c)[k] for c, b, _ in rows]
            out.append(
                max([len(headers[k][0]), *(len(line) for t in texts for line in t.split("\n"))])
            )
        return out

    def needed(columns: list[int], broken: bool) -> int:
        return sum(widths(columns, broken)) + _COLUMN_GAP * (len(columns) - 1) + _TABLE_EDGES

    width = console.width
    columns, broken = keep, False
    if needed(columns, broken) > width:
        columns = [k for k in keep if k != direction_col]
    if needed(columns, broken) > width:
        broken = True
    room = width - needed(columns, broken) - _COLUMN_GAP
    show_label = room >= _LABEL_MIN_WIDTH

    table = Table(title=f"plan: {the_plan.name}", box=box.SIMPLE_HEAD, pad_edge=False)
    for k, w in zip(columns, widths(columns, broken), strict=True):
        name, justify = headers[k]
        table.add_column(name, justify=justify, no_wrap=True, min_width=w)  # type: ignore[arg-type]
    if show_label:
        table.add_column("label", no_wrap=True, overflow="ellipsis", max_width=room)
    for cells, broken_cells, style in rows:
        chosen = broken_cells if broken else cells
        table.add_row(
            *[chosen[k] for k in columns], *(chosen[-1:] if show_label else []), style=style
        )
    console.print(table)


def _write_csv(the_plan: Plan, prediction: Prediction | None, path: Path) -> None:
    import sys

    rows = []
    for i, s in enumerate(the_plan.segments):
        rec = s.to_record()
        rec["n_actions"] = len(rec.pop("actions"))
        rec["force_peak_N"] = "" if prediction is None else f"{prediction.force_peak_N[i]:.6g}"
        rec["pressure_peak_Pa"] = (
            "" if prediction is None else f"{prediction.pressure_peak_Pa[i]:.6g}"
        )
        rows.append(rec)
    # the columns are the segment record's fields (``PlanSegment.to_record``), in its order
    columns = list(rows[0])
    if str(path) == "-":
        writer = csv.DictWriter(sys.stdout, columns, lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
        return
    from rigctl.errors import RigctlError

    try:
        with path.open("w", newline="", encoding="utf-8") as fh:
            writer = csv.DictWriter(fh, columns)
            writer.writeheader()
            writer.writerows(rows)
    except OSError as exc:
        raise RigctlError(
            f"cannot write the segment table: {exc.strerror}",
            file=path,
            field="--csv",
            hint="give a file in an existing, writable folder, or '-' for stdout",
        ) from None
    err_console.print(f"segment table written to {path}")


def _velocity_cell(s: Any) -> str:
    """Nominal signed velocity [mm/s]; a sine segment's peak as ±; blank for a hold."""
    if s.kind == "hold":
        return ""
    if s.segment.is_sine:
        return f"±{s.segment.velocity_m_s * 1e3:.0f}"
    return f"{s.nominal_velocity_m_s * 1e3:+.0f}"


def register(app: typer.Typer) -> None:
    """Add this module's commands to the top-level app."""
    app.command("plan")(plan)

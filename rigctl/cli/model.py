"""`rigctl model ...`: the reference model of the strut from the command line.

Commands: ``damping`` (force-velocity curve), ``spring`` (gas-spring curve), ``simulate`` (the
whole strut driven by a time series), ``params`` (every parameter, its unit, source and range).
All take ``--params FILE.toml`` to override any subset of the parameters. Outputs are SI CSV
(``--csv PATH``, or ``--csv -`` for stdout) and figures (``--plot PATH.png|.svg``); without
either, a short summary is printed.

The model, numpy and matplotlib are imported inside the commands so that ``rigctl --help``
stays fast.
"""

from __future__ import annotations

import csv
import io
import math
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import typer
from rich.table import Table

from rigctl.cli import console, err_console
from rigctl.errors import ModelRangeError, ParameterError, RigctlError

if TYPE_CHECKING:
    from rigctl.model.params import StrutParams

model_app = typer.Typer(
    name="model",
    no_args_is_help=True,
    rich_markup_mode="rich",
    help=(
        "The reference model of the strut (thesis chapter 4): damping, gas spring, friction, "
        "the whole strut. SI units in every CSV; compression positive."
    ),
)

_PARAMS_HELP = (
    "TOML file overriding any subset of the model parameters (flat `name = value`, names and "
    "units as listed by `rigctl model params`)."
)
_CSV_HELP = "Write the curve as CSV (SI units) to PATH, or '-' for standard output."
_PLOT_HELP = "Write a figure to PATH (.png or .svg)."

#: terminal columns from which `model params` shows the sources in a column of their own
_PARAMS_WIDE = 140

#: velocities shown in the damping summary [m/s]
_SUMMARY_VELOCITIES = (0.05, 0.1, 0.25, 0.5, 1.0)
#: default spring-curve ranges per accumulator selection [mm], inside the actuator's ±100 mm
#: stroke and, for accumulator 2 alone, above the -34.31 mm where its floating piston bottoms out
_SPRING_RANGE_MM: dict[str, tuple[float, float]] = {
    "1": (-100.0, 100.0),
    "2": (-30.0, 35.0),
    "both": (-100.0, 100.0),
    "none": (-1.0, 1.0),
}
_SPRING_POINTS = 201
#: more points than this in one curve is a mistake (a step in m instead of mm, say)
_MAX_POINTS = 2_000_000


def register(app: typer.Typer) -> None:
    """Add this module's commands to the top-level app."""
    app.add_typer(model_app, name="model")


# --- helpers ----------------------------------------------------------------------------------
def _load_params(path: Path | None) -> StrutParams:
    """The model's parameters; says on stderr where they came from (stdout may be a CSV)."""
    from rigctl.model.params import StrutParams, read_param_file

    if path is None:
        err_console.print("model parameters: the thesis prototype's (no --params)")
        return StrutParams()
    from rich.markup import escape

    from rigctl.cli._params import nominal_text

    params = StrutParams.from_toml(path)
    names = sorted(read_param_file(path)[0])
    err_console.print(
        f"model parameters: {len(names)} from {path} ({', '.join(names) or 'none'}), "
        "the others the thesis prototype's",
        highlight=False,
    )
    err_console.print(
        escape(nominal_text(str(path), names, "the thesis prototype")), highlight=False
    )
    return params


def _write_csv(target: str, names: Sequence[str], columns: Sequence[Any], what: str) -> Path | None:
    """Write columns (equal-length arrays) as CSV to ``target`` ('-' is stdout)."""
    import numpy as np

    data = np.column_stack([np.asarray(c, dtype=np.float64) for c in columns])
    buf = io.StringIO()
    np.savetxt(buf, data, delimiter=",", fmt="%.10g", header=",".join(names), comments="")
    if target == "-":
        sys.stdout.write(buf.getvalue())
        sys.stdout.flush()
        return None
    path = Path(target)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(buf.getvalue(), encoding="utf-8")
    except OSError as exc:
        raise RigctlError(f"cannot write the {what} CSV: {exc.strerror}", file=path) from None
    return path


def _say_written(path: Path | None, what: str, to_stdout: bool) -> None:
    # with --csv - the CSV owns stdout; messages go to stderr
    out = err_console if to_stdout else console
    if path is not None:
        out.print(f"{what} written to [bold]{path}[/]", highlight=False)


#: figure formats --plot writes (the suffix chooses; matplotlib would silently add .png to a
#: path without one and write JPEG or PDF for other suffixes)
_PLOT_SUFFIXES = (".png", ".svg")

#: fastest strut velocity the model commands accept [m/s]: ten times the fastest stroke the
#: thesis measured and fitted the valve model to (1 m/s, fig. 4.7); beyond it a number is a
#: unit slip (mm/s for m/s) or a jump in the input, not a stroke
_VELOCITY_MAX_M_S = 10.0


def _check_plot_path(plot: Path | None) -> None:
    """--plot must name a file ending in .png or .svg, checked before any work is done."""
    if plot is None:
        return
    if plot.is_dir():
        raise RigctlError(
            "is a folder; --plot needs a file name",
            file=plot,
            field="--plot",
            allowed="PATH.png | PATH.svg",
        )
    if plot.suffix.lower() not in _PLOT_SUFFIXES:
        raise RigctlError(
            "unknown figure format",
            file=plot,
            field="--plot",
            value=plot.suffix or "(no suffix)",
            allowed=" | ".join(_PLOT_SUFFIXES),
        )


def _check_positive(name: str, value: float, unit: str) -> None:
    if not (math.isfinite(value) and value > 0):
        raise ParameterError("must be positive", field=name, value=value, allowed=f"> 0 {unit}")


def _allowed(spec: Any) -> str:
    """The range a parameter file may give, as a short text: '> 0', '0 <= x <= 1.5'; the
    plausible range where the parameter has one (``ParamSpec.plausible_minimum``)."""
    lo, hi = spec.minimum, spec.maximum
    lo_op = "<=" if spec.minimum_inclusive else "<"
    hi_op = "<=" if spec.maximum_inclusive else "<"
    if spec.plausible_minimum is not None:
        lo, lo_op = spec.plausible_minimum, "<="
    if spec.plausible_maximum is not None:
        hi, hi_op = spec.plausible_maximum, "<="
    if lo is None and hi is None:
        return "any"
    if hi is None:
        return f"{'>=' if lo_op == '<=' else '>'} {lo:g}"
    if lo is None:
        return f"{hi_op} {hi:g}"
    return f"{lo:g} {lo_op} x {hi_op} {hi:g}"


def _fmt(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


# --- damping ----------------------------------------------------------------------------------
@model_app.command()
def damping(
    current: float = typer.Option(
        ..., "--current", help="CVV coil current \\[A], 0 (hardest) to 1.5 (softest)."
    ),
    velocity_max: float = typer.Option(
        1.0, "--velocity-max", help="Largest strut velocity \\[m/s]; the curve spans -max..+max."
    ),
    step: float = typer.Option(0.01, "--step", help="Velocity step \\[m/s]."),
    extra_current: list[float] = typer.Option(  # noqa: B008 (typer's idiom)
        [],
        "--extra-current",
        metavar="A",
        help="Further CVV current \\[A] drawn in the plot; repeatable.",
    ),
    csv_out: str | None = typer.Option(None, "--csv", help=_CSV_HELP, metavar="PATH|-"),
    plot: Path | None = typer.Option(None, "--plot", help=_PLOT_HELP),  # noqa: B008
    params_file: Path | None = typer.Option(None, "--params", help=_PARAMS_HELP),  # noqa: B008
) -> None:
    """Damping pressure drop and force over strut velocity, compression and rebound.

    Velocity > 0 is compression (oil from the strut to the accumulators), and gives a positive
    pressure drop and force. Steady strokes: the valve block's characteristic (thesis eq. 4.21,
    CVV area eq. 4.3) times the piston area of the parameters (piston_diameter_m: 32 mm
    nominal, else --params FILE's); no spring, no friction.

    CSV columns (SI): velocity_m_s, delta_p_Pa, force_N.
    """
    import numpy as np

    from rigctl.model.damping import blowoff_points, check_current, damping_force

    params = _load_params(params_file)
    check_current(current, params, field="--current")
    for extra in extra_current:
        check_current(extra, params, field="--extra-current")
    _check_positive("--velocity-max", velocity_max, "m/s")
    if velocity_max > _VELOCITY_MAX_M_S:
        raise ParameterError(
            "beyond the model's velocity range",
            field="--velocity-max",
            value=velocity_max,
            allowed=f"0 < velocity <= {_VELOCITY_MAX_M_S:g} m/s",
            hint="velocities are in m/s",
        )
    _check_plot_path(plot)
    _check_positive("--step", step, "m/s")
    n = round(velocity_max / step)
    if n < 1 or 2 * n + 1 > _MAX_POINTS:
        raise ParameterError(
            "velocity range and step give an unusable number of points",
            field="--step",
            value=step,
            allowed=f"{velocity_max / (_MAX_POINTS // 2):g} <= step <= {velocity_max:g} m/s",
        )
    velocity = np.linspace(-n * step, n * step, 2 * n + 1)
    force = np.asarray(damping_force(velocity, current, params))
    delta_p = force / params.piston_area_m2
    comp, reb = blowoff_points(current, params)

    to_stdout = csv_out == "-"
    if csv_out is not None:
        path = _write_csv(
            csv_out,
            ("velocity_m_s", "delta_p_Pa", "force_N"),
            (velocity, delta_p, force),
            "damping",
        )
        _say_written(path, "damping curve", to_stdout)
    if plot is not None:
        from rigctl.analysis.plots.model import plot_damping

        others = {c: np.asarray(damping_force(velocity, c, params)) for c in extra_current}
        written = plot_damping(
            velocity,
            force,
            current,
            plot,
            others=others,
            blowoff_force_N=(comp.force_N, -reb.force_N),
        )
        _say_written(written, "damping plot", to_stdout)
    if csv_out is None and plot is None:
        table = Table(title=f"Damping at {current:g} A (steady strokes)")
        table.add_column("velocity \\[m/s]", justify="right")
        table.add_column("compression force \\[N]", justify="right")
        table.add_column("rebound force \\[N]", justify="right")
        sv = np.array(_SUMMARY_VELOCITIES)
        sv = sv[sv <= velocity_max + 1e-12]
        fc = np.asarray(damping_force(sv, current, params))
        fr = np.asarray(damping_force(-sv, current, params))
        for v, a, b in zip(sv, fc, fr, strict=True):
            table.add_row(f"{v:g}", f"{a:.0f}", f"{b:.0f}")
        console.print(table)
        for point in (comp, reb):
            console.print(
                f"blow-off, {point.direction}: {point.force_N:.0f} N at "
                f"{point.velocity_m_s:.3f} m/s (Δp {point.delta_p_Pa / 1e6:.2f} MPa)"
            )
        console.print(
            "Full curve: add --csv PATH (or --csv - for standard output); a figure: --plot PATH.png"
        )


# --- spring -----------------------------------------------------------------------------------
#: accumulators connected, by --accumulators
_CONNECTED = {"1": (1,), "2": (2,), "both": (1, 2), "none": ()}


def _check_spring_range(params: StrutParams, accumulators: str, lo_mm: float, hi_mm: float) -> None:
    """The curve must stay where the connected gas spring exists: in compression until the
    gas volume would be zero (V_gas / A), in rebound until the floating pistons reach their
    stops (the accumulators full of gas, (V_acc - V_gas) / A). The locked strut (no gas) is
    not bounded here."""
    accs = _CONNECTED[accumulators]
    if not accs:
        return
    area = params.piston_area_m2
    gas = sum(getattr(params, f"acc{n}_gas_volume_m3") for n in accs)
    room = sum(
        getattr(params, f"acc{n}_volume_m3") - getattr(params, f"acc{n}_gas_volume_m3")
        for n in accs
    )
    x_min_mm, x_max_mm = -room / area * 1e3, gas / area * 1e3
    allowed = f"{x_min_mm:.1f} < displacement < {x_max_mm:.1f} mm with accumulators {accumulators}"
    if hi_mm >= x_max_mm:
        raise ParameterError(
            "beyond the gas spring: the gas volume would be zero",
            field="--displacement-max-mm",
            value=hi_mm,
            allowed=allowed,
        )
    if lo_mm <= x_min_mm:
        raise ParameterError(
            "beyond the gas spring: the floating piston would be past its stop",
            field="--displacement-min-mm",
            value=lo_mm,
            allowed=allowed,
        )


@model_app.command()
def spring(
    accumulators: str = typer.Option(
        "both",
        "--accumulators",
        help="Accumulators connected: 1 (0.16 l), 2 (0.04 l), both, or none (locked: oil only).",
    ),
    process: str = typer.Option(
        "isothermal",
        "--process",
        help="isothermal (slow strokes, gas at ambient temperature) or adiabatic (fast strokes).",
    ),
    displacement_min_mm: float | None = typer.Option(
        None,
        "--displacement-min-mm",
        help="Start of the curve \\[mm] (negative: rebound). Default depends on --accumulators.",
    ),
    displacement_max_mm: float | None = typer.Option(
        None, "--displacement-max-mm", help="End of the curve \\[mm] (positive: compression)."
    ),
    step_mm: float | None = typer.Option(
        None, "--step-mm", help=f"Displacement step \\[mm]; default: {_SPRING_POINTS} points."
    ),
    csv_out: str | None = typer.Option(None, "--csv", help=_CSV_HELP, metavar="PATH|-"),
    plot: Path | None = typer.Option(None, "--plot", help=_PLOT_HELP),  # noqa: B008
    params_file: Path | None = typer.Option(None, "--params", help=_PARAMS_HELP),  # noqa: B008
) -> None:
    """Gas-spring force over strut displacement, quasi-static (no damping, no friction).

    Displacement > 0 is compression; 0 is the charge position (gas volumes at their design
    values). Pressures are gauge, temperatures in kelvin, force = oil pressure × piston area.

    CSV columns (SI): displacement_m, pressure_Pa, temperature_K, force_N.

    A curve that leaves the model's physical range (a gas volume pushed to zero, gas above
    100 MPa absolute or 1000 K) is refused (exit 2), naming the first point and the limit.
    """
    import numpy as np

    if accumulators not in _SPRING_RANGE_MM:
        raise ParameterError(
            "unknown accumulator selection",
            field="--accumulators",
            value=accumulators,
            allowed="1 | 2 | both | none",
        )
    if process not in ("isothermal", "adiabatic"):
        raise ParameterError(
            "unknown process",
            field="--process",
            value=process,
            allowed="isothermal | adiabatic",
        )
    params = _load_params(params_file)
    lo_default, hi_default = _SPRING_RANGE_MM[accumulators]
    lo = lo_default if displacement_min_mm is None else displacement_min_mm
    hi = hi_default if displacement_max_mm is None else displacement_max_mm
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ParameterError(
            "the displacement range must be increasing",
            field="--displacement-min-mm",
            value=lo,
            allowed=f"< --displacement-max-mm = {hi:g} mm",
        )
    _check_spring_range(params, accumulators, lo, hi)
    _check_plot_path(plot)
    if step_mm is None:
        x_mm = np.linspace(lo, hi, _SPRING_POINTS)
    else:
        _check_positive("--step-mm", step_mm, "mm")
        n = math.floor((hi - lo) / step_mm + 1e-9)
        if n < 1 or n + 1 > _MAX_POINTS:
            raise ParameterError(
                "displacement range and step give an unusable number of points",
                field="--step-mm",
                value=step_mm,
                allowed=f"{(hi - lo) / _MAX_POINTS:g} <= step <= {hi - lo:g} mm",
            )
        x_mm = np.linspace(lo, lo + n * step_mm, n + 1)
    x = x_mm * 1e-3
    try:
        from rigctl.model.gas import spring_curve
    except ModuleNotFoundError as exc:
        if exc.name != "rigctl.model.gas":
            raise
        raise RigctlError("the gas-spring model (rigctl.model.gas) is not installed") from None
    from rigctl.model.strut import check_spring_curve

    curve = spring_curve(params, cast(Any, accumulators), cast(Any, process), x)
    pressure = np.asarray(curve["pressure_Pa"], dtype=np.float64)
    temperature = np.asarray(curve["temperature_K"], dtype=np.float64)
    force = np.asarray(curve["force_N"], dtype=np.float64)
    check_spring_curve(params, accumulators, x, pressure, temperature)

    to_stdout = csv_out == "-"
    if csv_out is not None:
        path = _write_csv(
            csv_out,
            ("displacement_m", "pressure_Pa", "temperature_K", "force_N"),
            (x, pressure, temperature, force),
            "spring",
        )
        _say_written(path, "spring curve", to_stdout)
    if plot is not None:
        from rigctl.analysis.plots.model import plot_spring

        # the other process for comparison, thin: the band real strokes fall in (thesis 4.4)
        other = "adiabatic" if process == "isothermal" else "isothermal"
        ref = spring_curve(params, cast(Any, accumulators), cast(Any, other), x)
        curves = {
            process: (force, temperature),
            f"{other} (for comparison)": (ref["force_N"], ref["temperature_K"]),
        }
        written = plot_spring(
            x, curves, plot, title=f"Gas spring: accumulators {accumulators}", primary=process
        )
        _say_written(written, "spring plot", to_stdout)
    if csv_out is None and plot is None:
        table = Table(title=f"Gas spring: accumulators {accumulators}, {process}")
        for col in ("displacement \\[mm]", "pressure \\[MPa]", "temperature \\[K]", "force \\[kN]"):
            table.add_column(col, justify="right")
        picks = sorted({0, len(x) // 4, len(x) // 2, (3 * len(x)) // 4, len(x) - 1})
        for k in picks:
            table.add_row(
                f"{x_mm[k]:.1f}",
                f"{pressure[k] / 1e6:.3f}",
                f"{temperature[k]:.1f}",
                f"{force[k] / 1e3:.3f}",
            )
        console.print(table)
        console.print(
            "Full curve: add --csv PATH (or --csv - for standard output); a figure: --plot PATH.png"
        )


# --- simulate ---------------------------------------------------------------------------------
_SIM_COLUMNS = ("time_s", "displacement_m", "cvv_current_A", "valve1", "valve2")
_SIM_OPTIONAL = ("velocity_m_s",)


def _read_sim_csv(path: Path, imax: float) -> dict[str, Any]:
    """Read and check the input time series; errors name the file, line and column.

    A well-formed file is parsed by pandas' C reader and checked column-wise (an hour at
    2 kHz reads in seconds); any problem sends it through the row-by-row reader, which finds
    the first bad cell and reports its line.
    """
    fast = _read_sim_csv_fast(path, imax)
    if fast is not None:
        return fast
    return _read_sim_csv_checked(path, imax)


def _read_sim_csv_fast(path: Path, imax: float) -> dict[str, Any] | None:
    """The columns of a valid input file, or None when anything is off (or unreadable)."""
    import numpy as np
    import pandas as pd

    try:
        frame = pd.read_csv(path, dtype=np.float64, skipinitialspace=True)
    except Exception:  # any parse problem: the checked reader names it with its line
        return None
    names = [str(c).strip() for c in frame.columns]
    allowed = set(_SIM_COLUMNS + _SIM_OPTIONAL)
    if len(set(names)) != len(names) or not set(_SIM_COLUMNS) <= set(names) <= allowed:
        return None
    data = {
        name: frame[col].to_numpy(dtype=np.float64)
        for name, col in zip(names, frame.columns, strict=True)
    }
    t = data["time_s"]
    cur = data["cvv_current_A"]
    if t.size < 2 or not all(np.all(np.isfinite(a)) for a in data.values()):
        return None
    if np.any(np.diff(t) <= 0.0) or np.any((cur < 0.0) | (cur > imax)):
        return None
    for name in ("valve1", "valve2"):
        if np.any((data[name] != 0.0) & (data[name] != 1.0)):
            return None
    return data


def _check_sim_velocity(path: Path, data: dict[str, Any]) -> None:
    """The velocity (given, or the backward difference the model takes) must be a stroke's."""
    import numpy as np

    if "velocity_m_s" in data:
        v, name, first = data["velocity_m_s"], "velocity_m_s", 0
    else:
        v = np.diff(data["displacement_m"]) / np.diff(data["time_s"])
        name, first = "displacement_m", 1
    fast = np.flatnonzero(np.abs(v) > _VELOCITY_MAX_M_S)
    if fast.size:
        i = int(fast[0])
        raise RigctlError(
            "velocity beyond the model's range"
            + ("" if name == "velocity_m_s" else " (displacement jumps between two rows)"),
            file=path,
            line=i + first + 2,  # the header is line 1
            field=name,
            value=f"{float(v[i]):.4g} m/s",
            allowed=f"|velocity| <= {_VELOCITY_MAX_M_S:g} m/s",
            hint="displacement_m is in metres, time_s in seconds",
        )


def _read_sim_csv_checked(path: Path, imax: float) -> dict[str, Any]:
    """Row-by-row reading that raises on the first problem, naming its line and column."""
    import numpy as np

    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise RigctlError("input file not found", file=path) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise RigctlError(f"cannot read input file: {exc}", file=path) from None
    rows = csv.reader(io.StringIO(text))
    try:
        header = [h.strip() for h in next(rows)]
    except StopIteration:
        raise RigctlError("empty input file", file=path, line=1) from None
    allowed = ", ".join(_SIM_COLUMNS + _SIM_OPTIONAL)
    for name in _SIM_COLUMNS:
        if name not in header:
            raise RigctlError(
                "missing column", file=path, line=1, field=name, allowed=f"columns {allowed}"
            )
    for name in header:
        if name not in _SIM_COLUMNS + _SIM_OPTIONAL:
            raise RigctlError(
                "unknown column", file=path, line=1, field=name, allowed=f"columns {allowed}"
            )
    if len(set(header)) != len(header):
        raise RigctlError("a column is given twice", file=path, line=1)
    index = {name: header.index(name) for name in header}
    values: dict[str, list[float]] = {name: [] for name in header}
    for lineno, row in enumerate(rows, start=2):
        if not row or all(not cell.strip() for cell in row):
            continue
        if len(row) != len(header):
            raise RigctlError(
                f"row has {len(row)} values, the header {len(header)}", file=path, line=lineno
            )
        for name, col in index.items():
            cell = row[col].strip()
            try:
                value = float(cell)
            except ValueError:
                raise RigctlError(
                    "not a number", file=path, line=lineno, field=name, value=cell
                ) from None
            if not math.isfinite(value):
                raise RigctlError(
                    "must be a finite number", file=path, line=lineno, field=name, value=cell
                )
            if name == "cvv_current_A" and not 0.0 <= value <= imax:
                raise RigctlError(
                    "CVV current outside the valve's range",
                    file=path,
                    line=lineno,
                    field=name,
                    value=value,
                    allowed=f"0 <= current <= {imax:g} A",
                )
            if name in ("valve1", "valve2") and value not in (0.0, 1.0):
                raise RigctlError(
                    "valve state must be 1 (open) or 0 (closed)",
                    file=path,
                    line=lineno,
                    field=name,
                    value=cell,
                    allowed="0 | 1",
                )
            if name == "time_s" and values["time_s"] and value <= values["time_s"][-1]:
                raise RigctlError(
                    "time must increase from row to row",
                    file=path,
                    line=lineno,
                    field=name,
                    value=value,
                    allowed=f"> {values['time_s'][-1]:g} s",
                )
            values[name].append(value)
    if len(values["time_s"]) < 2:
        raise RigctlError("need at least two samples", file=path)
    return {name: np.asarray(v, dtype=np.float64) for name, v in values.items()}


@model_app.command()
def simulate(
    input_csv: Path = typer.Argument(  # noqa: B008
        ...,
        metavar="INPUT.csv",
        help=(
            "Time series with a header row and the columns time_s \\[s, increasing], "
            "displacement_m \\[m, compression > 0, 0 = charge position], cvv_current_A "
            "\\[A, 0-1.5], valve1 and valve2 \\[1 = open, 0 = closed], optionally velocity_m_s "
            "\\[m/s, compression > 0; else the backward difference of displacement over time]."
        ),
    ),
    csv_out: str | None = typer.Option(
        None,
        "--csv",
        help="Write the result as CSV (SI, one row per input sample) to PATH, or '-' for stdout.",
        metavar="PATH|-",
    ),
    plot: Path | None = typer.Option(None, "--plot", help=_PLOT_HELP),  # noqa: B008
    params_file: Path | None = typer.Option(None, "--params", help=_PARAMS_HELP),  # noqa: B008
) -> None:
    """The whole strut model (eq. 4.20 plus friction) driven by a time series.

    Input columns: time_s (s), displacement_m (m), cvv_current_A (A), valve1, valve2 (1 = open),
    optional velocity_m_s (m/s). The strut starts at rest, in thermal equilibrium, at the first
    sample's displacement with the first sample's valve states.

    Output columns (SI): time_s, displacement_m, velocity_m_s, force_N, delta_p_Pa, p_strut_Pa,
    p_acc1_Pa, p_acc2_Pa (gauge), T_gas1_K, T_gas2_K, q_acc1_m3_s, q_acc2_m3_s, friction_N,
    cavity_volume_m3 (vapour cavity on the strut side; 0 while the oil is intact), q_valve_m3_s
    (flow through the valve block).

    A result that leaves the model's physical range (a gas volume pushed to zero, a gas
    temperature at or below 0 K, gas above 100 MPa absolute or 1000 K) is refused (exit 2),
    naming the accumulator, the first input line and the limit; nothing is written.
    """
    params = _load_params(params_file)
    _check_plot_path(plot)
    # a transient status line on stderr (nothing when not a terminal, never in a --csv - stream)
    with err_console.status(f"reading {input_csv} ..."):
        data = _read_sim_csv(input_csv, params.cvv_max_current_A)
    _check_sim_velocity(input_csv, data)
    with err_console.status(f"simulating {data['time_s'].size} samples ..."):
        from rigctl.model.strut import StrutModel

        model = StrutModel(params)
        try:
            result = model.simulate(
                data["time_s"],
                data["displacement_m"],
                data["cvv_current_A"],
                data["valve1"] > 0.5,
                data["valve2"] > 0.5,
                v=data.get("velocity_m_s"),
                check=True,
            )
        except ModelRangeError as exc:
            if exc.sample is not None:  # the input row of that sample (the header is line 1)
                exc.file, exc.line = input_csv, exc.sample + 2
            raise
    columns = result.columns()
    to_stdout = csv_out == "-"
    if csv_out is not None:
        with err_console.status("writing the CSV ..."):
            path = _write_csv(csv_out, list(columns), list(columns.values()), "simulation")
        _say_written(path, "simulation", to_stdout)
    if plot is not None:
        from rigctl.analysis.plots.model import plot_simulation

        written = plot_simulation(columns, plot, title=f"Strut model: {input_csv.name}")
        _say_written(written, "simulation plot", to_stdout)
    if csv_out is None and plot is None:
        _print_sim_summary(columns)
        console.print("Every sample: add --csv OUT.csv (or --csv - for standard output).")


def _print_sim_summary(columns: Mapping[str, Any]) -> None:
    import numpy as np

    table = Table(title="Strut model: summary")
    for col in ("quantity", "min", "max", "unit"):
        table.add_column(col, justify="left" if col in ("quantity", "unit") else "right")
    rows = (
        ("force_N", "force", 1e-3, "kN"),
        ("delta_p_Pa", "damping Δp", 1e-6, "MPa"),
        ("p_strut_Pa", "strut pressure", 1e-6, "MPa"),
        ("p_acc1_Pa", "accumulator 1 pressure", 1e-6, "MPa"),
        ("p_acc2_Pa", "accumulator 2 pressure", 1e-6, "MPa"),
        ("T_gas1_K", "gas temperature 1", 1.0, "K"),
        ("T_gas2_K", "gas temperature 2", 1.0, "K"),
    )
    for key, label, scale, unit in rows:
        arr = np.asarray(columns[key]) * scale
        table.add_row(label, f"{np.min(arr):.3f}", f"{np.max(arr):.3f}", unit)
    t = np.asarray(columns["time_s"])
    console.print(table)
    console.print(f"{t.size} samples over {t[-1] - t[0]:.3f} s")


# --- params -----------------------------------------------------------------------------------
@model_app.command("params")
def params_cmd(
    params_file: Path | None = typer.Option(None, "--params", help=_PARAMS_HELP),  # noqa: B008
) -> None:
    """Every model parameter in use: name, value, unit, source and allowed range.

    Values set by --params are marked with '*'. Sources name the thesis section or equation, or
    say "assumed:" and why.
    """
    params = _load_params(params_file)
    given: set[str] = set()
    if params_file is not None:
        import tomllib

        data = tomllib.loads(params_file.read_text(encoding="utf-8"))
        if set(data) == {"model"} and isinstance(data["model"], dict):
            data = data["model"]
        given = set(data)
    title = "Model parameters" + (f" ({params_file})" if params_file else " (thesis prototype)")
    from rich.markup import escape
    from rich.text import Text

    # on a narrow terminal a source column a few characters wide makes every row ten lines
    # tall: the source goes under the name instead, as wide as the name and value columns
    narrow = console.width < _PARAMS_WIDE
    table = Table(title=title, show_lines=narrow)
    table.add_column("", width=1)
    table.add_column("name" + (" / source" if narrow else ""), no_wrap=not narrow)
    table.add_column("value", justify="right", no_wrap=True)
    table.add_column("unit", no_wrap=True)
    table.add_column("allowed")
    if not narrow:
        table.add_column("source")
    for name, value, spec in params.items():
        mark = "*" if name in given else ""
        allowed = "true | false" if isinstance(value, bool) else _allowed(spec)
        if narrow:
            cell = Text.from_markup(f"{escape(name)}\n[dim]{escape(spec.source)}[/]")
            table.add_row(mark, cell, _fmt(value), spec.unit or "-", allowed)
        else:
            table.add_row(mark, name, _fmt(value), spec.unit or "-", allowed, spec.source)
    console.print(table)
    if given:
        console.print(f"* set by {params_file}")

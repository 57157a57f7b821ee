"""`rigctl run`: run a procedure on a bench (simulated by default) and record it to MCAP.

Before anything moves: the rig file, the procedure, the fault specs and the gas-charge record
are read and checked, and the plan is checked against the rig's envelope and the reference
model's predicted peaks (the same check as `rigctl plan`). A refused plan creates no file.
"""

from __future__ import annotations

import re
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer
from rich.markup import escape

from rigctl.cli import console, err_console
from rigctl.cli._defaults import Setting
from rigctl.cli._options import (
    BACKENDS_HELP,
    BackendSettings,
    Bitrate,
    Channel,
    Faults,
    Fd,
    Interface,
    Live,
    LiveHost,
    LivePort,
    LiveRate,
    LiveWait,
    LogFrames,
    Realtime,
    Seed,
    WithSimNode,
    bench_options,
)
from rigctl.errors import RigctlError, RunAborted

if TYPE_CHECKING:
    from rigctl.procedure import Plan
    from rigctl.procedure.runner import RunProgress, RunResult, SignalGuard
    from rigctl.recording import RunWriter
    from rigctl.recording.live import LiveServer
    from rigctl.rig.base import RigBackend
    from rigctl.rig.config import RigConfig

#: longest procedure-name part of a run file name (file systems allow 255 bytes in all)
_NAME_MAX = 80


def _file_name(name: str, when: datetime) -> str:
    """``<UTC time>-<name>.mcap``, the name reduced to letters, digits, ``.``, ``_``, ``-``.

    Accents are dropped (``Dämpfer`` -> ``Dampfer``), anything else becomes ``-``, leading and
    trailing dots and dashes go (no hidden or ``..`` parts), and the name is cut to
    ``_NAME_MAX`` characters.
    """
    import unicodedata

    ascii_name = unicodedata.normalize("NFKD", name).encode("ascii", "ignore").decode()
    safe = re.sub(r"[^A-Za-z0-9._-]+", "-", ascii_name)
    safe = re.sub(r"\.{2,}", ".", safe)[:_NAME_MAX].strip(".-") or "run"
    return f"{when.strftime('%Y%m%dT%H%M%SZ')}-{safe}.mcap"


#: how many names ``_start_writer`` tries before giving up (each taken by another run)
_NAME_TRIES = 1000


def _run_path(out: Path, name: str, when: datetime, n: int = 1) -> Path:
    """The ``n``-th candidate for a new file in ``out``: ``<time>-<name>.mcap``, then
    ``-2``, ``-3``, ... for other runs of the same procedure within the same second."""
    base = _file_name(name, when)
    return out / (base if n == 1 else f"{base.removesuffix('.mcap')}-{n}.mcap")


def _start_writer(out: Path, name: str, when: datetime) -> RunWriter:
    """Create this run's file: the first free candidate name, taken atomically (the file is
    created exclusively, so two runs started in the same second into one folder never get
    one name, nor does either report the other's file)."""
    from rigctl.recording import RunWriter

    for n in range(1, _NAME_TRIES + 1):
        writer = RunWriter(_run_path(out, name, when, n))
        if writer.path.exists():
            continue
        try:
            writer.start()
        except RigctlError:
            if writer.state == "new" and writer.path.exists():
                continue  # another run took the name between the look and the creation
            raise
        return writer
    raise _out_error(out, f"{_NAME_TRIES} runs of {name!r} in one second")


def run(
    procedure: Annotated[
        Path,
        typer.Argument(
            help="Procedure file (TOML, unit-suffixed keys), e.g. procedures/smoke.toml."
        ),
    ],
    rig_file: Annotated[
        Path | None,
        typer.Option(
            "--rig",
            help="Rig file (TOML). Default: rigctl.toml's rig, else the packaged thesis prototype.",
        ),
    ] = None,
    out: Annotated[
        Path | None,
        typer.Option(
            "--out",
            help="Directory for the run file <UTC timestamp>-<procedure name>.mcap. Default: "
            "rigctl.toml's out, else runs/ here.",
        ),
    ] = None,
    realtime: Realtime = False,
    seed: Seed = None,
    faults: Faults = None,
    charge_record: Annotated[
        Path | None,
        typer.Option(
            "--charge-record",
            help="Gas-charge record (JSON from `rigctl checklist gas-charge`), stored whole in "
            "the run's metadata (record 'gas_charge', with each charge value and whether it "
            "is the record's or the rig file's nominal one) and attached; its model_overrides "
            "must name model parameters with physical values, and it must be complete. It "
            "documents the strut: the simulated bench keeps the rig file's sim.truth "
            "parameters. Default: rigctl.toml's charge_record, else none.",
        ),
    ] = None,
    allow_incomplete_charge: Annotated[
        bool,
        typer.Option(
            "--allow-incomplete-charge",
            help="Accept a gas-charge record that is not complete (the charge stopped "
            "halfway): the run records which charge values the record gives and which are the "
            "rig file's nominal ones.",
        ),
    ] = False,
    backend_name: Annotated[
        str, typer.Option("--backend", help=f"Bench backend: {BACKENDS_HELP}")
    ] = "sim",
    interface: Interface = None,
    channel: Channel = None,
    bitrate: Bitrate = None,
    fd: Fd = None,
    with_sim_node: WithSimNode = False,
    log_frames: LogFrames = False,
    backend_settings: BackendSettings = None,
    no_progress: Annotated[
        bool, typer.Option("--no-progress", help="Do not show the live progress display.")
    ] = False,
    live: Live = False,
    live_port: LivePort = None,
    live_host: LiveHost = None,
    live_rate: LiveRate = None,
    live_wait: LiveWait = None,
) -> None:
    """Run PROCEDURE on the bench and record every channel to one MCAP file.

    Checks the plan first (as `rigctl plan` does) and refuses an out-of-envelope plan before
    anything moves. While running shows the segment (its # in `rigctl plan`, and i of N), its
    nominal velocity in mm/s (+ compression), the CVV current in A, the accumulators
    connected, the live force in kN and strut pressure in MPa, and elapsed and remaining time
    in s. At the end prints the file, the
    duration in s, samples, segments, events, and peak force in kN and pressure in MPa.

    On a limit, a bench fault, a lost link, Ctrl-C, a kill (SIGTERM), a closed terminal
    (SIGHUP) or any error the bench goes to its safe
    state (actuator held, CVV 0 A, both SV10 de-energised), the reason is recorded as an event,
    the file is finished properly, and rigctl exits non-zero with the reason (3 bench fault,
    4 limit exceeded, 130 interrupted); bad input exits 2 before anything moves.

    With --live the run is also streamed to Foxglove (ws://127.0.0.1:8765 by default; the
    address is printed): samples, segments, events and commands, as in the file. A client that
    connects late, lags or goes away never affects the run; the file's 'live' metadata and the
    summary say how many messages each client got (docs/live-view.md).

    Faults for --fault (simulated bench; T, D in s of DAQ time since arming):

    - gas-leak:acc=1|2,rate_pct_s=R[,at_s=T] — gas mass falls R % of the charge per s
    - dropout:channel=C[,at_s=T][,duration_s=D] — the channel reads NaN, flagged
    - stuck:channel=C[,at_s=T][,duration_s=D] — the channel freezes, flagged
    - over-pressure:peak_MPa=P[,at_s=T][,rise_s=0.02][,duration_s=0.1] — strut pressure
      excursion to P MPa
    - lost-samples:fraction=F[,at_s=T][,duration_s=D] — fraction F (0-1) never delivered
    - stall[:at_s=T] — telemetry stops; the watchdog aborts
    - coil-open[:at_s=T][,duration_s=D] — no CVV coil current (the valve closes)
    - drift:channel=C,rate_pct_min=R[,at_s=T] — the sensor's zero drifts R % of range per min
    - spikes:channel=C,rate_per_s=N,amplitude_pct=A[,at_s=T][,duration_s=D] — EMI spikes

    Channels C: displacement, force, p_strut, p_acc1_oil, p_acc1_gas, p_acc2_oil, p_acc2_gas.
    Example: --fault gas-leak:acc=1,rate_pct_s=0.5 --fault dropout:channel=p_strut,at_s=5
    """
    from rigctl.procedure import (
        build_plan,
        load_procedure,
        model_available,
        require_within_envelope,
    )
    from rigctl.rig import open_backend
    from rigctl.rig.config import load_rig

    # --- everything that can be wrong with the input, before anything moves ----------------
    settings, rig_file, out, charge_record = _settings(rig_file, out, charge_record)
    rig = load_rig(rig_file)
    proc = load_procedure(procedure)
    plan = build_plan(proc, rig)
    charge_text = None
    if charge_record is not None:
        charge_text = _read_charge(charge_record, rig, allow_incomplete=allow_incomplete_charge)
    options = bench_options(
        seed=seed,
        realtime=realtime,
        faults=faults,
        interface=interface,
        channel=channel,
        bitrate=bitrate,
        fd=fd,
        with_sim_node=with_sim_node,
        log_frames=log_frames,
        settings=backend_settings,
    )
    live_server = _live_server(
        live, port=live_port, host=live_host, rate=live_rate, wait=live_wait, rig=rig, plan=plan
    )
    backend = open_backend(backend_name, rig, options)
    _check_out_dir(out)
    with err_console.status("checking the plan against the rig's envelope and limits"):
        require_within_envelope(plan, rig, predict_peaks=model_available())

    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise _out_error(out, exc.strerror or str(exc)) from None
    _check_free_space(out, plan, rig, charge_text)
    if live_server is not None:
        live_server.start()  # a port in use is refused here, before anything moves
    try:
        _run(plan, backend, out, settings, charge_text, seed, no_progress, live_server, live_wait)
    finally:
        if live_server is not None:
            live_server.stop()


def _run(
    plan: Plan,
    backend: RigBackend,
    out: Path,
    settings: dict[str, Setting],
    charge_text: str | None,
    seed: int | None,
    no_progress: bool,
    live_server: LiveServer | None,
    live_wait: float | None,
) -> None:
    """The run itself, once the input is known to be sound."""
    from rigctl.procedure.runner import RunResult, SignalGuard, run_plan

    # the input is sound: say where each setting came from, then run
    for what, setting in settings.items():
        err_console.print(escape(setting.describe(what)), highlight=False)
    if live_server is not None:
        err_console.print(
            f"live view: {live_server.address} (Foxglove: Open connection, Foxglove WebSocket; "
            "layout docs/foxglove-layout.json)",
            highlight=False,
            markup=False,
        )
    result = RunResult(None, 0, 0.0, 0, len(plan))
    display = _Display(plan.duration_s, enabled=not no_progress)
    error: RigctlError | None = None
    writer: RunWriter | None = None
    # from here to the exit any number of SIGINT/SIGTERM/SIGHUP, at any moment, end the run
    # the orderly way (safe state, file finished) and the command with exit 130; the handlers
    # stay until the process ends, so a late signal cannot kill it after the file is done
    guard = SignalGuard()
    guard.install()
    try:
        if live_server is not None and live_wait:
            _wait_for_client(live_server, live_wait, guard)
        with backend:
            writer = _start_writer(out, plan.name, datetime.now(UTC))
            result.path = str(writer.path)
            if live_server is not None:  # live messages get the file's log times
                live_server.time_base = lambda w=writer: w.log_time_offset_ns
            with display:
                run_plan(
                    plan,
                    backend,
                    writer,
                    progress=display.update,
                    seed=getattr(backend, "seed", seed),
                    charge_record=charge_text,
                    metadata={"settings": {k: v.describe(k) for k, v in settings.items()}},
                    path=str(writer.path),
                    result=result,
                    signal_guard=guard,
                    taps=() if live_server is None else (live_server,),
                )
    except RigctlError as exc:
        error = exc
    if live_server is not None:
        live_server.stop()
    _summary(result, writer, error, live_server)
    guard.ignore()  # the outcome is decided: a signal from here on must not end the process
    if guard.interrupted and not isinstance(error, RunAborted):
        error = RunAborted(
            guard.reason() + " after the run"
            if error is None
            else f"{guard.reason()}; the run had ended: {error.message}"
        )
    if error is not None:
        raise error


def _live_server(
    live: bool,
    *,
    port: int | None,
    host: str | None,
    rate: float | None,
    wait: float | None,
    rig: RigConfig,
    plan: Plan,
) -> LiveServer | None:
    """The live view the options ask for (not started yet), or None; ``ConfigError`` (exit 2)
    for a --live-* option without --live, a decimated rate the DAQ rate cannot give, or the
    foxglove-sdk package missing."""
    from rigctl.errors import ConfigError

    given = {"--live-port": port, "--live-host": host, "--live-rate": rate, "--live-wait": wait}
    if not live:
        stray = [name for name, value in given.items() if value is not None]
        if stray:
            raise ConfigError(
                f"{stray[0]} is an option of the live view", field=stray[0], hint="add --live"
            )
        return None
    from rigctl.recording.live import (
        DEFAULT_HOST,
        DEFAULT_PORT,
        LiveServer,
        decimation,
        require_sdk,
    )

    require_sdk()
    every = None if rate is None else decimation(rig.daq_rate_hz, rate)
    return LiveServer(
        rig.daq_rate_hz,
        host=DEFAULT_HOST if host is None else host,
        port=DEFAULT_PORT if port is None else port,
        every=every,
        name=f"rigctl run {plan.name}",
        warn=lambda text: err_console.print(
            f"[bold yellow]warning:[/] {escape(text)}", highlight=False
        ),
    )


def _wait_for_client(live_server: LiveServer, wait_s: float, guard: SignalGuard) -> None:
    """Hold the start until a client subscribes to the samples, at most ``wait_s``; Ctrl-C
    while waiting ends the command with nothing moved and no file."""
    import time

    deadline = time.monotonic() + wait_s
    with err_console.status(
        f"waiting up to {wait_s:g} s for a live client on {live_server.address}"
    ):
        while time.monotonic() < deadline:
            if guard.interrupted:
                raise RunAborted(guard.reason() + " while waiting for a live client")
            if live_server.wait_for_client(min(0.1, max(deadline - time.monotonic(), 0.0))):
                err_console.print("live view: a client subscribed; starting", highlight=False)
                return
    err_console.print(
        f"[bold yellow]warning:[/] no live client subscribed within {wait_s:g} s; "
        "starting the run anyway",
        highlight=False,
    )


def _settings(
    rig_file: Path | None, out: Path | None, charge_record: Path | None
) -> tuple[dict[str, Setting], Path | None, Path, Path | None]:
    """Rig file, run folder, gas-charge record and the operator (when rigctl.toml names one),
    each with where it came from (the command line, rigctl.toml or the built-in default),
    printed when the run starts and recorded in the run's metadata.
    Returns the settings by name, then the rig file (None: the packaged prototype), the run
    folder and the gas-charge record (None: none)."""
    from rigctl.cli import _defaults

    rig = _defaults.resolve("rig", rig_file)
    folder = _defaults.resolve("out", out, default=Path("runs"), default_source="built-in default")
    charge = _defaults.resolve("charge_record", charge_record)
    operator = _defaults.resolve("operator", None)
    assert folder is not None
    settings = {
        "rig file": rig or Setting("the packaged thesis prototype", "built-in default"),
        "run folder": folder,
        "gas-charge record": charge or Setting("none", "no --charge-record, none in rigctl.toml"),
    }
    if operator is not None:  # who ran it, for the run catalogue (`rigctl runs list --operator`)
        settings["operator"] = operator
    return (
        settings,
        None if rig is None else Path(rig.value),
        Path(folder.value),
        None if charge is None else Path(charge.value),
    )


def _check_free_space(out: Path, plan: Plan, rig: RigConfig, charge_text: str | None) -> None:
    """Refuse a run whose file would not fit in ``out`` (``predicted_file_bytes``), before
    anything moves."""
    import shutil

    from rigctl.errors import ConfigError
    from rigctl.procedure.runner import DEFAULT_SETTLE_S
    from rigctl.recording import predicted_file_bytes

    # the plan, the settle after the safe state, and a second of position reading at the start
    seconds = plan.duration_s + DEFAULT_SETTLE_S + 1.0
    samples = round(seconds * rig.daq_rate_hz)
    other = len(plan.source_text) + len(rig.source_text) + 2 * len(charge_text or "") + 16_384
    need = predicted_file_bytes(samples, other_bytes=other, rate_hz=rig.daq_rate_hz)
    try:
        free = shutil.disk_usage(out).free
    except OSError as exc:
        raise _out_error(out, exc.strerror or str(exc)) from None
    if free < need:
        raise ConfigError(
            f"not enough free space for the run file: {free / 1e6:.1f} MB free, the run needs "
            f"up to {need / 1e6:.1f} MB ({seconds:.0f} s at {rig.daq_rate_hz:g} Hz, "
            f"{samples} samples)",
            file=out,
            field="--out",
            hint="free space on that disk, or choose another --out folder",
        )


def _out_error(out: Path, why: str) -> RigctlError:
    from rigctl.errors import ConfigError

    return ConfigError(
        f"cannot write the run file there: {why}",
        file=out,
        field="--out",
        hint="--out is the folder for the run file; it is created if it does not exist",
    )


def _check_out_dir(out: Path) -> None:
    """--out must be, or be creatable as, a writable folder: checked before anything moves."""
    import os

    if out.exists():
        if not out.is_dir():
            raise _out_error(out, "it is a file, not a folder")
        if not os.access(out, os.W_OK | os.X_OK):
            raise _out_error(out, "the folder is not writable")
        return
    parent = out.absolute().parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise _out_error(out, f"{parent} is a file, not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise _out_error(out, f"cannot create it: {parent} is not writable")


def _read_charge(path: Path, rig: RigConfig, *, allow_incomplete: bool) -> str:
    """The gas-charge record's text, once it is known to be a record whose model_overrides
    name real parameters with physical values, and complete (or accepted incomplete)."""
    from rigctl._charge_record import override_rejected, read
    from rigctl.errors import ChecklistError, ParameterError

    charge = read(path)
    if charge.model_overrides:
        try:
            rig.model.replace(charge.model_overrides)
        except ParameterError as exc:
            raise override_rejected(charge, exc) from None
    missing = charge.incomplete()
    if missing is not None:
        if not allow_incomplete:
            raise ChecklistError(
                f"the gas-charge record is not complete: {missing}",
                file=path,
                field="status",
                hint="finish the charge (rigctl checklist gas-charge --resume "
                f"{path}), or give --allow-incomplete-charge to run with what it has",
            )
        from rich.markup import escape

        given = ", ".join(charge.model_overrides) or "none"
        err_console.print(
            f"[bold yellow]warning:[/] gas-charge record not complete ({escape(missing)}); "
            "accepted with --allow-incomplete-charge. Charge values from the record: "
            f"{escape(given)}; the others are the rig file's nominal ones (all recorded in the "
            "run's 'gas_charge' metadata).",
            highlight=False,
            markup=True,
        )
    return charge.text


#: shortest time between two updates of the live display [s]
_DISPLAY_PERIOD_S = 0.05


class _Display:
    """The live progress display (rich): a bar over the plan's time, and a line of live values
    below it; fed by the runner after every block."""

    def __init__(self, total_s: float, *, enabled: bool) -> None:
        from rich.console import Group
        from rich.live import Live
        from rich.progress import BarColumn, Progress, TextColumn
        from rich.text import Text

        self.enabled = enabled
        self.total = max(total_s, 1e-9)
        self.progress = Progress(
            TextColumn("{task.description}"),
            BarColumn(bar_width=24),
            TextColumn("{task.fields[times]}"),
            console=err_console,
        )
        self.task = self.progress.add_task("starting", total=self.total, times="")
        self.values = Text("")
        self._last = 0.0
        #: the latest report not shown yet (throttled), shown when the display closes
        self._pending: RunProgress | None = None
        self.live = Live(
            Group(self.progress, self.values),
            console=err_console,
            refresh_per_second=8,
            transient=False,
        )

    def __enter__(self) -> _Display:
        if self.enabled:
            self.live.start()
        return self

    def __exit__(self, *exc: object) -> None:
        if self.enabled:
            if self._pending is not None:  # the last report was throttled: show where it ended
                self._show(self._pending)
                self.live.refresh()
            self.live.stop()
            if not err_console.is_terminal:  # the last frame was printed without a newline
                err_console.print()

    def update(self, p: RunProgress) -> None:
        import time

        if not self.enabled:
            return
        now = time.monotonic()
        # faster than real time the runner reports hundreds of blocks a second: the eye (and
        # the terminal) need a few
        if now - self._last < _DISPLAY_PERIOD_S and p.remaining_s > 0.0:
            self._pending = p
            return
        self._last = now
        self._show(p)

    def _show(self, p: RunProgress) -> None:
        self._pending = None
        accs = {
            (True, False): "1",
            (False, True): "2",
            (True, True): "both",
            (False, False): "none",
        }
        self.progress.update(
            self.task,
            completed=min(self.total - p.remaining_s, self.total),
            # "#" is the segment's index in `rigctl plan` and `rigctl inspect` (0-based), the
            # bracket how far into the plan that is
            description=(
                f"safe state after #{p.segment - 1} ({p.segment}/{p.segments})"
                if p.safe
                else f"#{p.segment - 1} ({p.segment}/{p.segments}) {p.kind}"
                if p.segment
                else "starting"
            ),
            times=f"{p.elapsed_s:.1f} s elapsed, {p.remaining_s:.1f} s left",
        )
        self.values.plain = (
            f"  v {p.velocity_m_s * 1e3:+.0f} mm/s  CVV {p.cvv_current_A:.2f} A  "
            f"accumulators {accs[(p.valve1, p.valve2)]}  "
            f"F {p.force_N / 1e3:+.2f} kN  p_strut {p.p_strut_Pa / 1e6:.2f} MPa"
        )


def _summary(
    result: RunResult,
    writer: RunWriter | None,
    error: RigctlError | None,
    live_server: LiveServer | None = None,
) -> None:
    import math

    def kn(v: float) -> str:
        return "n/a" if math.isnan(v) else f"{v / 1e3:.2f} kN"

    def mpa(v: float) -> str:
        return "n/a" if math.isnan(v) else f"{v / 1e6:.2f} MPa"

    status = "[bold green]completed[/]" if error is None else "[bold red]aborted[/]"
    n_warn = sum(1 for e in result.events if e.get("severity") in ("warning", "error"))
    # this run's own file, and only if something of it is on the disk
    path = None if writer is None else writer.final_path
    lines = [
        f"run {status}: {path}" if path is not None else f"run {status}: no file written",
        f"  duration {result.duration_s:.2f} s, {result.samples} samples"
        + (f" ({result.lost_samples} lost)" if result.lost_samples else ""),
        f"  segments {result.segments_done}/{result.segments_total}, "
        f"{len(result.events)} events ({n_warn} warnings or errors)",
        f"  peak force {kn(result.peak_force_N)}, peak pressure {mpa(result.peak_pressure_Pa)}",
    ]
    if writer is not None and writer.outcome and (error is not None or writer.outcome_text):
        # the reason follows as the error line; say what became of the recording
        text = writer.outcome_text
        if writer.outcome == "complete":
            if error is None:
                text = ""
            else:
                text += " (rigctl inspect, rigctl analyze)"
        if text:
            lines.append(f"  {text}")
    if live_server is not None:
        lines.extend(f"  {line}" for line in live_server.report())
    target = console if error is None else err_console
    target.print("\n".join(lines), highlight=False)


def register(app: typer.Typer) -> None:
    """Add this module's commands to the top-level app."""
    app.command("run", help=run.__doc__)(run)

"""`rigctl checklist gas-charge`: the oil-fill and nitrogen-charge procedure at the bench.

The steps, the values and the record live in ``rigctl.checklist``; this module is the terminal:
rich for display, plain line input (``input()``) so it works the same in a real terminal, a
pseudo-terminal and over ssh. Ctrl-C, end of input (Ctrl-D) or a closed terminal (SIGHUP) stop
the walk; since the record is written after every answer, nothing answered is lost, and
``--resume FILE.json`` continues at the first unfinished step.
"""

from __future__ import annotations

import contextlib
import signal
import sys
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING, Annotated, Any

import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from rigctl.cli._options import (
    BACKENDS_HELP,
    BackendSettings,
    Bitrate,
    Channel,
    Fd,
    Interface,
    Realtime,
    Seed,
    WithSimNode,
    bench_options,
)
from rigctl.errors import ChecklistError, ConfigError, RigctlError

if TYPE_CHECKING:
    from rigctl.checklist import Prompt, Step, Values
    from rigctl.cli._defaults import Setting
    from rigctl.rig import BackendOptions

#: exit code after Ctrl-C / a closed terminal (the shell's convention for SIGINT)
EXIT_INTERRUPTED = 130


class TerminalClosed(Exception):
    """SIGHUP: the operator's terminal went away."""


def _hangup(_signum: int, _frame: FrameType | None) -> None:
    raise TerminalClosed()


class TerminalOperator:
    """Prompts at a terminal; refuses and asks again; overrides need a typed reason."""

    def __init__(self, console: Console) -> None:
        self.console = console
        self._hinted = False

    def show_step(self, step: Step, number: int, total: int, values: Values, resumed: bool) -> None:
        c = self.console
        c.print()
        c.rule(f"[bold]Step {number}/{total}: {escape(step.title)}[/]")
        extra = " · resumed: earlier answers kept" if resumed else ""
        c.print(f"[dim]thesis {escape(step.thesis)} · id {step.id}{extra}[/]")
        if not self._hinted:
            c.print("[dim]  (at any prompt: # followed by text adds a note to the record)[/]")
            self._hinted = True
        for line in step.instructions:
            c.print(f"  {escape(values.render(line))}")
        shown = [values.quantities[n] for n in step.shows if n in values.quantities]
        if shown:
            table = Table(show_header=False, box=None, padding=(0, 2))
            for q in shown:
                table.add_row(escape(q.label), f"[bold]{escape(q.text())}[/]")
            c.print(table)

    def show_pass(self, step: Step, number: int) -> None:
        self.console.print(f"  [bold]pass {number}[/]: (c) draw the air out, (d) let the oil in")

    def show(self, text: str, style: str = "") -> None:
        self.console.print(f"[{style}]{escape(text)}[/]" if style else escape(text))

    def _input(self, text: str) -> str:
        return self.console.input(text)

    def step_notes(self, step: Step) -> list[str]:
        return []

    def ask(self, prompt: Prompt) -> tuple[Any, str] | None:
        inp = prompt.input
        parts = [f"  {escape(inp.prompt)}"]
        if inp.kind == "yesno":
            parts.append(escape(" [y/n]"))
        elif inp.unit_info is not None:
            parts.append(escape(f" [{inp.unit_info.symbol}]"))
        if prompt.band_text:
            parts.append(f" (accepted {escape(prompt.band_text)})")
        if prompt.default_text is not None:
            parts.append(escape(f" [Enter = {prompt.default_text}]"))
        text = self._input("".join(parts) + " > ")
        if not text.strip():
            return None
        return text, text

    def refuse(self, prompt: Prompt, message: str, value: Any, allowed: str | None) -> None:
        got = f" (got {value})" if value not in (None, "") else ""
        rng = f"; allowed {allowed}" if allowed else ""
        self.console.print(f"  [bold red]refused:[/] {escape(message)}{escape(got)}{escape(rng)}")

    def override_reason(self, prompt: Prompt, shown: str, allowed: str) -> str | None:
        self.console.print(
            f"  [bold yellow]{escape(shown)} is outside the accepted range {escape(allowed)}.[/]"
        )
        while True:
            choice = self._input(
                escape("  Type r to re-enter it, or o to override with a reason [r/o] > ")
            )
            answer = choice.strip().lower()
            if answer in ("r", "re-enter", "o", "override"):
                break
            # anything else (a "y", a number typed too early) is neither: asked again
            self.console.print(f"  [bold red]refused:[/] answer r or o (got {escape(choice)!r})")
        if answer in ("r", "re-enter"):
            return None
        reason = self._input("  Reason for accepting it (recorded) > ").strip()
        if not reason:
            self.console.print("  [bold red]refused:[/] an override needs a reason")
            return None
        return reason


def register(app: typer.Typer) -> None:
    """Add this module's commands to the top-level app."""
    checklist = typer.Typer(
        name="checklist",
        no_args_is_help=True,
        help="Bench procedures done by hand with rigctl's help, each leaving a JSON record.",
    )

    @checklist.command("gas-charge")
    def gas_charge(
        rig: Annotated[
            Path | None,
            typer.Option(
                "--rig",
                help="Rig file (TOML); the strokes, gas masses, forces and expected pressures "
                "are computed from it. Default: rigctl.toml's rig, else the packaged thesis "
                "prototype (or, with --resume, the record's rig file).",
            ),
        ] = None,
        operator: Annotated[
            str | None,
            typer.Option(
                "--operator",
                help="Who does the charge (recorded). Default: rigctl.toml's operator, else the "
                "answers file's, else asked; the line `operator: NAME (from SOURCE)` says which.",
            ),
        ] = None,
        out: Annotated[
            Path | None,
            typer.Option(
                "--out",
                help="Record to write (JSON; written after every answer). Default: "
                "gas-charge-<UTC time>.json here; with --resume, the resumed file.",
            ),
        ] = None,
        resume: Annotated[
            Path | None,
            typer.Option(
                "--resume",
                help="Continue this record at its first unfinished step, keeping every answer.",
            ),
        ] = None,
        answers: Annotated[
            Path | None,
            typer.Option(
                "--answers",
                help="Run unattended from a TOML answers file: one table per step id, keys are "
                "the input names with their units (pressure_MPa, gas_temperature_C, "
                'vacuum_mbar, stroke_mm, ...); name = "reason" in the table STEP_ID.override '
                "accepts an out-of-range answer. Every answer is checked before anything moves. "
                "Every step id and key, with an example: docs/gas-charge-answers.md.",
            ),
        ] = None,
        backend: Annotated[
            str | None,
            typer.Option(
                "--backend",
                help="Bench to execute piston moves (5 mm/s) and SV10 switches on, after you "
                f"confirm each: {BACKENDS_HELP} Without it rigctl moves nothing.",
            ),
        ] = None,
        seed: Seed = None,
        realtime: Realtime = False,
        interface: Interface = None,
        channel: Channel = None,
        bitrate: Bitrate = None,
        fd: Fd = None,
        with_sim_node: WithSimNode = False,
        backend_settings: BackendSettings = None,
    ) -> None:
        """Oil fill and nitrogen charge of the strut, step by step (thesis 3.4.1).

        Inputs are typed in the units the prompt shows: vacuum in mbar (absolute), distances
        and strokes in mm, pressures in MPa (gauge), gas temperatures in °C. A value outside
        its accepted range is refused, or accepted with an override and a recorded reason.
        A charge made at another temperature is converted (BWR, same gas mass and volume) to
        the rig's reference temperature; the record's "model_overrides" carry that charge to
        `rigctl run --charge-record` and `rigctl analyze --charge-record`. Strokes are
        positive in compression (piston moving down into the strut). At any prompt, # and a
        text adds a note to the step's record. Ctrl-C keeps every answer: --resume goes on.

        The answers file of --answers (step ids, keys with units, accepted bands, an example
        for the prototype rig) is described in docs/gas-charge-answers.md.

        Exit codes: 0 record complete, 2 bad input (answers file, rig file, record), 3 bench
        failure, 4 a bench limit exceeded, 130 interrupted (the record keeps every answer given).
        """
        from rigctl.cli._defaults import pick, resolve

        if resume is None:
            rig = pick("rig", rig, none="the packaged thesis prototype")
        # said once the answers file and the record are read: they may name the operator too
        who = resolve("operator", operator)
        options = bench_options(
            seed=seed,
            realtime=realtime,
            interface=interface,
            channel=channel,
            bitrate=bitrate,
            fd=fd,
            with_sim_node=with_sim_node,
            settings=backend_settings,
        )
        _gas_charge(rig, who, out, resume, answers, backend, options)

    app.add_typer(checklist, name="checklist")


#: the operator line before the name is asked: where rigctl looked for one
_ASKED = "asked (no --operator, none in rigctl.toml, the answers file or the record)"


def _gas_charge(
    rig_path: Path | None,
    who: Setting | None,
    out: Path | None,
    resume: Path | None,
    answers_path: Path | None,
    backend_name: str | None,
    options: BackendOptions,
) -> None:
    from rigctl.checklist import (
        STEPS,
        AnswersFile,
        Bench,
        ChargeRecord,
        FileOperator,
        Session,
        default_record_path,
        new_record,
        rehearse,
        resume_record,
    )
    from rigctl.rig import OPTION_FLAGS, open_backend
    from rigctl.rig.config import load_rig

    console = Console(highlight=False)
    err = Console(stderr=True, highlight=False)

    given = options.given()
    if backend_name is None and given:
        raise ConfigError(
            f"{', '.join(OPTION_FLAGS[n] for n in given)}: bench options, they need --backend",
            field="--backend",
            hint="without --backend rigctl moves nothing and opens no bench",
        )
    if resume is not None and rig_path is None:
        rig_path = Path(ChargeRecord.load(resume, STEPS).data["rig"]["path"])
    rig = load_rig(rig_path)
    # an unknown backend, or an option it does not take, is refused before anything else
    backend = None if backend_name is None else open_backend(backend_name, rig, options)
    answers = AnswersFile.load(answers_path, STEPS) if answers_path else None

    operator = who.value if who is not None else None
    if resume is not None:
        record = resume_record(resume, rig)
        if out is not None and out.resolve() != resume.resolve():
            record.path = out
        first = record.data.get("operator")
        if first and operator and operator != first:
            said = f"{operator} (from {who.source if who else '?'}; the record's: {first})"
        elif first:
            said = f"{first} (from the resumed record {resume})"
        else:
            said = _ASKED
    else:
        name = operator or (answers.operator if answers else None)
        if who is not None:
            said = f"{name} (from {who.source})"
            if answers is not None and answers.operator and answers.operator != name:
                said += f"; the answers file's {answers.operator!r} is not taken"
        elif name and answers is not None:
            line = f":{answers.operator_line}" if answers.operator_line else ""
            said = f"{name} (from the answers file {answers.path}{line})"
        else:
            said = _ASKED
        if not name and answers is not None:
            raise ChecklistError(
                "who does the charge? give --operator NAME or `operator = ...` in the file",
                file=answers.path,
                field="operator",
            )
        record = new_record(
            out or default_record_path(), rig, name or "", answers_file=answers_path
        )

    if answers is not None:
        # every answer checked before anything moves or a record is written
        rehearse(rig, answers, record, with_bench=backend_name is not None)

    bench = None
    if backend is not None:
        bench = Bench(backend, rig, progress=lambda text: console.print(escape(text)))

    op: Any
    if answers is not None:
        op = FileOperator(
            answers,
            echo=lambda text, style: console.print(
                f"[{style}]{escape(text)}[/]" if style else escape(text)
            ),
        )
    else:
        op = TerminalOperator(console)

    err.print(f"operator: {escape(said)}")
    console.print(
        f"gas-charge record: [bold]{escape(str(record.path))}[/] (written after every answer)"
    )
    old_hup = signal.signal(signal.SIGHUP, _hangup) if hasattr(signal, "SIGHUP") else None
    session = Session(rig, STEPS, record, op, bench=bench, resumed=resume is not None)
    try:
        if not record.data.get("operator"):
            record.data["operator"] = _ask_operator(console)
            err.print(f"operator: {escape(record.data['operator'])} (typed at the prompt)")
        elif operator and resume is not None and operator != record.data["operator"]:
            record.data.setdefault("operators", [record.data["operator"]]).append(operator)
        if bench is not None:
            console.print(f"connecting to the {backend_name} bench ...")
            bench.open()
            record.data["backend"] = bench.info()
        session.run()
    except (KeyboardInterrupt, EOFError, TerminalClosed) as exc:
        # a second Ctrl-C must not cut the clean-up short (the record is already on disk)
        old_int = signal.signal(signal.SIGINT, signal.SIG_IGN)
        if bench is not None:
            bench.safe_state(f"checklist interrupted ({type(exc).__name__})")
        with contextlib.suppress(Exception):
            session.close_session()
        what = {
            KeyboardInterrupt: "interrupted (Ctrl-C)",
            EOFError: "end of input",
            TerminalClosed: "terminal closed",
        }[type(exc)]
        with contextlib.suppress(OSError, ValueError):
            if record.path.is_file():
                err.print(
                    f"\n[bold yellow]{what}[/]: every answer so far is kept in "
                    f"{escape(str(record.path))} (next step: "
                    f"{record.data.get('first_unfinished_step')}).\n"
                    "continue with: rigctl checklist gas-charge --resume "
                    f"{escape(str(record.path))}"
                )
            else:  # stopped at the operator's name, before the first answer: nothing to resume
                err.print(
                    f"\n[bold yellow]{what}[/] before the first answer: no record was written; "
                    "start again (--operator NAME skips the question)"
                )
        if bench is not None:
            bench.close()
            record.data["bench_log"] = {"safe_states": bench.safe_states, "events": bench.notes}
            with contextlib.suppress(Exception):
                record.save()
            bench = None
        signal.signal(signal.SIGINT, old_int)
        raise typer.Exit(EXIT_INTERRUPTED) from None
    except RigctlError:
        with contextlib.suppress(Exception):
            session.close_session()
        if record.path.exists():
            err.print(f"record kept: {escape(str(record.path))}")
        raise
    finally:
        if bench is not None:
            bench.close()
            # what the bench did besides the actions: every safe state and its reason,
            # injected faults, gaps
            record.data["bench_log"] = {"safe_states": bench.safe_states, "events": bench.notes}
            with contextlib.suppress(Exception):
                record.save()
        if old_hup is not None:
            signal.signal(signal.SIGHUP, old_hup)

    _summary(console, record.data)
    console.print(f"gas-charge record complete: [bold]{escape(str(record.path))}[/]")


def _ask_operator(console: Console) -> str:
    while True:
        name = console.input("  Operator name > ").strip()
        if name:
            return name
        console.print("  [bold red]refused:[/] the record needs the operator's name")


def _summary(console: Console, data: dict[str, Any]) -> None:
    table = Table(title="actual charge (model_overrides)", show_header=True)
    table.add_column("parameter")
    table.add_column("value", justify="right")
    for name, value in data.get("model_overrides", {}).items():
        table.add_row(name, f"{value:.6g}")
    console.print(table)
    n = len(data.get("overrides", []))
    if n:
        console.print(f"[yellow]{n} override(s) recorded with their reasons[/]")
    sys.stdout.flush()

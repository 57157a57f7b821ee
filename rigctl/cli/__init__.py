"""The ``rigctl`` command line.

typer and rich only. Each command group lives in its own module and adds itself to ``app``
through ``register``. Domain errors (``rigctl.errors.RigctlError``) travel up to here, where
they are printed without a traceback and turned into the exit code of their class.

Command modules import heavy dependencies (the compiled model, matplotlib, python-can) inside
the command functions, so that ``rigctl --help`` stays instant.
"""

from __future__ import annotations

import inspect
import re
from typing import Any

import typer
from rich.console import Console
from rich.markup import escape
from typer.core import TyperGroup

from rigctl.errors import RigctlError

#: exit code after Ctrl-C (the shell's convention for SIGINT)
EXIT_INTERRUPTED = 130

#: errors and diagnostics go to stderr; tables, paths and CSV written to "-" go to stdout
err_console = Console(stderr=True)
console = Console()


def report_error(error: RigctlError) -> None:
    """Print a domain error the way every command does: one red line, then the details."""
    # the message is the user's text (keys, values, "[[step]]"): never read as rich markup
    err_console.print(f"[bold red]error:[/] {escape(str(error))}", highlight=False, markup=True)


class _RigctlGroup(TyperGroup):
    """Top-level group: converts domain errors into a message and an exit code."""

    def invoke(self, ctx: Any) -> Any:  # typer vendors its click Context
        try:
            return super().invoke(ctx)
        except RigctlError as error:
            report_error(error)
            raise typer.Exit(error.exit_code) from None
        except KeyboardInterrupt:
            # a Ctrl-C the command did not handle itself (while reading and checking input,
            # before anything moved or was written): say so instead of ending silently
            err_console.print(
                "[bold red]interrupted[/] (Ctrl-C) before the command finished", highlight=False
            )
            raise typer.Exit(EXIT_INTERRUPTED) from None


app = typer.Typer(
    name="rigctl",
    cls=_RigctlGroup,
    no_args_is_help=True,
    rich_markup_mode="rich",
    pretty_exceptions_show_locals=False,
    help=(
        "Data acquisition and analysis for the hydro-pneumatic suspension strut bench.\n\n"
        "Units: SI inside and in every CSV (m, s, N, Pa, K, A); files people write carry the "
        "unit in each key (velocity_mm_s, current_A). Sign convention: displacement, velocity "
        "and force are positive in compression (strut shortening)."
    ),
)


def _version_callback(value: bool) -> None:
    if value:
        from rigctl import __version__

        console.print(f"rigctl {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(
        False, "--version", callback=_version_callback, is_eager=True, help="Print the version."
    ),
) -> None:
    """rigctl: bench control, recording and analysis for the semi-active strut."""


#: a paragraph line that starts a list item keeps its line break
_LIST_ITEM = re.compile(r"\s*(?:[-*•]|\d+[.)])\s")


def reflow(text: str) -> str:
    """Join the hard-wrapped lines of each paragraph of a docstring into one line.

    typer's rich help keeps single line breaks, so a docstring wrapped at 100 columns prints
    as ragged half-lines at 80; rich wraps a joined paragraph to the terminal instead.
    A paragraph that starts with ``\\b`` is kept as written; list items keep one line each.
    """
    paragraphs = inspect.cleandoc(text).split("\n\n")
    out = []
    for para in paragraphs:
        lines = para.split("\n")
        if para.startswith("\b"):
            out.append(para)
        elif any(_LIST_ITEM.match(line) for line in lines):
            items: list[str] = []  # one line per list item, its continuation lines joined
            for line in lines:
                if _LIST_ITEM.match(line) or not items:
                    items.append(line.strip())
                else:
                    items[-1] += " " + line.strip()
            out.append("\n".join(items))
        else:
            out.append(" ".join(line.strip() for line in lines))
    return "\n\n".join(out)


def _reflow_help(typer_app: typer.Typer) -> None:
    """Reflow the help of every command and group registered on ``typer_app``."""
    for command in typer_app.registered_commands:
        doc = command.help or (command.callback.__doc__ if command.callback else None)
        if doc:
            command.help = reflow(doc)
    for group in typer_app.registered_groups:
        if group.help:
            group.help = reflow(group.help)
        sub = group.typer_instance
        if sub is not None:
            if isinstance(sub.info.help, str):
                sub.info.help = reflow(sub.info.help)
            _reflow_help(sub)


def _register_all() -> None:
    from rigctl.cli import (
        _runs,
        analyze,
        batch,
        checklist,
        export,
        identify,
        importing,
        model,
        plan,
        recording,
        rig,
        run,
    )

    for module in (
        model,
        plan,
        run,
        _runs,
        recording,
        export,
        rig,
        analyze,
        batch,
        identify,
        importing,
        checklist,
    ):
        module.register(app)
    _reflow_help(app)


_register_all()


def main() -> None:
    """Console-script entry point."""
    app()

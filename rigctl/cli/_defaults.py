"""The user's defaults: ``rigctl.toml`` in the working folder or the user's config folder.

So that ``--rig``, ``--operator``, ``--out`` and ``--charge-record`` need not be typed on every
command. Two files are read, and a key in the first wins over the same key in the second:

1. ``./rigctl.toml`` (the working folder: one per bench or project);
2. ``$XDG_CONFIG_HOME/rigctl/rigctl.toml`` (``~/.config/rigctl/rigctl.toml`` when
   ``XDG_CONFIG_HOME`` is not set: one per user).

Keys (all optional; paths relative to the file that names them)::

    rig = "rigs/bench2.toml"          # rig file (--rig)
    operator = "A. Engineer"          # who operates (--operator of checklist gas-charge)
    out = "runs"                      # run folder (--out of run; where --last and runs look)
    charge_record = "gas-charge.json" # gas-charge record (--charge-record of run and analyze)

An option given on the command line wins over both files. Every command says where a value
came from (``resolve`` returns it with its source); nothing is taken silently. An unknown key
or a value of the wrong type is an error naming the file and line.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rigctl._toml import TomlDoc
from rigctl.errors import ConfigError

FILE_NAME = "rigctl.toml"
#: key -> (command-line option, what it is)
KEYS: dict[str, tuple[str, str]] = {
    "rig": ("--rig", "rig file"),
    "operator": ("--operator", "operator"),
    "out": ("--out", "run folder"),
    "charge_record": ("--charge-record", "gas-charge record"),
}
_PATH_KEYS = ("rig", "out", "charge_record")
#: keys naming a file that must exist when it is used
_FILE_KEYS = ("rig", "charge_record")


@dataclass(frozen=True)
class Setting:
    """A value and where it came from (``--rig``, ``./rigctl.toml:2``, a built-in default)."""

    value: Any
    source: str

    def describe(self, what: str) -> str:
        """``rig file: rigs/b.toml (from ./rigctl.toml:2)``"""
        return f"{what}: {self.value} (from {self.source})"


def candidates(cwd: Path | None = None) -> list[Path]:
    """The defaults files, in order of precedence (they need not exist)."""
    config = os.environ.get("XDG_CONFIG_HOME") or str(Path.home() / ".config")
    return [(cwd or Path.cwd()) / FILE_NAME, Path(config) / "rigctl" / FILE_NAME]


def _shown(path: Path) -> str:
    """The file as a user recognises it: ``./rigctl.toml`` for the working folder's."""
    try:
        return f"./{path.relative_to(Path.cwd())}"
    except ValueError:
        return str(path)


def load(cwd: Path | None = None) -> dict[str, Setting]:
    """Every key of the defaults files, with its file and line as source."""
    found: dict[str, Setting] = {}
    for path in reversed(candidates(cwd)):  # the working folder's file last: it wins
        if not path.is_file():
            continue
        doc = TomlDoc.load(path, error=ConfigError)
        top = doc.table()
        for key in KEYS:
            if key not in top:
                continue
            value = top.string(key)
            if not value.strip():
                raise top.fail(key, "must not be empty", value, KEYS[key][1])
            line = doc.line_of((), key)
            source = f"{_shown(path)}:{line}" if line else _shown(path)
            resolved: Any = (path.parent / value) if key in _PATH_KEYS else value
            if key in _FILE_KEYS and not Path(resolved).is_file():
                raise top.fail(key, f"the {KEYS[key][1]} it names does not exist", value)
            found[key] = Setting(resolved, source)
        for key in KEYS:  # every known key is allowed, given or not
            top.raw(key, None)
        top.finish()
    return found


def resolve(
    key: str, given: Any, *, default: Any = None, default_source: str = ""
) -> Setting | None:
    """The value of ``key``: the command line's ``given`` when not None, else the defaults
    files', else ``default`` (with ``default_source`` saying what it is), else None."""
    option = KEYS[key][0]
    if given is not None:
        return Setting(given, option)
    setting = load().get(key)
    if setting is not None:
        return setting
    if default is not None:
        return Setting(default, default_source)
    return None


def pick(key: str, given: Any, *, none: str) -> Any:
    """``resolve`` without a default, saying on stderr where the value came from (``none``:
    what the command does without one). Returns the value or None."""
    from rich.markup import escape

    from rigctl.cli import err_console

    setting = resolve(key, given)
    what = KEYS[key][1]
    if setting is None:
        text = f"{what}: {none} (no {KEYS[key][0]}, none in rigctl.toml)"
    else:
        text = setting.describe(what)
    err_console.print(escape(text), highlight=False)
    return None if setting is None else setting.value

"""An analysis folder is complete or absent: written into a temporary folder beside it and
renamed into place when every file is there.

``check_destination`` runs before any work: ``--out`` must be a new folder, an empty one, or
an earlier analysis of the same run(s) (its manifest ``analysis.json`` says which); an analysis
of another run is replaced only with ``force``; a folder holding anything else is never touched.
``write_folder`` then writes into ``.<name>.partial-<pid>`` (same parent, so the final rename
is atomic on one file system), writes the manifest last, and swaps the folder in. Ctrl-C or an
error on the way removes the partial folder; a process killed outright leaves only a hidden
``.partial`` folder, which nothing takes for an analysis (the next write removes it when its
process is gone). SIGTERM or SIGHUP while writing is handled as Ctrl-C.

Output errors are one line each: a folder that cannot be written (read-only, permissions, not a
folder) is ``AnalysisError`` (exit 2, choose another ``--out``); a full disk or an I/O error is
``OutputError`` (exit 3).

A folder is written by one rigctl at a time: ``claim`` holds an OS lock (``fcntl.flock``) on
``.<name>.lock`` beside the folder from ``check_destination`` until the folder is swapped in,
and ``write_folder`` takes it too and checks the folder again under it. A second command that
would write the same folder meanwhile is refused at once (``AnalysisError``, exit 2) naming the
folder; waiting would only make it refused later (the folder then holds the other run's
analysis) or replace what the first wrote. The lock goes with the process that holds it, a
crash included; the lock file is removed on release (a crash leaves an unlocked one, reused).
"""

from __future__ import annotations

import datetime as _dt
import errno
import fcntl
import functools
import json
import os
import shutil
import signal
import threading
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager, suppress
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rigctl import __version__
from rigctl.errors import AnalysisError, OutputError

#: the manifest every analysis folder holds, written last
MANIFEST = "analysis.json"
PARTIAL = ".partial-"
_STORAGE_ERRNOS = {errno.ENOSPC, errno.EDQUOT, errno.EIO, errno.EFBIG}
#: the lock file beside a folder (or file) being written: ``.<name>`` + this
LOCK_SUFFIX = ".lock"


@dataclass(frozen=True)
class RunIdentity:
    """What makes two analyses "of the same run": the run file's name and size."""

    name: str
    size: int
    path: str

    @classmethod
    def of(cls, path: Path) -> RunIdentity:
        try:
            size = path.stat().st_size
        except OSError:
            size = -1
        return cls(path.name, size, str(path.resolve()))

    def same(self, other: Mapping[str, Any]) -> bool:
        return (other.get("name"), other.get("size")) == (self.name, self.size) or other.get(
            "path"
        ) == self.path

    def record(self) -> dict[str, Any]:
        return {"name": self.name, "size": self.size, "path": self.path}


def output_error(exc: OSError, path: Path, what: str, tmp: Path | None = None) -> AnalysisError:
    """One-line error for an ``OSError`` while writing ``what`` to ``path``; a file inside the
    temporary folder ``tmp`` is named by where it was going (``path``)."""
    reason = exc.strerror or str(exc)
    where = path
    name = getattr(exc, "filename", None)
    if name and tmp is not None and Path(name).is_relative_to(tmp):
        where = path / Path(name).relative_to(tmp)
    elif name and tmp is None:
        where = Path(name)
    if exc.errno in _STORAGE_ERRNOS:
        return OutputError(f"cannot write {what}: {reason}; nothing was kept", file=where)
    return AnalysisError(f"cannot write {what}: {reason}; choose another --out", file=where)


def _manifest(folder: Path) -> dict[str, Any] | None:
    try:
        data = json.loads((folder / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


#: the locks this process holds, by lock file and thread: ``claim`` is re-entrant in the thread
#: that holds it (``write_folder`` inside ``claim``), exclusive to every other
_HELD: dict[tuple[str, int], int] = {}
_HELD_GUARD = threading.Lock()


def lock_path(out: Path) -> Path:
    """The lock file of the folder (or file) ``out``: beside it, as the folder itself is
    renamed into place."""
    return out.parent / f".{out.name}{LOCK_SUFFIX}"


def _busy(out: Path, field: str, what: str, holder: str) -> AnalysisError:
    who = f" (process {holder})" if holder.isdigit() else ""
    return AnalysisError(
        f"another rigctl{who} is writing {what} now; nothing was written: wait until it "
        f"has finished, or give another {field}",
        file=out,
        field=field,
    )


@contextmanager
def claim(out: Path, field: str = "--out", what: str = "this folder") -> Iterator[None]:
    """Hold the OS lock of ``out`` (``lock_path``) for the block: another rigctl that claims
    the same ``out`` meanwhile gets ``AnalysisError`` at once (module docstring), saying it is
    writing ``what``."""
    path = lock_path(out)
    key = (str(path.resolve()), threading.get_ident())
    with _HELD_GUARD:
        if key in _HELD:
            _HELD[key] += 1
            mine = False
        else:
            mine = True
    if not mine:
        try:
            yield
        finally:
            with _HELD_GUARD:
                _HELD[key] -= 1
        return
    fd = _lock(path, out, field, what)
    with _HELD_GUARD:
        _HELD[key] = 1
    try:
        yield
    finally:
        with _HELD_GUARD:
            del _HELD[key]
        # removed while still locked: a process waiting on the old file finds it gone and
        # opens a new one (``_lock``)
        with suppress(OSError):
            path.unlink()
        os.close(fd)


def _lock(path: Path, out: Path, field: str, what: str) -> int:
    """The locked descriptor of ``path`` (created when missing), or ``_busy``."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise output_error(exc, out, "the output folder") from None
    while True:
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise output_error(exc, out, "the output folder's lock file") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            try:
                holder = os.read(fd, 32).decode("ascii", "replace").strip()
            except OSError:
                holder = ""
            os.close(fd)
            raise _busy(out, field, what, holder) from None
        try:
            same = os.fstat(fd).st_ino == os.stat(path).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)  # the holder removed it as we opened it: lock the new one
    os.ftruncate(fd, 0)
    os.write(fd, f"{os.getpid()}\n".encode("ascii"))
    return fd


def check_destination(
    out_dir: Path, runs: Sequence[RunIdentity], kind: str, *, force: bool
) -> None:
    """Refuse an ``--out`` that may not be (over)written, before any work (module docstring)."""
    if out_dir.exists() and not out_dir.is_dir():
        raise AnalysisError(
            "is an existing file, not a folder; give a folder (created when missing)",
            file=out_dir,
            field="--out",
        )
    if not out_dir.is_dir():
        return
    try:
        entries = [p for p in out_dir.iterdir()]
    except OSError as exc:
        raise output_error(exc, out_dir, "the output folder") from None
    if not entries:
        return
    manifest = _manifest(out_dir)
    if manifest is None:
        raise AnalysisError(
            f"holds {len(entries)} file(s) and no {MANIFEST}: not a folder rigctl wrote; "
            "give a new or empty folder (nothing in it is replaced)",
            file=out_dir,
            field="--out",
        )
    theirs = [r for r in manifest.get("runs", []) if isinstance(r, dict)]
    same = (
        manifest.get("kind") == kind
        and len(theirs) == len(runs)
        and all(mine.same(r) for mine, r in zip(runs, theirs, strict=True))
    )
    if not same and not force:
        names = ", ".join(str(r.get("name", "?")) for r in theirs) or "unknown runs"
        raise AnalysisError(
            f"holds the {manifest.get('kind', 'analysis')} of {names}: not replaced; "
            "give another --out, or --force to replace it",
            file=out_dir,
            field="--out",
        )


def _remove_stale(parent: Path, name: str) -> None:
    """Partial folders of ``name`` whose writing process is gone."""
    for p in parent.glob(f".{name}{PARTIAL}*"):
        pid = p.name.rsplit("-", 1)[-1]
        if pid.isdigit() and not _alive(int(pid)):
            shutil.rmtree(p, ignore_errors=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:
        return True
    return True


def write_folder(
    out_dir: Path,
    runs: Sequence[RunIdentity],
    kind: str,
    write: Callable[[Path], dict[str, Path]],
    *,
    force: bool = False,
) -> dict[str, Path]:
    """``write(tmp)`` into a temporary folder, then that folder renamed to ``out_dir``.

    Returns ``write``'s name -> path map, the paths inside ``out_dir``. ``check_destination``
    must have passed; it is checked again (with ``force``) under the folder's lock (``claim``),
    which is held until the folder is in place: what another rigctl wrote since is not lost.
    """
    with claim(out_dir):
        check_destination(out_dir, runs, kind, force=force)
        return _write_claimed(out_dir, runs, kind, write)


def _write_claimed(
    out_dir: Path,
    runs: Sequence[RunIdentity],
    kind: str,
    write: Callable[[Path], dict[str, Path]],
) -> dict[str, Path]:
    parent = out_dir.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise output_error(exc, out_dir, f"the {kind}", parent) from None
    _remove_stale(parent, out_dir.name)
    tmp = parent / f".{out_dir.name}{PARTIAL}{os.getpid()}"
    old = parent / f".{out_dir.name}.replaced-{os.getpid()}"
    with _terminate_as_interrupt():
        return _write(out_dir, tmp, old, runs, kind, write)


@contextmanager
def _terminate_as_interrupt() -> Iterator[None]:
    """SIGTERM and SIGHUP (a closing terminal) while writing end it like Ctrl-C: the partial
    folder is removed. Only in the main thread, where Python delivers signals."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def interrupt(_signum: int, _frame: Any) -> None:
        raise KeyboardInterrupt

    previous = {sig: signal.signal(sig, interrupt) for sig in (signal.SIGTERM, signal.SIGHUP)}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _write(
    out_dir: Path,
    tmp: Path,
    old: Path,
    runs: Sequence[RunIdentity],
    kind: str,
    write: Callable[[Path], dict[str, Path]],
) -> dict[str, Path]:
    try:
        if tmp.exists():
            shutil.rmtree(tmp)
        tmp.mkdir()
        files = write(tmp)
        manifest = {
            "kind": kind,
            "complete": True,
            "rigctl": __version__,
            "written_utc": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
            "runs": [r.record() for r in runs],
            "files": sorted(p.name for p in files.values()),
        }
        (tmp / MANIFEST).write_text(json.dumps(manifest, indent=1) + "\n", encoding="utf-8")
        if out_dir.exists():
            out_dir.rename(old)
        tmp.rename(out_dir)
    except OSError as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        if old.exists() and not out_dir.exists():
            old.rename(out_dir)  # the earlier analysis stays as it was
        raise output_error(exc, out_dir, f"the {kind}", tmp) from None
    except BaseException:
        # Ctrl-C, an analysis error while drawing: nothing half-written stays behind
        shutil.rmtree(tmp, ignore_errors=True)
        if old.exists() and not out_dir.exists():
            old.rename(out_dir)
        raise
    shutil.rmtree(old, ignore_errors=True)
    return {k: out_dir / p.relative_to(tmp) for k, p in files.items()}


# --- analysis.mat ---------------------------------------------------------------------------------

#: what each struct of analysis.mat holds (the file's ``about`` struct, and the --mat help)
MAT_ABOUT = {
    "samples": "the channels as recorded in the run file, not delay-aligned, named as in "
    "docs/export.md: valve1/valve2 are the SV10 coil commands (1 = energised)",
    "conditioned": "the channels the analysis used: readings outside a sensor's range NaN, "
    "each channel advanced by its filter's group delay; velocity differentiated; "
    "acc1_connected/acc2_connected = accumulator connected (1 = valve open), valve1/valve2 "
    "the coil commands as in samples",
    "tables": "one struct per CSV table of the analysis, <table>.<column>; a missing number "
    "(e.g. findings.t_s of a finding without a time) is NaN, a missing text ''",
    "units": "units.<struct>.<column>: SI unit of every column ('' for counts, codes, text)",
}
#: the conditioned channels' names in analysis.mat, where they differ from the analysis'
_CONDITIONED_NAMES = {
    "time_s": "t_s",
    "valve1": "acc1_connected",
    "valve2": "acc2_connected",
    "valve1_coil": "valve1",
    "valve2_coil": "valve2",
}


def _mat_values(column: Any) -> Any:
    """One column as MATLAB takes it: numbers (missing -> NaN) or text (missing -> '')."""
    import numpy as np
    import pandas as pd

    if column.dtype.kind in "iufb":
        return column.to_numpy()
    if str(column.dtype) in ("Int64", "boolean", "Float64"):
        return column.astype(float).to_numpy()
    present = [v for v in column if not _missing(v)]
    if all(isinstance(v, (int, float, np.integer, np.floating)) for v in present):
        return pd.to_numeric(column, errors="coerce").astype(float).to_numpy()
    out = np.empty(len(column), dtype=object)
    for i, v in enumerate(column):
        out[i] = "" if _missing(v) else str(v)
    return out


def _missing(value: Any) -> bool:
    import math

    import pandas as pd

    return value is None or value is pd.NA or (isinstance(value, float) and math.isnan(value))


def write_mat(an: Any, path: Path) -> Path:
    """MATLAB file of one analysis (``MAT_ABOUT``): ``samples`` (the run file's channels as
    recorded), ``conditioned`` (what the analysis used), every table, ``units``, ``about``.

    The raw channels are read again from the run file (``an.path``); an analysis without one
    is refused (``AnalysisError``) rather than given conditioned values under the raw names."""
    from scipy.io import savemat

    from rigctl.recording import load_run
    from rigctl.recording.export import mat_name, tables, unit_of

    if an.path is None:
        raise AnalysisError(
            "analysis.mat needs the run file: its samples are the channels as recorded",
            file=path,
        )
    raw = tables(load_run(an.path))["samples"]
    content: dict[str, Any] = {}
    units: dict[str, Any] = {}

    def put(name: str, frame: Any, unit: Callable[[str], str]) -> None:
        content[name] = {mat_name(c): _mat_values(frame[c]) for c in frame.columns}
        units[name] = {mat_name(c): unit(c) for c in frame.columns}

    put("samples", raw, lambda c: unit_of("samples", c))
    conditioned = an.samples.rename(columns=_CONDITIONED_NAMES)
    conditioned = conditioned.assign(velocity=an.kinematics.velocity)
    put(
        "conditioned",
        conditioned,
        lambda c: "m/s" if c == "velocity" else unit_of("samples", c),
    )
    for name, table in an.tables().items():
        put(mat_name(name), table, functools.partial(unit_of, name))
    if an.model is not None:
        content["model"] = {
            "force": an.model.force,
            "delta_p": an.model.delta_p,
            "scored": an.model.scored,
        }
        units["model"] = {"force": "N", "delta_p": "Pa", "scored": ""}
    content["units"] = units
    content["about"] = dict(MAT_ABOUT)
    content["source"] = an.path.name
    try:
        savemat(path, content, do_compression=True, long_field_names=True, oned_as="column")
    except (ValueError, OSError) as exc:
        raise AnalysisError(f"cannot write the MATLAB file: {exc}", file=path) from None
    return path

"""The example backend package (``examples/rigctl-backend-example``) made visible to the tests
as if it were installed: a ``.dist-info`` folder whose ``entry_points.txt`` is written from the
package's own ``pyproject.toml``, and its source folder on the path.

This is how an installed distribution looks to ``importlib.metadata`` (what rigctl's registry
reads), so the tests go through the same discovery as a user's ``pip install``, without
installing anything into the test environment: ``make test`` on a fresh clone needs nothing
more. The folders go on ``sys.path`` for in-process tests, and on ``PYTHONPATH`` for a
``rigctl`` subprocess.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

from tests.conftest import ROOT

EXAMPLE = ROOT / "examples" / "rigctl-backend-example"


def dist_info(folder: Path) -> list[str]:
    """Write the example's distribution metadata into ``folder``; the path entries that make
    it importable and discoverable."""
    project = tomllib.loads((EXAMPLE / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    name, version = project["name"], project["version"]
    info = folder / f"{name.replace('-', '_')}-{version}.dist-info"
    info.mkdir(parents=True, exist_ok=True)
    (info / "METADATA").write_text(
        f"Metadata-Version: 2.1\nName: {name}\nVersion: {version}\n", encoding="utf-8"
    )
    lines = []
    for group, points in project["entry-points"].items():
        lines.append(f"[{group}]")
        lines += [f"{point} = {target}" for point, target in points.items()]
    (info / "entry_points.txt").write_text("\n".join(lines) + "\n", encoding="utf-8")
    return [str(folder), str(EXAMPLE / "src")]

"""matplotlib set-up shared by every plot: headless backend, one style, saving."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # files only; never open a window, works without a display

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure

#: typed loosely: matplotlib's stubs want a Literal key type for rc_context
STYLE: Any = {
    "figure.dpi": 110,
    "savefig.dpi": 110,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "legend.frameon": False,
    "font.size": 9,
}

#: compression and rebound always have these colours
COMPRESSION = "#1f77b4"
REBOUND = "#d62728"

#: the CVV current's colour map of the F–V figures: viridis up to this point. Its own end,
#: yellow #fde725, has a contrast of 1.26:1 on white (WCAG 2.1 relative luminance), a thin
#: model line there is hard to see; at 0.75 (a mid green, #5ec962) it is 2.1:1
CURRENT_CMAP_END = 0.75
CURRENT_CMAP = ListedColormap(
    matplotlib.colormaps["viridis"](np.linspace(0.0, CURRENT_CMAP_END, 256)),
    name="viridis_to_0.75",
)


def new_figure(width: float = 7.0, height: float = 4.5, **subplots: Any) -> tuple[Figure, Any]:
    """A figure and its axes in the house style."""
    with plt.rc_context(STYLE):
        fig, axes = plt.subplots(figsize=(width, height), **subplots)
    return fig, axes


#: format of a path without a suffix (matplotlib then appends ".png" to the name)
DEFAULT_FORMAT = "png"


def save(fig: Figure, path: str | Path) -> Path:
    """Write ``fig`` (format from the suffix: .png or .svg) and free it; the path written.

    Laid out with ``tight_layout`` unless the figure has a layout of its own
    (``new_figure(..., layout="constrained")``, which keeps a suptitle clear of its panels).

    A path without a suffix gets ``.png`` appended, as matplotlib does; the returned path is the
    file actually on disk, not the name asked for.
    """
    path = Path(path)
    if not path.suffix:
        path = path.with_name(f"{path.name}.{DEFAULT_FORMAT}")
    path.parent.mkdir(parents=True, exist_ok=True)
    with plt.rc_context(STYLE):
        if fig.get_layout_engine() is None:  # a figure made with its own layout keeps it
            fig.tight_layout()
            # laid out once: tight_layout leaves a placeholder engine behind, and savefig then
            # draws the whole figure once more before drawing it into the file
            fig.set_layout_engine(None)
        fig.savefig(path, format=path.suffix[1:].lower())
    plt.close(fig)
    return path

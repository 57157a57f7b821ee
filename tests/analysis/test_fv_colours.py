"""The CVV currents' colours in the F–V figures stay readable on white.

viridis ends in yellow (#fde725), a contrast of 1.26:1 on white by the WCAG 2.1 relative
luminance: the highest current's model line was hard to see. The truth is that formula
(https://www.w3.org/TR/WCAG21/#dfn-contrast-ratio), computed here, and the pixels of the
figure `rigctl analyze` writes for a sample run recorded by the simulated bench.
"""

from __future__ import annotations

import numpy as np

from tests.conftest import ROOT, run_cli

#: two CVV currents, 0.6 and 1.0 A: the second gets the colour map's end
RUN = ROOT / "sample_runs" / "20261216T190120Z-damping-short.mcap"
VIRIDIS_END = np.array([0xFD, 0xE7, 0x25]) / 255


def _contrast_on_white(rgb: np.ndarray) -> float:
    c = np.where(rgb <= 0.03928, rgb / 12.92, ((rgb + 0.055) / 1.055) ** 2.4)
    lum = 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2]
    return 1.05 / (lum + 0.05)


def _pixels_near(image: np.ndarray, rgb: np.ndarray, tol: float = 6 / 255) -> int:
    return int(np.sum(np.all(np.abs(image[..., :3] - rgb) <= tol, axis=-1)))


def test_every_current_colour_has_twice_the_luminance_contrast_of_white():
    from rigctl.analysis.plots._mpl import CURRENT_CMAP

    contrasts = [
        _contrast_on_white(np.asarray(CURRENT_CMAP(x)[:3])) for x in np.linspace(0, 1, 101)
    ]
    assert min(contrasts) >= 2.0, min(contrasts)
    assert _contrast_on_white(VIRIDIS_END) < 1.3  # what it replaces


def test_the_fv_envelope_draws_the_top_current_in_the_readable_end(tmp_path):
    import matplotlib.image

    from rigctl.analysis.plots._mpl import CURRENT_CMAP

    out = tmp_path / "a"
    res = run_cli("analyze", RUN, "--out", out)
    assert res.returncode == 0, res.stderr
    image = matplotlib.image.imread(out / "fv_envelope.png")
    end = np.asarray(CURRENT_CMAP(1.0)[:3])
    assert _pixels_near(image, end) > 50  # the 1 A points and model line
    assert _pixels_near(image, VIRIDIS_END) == 0

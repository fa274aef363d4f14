"""Checks of saved figures by content, shared by the tests: pixel size, not a blank, colours present, and
the figures a plot function closes kept for inspection of what it plotted."""

from __future__ import annotations

import matplotlib.colors
import matplotlib.image
import matplotlib.pyplot as plt
import numpy as np


def png_pixels(path, size_in, dpi=110) -> np.ndarray:
    """A saved figure's (rows * cols, 3) RGB values, 0..255, once its pixel size is figsize x dpi (the
    plotting code saves at dpi 110 without a tight bounding box) and it is a drawing, not a blank: many
    colours and a share of ink (non-white pixels) between 2 % and 50 %."""
    img = matplotlib.image.imread(path)
    assert img.shape[:2] == (round(size_in[1] * dpi), round(size_in[0] * dpi))
    rgb = np.round(img[..., :3] * 255).astype(int).reshape(-1, 3)
    assert len(np.unique(rgb, axis=0)) >= 50
    assert 0.02 < (rgb < 250).any(axis=1).mean() < 0.5
    return rgb


def colour_pixels(rgb: np.ndarray, colour: str, tol: int = 8) -> int:
    """Pixels within `tol` (per channel, 0..255) of a named matplotlib colour."""
    want = np.array(matplotlib.colors.to_rgb(colour)) * 255
    return int((np.abs(rgb - want) <= tol).all(axis=1).sum())


def closed_figures(monkeypatch) -> list:
    """From now on, every figure closed through pyplot (each plot function closes its own) is appended to
    the list returned, still inspectable."""
    figures, close = [], plt.close
    monkeypatch.setattr(plt, "close", lambda fig=None: (figures.append(fig), close(fig))[1])
    return figures

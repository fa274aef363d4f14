"""Checks of saved figures by content, shared by the tests: pixel size, not a blank, colours present, and
the figures a plot function closes kept for inspection of what it plotted."""

from __future__ import annotations

import matplotlib.collections
import matplotlib.colors
import matplotlib.container
import matplotlib.image
import matplotlib.patches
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


def unnamed_series(fig) -> list[str]:
    """Each plotted series of `fig` (a curve of 2 points or more, an error-bar curve, a scatter, a bar)
    that its axes' legend (or the figure's) does not name: by its label for curves and scatters, by its
    colour among the legend's patches for bars, which name a colour class. Reference lines (axhline) and
    single-point markers are marks, not series. Returns 'title: what' per unnamed one."""
    out = []
    for ax in fig.axes:
        legends = [lg for lg in (ax.get_legend(), *fig.legends) if lg is not None]
        names = {t.get_text() for lg in legends for t in lg.get_texts()}
        patches = {
            matplotlib.colors.to_hex(h.get_facecolor(), keep_alpha=False)
            for lg in legends
            for h in lg.legend_handles
            if isinstance(h, matplotlib.patches.Patch)
        }
        where = ax.get_title() or fig.get_suptitle() or "untitled"
        inner = set()
        for c in ax.containers:
            if isinstance(c, matplotlib.container.BarContainer):
                colours = {matplotlib.colors.to_hex(b.get_facecolor(), keep_alpha=False) for b in c}
                out += [f"{where}: bars in {x}" for x in sorted(colours - patches)]
            else:
                inner |= {id(a) for a in c.get_children()}
                if c.get_label() not in names:
                    out.append(f"{where}: {c.get_label()}")
        for line in ax.lines:
            if id(line) in inner or len(line.get_xdata()) < 2 or line.get_transform() != ax.transData:
                continue
            if line.get_label() not in names:
                out.append(f"{where}: curve {line.get_label()} ({line.get_color()})")
        for coll in ax.collections:
            if isinstance(coll, matplotlib.collections.PathCollection) and len(coll.get_offsets()) >= 2:
                if coll.get_label() not in names:
                    out.append(f"{where}: scatter {coll.get_label()}")
    return out

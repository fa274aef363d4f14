"""The geometry stage's figure: the robot's two collision models drawn from the posed meshes (the report's
figures live in their sections, `pipeline.report`; this one needs the meshes, which only the geometry
stage loads)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # noqa: E402


def _shade(normals: np.ndarray, base: np.ndarray) -> np.ndarray:
    """Face colours lit from one direction (so a solid's shape reads), RGBA (n, 4)."""
    light = np.array([0.4, -0.5, 0.8]) / np.linalg.norm([0.4, -0.5, 0.8])
    k = 0.35 + 0.65 * np.clip(np.abs(normals @ light), 0, 1)
    return np.column_stack([base[None, :3] * k[:, None], np.ones(len(k))])


def plot_models(
    models: dict[str, list[tuple[np.ndarray, np.ndarray]]], titles: dict[str, str], path: Path
) -> None:
    """Per geometry (columns): the posed triangles shaded (top) and as a wireframe (bottom), the paper's
    Fig. fcl_models. models: geometry -> [(vertices (v, 3) in the world, faces (f, 3))] per link."""
    fig = plt.figure(figsize=(6 * len(models), 10))
    points = np.concatenate([v for meshes in models.values() for v, _ in meshes])
    lo, hi = points.min(axis=0), points.max(axis=0)
    centre, half = (lo + hi) / 2, (hi - lo).max() / 2
    for c, (geometry, meshes) in enumerate(models.items()):
        tris = np.concatenate([v[f] for v, f in meshes])  # (n, 3, 3)
        normals = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
        normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
        for r, wire in enumerate((False, True)):
            ax = fig.add_subplot(2, len(models), r * len(models) + c + 1, projection="3d")
            if wire:
                poly = Poly3DCollection(
                    tris, facecolors=(1, 1, 1, 0), edgecolors=(0.1, 0.1, 0.3, 0.6), linewidths=0.15
                )
            else:
                poly = Poly3DCollection(
                    tris, facecolors=_shade(normals, np.array([0.55, 0.6, 0.7])), edgecolors="none"
                )
            ax.add_collection3d(poly)
            for set_lim, m, h in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre, (half, half, half)):
                set_lim(m - h, m + h)
            ax.set_box_aspect((1, 1, 1), zoom=1.35)
            ax.view_init(elev=18, azim=-60)
            ax.set_axis_off()
            ax.set_title(titles[geometry] + (" (wireframe)" if wire else ""), fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)

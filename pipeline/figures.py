"""Figures of the paper's qualitative studies: 2D maps, sample size, loss curves, configuration-space
maps and the robot's two collision models. Each takes plain arrays and writes one PNG."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import ListedColormap  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # noqa: E402

# The paper's colours: blue TP, green TN, orange FP, red FN
OUTCOMES = (("TP", "tab:blue"), ("TN", "tab:green"), ("FP", "tab:orange"), ("FN", "tab:red"))
_OUTCOME_CMAP = ListedColormap([c for _, c in OUTCOMES])
_TRUTH_CMAP = ListedColormap(["tab:green", "tab:blue"])  # free, collision (as TN / TP)


def outcome(truth: np.ndarray, pred: np.ndarray) -> np.ndarray:
    """Index into OUTCOMES per cell: 0 TP, 1 TN, 2 FP, 3 FN."""
    return np.select([truth & pred, ~truth & ~pred, ~truth & pred], [0, 1, 2], 3)


def _legend(fig) -> None:
    fig.legend(handles=[Patch(color=c, label=n) for n, c in OUTCOMES], loc="lower center", ncol=4, frameon=False)


def plot_synthetic(maps: dict[str, np.ndarray], titles: dict[str, str], path: Path) -> None:
    """Ground truth, then each prediction coloured TP / TN / FP / FN (the paper's Fig. circles)."""
    keys = [k for k in titles if k != "truth"]
    fig, axes = plt.subplots(1, 1 + len(keys), figsize=(4.2 * (1 + len(keys)), 4.6))
    extent = (0, 1, 0, 1)
    axes[0].imshow(maps["truth"], origin="lower", extent=extent, cmap=_TRUTH_CMAP, vmin=0, vmax=1, interpolation="nearest")
    axes[0].set_title(titles["truth"])
    for ax, k in zip(axes[1:], keys):
        ax.imshow(outcome(maps["truth"], maps[k]), origin="lower", extent=extent, cmap=_OUTCOME_CMAP, vmin=0, vmax=3, interpolation="nearest")
        ax.set_title(titles[k])
    for ax in axes:
        ax.set_xlabel("x")
        ax.set_ylabel("y")
    _legend(fig)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_cspace(x: np.ndarray, y: np.ndarray, truth: np.ndarray, panels: list[list[tuple[str, np.ndarray]]], joints: list[str], path: Path) -> None:
    """FCL's ground truth on the left, then one row per variant (raw, encoded) of model panels, each
    prediction coloured TP / TN / FP / FN (the paper's Fig. configuration_space)."""
    rows, cols = len(panels), max(len(r) for r in panels)
    fig, axes = plt.subplots(rows, cols + 1, figsize=(3.3 * (cols + 1), 3.3 * rows + 0.6), squeeze=False)
    extent = (x[0], x[-1], y[0], y[-1])
    shape = (len(y), len(x))
    for r, row in enumerate(panels):
        ax = axes[r, 0]
        if r == 0:
            ax.imshow(truth.reshape(shape), origin="lower", extent=extent, cmap=_TRUTH_CMAP, vmin=0, vmax=1, interpolation="nearest", aspect="auto")
            ax.set_title(f"FCL ground truth\n(collision {truth.mean():.0%})", fontsize=9)
        else:
            ax.axis("off")
        for c, (title, pred) in enumerate(row, start=1):
            ax = axes[r, c]
            ax.imshow(outcome(truth, pred).reshape(shape), origin="lower", extent=extent, cmap=_OUTCOME_CMAP, vmin=0, vmax=3, interpolation="nearest", aspect="auto")
            ax.set_title(f"{title}\nagreement {np.mean(truth == pred):.3f}", fontsize=9)
    for ax in axes.ravel():
        if ax.axison:
            ax.set_xlabel(f"{joints[0]} [rad]", fontsize=8)
            ax.set_ylabel(f"{joints[1]} [rad]", fontsize=8)
            ax.tick_params(labelsize=7)
    _legend(fig)
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_sample_size(table, fit: dict, target: int, paper_gap: dict[int, float], path: Path) -> None:
    """Left: train and test accuracy (mean +/- std over trials) against training rows, one colour per L,
    with the test curve's fit extended to `target`. Right: the train-test gap, with the paper's points."""
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.2))
    for (L, g), colour in zip(table.groupby("L"), ("tab:red", "tab:green", "tab:blue")):
        for split, style in (("train", "--"), ("test", "-")):
            left.errorbar(g.n_train, g[f"{split}_mean"], yerr=g[f"{split}_std"], fmt=style + "o", ms=3, color=colour, capsize=2, label=f"L = {L} {split}")
        f = fit.get(str(L))
        if f:
            n = np.geomspace(g.n_train.min(), target, 100)
            left.plot(n, f["a"] - f["b"] * n ** -f["c"], ":", color=colour, label=f"L = {L} test fit -> {f['at_target']:.4f} at {target:,}")
        right.errorbar(g.n_train, 100 * g.gap_mean, yerr=100 * g.gap_std, fmt="-o", ms=3, color=colour, capsize=2, label=f"L = {L} (ours)")
    right.plot(list(paper_gap), list(paper_gap.values()), "ks", label="paper (its MLP, L not stated)")
    for ax in (left, right):
        ax.set_xscale("log")
        ax.set_xlabel("training rows")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    left.set_ylabel("accuracy")
    right.set_ylabel("train - test accuracy [%]")
    left.set_title("Accuracy against training-set size")
    right.set_title("Train-test gap (overfitting)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_loss_curves(panels: list[tuple[str, dict[str, np.ndarray]]], path: Path) -> None:
    """One panel per study: mean +/- std training loss per epoch over repeats, one curve per input
    (the paper's Fig. loss_curves). Each curve array is (repeats, epochs)."""
    fig, axes = plt.subplots(1, len(panels), figsize=(5.5 * len(panels), 4), squeeze=False)
    for ax, (title, curves) in zip(axes[0], panels):
        for (label, c), colour in zip(curves.items(), ("tab:red", "tab:green")):
            epochs = np.arange(1, c.shape[1] + 1)
            m, s = c.mean(axis=0), c.std(axis=0)
            ax.plot(epochs, m, color=colour, label=f"{label} ({c.shape[0]} runs)")
            ax.fill_between(epochs, m - s, m + s, color=colour, alpha=0.25)
        ax.set_title(title)
        ax.set_xlabel("epoch")
        ax.set_ylabel("training cross-entropy (log scale)")
        ax.set_yscale("log")
        ax.grid(alpha=0.3)
        ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _shade(normals: np.ndarray, base: np.ndarray) -> np.ndarray:
    """Face colours lit from one direction (so a solid's shape reads), RGBA (n, 4)."""
    light = np.array([0.4, -0.5, 0.8]) / np.linalg.norm([0.4, -0.5, 0.8])
    k = 0.35 + 0.65 * np.clip(np.abs(normals @ light), 0, 1)
    return np.column_stack([base[None, :3] * k[:, None], np.ones(len(k))])


def plot_models(models: dict[str, list[tuple[np.ndarray, np.ndarray]]], titles: dict[str, str], path: Path) -> None:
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
                poly = Poly3DCollection(tris, facecolors=(1, 1, 1, 0), edgecolors=(0.1, 0.1, 0.3, 0.6), linewidths=0.15)
            else:
                poly = Poly3DCollection(tris, facecolors=_shade(normals, np.array([0.55, 0.6, 0.7])), edgecolors="none")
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

"""Configuration-space maps (paper: Qualitative results, Fig. configuration_space): FCL's truth on a
grid over two joints against each model raw and encoded."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from scipy import stats

from pipeline.report.common import OUTCOME_CMAP, TRUTH_CMAP, Render, Study, outcome, outcome_legend, show_map
from pipeline.report.prose import prose
from pipeline.studies import statistics


def plot_cspace(
    x: np.ndarray,
    y: np.ndarray,
    truth: np.ndarray,
    panels: list[list[tuple[str, np.ndarray]]],
    joints: list[str],
    path,
) -> None:
    """FCL's ground truth on the left, then one row per variant (raw, encoded) of model panels, each
    prediction coloured TP / TN / FP / FN (the paper's Fig. configuration_space)."""
    rows, cols = len(panels), max(len(r) for r in panels)
    fig, axes = plt.subplots(rows, cols + 1, figsize=(3.3 * (cols + 1), 3.3 * rows + 0.6), squeeze=False)
    extent = (x[0], x[-1], y[0], y[-1])
    shape = (len(y), len(x))
    for r, row in enumerate(panels):
        ax = axes[r, 0]
        if r == 0:
            show_map(ax, truth.reshape(shape), TRUTH_CMAP, extent, aspect="auto")
            ax.set_title(f"FCL ground truth\n(collision {truth.mean():.0%})", fontsize=9)
        else:
            ax.axis("off")
        for c, (title, pred) in enumerate(row, start=1):
            ax = axes[r, c]
            show_map(ax, outcome(truth, pred).reshape(shape), OUTCOME_CMAP, extent, aspect="auto")
            ax.set_title(f"{title}\nagreement {np.mean(truth == pred):.3f}", fontsize=9)
    for ax in axes.ravel():
        if ax.axison:
            ax.set_xlabel(f"{joints[0]} [rad]", fontsize=8)
            ax.set_ylabel(f"{joints[1]} [rad]", fontsize=8)
            ax.tick_params(labelsize=7)
    outcome_legend(fig)
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)


def mcnemar(truth: np.ndarray, raw: np.ndarray, encoded: np.ndarray) -> tuple[int, int, float]:
    """McNemar's exact test of two maps of the same grid: the cells only the encoded map gets right, the
    cells only the raw map gets right, and the two-sided binomial p of that split (1.0 when none differ)."""
    right_raw, right_enc = raw == truth, encoded == truth
    gained, lost = int(np.sum(right_enc & ~right_raw)), int(np.sum(right_raw & ~right_enc))
    p = stats.binomtest(gained, gained + lost, 0.5).pvalue if gained + lost else 1.0
    return gained, lost, float(p)


def map_verdicts(tests: dict[str, tuple[int, int, float]], alpha: float) -> str:
    """The encoding's effect on each model's map in words, after Holm's correction over the models
    (templates/cspace_verdicts.md)."""
    models = list(tests)
    p_holm = statistics.holm(np.array([tests[m][2] for m in models]))
    raised = [m for m, q in zip(models, p_holm) if q < alpha and tests[m][0] > tests[m][1]]
    lowered = [m for m, q in zip(models, p_holm) if q < alpha and tests[m][0] < tests[m][1]]
    same = [m for m in models if m not in raised + lowered]
    values = {"raised": raised, "lowered": lowered, "same": same, "count": len(models), "alpha": alpha}
    return " ".join(line for line in prose("cspace_verdicts", **values) if line)


def section(study: Study) -> Render:
    """From the cspace stage's cspace.csv and maps.npz: table cspace (each model's agreement with FCL on
    the grid), figure cspace (truth and raw/encoded outcome maps) and their section."""
    ctx = study.ctx
    cs = pd.read_csv(ctx.input("cspace", "cspace"))
    with np.load(ctx.input("cspace", "maps")) as z:
        joints = [str(j) for j in z["joints"]]
        rows = [
            [
                (f"{r.model} " + ("raw" if r.variant == "raw" else f"L = {r.L}"), z[f"{r.model}|{r.L}"])
                for r in cs[cs.variant == v].itertuples()
            ]
            for v in ("raw", "encoded")
        ]
        plot_cspace(z["x"], z["y"], z["truth"], rows, joints, study.figure("cspace"))
        truth_rate = float(z["truth"].mean())
        raw_L = {r.model: r.L for r in cs[cs.variant == "raw"].itertuples()}
        tests = {
            r.model: mcnemar(z["truth"], z[f"{r.model}|{raw_L[r.model]}"], z[f"{r.model}|{r.L}"])
            for r in cs[cs.variant == "encoded"].itertuples()
        }
    md = study.table(
        cs.set_index("model").round(4),
        "cspace",
        "Agreement of each model with FCL on the configuration-space grid",
    )
    values = {
        "resolution": ctx.params.cspace.resolution,
        "joints": joints,
        "truth_rate": truth_rate,
        "verdicts": map_verdicts(tests, ctx.params.report.alpha),
        "table": md,
    }
    return lambda prefix: prose("cspace", **values, prefix=prefix)

"""The paper's 2D study (Preliminary experiments in 2D space, Fig. circles): raw against encoded input."""

from __future__ import annotations

import json

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from pipeline.learning import paper_results as paper
from pipeline.report.common import OUTCOME_CMAP, TRUTH_CMAP, Render, Study, outcome, outcome_legend, show_map
from pipeline.report.prose import prose
from pipeline.studies import statistics


def synthetic_table(runs: pd.DataFrame, widths: dict[str, int]) -> pd.DataFrame:
    """The 2D study per input: width, test accuracy mean and std over repeats, train accuracy, and the
    paper's mean test accuracy."""
    rows = []
    for (name, L), g in runs.groupby(["input", "L"], sort=False):
        rows.append(
            {
                "input": name,
                "L": int(L),
                "inputs": widths[name],
                "test accuracy": g.test_accuracy.mean(),
                "std": g.test_accuracy.std(ddof=1),
                "train accuracy": g.train_accuracy.mean(),
                "repeats": len(g),
                "paper": paper.SYNTHETIC_ACCURACY[int(L > 0)],
            }
        )
    return pd.DataFrame(rows).set_index("input").round(4)


def synthetic_sentence(runs: pd.DataFrame, alpha: float) -> str:
    """Raw against encoded mean test accuracy of the 2D study, the gain in points with Welch's p, and
    the paper's figures (templates/synthetic_sentence.md)."""
    raw, enc = (runs[runs.input == k].test_accuracy for k in ("raw", "encoded"))
    p, p_text = statistics.welch(enc, raw)
    values = {
        "raw": raw.mean(),
        "encoded": enc.mean(),
        "p_text": p_text,
        "significant": p < alpha,
        "paper": paper.SYNTHETIC_ACCURACY,
    }
    return " ".join(line for line in prose("synthetic_sentence", **values) if line)


def plot_synthetic(maps: dict[str, np.ndarray], titles: dict[str, str], path) -> None:
    """Ground truth, then each prediction coloured TP / TN / FP / FN (the paper's Fig. circles)."""
    keys = [k for k in titles if k != "truth"]
    fig, axes = plt.subplots(1, 1 + len(keys), figsize=(4.2 * (1 + len(keys)), 4.6))
    extent = (0, 1, 0, 1)
    show_map(axes[0], maps["truth"], TRUTH_CMAP, extent)
    axes[0].set_title(titles["truth"])
    for ax, k in zip(axes[1:], keys):
        show_map(ax, outcome(maps["truth"], maps[k]), OUTCOME_CMAP, extent)
        ax.set_title(titles[k])
    for ax in axes:
        ax.set_xlabel("x")
        ax.set_ylabel("y")
    outcome_legend(fig)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)


def section(study: Study) -> Render:
    """From the synthetic stage's field, runs and maps: table synthetic (raw against encoded), figure
    synthetic (truth and outcome maps) and their section."""
    ctx = study.ctx
    syn = ctx.params.synthetic
    field = json.loads(ctx.input("synthetic", "field").read_text())
    runs = pd.read_csv(ctx.input("synthetic", "runs"))
    md = study.table(
        synthetic_table(runs, field["inputs"]),
        "synthetic",
        "2D synthetic study: mean test accuracy, raw against encoded input",
    )
    with np.load(ctx.input("synthetic", "maps")) as z:
        plot_synthetic(
            {k: z[k] for k in ("truth", "raw", "encoded")},
            {
                "truth": "ground truth (blue: collision)",
                "raw": "raw x, y (2 inputs)",
                "encoded": f"encoded, L = {syn.L} ({field['inputs']['encoded']} inputs)",
            },
            study.figure("synthetic"),
        )
    values = {"syn": syn, "field": field, "sentence": synthetic_sentence(runs, study.alpha), "table": md}
    return lambda prefix: prose("synthetic", **values, prefix=prefix)

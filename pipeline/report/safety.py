"""False negatives of the best models, chosen on validation, against FCL on the simplified model."""

from __future__ import annotations

import matplotlib.pyplot as plt
import pandas as pd

from pipeline.learning import paper_results as paper
from pipeline.learning.families import FAMILIES
from pipeline.report.common import COLOURS, DEPLOYED_L, Render, Study
from pipeline.report.prose import prose


def safety_table(cmp: pd.DataFrame, simplified: dict, n: int = 6) -> pd.DataFrame:
    """The n best models by validation accuracy at their operating L (chosen on validation over the
    whole grid), with test accuracy and error rates; FCL on the simplified model beside them."""
    best = cmp.sort_values("val_operating", ascending=False).head(n)
    rows = [
        {
            "model": r.model,
            DEPLOYED_L: r.operating_L,
            "validation accuracy (mean over repeats)": round(r.val_operating, 4),
            "test accuracy (mean over repeats)": round(r.acc_operating, 4),
            "false-negative rate": round(r.fnr_operating, 4),
            "false-positive rate": round(r.fpr_operating, 4),
        }
        for r in best.itertuples()
    ]
    rows.append(
        {
            "model": "FCL simplified model",
            DEPLOYED_L: "-",
            "validation accuracy (mean over repeats)": "",
            "test accuracy (mean over repeats)": round(simplified["accuracy"], 4),
            "false-negative rate": round(simplified["false_negative_rate"], 4),
            "false-positive rate": round(simplified["false_positive_rate"], 4),
        }
    )
    rows.append(
        {
            "model": "FCL simplified model (paper)",
            DEPLOYED_L: "-",
            "validation accuracy (mean over repeats)": "",
            "test accuracy (mean over repeats)": paper.SIMPLIFIED_FCL_ACCURACY,
            "false-negative rate": "",
            "false-positive rate": "",
        }
    )
    return pd.DataFrame(rows).set_index("model")


def plot_safety(cmp: pd.DataFrame, simplified: dict, path) -> None:
    """Test accuracy against false-negative rate at each model's operating L, and FCL on the simplified model."""
    fig, ax = plt.subplots(figsize=(6, 4))
    for r in cmp.itertuples():
        table = FAMILIES[r.family].table
        ax.scatter(
            r.fnr_operating,
            r.acc_operating,
            color=COLOURS[r.architecture]
            if table == "mlp"
            else "tab:green"
            if table == "nets"
            else "tab:orange",
        )
        ax.annotate(
            r.model, (r.fnr_operating, r.acc_operating), fontsize=7, xytext=(3, 2), textcoords="offset points"
        )
    ax.scatter(simplified["false_negative_rate"], simplified["accuracy"], marker="s", color="tab:gray")
    ax.annotate(
        "FCL simplified",
        (simplified["false_negative_rate"], simplified["accuracy"]),
        fontsize=7,
        xytext=(3, 2),
        textcoords="offset points",
    )
    ax.set_xlabel("false-negative rate (collision predicted free)")
    ax.set_ylabel("test accuracy")
    ax.set_title("accuracy vs false negatives at each model's L chosen on validation")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def section(study: Study) -> Render:
    """From the comparison and the manifest's simplified-model scores: table safety (best models' test
    error rates), figure safety (accuracy against false-negative rate) and their section."""
    sim = study.manifest["simplified_vs_precise"]["dataset"]
    md = study.table(
        safety_table(study.cmp, sim),
        "safety",
        "Best models chosen on validation, with their test false-negative rates",
    )
    plot_safety(study.cmp, sim, study.figure("safety"))
    return lambda prefix: prose("safety", table=md, prefix=prefix)

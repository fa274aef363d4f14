"""Accuracy with and without positional encoding: the MLPs (paper Table 2), the NeRF-like networks
(Table 3) and the classical classifiers (Table 4), each with its accuracy-vs-L figure."""

from __future__ import annotations

import matplotlib.pyplot as plt
import pandas as pd

from pipeline.learning import paper_results as paper
from pipeline.learning.families import FAMILIES
from pipeline.report.common import BEST_ENCODED_L, COLOURS, Render, Study
from pipeline.report.prose import prose
from pipeline.studies import statistics


def significance_sentence(cmp: pd.DataFrame, alpha: float) -> str:
    """How many of the table's models (`cmp`, through statistics.corrected) the encoding changes
    significantly at their best encoded L, after Holm's correction within the table, and before it
    (templates/significance.md)."""
    untestable = int(cmp.p_value.isna().sum())
    values = {
        "gain": int((cmp.significant_holm & (cmp.gain_points > 0)).sum()),
        "loss": cmp.model[cmp.significant_holm & (cmp.gain_points < 0)].tolist(),
        "models": len(cmp),
        "tested": len(cmp) - untestable,
        "untestable": untestable,
        "raw_up": int((cmp.significant & (cmp.gain_points > 0)).sum()),
        "raw_down": int((cmp.significant & (cmp.gain_points < 0)).sum()),
        "alpha": alpha,
    }
    return " ".join(line for line in prose("significance", **values) if line)


def _interval(low: float, high: float) -> str:
    return "n/a" if pd.isna(low) else f"[{low:+.2f}, {high:+.2f}]"


def comparison_table(sel: pd.DataFrame, paper_rows: dict) -> pd.DataFrame:
    """Paper Table 2/4 layout: one column per model of `sel` (through statistics.corrected); our rows
    (means over the repeats, at the best encoded L chosen on validation, then the paper's way of choosing
    on test), then the paper's for the same architecture (by its base name, or by family for the
    classical ones). Gains are in accuracy points."""
    cols = {}
    for r in sel.itertuples():
        ref = paper_rows.get(statistics.base_name(r)) or (
            paper_rows.get(r.family) if FAMILIES[r.family].table == "other" else None
        )
        cols[r.model] = {
            "repeats": r.repeats,
            "without pos. enc. (mean test accuracy)": round(r.acc_L0, 4),
            "with pos. enc. (mean test accuracy, best encoded L)": round(r.acc_chosen, 4),
            "gain [points]": round(r.gain_points, 2),
            "gain 95% CI [points] (paired t)": _interval(r.ci_low_points, r.ci_high_points),
            BEST_ENCODED_L: r.chosen_L,
            "p (paired t, best encoded L vs L=0)": r.p_text.removesuffix(" *"),
            "p (Holm, within this table)": ""
            if pd.isna(r.p_holm)
            else f"{r.p_holm:.2g}" + (" *" if r.significant_holm else ""),
            "with pos. enc. (best test mean, the paper's way)": round(r.acc_test_best, 4),
            "gain [points] (the paper's way)": round(r.gain_test_best_points, 2),
            "best L (best test mean)": r.test_best_L,
            "FNR without": round(r.fnr_without, 4),
            "FNR with": round(r.fnr_with, 4),
            "without (paper)": ref[0] if ref else "",
            "with (paper)": ref[1] if ref else "",
            "gain [points] (paper)": round(100 * (ref[1] - ref[0]), 2) if ref else "",
            "best L (paper)": ref[3] if ref else "",
        }
    return pd.DataFrame(cols)


def _variant(record) -> tuple[int, str, str]:
    """(order in its panel, colour key, legend label) of one model's curve."""
    if record.frequencies == "learned":
        return 2, "learned", "learned frequencies"
    if FAMILIES[record.family].encodes:
        return 0, "paper", "fixed frequencies 2^k pi"
    return (
        (1, "paper", "paper's architecture")
        if record.architecture == "paper"
        else (0, "searched", "searched")
    )


def plot_accuracy(summary: pd.DataFrame, cmp: pd.DataFrame, models: list[str], path, title: str) -> None:
    """Mean test accuracy +/- std versus L, one panel per searched architecture with its variants beside it
    (the paper's architecture of the same name, learned frequencies); dashed: each curve's L = 0 level;
    star: the L chosen on validation."""
    records = cmp.set_index("model", drop=False).loc[models]
    panels = {}
    for r in sorted(records.itertuples(), key=lambda r: (statistics.model_order(r)[:2], _variant(r)[0])):
        panels.setdefault(statistics.base_name(r), []).append(r)
    cols = min(3, len(panels))
    rows = -(-len(panels) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.2 * rows), squeeze=False)
    for ax, (panel, variants) in zip(axes.flat, panels.items()):
        for r in variants:
            s = summary[summary.model == r.model].sort_values("L")
            _, key, label = _variant(r)
            colour = COLOURS[key]
            ax.errorbar(
                s.L,
                s.accuracy_mean,
                yerr=s.accuracy_std.fillna(0),
                fmt="o-",
                ms=3,
                capsize=2,
                color=colour,
                label=label,
            )
            ax.axhline(s[s.L == 0].accuracy_mean.iloc[0], color=colour, lw=0.8, ls="--")
            at = s[s.L == r.chosen_L]
            ax.plot(at.L, at.accuracy_mean, "*", ms=12, color=colour, markeredgecolor="black")
        ax.set_title(panel)
        ax.set_xlabel("L")
        ax.set_ylabel("test accuracy")
        ax.grid(alpha=0.3)
        # every panel names its own curves (a panel may hold a variant the first one lacks)
        ax.plot([], [], "*", ms=10, color="gray", markeredgecolor="black", label="L chosen on validation")
        ax.plot([], [], "--", color="gray", label="L = 0 level")
        ax.legend(fontsize=7)
    for ax in list(axes.flat)[len(panels) :]:
        ax.axis("off")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _section(
    study: Study,
    table: str,
    name: str,
    title: str,
    question: str,
    paper_rows: dict,
    caption: str,
    figure: str,
    alt: str,
    figure_title: str,
    rows=None,
    networks: dict | None = None,
) -> Render:
    """One comparison section (templates/comparison.md): the table of `rows` (default: the table's
    models), the figure of every model of the table; `networks`, the Table 3 networks trained and left
    out."""
    cmp = study.cmp
    in_table = statistics.in_table(cmp, table)
    # Holm's family: the table
    shown = statistics.corrected(cmp[in_table if rows is None else rows], study.alpha)
    md = study.table(comparison_table(shown, paper_rows), name, caption)
    models = cmp[in_table].model.tolist()
    if models:
        plot_accuracy(study.summary, cmp, models, study.figure(figure), figure_title)
    values = {
        "title": title,
        "question": question,
        "networks": networks,
        "sentence": significance_sentence(shown, study.alpha),
        "table": md,
        "figure": figure if models else None,
        "alt": alt,
    }
    return lambda prefix: prose("comparison", **values, prefix=prefix)


def mlp(study: Study) -> Render:
    """From train's runs: table comparison-mlp (paper Table 2), figure accuracy-mlp and their section."""
    return _section(
        study,
        "mlp",
        "comparison-mlp",
        "MLPs with and without positional encoding (paper Table 2)",
        "Does the encoding raise the searched MLPs' and the paper's MLP's test accuracy?",
        paper.COMPARISON_MLP,
        "Mean test accuracy without and with positional encoding, MLPs",
        "accuracy-mlp",
        "MLP accuracy vs L",
        "MLP architectures: mean test accuracy vs L",
    )


NETWORKS = {  # the paper's Table 3 networks, as the report names them
    "NeRF": "8 x 256, ReLU, the input concatenated to the 6th layer's input",
    "NeRF_MLP": "9 x 256 + 128, linear 8th layer, sigmoid 10th",
    "NeRF_MLP+BN": "NeRF_MLP with batch norm before each ReLU",
}


def nets(study: Study) -> Render:
    """From train's runs: table comparison-nets (the paper's Table 3 networks, fixed frequencies), figure
    accuracy-nets (with the learned-frequency variants) and their section."""
    cmp = study.cmp
    # the paper's Table 3 networks
    fixed = statistics.in_table(cmp, "nets") & (cmp.frequencies == "fixed") & cmp.search_L.isna()
    trained = [m for m in NETWORKS if m in set(cmp.model[fixed])]
    left_out = [m for m in NETWORKS if m not in trained]
    return _section(
        study,
        "nets",
        "comparison-nets",
        "NeRF-like networks with and without positional encoding (paper Table 3)",
        "Does the encoding raise the NeRF-like networks' test accuracy?",
        paper.COMPARISON_NETS,
        "Mean test accuracy without and with positional encoding, NeRF-like networks",
        "accuracy-nets",
        "Network accuracy vs L",
        "PyTorch networks: mean test accuracy vs L, fixed and learned frequencies",
        rows=fixed,
        networks={"trained": [(m, NETWORKS[m]) for m in trained], "left_out": left_out},
    )


def other(study: Study) -> Render:
    """From train's runs: table comparison-other (paper Table 4, classical classifiers), figure
    accuracy-other and their section."""
    return _section(
        study,
        "other",
        "comparison-other",
        "Classical classifiers with and without positional encoding (paper Table 4)",
        "Does the encoding raise the classical classifiers' test accuracy, as the paper found for all but the forest?",
        paper.COMPARISON_OTHER,
        "Mean test accuracy without and with positional encoding, classical classifiers",
        "accuracy-other",
        "Classical accuracy vs L",
        "Classical classifiers: mean test accuracy vs L",
    )

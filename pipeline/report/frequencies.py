"""Learned encoding frequencies against the paper's fixed 2^k pi (beyond the paper: its future work)."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from pipeline.learning.encoding import frequencies
from pipeline.learning.names import model_name, run_key
from pipeline.report.common import Render, Study
from pipeline.studies import statistics


def frequency_table(cmp: pd.DataFrame, runs: pd.DataFrame, alpha: float) -> pd.DataFrame:
    """Per network trained with both fixed and learned frequencies: each at its L chosen on validation,
    the gain of learned over fixed and Welch's t-test of their test repeats there."""
    by_model = cmp.set_index("model")
    cols = {}
    for r in cmp[cmp.frequencies == "learned"].itertuples():
        learned, fixed = (
            r.model,
            model_name(r.family, statistics.search_L(r.search_L), r.architecture, "fixed"),
        )
        if fixed not in by_model.index:
            continue
        f, g = by_model.loc[fixed], by_model.loc[learned]
        p, p_text = statistics.welch(
            runs[(runs.model == learned) & (runs.L == g.chosen_L)].test_accuracy,
            runs[(runs.model == fixed) & (runs.L == f.chosen_L)].test_accuracy,
        )
        cols[fixed] = {
            "L = 0 (no frequencies)": round(f.acc_L0, 4),
            "fixed 2^k pi: accuracy": round(f.acc_chosen, 4),
            "fixed: best L (validation)": f.chosen_L,
            "learned: accuracy": round(g.acc_chosen, 4),
            "learned: best L (validation)": g.chosen_L,
            "gain of learned over fixed [%]": round(100 * (g.acc_chosen - f.acc_chosen) / f.acc_chosen, 3),
            "p-value (Welch, learned vs fixed)": p_text + (" *" if p < alpha else ""),
            "FNR fixed": round(f.fnr_with, 4),
            "FNR learned": round(g.fnr_with, 4),
        }
    return pd.DataFrame(cols)


def frequency_sentence(table: pd.DataFrame, alpha: float) -> str:
    """The learned-frequency result in words, a negative one included."""
    if table.empty:
        return "No network was trained with both fixed and learned frequencies."
    parts = []
    for model, c in table.items():
        gain, p_text = c["gain of learned over fixed [%]"], c["p-value (Welch, learned vs fixed)"]
        verdict = (
            ("significantly better" if gain > 0 else "significantly worse")
            if p_text.endswith("*")
            else "not significantly different from"
        )
        parts.append(
            f"{model}: learned frequencies are {verdict}{'' if verdict.endswith('from') else ' than'} fixed ({gain:+.2f} %, p = {p_text.rstrip(' *')})"
        )
    helped = sum(
        c["p-value (Welch, learned vs fixed)"].endswith("*") and c["gain of learned over fixed [%]"] > 0
        for _, c in table.items()
    )
    head = "Learned frequencies help" if helped else "Learned frequencies do not help here"
    return f"{head} (Welch p < {alpha}, each at its L chosen on validation): " + "; ".join(parts) + "."


def plot_frequencies(cmp: pd.DataFrame, runs: pd.DataFrame, curves: dict, joints: list[str], path) -> None:
    """Learned frequency over its initial value 2^k pi, per band k and joint (absolute: a sign flip only
    flips the sine), one panel per learned network at its L chosen on validation, all repeats; 1 = unmoved."""
    learned = cmp[cmp.frequencies == "learned"]
    fig, axes = plt.subplots(
        1, max(1, len(learned)), figsize=(4.6 * max(1, len(learned)), 4.0), squeeze=False
    )
    for ax, r in zip(axes.flat, learned.itertuples()):
        of = runs[(runs.model == r.model) & (runs.L == r.chosen_L)]
        for i, run in enumerate(of.itertuples()):
            f = np.abs(np.asarray(curves[run_key(run.model, run.L, run.repeat)]["frequencies"]))  # (L, dof)
            ratio = f / frequencies(f.shape[0])[:, None]
            for j in range(f.shape[1]):  # joints side by side within their band
                ax.scatter(
                    np.arange(f.shape[0]) + 0.1 * (j - (f.shape[1] - 1) / 2),
                    ratio[:, j],
                    s=14,
                    color=plt.cm.tab10(j),
                    label=joints[j] if i == 0 else None,
                )
        ax.axhline(1.0, color="black", ls="--", lw=0.8, label="unmoved (2^k pi)")
        ax.set_xticks(range(r.chosen_L))
        ax.set_xlabel("band k (initial frequency 2^k pi)")
        ax.set_ylabel("|learned| / initial frequency")
        ax.set_title(f"{r.model}, L = {r.chosen_L}", fontsize=10)
        ax.grid(alpha=0.3, which="both")
    axes.flat[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def section(study: Study) -> Render:
    """From train's runs and curves: table frequencies (learned against fixed frequencies), figure
    frequencies (learned over initial values, when any network learned them) and their section."""
    table = frequency_table(study.cmp, study.runs, study.alpha)
    md = study.table(table, "frequencies", "Fixed against learned encoding frequencies")
    if not table.empty:
        plot_frequencies(
            study.cmp, study.runs, study.curves, study.manifest["joints"], study.figure("frequencies")
        )
    sentence = frequency_sentence(table, study.alpha)

    def render(prefix: str) -> list[str]:
        lines = [
            "",
            "## Learned encoding frequencies (beyond the paper: its future work)",
            "",
            "The encoding's frequencies f[k, j] (band k, joint j) become parameters trained with the network, initialised at the paper's 2^k pi; the width stays dof (1 + 2L). "
            "PT-MLP3 is the paper's MLP3 (3 x 51, ReLU) in PyTorch. At L = 0 there are no frequencies, so fixed and learned are the same network.",
            "",
            sentence,
            "",
            md,
        ]
        return lines + (
            ["", f"![learned against initial frequencies]({prefix}frequencies.png)"]
            if not table.empty
            else []
        )

    return render

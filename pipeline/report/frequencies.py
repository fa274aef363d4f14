"""Learned encoding frequencies against the paper's fixed 2^k pi (beyond the paper: its future work)."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from pipeline.learning.encoding import frequencies
from pipeline.learning.names import model_name, run_key
from pipeline.report.common import BEST_ENCODED_L, Render, Study
from pipeline.report.prose import prose
from pipeline.studies import statistics


def _learned_vs_fixed(runs: pd.DataFrame, learned: str, fixed: str, L_learned: int, L_fixed: int):
    """(gain of learned over fixed in points, paired 95 % CI, paired p) of their test repeats at the given
    L values, repeat i with repeat i (the same seed and training rows)."""
    a, b = (
        runs[(runs.model == m) & (runs.L == L)].set_index("repeat").test_accuracy
        for m, L in ((learned, L_learned), (fixed, L_fixed))
    )
    p, low, high, _ = statistics.paired(a, b)
    return 100 * (a.mean() - b.mean()), (100 * low, 100 * high), p


def frequency_table(cmp: pd.DataFrame, runs: pd.DataFrame, alpha: float) -> pd.DataFrame:
    """Per network trained with both fixed and learned frequencies: learned against fixed at the same L
    (the fixed network's best encoded L) and each at its own best encoded L (chosen on validation), as
    the gain in points with its 95 % paired interval and the paired t-test's p, Holm-corrected over every test of
    the table."""
    by_model = cmp.set_index("model")
    tests = []
    for r in cmp[cmp.frequencies == "learned"].itertuples():
        learned = r.model
        fixed = model_name(r.family, statistics.search_L(r.search_L), r.architecture, "fixed")
        if fixed not in by_model.index:
            continue
        f, g = by_model.loc[fixed], by_model.loc[learned]
        same = _learned_vs_fixed(runs, learned, fixed, f.chosen_L, f.chosen_L)
        own = _learned_vs_fixed(runs, learned, fixed, g.chosen_L, f.chosen_L)
        tests.append((fixed, f, g, same, own))
    p_holm = statistics.holm([t[k][2] for t in tests for k in (3, 4)]).reshape(-1, 2) if tests else []
    cols = {}
    for (fixed, f, g, same, own), adjusted in zip(tests, p_holm):
        column = {
            "L = 0 (no frequencies)": round(f.acc_L0, 4),
            "fixed 2^k pi: mean test accuracy": round(f.acc_chosen, 4),
            f"fixed: {BEST_ENCODED_L}": f.chosen_L,
            "learned: mean test accuracy": round(g.acc_chosen, 4),
            f"learned: {BEST_ENCODED_L}": g.chosen_L,
        }
        for label, (gain, (low, high), p), q in (
            ("same L", same, adjusted[0]),
            ("each at its own L", own, adjusted[1]),
        ):
            column |= {
                f"{label}: learned - fixed [points]": round(gain, 2),
                f"{label}: 95% CI [points]": "n/a" if np.isnan(low) else f"[{low:+.2f}, {high:+.2f}]",
                f"{label}: p (paired t)": "n/a" if np.isnan(p) else f"{p:.2g}",
                f"{label}: p (Holm)": "n/a" if np.isnan(q) else f"{q:.2g}" + (" *" if q < alpha else ""),
            }
        column |= {"FNR fixed": round(f.fnr_with, 4), "FNR learned": round(g.fnr_with, 4)}
        cols[fixed] = column
    return pd.DataFrame(cols)


def frequency_sentence(table: pd.DataFrame, alpha: float) -> str:
    """The learned-frequency result in words, a negative one included (Holm-corrected;
    templates/frequencies_sentence.md)."""
    models = [
        {
            "name": model,
            "arms": [
                {
                    "same_L": label == "same L",
                    "gain": c[f"{label}: learned - fixed [points]"],
                    "significant": c[f"{label}: p (Holm)"].endswith("*"),
                    "ci": c[f"{label}: 95% CI [points]"],
                    "p": c[f"{label}: p (Holm)"].rstrip(" *"),
                }
                for label in ("same L", "each at its own L")
            ],
        }
        for model, c in table.items()
    ]
    helped = any(a["significant"] and a["gain"] > 0 for m in models for a in m["arms"])
    return " ".join(
        line for line in prose("frequencies_sentence", models=models, helped=helped, alpha=alpha) if line
    )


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

    values = {"sentence": sentence, "table": md, "figure": not table.empty}
    return lambda prefix: prose("frequencies", **values, prefix=prefix)

"""Tables and figures of the study from the pipeline's own runs, with the paper's rows beside ours."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from scipy import stats

from pipeline import paper_results as paper


def summarise(runs: pd.DataFrame) -> pd.DataFrame:
    """Mean and std over repeats per (model, L)."""
    g = runs.groupby(["model", "family", "search_L", "L"], sort=True)
    out = g.agg(
        accuracy_mean=("test_accuracy", "mean"),
        accuracy_std=("test_accuracy", "std"),
        fnr_mean=("false_negative_rate", "mean"),
        fpr_mean=("false_positive_rate", "mean"),
        train_accuracy_mean=("train_accuracy", "mean"),
        fit_seconds_mean=("fit_seconds", "mean"),
        predict_us_per_sample=("predict_us_per_sample", "mean"),
        repeats=("repeat", "count"),
    )
    return out.reset_index()


def compare(runs: pd.DataFrame, alpha: float) -> pd.DataFrame:
    """Per model: mean accuracy at L = 0, the best mean at L > 0 and its L, improvement %, and Welch's
    t-test of the best L's repeats against L = 0's (two-sided)."""
    summary = summarise(runs)
    rows = []
    for model, s in summary.groupby("model", sort=False):
        base = s[s.L == 0].iloc[0]
        enc = s[s.L > 0]
        best = enc.loc[enc.accuracy_mean.idxmax()] if len(enc) else base
        a = runs[(runs.model == model) & (runs.L == best.L)].test_accuracy
        b = runs[(runs.model == model) & (runs.L == 0)].test_accuracy
        if len(a) < 2 or len(b) < 2:
            p, p_text = float("nan"), "n/a (1 repeat)"
        elif a.std() == 0 and b.std() == 0:  # a seed-independent model (LDA, GNB, KNN, SVM, GB without early stopping)
            p, p_text = float("nan"), "n/a (repeats identical)"
        else:
            p = stats.ttest_ind(a, b, equal_var=False).pvalue
            p_text = f"{p:.2g}"
        rows.append({
            "model": model,
            "family": base.family,
            "search_L": int(base.search_L),
            "acc_L0": base.accuracy_mean,
            "acc_best": best.accuracy_mean,
            "improvement_pct": 100 * (best.accuracy_mean - base.accuracy_mean) / base.accuracy_mean,
            "best_L": int(best.L),
            "p_value": p,
            "p_text": p_text,
            "significant": bool(p < alpha) if np.isfinite(p) else False,
            "fnr_without": base.fnr_mean,
            "fnr_with": best.fnr_mean,
            "fpr_with": best.fpr_mean,
            "repeats": int(best.repeats),
        })
    out = pd.DataFrame(rows)
    order = {m: i for i, m in enumerate(sorted(out.model, key=lambda m: (m.rstrip("0123456789"), int(m[len(m.rstrip("0123456789")):] or 0))))}
    return out.sort_values("model", key=lambda c: c.map(order)).reset_index(drop=True)


def architecture_table(incumbents: list[dict]) -> pd.DataFrame:
    """Paper Table 1 layout: one column per MLP, rows L, N1..N3, f_a; then the paper's rows."""
    cols = {}
    for inc in sorted((i for i in incumbents if i["family"] == "mlp"), key=lambda i: i["L"]):
        c = inc["config"]
        depth, nodes = int(c["classifier:hidden_layer_depth"]), int(c["classifier:num_nodes_per_layer"])
        name = f"MLP{inc['L']}"
        ref = paper.ARCHITECTURES.get(name)
        cols[name] = {
            "L": inc["L"],
            **{f"N{k}": (nodes if k <= depth else "-") for k in (1, 2, 3)},
            "f_a": c["classifier:activation"],
            "validation accuracy": round(inc["val_accuracy"], 4) if inc["val_accuracy"] is not None else None,
            **{f"N{k} (paper)": (ref["N"] if ref else "") for k in (1, 2, 3)},
            "f_a (paper)": ref["activation"] if ref else "",
        }
    return pd.DataFrame(cols)


def comparison_table(cmp: pd.DataFrame, families: tuple[str, ...] | None, paper_rows: dict) -> pd.DataFrame:
    """Paper Table 2/4 layout: one column per model; our rows, then the paper's for the same column."""
    sel = cmp[cmp.family.isin(families)] if families else cmp
    cols = {}
    for r in sel.itertuples():
        ref = paper_rows.get(r.model) or (paper_rows.get(r.family) if r.family != "mlp" else None)
        cols[r.model] = {
            "without pos. enc.": round(r.acc_L0, 4),
            "with pos. enc.": round(r.acc_best, 4),
            "improvement [%]": round(r.improvement_pct, 3),
            "best L": r.best_L,
            "p-value (Welch, best L vs L=0)": r.p_text,
            "FNR without": round(r.fnr_without, 4),
            "FNR with": round(r.fnr_with, 4),
            "without (paper)": ref[0] if ref else "",
            "with (paper)": ref[1] if ref else "",
            "improvement [%] (paper)": ref[2] if ref else "",
            "best L (paper)": ref[3] if ref else "",
        }
    return pd.DataFrame(cols)


def plot_accuracy(summary: pd.DataFrame, models: list[str], path: Path, title: str) -> None:
    """Mean accuracy +/- std versus L, one panel per model, with the L = 0 (red) and best-L (green) lines."""
    n = len(models)
    cols = min(3, n)
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.2 * rows), squeeze=False)
    for ax, model in zip(axes.flat, models):
        s = summary[summary.model == model].sort_values("L")
        ax.errorbar(s.L, s.accuracy_mean, yerr=s.accuracy_std.fillna(0), fmt="o-", ms=3, capsize=2, color="tab:blue")
        base = s[s.L == 0].accuracy_mean.iloc[0]
        best = s[s.L > 0].accuracy_mean.max() if (s.L > 0).any() else base
        ax.axhline(base, color="tab:red", lw=1, label="L = 0")
        ax.axhline(best, color="tab:green", lw=1, ls="--", label="best L > 0")
        ax.set_title(model)
        ax.set_xlabel("L")
        ax.set_ylabel("test accuracy")
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    axes.flat[0].legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_safety(cmp: pd.DataFrame, simplified: dict, path: Path) -> None:
    """Accuracy against false-negative rate at each model's best L, and FCL on the simplified model."""
    fig, ax = plt.subplots(figsize=(6, 4))
    for r in cmp.itertuples():
        ax.scatter(r.fnr_with, r.acc_best, color="tab:blue" if r.family == "mlp" else "tab:orange")
        ax.annotate(r.model, (r.fnr_with, r.acc_best), fontsize=7, xytext=(3, 2), textcoords="offset points")
    ax.scatter(simplified["false_negative_rate"], simplified["accuracy"], marker="s", color="tab:gray")
    ax.annotate("FCL simplified", (simplified["false_negative_rate"], simplified["accuracy"]), fontsize=7, xytext=(3, 2), textcoords="offset points")
    ax.set_xlabel("false-negative rate (collision predicted free)")
    ax.set_ylabel("test accuracy")
    ax.set_title("accuracy vs false negatives at each model's best L")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_table(df: pd.DataFrame, folder: Path, name: str, caption: str) -> str:
    """CSV and LaTeX files; returns the Markdown form for report.md."""
    df.to_csv(folder / f"{name}.csv")
    (folder / f"{name}.tex").write_text(df.to_latex(caption=caption, label=f"tab:{name}"))
    return df.to_markdown()


"""Training-set size (paper: Dataset and training, Fig. acc_vs_datano), and whether Table 2 and this
study give one answer."""

from __future__ import annotations

import json

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from pipeline.learning import paper_results as paper
from pipeline.report.common import BEST_ENCODED_L, Render, Study
from pipeline.report.prose import prose
from pipeline.studies import statistics


def _lines(name: str, **values) -> list[str]:
    """The non-empty lines of template `name`: one sentence each."""
    return [line for line in prose(name, **values) if line]


def sample_size_sentences(summary: pd.DataFrame, fit: dict) -> list[str]:
    """The train-test gap at the largest size against the paper's, whether the encoding's gain grows or
    shrinks with data, and the extrapolation to the paper's dataset size (templates/samplesize_facts.md)."""
    L0, Lb = 0, fit["best_L"]
    s = {L: g.set_index("n_train") for L, g in summary.groupby("L")}
    n_max, n_min = summary.n_train.max(), summary.n_train.min()
    trend = None
    if Lb in s and Lb != L0:
        small, large = (100 * (s[Lb].test_mean[n] - s[L0].test_mean[n]) for n in (n_min, n_max))
        trend = {"L": Lb, "model": fit["reference_model"], "small": small, "large": large}
    fits = []
    for L, f in fit["fits"].items():
        measured = fit["target"] in s[int(L)].index  # measured: the report gives it, not an extrapolation
        m = s[int(L)].loc[fit["target"]] if measured else None
        fits.append(
            {"L": L, "law": f, "measured": measured}
            | ({"mean": m.test_mean, "std": m.test_std} if measured else {})
        )
    return _lines(
        "samplesize_facts",
        n_max=n_max,
        n_min=n_min,
        gaps=[f"{100 * s[L].gap_mean[n_max]:.2f} points at L = {L}" for L in s],
        paper_gaps=[f"{v} points at {n:,}" for n, v in paper.SAMPLE_SIZE_GAP_PCT.items()],
        trend=trend,
        fits=fits,
        target=fit["target"],
    )


def consistency_sentence(
    runs: pd.DataFrame, cmp: pd.DataFrame, ss_runs: pd.DataFrame, ss_fit: dict, train_rows: int
) -> str:
    """Table 2's gain for the sample-size study's architecture beside that study's at the size nearest
    the tables' training rows (the same model, engine and stopping rule, on different rows). They are
    consistent when the 95 % interval of the difference of the two gains holds 0 (not "agree": a wide
    interval holds 0 too, so the sentence gives it), and disagree when it does not
    (templates/samplesize_consistency.md)."""
    ref = cmp.set_index("model").loc[ss_fit["reference_model"]]
    n = min(ss_runs.n_train.unique(), key=lambda v: abs(v - train_rows))
    Lb = ss_fit["best_L"]
    if Lb == 0 or Lb not in set(ss_runs.L):
        return " ".join(_lines("samplesize_consistency", at_zero=True, model=ss_fit["reference_model"]))
    mine = runs[runs.model == ref.name]
    a, b = (mine[mine.L == L].set_index("repeat").test_accuracy for L in (ref.chosen_L, 0))
    at_n = ss_runs[ss_runs.n_train == n]
    c, d = (at_n[at_n.L == L].test_accuracy.to_numpy() for L in (Lb, 0))
    # the table's gain is a mean of paired differences (one sample); the study's trials are independent samples
    diff, low, high = (100 * v for v in statistics.contrast_interval([(a - b).to_numpy(), d], [c]))
    values = {
        "at_zero": False,
        "model": ss_fit["reference_model"],
        "table_gain": 100 * (a.mean() - b.mean()),
        "study_gain": 100 * (c.mean() - d.mean()),
        "chosen_L": ref.chosen_L,
        "train_rows": train_rows,
        "repeats": len(a),
        "p": ref.p_text.removesuffix(" *"),
        "Lb": Lb,
        "n": n,
        "trials": len(c),
        "diff": diff,
        "low": None if np.isnan(low) else low,
        "high": high,
    }
    return " ".join(_lines("samplesize_consistency", **values))


TABLES_GAIN = "the tables' gain [points] (their rows)"


def _interval(low: float, high: float) -> str:
    return "n/a" if pd.isna(low) else f"[{low:+.2f}, {high:+.2f}]"


def scale_table(scale_runs: pd.DataFrame, cmp: pd.DataFrame, alpha: float) -> pd.DataFrame:
    """The gain at the paper's scale, measured: per scale model (the samplesize stage's scale.csv, rows
    as train's runs), L = 0 against its best encoded L over the paired repeats on the whole pool, Holm
    within this table; beside it, the same model's gain in the tables (`cmp`, at their rows)."""
    at = statistics.corrected(statistics.compare(scale_runs, alpha), alpha)
    tables = cmp.set_index("model")
    cols = {}
    for r in at.itertuples():
        t = tables.loc[r.model]
        cols[r.model] = {
            "training rows": int(scale_runs[scale_runs.model == r.model].n_train_rows.iloc[0]),
            "paired repeats": r.repeats,
            BEST_ENCODED_L: r.chosen_L,
            "without pos. enc. (mean test accuracy)": round(r.acc_L0, 4),
            "with pos. enc. (mean test accuracy)": round(r.acc_chosen, 4),
            "gain [points]": round(r.gain_points, 2),
            "gain 95% CI [points] (paired t)": _interval(r.ci_low_points, r.ci_high_points),
            "p (paired t)": r.p_text.removesuffix(" *"),
            "p (Holm, within this table)": "n/a"
            if pd.isna(r.p_holm)
            else f"{r.p_holm:.2g}" + (" *" if r.significant_holm else ""),
            TABLES_GAIN: round(t.gain_points, 2),
            "the tables' 95% CI [points]": _interval(t.ci_low_points, t.ci_high_points),
        }
    return pd.DataFrame(cols)


def scale_sentence(table: pd.DataFrame) -> str:
    """The measured gain at scale in words: which models it helps or hurts after Holm's correction
    (templates/samplesize_scale.md)."""
    models = [
        {
            "model": model,
            "significant": str(c["p (Holm, within this table)"]).endswith("*"),
            "gain": c["gain [points]"],
            "L": c[BEST_ENCODED_L],
            "ci": c["gain 95% CI [points] (paired t)"],
            "holm": str(c["p (Holm, within this table)"]).removesuffix(" *"),
            "tables": c[TABLES_GAIN],
        }
        for model, c in table.items()
    ]
    return " ".join(_lines("samplesize_scale", rows=int(table.loc["training rows"].max()), models=models))


def plot_sample_size(table, fit: dict, target: int, paper_gap: dict[int, float], path) -> None:
    """Left: train and test accuracy (mean +/- std over trials) against training rows, one colour per L,
    with the test curve's fit extended to `target`. Right: the train-test gap, with the paper's points."""
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.2))
    for (L, g), colour in zip(table.groupby("L"), ("tab:red", "tab:green", "tab:blue")):
        for split, style in (("train", "--"), ("test", "-")):
            left.errorbar(
                g.n_train,
                g[f"{split}_mean"],
                yerr=g[f"{split}_std"],
                fmt=style + "o",
                ms=3,
                color=colour,
                capsize=2,
                label=f"L = {L} {split}",
            )
        f = fit.get(str(L))
        if f:
            n = np.geomspace(g.n_train.min(), target, 100)
            left.plot(
                n,
                f["a"] - f["b"] * n ** -f["c"],
                ":",
                color=colour,
                label=f"L = {L} test fit -> {f['at_target']:.4f} at {target:,}",
            )
        right.errorbar(
            g.n_train,
            100 * g.gap_mean,
            yerr=100 * g.gap_std,
            fmt="-o",
            ms=3,
            color=colour,
            capsize=2,
            label=f"L = {L} (ours)",
        )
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


def section(study: Study) -> Render:
    """From the samplesize stage's summary.csv and fit.json: table samplesize (train/test accuracy and gap
    per training rows and L), figure samplesize and the section with the gain's trend, the extrapolation
    and its consistency with Table 2."""
    ctx = study.ctx
    summary = pd.read_csv(ctx.input("samplesize", "summary"))
    ss_runs = pd.read_csv(ctx.input("samplesize", "runs"))
    fit = json.loads(ctx.input("samplesize", "fit").read_text())
    plot_sample_size(
        summary, fit["fits"], fit["target"], paper.SAMPLE_SIZE_GAP_PCT, study.figure("samplesize")
    )
    wide = summary.assign(gap_points=100 * summary.gap_mean).pivot(
        index="n_train", columns="L", values=["train_mean", "test_mean", "gap_points"]
    )
    wide.columns = [
        f"{v.removesuffix('_mean').replace('_points', ' [points]')} (L = {L})" for v, L in wide.columns
    ]
    md = study.table(wide.round(4), "samplesize", "Train and test accuracy against training rows")
    sentences = sample_size_sentences(summary, fit)
    one_answer = consistency_sentence(study.runs, study.cmp, ss_runs, fit, study.train_rows())
    scale_runs = pd.read_csv(ctx.input("samplesize", "scale"))
    scale = scale_table(scale_runs, study.cmp, study.alpha) if len(scale_runs) else None
    scale_md = (
        None if scale is None else study.table(scale, "scale", "The gain at the paper's scale, measured")
    )
    values = {
        "architecture": fit["reference_model"].removesuffix(" (paper)"),
        "net": fit["net"],
        "pool_rows": fit["pool"]["rows"],
        "pool_draws": fit["pool"]["draws"],
        "trials": ctx.params.samplesize.trials,
        "median_epochs": summary.epochs.median(),
        "largest": summary.n_train.max(),
        "sentences": sentences,
        "one_answer": one_answer,
        "table": md,
        "alpha": study.alpha,
        "scale_sentence": None if scale is None else scale_sentence(scale),
        "scale_table": scale_md,
    }
    return lambda prefix: prose("samplesize", **values, prefix=prefix)

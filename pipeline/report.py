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
from pipeline import selection
from pipeline.families import FAMILIES
from pipeline.train import LEARNED_SUFFIX, PAPER_SUFFIX, Task, base_model


def summarise(runs: pd.DataFrame) -> pd.DataFrame:
    """Mean and std over repeats per (model, L), on the validation and the test split."""
    g = runs.groupby(["model", "family", "architecture", "frequencies", "search_L", "L"], sort=True, dropna=False)  # search_L: NaN for fixed networks
    out = g.agg(
        val_accuracy_mean=("validation_accuracy", "mean"),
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


def welch(a: np.ndarray, b: np.ndarray) -> tuple[float, str]:
    """Two-sided Welch t-test of a against b: (p, text), p NaN with the reason where it is undefined."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    if len(a) < 2 or len(b) < 2:
        return float("nan"), "n/a (1 repeat)"
    # Equal repeats have no spread. Their float variance is round-off (~1e-33, from the mean of equal
    # values), which would make any difference in means look infinitely significant.
    sa, sb = (0.0 if np.ptp(x) == 0 else float(x.std(ddof=1)) for x in (a, b))
    if sa == 0 and sb == 0:
        return float("nan"), "n/a (repeats identical)"
    p = float(stats.ttest_ind_from_stats(a.mean(), sa, len(a), b.mean(), sb, len(b), equal_var=False).pvalue)
    return p, f"{p:.2g}"


def _model_order(name: str) -> tuple:
    """MLP0, MLP0 (paper), MLP1, ..., then GB3, KNN3, ...: family prefix, search L, ours before the paper's,
    fixed frequencies before learned."""
    base = base_model(name)
    prefix = base.rstrip("0123456789")
    return (prefix, int(base[len(prefix):] or 0), name.endswith(PAPER_SUFFIX), name.endswith(LEARNED_SUFFIX))


def compare(runs: pd.DataFrame, alpha: float) -> pd.DataFrame:
    """Per model: mean test accuracy at L = 0; the encoded L (L > 0) chosen on validation (selection.select), with its mean
    test accuracy, improvement % and Welch's t-test of its test repeats against L = 0's; the paper's way
    beside it (the L > 0 of best mean test accuracy); and the operating L over the whole grid (L = 0
    included) chosen on validation, with its test accuracy and error rates."""
    summary = summarise(runs)
    picked = selection.select(runs).set_index("model")
    rows = []
    for model, s in summary.groupby("model", sort=False):
        s = s.sort_values("L")  # ties go to the smaller L
        base = s[s.L == 0].iloc[0]
        enc = s[s.L > 0] if (s.L > 0).any() else s
        chosen = s[s.L == picked.loc[model, "chosen_L"]].iloc[0]
        test_best = enc.loc[enc.accuracy_mean.idxmax()]  # the paper's way, shown beside ours, never used
        operating = s[s.L == picked.loc[model, "operating_L"]].iloc[0]
        of = runs[runs.model == model]
        p, p_text = welch(of[of.L == chosen.L].test_accuracy, of[of.L == 0].test_accuracy)
        if p_text == "n/a (repeats identical)" and not FAMILIES[base.family].seeded:
            p_text = "n/a (repeats identical: the model ignores the seed)"
        rows.append({
            "model": model,
            "family": base.family,
            "architecture": base.architecture,
            "frequencies": base.frequencies,
            "search_L": None if pd.isna(base.search_L) else int(base.search_L),
            "acc_L0": base.accuracy_mean,
            "chosen_L": int(chosen.L),
            "val_chosen": chosen.val_accuracy_mean,
            "acc_chosen": chosen.accuracy_mean,
            "improvement_pct": 100 * (chosen.accuracy_mean - base.accuracy_mean) / base.accuracy_mean,
            "p_value": p,
            "p_text": p_text + (" *" if p < alpha else ""),
            "significant": bool(p < alpha),
            "test_best_L": int(test_best.L),
            "acc_test_best": test_best.accuracy_mean,
            "improvement_test_best_pct": 100 * (test_best.accuracy_mean - base.accuracy_mean) / base.accuracy_mean,
            "fnr_without": base.fnr_mean,
            "fnr_with": chosen.fnr_mean,
            "fpr_with": chosen.fpr_mean,
            "operating_L": int(operating.L),
            "val_operating": operating.val_accuracy_mean,
            "acc_operating": operating.accuracy_mean,
            "fnr_operating": operating.fnr_mean,
            "fpr_operating": operating.fpr_mean,
            "repeats": int(chosen.repeats),
        })
    out = pd.DataFrame(rows)
    return out.sort_values("model", key=lambda c: c.map(_model_order)).reset_index(drop=True)


def significance_sentence(cmp: pd.DataFrame, alpha: float) -> str:
    """How many models the encoding improves significantly at their validation-chosen L."""
    gain = cmp[cmp.significant & (cmp.improvement_pct > 0)]
    loss = cmp[cmp.significant & (cmp.improvement_pct < 0)]
    untestable = int(cmp.p_value.isna().sum())
    text = f"At the L chosen on validation, positional encoding raises the test accuracy of {len(gain)} of {len(cmp)} models significantly (Welch p < {alpha}, marked *)"
    text += f" and lowers it significantly for {len(loss)}" + (f": {', '.join(loss.model)}" if len(loss) else "")
    if untestable:
        text += f"; {untestable} cannot be tested (repeats identical: the model does not depend on the seed)"
    return text + "."


def architecture_table(incumbents: list[dict]) -> pd.DataFrame:
    """Paper Table 1 layout: one column per MLP, rows L, N1..N3, f_a; then the paper's rows."""
    cols = {}
    for inc in sorted((i for i in incumbents if FAMILIES[i["family"]].table == "mlp"), key=lambda i: i["L"]):
        c = inc["config"]
        depth, nodes = int(c["classifier:hidden_layer_depth"]), int(c["classifier:num_nodes_per_layer"])
        name = f"MLP{inc['L']}"
        ref = paper.ARCHITECTURES.get(name)
        cols[name] = {
            "L": inc["L"],
            **{f"N{k}": (nodes if k <= depth else "-") for k in (1, 2, 3)},
            "f_a": c["classifier:activation"],
            "search holdout accuracy": round(inc["holdout_accuracy"], 4) if inc["holdout_accuracy"] is not None else None,
            **{f"N{k} (paper)": (ref["N"] if ref else "") for k in (1, 2, 3)},
            "f_a (paper)": ref["activation"] if ref else "",
        }
    return pd.DataFrame(cols)


def in_table(df: pd.DataFrame, table: str) -> pd.Series:
    """Rows (of runs or of compare's table) of the families of one report table: 'mlp' (the paper's
    Tables 1-2), 'nets' (its Table 3, PyTorch networks) or 'other' (its Table 4)."""
    return df.family.map(lambda f: FAMILIES[f].table == table).astype(bool)


def comparison_table(sel: pd.DataFrame, paper_rows: dict) -> pd.DataFrame:
    """Paper Table 2/4 layout: one column per model of `sel`; our rows (L chosen on validation, then the
    paper's way of choosing on test), then the paper's for the same architecture."""
    cols = {}
    for r in sel.itertuples():
        ref = paper_rows.get(r.model.removesuffix(PAPER_SUFFIX)) or (paper_rows.get(r.family) if FAMILIES[r.family].table == "other" else None)
        cols[r.model] = {
            "without pos. enc.": round(r.acc_L0, 4),
            "with pos. enc. (L chosen on validation)": round(r.acc_chosen, 4),
            "improvement [%]": round(r.improvement_pct, 3),
            "best L (validation)": r.chosen_L,
            "p-value (Welch, chosen L vs L=0)": r.p_text,
            "with pos. enc. (best test mean, the paper's way)": round(r.acc_test_best, 4),
            "improvement [%] (the paper's way)": round(r.improvement_test_best_pct, 3),
            "best L (best test mean)": r.test_best_L,
            "FNR without": round(r.fnr_without, 4),
            "FNR with": round(r.fnr_with, 4),
            "without (paper)": ref[0] if ref else "",
            "with (paper)": ref[1] if ref else "",
            "improvement [%] (paper)": ref[2] if ref else "",
            "best L (paper)": ref[3] if ref else "",
        }
    return pd.DataFrame(cols)


def safety_table(cmp: pd.DataFrame, simplified: dict, n: int = 6) -> pd.DataFrame:
    """The n best models by validation accuracy at their operating L (chosen on validation over the
    whole grid), with test accuracy and error rates; FCL on the simplified model beside them."""
    best = cmp.sort_values("val_operating", ascending=False).head(n)
    rows = [{"model": r.model, "L (validation)": r.operating_L, "validation accuracy": round(r.val_operating, 4), "test accuracy": round(r.acc_operating, 4),
             "false-negative rate": round(r.fnr_operating, 4), "false-positive rate": round(r.fpr_operating, 4)} for r in best.itertuples()]
    rows.append({"model": "FCL simplified model", "L (validation)": "-", "validation accuracy": "", "test accuracy": round(simplified["accuracy"], 4),
                 "false-negative rate": round(simplified["false_negative_rate"], 4), "false-positive rate": round(simplified["false_positive_rate"], 4)})
    rows.append({"model": "FCL simplified model (paper)", "L (validation)": "-", "validation accuracy": "", "test accuracy": paper.SIMPLIFIED_FCL_ACCURACY, "false-negative rate": "", "false-positive rate": ""})
    return pd.DataFrame(rows).set_index("model")


def search_table(incumbents: list[dict]) -> pd.DataFrame:
    """One row per search: its backend, the accuracy on its own holdout, trials, time, which budget ended it."""
    return pd.DataFrame([{"search": f"{i['family']} at L = {i['L']}", "backend": i["backend"], "search holdout accuracy": round(i["holdout_accuracy"], 4),
                          "trials": i["n_trials"], "seconds": round(i["seconds"], 1), "ended by": i["ended_by"]} for i in incumbents]).set_index("search")


def frequency_table(cmp: pd.DataFrame, runs: pd.DataFrame, alpha: float) -> pd.DataFrame:
    """Per network trained with both fixed and learned frequencies: each at its L chosen on validation,
    the gain of learned over fixed and Welch's t-test of their test repeats there."""
    by_model = cmp.set_index("model")
    cols = {}
    for learned in cmp[cmp.frequencies == "learned"].model:
        fixed = learned.removesuffix(LEARNED_SUFFIX)
        if fixed not in by_model.index:
            continue
        f, g = by_model.loc[fixed], by_model.loc[learned]
        p, p_text = welch(runs[(runs.model == learned) & (runs.L == g.chosen_L)].test_accuracy, runs[(runs.model == fixed) & (runs.L == f.chosen_L)].test_accuracy)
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
        verdict = ("significantly better" if gain > 0 else "significantly worse") if p_text.endswith("*") else "not significantly different from"
        parts.append(f"{model}: learned frequencies are {verdict}{'' if verdict.endswith('from') else ' than'} fixed ({gain:+.2f} %, p = {p_text.rstrip(' *')})")
    helped = sum(c["p-value (Welch, learned vs fixed)"].endswith("*") and c["gain of learned over fixed [%]"] > 0 for _, c in table.items())
    head = "Learned frequencies help" if helped else "Learned frequencies do not help here"
    return f"{head} (Welch p < {alpha}, each at its L chosen on validation): " + "; ".join(parts) + "."


def plot_frequencies(cmp: pd.DataFrame, runs: pd.DataFrame, curves: dict, joints: list[str], path: Path) -> None:
    """Learned frequency over its initial value 2^k pi, per band k and joint (absolute: a sign flip only
    flips the sine), one panel per learned network at its L chosen on validation, all repeats; 1 = unmoved."""
    learned = cmp[cmp.frequencies == "learned"]
    fig, axes = plt.subplots(1, max(1, len(learned)), figsize=(4.6 * max(1, len(learned)), 4.0), squeeze=False)
    for ax, r in zip(axes.flat, learned.itertuples()):
        of = runs[(runs.model == r.model) & (runs.L == r.chosen_L)]
        for i, run in enumerate(of.itertuples()):
            f = np.abs(np.asarray(curves[Task.key_of(run.model, run.L, run.repeat)]["frequencies"]))  # (L, dof)
            ratio = f / (2.0 ** np.arange(f.shape[0]) * np.pi)[:, None]
            for j in range(f.shape[1]):  # joints side by side within their band
                ax.scatter(np.arange(f.shape[0]) + 0.1 * (j - (f.shape[1] - 1) / 2), ratio[:, j], s=14, color=plt.cm.tab10(j), label=joints[j] if i == 0 else None)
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


COLOURS = {"searched": "tab:blue", "paper": "tab:purple", "learned": "tab:green"}


def _variant(model: str, architecture: str, encodes: bool) -> tuple[str, str]:
    """(colour key, legend label) of one curve."""
    if model.endswith(LEARNED_SUFFIX):
        return "learned", "learned frequencies"
    if encodes:
        return "paper", "fixed frequencies 2^k pi"
    return architecture, "paper's architecture" if architecture == "paper" else "searched"


def plot_accuracy(summary: pd.DataFrame, cmp: pd.DataFrame, models: list[str], path: Path, title: str) -> None:
    """Mean test accuracy +/- std versus L, one panel per model with its variants beside it (the paper's
    architecture of the same name, learned frequencies); dashed: each curve's L = 0 level; star: the L
    chosen on validation."""
    chosen = cmp.set_index("model").chosen_L
    panels = sorted({base_model(m) for m in models}, key=_model_order)
    cols = min(3, len(panels))
    rows = -(-len(panels) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.2 * rows), squeeze=False)
    for ax, panel in zip(axes.flat, panels):
        for model in (panel, panel + PAPER_SUFFIX, panel + LEARNED_SUFFIX):
            s = summary[summary.model == model].sort_values("L")
            if s.empty or model not in models:
                continue
            key, label = _variant(model, s.architecture.iloc[0], FAMILIES[s.family.iloc[0]].encodes)
            colour = COLOURS[key]
            ax.errorbar(s.L, s.accuracy_mean, yerr=s.accuracy_std.fillna(0), fmt="o-", ms=3, capsize=2, color=colour, label=label)
            ax.axhline(s[s.L == 0].accuracy_mean.iloc[0], color=colour, lw=0.8, ls="--")
            at = s[s.L == chosen[model]]
            ax.plot(at.L, at.accuracy_mean, "*", ms=12, color=colour, markeredgecolor="black")
        ax.set_title(panel)
        ax.set_xlabel("L")
        ax.set_ylabel("test accuracy")
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(panels):]:
        ax.axis("off")
    axes.flat[0].plot([], [], "*", ms=10, color="gray", markeredgecolor="black", label="L chosen on validation")
    axes.flat[0].plot([], [], "--", color="gray", label="L = 0 level")
    axes.flat[0].legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_safety(cmp: pd.DataFrame, simplified: dict, path: Path) -> None:
    """Test accuracy against false-negative rate at each model's operating L, and FCL on the simplified model."""
    fig, ax = plt.subplots(figsize=(6, 4))
    for r in cmp.itertuples():
        table = FAMILIES[r.family].table
        ax.scatter(r.fnr_operating, r.acc_operating, color=COLOURS[r.architecture] if table == "mlp" else "tab:green" if table == "nets" else "tab:orange")
        ax.annotate(r.model, (r.fnr_operating, r.acc_operating), fontsize=7, xytext=(3, 2), textcoords="offset points")
    ax.scatter(simplified["false_negative_rate"], simplified["accuracy"], marker="s", color="tab:gray")
    ax.annotate("FCL simplified", (simplified["false_negative_rate"], simplified["accuracy"]), fontsize=7, xytext=(3, 2), textcoords="offset points")
    ax.set_xlabel("false-negative rate (collision predicted free)")
    ax.set_ylabel("test accuracy")
    ax.set_title("accuracy vs false negatives at each model's L chosen on validation")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_table(df: pd.DataFrame, folder: Path, name: str, caption: str) -> str:
    """CSV and LaTeX files; returns the Markdown form for report.md."""
    df.to_csv(folder / f"{name}.csv")
    (folder / f"{name}.tex").write_text(df.to_latex(caption=caption, label=f"tab:{name}"))
    return df.to_markdown()



def timing_table(timing: pd.DataFrame) -> pd.DataFrame:
    """Per checker: microseconds per configuration one per call (mean, std) and in batches, the batch
    speed-up, and the single-call speed-up over FCL on the precise model."""
    precise = timing[timing.checker == "FCL precise"].single_us_mean.iloc[0]
    t = timing.sort_values(["kind", "single_us_mean"], ascending=[False, True])
    return pd.DataFrame({
        "checker": t.checker, "L": t.L.map(lambda v: "-" if pd.isna(v) else int(v)),
        "single call [us]": t.single_us_mean.round(1), "std [us]": t.single_us_std.round(1), "calls timed": t.single_calls,
        "batched [us/config]": t.batch_us_per_config.round(2), "batch speed-up": t.batch_speedup.round(1),
        "single-call speed-up over FCL precise": (precise / t.single_us_mean).round(2),
    }).set_index("checker")


def timing_sentences(timing: pd.DataFrame) -> list[str]:
    """The measured ratios against the issue's targets and the paper's anchors, for the fastest MLP or
    network (the paper's claim is about neural checkers) and the fastest model of any kind."""
    models = timing[timing.kind == "model"]
    neural = models[models.family.map(lambda f: FAMILIES[f].table in ("mlp", "nets"))]
    fastest = neural.sort_values("single_us_mean").iloc[0]
    overall = models.sort_values("single_us_mean").iloc[0]
    precise = timing[timing.checker == "FCL precise"].iloc[0]
    simplified = timing[timing.checker == "FCL simplified"].iloc[0]
    vs_fcl = precise.single_us_mean / fastest.single_us_mean
    vs_amortised = precise.batch_us_per_config / fastest.single_us_mean
    batch = fastest.batch_speedup
    def relation(ratio: float) -> str:  # simplified / precise time
        return f"{100 * (1 - ratio):.0f}% faster" if ratio <= 1 else f"{100 * (ratio - 1):.0f}% slower"

    hit = lambda ok: "target reached" if ok else "target missed"  # noqa: E731
    return [
        f"The fastest MLP or network, {fastest.checker}, answers one configuration in {fastest.single_us_mean:.1f} us, {vs_fcl:.1f}x faster than FCL on the precise model "
        f"({precise.single_us_mean:.0f} us, std {precise.single_us_std:.0f} us) (target at least 10x: {hit(vs_fcl >= 10)}; the paper: {paper.TIMING['mlp9_vs_fcl_precise']}x for MLP9).",
        f"Against FCL's amortised per-configuration cost in one large batch on one core ({precise.batch_us_per_config:.0f} us) its single call is {vs_amortised:.1f}x faster ({hit(vs_amortised > 1)}).",
        f"In batches of 100 it needs {fastest.batch_us_per_config:.2f} us per configuration, {batch:.0f}x less than one at a time (target at least 40x: {hit(batch >= 40)}; the paper: about {paper.TIMING['batch100_speedup']}x).",
        f"FCL on the simplified model is {relation(simplified.single_us_mean / precise.single_us_mean)} than on the precise one per single call, "
        f"{relation(simplified.batch_us_per_config / precise.batch_us_per_config)} amortised over one large batch (the paper: {paper.TIMING['simplified_faster_pct']}% faster).",
        f"The fastest model of any kind is {overall.checker} ({overall.single_us_mean:.1f} us, {precise.single_us_mean / overall.single_us_mean:.0f}x faster than precise FCL; batches of 100: {overall.batch_speedup:.0f}x).",
    ]


def plot_timing(timing: pd.DataFrame, path: Path) -> None:
    """Microseconds per configuration, log scale: one per call (bar, std whisker) and in batches (dot)."""
    t = timing.sort_values("single_us_mean")
    fig, ax = plt.subplots(figsize=(7, 0.28 * len(t) + 1.2))
    y = np.arange(len(t))
    colours = ["tab:gray" if k == "FCL" else "tab:blue" for k in t.kind]
    ax.barh(y, t.single_us_mean, xerr=t.single_us_std, color=colours, alpha=0.8, label="one configuration per call (mean, std)")
    ax.scatter(t.batch_us_per_config, y, color="black", s=12, zorder=3, label="batched, per configuration")
    ax.set_yticks(y, [f"{c} (L={int(L)})" if not pd.isna(L) else c for c, L in zip(t.checker, t.L)], fontsize=7)
    ax.set_xscale("log")
    ax.set_xlabel("time per configuration [us] (one thread)")
    ax.grid(alpha=0.3, axis="x", which="both")
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def synthetic_table(runs: pd.DataFrame, widths: dict[str, int]) -> pd.DataFrame:
    """The 2D study per input: width, test accuracy mean and std over repeats, train accuracy, and the
    paper's mean test accuracy."""
    rows = []
    for (name, L), g in runs.groupby(["input", "L"], sort=False):
        rows.append({"input": name, "L": int(L), "inputs": widths[name], "test accuracy": g.test_accuracy.mean(), "std": g.test_accuracy.std(ddof=1),
                     "train accuracy": g.train_accuracy.mean(), "repeats": len(g), "paper": paper.SYNTHETIC_ACCURACY[int(L > 0)]})
    return pd.DataFrame(rows).set_index("input").round(4)


def synthetic_sentence(runs: pd.DataFrame, alpha: float) -> str:
    raw, enc = (runs[runs.input == k].test_accuracy for k in ("raw", "encoded"))
    p, p_text = welch(enc, raw)
    pr, pe = paper.SYNTHETIC_ACCURACY
    return (f"Raw input: mean test accuracy {raw.mean():.4f}; encoded: {enc.mean():.4f}, a gain of {100 * (enc.mean() - raw.mean()):+.2f} points "
            f"(Welch p = {p_text}{', significant' if p < alpha else ''}). The paper: {pr:.4f} against {pe:.4f} ({100 * (pe - pr):+.2f} points).")


def sample_size_sentences(summary: pd.DataFrame, fit: dict) -> list[str]:
    """The train-test gap at the largest size against the paper's, whether the encoding's gain grows or
    shrinks with data, and the extrapolation to the paper's dataset size."""
    L0, Lb = 0, fit["best_L"]
    s = {L: g.set_index("n_train") for L, g in summary.groupby("L")}
    n_max, n_min = summary.n_train.max(), summary.n_train.min()
    gap = ", ".join(f"{100 * s[L].gap_mean[n_max]:.2f} % at L = {L}" for L in s)
    paper_gap = ", ".join(f"{v} % at {n:,}" for n, v in paper.SAMPLE_SIZE_GAP_PCT.items())
    out = [f"Train-test gap at our largest size ({n_max:,} rows): {gap} (the paper: {paper_gap})."]
    if Lb in s and Lb != L0:
        g_small, g_large = (100 * (s[Lb].test_mean[n] - s[L0].test_mean[n]) for n in (n_min, n_max))
        trend = "grows" if g_large > g_small else "shrinks"
        out.append(f"The encoding's test-accuracy gain (L = {Lb}, chosen on validation for {fit['reference_model']}, against L = 0) is {g_small:+.2f} points at {n_min:,} rows "
                   f"and {g_large:+.2f} points at {n_max:,}: it {trend} with data over the sizes run.")
    for L, f in fit["fits"].items():
        if f is None:
            out.append(f"L = {L}: the power law did not converge; no extrapolation.")
        else:
            out.append(f"L = {L}: test accuracy fitted as {f['a']:.4f} - {f['b']:.3g} n^-{f['c']:.3f} (RMSE {f['rmse']:.4f}), extrapolated to {f['at_target']:.4f} at {fit['target']:,} rows "
                       f"({fit['target'] / n_max:.0f}x beyond the data: an estimate, not a measurement).")
    return out


def convergence_table(runs: pd.DataFrame) -> pd.DataFrame:
    """Per family trained by the PyTorch engine: runs, training rows given (the engine holds its cut
    out of them), median and largest updates run, and the share of runs that stopped at the cap."""
    engine = runs[runs.n_updates.notna()]
    g = engine.groupby("family", sort=True)
    out = g.agg(runs=("n_updates", "size"), training_rows=("n_train_rows", "median"), median_updates=("n_updates", "median"),
                max_updates=("n_updates", "max"), capped_share=("capped", "mean"))
    return out.astype({"training_rows": int, "median_updates": int, "max_updates": int}).rename_axis("family")


def consistency_sentence(cmp: pd.DataFrame, ss_summary: pd.DataFrame, ss_fit: dict, train_rows: int) -> str:
    """Table 2's verdict for the sample-size study's architecture beside that study's at the size nearest
    the tables' training rows: the same model, the same engine and stopping rule, on different rows."""
    ref = cmp.set_index("model").loc[ss_fit["reference_model"]]
    s = {L: g.set_index("n_train").test_mean for L, g in ss_summary.groupby("L")}
    n = min(ss_summary.n_train.unique(), key=lambda v: abs(v - train_rows))
    Lb = ss_fit["best_L"]
    table_gain = 100 * (ref.acc_chosen - ref.acc_L0)
    if Lb == 0 or Lb not in s:
        return f"The sample-size study ran at L = 0 only (its reference model's chosen L is 0), so it gives no second verdict on {ss_fit['reference_model']}."
    study_gain = 100 * (s[Lb][n] - s[0][n])
    verdict = "agree" if np.sign(table_gain) == np.sign(study_gain) else "disagree"
    text = (f"Table 2 gives {ss_fit['reference_model']} {table_gain:+.2f} points at L = {ref.chosen_L} against L = 0 ({train_rows:,} training rows, "
            f"Welch p = {ref.p_text}); the sample-size study, with the same architecture, engine and stopping rule on its own pool, gives {study_gain:+.2f} points "
            f"at L = {Lb} with {n:,} rows. They {verdict}.")
    if verdict == "disagree":
        text += (" Both differences are within a point of zero and their runs differ only in rows and seeds, so the sign at this row count is not settled by 3 repeats."
                 if abs(table_gain) < 1 and abs(study_gain) < 1 else " The rows differ (the tables' training split against a fresh pool), and so does the number of repeats; the gap is larger than either's spread, which would need a closer look.")
    return text


def loss_sentence(curves: dict[str, np.ndarray]) -> str:
    """Final-epoch loss and its spread over repeats per input of one loss-curve panel."""
    return "; ".join(f"{k}: final loss {c[:, -1].mean():.4f} (std over {c.shape[0]} runs {c[:, -1].std():.4f})" for k, c in curves.items())

"""Inference time against FCL (paper Fig. times), and the verified mode (beyond the paper)."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from pipeline.learning import paper_results as paper
from pipeline.learning.families import FAMILIES
from pipeline.report.common import DEPLOYED_L, Render, Study

FN_TARGET, FP_TARGET = 0.005, 0.15  # the recommendation's bar: a planner's tolerable misses and waste
TARGET_VS_FCL = 10  # x: a learned checker's single call against FCL precise's (the paper's MLP9: 6.6x)
TARGET_BATCH_GAIN = 40  # x: batches of 100 against one call at a time (the paper: about 38x)
SPHERES_USELESS_FPR = (
    0.95  # a sphere cover calling at least this share of free configurations colliding resolves nothing
)
BEST_EXACT = "coal precise (compiled)"  # the exact baseline at its best: Pinocchio FK + coal (pipeline.labelling.fast_exact)


def decision_table(timing: pd.DataFrame) -> pd.DataFrame:
    """One row per checker, sorted by single-call time: test accuracy and FN / FP rates at its operating
    point (learned: the card's safe threshold; exact and sphere checkers against precise FCL's labels),
    single-call and batched microseconds, the single-call speed-up over the best exact checker (coal), gradient
    and training data."""
    t = timing.sort_values("single_us_mean")
    best = timing.set_index("checker").single_us_mean.get(BEST_EXACT, np.nan)
    return pd.DataFrame(
        {
            "checker": t.checker,
            "kind": t.kind,
            DEPLOYED_L: t.L.map(lambda v: "-" if pd.isna(v) else int(v)),
            "test accuracy (one model)": t.test_accuracy.round(4),
            "FN rate": t.fnr.round(4),
            "FP rate": t.fpr.round(4),
            "single call [µs]": t.single_us_mean.round(1),
            "std [µs]": t.single_us_std.round(1),
            "batched [µs/config]": t.batch_us_per_config.round(2),
            "speed-up over coal precise": (best / t.single_us_mean).round(2),
            "gradient": t.gradient.map({True: "yes", False: "no"}),
            "training data": t["needs training data"].map({True: "yes", False: "no"}),
        }
    ).set_index("checker")


def recommendation(timing: pd.DataFrame, fn: float = FN_TARGET, fp: float = FP_TARGET) -> str:
    """The fastest checker (single call) whose FN rate is at most `fn` and FP rate at most `fp`, computed
    from the table; says so when none is."""
    ok = timing[(timing.fnr <= fn) & (timing.fpr <= fp)].sort_values("single_us_mean")
    if ok.empty:
        return f"No checker reaches FN <= {fn:.1%} and FP <= {fp:.0%} on the test split."
    r = ok.iloc[0]
    runner_up = ok.iloc[1] if len(ok) > 1 else None
    return (
        f"The fastest checker with FN <= {fn:.1%} and FP <= {fp:.0%} on the test split is **{r.checker}** "
        f"({r.single_us_mean:.1f} µs a call, {r.batch_us_per_config:.2f} µs per configuration in batches; "
        f"FN {r.fnr:.4f}, FP {r.fpr:.4f}; {'needs' if r['needs training data'] else 'needs no'} training data"
        + ("" if runner_up is None else f"; next: {runner_up.checker}, {runner_up.single_us_mean:.1f} µs")
        + ")."
    )


def timing_sentences(timing: pd.DataFrame) -> list[str]:
    """The measured ratios against the issue's targets and the paper's anchors, for the fastest MLP or
    network (the paper's claim is about neural checkers), against FCL's Python path (the paper's kind of
    baseline) and against Pinocchio's FK with coal, compiled (the exact checker at its best)."""
    models = timing[timing.kind == "model"]
    neural = models[models.family.map(lambda f: FAMILIES[f].table in ("mlp", "nets"))]
    by = timing.set_index("checker")
    precise, simplified, best = (by.loc[c] for c in ("FCL precise", "FCL simplified", BEST_EXACT))
    if neural.empty:
        return ["No MLP or network was exported: nothing to set against FCL."]
    fastest = neural.sort_values("single_us_mean").iloc[0]
    vs_fcl = precise.single_us_mean / fastest.single_us_mean
    vs_best = best.single_us_mean / fastest.single_us_mean
    batch = fastest.batch_speedup

    def relation(ratio: float) -> str:  # simplified / precise time
        return f"{100 * (1 - ratio):.0f}% faster" if ratio <= 1 else f"{100 * (ratio - 1):.0f}% slower"

    hit = lambda ok: "target reached" if ok else "target missed"  # noqa: E731
    return _sphere_sentences(timing[timing.kind == "spheres"]) + [
        f"The fastest MLP or network, {fastest.checker}, answers one configuration in {fastest.single_us_mean:.1f} µs: {vs_fcl:.1f}x faster than FCL precise through the labels' Python path "
        f"({precise.single_us_mean:.0f} µs, std {precise.single_us_std:.0f} µs; target at least {TARGET_VS_FCL}x: {hit(vs_fcl >= TARGET_VS_FCL)}; the paper: {paper.TIMING['mlp9_vs_fcl_precise']}x for MLP9), "
        f"and {_ratio(vs_best)} the same meshes and matrix through Pinocchio's FK and coal, compiled ({best.single_us_mean:.0f} µs), the exact checker at its best.",
        f"In batches of 100 it needs {fastest.batch_us_per_config:.2f} µs per configuration, {batch:.0f}x less than one at a time (target at least {TARGET_BATCH_GAIN}x: {hit(batch >= TARGET_BATCH_GAIN)}; the paper: about {paper.TIMING['batch100_speedup']}x).",
        f"FCL on the simplified model is {relation(simplified.single_us_mean / precise.single_us_mean)} than on the precise one per single call through the Python path "
        f"(the paper: {paper.TIMING['simplified_faster_pct']}% faster), and {relation(by.loc['coal simplified (compiled)'].single_us_mean / best.single_us_mean)} through Pinocchio and coal.",
    ]


def _sphere_sentences(covers: pd.DataFrame) -> list[str]:
    """What the sphere covers' rows say: their FN and FP range, and, only where even the best cover calls
    nearly every free configuration colliding, that no cover resolves the pairs the matrix keeps."""
    if covers.empty:
        return []
    covers = covers.sort_values("fpr")
    rates = (
        f"The conservative sphere covers miss {covers.fnr.max():.0%} of collisions and call {covers.fpr.iloc[0]:.0%} to "
        f"{covers.fpr.iloc[-1]:.0%} of free configurations colliding ({', '.join(covers.checker)})"
    )
    if covers.fpr.iloc[0] < SPHERES_USELESS_FPR:
        return [
            f"{rates}; the best, {covers.checker.iloc[0]}, is the one to set against the learned checkers."
        ]
    return [
        f"{rates}: even the finest cover calls at least {SPHERES_USELESS_FPR:.0%} of free configurations colliding, so spheres that hold "
        "every triangle of the precise meshes cannot resolve the pairs the allowed-collision matrix keeps, which pass within centimetres."
    ]


def _ratio(r: float) -> str:
    """'2.3x faster than' or '1.8x slower than' for a ratio of times (other over this)."""
    return f"{r:.1f}x faster than" if r >= 1 else f"{1 / r:.1f}x slower than"


def plot_timing(timing: pd.DataFrame, path) -> None:
    """Microseconds per configuration, log scale: one per call (bar, std whisker) and in batches (dot)."""
    t = timing.sort_values("single_us_mean")
    fig, ax = plt.subplots(figsize=(7, 0.28 * len(t) + 1.2))
    y = np.arange(len(t))
    palette = {"exact": "tab:gray", "spheres": "tab:green", "model at scale": "tab:orange"}
    colours = [palette.get(k, "tab:blue") for k in t.kind]
    ax.barh(
        y,
        t.single_us_mean,
        xerr=t.single_us_std,
        color=colours,
        alpha=0.8,
        label="one configuration per call (mean, std)",
    )
    ax.scatter(t.batch_us_per_config, y, color="black", s=12, zorder=3, label="batched, per configuration")
    ax.set_yticks(
        y, [f"{c} (L={int(L)})" if not pd.isna(L) else c for c, L in zip(t.checker, t.L)], fontsize=7
    )
    ax.set_xscale("log")
    ax.set_xlabel("time per configuration [µs] (one thread; grey: exact, green: spheres, orange: at scale)")
    ax.grid(alpha=0.3, axis="x", which="both")
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def section(study: Study) -> Render:
    """From the timing stage's timing and verified CSVs: the decision table (every checker: accuracy, error
    rates, times, gradient, training data) with its recommendation, table verified (verified mode against
    FCL alone), figure timing and their section."""
    ctx = study.ctx
    timing = pd.read_csv(ctx.input("timing", "timing"))
    verified = pd.read_csv(ctx.input("timing", "verified")).set_index("workload")
    md = study.table(
        decision_table(timing),
        "timing",
        "Decision table: every checker at its operating point on the test split, timed one thread",
    )
    md_verified = study.table(
        verified.round(4), "verified", "Verified mode (FCL confirms every free answer) against FCL alone"
    )
    plot_timing(timing, study.figure("timing"))
    sentences = timing_sentences(timing)
    advice = recommendation(timing)
    step = ctx.params.timing.segment_step

    def render(prefix: str) -> list[str]:
        lines = [
            "",
            "## Which checker: time and errors against FCL (paper Fig. times)",
            "",
            "One process, one thread, the same test configurations for every checker, in one run: each exported ONNX model (encoding inside, raw radians in) at its "
            "deployed L, the checkers retrained at the paper's scale ('(pool)'), FCL on both models of the robot through two paths (forward kinematics included): "
            "the labels' own Python path (numpy FK, a numpy bounding-volume pass, one fcl.collide per pair) and, compiled, Pinocchio's forward kinematics with coal, an FCL fork "
            "(a dynamic AABB tree over the same meshes and allowed-collision matrix, one C++ call a configuration, early exit; `pipeline.labelling.fast_exact`, the same labels), and conservative sphere covers of the precise "
            "model (every triangle inside a sphere of its link, the matrix's pairs by centre distance, vectorised; `pipeline.deployment.spheres`). Accuracy and error "
            "rates are on the whole test split at each checker's operating point: a learned model at its card's safe threshold; the exact and sphere checkers "
            "against the labels (FCL on the precise model). Sorted by single-call time.",
            "",
            advice,
            "",
        ]
        lines += [f"- {t}" for t in sentences]
        lines += ["", md, "", f"![time per configuration]({prefix}timing.png)"]
        lines += ["", "### Verified mode (beyond the paper)", ""]
        if verified.empty:
            return lines + ["No model was exported, so none runs in verified mode."]
        v = verified.iloc[0]
        lines += [
            f"{v.model} (the exported model of best validation accuracy, threshold 0.5) answers; every configuration it calls free is checked by FCL on the precise model, "
            "so no collision is reported free; only its false positives remain. One configuration per call, against FCL alone (the labels' Python path) on the same configurations: "
            + "; ".join(
                f"{w}: {r['speed-up']:.2f}x faster, {r['sent to FCL']:.0%} sent to FCL, {r['false negatives']} false negatives, {r['false positives']} false positives"
                for w, r in verified.iterrows()
            )
            + f". The joint-space segments are straight edges between random configurations, checked every {step:g} rad, as a planner checks an edge.",
            "",
            md_verified,
        ]
        return lines

    return render

"""Inference time against FCL (paper Fig. times), and the verified mode (beyond the paper)."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from pipeline import paper_results as paper
from pipeline.families import FAMILIES
from pipeline.sections import Render, Study


def timing_table(timing: pd.DataFrame) -> pd.DataFrame:
    """Per checker: microseconds per configuration one per call (mean, std) and in batches, the batch
    speed-up, and the single-call speed-up over FCL on the precise model."""
    precise = timing[timing.checker == "FCL precise"].single_us_mean.iloc[0]
    t = timing.sort_values(["kind", "single_us_mean"], ascending=[False, True])
    return pd.DataFrame(
        {
            "checker": t.checker,
            "L": t.L.map(lambda v: "-" if pd.isna(v) else int(v)),
            "single call [us]": t.single_us_mean.round(1),
            "std [us]": t.single_us_std.round(1),
            "calls timed": t.single_calls,
            "batched [us/config]": t.batch_us_per_config.round(2),
            "batch speed-up": t.batch_speedup.round(1),
            "single-call speed-up over FCL precise": (precise / t.single_us_mean).round(2),
        }
    ).set_index("checker")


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


def plot_timing(timing: pd.DataFrame, path) -> None:
    """Microseconds per configuration, log scale: one per call (bar, std whisker) and in batches (dot)."""
    t = timing.sort_values("single_us_mean")
    fig, ax = plt.subplots(figsize=(7, 0.28 * len(t) + 1.2))
    y = np.arange(len(t))
    colours = ["tab:gray" if k == "FCL" else "tab:blue" for k in t.kind]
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
    ax.set_xlabel("time per configuration [us] (one thread)")
    ax.grid(alpha=0.3, axis="x", which="both")
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def section(study: Study) -> Render:
    """From the timing stage's timing and verified CSVs: tables timing (time per configuration per checker)
    and verified (verified mode against FCL), figure timing and their section."""
    ctx = study.ctx
    timing = pd.read_csv(ctx.input("timing", "timing"))
    verified = pd.read_csv(ctx.input("timing", "verified")).set_index("workload")
    md = study.table(
        timing_table(timing),
        "timing",
        "Time per configuration: exported models (ONNX Runtime) and FCL, one thread",
    )
    md_verified = study.table(
        verified.round(4), "verified", "Verified mode (FCL confirms every free answer) against FCL alone"
    )
    plot_timing(timing, study.figure("timing"))
    sentences = timing_sentences(timing)
    step = ctx.params.timing.segment_step

    def render(prefix: str) -> list[str]:
        lines = [
            "",
            "## Inference time against FCL (paper Fig. times)",
            "",
            "One process, one thread, the same test configurations for every checker, in one run: each exported ONNX model (encoding inside, raw radians in) "
            "and FCL on both models of the robot (forward kinematics included). Each model is timed at its L chosen on validation (the paper averaged over its L grid).",
            "",
        ]
        lines += [f"- {t}" for t in sentences]
        lines += ["", md, "", f"![time per configuration]({prefix}timing.png)"]
        v = verified.iloc[0]
        lines += [
            "",
            "### Verified mode (beyond the paper)",
            "",
            f"{v.model} (the exported model of best validation accuracy, threshold 0.5) answers; every configuration it calls free is checked by FCL on the precise model, "
            "so no collision is reported free; only its false positives remain. One configuration per call, against FCL alone on the same configurations: "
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

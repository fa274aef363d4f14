"""Inference time against FCL (paper Fig. times), and the verified mode (beyond the paper)."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from pipeline.learning import paper_results as paper
from pipeline.learning.families import FAMILIES
from pipeline.report import names
from pipeline.report.common import DEPLOYED_L, Render, Study
from pipeline.report.prose import prose

FN_TARGET, FP_TARGET = 0.005, 0.15  # the recommendation's bar: a planner's tolerable misses and waste
TARGET_VS_FCL = 10  # x: a learned checker's single call against FCL precise's (the paper's MLP9: 6.6x)
TARGET_BATCH_GAIN = 40  # x: batches of 100 against one call at a time (the paper: about 38x)
SPHERES_USELESS_FPR = (
    0.95  # a sphere cover calling at least this share of free configurations colliding resolves nothing
)
TARGET_COMPILED_US = 3.0  # µs: a compiled MLP's single call, encoding included
TARGET_COMPILED_BATCH_US = 0.3  # µs per configuration in batches of 100
ENGINE_NAMES = {"onnx": "ONNX Runtime", "compiled": "compiled"}  # how a learned row's engine is named
REFINED_SPHERES = "numpy + coal"  # the engine of sphere covers with their tight pairs left to coal
SPHERES_TARGET_FPR = 0.15  # the refined covers' bar on free configurations called colliding
LEARNED = ("model", "model at scale")  # kinds of a learned checker answering alone
FRONTED = ("cascade", "verified")  # kinds of a learned checker in front of coal


def label(row) -> str:
    """A timing.csv row's name in the report: the checker, and for a learned one how it answers."""
    name = names.checker(row)
    if row.kind in FRONTED:
        return f"{name} {row.kind} (compiled + coal)"
    if row.kind in LEARNED:
        return f"{name} ({ENGINE_NAMES[row.engine]})"
    if row.engine == REFINED_SPHERES:
        return f"{name} + coal on {int(row.pairs_to_coal)} tight pairs"
    return name


def exact(timing: pd.DataFrame, checker: str, geometry: str) -> pd.Series | None:
    """timing.csv's row of the exact `checker` ("fcl": the labels' Python path; "coal": Pinocchio FK + coal,
    compiled, the exact checker at its best) on `geometry`; None where it was not timed."""
    rows = timing[(timing.checker == checker) & (timing.geometry == geometry)]
    return rows.iloc[0] if len(rows) else None


def decision_table(timing: pd.DataFrame) -> pd.DataFrame:
    """One row per checker, sorted by single-call time: test accuracy and FN / FP rates at its operating
    point (learned: the card's safe threshold; exact and sphere checkers against precise FCL's labels),
    the share of test configurations a cascade sends to coal, single-call and batched microseconds, the
    single-call speed-up over the best exact checker (coal), gradient and training data."""
    t = timing.sort_values("single_us_mean")
    coal = exact(timing, "coal", "precise")
    best = np.nan if coal is None else coal.single_us_mean
    return pd.DataFrame(
        {
            "checker": [label(r) for r in t.itertuples()],
            "kind": t.kind,
            DEPLOYED_L: t.L.map(lambda v: "-" if pd.isna(v) else int(v)),
            "test accuracy (one model)": t.test_accuracy.round(4),
            "FN rate": t.fnr.round(4),
            "FP rate": t.fpr.round(4),
            "sent to coal": t.sent_to_coal.map(lambda v: "-" if pd.isna(v) else f"{v:.1%}"),
            "single call [µs]": t.single_us_mean.round(1),
            "95% interval [µs]": t.single_us_ci.map(lambda v: f"± {v:.1f}"),
            "std [µs]": t.single_us_std.round(1),
            "batched [µs/config]": t.batch_us_per_config.round(2),
            "speed-up over coal precise": (best / t.single_us_mean).round(2),
            "gradient": t.gradient.map({True: "yes", False: "no"}),
            "training data": t["needs training data"].map({True: "yes", False: "no"}),
        }
    ).set_index("checker")


def recommendation(timing: pd.DataFrame, fn: float = FN_TARGET, fp: float = FP_TARGET) -> str:
    """The fastest checker (single call) whose FN rate is at most `fn` and FP rate at most `fp`, computed
    from the table, and the next; a tie where their 95 % intervals overlap; says so when none is."""
    ok = timing[(timing.fnr <= fn) & (timing.fpr <= fp)].sort_values("single_us_mean")
    if ok.empty:
        return f"No checker reaches FN <= {fn:.1%} and FP <= {fp:.0%} on the test split."
    r = ok.iloc[0]
    runner_up = ok.iloc[1] if len(ok) > 1 else None
    tie = (
        runner_up is not None
        and r.single_us_mean + r.single_us_ci >= runner_up.single_us_mean - runner_up.single_us_ci
    )
    verdict = (
        f" Their single-call times lie within each other's 95 % intervals (± {r.single_us_ci:.1f} and ± {runner_up.single_us_ci:.1f} µs): a tie."
        if tie
        else " It is the exact checker: no learned checker, alone or in front of coal, is faster at these rates."
        if r.kind == "exact"
        else ""
    )
    return (
        f"The fastest checker with FN <= {fn:.1%} and FP <= {fp:.0%} on the test split is **{label(r)}** "
        f"({r.single_us_mean:.1f} µs a call, {r.batch_us_per_config:.2f} µs per configuration in batches; "
        f"FN {r.fnr:.4f}, FP {r.fpr:.4f}; {'needs' if r['needs training data'] else 'needs no'} training data"
        + ("" if runner_up is None else f"; next: {label(runner_up)}, {runner_up.single_us_mean:.1f} µs")
        + ")."
        + verdict
    )


def timing_sentences(timing: pd.DataFrame) -> list[str]:
    """The measured ratios against the issue's targets and the paper's anchors, for the fastest MLP or
    network (the paper's claim is about neural checkers), against FCL's Python path (the paper's kind of
    baseline) and against Pinocchio's FK with coal, compiled (the exact checker at its best)."""
    models = timing[timing.kind == "model"]
    neural = models[models.family.map(lambda f: FAMILIES[f].table in ("mlp", "nets"))]
    engines = _engine_sentences(neural) + _cascade_sentences(timing)
    precise, simplified = exact(timing, "fcl", "precise"), exact(timing, "fcl", "simplified")
    best, best_simplified = exact(timing, "coal", "precise"), exact(timing, "coal", "simplified")
    if neural.empty:
        return ["No MLP or network was exported: nothing to set against FCL."]
    fastest = neural.sort_values("single_us_mean").iloc[0]
    vs_fcl = precise.single_us_mean / fastest.single_us_mean
    vs_best = best.single_us_mean / fastest.single_us_mean
    batch = fastest.batch_speedup

    def relation(ratio: float) -> str:  # simplified / precise time
        return f"{100 * (1 - ratio):.0f}% faster" if ratio <= 1 else f"{100 * (ratio - 1):.0f}% slower"

    hit = lambda ok: "target reached" if ok else "target missed"  # noqa: E731
    return (
        _sphere_sentences(timing[timing.kind == "spheres"])
        + [
            f"The fastest MLP or network, {label(fastest)}, answers one configuration in {fastest.single_us_mean:.1f} µs: {vs_fcl:.1f}x faster than FCL precise through the labels' Python path "
            f"({precise.single_us_mean:.0f} µs, std {precise.single_us_std:.0f} µs; target at least {TARGET_VS_FCL}x: {hit(vs_fcl >= TARGET_VS_FCL)}; the paper: {paper.TIMING['mlp9_vs_fcl_precise']}x for MLP9), "
            f"and {_ratio(vs_best)} the same meshes and matrix through Pinocchio's FK and coal, compiled ({best.single_us_mean:.0f} µs), the exact checker at its best.",
            f"In batches of 100 it needs {fastest.batch_us_per_config:.2f} µs per configuration, {batch:.0f}x less than one at a time (target at least {TARGET_BATCH_GAIN}x: {hit(batch >= TARGET_BATCH_GAIN)}; the paper: about {paper.TIMING['batch100_speedup']}x).",
            f"FCL on the simplified model is {relation(simplified.single_us_mean / precise.single_us_mean)} than on the precise one per single call through the Python path "
            f"(the paper: {paper.TIMING['simplified_faster_pct']}% faster), and {relation(best_simplified.single_us_mean / best.single_us_mean)} through Pinocchio and coal.",
        ]
        + engines
    )


def _engine_sentences(neural: pd.DataFrame) -> list[str]:
    """The MLPs' and networks' single calls and batches compiled against ONNX Runtime, with the targets."""
    by = {e: neural[neural.engine == e] for e in ENGINE_NAMES}
    if by["compiled"].empty:
        return []
    c, o = by["compiled"], by["onnx"]
    hit = lambda ok: "target reached" if ok else "target missed"  # noqa: E731
    within = [names.checker(r) for r in c[c.single_us_mean <= TARGET_COMPILED_US].itertuples()]
    batched = [names.checker(r) for r in c[c.batch_us_per_config <= TARGET_COMPILED_BATCH_US].itertuples()]
    return [
        f"Compiled (one numba function: encoding, layers and sigmoid, the ONNX graph's answers), the MLPs and networks answer one configuration through the checker in "
        f"{c.single_us_mean.min():.1f} to {c.single_us_mean.max():.1f} µs, against {o.single_us_mean.min():.1f} to {o.single_us_mean.max():.1f} µs through ONNX Runtime "
        f"(target at most {TARGET_COMPILED_US:g} µs: {hit(len(within) == len(c))}; within it: {', '.join(within) or 'none'}); "
        f"in batches of 100, {c.batch_us_per_config.min():.2f} to {c.batch_us_per_config.max():.2f} µs per configuration "
        f"(target at most {TARGET_COMPILED_BATCH_US:g} µs: {hit(len(batched) == len(c))}; within it: {', '.join(batched) or 'none'})."
    ]


def _cascade_sentences(timing: pd.DataFrame) -> list[str]:
    """The fastest cascade and verified checker against coal alone, with the share each sends to coal."""
    coal = exact(timing, "coal", "precise")
    out = []
    for kind in FRONTED:
        rows = timing[timing.kind == kind].sort_values("single_us_mean")
        if rows.empty or coal is None:
            continue
        r = rows.iloc[0]
        out.append(
            f"The fastest {kind} checker, {label(r)}, sends {r.sent_to_coal:.0%} of the test configurations to coal and answers in {r.single_us_mean:.1f} µs a call "
            f"({_ratio(coal.single_us_mean / r.single_us_mean)} coal precise alone, {coal.single_us_mean:.0f} µs), FN {r.fnr:.4f}, FP {r.fpr:.4f}."
        )
    return out


def _sphere_sentences(covers: pd.DataFrame) -> list[str]:
    """What the sphere covers' rows say: their FN and FP range; only where even the best plain cover calls
    nearly every free configuration colliding, that no plain cover resolves the pairs the matrix keeps;
    and what the covers with their tight pairs left to coal reach against the FP target."""
    if covers.empty:
        return []
    plain = covers[covers.engine != REFINED_SPHERES].sort_values("fpr")
    refined = covers[covers.engine == REFINED_SPHERES].sort_values("fpr")
    out = []
    if len(plain):
        rates = (
            f"The conservative sphere covers alone miss {plain.fnr.max():.0%} of collisions and call {plain.fpr.iloc[0]:.0%} to "
            f"{plain.fpr.iloc[-1]:.0%} of free configurations colliding ({', '.join(map(names.checker, plain.itertuples()))})"
        )
        if plain.fpr.iloc[0] < SPHERES_USELESS_FPR:
            out.append(f"{rates}; the best is {names.checker(next(plain.itertuples()))}.")
        else:
            out.append(
                f"{rates}: even the finest cover calls at least {SPHERES_USELESS_FPR:.0%} of free configurations colliding, so spheres that hold "
                "every triangle of the precise meshes cannot resolve the pairs the allowed-collision matrix keeps, which pass within centimetres."
            )
    if len(refined):
        best = refined.iloc[0]
        hit = "target reached" if best.fpr <= SPHERES_TARGET_FPR else "target missed"
        out.append(
            f"With the link pairs a cover cannot resolve left to coal on those pairs alone (found on free validation configurations), the covers miss "
            f"{refined.fnr.max():.0%} of collisions and call {refined.fpr.iloc[0]:.1%} to {refined.fpr.iloc[-1]:.1%} of free test configurations colliding "
            f"(target at most {SPHERES_TARGET_FPR:.0%}: {hit}); the best, {label(best)}, takes {best.single_us_mean:.0f} µs a call and "
            f"{best.batch_us_per_config:.1f} µs per configuration in batches (numpy: a cover pays per call what a batch amortises)."
        )
    return out


def _ratio(r: float) -> str:
    """'2.3x faster than' or '1.8x slower than' for a ratio of times (other over this)."""
    return f"{r:.1f}x faster than" if r >= 1 else f"{1 / r:.1f}x slower than"


def plot_timing(timing: pd.DataFrame, path) -> None:
    """Microseconds per configuration, log scale: one per call (bar, std whisker) and in batches (dot)."""
    t = timing.sort_values("single_us_mean")
    fig, ax = plt.subplots(figsize=(7, 0.28 * len(t) + 1.2))
    y = np.arange(len(t))
    palette = {
        "exact": "tab:gray",
        "spheres": "tab:green",
        "model at scale": "tab:orange",
        "cascade": "tab:purple",
        "verified": "tab:purple",
    }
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
    labels = [label(r) for r in t.itertuples()]
    ax.set_yticks(y, [f"{c} (L={int(L)})" if not pd.isna(L) else c for c, L in zip(labels, t.L)], fontsize=7)
    ax.set_xscale("log")
    ax.set_xlabel(
        "time per configuration [µs] (one thread; grey: exact, green: spheres, orange: at scale, purple: in front of coal)"
    )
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
        verified.round(4),
        "verified",
        "Verified mode (coal confirms every answer short of the high threshold) against coal alone",
    )
    plot_timing(timing, study.figure("timing"))
    values = {
        "advice": recommendation(timing),
        "sentences": timing_sentences(timing),
        "table": md,
        "step": ctx.params.timing.segment_step,
        "verified": None
        if verified.empty
        else {
            "model": verified.iloc[0].model,
            "engine": verified.iloc[0].engine,
            "workloads": [
                {
                    "name": w,
                    "ratio": _ratio(r["speed-up"]),
                    "sent": r["sent to coal"],
                    "fn": r["false negatives"],
                    "fp": r["false positives"],
                }
                for w, r in verified.iterrows()
            ],
        },
        "verified_table": md_verified,
    }
    return lambda prefix: prose("timing", **values, prefix=prefix)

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
# a sphere cover calling at least this share of free configurations colliding resolves nothing
SPHERES_USELESS_FPR = 0.95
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


def _facts(r, name: str | None = None) -> dict:
    """What the sentences say of one timing.csv row: its name and its times and rates."""
    return {
        "name": label(r) if name is None else name,
        "single": r.single_us_mean,
        "ci": r.single_us_ci,
        "std": r.single_us_std,
        "batch": r.batch_us_per_config,
        "batch_speedup": r.batch_speedup,
        "fnr": r.fnr,
        "fpr": r.fpr,
    }


def recommendation(timing: pd.DataFrame, fn: float = FN_TARGET, fp: float = FP_TARGET) -> str:
    """The fastest checker (single call) whose FN rate is at most `fn` and FP rate at most `fp`, computed
    from the table, and the next; a tie where their 95 % intervals overlap; says so when none is
    (templates/timing_advice.md)."""
    ok = candidates(timing, fn, fp)
    best = runner_up = None
    tie = False
    if len(ok):
        r = ok.iloc[0]
        best = _facts(r) | {"needs_data": bool(r["needs training data"]), "exact": r.kind == "exact"}
        if len(ok) > 1:
            runner_up = _facts(ok.iloc[1])
            tie = best["single"] + best["ci"] >= runner_up["single"] - runner_up["ci"]
    advice = {"fn": fn, "fp": fp, "best": best, "next": runner_up, "tie": tie}
    return " ".join(line for line in prose("timing_advice", advice=advice) if line)


def timing_sentences(timing: pd.DataFrame) -> list[str]:
    """The measured ratios against the targets and the paper's anchors (templates/timing_facts.md), for the
    fastest MLP or network (the paper's claim is about neural checkers), against FCL's Python path (the
    paper's kind of baseline) and against Pinocchio's FK with coal, compiled (the exact checker at its
    best); the sphere covers first, then the compiled engine and the checkers in front of coal."""
    models = timing[timing.kind == "model"]
    neural = models[models.family.map(lambda f: FAMILIES[f].table in ("mlp", "nets")).astype(bool)]
    exact_rows = {
        name: _facts(exact(timing, checker, geometry), name)
        for name, checker, geometry in (
            ("precise", "fcl", "precise"),
            ("simplified", "fcl", "simplified"),
            ("coal", "coal", "precise"),
            ("coal_simplified", "coal", "simplified"),
        )
    }
    fastest = None if neural.empty else _facts(neural.sort_values("single_us_mean").iloc[0])
    values = {
        "fastest": fastest,
        "useless": SPHERES_USELESS_FPR,
        "paper": paper.TIMING,
        "targets": {
            "vs_fcl": TARGET_VS_FCL,
            "batch": TARGET_BATCH_GAIN,
            "compiled": TARGET_COMPILED_US,
            "compiled_batch": TARGET_COMPILED_BATCH_US,
        },
        "compiled": _compiled(neural),
        "fronted": [
            _facts(rows.iloc[0]) | {"kind": kind, "sent": rows.iloc[0].sent_to_coal}
            for kind in FRONTED
            if len(rows := timing[timing.kind == kind].sort_values("single_us_mean"))
        ],
        **exact_rows,
        **_covers(timing[timing.kind == "spheres"]),
    }
    return [line for line in prose("timing_facts", **values) if line]


def _compiled(neural: pd.DataFrame) -> dict | None:
    """The MLPs' and networks' single calls and batches compiled against ONNX Runtime (None: none
    compiled), with the names of those within the targets."""
    c, o = (neural[neural.engine == e] for e in ("compiled", "onnx"))
    if c.empty:
        return None
    return {
        "count": len(c),
        "single_low": c.single_us_mean.min(),
        "single_high": c.single_us_mean.max(),
        "onnx_low": o.single_us_mean.min(),
        "onnx_high": o.single_us_mean.max(),
        "batch_low": c.batch_us_per_config.min(),
        "batch_high": c.batch_us_per_config.max(),
        "within": [names.checker(r) for r in c[c.single_us_mean <= TARGET_COMPILED_US].itertuples()],
        "batched": [
            names.checker(r) for r in c[c.batch_us_per_config <= TARGET_COMPILED_BATCH_US].itertuples()
        ],
    }


def _covers(covers: pd.DataFrame) -> dict:
    """The sphere covers' rates: the plain covers' (their names, best first) and those with their tight
    pairs left to coal (the best's times), each None where there is none."""
    plain = covers[covers.engine != REFINED_SPHERES].sort_values("fpr")
    refined = covers[covers.engine == REFINED_SPHERES].sort_values("fpr")
    out = {"plain": None, "refined": None}
    if len(plain):
        out["plain"] = {
            "fnr": plain.fnr.max(),
            "fpr_low": plain.fpr.iloc[0],
            "fpr_high": plain.fpr.iloc[-1],
            "names": [names.checker(r) for r in plain.itertuples()],
        }
    if len(refined):
        best = refined.iloc[0]
        out["refined"] = {
            "fnr": refined.fnr.max(),
            "fpr_low": refined.fpr.iloc[0],
            "fpr_high": refined.fpr.iloc[-1],
            "target": SPHERES_TARGET_FPR,
            "best": label(best),
            "single": best.single_us_mean,
            "batch": best.batch_us_per_config,
        }
    return out


FIGURE_ROWS = 15  # checkers per timing figure, so that every name stays legible
LEGEND_IN = 1.0  # inches under a timing figure's axes for its legend
KIND_COLOURS = {  # bar colour per kind of checker, each named in the figure's legend
    "model": ("tab:blue", "learned model alone"),
    "model at scale": ("tab:orange", "learned model at the paper's scale"),
    "cascade": ("tab:purple", "learned model in front of coal"),
    "verified": ("tab:purple", "learned model in front of coal"),
    "exact": ("tab:gray", "exact (FCL, coal)"),
    "spheres": ("tab:green", "sphere cover"),
}


def candidates(timing: pd.DataFrame, fn: float = FN_TARGET, fp: float = FP_TARGET) -> pd.DataFrame:
    """The checkers the recommendation chooses among (FN rate at most `fn`, FP rate at most `fp`), fastest
    single call first: the first is the recommended one."""
    return timing[(timing.fnr <= fn) & (timing.fpr <= fp)].sort_values("single_us_mean")


def plot_timing(timing: pd.DataFrame, path, title: str, recommended: str | None = None) -> None:
    """Microseconds per configuration of `timing`'s checkers, log scale: one per call (bar coloured by kind,
    its std as a whisker) and in batches (dot); the `recommended` checker's bar hatched and named."""
    from matplotlib.patches import Patch

    t = timing.sort_values("single_us_mean")
    fig, ax = plt.subplots(figsize=(7.5, 0.3 * len(t) + 2.0 + LEGEND_IN))
    y = np.arange(len(t))
    kinds = list(dict.fromkeys(t.kind))
    bars = ax.barh(y, t.single_us_mean, color=[KIND_COLOURS[k][0] for k in t.kind], alpha=0.8)
    spread = ax.errorbar(
        t.single_us_mean, y, xerr=t.single_us_std, fmt="none", ecolor="black", label="std of one call"
    )
    names = [label(r) for r in t.itertuples()]
    handles = [Patch(color=c, alpha=0.8, label=n) for c, n in dict(KIND_COLOURS[k] for k in kinds).items()]
    if recommended in names:
        bars[names.index(recommended)].set(hatch="///", edgecolor="black")
        handles.append(
            Patch(facecolor="white", hatch="///", edgecolor="black", label=f"recommended: {recommended}")
        )
    dots = ax.scatter(
        t.batch_us_per_config, y, color="black", s=12, zorder=3, label="batched, per configuration"
    )
    ax.set_yticks(y, [f"{c} (L={int(L)})" if not pd.isna(L) else c for c, L in zip(names, t.L)], fontsize=7)
    ax.set_xscale("log")
    ax.set_xlabel("µs per configuration, one thread (bar: one call at a time, mean)")
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3, axis="x", which="both")
    ax.invert_yaxis()  # the fastest on top
    fig.legend(handles=[*handles, spread, dots], fontsize=7, loc="lower center", ncol=2, frameon=False)
    fig.tight_layout(rect=(0, LEGEND_IN / fig.get_figheight(), 1, 1))  # the legend below the axes
    fig.savefig(path, dpi=110)
    plt.close(fig)


def timing_figures(study: Study, timing: pd.DataFrame) -> list[tuple[str, str]]:
    """The decision's front-runners in figure timing: the FIGURE_ROWS fastest checkers within the error
    targets, the recommended one marked; every other checker, fastest first, in figures of at most
    FIGURE_ROWS each (timing-rest-1, ...). Returns (name, alt text) per figure."""
    chosen = candidates(timing).iloc[:FIGURE_ROWS]
    out = []
    if len(chosen):
        title = (
            f"The {len(chosen)} fastest checkers with FN rate <= {FN_TARGET:g} and FP rate <= {FP_TARGET:g}"
        )
        plot_timing(chosen, study.figure("timing"), title, label(next(chosen.itertuples())))
        out.append(("timing", "time per configuration, the fastest checkers within the error targets"))
    rest = timing.drop(chosen.index).sort_values("single_us_mean")
    parts = -(-len(rest) // FIGURE_ROWS)
    for i in range(parts):
        part = rest.iloc[i * FIGURE_ROWS : (i + 1) * FIGURE_ROWS]
        plot_timing(part, study.figure(f"timing-rest-{i + 1}"), f"Every other checker ({i + 1} of {parts})")
        out.append(
            (f"timing-rest-{i + 1}", f"time per configuration, every other checker ({i + 1} of {parts})")
        )
    return out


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
    values = {
        "figures": timing_figures(study, timing),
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
                    "ratio": r["speed-up"],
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

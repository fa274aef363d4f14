"""Motion planning with the checkers (beyond the paper; stage `planning`): RRTConnect with each checker,
repair along the logit's gradient, and trajectory optimisation."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

from pipeline.deployment import motion_planning, plan_summaries, repairs
from pipeline.report import names
from pipeline.report.common import Render, Study
from pipeline.report.prose import prose

EDGE_SPEEDUP_TARGET = 2.0  # x: a learned validator in front of coal against coal alone, per state
REPAIR_TARGET = 0.9  # share of colliding configurations repaired


def _times(ratio: float, other: str) -> str:
    """'2.31x faster than <other>' or '3.80x slower than <other>' (a ratio of times, the other's over this);
    NaN (one of the two solved nothing): says the two cannot be compared, and why."""
    if np.isnan(ratio):
        return f"cannot be compared with {other} (no query solved by both)"
    return f"{ratio:.2f}x faster than {other}" if ratio >= 1 else f"{1 / ratio:.2f}x slower than {other}"


def _share(x: float) -> str:
    """A share as a percentage; 'no path' where nothing was solved (NaN)."""
    return "no path" if np.isnan(x) else f"{x:.0%}"


def planning_table(summary: pd.DataFrame) -> pd.DataFrame:
    """The per-validator summary under its labels (pipeline.report.names), times in ms, rounded."""
    cols = [c for c in names.PLANNING_COLUMNS if c in summary]
    t = pd.DataFrame(
        {names.PLANNING_COLUMNS[c][0]: names.PLANNING_COLUMNS[c][1] * summary[c] for c in cols}
    ).set_axis(pd.Index([names.validator(r) for r in summary.itertuples()], name="checker"))
    return t.round(
        {
            "success": 3,
            "checker share": 3,
            "length raw": 2,
            "length simplified": 2,
            "colliding paths": 3,
            "worst penetration [rad]": 3,
            "edges flagged": 3,
            "flagged time share": 3,
            "plan median [ms]": 1,
            "plan p90 [ms]": 1,
            "simplify median [ms]": 1,
        }
    )


def _by_method(rows: pd.DataFrame):
    """`rows` (repair.csv or trajopt.csv) grouped by their method's label, in order of appearance."""
    labels = pd.Series([names.method(r) for r in rows.itertuples()], index=rows.index, name="method")
    return rows.groupby(labels, sort=False)


def repair_table(repair: pd.DataFrame) -> pd.DataFrame:
    """Per repair method (repair.csv, one row per configuration): configurations, success rate, median
    displacement of the successes [rad] and ms per configuration."""
    g = _by_method(repair)
    return pd.DataFrame(
        {
            "configurations": g.size(),
            "success": g.success.mean().round(3),
            "median displacement [rad]": g.apply(lambda d: d[d.success].displacement.median()).round(3),
            "ms per configuration": (1000 * g["seconds per config"].first()).round(2),
        }
    )


def trajopt_table(trajopt: pd.DataFrame) -> pd.DataFrame:
    """Per method (trajopt.csv, one row per query): queries, success under FCL's re-check, median time [ms]
    and median path length of the successes [rad]."""
    columns = ["queries", "success (FCL re-check)", "median time [ms]", "median length [rad] (successes)"]
    if trajopt.empty:  # groupby.apply has no shape to return
        return pd.DataFrame(columns=columns)
    g = _by_method(trajopt)
    return pd.DataFrame(
        {
            "queries": g.size(),
            "success (FCL re-check)": g.success.mean().round(3),
            "median time [ms]": (1000 * g.seconds.median()).round(1),
            "median length [rad] (successes)": g.apply(lambda d: d[d.success].length.median()).round(2),
        },
        columns=columns,
    )


def plot_planning(summary: pd.DataFrame, path) -> None:
    """Median planning time against success rate per checker; hollow red rings mark checkers with
    colliding paths (their share written beside)."""
    fig, ax = plt.subplots(figsize=(11, 5))
    markers = {"fcl": "s", "fcl_simplified": "D", "coal": "P", "alone": "^", "fronted": "o"}  # by group
    for r in summary.itertuples():
        t = 1000 * max(r.plan_median, 1e-3)
        ax.scatter(t, r.success, marker=markers[names.group_id(r)], s=70, label=names.validator(r), zorder=3)
        if r.colliding_paths > 0:  # NaN (nothing solved) compares False
            ax.scatter(t, r.success, s=260, facecolors="none", edgecolors="red", linewidths=1.5, zorder=2)
            ax.annotate(
                f"{r.colliding_paths:.0%} colliding",
                (t, r.success),
                textcoords="offset points",
                xytext=(8, -12),
                color="red",
                fontsize=8,
            )
    ax.set_xscale("log")
    ax.xaxis.set_major_locator(LogLocator(subs=(1, 2, 5)))
    ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    ax.xaxis.set_minor_formatter(NullFormatter())  # minor labels collide on a short log axis
    ax.margins(x=0.2)  # room for the labels beside the outermost points
    ax.set_xlabel("median planning time per solved query [ms] (log)")
    ax.set_ylabel("success rate")
    ax.set_ylim(-0.05, 1.05)
    ax.grid(alpha=0.3)
    # outside: points sit in every corner
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.02, 1), borderaxespad=0)
    ax.set_title(
        "OMPL RRTConnect with each checker (red ring: paths that collide under FCL's fine re-check)",
        fontsize=10,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _learned(s: pd.DataFrame, alone: bool) -> pd.DataFrame:
    """The learned validators of the summary `s`: those alone, or those in front of coal."""
    return s[(s.checker == "learned") & ((s.role == "alone") == alone)]


def _fronted(plans: pd.DataFrame, s: pd.DataFrame) -> list[dict]:
    """Each validator with a learned checker in front of coal against coal alone per state: the median
    planning time over the queries both solved, success, colliding paths, and whether it met the goal."""
    coal = s.loc[motion_planning.COAL_STATES.key]
    rows = []
    for key, r in _learned(s, alone=False).iterrows():
        ratio, n = plan_summaries.speedup(plans, key, motion_planning.COAL_STATES.key)
        equal = r.success >= coal.success and not r.colliding_paths > coal.colliding_paths
        passed = r.get("states_passed_to_coal", np.nan)
        rows.append(
            {
                "name": names.validator(r),
                "times": _times(ratio, "coal alone per state"),
                "n": n,
                "reached": bool(ratio >= EDGE_SPEEDUP_TARGET and equal),
                "success": r.success,
                "colliding": _share(r.colliding_paths),
                "share": r.checker_share,
                "passed": None if pd.isna(passed) else passed,
            }
        )
    return rows


def _repairs(repair: pd.DataFrame, light: str) -> dict:
    """What the template says of the repairs: the configurations, the success of descent on `light`'s
    logit, on the other models' and of rejection sampling."""
    descent = repair[repair.method == repairs.DESCENT]
    mine = descent[descent.model == light]
    return {
        "configurations": len(mine),
        "light": float(mine.success.mean()),
        "target": REPAIR_TARGET,
        "others": [
            (m, g.success.mean()) for m, g in descent[descent.model != light].groupby("model", sort=False)
        ],
        "rejection": repair[repair.method == repairs.REJECTION].success.mean(),
    }


def _values(p, s: pd.DataFrame, plans: pd.DataFrame, models: dict, repair: pd.DataFrame) -> dict:
    """What templates/planning.md states, computed from the summary `s` (indexed by validator key): the
    setting, the speed-ups against coal, the edge bound, the models alone, the repairs."""
    coal = s.loc[motion_planning.COAL_STATES.key]
    first = s[(s.checker == "learned") & (s.role == "first")].iloc[0]
    fcl = s.loc[motion_planning.FCL_EDGES.key]
    light = models["lightest_mlp"]
    return {
        "p": p,
        "queries": int(fcl.queries),
        "light": light,
        "best": models["best"],
        "best_gradient": models["best_with_gradient"],
        "coal_states": names.validator(motion_planning.COAL_STATES),
        "target": EDGE_SPEEDUP_TARGET,
        "fronted": _fronted(plans, s),
        "coal": {
            "success": coal.success,
            "colliding": _share(coal.colliding_paths),
            "share": coal.checker_share,
            # even free checks plan at most this much faster: the rest of planning stays
            "bound": 1 / max(1 - coal.checker_share, 1e-9),
        },
        "edges": {
            "asked": int(fcl.edges),
            "flagged": fcl.edges_flagged,
            "flagged_time": fcl.flagged_time_share,
            # the most a learned-first validator could save: the time on the edges that collide (a perfect
            # model rejects those for nothing and passes every free edge on to the exact checker)
            "bound": 1 / max(1 - fcl.flagged_time_share, 1e-9),
            "first_flagged": first.edges_flagged,
            "first_edges": int(first.edges),
            "first_confirmed": int(first.edges_confirmed),
        },
        "alone": [
            {
                "name": names.validator(r),
                "success": r.success,
                "colliding": r.colliding_paths,
                "penetration": r.worst_penetration,
                "rejected": int(r.endpoints_rejected),
                "queries": int(r.queries),
            }
            for _, r in _learned(s, alone=True).iterrows()
        ],
        "repair": _repairs(repair, light),
    }


def _tables(
    study: Study, summary: pd.DataFrame, repair: pd.DataFrame, trajopt: pd.DataFrame
) -> dict[str, str]:
    """Tables planning, repair and trajopt, written; their Markdown by name."""
    return {
        "planning": study.table(
            planning_table(summary),
            "planning",
            "RRTConnect with each checker: success, time, calls, path length, fine re-check",
        ),
        "repair": study.table(
            repair_table(repair),
            "repair",
            "Repairing colliding configurations: gradient descent on the logit against rejection sampling",
        ),
        "trajopt": study.table(
            trajopt_table(trajopt),
            "trajopt",
            "CHOMP-style trajectory optimisation against RRTConnect with simplification",
        ),
    }


def section(study: Study) -> Render:
    """From the planning stage's plans, planning, repair and trajopt CSVs and its stage.json: tables planning,
    repair and trajopt, figure planning (time against success) and the section with the speed-ups."""
    ctx = study.ctx
    p, models = ctx.params.planning, study.stages["planning"]["summary"]["models"]
    plans, summary, repair, trajopt = (
        pd.read_csv(ctx.input("planning", name)) for name in ("plans", "planning", "repair", "trajopt")
    )
    md = _tables(study, summary, repair, trajopt)
    plot_planning(summary, study.figure("planning"))
    values = _values(p, summary.set_index("validator", drop=False), plans, models, repair)
    return lambda prefix: prose("planning", **values, tables=md, prefix=prefix)

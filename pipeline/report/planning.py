"""Motion planning with the checkers (beyond the paper; stage `planning`): RRTConnect with each checker,
repair along the logit's gradient, and trajectory optimisation."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

from pipeline.deployment import motion_planning, plan_summaries, repairs
from pipeline.report.common import Render, Study
from pipeline.report.prose import prose

EDGE_SPEEDUP_TARGET = 2.0  # x: a learned validator in front of coal against coal alone, per state
FRONTED = "learned + coal"  # the validators' kind of a learned checker in front of coal
REPAIR_TARGET = 0.9  # share of colliding configurations repaired
FCL_BATCHED = "FCL's batched edges"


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
    """The per-checker summary with readable units (ms) and rounding."""
    t = summary.set_index("checker").drop(columns="kind")
    for col in ("plan median [s]", "plan p90 [s]", "simplify median [s]"):
        t[col.replace("[s]", "[ms]")] = (1000 * t.pop(col)).round(1)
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
        }
    )


def repair_table(repair: pd.DataFrame) -> pd.DataFrame:
    """Per repair method (repair.csv, one row per configuration): configurations, success rate, median
    displacement of the successes [rad] and ms per configuration."""
    g = repair.groupby("method", sort=False)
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
    g = trajopt.groupby("method", sort=False)
    columns = ["queries", "success (FCL re-check)", "median time [ms]", "median length [rad] (successes)"]
    if trajopt.empty:  # groupby.apply has no shape to return
        return pd.DataFrame(columns=columns)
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
    markers = {"FCL": "s", "FCL simplified": "D", "coal": "P", "learned alone": "^", FRONTED: "o"}
    for r in summary.to_dict("records"):
        t = 1000 * max(r["plan median [s]"], 1e-3)
        ax.scatter(t, r["success"], marker=markers.get(r["kind"], "o"), s=70, label=r["checker"], zorder=3)
        if r["colliding paths"] > 0:  # NaN (nothing solved) compares False
            ax.scatter(t, r["success"], s=260, facecolors="none", edgecolors="red", linewidths=1.5, zorder=2)
            ax.annotate(
                f"{r['colliding paths']:.0%} colliding",
                (t, r["success"]),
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
    ax.legend(
        fontsize=8, loc="upper left", bbox_to_anchor=(1.02, 1), borderaxespad=0
    )  # outside: points sit in every corner
    ax.set_title(
        "OMPL RRTConnect with each checker (red ring: paths that collide under FCL's fine re-check)",
        fontsize=10,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _fronted(plans: pd.DataFrame, s: pd.DataFrame) -> list[dict]:
    """Each validator with a learned checker in front of coal against coal alone per state: the median
    planning time over the queries both solved, success, colliding paths, and whether it met the goal."""
    coal = s.loc[motion_planning.COAL_STATES]
    rows = []
    for name, r in s[s.kind == FRONTED].iterrows():
        ratio, n = plan_summaries.speedup(plans, name, motion_planning.COAL_STATES)
        equal = r.success >= coal.success and not r["colliding paths"] > coal["colliding paths"]
        passed = r.get("states passed to coal", np.nan)
        rows.append(
            {
                "name": name,
                "times": _times(ratio, "coal alone per state"),
                "n": n,
                "reached": bool(ratio >= EDGE_SPEEDUP_TARGET and equal),
                "success": r.success,
                "colliding": _share(r["colliding paths"]),
                "share": r["checker share"],
                "passed": None if pd.isna(passed) else passed,
            }
        )
    return rows


def _values(p, s: pd.DataFrame, plans: pd.DataFrame, models: dict, rep: pd.DataFrame) -> dict:
    """What templates/planning.md states, computed: the setting, the speed-ups against coal, the edge
    bound, the models alone, the repairs."""
    coal = s.loc[motion_planning.COAL_STATES]
    first_name = s.index[s.index.str.contains(motion_planning.FIRST_ON_EDGES)][0]
    first, fcl = s.loc[first_name], s.loc[motion_planning.FCL_EDGES]
    light = models["lightest MLP"]
    mlp_repair = f"{repairs.DESCENT_PREFIX}{light})"
    return {
        "p": p,
        "queries": int(fcl.queries),
        "light": light,
        "best": models["best"],
        "best_gradient": models["best with a gradient"],
        "coal_states": motion_planning.COAL_STATES,
        "target": EDGE_SPEEDUP_TARGET,
        "fronted": _fronted(plans, s),
        "coal": {
            "success": coal.success,
            "colliding": _share(coal["colliding paths"]),
            "share": coal["checker share"],
            # even free checks plan at most this much faster: the rest of planning stays
            "bound": 1 / max(1 - coal["checker share"], 1e-9),
        },
        "edges": {
            "asked": int(fcl.edges),
            "flagged": fcl["edges flagged"],
            "flagged_time": fcl["flagged time share"],
            # the most a learned-first validator could save: the time on the edges that collide (a perfect
            # model rejects those for nothing and passes every free edge on to the exact checker)
            "bound": 1 / max(1 - fcl["flagged time share"], 1e-9),
            "first_flagged": first["edges flagged"],
            "first_edges": int(first.edges),
            "first_confirmed": int(first["edges confirmed"]),
        },
        "alone": [
            {
                "name": name,
                "success": r.success,
                "colliding": r["colliding paths"],
                "penetration": r["worst penetration [rad]"],
                "rejected": int(r["endpoints rejected"]),
                "queries": int(r.queries),
            }
            for name, r in s[s.kind == "learned alone"].iterrows()
        ],
        "repair": {
            "configurations": int(rep.loc[mlp_repair, "configurations"]),
            "light": float(rep.loc[mlp_repair, "success"]),
            "target": REPAIR_TARGET,
            "others": [
                (m.removeprefix(repairs.DESCENT_PREFIX).rstrip(")"), r.success)
                for m, r in rep.iterrows()
                if m.startswith(repairs.DESCENT_PREFIX) and m != mlp_repair
            ],
            "rejection": rep.loc["rejection sampling", "success"],
        },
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
    values = _values(p, summary.set_index("checker"), plans, models, repair_table(repair))
    return lambda prefix: prose("planning", **values, tables=md, prefix=prefix)

"""Motion planning with the checkers (beyond the paper; stage `planning`): RRTConnect with each checker,
repair along the logit's gradient, and trajectory optimisation."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

from pipeline.deployment import motion_planning, plan_summaries, repairs
from pipeline.report.common import Render, Study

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


def _setting(p, fcl: pd.Series, models: dict) -> str:
    """The paragraph that says how the planning experiment is set up."""
    return (
        f"The paper claims its checker's speed matters for motion planning; here it plans. {int(fcl.queries)} queries, the same for every checker: "
        f"start and goal free by FCL on the precise model, the goal within {p.query_radius:g} rad per joint of its start, the straight edge between them colliding. "
        f"OMPL's RRTConnect ({p.time_limit:g} s per query), then its path simplification (at most {p.simplify_limit:g} s, timed apart), edges checked every "
        f"{p.resolution:g} rad. 'Per state' is OMPL's default (each interpolated state one call); 'batched edges' sends all of an edge's states in one call. "
        f"Learned models: {models['lightest MLP']}, the exported MLP with the fewest weights (the MLPs' single-call times lie within one standard deviation of each other, so the fastest would change from run to run), and the exported model of best validation accuracy ({models['best']}), alone at their "
        f"safe thresholds; {models['lightest MLP']} compiled in front of coal on the precise model: verified per state (coal answers every state short of the card's high threshold), "
        f"as a cascade per state (free below the safe threshold, collision at or above the high one, coal in between) and learned first on edges at threshold {p.first_threshold:g} (coal confirms "
        f"every edge it calls free). Every returned path is re-checked by FCL on the precise model every {p.recheck_step:g} rad per joint; the penetration is the joint-space "
        f"length of its longest stretch inside collision. FCL here is the labels' own Python path (`SelfCollisionChecker`); '{motion_planning.COAL_STATES}' is the decision table's compiled exact checker, the same labels. "
        f"One process, one thread, one run: compare ratios, not absolute times."
    )


def _speedups(plans: pd.DataFrame, s: pd.DataFrame) -> list[str]:
    """Each validator with a learned checker in front of coal against coal alone per state: the median
    planning time over the queries both solved, success and colliding paths, against the goal."""
    coal = s.loc[motion_planning.COAL_STATES]
    out = []
    for name, r in s[s.kind == FRONTED].iterrows():
        ratio, n = plan_summaries.speedup(plans, name, motion_planning.COAL_STATES)
        equal = r.success >= coal.success and not r["colliding paths"] > coal["colliding paths"]
        reached = ratio >= EDGE_SPEEDUP_TARGET and equal
        out.append(
            f"- {name} plans {_times(ratio, 'coal alone per state')} (median planning time over the {n} queries both solved; goal at least "
            f"{EDGE_SPEEDUP_TARGET:g}x at equal success with no more colliding paths: {'reached' if reached else 'missed'}); success {r.success:.0%} against "
            f"{coal.success:.0%}, colliding paths {_share(r['colliding paths'])} against {_share(coal['colliding paths'])}, checker share of planning time "
            f"{r['checker share']:.0%} against {coal['checker share']:.0%}"
            + (
                f"; it passed {r['states passed to coal']:.0%} of the states it was asked on to coal"
                if not pd.isna(r.get("states passed to coal", np.nan))
                else ""
            )
            + "."
        )
    bound = 1 / max(1 - coal["checker share"], 1e-9)
    return out + [
        f"- Why not more: with coal alone the checks take {coal['checker share']:.0%} of planning time, so even free checks would plan at most {bound:.1f}x "
        "faster, and a cascade still pays coal on every state it passes on (the shares above). "
        "Planning times are over solved queries; a failure costs the time limit. Colliding paths are those FCL's fine re-check finds inside collision "
        "between the planner's states: the planner's edge resolution, the same for every validator."
    ]


def _why(first: pd.Series, fcl: pd.Series, light: str) -> str:
    """Why a learned-first edge validator saves what it saves: the share of FCL's edge time on colliding
    edges, and how many edges the model passed on to coal."""
    # the most a learned-first validator could save: the time on the edges that collide (a perfect
    # model rejects those for nothing and passes every free edge on to the exact checker)
    bound = 1 / max(1 - fcl["flagged time share"], 1e-9)
    return (
        f"- Edges: of the {int(fcl.edges):,} edges RRTConnect and the simplifier asked FCL's batched validator about, {fcl['edges flagged']:.0%} collided, "
        f"taking {fcl['flagged time share']:.0%} of its edge time. A safe validator must still confirm every free edge exactly, so even a perfect model, "
        f"rejecting every colliding edge for nothing and no free one, would save at most {bound:.2f}x of the edge checks. {light} rejected "
        f"{first['edges flagged']:.0%} of its {int(first.edges):,} edges and passed {int(first['edges confirmed']):,} on to coal."
    )


def _alone(name: str, r: pd.Series) -> str:
    """One learned model planning alone: its success, colliding paths and wrongly rejected endpoints."""
    return (
        f"- {name}: success {r.success:.0%}; "
        + (
            f"{r['colliding paths']:.0%} of its paths collide (worst penetration {r['worst penetration [rad]']:.3f} rad); "
            if r.success > 0
            else "no path to re-check; "
        )
        + f"start or goal wrongly called colliding in {int(r['endpoints rejected'])} of {int(r.queries)} queries: the price of planning on the model alone."
    )


def _repair(p, models: dict, rep: pd.DataFrame) -> str:
    """The repair paragraph: descent on each logit against rejection sampling."""
    mlp_repair = f"{repairs.DESCENT_PREFIX}{models['lightest MLP']})"
    grad_ok = float(rep.loc[mlp_repair, "success"])
    return (
        f"With the TorchScript logit of {models['lightest MLP']} (the lightest exported MLP) and of {models['best with a gradient']} (the exported model of best "
        f"validation accuracy with a gradient): {int(rep.loc[mlp_repair, 'configurations'])} colliding test configurations are descended along the normalised gradient of the logit ({p.repair.step:g} rad a step, at most {p.repair.max_steps} steps a round) "
        f"until the logit is {p.repair.margin:g} below that of threshold {p.first_threshold:g}; FCL on the precise model confirms each, and a rejected one is pushed on with the margin doubled "
        f"(up to {p.repair.rounds} rounds). The baseline draws {p.repair.samples} configurations in a box of half-width {p.repair.radius:g} rad around the colliding one, "
        f"doubling it up to {p.repair.max_radius:g} rad, and keeps the nearest FCL-free draw. Descent on {models['lightest MLP']}'s logit succeeds on {grad_ok:.0%} "
        f"(target at least {REPAIR_TARGET:.0%}: {'reached' if grad_ok >= REPAIR_TARGET else 'missed'})"
        + "".join(
            f"; on {m.removeprefix(repairs.DESCENT_PREFIX).rstrip(')')}'s, {r.success:.0%}"
            for m, r in rep.iterrows()
            if m.startswith(repairs.DESCENT_PREFIX) and m != mlp_repair
        )
        + f"; rejection sampling {rep.loc['rejection sampling', 'success']:.0%}."
    )


def _trajopt(p, light: str) -> str:
    """The trajectory optimisation paragraph."""
    o = p.trajopt
    return (
        f"Trajectory optimisation bends the straight path of each of the first {o.queries} queries ({o.waypoints} waypoints, {o.subdivisions} model "
        f"states per segment, Adam at {o.learning_rate:g}, at most {o.iterations} steps) on a sharp softplus of {light}'s logit above "
        f"its safe threshold's less {o.margin:g} (the model plans alone here) plus {o.smoothness:g} x the squared segment lengths; success means "
        f"FCL's fine re-check finds no collision. RRTConnect's row is the batched-FCL planner above on the same queries."
    )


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
    s = summary.set_index("checker")
    first_name = s.index[s.index.str.contains(motion_planning.FIRST_ON_EDGES)][0]
    first, fcl = s.loc[first_name], s.loc[motion_planning.FCL_EDGES]
    paragraphs = {
        "setting": _setting(p, fcl, models),
        "speedups": _speedups(plans, s),
        "why": _why(first, fcl, models["lightest MLP"]),
        "alone": [_alone(name, r) for name, r in s[s.kind == "learned alone"].iterrows()],
        "repair": _repair(p, models, repair_table(repair)),
        "trajopt": _trajopt(p, models["lightest MLP"]),
    }

    def render(prefix: str) -> list[str]:
        return [
            "",
            "## Motion planning with the checkers (beyond the paper)",
            "",
            paragraphs["setting"],
            "",
            *paragraphs["speedups"],
            paragraphs["why"],
            *paragraphs["alone"],
            "",
            md["planning"],
            "",
            f"![planning time against success]({prefix}planning.png)",
            "",
            "### Gradients at work: repair and trajectory optimisation",
            "",
            paragraphs["repair"],
            "",
            md["repair"],
            "",
            paragraphs["trajopt"],
            "",
            md["trajopt"],
        ]

    return render

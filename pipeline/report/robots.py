"""The study across robots' outputs (results/robots/): its table of gains (robots_study.gains), their figure,
the planning table from the robots that plan, and report.md (templates/robots.md)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from pipeline.deployment import motion_planning, plan_summaries  # noqa: E402
from pipeline.engine import declarations  # noqa: E402
from pipeline.engine.atomic import write_text  # noqa: E402
from pipeline.report import names  # noqa: E402
from pipeline.report.names import GROUPS  # noqa: E402
from pipeline.report.planning import EDGE_SPEEDUP_TARGET  # noqa: E402
from pipeline.report.prose import prose  # noqa: E402
from pipeline.studies.robots_study import StudyConfig, gains  # noqa: E402


def write(study: StudyConfig, root: Path) -> None:
    """The study's outputs in `root`, from the robots' stages robots_study.run ran there."""
    write_outputs(gains(study, root), planning(study, root), study, root)


def planning(study: StudyConfig, root: Path) -> pd.DataFrame:
    """One row per planning robot and validator (coal alone and the learned ones in front of it): success,
    median planning time, its ratio to coal's over the queries both solved, colliding paths after the
    fine re-check, the checker's share of planning time and a cascade's share of states passed to coal;
    from each robot's planning stage."""
    coal_key = motion_planning.COAL_STATES.key
    rows = []
    for name in study.planning:
        summary = pd.read_csv(declarations.artefact(root / name, "planning", "planning"))
        plans = pd.read_csv(declarations.artefact(root / name, "planning", "plans"))
        solved = int(plans[plans.validator == coal_key].solved.astype(bool).sum())
        # side by side: coal alone, and the lightest MLP in front of coal
        planned = (summary.validator == coal_key) | (
            (summary.checker == "learned") & (summary.role != "alone")
        )
        for r in summary[planned].itertuples():
            ratio, both = (
                (1.0, solved)
                if r.validator == coal_key
                else plan_summaries.speedup(plans, r.validator, coal_key)
            )
            rows.append(
                {
                    "robot": name,
                    "validator": names.validator(r),
                    "kind": names.group(r),
                    "queries": r.queries,
                    "success": r.success,
                    "endpoints rejected": r.endpoints_rejected,
                    "plan median [ms]": 1000 * r.plan_median,
                    "speed-up over coal": ratio,
                    "queries both solved": both,
                    "colliding paths": r.colliding_paths,
                    "checker share": r.checker_share,
                    "states passed to coal": getattr(r, "states_passed_to_coal", np.nan),
                }
            )
    return pd.DataFrame(rows)


def answer(table: pd.DataFrame, alpha: float) -> dict:
    """The study's answer (templates/robots.md's "Answer."): per robot-model pair significantly up or down
    after Holm, and the robots where the gain holds for at least one model."""
    significant = table.significant.astype(bool)
    return {
        "models": table.model.nunique(),
        "tests": len(table),
        "alpha": alpha,
        "up": int((significant & (table["gain [points]"] > 0)).sum()),
        "down": int((significant & (table["gain [points]"] < 0)).sum()),
        "held": [
            r
            for r, g in table.groupby("robot", sort=False)
            if (g.significant.astype(bool) & (g["gain [points]"] > 0)).any()
        ],
    }


def plot_gains(table: pd.DataFrame, path: Path) -> None:
    """Gain in points per robot (groups) and model (bars) with its 95 % interval; a star above a significant one."""
    models = list(dict.fromkeys(table.model))
    robots = list(dict.fromkeys(table.robot))
    width = 0.8 / len(models)
    fig, ax = plt.subplots(figsize=(1.6 + 1.5 * len(robots), 4))
    for i, model in enumerate(models):
        g = table[table.model == model].set_index("robot").loc[robots]
        x = np.arange(len(robots)) + (i - (len(models) - 1) / 2) * width
        err = np.abs(g[["CI low [points]", "CI high [points]"]].to_numpy().T - g["gain [points]"].to_numpy())
        ax.bar(x, g["gain [points]"], width, yerr=err, capsize=2, label=model)
        for xi, (gain, sig) in zip(x, zip(g["gain [points]"], g.significant)):
            if sig:
                ax.annotate("*", (xi, gain), ha="center", va="bottom" if gain >= 0 else "top", fontsize=12)
    ax.axhline(0, color="black", lw=0.8)
    ax.set_xticks(np.arange(len(robots)), robots)
    ax.set_ylabel("test accuracy gain at chosen L [points]")
    ax.set_title("Positional encoding's gain per robot (95 % paired CI; * significant after Holm)")
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_outputs(table: pd.DataFrame, plans: pd.DataFrame, study: StudyConfig, root: Path) -> None:
    """gains() `table` written to <root>/gains.csv, its plot to gains.png, planning() `plans` to
    planning.csv, and report.md: the answer sentence, each robot's facts, the table (p starred where
    significant) and the planning table."""
    table.to_csv(root / "gains.csv", index=False)
    plans.to_csv(root / "planning.csv", index=False)
    plot_gains(table, root / "gains.png")
    shown = table.assign(
        **{
            "gain 95% CI [points]": [
                "n/a" if np.isnan(lo) else f"[{lo:+.2f}, {hi:+.2f}]"
                for lo, hi in zip(table["CI low [points]"], table["CI high [points]"])
            ],
            "p (paired t)": table["p (paired t)"].map(lambda p: "n/a" if np.isnan(p) else f"{p:.2g}"),
            "p (Holm)": [
                "n/a" if np.isnan(q) else f"{q:.2g}" + (" *" if sig else "")
                for q, sig in zip(table["p (Holm)"], table.significant)
            ],
        }
    ).drop(columns=["significant", "compute [min]", "CI low [points]", "CI high [points]"])
    robots = [
        {
            "name": r,
            "joints": g.joints.iloc[0],
            "rate": g["raw collision rate"].iloc[0],
            "triangles": g.triangles.iloc[0],
            "minutes": g["compute [min]"].iloc[0],
        }
        for r, g in table.groupby("robot", sort=False)
    ]
    values = {
        **answer(table, study.alpha),
        "robots": robots,
        "table": shown[["robot", "model", *shown.columns.drop(["robot", "model"])]]
        .round(4)
        .to_markdown(index=False),
        "planning": _planning(plans),
    }
    write_text(root / "report.md", "\n".join(prose("robots", **values)))


def _planning(plans: pd.DataFrame) -> dict | None:
    """What the report's planning section says (None: no robot planned): per robot the fastest validator
    in front of coal against coal alone, those at least EDGE_SPEEDUP_TARGET x coal's speed at coal's
    success, and the table."""
    if plans.empty:
        return None
    coal_kind = GROUPS["coal"]
    best = []
    for robot, g in plans.groupby("robot", sort=False):
        fronted = g[g.kind != coal_kind].sort_values("speed-up over coal", ascending=False)
        if len(fronted) and (g.kind == coal_kind).any():
            r, coal = fronted.iloc[0], g[g.kind == coal_kind].iloc[0]
            best.append(
                {
                    "robot": robot,
                    "validator": r.validator,
                    "speedup": r["speed-up over coal"],
                    "both": int(r["queries both solved"]),
                    "success": r.success,
                    "coal_success": coal.success,
                    "colliding": r["colliding paths"],
                    "coal_colliding": coal["colliding paths"],
                }
            )
    coal_success = plans.robot.map(plans[plans.kind == coal_kind].set_index("robot").success)
    reached = plans[
        (plans.kind != coal_kind)
        & (plans["speed-up over coal"] >= EDGE_SPEEDUP_TARGET)
        & (plans.success >= 1.0 * coal_success)
    ]
    return {
        "best": best,
        "reached": [{"validator": r.validator, "robot": r.robot} for r in reached.itertuples()],
        "target": EDGE_SPEEDUP_TARGET,
        "table": plans.round(3).to_markdown(index=False),
    }

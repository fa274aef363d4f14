"""The planning stage's plans.csv per checker: success, planning time, the checker's share of it, calls,
path lengths, the fine re-check; and the speed-up of one checker over another on the queries both solved."""

from __future__ import annotations

import pandas as pd

from pipeline.deployment.motion_planning import ENDPOINTS_REJECTED


def summarise_plans(plans: pd.DataFrame) -> pd.DataFrame:
    """Per checker (plans.csv of the planning stage): success rate, planning time over the solved
    queries (median, p90), the checker's share of it, calls, path lengths and the fine re-check's
    colliding share and worst penetration."""
    solved_columns = [
        "plan_s",
        "simplify_s",
        "checker_plan_s",
        "calls",
        "configurations",
        "length_raw",
        "length_simplified",
        "collides",
        "penetration",
    ]
    plans = plans.reindex(
        columns=[*plans.columns, *(c for c in solved_columns if c not in plans)]
    )  # absent when no query was tried or solved
    rows = []
    for (name, kind), g in plans.groupby(["checker", "kind"], sort=False):
        s = g[g.solved]
        rows.append(
            {
                "checker": name,
                "kind": kind,
                "queries": len(g),
                "success": g.solved.mean(),
                "endpoints rejected": int((g.reason == ENDPOINTS_REJECTED).sum()),
                "plan median [s]": s.plan_s.median(),
                "plan p90 [s]": s.plan_s.quantile(0.9),
                "simplify median [s]": s.simplify_s.median(),
                "checker share": s.checker_plan_s.sum() / max(s.plan_s.sum(), 1e-12),
                "calls median": s.calls.median(),
                "configurations median": s.configurations.median(),
                "length raw": s.length_raw.median(),
                "length simplified": s.length_simplified.median(),
                "colliding paths": s.collides.astype(float).mean(),
                "worst penetration [rad]": s.penetration.max(),
            }
        )
    return pd.DataFrame(rows)


def speedup(plans: pd.DataFrame, fast: str, slow: str) -> tuple[float, int]:
    """(median planning time of `slow` over that of `fast` on the queries both solved, their count)."""
    solved = plans[plans.solved.astype(bool)]
    # reindex: a checker that solved no query has no column (the Unitree Z1's learned-first validator)
    t = solved.pivot(index="query", columns="checker", values="plan_s").reindex(columns=[fast, slow]).dropna()
    return (float(t[slow].median() / t[fast].median()) if len(t) else float("nan")), len(t)

"""The planning stage's plans.csv per validator: success, planning time, the checker's share of it, calls,
path lengths, the fine re-check; and the speed-up of one checker over another on the queries both solved."""

from __future__ import annotations

import pandas as pd

from pipeline.deployment.motion_planning import ENDPOINTS_REJECTED, ID_COLUMNS


def summarise_plans(plans: pd.DataFrame) -> pd.DataFrame:
    """Per validator (plans.csv of the planning stage; its id columns kept): success rate, planning time
    over the solved queries in seconds (median, p90), the checker's share of it, calls, path lengths [rad]
    and the fine re-check's colliding share and worst penetration [rad]."""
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
    # absent when no query was tried or solved
    plans = plans.reindex(columns=[*plans.columns, *(c for c in solved_columns if c not in plans)])
    rows = []
    for _, g in plans.groupby("validator", sort=False):
        s = g[g.solved]
        rows.append(
            g.iloc[0][ID_COLUMNS].to_dict()
            | {
                "queries": len(g),
                "success": g.solved.mean(),
                "endpoints_rejected": int((g.reason == ENDPOINTS_REJECTED).sum()),
                "plan_median": s.plan_s.median(),
                "plan_p90": s.plan_s.quantile(0.9),
                "simplify_median": s.simplify_s.median(),
                "checker_share": s.checker_plan_s.sum() / max(s.plan_s.sum(), 1e-12),
                "calls_median": s.calls.median(),
                "configurations_median": s.configurations.median(),
                "length_raw": s.length_raw.median(),
                "length_simplified": s.length_simplified.median(),
                "colliding_paths": s.collides.astype(float).mean(),
                "worst_penetration": s.penetration.max(),
            }
        )
    return pd.DataFrame(rows)


def speedup(plans: pd.DataFrame, fast: str, slow: str) -> tuple[float, int]:
    """(median planning time of validator `slow` over that of `fast` (their keys) on the queries both
    solved, their count)."""
    solved = plans[plans.solved.astype(bool)]
    # reindex: a validator that solved no query has no column (the Unitree Z1's learned-first validator)
    t = (
        solved.pivot(index="query", columns="validator", values="plan_s")
        .reindex(columns=[fast, slow])
        .dropna()
    )
    return (float(t[slow].median() / t[fast].median()) if len(t) else float("nan")), len(t)

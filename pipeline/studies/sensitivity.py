"""Convergence as a measurement: the models of the MLP and network tables retrained under a longer rule
(train.convergence's patience and epoch cap times a factor) on train's first repeats, and what changed.

A row (model, L) is converged when the mean change of its test accuracy is under the tolerance and the
95 % paired interval of that change holds 0; trainings that ended on the same weights (the longer
patience found nothing better) change by exactly 0 and are converged too. The tables' verdicts (best
encoded L against L = 0, Holm within each table) are recomputed on the same repeats under both rules.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pandas as pd

from pipeline.learning.families import FAMILIES
from pipeline.learning.train import Task
from pipeline.studies import statistics

TABLES = ("mlp", "nets")  # the report tables whose models it retrains (the paper's Tables 2 and 3)


def longer(task: Task, factor: float) -> Task:
    """The task with its engine's patience and epoch cap multiplied by `factor`."""
    e = task.engine
    patience = None if e.patience is None else e.patience * factor
    return replace(task, engine=replace(e, patience=patience, max_epochs=round(e.max_epochs * factor)))


def tasks(
    train_tasks: list[Task], selection: pd.DataFrame, repeats: int, factor: float, models: list[str] | None
) -> list[Task]:
    """The longer-rule twins of train's tasks of the MLP and network tables (or of `models`), at L = 0 and
    at each model's chosen L (`selection`, indexed by model), repeats 0..repeats-1."""
    tabled = {t.model for t in train_tasks if FAMILIES[t.family].table in TABLES}
    unknown = sorted(set(models or ()) - tabled)
    if unknown:
        raise ValueError(
            f"sensitivity.models: {unknown} are not in the MLP or network tables {sorted(tabled)}"
        )
    keep = [
        t
        for t in train_tasks
        if FAMILIES[t.family].table in TABLES
        and (models is None or t.model in models)
        and t.repeat < repeats
        and t.L in (0, int(selection.loc[t.model, "chosen_L"]))
    ]
    return [longer(t, factor) for t in keep]


def paired_runs(rule: pd.DataFrame, long: pd.DataFrame) -> pd.DataFrame:
    """Train's runs (`rule`) matched with the longer rule's (`long`) on (model, L, repeat): one row each, the
    long run's columns suffixed '_long'; only the runs the longer rule retrained."""
    keys = ["model", "L", "repeat"]
    return rule.merge(long[keys + ["test_accuracy", "n_iter", "best_epoch"]], on=keys, suffixes=("", "_long"))


def table(rule: pd.DataFrame, long: pd.DataFrame, tolerance: float) -> pd.DataFrame:
    """Per (model, L): repeats, mean test accuracy under the rule and the longer one, the mean change in
    points with its 95 % paired interval, median epochs run and kept under each, and `converged`."""
    rows = []
    for (model, L), g in paired_runs(rule, long).groupby(["model", "L"], sort=False):
        g = g.set_index("repeat")
        _, low, high, _ = statistics.paired(g.test_accuracy_long, g.test_accuracy)
        change = float((g.test_accuracy_long - g.test_accuracy).mean())
        same = bool(np.allclose(g.test_accuracy_long, g.test_accuracy, rtol=0, atol=1e-12))
        rows.append(
            {
                "model": model,
                "family": g.family.iloc[0],
                "L": int(L),
                "repeats": len(g),
                "accuracy_rule": g.test_accuracy.mean(),
                "accuracy_longer": g.test_accuracy_long.mean(),
                "change_points": 100 * change,
                "ci_low_points": 100 * low,
                "ci_high_points": 100 * high,
                "epochs_rule": g.n_iter.median(),
                "epochs_longer": g.n_iter_long.median(),
                "best_epoch_rule": g.best_epoch.median(),
                "best_epoch_longer": g.best_epoch_long.median(),
                "converged": same or bool(abs(change) < tolerance and low <= 0 <= high),
            }
        )
    return pd.DataFrame(rows)


def verdicts(rule: pd.DataFrame, long: pd.DataFrame, alpha: float) -> pd.DataFrame:
    """Per model: the table's verdict (chosen L against L = 0, paired t-test over the retrained repeats,
    Holm within the table) under the rule and under the longer rule, and whether it changed. Both are
    computed on the same repeats and L, so only the training length differs."""
    retrained = rule.merge(long[["model", "L", "repeat"]], on=["model", "L", "repeat"])
    out = []
    for table_name in TABLES:
        per_rule = {}
        for name, runs in (("rule", retrained), ("longer", long)):
            runs = runs[statistics.in_table(runs, table_name)]
            if runs.empty:
                continue
            cmp = statistics.corrected(statistics.compare(runs, alpha), alpha).set_index("model")
            per_rule[name] = cmp
        if not per_rule:
            continue
        a, b = per_rule["rule"], per_rule["longer"]
        out.append(
            pd.DataFrame(
                {
                    "table": table_name,
                    "L": a.chosen_L,
                    "gain_rule_points": a.gain_points,
                    "p_holm_rule": a.p_holm,
                    "verdict_rule": _verdict(a),
                    "gain_longer_points": b.gain_points,
                    "p_holm_longer": b.p_holm,
                    "verdict_longer": _verdict(b),
                }
            )
        )
    v = pd.concat(out).rename_axis("model").reset_index()
    v["changed"] = v.verdict_rule != v.verdict_longer
    return v


def _verdict(cmp: pd.DataFrame) -> pd.Series:
    """'gain', 'loss' (significant after Holm, by the sign of the change) or 'none', per model."""
    sign = np.where(cmp.gain_points > 0, "gain", "loss")
    return pd.Series(np.where(cmp.significant_holm, sign, "none"), index=cmp.index)

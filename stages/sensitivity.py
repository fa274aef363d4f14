"""sensitivity: whether train's networks have learned. The models of the MLP and network tables
(`sensitivity.models`, or all of them) retrained at L = 0 and at their chosen L under train.convergence's
patience and epoch cap times `sensitivity.factor`, on train's first `sensitivity.repeats` repeats (the
same seeds and rows), resumable run by run (pipeline.studies.sensitivity).

Writes runs.csv (train's columns, one row per longer-rule run), sensitivity.csv (per model and L: mean
test accuracy under both rules, the paired change with its 95 % interval, epochs run and kept, whether it
converged) and verdicts.csv (per model: the table's Holm verdict on those repeats under both rules).
"""

from __future__ import annotations

import json
from typing import TYPE_CHECKING

import pandas as pd

from pipeline.learning import selection, train
from pipeline.learning.splits import load_splits
from pipeline.studies import sensitivity

if TYPE_CHECKING:  # type-only: keeps the runner and the config out of this module's code key
    from pipeline.engine.runner import Context

NAME = "sensitivity"
PARAMS = ("train", "sensitivity", "report.alpha")
DEPS = ("generate", "encode", "search", "train")
PACKAGES = ("numpy", "scipy", "scikit-learn", "torch")  # distributions whose versions its results depend on
OUTPUTS = {"runs": "runs.csv", "sensitivity": "sensitivity.csv", "verdicts": "verdicts.csv"}


def run(ctx: Context) -> dict:
    """Retrain under the longer rule, compare with train's runs of the same seeds; returns the summary."""
    p, s = ctx.params.train, ctx.params.sensitivity
    grid = json.loads(ctx.input("encode", "encoding").read_text())["L"]
    incumbents = json.loads(ctx.input("search", "incumbents").read_text())
    chosen = selection.read(ctx.input("train", "selection"))
    tasks = sensitivity.tasks(
        train.tasks(p, grid, incumbents, ctx.params.execution.device), chosen, s.repeats, s.factor, s.models
    )
    splits = load_splits(ctx.input("generate", "dataset"))
    rows, fitted = train.run_cached(tasks, splits, ctx, "sensitivity", keep_models=False)
    long = pd.DataFrame([{k: v for k, v in r.items() if k != "curves"} for r in rows])
    long.to_csv(ctx.output("runs"), index=False)
    rule = pd.read_csv(ctx.input("train", "runs"))
    table = sensitivity.table(rule, long, s.tolerance)
    table.to_csv(ctx.output("sensitivity"), index=False)
    verdicts = sensitivity.verdicts(rule, long, ctx.params.report.alpha)
    verdicts.to_csv(ctx.output("verdicts"), index=False)
    return {
        "runs": len(long),
        "fitted": fitted,
        "not converged": [f"{r.model} L={r.L}" for r in table.itertuples() if not r.converged],
        "verdicts changed": verdicts.model[verdicts.changed].tolist(),
    }

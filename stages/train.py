"""train: every incumbent, and the paper's Table 1 MLPs, trained at every L of the grid, and the paper's
PyTorch networks (with fixed and learned encoding frequencies) at every L of `net_L`, `repeats` times,
scored on the validation split (for the report's choices) and the test split (for its figures).

Writes runs.csv: one row per (model, L, repeat) with validation and test accuracy and false-negative /
false-positive rates, train accuracy, iterations run, fit and predict seconds, and the seed that made
the repeat differ; curves.json: per run key, the training loss per epoch (networks and MLPs) and the
encoding frequencies after training (networks).
"""

from __future__ import annotations

import json
from typing import TYPE_CHECKING

import pandas as pd

from pipeline.engine.atomic import link_or_copy, write_json
from pipeline.learning import selection, train
from pipeline.learning.splits import load_splits

if TYPE_CHECKING:  # type-only: keeps the runner and the config out of this module's code key
    from pipeline.engine.runner import Context

NAME = "train"
PARAMS = ("train",)
DEPS = ("generate", "encode", "search")
# distributions whose versions its results depend on
PACKAGES = (
    "numpy",
    "scipy",
    "scikit-learn",
    "xgboost-cpu",
    "torch",
)
# fitted-models/: repeat 0's models (train.model_path)
OUTPUTS = {
    "runs": "runs.csv",
    "curves": "curves.json",
    "selection": "selection.csv",
    "models": "fitted-models",
}


def run(ctx: Context) -> dict:
    """Train every run (model, L, repeat), resumable, into runs.csv, the selection and the kept fitted
    models; returns the stage summary for stage.json."""
    p = ctx.params.train
    grid = json.loads(ctx.input("encode", "encoding").read_text())["L"]
    incumbents = json.loads(ctx.input("search", "incumbents").read_text())
    tasks = train.tasks(p, grid, incumbents, ctx.params.execution.device)
    # Each run is cached by its own inputs (its task, the dataset, the code): adding an L or a model to
    # the params fits only the new runs, and a killed run keeps every finished one.
    splits = load_splits(ctx.input("generate", "dataset"))
    rows, fitted = train.run_cached(tasks, splits, ctx, "train")
    write_json(ctx.output("curves"), {t.key: row.pop("curves") for t, row in zip(tasks, rows)})
    runs = pd.DataFrame(rows)
    runs.to_csv(ctx.output("runs"), index=False)
    chosen = selection.select(runs)
    chosen.to_csv(ctx.output("selection"), index=False)  # the one choice of L every later stage uses
    ctx.output("models").mkdir()
    kept = {(r.model, int(L)) for r in chosen.itertuples() for L in (0, r.chosen_L, r.operating_L)}
    for t in tasks:
        if t.repeat == 0 and (t.model, t.L) in kept:
            kept_model = train.unit_file(ctx, t).with_suffix(".joblib")
            link_or_copy(kept_model, train.model_path(ctx.output("models"), t.model, t.L))
    return {
        "runs": len(runs),
        "fitted": fitted,
        "reused": len(tasks) - fitted,
        "models": sorted(runs.model.unique().tolist()),
    }

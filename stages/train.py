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
from dataclasses import asdict
from typing import TYPE_CHECKING

import joblib
import pandas as pd

from pipeline.engine import parallel
from pipeline.engine.atomic import link_or_copy, replacing, write_json
from pipeline.labelling import dataset
from pipeline.learning import selection, train
from pipeline.learning.families import FAMILIES
from pipeline.learning.names import run_key

if TYPE_CHECKING:  # type-only: keeps the runner and the config out of this module's code key
    from pipeline.engine.runner import Context

NAME = "train"
PARAMS = ("train",)
DEPS = ("generate", "encode", "search")
PACKAGES = (
    "numpy",
    "scipy",
    "scikit-learn",
    "xgboost-cpu",
    "torch",
)  # distributions whose versions its results depend on
OUTPUTS = {
    "runs": "runs.csv",
    "curves": "curves.json",
    "selection": "selection.csv",
    "models": "fitted-models",
}  # fitted-models/: repeat 0's models (train.model_path)


def run(ctx: Context) -> dict:
    """Train every run (model, L, repeat), resumable, into runs.csv, the selection and the kept fitted
    models; returns the stage summary for stage.json."""
    p = ctx.params.train
    grid = json.loads(ctx.input("encode", "encoding").read_text())["L"]
    incumbents = json.loads(ctx.input("search", "incumbents").read_text())
    tasks = train.tasks(p, grid, incumbents, ctx.params.execution.device)
    # Each run is cached by its own inputs (its task, the dataset, the code): adding an L or a model to
    # the params fits only the new runs, and a killed run keeps every finished one.
    ctx.units.mkdir(parents=True, exist_ok=True)
    unit = {t.key: ctx.units / f"{t.key}-{ctx.unit_key(asdict(t), ('generate',))[:16]}" for t in tasks}
    todo = [t for t in tasks if not unit[t.key].with_suffix(".json").exists()]
    # Longest first (networks, MLPs and forests at large L) so that no straggler starts last; networks
    # first of all: loky takes a worker's memory baseline after its first task, so torch's ~300 MB must
    # be in it, or loky restarts the worker as leaking.
    todo.sort(key=lambda t: (not FAMILIES[t.family].encodes, not FAMILIES[t.family].slow, -t.L))
    splits = dataset.load_splits(ctx.input("generate", "dataset"))
    with parallel.backend(ctx.params.execution, ctx.n_jobs) as n_jobs:
        by_key = {t.key: t for t in todo}
        for row in parallel.imap(train.run_task, todo, n_jobs, "train", splits):  # in any order
            task = by_key[run_key(row["model"], row["L"], row["repeat"])]
            if "fitted" in row:
                with replacing(unit[task.key].with_suffix(".joblib")) as tmp:
                    joblib.dump(row.pop("fitted"), tmp)
            # here, not in the worker; atomic, and after the model: a killed run keeps every finished repeat
            write_json(unit[task.key].with_suffix(".json"), row)
    rows = [json.loads(unit[t.key].with_suffix(".json").read_text()) for t in tasks]
    write_json(ctx.output("curves"), {t.key: row.pop("curves") for t, row in zip(tasks, rows)})
    runs = pd.DataFrame(rows)
    runs.to_csv(ctx.output("runs"), index=False)
    chosen = selection.select(runs)
    chosen.to_csv(ctx.output("selection"), index=False)  # the one choice of L every later stage uses
    ctx.output("models").mkdir()
    kept = {(r.model, int(L)) for r in chosen.itertuples() for L in (0, r.chosen_L, r.operating_L)}
    for t in tasks:
        if t.repeat == 0 and (t.model, t.L) in kept:
            link_or_copy(
                unit[t.key].with_suffix(".joblib"), train.model_path(ctx.output("models"), t.model, t.L)
            )
    return {
        "runs": len(runs),
        "fitted": len(todo),
        "reused": len(tasks) - len(todo),
        "models": sorted(runs.model.unique().tolist()),
    }

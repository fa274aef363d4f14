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

import pandas as pd

from pipeline import dataset, parallel, train
from pipeline.atomic import write_json
from pipeline.families import FAMILIES
from pipeline.runner import Context
from pipeline.search import backends

NAME = "train"
PARAMS = ("train",)
DEPS = ("generate", "encode", "search")
PACKAGES = ("numpy", "scipy", "scikit-learn", "xgboost-cpu", "torch")  # distributions whose versions its results depend on


def run(ctx: Context) -> dict:
    p = ctx.params.train
    grid = json.loads((ctx.inputs["encode"] / "encoding.json").read_text())["L"]
    incumbents = json.loads((ctx.inputs["search"] / "incumbents.json").read_text())
    # (family, architecture, search L, configuration, L grid)
    configs = [(inc["family"], "searched", inc["L"], inc["config"], grid) for inc in incumbents]
    configs += [(f.name, "paper", L, backends.paper_configuration(f.name, L), grid) for f in FAMILIES.values() if f.paper for L in p.paper_architectures]
    for net, modes in p.nets.items():
        search_L = p.net_mlp if net == "mlp_torch" else None  # PT-MLP3 is the paper's MLP3
        for mode in modes:
            config = {"net": net if search_L is None else f"mlp{search_L}", "frequencies": mode, "epochs": p.net_epochs, "batch_size": p.net_batch_size, "learning_rate": p.net_learning_rate}
            configs.append((net, "paper", search_L, config, p.net_L))
    tasks = [
        train.Task(
            model=train.model_name(family, search_L, architecture, config.get("frequencies", "fixed")),
            family=family,
            architecture=architecture,
            search_L=search_L,
            config=tuple(sorted(config.items())),
            L=L,
            repeat=r,
            seed=r,
            max_samples=p.max_samples.get(family),
            max_epochs=p.mlp_max_epochs,
            patience=p.mlp_patience,
            frequencies=config.get("frequencies", "fixed"),
        )
        for family, architecture, search_L, config, L_grid in configs
        for L in L_grid
        for r in range(p.repeats)
    ]
    todo = [t for t in tasks if not (ctx.work / f"{t.key}.json").exists()]
    # Longest first (networks, MLPs and forests at large L) so that no straggler starts last; networks
    # first of all: loky takes a worker's memory baseline after its first task, so torch's ~300 MB must
    # be in it, or loky restarts the worker as leaking.
    todo.sort(key=lambda t: (not FAMILIES[t.family].encodes, not FAMILIES[t.family].slow, -t.L))
    splits = dataset.load_splits(ctx.inputs["generate"])
    with parallel.backend(ctx.params.execution, ctx.n_jobs) as n_jobs:
        for row in parallel.imap(train.run_task, todo, n_jobs, "train", splits):
            key = train.Task.key_of(row["model"], row["L"], row["repeat"])
            write_json(ctx.work / f"{key}.json", row)  # here, not in the worker; atomic: a killed run keeps every finished repeat
    rows = [json.loads((ctx.work / f"{t.key}.json").read_text()) for t in tasks]
    write_json(ctx.out / "curves.json", {t.key: row.pop("curves") for t, row in zip(tasks, rows)})
    runs = pd.DataFrame(rows)
    runs.to_csv(ctx.out / "runs.csv", index=False)
    return {"runs": len(runs), "resumed": len(tasks) - len(todo), "models": sorted(runs.model.unique().tolist())}

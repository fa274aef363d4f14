"""cspace: the paper's Fig. "configuration_space". A grid over two joints (the other joints at the default
configuration), labelled by FCL on the precise model with the labels' allowed-collision matrix, and by
each model of `cspace.models` (repeat 0's fitted model, as train kept it) raw (L = 0) and encoded (its L > 0 chosen on
validation, as in the report's tables).

Writes maps.npz (the grid's joint values, FCL's truth and every prediction, keyed '<model>|<L>') and
cspace.csv (model, variant, L, agreement with FCL on the grid, false-negative and false-positive rates).
"""

from __future__ import annotations

import json
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from pipeline.engine import parallel
from pipeline.engine.errors import ConfigError
from pipeline.labelling import dataset
from pipeline.labelling.metrics import rates
from pipeline.learning import selection, train
from pipeline.learning.decide import collides
from pipeline.learning.encoding import positional_encoding
from pipeline.studies import cspace_map

if TYPE_CHECKING:  # type-only: keeps the runner and the config out of this module's code key
    from pipeline.engine.runner import Context

NAME = "cspace"
PARAMS = ("cspace", "robot", "train")
DEPS = ("generate", "encode", "search", "train")
PACKAGES = ("numpy", "scikit-learn", "xgboost-cpu", "torch", "python-fcl")
OUTPUTS = {"cspace": "cspace.csv", "maps": "maps.npz"}


def _predict(q: np.ndarray, job: tuple[train.Task, object]) -> tuple[train.Task, np.ndarray]:
    """In a worker: the model train scored for this task, on the grid."""
    task, model = job
    input_L, dtype = train.model_input(task)
    return task, collides(model, positional_encoding(q, input_L, dtype=dtype))


def run(ctx: Context) -> dict:
    """Label the grid by FCL and by each model of `cspace.models`, raw and encoded, into maps.npz and
    cspace.csv; returns the stage summary (per model, agreement with FCL) for stage.json."""
    p, pr = ctx.params.cspace, ctx.params.robot
    cmp = selection.read(ctx.input("train", "selection"))
    unknown = [m for m in p.models if m not in cmp.index]
    if unknown:
        raise ConfigError(f"cspace.models: {unknown} were not trained; choose from {sorted(cmp.index)}")
    raw_only = [m for m in p.models if cmp.loc[m].chosen_L == 0]
    if raw_only:
        raise ConfigError(
            f"cspace.models: {raw_only} were trained at L = 0 only, so they have no encoded "
            f"map; add an L > 0 to encode.L (and train.net_L for networks)"
        )
    bot = dataset.labelled_robot(ctx.input("generate", "manifest"), pr.urdf, pr.packages)
    fcl = dataset.labels_checker(ctx.input("generate", "manifest"), bot, "precise")
    axes = cspace_map.map_joints(bot, p.joints, fcl.check)
    q, xs, ys = cspace_map.grid(bot, axes, p.resolution)
    grid_L = json.loads(ctx.input("encode", "encoding").read_text())["L"]
    incumbents = json.loads(ctx.input("search", "incumbents").read_text())
    wanted = {(m, 0): "raw" for m in p.models} | {(m, int(cmp.loc[m].chosen_L)): "encoded" for m in p.models}
    chosen = [
        t
        for t in train.tasks(ctx.params.train, grid_L, incumbents, ctx.params.execution.device)
        if t.repeat == 0 and (t.model, t.L) in wanted
    ]
    jobs = [(t, train.load_model(ctx.input("train", "models"), t.model, t.L)) for t in chosen]
    rows = []
    with parallel.backend(ctx.params.execution, ctx.n_jobs) as n_jobs:
        truth = fcl.check(q, n_jobs=n_jobs)
        maps = {"x": xs, "y": ys, "truth": truth}
        for task, pred in parallel.imap(_predict, jobs, n_jobs, "cspace", q):
            maps[f"{task.model}|{task.L}"] = pred
            rows.append(
                {
                    "model": task.model,
                    "variant": wanted[task.model, task.L],
                    "L": task.L,
                    **rates(truth, pred),
                }
            )
    # the figure's order: raw row, then encoded
    rows.sort(key=lambda r: (r["variant"] == "encoded", p.models.index(r["model"])))
    pd.DataFrame(rows).to_csv(ctx.output("cspace"), index=False)
    names = [bot.joint_names[a] for a in axes]
    np.savez_compressed(ctx.output("maps"), joints=np.array(names), **maps)
    return {
        "joints": names,
        "collision fraction": round(float(truth.mean()), 3),
        "agreement": {f"{r['model']} L{r['L']}": round(r["accuracy"], 4) for r in rows},
    }

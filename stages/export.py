"""export: every trained model with probabilities, at its L chosen on validation (over the whole grid):
repeat 0's fitted model as train kept it (the model train scored), to ONNX with the encoding inside: it reads
raw joint angles. Beside each, a card (robot, joints, ranges, L, frequencies, test metrics at 0.5 and at
the safe threshold, the cascade's high threshold) and, for the MLPs and PyTorch networks, a TorchScript
logit for gradients and the compiled forward pass's program (pipeline.deployment.compiled).

Writes <model>.onnx, <model>.card.json, <model>.pt, <model>.layers.npz and exports.csv (one row per model:
L, agreement of the ONNX model with the in-memory one and of the compiled program with the ONNX model, safe
threshold, its test FN / FP rates and FN upper bound, the cascade's high threshold and its test FP rate).

At the paper's scale (`export.pool`): XGBoost's incumbent and the MLP with the fewest weights (the
fastest to query) are retrained at the same L on a fresh pool of FCL-labelled rows and exported as
<model>-pool.onnx with their cards; pool.csv sets each beside the same model at the tables' row count.
XGBoost stands for the boosters: HistGradientBoosting on a million rows takes ~15 min on one core here.
"""

from __future__ import annotations

import dataclasses
import json
from typing import TYPE_CHECKING

import pandas as pd

from pipeline.deployment import card, compiled, packaging
from pipeline.engine import parallel
from pipeline.engine.atomic import write_json
from pipeline.engine.versions import package_versions
from pipeline.labelling import dataset
from pipeline.learning import selection, train
from pipeline.learning.names import slug
from pipeline.learning.splits import Splits, load_splits

if TYPE_CHECKING:  # type-only: keeps the runner and the config out of this module's code key
    from pipeline.engine.runner import Context

NAME = "export"
PARAMS = ("export", "robot", "train", "generate.chunk_size", "generate.max_draws")
DEPS = ("generate", "encode", "search", "train")
PACKAGES = (
    "numpy",
    "scikit-learn",
    "xgboost-cpu",
    "torch",
    "onnx",
    "skl2onnx",
    "onnxmltools",
    "onnxruntime",
    "python-fcl",
    "numba",
)
# pool.csv when export.pool.rows > 0
OUTPUTS = {
    "exports": "exports.csv",
    "pool": "pool.csv",
    "checker": "{}.onnx",
    "card": "{}" + card.CARD_SUFFIX,
    "logit": "{}.pt",
    "program": "{}" + compiled.SUFFIX,
}


def _export(ctx: Context, jobs: list, data: Splits, n_jobs: int, desc: str, suffix: str) -> list[dict]:
    """Convert each job's model (or fit it on `data`'s training rows first) and write its ONNX model,
    TorchScript logit and card as <slug><suffix>; returns their exports.csv rows."""
    manifest = json.loads(ctx.input("generate", "manifest").read_text())
    y = {s: data.y[s].astype(bool) for s in ("validation", "test")}
    versions, rows = package_versions(PACKAGES), []
    for res in parallel.imap(packaging.convert, jobs, n_jobs, desc, data):
        task = res["task"]
        if "skipped" in res:
            rows.append({"model": task.model, "L": task.L, "skipped": res["skipped"]})
            continue
        stem, training = slug(task.model) + suffix, len(train.training_split(data, task)[1])
        card, row = packaging.describe(
            res, y, training, manifest, ctx.params.robot, ctx.params.export, versions
        )
        ctx.output("checker", stem).write_bytes(res["onnx"])
        if res["logit"] is not None:
            ctx.output("logit", stem).write_bytes(res["logit"])
            ctx.output("program", stem).write_bytes(res["program"])
        write_json(ctx.output("card", stem), card)
        rows.append(row)
    return rows


def _pool(ctx: Context, scaled: list[train.Task], splits: Splits) -> tuple[list[dict], int]:
    """The `scaled` models fitted on a fresh pool of FCL-labelled rows and written; (their rows, draws)."""
    p, pr, g = ctx.params.export.pool, ctx.params.robot, ctx.params.generate
    path = ctx.input("generate", "manifest")
    bot = dataset.labelled_robot(path, pr.urdf, pr.packages)
    with parallel.backend(ctx.params.execution, ctx.n_jobs) as n_jobs:
        args = (p.rows, p.seed, g.chunk_size, ctx.work / "pool", n_jobs, g.max_draws)
        q, collision, draws = dataset.labelled_pool(path, bot, *args)
        big = dataclasses.replace(
            splits, theta={**splits.theta, "train": q}, y={**splits.y, "train": collision}
        )
        # fitted here, on the whole pool
        jobs = [(dataclasses.replace(t, max_samples=None, subsample=1.0), None) for t in scaled]
        return _export(ctx, jobs, big, n_jobs, "export at scale", card.POOL_SUFFIX), draws


def run(ctx: Context) -> dict:
    """Export every model with probabilities at its validation-chosen L (ONNX, card, TorchScript), and
    the paper-scale pool models; returns the stage summary for stage.json."""
    cmp = selection.read(ctx.input("train", "selection"))
    grid = json.loads(ctx.input("encode", "encoding").read_text())["L"]
    incumbents = json.loads(ctx.input("search", "incumbents").read_text())
    tasks = train.tasks(ctx.params.train, grid, incumbents, ctx.params.execution.device)
    chosen = [t for t in tasks if t.repeat == 0 and t.L == cmp.loc[t.model].operating_L]
    splits = load_splits(ctx.input("generate", "dataset"))
    with parallel.backend(ctx.params.execution, ctx.n_jobs) as n_jobs:
        jobs = [(t, train.load_model(ctx.input("train", "models"), t.model, t.L)) for t in chosen]
        table = pd.DataFrame(_export(ctx, jobs, splits, n_jobs, "export", "")).sort_values("model")
    table.to_csv(ctx.output("exports"), index=False)
    dof = splits.theta["train"].shape[1]
    scaled = packaging.pool_models(chosen, dof) if ctx.params.export.pool.rows else []
    if scaled:
        pool_rows, draws = _pool(ctx, scaled, splits)
        packaging.pool_table(table, pool_rows, draws).to_csv(ctx.output("pool"), index=False)
    return {
        "exported": int(table.skipped.isna().sum()),
        "skipped": table.model[table.skipped.notna()].tolist(),
        "at scale": [t.model for t in scaled],
    }

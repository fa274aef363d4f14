"""export: every trained model with probabilities, at its L chosen on validation (over the whole grid):
repeat 0's fitted model as train kept it (the model train scored), to ONNX with the encoding inside: it reads
raw joint angles. Beside each, a card (robot, joints, ranges, L, frequencies, test metrics at 0.5 and at
the safe threshold) and, for the MLPs and PyTorch networks, a TorchScript logit for gradients.

Writes <model>.onnx, <model>.card.json, <model>.pt and exports.csv (one row per model: L, agreement of
the ONNX model with the in-memory one, safe threshold, its test FN / FP rates and FN upper bound).

At the paper's scale (`export.pool`): XGBoost's incumbent and the MLP with the fewest weights (the
fastest to query) are retrained at the same L on a fresh pool of FCL-labelled rows and exported as
<model>-pool.onnx with their cards; pool.csv sets each beside the same model at the tables' row count.
XGBoost stands for the boosters: HistGradientBoosting on a million rows takes ~15 min on one core here.
"""

from __future__ import annotations

import dataclasses
import io
import json
from dataclasses import asdict
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from pipeline.deployment import checker, onnx_export
from pipeline.engine import parallel
from pipeline.engine.atomic import write_json
from pipeline.engine.versions import package_versions
from pipeline.labelling import dataset
from pipeline.learning import encoding, selection, train
from pipeline.learning.metrics import rates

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
)
OUTPUTS = {
    "exports": "exports.csv",
    "pool": "pool.csv",
    "checker": "{}.onnx",
    "card": "{}" + checker.CARD_SUFFIX,
    "logit": "{}.pt",
}  # pool.csv when export.pool.rows > 0


def _export(splits: dataset.Splits, job: tuple[train.Task, object | None]) -> dict:
    """In a worker: convert the task's fitted model (or fit it, given None), and score both the ONNX
    model and the in-memory one."""
    import onnxruntime as ort
    import torch

    task, model = job
    if not hasattr(train.estimator(task, 1), "predict_proba"):  # known before fitting
        return {"task": task, "skipped": "gives no probabilities (libsvm without probability=True)"}
    if model is None:
        model, _ = train.fit_task(splits, task)
    dof = splits.theta["train"].shape[1]
    clf = model[-1]
    graph = (
        onnx_export.torch_onnx(clf.module_, dof)
        if hasattr(clf, "module_")
        else onnx_export.sklearn_onnx(model, dof, task.L)
    )
    session = ort.InferenceSession(graph.SerializeToString(), providers=["CPUExecutionProvider"])
    input_L, dtype = train.model_input(task)
    ours, theirs = {}, {}
    for split in ("validation", "test"):
        ours[split] = session.run(None, {"q": splits.theta[split].astype(np.float64)})[0][:, 1].astype(
            np.float64
        )
        theirs[split] = model.predict_proba(splits.encoded(split, input_L, dtype=dtype)[0])[:, 1]
    try:
        traced = torch.jit.trace(
            onnx_export.logit_module(model, dof, task.L), torch.zeros(2, dof, dtype=torch.float64)
        )
        buffer = io.BytesIO()
        torch.jit.save(traced, buffer)
        logit = buffer.getvalue()
    except ValueError:
        logit = None  # trees, KNN, ...: no gradient
    frequencies = getattr(clf, "frequencies_", encoding.frequencies(task.L, dof))
    diff = np.abs(ours["test"] - theirs["test"])
    return {
        "task": task,
        "onnx": graph.SerializeToString(),
        "logit": logit,
        "p": ours,
        "frequencies": np.asarray(frequencies).tolist(),
        "max_abs_diff": float(diff.max()),
        "rows_over_1e-4": float(np.mean(diff > 1e-4)),
    }


def _pool_models(chosen: list[train.Task], dof: int) -> list[train.Task]:
    """The checkers retrained at scale: XGBoost's incumbent, and the MLP with the fewest weights."""
    boosters = [t for t in chosen if t.family == "xgboost"]
    mlps = sorted(
        (t for t in chosen if t.family == "mlp"), key=lambda t: checker.mlp_weights(dict(t.config), t.L, dof)
    )
    return boosters[:1] + mlps[:1]


def _write(ctx: Context, res: dict, stem: str, manifest: dict, y: dict, rows: int) -> dict:
    """The ONNX model, TorchScript logit and card of one export; returns its exports.csv row."""
    p, task = ctx.params.export, res["task"]
    ctx.output("checker", stem).write_bytes(res["onnx"])
    if res["logit"] is not None:
        ctx.output("logit", stem).write_bytes(res["logit"])
    pv, pt = res["p"]["validation"], res["p"]["test"]
    safe = checker.safe_threshold(pv, y["validation"], pt, y["test"], p.target_fnr, p.confidence)
    at_half = rates(y["test"], pt >= 0.5)
    card = {
        "model": task.model,
        "family": task.family,
        "architecture": task.architecture,
        "frequencies_mode": task.frequencies,
        "config": dict(task.config),
        "L": task.L,
        "frequencies": res["frequencies"],
        "seed": task.seed,
        "training_rows": rows,
        # urdf: null = the bundled robot (the manifest holds the absolute path of the machine that labelled)
        "robot": manifest["robot"],
        "urdf": ctx.params.robot.urdf,
        "urdf_sha256": manifest["urdf_sha256"],
        "packages": ctx.params.robot.packages,
        "joints": manifest["joints"],
        "ranges": manifest["sampling_ranges"],
        "allowed_collision_matrix": manifest["allowed_collision_matrix"]["precise"],
        "input": "q: (n, dof) float64 radians in the joint order above",
        "output": "probabilities: (n, 2) float32 (free, collision)",
        "test_at_0.5": at_half,
        "thresholds": {"safe": safe.value, "default": 0.5, "safe_rule": asdict(safe)},
        "onnx_vs_model": {"max_abs_diff": res["max_abs_diff"], "test_rows_over_1e-4": res["rows_over_1e-4"]},
        "gradient": res["logit"] is not None,
        "versions": package_versions(PACKAGES),
    }
    write_json(ctx.output("card", stem), card)
    return {
        "model": task.model,
        "L": task.L,
        "training rows": rows,
        "test accuracy (0.5)": at_half["accuracy"],
        "FNR (0.5)": at_half["false_negative_rate"],
        "safe threshold": safe.value,
        "validation misses": f"{safe.validation_misses} / {safe.validation_collisions}",
        f"FNR upper {int(100 * p.confidence)}% (validation)": safe.validation_fnr_upper,
        "bound met": safe.bound_met,
        "FNR (safe, test)": safe.test_fnr,
        f"FNR upper {int(100 * p.confidence)}% (test)": safe.test_fnr_upper,
        "FPR (safe, test)": safe.test_fpr,
        "max |ONNX - model|": res["max_abs_diff"],
        "rows > 1e-4": res["rows_over_1e-4"],
        "gradient": res["logit"] is not None,
        "skipped": None,
    }


def run(ctx: Context) -> dict:
    """Export every model with probabilities at its validation-chosen L (ONNX, card, TorchScript), and
    the paper-scale pool models; returns the stage summary for stage.json."""
    p = ctx.params.export
    cmp = selection.read(ctx.input("train", "selection"))
    grid = json.loads(ctx.input("encode", "encoding").read_text())["L"]
    incumbents = json.loads(ctx.input("search", "incumbents").read_text())
    manifest = json.loads(ctx.input("generate", "manifest").read_text())
    chosen = [
        t
        for t in train.tasks(ctx.params.train, grid, incumbents, ctx.params.execution.device)
        if t.repeat == 0 and t.L == cmp.loc[t.model].operating_L
    ]
    splits = dataset.load_splits(ctx.input("generate", "dataset"))
    y = {s: splits.y[s].astype(bool) for s in ("validation", "test")}
    rows = []
    with parallel.backend(ctx.params.execution, ctx.n_jobs) as n_jobs:
        jobs = [(t, train.load_model(ctx.input("train", "models"), t.model, t.L)) for t in chosen]
        for res in parallel.imap(_export, jobs, n_jobs, "export", splits):
            task = res["task"]
            if "skipped" in res:
                rows.append({"model": task.model, "L": task.L, "skipped": res["skipped"]})
                continue
            rows.append(
                _write(
                    ctx, res, train.slug(task.model), manifest, y, len(splits.y["train"][: task.max_samples])
                )
            )
    table = pd.DataFrame(rows).sort_values("model")
    table.to_csv(ctx.output("exports"), index=False)

    scaled = _pool_models(chosen, splits.theta["train"].shape[1]) if p.pool.rows else []
    pool_rows = []
    if scaled:
        pr, g = ctx.params.robot, ctx.params.generate
        bot = dataset.labelled_robot(ctx.input("generate", "manifest"), pr.urdf, pr.packages)
        with parallel.backend(ctx.params.execution, ctx.n_jobs) as n_jobs:
            q, collision, draws = dataset.labelled_pool(
                ctx.input("generate", "manifest"),
                bot,
                p.pool.rows,
                p.pool.seed,
                g.chunk_size,
                ctx.work / "pool",
                n_jobs,
                g.max_draws,
            )
            big = dataclasses.replace(
                splits, theta={**splits.theta, "train": q}, y={**splits.y, "train": collision}
            )
            jobs = [
                (dataclasses.replace(t, max_samples=None), None) for t in scaled
            ]  # fitted here, on the pool
            for res in parallel.imap(_export, jobs, n_jobs, "export at scale", big):
                pool_rows.append(
                    _write(ctx, res, train.slug(res["task"].model) + checker.POOL_SUFFIX, manifest, y, len(q))
                )
        tables_rows = table.set_index("model")
        pool_rows = [
            tables_rows.loc[r["model"]].to_dict() | {"model": r["model"], "draws": None} for r in pool_rows
        ] + [r | {"draws": draws} for r in pool_rows]
        pd.DataFrame(pool_rows).drop(columns="skipped").sort_values(["model", "training rows"]).to_csv(
            ctx.output("pool"), index=False
        )
    return {
        "exported": int(table.skipped.isna().sum()),
        "skipped": table.model[table.skipped.notna()].tolist(),
        "at scale": [t.model for t in scaled],
    }

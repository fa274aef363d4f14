"""The export stage's work on one model: its ONNX graph, TorchScript logit and compiled program, the first
scored against the in-memory model and the last against the ONNX graph, its card (with the safe and the
cascade's high threshold) and its exports.csv row; and which checkers are retrained at the paper's scale."""

from __future__ import annotations

from dataclasses import asdict
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from pipeline.deployment import compiled, logit_module, onnx_graph, thresholds
from pipeline.labelling.metrics import rates
from pipeline.learning import encoding, selection, train
from pipeline.learning.decide import THRESHOLD
from pipeline.learning.families import FAMILIES
from pipeline.learning.splits import Splits

if TYPE_CHECKING:  # type-only: keeps the config out of this module's code key
    from pipeline.engine.config import ExportParams, RobotParams


def convert(splits: Splits, job: tuple[train.Task, object | None]) -> dict:
    """In a worker: convert the task's fitted model (or fit it, given None), and score both the ONNX
    model and the in-memory one."""
    import onnxruntime as ort

    task, model = job
    if not hasattr(train.estimator(task, 1), "predict_proba"):  # known before fitting
        return {"task": task, "skipped": "gives no probabilities (libsvm without probability=True)"}
    if model is None:
        model, _ = train.fit_task(splits, task)
    dof = splits.theta["train"].shape[1]
    graph = onnx_graph.export_model(model, dof, task.L)
    session = ort.InferenceSession(graph.SerializeToString(), providers=["CPUExecutionProvider"])
    input_L, dtype = train.model_input(task)
    ours, theirs = {}, {}
    for split in ("validation", "test"):
        ours[split] = session.run(None, {"q": splits.theta[split].astype(np.float64)})[0][:, 1].astype(
            np.float64
        )
        theirs[split] = model.predict_proba(splits.encoded(split, input_L, dtype=dtype)[0])[:, 1]
    try:
        module = logit_module.logit_module(model, dof, task.L)
    except ValueError:
        module = None  # trees, KNN, ...: no gradient, no compiled program
    logit = program = compiled_diff = None
    if module is not None:
        logit, program = logit_module.torchscript(module, dof), compiled.program(module, dof)
        compiled_diff = max(
            float(np.abs(program.probabilities(splits.theta[s].astype(np.float64)) - ours[s]).max())
            for s in ours
        )
    frequencies = getattr(model[-1], "frequencies_", encoding.frequencies(task.L, dof))
    diff = np.abs(ours["test"] - theirs["test"])
    return {
        "task": task,
        "onnx": graph.SerializeToString(),
        "logit": logit,
        "program": None if program is None else program.to_bytes(),
        "compiled_max_abs_diff": compiled_diff,
        "p": ours,
        "frequencies": np.asarray(frequencies).tolist(),
        "max_abs_diff": float(diff.max()),
        "rows_over_1e-4": float(np.mean(diff > 1e-4)),
    }


def card(
    res: dict,
    rows: int,
    manifest: dict,
    robot: RobotParams,
    safe: thresholds.Threshold,
    high: thresholds.HighThreshold,
    at_half: dict,
    versions: dict,
) -> dict[str, Any]:
    """The model card of a `convert` result trained on `rows` rows (see pipeline.deployment.checker)."""
    task = res["task"]
    return {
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
        "urdf": robot.urdf,
        "urdf_sha256": manifest["urdf_sha256"],
        "packages": robot.packages,
        "joints": manifest["joints"],
        "ranges": manifest["sampling_ranges"],
        "allowed_collision_matrix": manifest["allowed_collision_matrix"]["precise"],
        "input": "q: (n, dof) float64 radians in the joint order above",
        "output": "probabilities: (n, 2) float32 (free, collision)",
        "test_at_0.5": at_half,
        "thresholds": {
            "safe": safe.value,
            "default": THRESHOLD,
            "cascade_high": high.value,
            "safe_rule": asdict(safe),
            "cascade_high_rule": asdict(high),
        },
        "onnx_vs_model": {"max_abs_diff": res["max_abs_diff"], "test_rows_over_1e-4": res["rows_over_1e-4"]},
        "compiled_vs_onnx": {"max_abs_diff": res["compiled_max_abs_diff"]},
        "gradient": res["logit"] is not None,
        "versions": versions,
    }


def _row(
    res: dict,
    rows: int,
    safe: thresholds.Threshold,
    high: thresholds.HighThreshold,
    at_half: dict,
    confidence: float,
) -> dict:
    """exports.csv's row of a `convert` result."""
    percent = int(100 * confidence)
    return {
        "model": res["task"].model,
        "L": res["task"].L,
        "training rows": rows,
        "test accuracy (0.5)": at_half["accuracy"],
        "FNR (0.5)": at_half["false_negative_rate"],
        "safe threshold": safe.value,
        "validation misses": f"{safe.validation_misses} / {safe.validation_collisions}",
        f"FNR upper {percent}% (validation)": safe.validation_fnr_upper,
        "bound met": safe.bound_met,
        "FNR (safe, test)": safe.test_fnr,
        f"FNR upper {percent}% (test)": safe.test_fnr_upper,
        "FPR (safe, test)": safe.test_fpr,
        "cascade high threshold": high.value,
        "FPR (high, test)": high.test_fpr,
        "max |ONNX - model|": res["max_abs_diff"],
        "max |compiled - ONNX|": res["compiled_max_abs_diff"],
        "rows > 1e-4": res["rows_over_1e-4"],
        "gradient": res["logit"] is not None,
        "skipped": None,
    }


def describe(
    res: dict,
    y: dict[str, np.ndarray],
    rows: int,
    manifest: dict,
    robot: RobotParams,
    p: ExportParams,
    versions: dict,
) -> tuple[dict, dict]:
    """(card, exports.csv row) of a `convert` result: its safe and cascade-high thresholds chosen on
    validation (labels `y` per split) and its test rates at 0.5 and at those thresholds."""
    pv, pt = res["p"]["validation"], res["p"]["test"]
    safe = thresholds.safe_threshold(pv, y["validation"], pt, y["test"], p.target_fnr, p.confidence)
    high = thresholds.high_threshold(pv, y["validation"], pt, y["test"], p.cascade_fpr, p.confidence)
    at_half = rates(y["test"], pt >= THRESHOLD)
    return (
        card(res, rows, manifest, robot, safe, high, at_half, versions),
        _row(res, rows, safe, high, at_half, p.confidence),
    )


def pool_models(chosen: list[train.Task], dof: int) -> list[train.Task]:
    """The checkers retrained at scale: the first incumbent of a pool family (XGBoost's), and the layered
    MLP with the fewest weights."""
    pooled = [t for t in chosen if FAMILIES[t.family].pool]
    light = selection.lightest_mlp(
        {t.model: (dict(t.config), t.L, dof) for t in chosen if FAMILIES[t.family].layered}
    )
    return pooled[:1] + [t for t in chosen if t.model == light]


def pool_table(table: pd.DataFrame, pool_rows: list[dict], draws: int) -> pd.DataFrame:
    """pool.csv: each checker retrained at scale (its rows with the pool's draws) beside the same model's
    row of exports.csv `table`."""
    tables_rows = table.set_index("model")
    rows = [
        tables_rows.loc[r["model"]].to_dict() | {"model": r["model"], "draws": None} for r in pool_rows
    ] + [r | {"draws": draws} for r in pool_rows]
    return pd.DataFrame(rows).drop(columns="skipped").sort_values(["model", "training rows"])

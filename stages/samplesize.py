"""samplesize: the paper's Fig. "acc_vs_datano". A fresh pool of FCL-labelled, balanced training rows
(seed `samplesize.seed`, the main dataset's allowed-collision matrix); the paper's MLP of
`samplesize.net_mlp` (PyTorch, stopped by train.convergence as the train stage's trainings) trained `trials` times on the first n rows for each size,
at L = 0 and at the L the train stage chose on validation for that MLP (MLP<net_mlp> (paper)); scored on
the main dataset's test and validation splits, so every size is judged on the same rows.

Writes runs.csv (n_train, L, trial, updates run, whether they hit the cap, train / test / validation accuracy, fit seconds), summary.csv
(per size and L: mean and std of train and test accuracy and of their gap) and fit.json (per L, the
power law a - b n^-c fitted to the mean test accuracy, and its value at `extrapolate_to` rows).
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from pipeline.engine import parallel
from pipeline.engine.atomic import write_json
from pipeline.engine.errors import ConfigError
from pipeline.labelling import dataset
from pipeline.learning import selection, train
from pipeline.learning.nets import NetClassifier
from pipeline.studies import sample_size

if TYPE_CHECKING:  # type-only: keeps the runner and the config out of this module's code key
    from pipeline.engine.runner import Context

NAME = "samplesize"
PARAMS = (
    "samplesize",
    "generate.chunk_size",
    "generate.max_draws",
    "robot",
    "train.paper_architectures",
    "train.convergence",
)
DEPS = ("generate", "train")
PACKAGES = ("numpy", "scipy", "python-fcl", "torch")
OUTPUTS = {"runs": "runs.csv", "summary": "summary.csv", "fit": "fit.json"}


def _fit(pool_q: np.ndarray, pool_y: np.ndarray, splits: dataset.Splits, task: dict) -> dict:
    """In a worker: one training on the first n_train pool rows, scored on train, test and validation."""
    n = task["n_train"]
    c = task["convergence"]
    clf = NetClassifier(
        task["net"],
        task["L"],
        "fixed",
        None,
        task["batch_size"],
        task["learning_rate"],
        seed=task["trial"],
        max_updates=c.max_updates,
        patience=c.patience,
        eval_every=c.eval_every,
        holdout=c.holdout,
        device=task["device"],
    )
    t = time.perf_counter()
    clf.fit(pool_q[:n], pool_y[:n])
    fit_s = time.perf_counter() - t
    acc = {"train": float((clf.predict(pool_q[:n]) == pool_y[:n]).mean())}
    acc |= {s: float((clf.predict(splits.theta[s]) == splits.y[s]).mean()) for s in ("test", "validation")}
    return (
        {k: task[k] for k in ("n_train", "L", "trial")}
        | {"n_updates": clf.n_updates_, "capped": clf.capped_}
        | {f"{s}_accuracy": a for s, a in acc.items()}
        | {"fit_seconds": fit_s}
    )


def run(ctx: Context) -> dict:
    """Train the paper's MLP on the first n rows of a fresh labelled pool for each size, raw and at
    its chosen L, and fit the learning curve; returns the stage summary for stage.json."""
    p, g, pr = ctx.params.samplesize, ctx.params.generate, ctx.params.robot
    cmp = selection.read(ctx.input("train", "selection"))
    reference = train.model_name("mlp", p.net_mlp, "paper")
    if reference not in cmp.index:  # before any work
        raise ConfigError(
            f"samplesize.net_mlp: its best L is the train stage's choice for {reference}, which was not trained; "
            f"add {p.net_mlp} to train.paper_architectures {ctx.params.train.paper_architectures}"
        )
    best_L = int(cmp.loc[reference].chosen_L)
    bot = dataset.labelled_robot(ctx.input("generate", "manifest"), pr.urdf, pr.packages)
    with parallel.backend(ctx.params.execution, ctx.n_jobs) as n_jobs:
        pool_q, pool_y, draws = dataset.labelled_pool(
            ctx.input("generate", "manifest"),
            bot,
            max(p.sizes),
            p.seed,
            g.chunk_size,
            ctx.work / "pool",
            n_jobs,
            g.max_draws,
        )

    net = f"mlp{p.net_mlp}"
    tasks = [
        {
            "n_train": n,
            "L": L,
            "trial": t,
            "net": net,
            "batch_size": p.batch_size,
            "learning_rate": p.learning_rate,
            "convergence": ctx.params.train.convergence,
            "device": ctx.params.execution.device,
        }
        for n in sorted(p.sizes, reverse=True)
        for L in (0, best_L)
        for t in range(p.trials)
    ]  # largest first: no straggler
    splits = dataset.load_splits(ctx.input("generate", "dataset"))
    with parallel.backend(ctx.params.execution, ctx.n_jobs) as n_jobs:
        rows = list(parallel.imap(_fit, tasks, n_jobs, "samplesize", pool_q, pool_y, splits))
    runs = pd.DataFrame(rows).sort_values(["L", "n_train", "trial"])
    runs["gap"] = runs.train_accuracy - runs.test_accuracy
    runs.to_csv(ctx.output("runs"), index=False)
    summary = (
        runs.groupby(["L", "n_train"])
        .agg(
            train_mean=("train_accuracy", "mean"),
            train_std=("train_accuracy", "std"),
            test_mean=("test_accuracy", "mean"),
            test_std=("test_accuracy", "std"),
            gap_mean=("gap", "mean"),
            gap_std=("gap", "std"),
            updates=("n_updates", "median"),
        )
        .reset_index()
    )
    summary.to_csv(ctx.output("summary"), index=False)
    fits = {}
    for L, s in summary.groupby("L"):
        f = sample_size.fit_power_law(s.n_train, s.test_mean)
        fits[str(L)] = (
            None
            if f is None
            else f | {"at_target": float(sample_size.power_law(p.extrapolate_to, f["a"], f["b"], f["c"]))}
        )
    write_json(
        ctx.output("fit"),
        {
            "reference_model": reference,
            "best_L": best_L,
            "net": net,
            "target": p.extrapolate_to,
            "fits": fits,
            "pool": {"rows": len(pool_q), "draws": draws},
        },
    )
    return {
        "best L": best_L,
        "extrapolated test accuracy": {
            L: None if f is None else round(f["at_target"], 4) for L, f in fits.items()
        },
    }

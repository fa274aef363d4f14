"""samplesize: the paper's Fig. "acc_vs_datano". A fresh pool of FCL-labelled, balanced training rows
(seed `samplesize.seed`, the main dataset's allowed-collision matrix); the paper's MLP of
`samplesize.net_mlp` (PyTorch, stopped by train.convergence as the train stage's trainings) trained `trials`
times on the first n rows for each size,
at L = 0 and at the L the train stage chose on validation for that MLP (MLP<net_mlp> (paper)); scored on
the main dataset's test and validation splits, so every size is judged on the same rows. Then the gain at
the paper's scale, measured: each of `scale_models` retrained on the whole pool (its train task, every
row) at L = 0 and at its best encoded L, `scale_repeats` paired repeats (seed i at both L). Every fit is
saved as it finishes (pipeline.engine.resumable): a killed run refits only those in flight.

Writes runs.csv (n_train, L, trial, updates run, whether they hit the cap, train / test / validation accuracy,
fit seconds), summary.csv
(per size and L: mean and std of train and test accuracy and of their gap), fit.json (per L, the
power law a - b n^-c fitted to the mean test accuracy, and its value at `extrapolate_to` rows) and
scale.csv (one row per scale model, L and repeat, as train's runs.csv).
"""

from __future__ import annotations

import dataclasses
import json
from typing import TYPE_CHECKING

import pandas as pd

from pipeline.engine import parallel, resumable
from pipeline.engine.atomic import write_json
from pipeline.engine.errors import ConfigError
from pipeline.labelling import dataset
from pipeline.learning import names, selection, train
from pipeline.learning.splits import load_splits
from pipeline.studies import sample_size, statistics

if TYPE_CHECKING:  # type-only: keeps the runner and the config out of this module's code key
    from pipeline.engine.runner import Context

NAME = "samplesize"
PARAMS = (
    "samplesize",
    "generate.chunk_size",
    "generate.max_draws",
    "robot",
    "train",  # the scale models' tasks are train's (configuration, engine, repeats)
    "report.alpha",
)
DEPS = ("generate", "encode", "search", "train")
PACKAGES = ("numpy", "scipy", "python-fcl", "scikit-learn", "xgboost-cpu", "torch")
OUTPUTS = {"runs": "runs.csv", "summary": "summary.csv", "fit": "fit.json", "scale": "scale.csv"}


def _scale_tasks(ctx: Context, cmp: pd.DataFrame) -> list[train.Task]:
    """Train's tasks of `scale_models` at L = 0 and their best encoded L, repeats 0..scale_repeats - 1,
    on every row they are given (no row cap, no subsample)."""
    p = ctx.params.samplesize
    unknown = [m for m in p.scale_models if m not in cmp.index]
    if unknown:
        raise ConfigError(
            f"samplesize.scale_models: {unknown} were not trained; choose from {sorted(cmp.index)}"
        )
    if p.scale_repeats > ctx.params.train.repeats:
        raise ConfigError(
            f"samplesize.scale_repeats ({p.scale_repeats}) exceeds train.repeats ({ctx.params.train.repeats})"
        )
    grid = json.loads(ctx.input("encode", "encoding").read_text())["L"]
    incumbents = json.loads(ctx.input("search", "incumbents").read_text())
    return [
        dataclasses.replace(t, max_samples=None, subsample=1.0)
        for t in train.tasks(ctx.params.train, grid, incumbents, ctx.params.execution.device)
        if t.model in p.scale_models and t.L in (0, cmp.loc[t.model].chosen_L) and t.repeat < p.scale_repeats
    ]


def _reference_L(ctx: Context, cmp: pd.DataFrame) -> tuple[str, int]:
    """The paper's MLP of `net_mlp` and the L the train stage chose for it on validation."""
    reference = names.model_name("mlp", ctx.params.samplesize.net_mlp, "paper")
    if reference not in cmp.index:  # before any work
        raise ConfigError(
            f"samplesize.net_mlp: its best L is the train stage's choice for {reference}, which was not trained; "
            f"add {ctx.params.samplesize.net_mlp} to train.paper_architectures {ctx.params.train.paper_architectures}"
        )
    return reference, int(cmp.loc[reference].chosen_L)


def _pool(ctx: Context):
    """The fresh FCL-labelled pool: joint angles, labels and the draws it took."""
    p, g, pr = ctx.params.samplesize, ctx.params.generate, ctx.params.robot
    bot = dataset.labelled_robot(ctx.input("generate", "manifest"), pr.urdf, pr.packages)
    with parallel.backend(ctx.params.execution, ctx.n_jobs) as n_jobs:
        return dataset.labelled_pool(
            ctx.input("generate", "manifest"),
            bot,
            max(p.sizes),
            p.seed,
            g.chunk_size,
            ctx.work / "pool",
            n_jobs,
            g.max_draws,
        )


def run(ctx: Context) -> dict:
    """Train the paper's MLP on the first n rows of a fresh labelled pool for each size, raw and at
    its chosen L, and fit the learning curve; returns the stage summary for stage.json."""
    p = ctx.params.samplesize
    cmp = selection.read(ctx.input("train", "selection"))
    reference, best_L = _reference_L(ctx, cmp)
    scale = _scale_tasks(ctx, cmp)
    pool_q, pool_y, draws = _pool(ctx)
    net = f"mlp{p.net_mlp}"
    common = {
        "net": net,
        "batch_size": p.batch_size,
        "learning_rate": p.learning_rate,
        "convergence": ctx.params.train.convergence,
        "device": ctx.params.execution.device,
    }
    tasks = sample_size.tasks(p.sizes, (0, best_L), p.trials, common)
    splits = load_splits(ctx.input("generate", "dataset"))
    big = dataclasses.replace(
        splits, theta={**splits.theta, "train": pool_q}, y={**splits.y, "train": pool_y}
    )
    # every fit is saved as it ends: a killed run refits only those in flight
    with parallel.backend(ctx.params.execution, ctx.n_jobs) as n_jobs:
        rows, fitted = resumable.imap_saved(
            sample_size.train_once,
            tasks,
            lambda t: ctx.work / "curve" / f"{sample_size.task_name(t)}.json",
            n_jobs,
            "samplesize",
            pool_q,
            pool_y,
            splits,
        )
        scaled, fitted_at_scale = resumable.imap_saved(
            sample_size.scale_run,
            scale,
            lambda t: ctx.work / "scale" / f"{t.key}.json",
            n_jobs,
            "samplesize at scale",
            big,
        )
    no_runs = None if scaled else ["model", "L", "repeat"]  # no scale models: the header alone
    scale_runs = pd.DataFrame(scaled, columns=no_runs)
    scale_runs.sort_values(["model", "L", "repeat"]).to_csv(ctx.output("scale"), index=False)
    gains = (
        {}
        if not scaled
        else dict(
            (r.model, round(r.gain_points, 2))
            for r in statistics.compare(scale_runs, ctx.params.report.alpha).itertuples()
        )
    )
    summary = _write_curve(ctx, sample_size.runs_table(rows))
    fits = sample_size.fits(summary, p.extrapolate_to)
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
        "fitted": fitted + fitted_at_scale,
        "resumed": len(rows) + len(scaled) - fitted - fitted_at_scale,
        "best L": best_L,
        "extrapolated test accuracy": {
            L: None if f is None else round(f["at_target"], 4) for L, f in fits.items()
        },
        f"gain at {len(pool_q):,} rows [points]": gains,
    }


def _write_curve(ctx: Context, runs: pd.DataFrame) -> pd.DataFrame:
    """Write runs.csv and summary.csv; returns the summary."""
    runs.to_csv(ctx.output("runs"), index=False)
    summary = sample_size.summarise(runs)
    summary.to_csv(ctx.output("summary"), index=False)
    return summary

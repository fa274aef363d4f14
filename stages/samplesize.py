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

from typing import TYPE_CHECKING

from pipeline.engine import parallel
from pipeline.engine.atomic import write_json
from pipeline.engine.errors import ConfigError
from pipeline.labelling import dataset
from pipeline.learning import names, selection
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


def run(ctx: Context) -> dict:
    """Train the paper's MLP on the first n rows of a fresh labelled pool for each size, raw and at
    its chosen L, and fit the learning curve; returns the stage summary for stage.json."""
    p, g, pr = ctx.params.samplesize, ctx.params.generate, ctx.params.robot
    cmp = selection.read(ctx.input("train", "selection"))
    reference = names.model_name("mlp", p.net_mlp, "paper")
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
    common = {
        "net": net,
        "batch_size": p.batch_size,
        "learning_rate": p.learning_rate,
        "convergence": ctx.params.train.convergence,
        "device": ctx.params.execution.device,
    }
    tasks = sample_size.tasks(p.sizes, (0, best_L), p.trials, common)
    splits = dataset.load_splits(ctx.input("generate", "dataset"))
    with parallel.backend(ctx.params.execution, ctx.n_jobs) as n_jobs:
        rows = list(
            parallel.imap(sample_size.train_once, tasks, n_jobs, "samplesize", pool_q, pool_y, splits)
        )
    runs = sample_size.runs_table(rows)
    runs.to_csv(ctx.output("runs"), index=False)
    summary = sample_size.summarise(runs)
    summary.to_csv(ctx.output("summary"), index=False)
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
        "best L": best_L,
        "extrapolated test accuracy": {
            L: None if f is None else round(f["at_target"], 4) for L, f in fits.items()
        },
    }

"""The cost of the scale target's units (`make scale`), measured: single training runs of the `scale`
profile's train stage (model, L, repeat), each run as the stage runs it (pipeline.learning.train.run_task,
one thread a worker, `--jobs` at a time), on the dataset its generate stage labelled (results/scale/generate:
run `python -m pipeline run --profile scale generate` first). Prints per run its fit seconds, epochs, updates
and test accuracy, from which docs/scaling.md sizes the target; `--rule-of paper` stops them by the paper's
rule instead (200 epochs, no early stop); `--engine sklearn` fits the MLPs in scikit-learn's MLPClassifier
(the paper's library, as the search builds it: 10 % of the rows held out, the best epoch on them kept) to
that rule's cap and patience instead of in the PyTorch engine. Quote ratios, not absolute times.
"""

from __future__ import annotations

import argparse
import os
import time
import warnings
from pathlib import Path

from joblib import Parallel, delayed

from pipeline.engine.config import ConvergenceParams, load_params
from pipeline.engine.kernels import pinned_environment
from pipeline.learning import train
from pipeline.learning.decide import collides
from pipeline.learning.search.builder import build_estimator
from pipeline.learning.splits import Splits, load_splits


def sklearn_run(splits: Splits, task: train.Task, rule: ConvergenceParams) -> dict:
    """One task's run with its MLP in scikit-learn (the search's builder, no engine) instead of PyTorch:
    the same rows, encoding and configuration, stopped by `rule`'s cap and patience (none: every epoch)."""
    X, y = train.training_split(splits, task)
    patience = rule.patience or rule.max_epochs
    model = build_estimator(task.family, dict(task.config), X.shape[1], rule.max_epochs, patience, task.seed)
    t = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # ConvergenceWarning at the cap is the protocol
        model.fit(X, y)
    fit_s = time.perf_counter() - t
    X_test, y_test = splits.encoded("test", task.L)
    return {
        "model": task.model,
        "L": task.L,
        "n_train_rows": len(y),
        "fit_seconds": fit_s,
        "n_iter": model[-1].n_iter_,
        "n_updates": None,
        "test_accuracy": float((collides(model, X_test) == y_test).mean()),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--models", nargs="+", default=["MLP3 (paper)", "MLP12 (paper)"], help="train's names")
    ap.add_argument("--L", nargs="+", type=int, default=[0], help="encoding levels; one run per model and L")
    ap.add_argument("--jobs", type=int, default=2, help="runs at a time, one thread each")
    ap.add_argument("--root", default="results/scale", help="the scale profile's results folder")
    ap.add_argument(
        "--rule-of",
        default="scale",
        help="profile whose train.convergence the runs stop by (paper: the paper's 200 epochs, no early stop)",
    )
    ap.add_argument(
        "--engine",
        choices=["torch", "sklearn"],
        default="torch",
        help="torch: as the train stage fits; sklearn: scikit-learn's MLPClassifier (the paper's library)",
    )
    a = ap.parse_args()
    os.environ.update(pinned_environment())  # the CLI's pins, inherited by the workers as the stage's are
    params, _ = load_params("params.yaml", "scale")
    rule = load_params("params.yaml", a.rule_of)[0].train.convergence
    params = params.model_copy(update={"train": params.train.model_copy(update={"convergence": rule})})
    dataset = Path(a.root) / "generate" / "dataset.parquet"
    if not dataset.is_file():
        raise SystemExit(
            f"{dataset}: not found; label it first: python -m pipeline run --profile scale generate"
        )
    splits = load_splits(dataset)
    # the paper's architectures need no search; a searched model's incumbent comes from search's output
    todo = [t for t in train.tasks(params.train, a.L, []) if t.model in a.models and t.repeat == 0]
    missing = set(a.models) - {t.model for t in todo}
    if missing:
        raise SystemExit(
            f"no such paper architecture in the scale profile's train section: {sorted(missing)}"
        )
    print(
        f"{'model':>14} {'L':>2} {'rows':>9} {'fit s':>7} {'epochs':>6} {'updates':>8} {'test acc':>8}",
        flush=True,
    )
    run = train.run_task if a.engine == "torch" else lambda s, t: sklearn_run(s, t, rule)
    runs = Parallel(n_jobs=a.jobs, return_as="generator_unordered")(delayed(run)(splits, t) for t in todo)
    for r in runs:  # as each finishes
        print(
            f"{r['model']:>14} {r['L']:>2} {r['n_train_rows']:>9} {r['fit_seconds']:>7.0f} {r['n_iter']:>6} "
            f"{r['n_updates'] or '-':>8} {r['test_accuracy']:>8.4f}",
            flush=True,
        )


if __name__ == "__main__":
    main()

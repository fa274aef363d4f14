"""The cost of the scale target's units (`make scale`), measured: single training runs of the `scale`
profile's train stage (model, L, repeat), each run as the stage runs it (pipeline.learning.train.run_task,
one thread a worker, `--jobs` at a time), on the dataset its generate stage labelled (results/scale/generate:
run `python -m pipeline run --profile scale generate` first). Prints per run its fit seconds, epochs, updates
and test accuracy, from which docs/scaling.md sizes the target; `--rule-of paper` stops them by the paper's
rule instead (200 epochs, no early stop). Quote ratios, not absolute times.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from joblib import Parallel, delayed

from pipeline.engine.config import load_params
from pipeline.engine.kernels import pinned_environment
from pipeline.learning import train
from pipeline.learning.splits import load_splits


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--models", nargs="+", default=["MLP3 (paper)", "MLP12 (paper)"], help="train's names")
    ap.add_argument("--L", type=int, default=0, help="encoding level of every run")
    ap.add_argument("--jobs", type=int, default=2, help="runs at a time, one thread each")
    ap.add_argument("--root", default="results/scale", help="the scale profile's results folder")
    ap.add_argument(
        "--rule-of",
        default="scale",
        help="profile whose train.convergence the runs stop by (paper: the paper's 200 epochs, no early stop)",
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
    todo = [t for t in train.tasks(params.train, [a.L], []) if t.model in a.models and t.repeat == 0]
    missing = set(a.models) - {t.model for t in todo}
    if missing:
        raise SystemExit(
            f"no such paper architecture in the scale profile's train section: {sorted(missing)}"
        )
    print(
        f"{'model':>14} {'L':>2} {'rows':>9} {'fit s':>7} {'epochs':>6} {'updates':>8} {'test acc':>8}",
        flush=True,
    )
    runs = Parallel(n_jobs=a.jobs, return_as="generator_unordered")(
        delayed(train.run_task)(splits, t) for t in todo
    )
    for r in runs:  # as each finishes
        print(
            f"{r['model']:>14} {r['L']:>2} {r['n_train_rows']:>9} {r['fit_seconds']:>7.0f} {r['n_iter']:>6} "
            f"{r['n_updates']:>8} {r['test_accuracy']:>8.4f}",
            flush=True,
        )


if __name__ == "__main__":
    main()

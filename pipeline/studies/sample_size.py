"""The paper's sample-size study: train and test accuracy of one MLP against the number of training rows
(the trainings, run in workers, and their tables), and a saturating power law fitted to the test accuracy
to extrapolate beyond the sizes run."""

from __future__ import annotations

import time
import warnings

import numpy as np
import pandas as pd
from scipy.optimize import curve_fit

from pipeline.learning.decide import collides
from pipeline.learning.estimators import NetClassifier
from pipeline.learning.splits import Splits
from pipeline.learning.train import Task, run_task


def power_law(n: np.ndarray, a: float, b: float, c: float) -> np.ndarray:
    """acc(n) = a - b n^-c: a is the accuracy with unlimited rows, c how fast the remaining error shrinks."""
    return a - b * np.power(n, -c)


def fit_power_law(n: np.ndarray, acc: np.ndarray) -> dict[str, float] | None:
    """Least-squares a, b, c (0 <= a <= 1, b >= 0, 0 < c <= 2) of mean accuracies at sizes n; None when
    the fit does not converge (the report then says so rather than extrapolate)."""
    n, acc = np.asarray(n, float), np.asarray(acc, float)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            (a, b, c), _ = curve_fit(
                power_law,
                n,
                acc,
                p0=(min(1.0, acc.max() + 0.01), 1.0, 0.5),
                bounds=([0, 0, 1e-3], [1, np.inf, 2]),
                maxfev=20000,
            )
    except (RuntimeError, ValueError):
        return None
    return {
        "a": float(a),
        "b": float(b),
        "c": float(c),
        "rmse": float(np.sqrt(np.mean((power_law(n, a, b, c) - acc) ** 2))),
    }


def tasks(sizes, Ls, trials: int, common: dict) -> list[dict]:
    """One training per size (largest first: no straggler), L and trial, each with the settings `common`."""
    return [
        {"n_train": n, "L": L, "trial": t, **common}
        for n in sorted(sizes, reverse=True)
        for L in Ls
        for t in range(trials)
    ]


def task_name(task: dict) -> str:
    """File name of one training's saved row."""
    return f"n{task['n_train']}-L{task['L']}-trial{task['trial']}"


def train_once(pool_q: np.ndarray, pool_y: np.ndarray, splits: Splits, task: dict) -> dict:
    """In a worker: one training on the first n_train pool rows, scored on train, test and validation."""
    n = task["n_train"]
    c = task["convergence"]
    clf = NetClassifier(
        task["net"],
        task["L"],
        frequencies="fixed",
        epochs=c.max_epochs,
        batch_size=task["batch_size"],
        learning_rate=task["learning_rate"],
        seed=task["trial"],
        patience=c.patience,
        checks_per_epoch=c.checks_per_epoch,
        decays=c.decays,
        holdout=c.holdout,
        device=task["device"],
    )
    t = time.perf_counter()
    clf.fit(pool_q[:n], pool_y[:n])
    fit_s = time.perf_counter() - t
    acc = {"train": float((collides(clf, pool_q[:n]) == pool_y[:n]).mean())}
    acc |= {s: float((collides(clf, splits.theta[s]) == splits.y[s]).mean()) for s in ("test", "validation")}
    return (
        {k: task[k] for k in ("n_train", "L", "trial")}
        | {
            "n_updates": clf.n_updates_,
            "epochs": clf.n_iter_,
            "best_epoch": clf.best_epoch_,
            "capped": clf.capped_,
        }
        | {f"{s}_accuracy": a for s, a in acc.items()}
        | {"fit_seconds": fit_s}
    )


def scale_run(splits: Splits, task: Task) -> dict:
    """In a worker: train's run of `task` (on every pool row), less its fitted model and curves."""
    return {k: v for k, v in run_task(splits, task).items() if k not in ("fitted", "curves")}


def runs_table(rows: list[dict]) -> pd.DataFrame:
    """`train_once`'s rows in (L, n_train, trial) order, with the train-test accuracy gap."""
    runs = pd.DataFrame(rows).sort_values(["L", "n_train", "trial"])
    runs["gap"] = runs.train_accuracy - runs.test_accuracy
    return runs


def summarise(runs: pd.DataFrame) -> pd.DataFrame:
    """Per L and size: mean and std of train and test accuracy and of their gap, median updates."""
    return (
        runs.groupby(["L", "n_train"])
        .agg(
            train_mean=("train_accuracy", "mean"),
            train_std=("train_accuracy", "std"),
            test_mean=("test_accuracy", "mean"),
            test_std=("test_accuracy", "std"),
            gap_mean=("gap", "mean"),
            gap_std=("gap", "std"),
            updates=("n_updates", "median"),
            epochs=("epochs", "median"),
        )
        .reset_index()
    )


def fits(summary: pd.DataFrame, target: int) -> dict[str, dict | None]:
    """Per L (as a string): the power law fitted to `summarise`'s mean test accuracy, with its value at
    `target` rows ('at_target'); None where the fit does not converge."""
    out = {}
    for L, s in summary.groupby("L"):
        f = fit_power_law(s.n_train, s.test_mean)
        out[str(L)] = (
            None if f is None else f | {"at_target": float(power_law(target, f["a"], f["b"], f["c"]))}
        )
    return out

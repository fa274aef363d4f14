"""Repeated training of searched configurations across the L grid, and the metrics of one run."""

from __future__ import annotations

import time
import warnings
from dataclasses import asdict, dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.dataset import load_split
from pipeline.metrics import rates
from pipeline.search.builder import build_estimator

SHORT = {"mlp": "MLP", "lda": "LDA", "gaussian_nb": "GNB", "random_forest": "RF", "k_nearest_neighbors": "KNN", "libsvm_svc": "SVM", "gradient_boosting": "GB", "xgboost": "XGB"}


def model_name(family: str, search_L: int) -> str:
    """'MLP3' is the MLP architecture found at L = 3 (the paper's naming), 'GB3' the GB found there."""
    return f"{SHORT[family]}{search_L}"


@dataclass(frozen=True)
class Task:
    """One training run: a searched configuration trained at L with one seed."""

    model: str
    family: str
    search_L: int
    config: tuple[tuple[str, Any], ...]  # hashable form of the configuration dict
    L: int
    repeat: int
    seed: int
    max_samples: int | None
    max_epochs: int

    @property
    def key(self) -> str:
        return f"{self.model}-L{self.L}-r{self.repeat}"


@lru_cache(maxsize=8)
def _data(dataset_dir: str, split: str, L: int, max_rows: int | None) -> tuple[np.ndarray, np.ndarray]:
    # A worker process trains many tasks at the same L: encode each split once per process.
    return load_split(Path(dataset_dir), split, L, max_rows)


def run_task(dataset_dir: Path, task: Task) -> dict[str, Any]:
    """Fit on the training split (first max_samples rows), score on the test split."""
    X, y = _data(str(dataset_dir), "train", task.L, task.max_samples)
    X_test, y_test = _data(str(dataset_dir), "test", task.L, None)
    model = build_estimator(task.family, dict(task.config), X.shape[1], task.max_epochs, task.seed)
    t = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # ConvergenceWarning at the epoch cap is the protocol, not a fault
        model.fit(X, y)
    fit_s = time.perf_counter() - t
    t = time.perf_counter()
    pred = model.predict(X_test)
    predict_s = time.perf_counter() - t
    test = rates(y_test, pred)
    row = {k: v for k, v in asdict(task).items() if k not in ("config", "max_samples", "max_epochs")}
    return {
        **row,
        "width": X.shape[1],
        "n_train_rows": len(y),
        "test_accuracy": test["accuracy"],
        "false_negative_rate": test["false_negative_rate"],
        "false_positive_rate": test["false_positive_rate"],
        "train_accuracy": float((model.predict(X) == y).mean()),
        "fit_seconds": fit_s,
        "predict_seconds": predict_s,
        "predict_us_per_sample": 1e6 * predict_s / len(y_test),
    }

"""Repeated training of searched (and the paper's) configurations across the L grid, and the metrics of
one run on the validation split (where every choice is made) and the test split (what is reported)."""

from __future__ import annotations

import time
import warnings
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import joblib
import numpy as np

from pipeline.engine import parallel, resumable
from pipeline.engine.atomic import replacing
from pipeline.engine.errors import ConfigError
from pipeline.labelling.metrics import rates
from pipeline.learning.decide import collides
from pipeline.learning.encoding import encoded_width, positional_encoding
from pipeline.learning.families import FAMILIES, Engine
from pipeline.learning.families import family as family_of
from pipeline.learning.names import model_name, run_key
from pipeline.learning.search.builder import build_estimator
from pipeline.learning.search.spaces import paper_configuration
from pipeline.learning.splits import Splits

if TYPE_CHECKING:  # type-only: keeps the runner and the config out of this module's code key
    from pipeline.engine.config import TrainParams
    from pipeline.engine.runner import Context


@dataclass(frozen=True)
class Task:
    """One training run: a configuration trained at L with one seed."""

    model: str
    family: str
    # 'searched' (our search's incumbent) or 'paper' (the paper's Table 1, or its fixed networks)
    architecture: str
    # the L it was searched at (the paper's Table 1 L for its MLPs); None: a fixed network
    search_L: int | None
    config: tuple[tuple[str, Any], ...]  # hashable form of the configuration dict
    L: int
    repeat: int
    seed: int
    max_samples: int | None
    subsample: float  # share of the training split the repeat draws with its seed (training_rows)
    engine: Engine  # how its MLP or network trains (PyTorch); unused by the other families
    # encoding frequencies: 'fixed' (the paper's 2^k pi) or 'learned' (networks that encode inside)
    frequencies: str = "fixed"

    @property
    def key(self) -> str:
        """File-name key of this run (names.run_key)."""
        return run_key(self.model, self.L, self.repeat)


def engine(p: TrainParams, device: str = "cpu") -> Engine:
    """The train section's PyTorch engine settings, on `device` (execution.device)."""
    c = p.convergence
    return Engine(
        holdout=c.holdout,
        checks_per_epoch=c.checks_per_epoch,
        patience=c.patience,
        decays=c.decays,
        max_epochs=c.max_epochs,
        mlp_batch_size=p.mlp_batch_size,
        device=device,
    )


def tasks(p: TrainParams, grid: list[int], incumbents: list[dict], device: str = "cpu") -> list[Task]:
    """Every training run of the train stage: each MLP incumbent and each of the paper's Table 1 MLPs at
    every L of the grid, the other incumbents at every L of other_L, each network with each frequency mode at
    every L of net_L, `repeats` times (`repeats_of` of the models it names)."""
    settings = engine(p, device)
    # (family, architecture, search L, configuration, L grid)
    other = [L for L in grid if L in p.other_L]
    configs = [
        (
            inc["family"],
            "searched",
            inc["L"],
            inc["config"],
            grid if FAMILIES[inc["family"]].table == "mlp" else other,
        )
        for inc in incumbents
    ]
    configs += [
        (f.name, "paper", L, paper_configuration(f.name, L), grid)
        for f in FAMILIES.values()
        if f.paper
        for L in p.paper_architectures
    ]
    for net, modes in p.nets.items():
        search_L = p.net_mlp if FAMILIES[net].table_1 else None  # PT-MLP3's body is the paper's MLP3
        for mode in modes:
            config = {
                "net": net if search_L is None else f"mlp{search_L}",
                "frequencies": mode,
                "batch_size": p.net_batch_size,
                "learning_rate": p.net_learning_rate,
            }
            configs.append((net, "paper", search_L, config, p.net_L))
    named = [(model_name(f, s, a, c.get("frequencies", "fixed")), f, a, s, c, g) for f, a, s, c, g in configs]
    trained = sorted({m for m, *_ in named})
    unknown = sorted(set(p.repeats_of) - set(trained))
    if unknown:
        raise ConfigError(f"train.repeats_of: {unknown} are not trained models; trained: {trained}")
    return [
        Task(
            model=model,
            family=family,
            architecture=architecture,
            search_L=search_L,
            config=tuple(sorted(config.items())),
            L=L,
            repeat=r,
            seed=r,
            max_samples=p.max_samples.get(family),
            subsample=p.subsample,
            engine=settings,
            frequencies=config.get("frequencies", "fixed"),
        )
        for model, family, architecture, search_L, config, L_grid in named
        for L in L_grid
        for r in range(p.repeats_of.get(model, p.repeats))
    ]


def _iterations(classifier) -> int | None:
    n_iter = getattr(classifier, "n_iter_", None)  # SVC keeps one count per class pair
    return None if n_iter is None else int(np.max(n_iter))


def model_input(task: Task) -> tuple[int, type]:
    """(L, dtype) of the rows a model reads: a network encodes raw float64 angles itself (the encoding
    is part of its graph); the rest read float32 rows encoded at the task's L."""
    return (0, np.float64) if family_of(task.family).encodes else (task.L, np.float32)


def estimator(task: Task, n_features: int):
    """The unfitted model of one task."""
    return build_estimator(
        task.family, dict(task.config), n_features, seed=task.seed, L=task.L, engine=task.engine
    )


def training_rows(n: int, task: Task) -> np.ndarray:
    """Sorted indices of the n training rows the task fits on: round(subsample n) drawn without replacement
    with the task's seed, then the first max_samples of them. They depend on the seed alone, so repeat i
    of every L (and every model) fits on the same rows and the repeats pair across L."""
    drawn = np.random.default_rng(task.seed).permutation(n)[: round(task.subsample * n)]
    return np.sort(drawn[: task.max_samples])


def training_split(splits: Splits, task: Task) -> tuple[np.ndarray, np.ndarray]:
    """(X, y) the task fits on: its training_rows, in its model's input (model_input)."""
    input_L, dtype = model_input(task)
    rows = training_rows(len(splits.y["train"]), task)
    return positional_encoding(splits.theta["train"][rows], input_L, dtype=dtype), splits.y["train"][rows]


def fit_task(splits: Splits, task: Task):
    """(the fitted model of one task, fit seconds); the same task gives the same model."""
    X, y = training_split(splits, task)
    model = estimator(task, X.shape[1])
    t = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # ConvergenceWarning at the epoch cap is the protocol, not a fault
        model.fit(X, y)
    return model, time.perf_counter() - t


def run_task(splits: Splits, task: Task) -> dict[str, Any]:
    """Fit on the task's training rows (training_rows), score on the validation and test splits with the
    checker's rule (decide.collides: a KNN's split vote is a collision), as the exported model scores.
    The row's 'curves' holds what is not a scalar: the training loss per epoch of networks and MLPs, and
    the encoding frequencies after training of the PyTorch networks. Repeat 0's row also carries the
    fitted model ('fitted'), which the train stage keeps for the stages that export or map it."""
    model, fit_s = fit_task(splits, task)
    input_L, dtype = model_input(task)
    X, y = training_split(splits, task)
    scores = {}
    for split in ("validation", "test"):
        X_s, y_s = splits.encoded(split, input_L, dtype=dtype)
        t = time.perf_counter()
        pred = collides(model, X_s)
        scores[split] = (rates(y_s, pred), time.perf_counter() - t, len(y_s))
    (val, _, _), (test, predict_s, n_test) = scores["validation"], scores["test"]
    row = {k: v for k, v in asdict(task).items() if k not in ("config", "max_samples", "subsample", "engine")}
    clf = model[-1]
    frequencies = getattr(clf, "frequencies_", None)
    return {
        **row,
        "width": encoded_width(splits.theta["train"].shape[1], task.L),
        "n_train_rows": len(y),
        # epochs an MLP or network ran, boosting rounds for GB; of the PyTorch engine: its updates, the epoch
        # whose weights it kept, and whether it ran to the epoch cap
        "n_iter": _iterations(clf),
        "n_updates": getattr(clf, "n_updates_", None),
        "best_epoch": getattr(clf, "best_epoch_", None),
        "capped": getattr(clf, "capped_", None),
        "validation_accuracy": val["accuracy"],
        "validation_false_negative_rate": val["false_negative_rate"],
        "validation_false_positive_rate": val["false_positive_rate"],
        "test_accuracy": test["accuracy"],
        "false_negative_rate": test["false_negative_rate"],
        "false_positive_rate": test["false_positive_rate"],
        "train_accuracy": float((collides(model, X) == y).mean()),
        "fit_seconds": fit_s,
        "predict_seconds": predict_s,
        "predict_us_per_sample": 1e6 * predict_s / n_test,
        "curves": {
            "loss": [float(v) for v in getattr(clf, "loss_curve_", [])],
            "frequencies": None if frequencies is None else frequencies.tolist(),
        },
    } | ({"fitted": model} if task.repeat == 0 else {})


def unit_file(ctx: Context, task: Task) -> Path:
    """Where the stage of `ctx` keeps one task's finished run (.json: its row; .joblib: repeat 0's model),
    keyed by the task's own inputs (the task, the dataset, the code), so a params edit that adds runs
    fits only the new ones."""
    return ctx.units / f"{task.key}-{ctx.unit_key(asdict(task), ('generate',))[:16]}"


def _longest_first(task: Task) -> tuple:
    """Sort key: networks, then the slow families (MLPs, forests), each from the largest L, so that no
    straggler starts last; networks first of all: loky takes a worker's memory baseline after its first
    task, so torch's ~300 MB must be in it, or loky restarts the worker as leaking."""
    f = FAMILIES[task.family]
    return (not f.encodes, not f.slow, -task.L)


def run_cached(
    tasks: list[Task], splits: Splits, ctx: Context, desc: str, keep_models: bool = True
) -> tuple[list[dict], int]:
    """Every task's run_task row, in task order, fitting only those without a finished unit (unit_file)
    and saving each as it finishes (resumable.imap_saved), so a killed run keeps every finished one; with
    `keep_models`, repeat 0's fitted model too. Returns (rows, runs fitted now)."""

    def keep(task: Task, row: dict) -> dict:
        fitted = row.pop("fitted", None)
        if fitted is not None and keep_models:
            with replacing(unit_file(ctx, task).with_suffix(".joblib")) as tmp:
                joblib.dump(fitted, tmp)
        return row

    with parallel.backend(ctx.params.execution, ctx.n_jobs) as n_jobs:
        return resumable.imap_saved(
            run_task,
            tasks,
            lambda t: unit_file(ctx, t).with_suffix(".json"),
            n_jobs,
            desc,
            splits,
            first=_longest_first,
            keep=keep,
        )


def model_path(models: Path, model: str, L: int) -> Path:
    """Where in `models` (the train stage's output of that name) repeat 0's fitted `model` at `L` is kept."""
    return models / f"{run_key(model, L, 0)}.joblib"


def load_model(models: Path, model: str, L: int):
    """Repeat 0's fitted model at L, as train scored it (so export and cspace do not refit)."""
    path = model_path(models, model, L)
    if not path.exists():
        raise FileNotFoundError(
            f"{path}: train keeps repeat 0's model at L = 0 and at each model's chosen and operating L only"
        )
    return joblib.load(path)

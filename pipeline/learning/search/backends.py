"""Search backends. Each returns a SearchResult for one (family, L) on one training matrix.

- smac: SMAC3 2.x HyperparameterOptimizationFacade over auto-sklearn's space, deterministic, holdout as
  auto-sklearn (stratified 67/33, random_state=1), default configuration first. Resumable without
  changing the result: every finished trial is kept, and a rerun replays SMAC's trajectory from the start,
  reading those trials back instead of fitting them again.
- autosklearn: real auto-sklearn 0.15 in its own Python 3.9 environment, run as a subprocess.
- paper: no search; the paper's Table 1 MLPs and each classical family's default configuration.
"""

from __future__ import annotations

import json
import os
import subprocess
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from sklearn.model_selection import StratifiedShuffleSplit

from pipeline.engine.errors import PipelineError
from pipeline.learning.decide import collides
from pipeline.learning.families import family as family_of
from pipeline.learning.search import autosklearn_worker
from pipeline.learning.search.builder import build_estimator
from pipeline.learning.search.spaces import configspace, paper_configuration, plain

AUTOSKLEARN_ENV = Path(__file__).resolve().parents[3] / ".venv-autosklearn"


@dataclass(frozen=True)
class Budget:
    """A search's budget: wall-clock seconds and/or a trial count (None: no limit of that kind)."""

    walltime_s: float | None
    n_trials: int | None

    def ended_by(self, n_trials: int) -> str:
        """'trials' when the trial budget ran out (a deterministic search), else 'walltime' (the safety
        net fired: the trial count, and so the incumbent, depends on the machine's speed)."""
        return "trials" if self.n_trials is not None and n_trials >= self.n_trials else "walltime"


@dataclass(frozen=True)
class MLPSchedule:
    """Epoch cap and early-stopping patience of MLP fits (auto-sklearn: 512 and 32)."""

    max_epochs: int
    patience: int


@dataclass
class SearchResult:
    """One search's outcome for (family, L): the incumbent configuration, its holdout accuracy, the trials
    run, seconds taken, what ended it, and the per-trial history."""

    family: str
    L: int
    backend: str
    config: dict[str, Any]
    holdout_accuracy: float | None  # on the search's own 33% holdout of its training rows
    n_trials: int
    seconds: float
    ended_by: str  # 'trials' | 'walltime' | 'fixed' (no search)
    history: pd.DataFrame = field(repr=False)

    def to_json(self) -> dict:
        """Every field but `history`, as a JSON-ready dict."""
        return {
            k: getattr(self, k)
            for k in (
                "family",
                "L",
                "backend",
                "config",
                "holdout_accuracy",
                "n_trials",
                "seconds",
                "ended_by",
            )
        }


def holdout(X: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """auto-sklearn's holdout: StratifiedShuffleSplit(test_size=0.33, random_state=1)."""
    tr, va = next(StratifiedShuffleSplit(n_splits=1, test_size=0.33, random_state=1).split(X, y))
    return X[tr], y[tr], X[va], y[va]


def holdout_accuracy(
    family: str, config: dict, X: np.ndarray, y: np.ndarray, mlp: MLPSchedule, seed: int
) -> float:
    """Accuracy on holdout()'s 33% of (X, y) of `family` with `config`, fitted on the other 67%, with
    the rule every scored model is scored by (decide.collides)."""
    X_tr, y_tr, X_va, y_va = holdout(X, y)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # convergence warnings are expected inside a budgeted search
        model = build_estimator(family, config, X.shape[1], mlp.max_epochs, mlp.patience, seed).fit(
            X_tr, y_tr
        )
    return float((collides(model, X_va) == y_va).mean())


def _trial_key(config: dict, seed: int) -> str:
    return json.dumps([plain(config), seed], sort_keys=True, default=str)


def _finished_trials(path: Path) -> dict[str, dict]:
    """Trials kept in `path` (JSON lines); a line cut short by a kill is ignored."""
    done = {}
    if path.exists():
        for line in path.read_text().splitlines():
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                continue
            done[row["key"]] = row
    return done


class _Target:
    """SMAC's target function: 1 - holdout accuracy of one configuration. Each finished trial is
    appended to `trials_file`; a trial found there is read back, not fitted again. SMAC is deterministic,
    so a rerun after a kill proposes the same configurations in the same order as an uninterrupted run."""

    def __init__(self, family: str, X: np.ndarray, y: np.ndarray, mlp: MLPSchedule, trials_file: Path):
        self.family, self.X, self.y, self.mlp, self.trials_file = family, X, y, mlp, trials_file

    def train(self, config, seed: int = 0) -> float:
        key = _trial_key(dict(config), seed)
        done = _finished_trials(self.trials_file).get(key)
        if done is not None:
            return 1.0 - done["accuracy"]
        t = time.perf_counter()
        accuracy = holdout_accuracy(self.family, dict(config), self.X, self.y, self.mlp, seed)
        with open(self.trials_file, "a") as f:
            f.write(json.dumps({"key": key, "accuracy": accuracy, "seconds": time.perf_counter() - t}) + "\n")
            f.flush()
            os.fsync(f.fileno())
        return 1.0 - accuracy


def trial_cap(family: str, budget: Budget) -> float | None:
    """Seconds one trial may take: a third of the search's wall-clock budget, for families whose fit has
    no iteration cap (an SVC that never converges may not eat the budget). Capped trials run in a
    subprocess (pynisher, about 2 s each), so bounded families run without one."""
    if budget.walltime_s is None or not family_of(family).unbounded:
        return None
    return max(5.0, budget.walltime_s / 3)


def smac_search(
    family: str,
    L: int,
    X: np.ndarray,
    y: np.ndarray,
    budget: Budget,
    seed: int,
    mlp: MLPSchedule,
    output_dir: Path,
) -> SearchResult:
    """SMAC3 over auto-sklearn's space for `family` on (X, y) within `budget`, from the default
    configuration, trials kept in `output_dir` so a rerun replays them instead of fitting again."""
    from smac import HyperparameterOptimizationFacade, Scenario
    from smac.initial_design import DefaultInitialDesign

    cs = configspace(family, seed=seed)
    walltime = budget.walltime_s if budget.walltime_s is not None else np.inf
    scenario = Scenario(
        cs,
        name=f"{family}-L{L}",
        output_directory=output_dir,
        deterministic=True,
        n_trials=budget.n_trials if budget.n_trials is not None else 10**9,
        walltime_limit=walltime,
        trial_walltime_limit=trial_cap(family, budget),
        crash_cost=1.0,
        seed=seed,
    )
    # auto-sklearn's SMAC starts from the default configuration alone (meta-learning off): so do we.
    initial = DefaultInitialDesign(scenario)
    output_dir.mkdir(parents=True, exist_ok=True)
    trials_file = output_dir / f"{family}-L{L}.trials.jsonl"
    target = _Target(family, X, y, mlp, trials_file)
    start = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # SMAC's surrogate warns on its first few points
        # overwrite: SMAC's own resume would re-seed its generator and propose other configurations than
        # an uninterrupted run; replaying from the start over the kept trials does not
        smac = HyperparameterOptimizationFacade(
            scenario, target.train, initial_design=initial, overwrite=True, logging_level=40
        )
        incumbent = smac.optimize()
    history = _smac_history(smac.runhistory, _finished_trials(trials_file))
    best = 1.0 - smac.runhistory.get_cost(incumbent)
    return SearchResult(
        family,
        L,
        "smac",
        plain(dict(incumbent)),
        best,
        len(history),
        time.perf_counter() - start,
        budget.ended_by(len(history)),
        history,
    )


def _smac_history(runhistory, kept: dict) -> pd.DataFrame:
    """One row per SMAC trial by config_id: accuracy, seconds (our own fit time from the `kept` trials,
    as a replayed trial takes none), status and configuration (JSON)."""
    rows = []
    for key, value in runhistory.items():
        cfg = dict(runhistory.get_config(key.config_id))
        trial = kept.get(_trial_key(cfg, key.seed), {})
        rows.append(
            {
                "config_id": key.config_id,
                "accuracy": 1.0 - value.cost,
                "seconds": trial.get("seconds", value.time),
                "status": value.status.name,
                "config": json.dumps(plain(cfg), default=str),
            }
        )
    return pd.DataFrame(rows).sort_values("config_id").reset_index(drop=True)


def paper_search(
    family: str, L: int, X: np.ndarray, y: np.ndarray, seed: int, mlp: MLPSchedule
) -> SearchResult:
    """No search: the paper's configuration for (family, L), scored once on the holdout (ended_by 'fixed')."""
    start = time.perf_counter()
    config = paper_configuration(family, L)
    acc = holdout_accuracy(family, config, X, y, mlp, seed)
    history = pd.DataFrame(
        [
            {
                "config_id": 1,
                "accuracy": acc,
                "seconds": time.perf_counter() - start,
                "status": "SUCCESS",
                "config": json.dumps(config),
            }
        ]
    )
    return SearchResult(family, L, "paper", config, acc, 1, time.perf_counter() - start, "fixed", history)


def autosklearn_python(env: Path = AUTOSKLEARN_ENV) -> Path:
    """The Python of the auto-sklearn env; raises PipelineError saying how to create it when absent."""
    python = env / "bin" / "python"
    if not python.exists():
        raise PipelineError(
            f"search.backend autosklearn needs auto-sklearn 0.15 in {env}; create it with `make autosklearn-env`"
        )
    return python


def autosklearn_search(
    family: str, L: int, X: np.ndarray, y: np.ndarray, budget: Budget, seed: int, work: Path
) -> SearchResult:
    """Run auto-sklearn 0.15 (one classifier, no_preprocessing, no ensemble, holdout) in its own env."""
    if family_of(family).autosklearn is None:
        raise PipelineError(
            f"search.families.{family}: not an auto-sklearn 0.15 classifier (use backend smac)"
        )
    if budget.walltime_s is None:
        raise PipelineError("search.walltime_s: the autosklearn backend budgets in wall seconds; set it")
    python = autosklearn_python()
    work.mkdir(parents=True, exist_ok=True)
    data, out = work / f"{family}-L{L}.npz", work / f"{family}-L{L}.json"
    if not out.exists():  # resume: a finished search is not rerun
        np.savez(data, X=X, y=y)
        args = [
            str(python),
            autosklearn_worker.__file__,
            str(data),
            family_of(family).autosklearn,
            str(int(budget.walltime_s)),
            str(seed),
            str(out),
            str(work / f"{family}-L{L}-tmp"),
        ]
        proc = subprocess.run(args, capture_output=True, text=True, env={**os.environ, "PYTHONPATH": ""})
        if proc.returncode != 0:
            raise RuntimeError(f"auto-sklearn search {family} L={L} failed:\n{proc.stderr[-3000:]}")
        data.unlink()
    res = json.loads(out.read_text())
    names = set(configspace(family).keys())
    config = {_our_name(k): v for k, v in res["config"].items() if _our_name(k) in names}
    return SearchResult(
        family,
        L,
        "autosklearn",
        config,
        res["val_accuracy"],
        res["n_trials"],
        res["seconds"],
        "walltime",
        pd.DataFrame(res["history"]),
    )


def _our_name(autosklearn_name: str) -> str:
    """'classifier:mlp:alpha' -> 'classifier:alpha'; 'data_preprocessor:...:rescaling:__choice__' ->
    'rescaling:__choice__'."""
    parts = autosklearn_name.split(":")
    if parts[0] == "classifier" and len(parts) == 3:
        return f"classifier:{parts[2]}"
    if parts[0] == "data_preprocessor" and "numerical_transformer" in parts:
        return ":".join(parts[parts.index("numerical_transformer") + 1 :])
    return autosklearn_name

"""search: the best configuration per (model family, L) with the configured backend.

Writes history-<family>-L<L>.csv per search (its trials) and incumbents.json (every incumbent).
"""

from __future__ import annotations

import json
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING

from pipeline.engine import parallel
from pipeline.engine.atomic import write_json
from pipeline.learning.search import backends
from pipeline.learning.search.backends import Budget, MLPSchedule
from pipeline.learning.search.spaces import paper_configuration
from pipeline.learning.splits import Splits, load_splits

if TYPE_CHECKING:  # type-only: keeps the runner and the config out of this module's code key
    from pipeline.engine.runner import Context

NAME = "search"
PARAMS = ("search",)
DEPS = ("generate",)
# distributions whose versions its results depend on
PACKAGES = (
    "numpy",
    "scipy",
    "scikit-learn",
    "smac",
    "ConfigSpace",
    "xgboost-cpu",
)
# every incumbent; the trials of each (family, L) search, history-mlp-L0.csv
OUTPUTS = {
    "incumbents": "incumbents.json",
    "history": "history-{}.csv",
}


def _search(splits: Splits, task: tuple[str, int], params, work: Path) -> backends.SearchResult:
    """One (family, L) search, in a worker. `work` holds only SMAC's scratch and its finished trials (for
    resuming a search killed midway); a worker on another host without the shared folder keeps them locally."""
    family, L = task
    X, y = splits.encoded("train", L, params.max_samples)
    seed = params.seed + L  # independent searches per L: one seed would replay one trajectory at every L
    budget = Budget(params.walltime_s, params.trials(family))
    mlp = MLPSchedule(params.mlp_max_epochs, params.mlp_patience)
    if params.backend == "smac":
        res = backends.smac_search(family, L, X, y, budget, seed, mlp, work / "smac")
    elif params.backend == "autosklearn":
        res = backends.autosklearn_search(family, L, X, y, budget, seed, work / "autosklearn")
    else:
        res = backends.paper_search(family, L, X, y, seed, mlp)
    return res


def run(ctx: Context) -> dict:
    """Search every (family, L) of `search.families` with the configured backend into incumbents.json and
    one history CSV per search; returns the incumbents' summary for stage.json."""
    p = ctx.params.search
    if p.backend == "autosklearn":
        backends.autosklearn_python()  # fail before any work when the environment is missing
    tasks = [(fam, L) for fam, grid in p.families.items() for L in grid]
    if p.backend == "paper":
        for fam, L in tasks:
            paper_configuration(fam, L)  # a search L outside the paper's Table 1 fails now
    done = {t: ctx.work / "done" / f"{t[0]}-L{t[1]}" for t in tasks}
    todo = [t for t in tasks if not (done[t] / "incumbent.json").exists()]
    splits = load_splits(ctx.input("generate", "dataset"))
    with parallel.backend(ctx.params.execution, ctx.n_jobs) as n_jobs:
        for res in parallel.imap(
            partial(_search, params=p, work=ctx.work), todo, min(n_jobs, len(todo) or 1), "search", splits
        ):
            folder = done[(res.family, res.L)]  # the driver persists each finished search, not the worker
            folder.mkdir(parents=True, exist_ok=True)
            res.history.to_csv(folder / "history.csv", index=False)
            # written last: its presence marks the search done
            write_json(folder / "incumbent.json", res.to_json())
    incumbents = []
    for t in tasks:
        ctx.output("history", done[t].name).write_bytes((done[t] / "history.csv").read_bytes())
        incumbents.append(json.loads((done[t] / "incumbent.json").read_text()))
    write_json(ctx.output("incumbents"), incumbents)
    return {
        "searches": len(tasks),
        "resumed": len(tasks) - len(todo),
        "best": {f"{r['family']}-L{r['L']}": r["holdout_accuracy"] for r in incumbents},
        "ended_by_walltime": [f"{r['family']}-L{r['L']}" for r in incumbents if r["ended_by"] == "walltime"],
    }

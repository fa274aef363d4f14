"""The planning stage's experiments: which exported checkers plan, the validators that ask them, every
query planned with each, and the two uses of a checker's gradient (repair, trajectory optimisation), each
against its FCL baseline. Results come back as the tables the stage writes."""

from __future__ import annotations

import gc
import time
from pathlib import Path
from typing import TYPE_CHECKING, Mapping

import numpy as np
import pandas as pd
from tqdm.auto import tqdm

from pipeline.deployment import motion_planning, path_optimisation, repairs
from pipeline.deployment.checker import LearnedChecker
from pipeline.engine.errors import PipelineError
from pipeline.labelling import fast_exact
from pipeline.learning import selection
from pipeline.learning.families import FAMILIES

if TYPE_CHECKING:  # type-only: keeps the config out of this module's code key
    from pipeline.engine.config import PlanningParams

Query = tuple[np.ndarray, np.ndarray]  # (start, goal) radians
TRAJOPT = "trajopt"  # trajopt.csv's method: trajectory optimisation on a model's logit (its `model`)
RRT = "rrt"  # trajopt.csv's method: RRTConnect + simplification with FCL's batched edges


def choose_models(
    exported: pd.DataFrame, cards: Mapping[str, dict], cmp: pd.DataFrame
) -> tuple[str, str, str]:
    """(lightest exported MLP: fewest weights at its L, exported model of best validation accuracy at its
    operating L, the same among models with a gradient), from exports.csv's exported rows, their cards
    and train's selection: chosen on the cards and validation, never test. Not the fastest by timing: the
    MLPs' single-call times lie within one standard deviation of each other, so that choice changed from
    run to run. The MLP also has a gradient: repair and trajectory optimisation use it, and repair also
    the third."""
    light = selection.lightest_mlp(
        {
            m: (c["config"], c["L"], len(c["joints"]))
            for m, c in cards.items()
            if FAMILIES[c["family"]].layered
        }
    )
    if light is None:
        raise PipelineError(
            "planning: no exported scikit-learn MLP to plan with (train one: search.families.mlp "
            "or train.paper_architectures)"
        )
    differentiable = exported.model[exported.gradient.astype(bool)]
    if differentiable.empty:
        raise PipelineError(
            "planning: no exported model has a gradient (an MLP or a PyTorch network) for "
            "repair and trajectory optimisation"
        )
    return (
        light,
        selection.best_by_validation(cmp, exported.model),
        selection.best_by_validation(cmp, differentiable),
    )


def validators(
    bot, fcl_precise, fcl_simplified, onnx: Mapping[str, Path], light: str, best: str, first_threshold: float
) -> list[motion_planning.Validator]:
    """The validators in the report's order: FCL on the labels' precise and simplified models
    (`fcl_precise`, `fcl_simplified`), the compiled exact checker (coal, precise), the learned `light` and
    `best` alone at their safe thresholds, and `light` in front of coal: verified and as a cascade (its
    card's thresholds) per state, and first on edges at `first_threshold`; `onnx` maps each model to its
    exported file (the compiled engine where it has one)."""
    precise = lambda q: fcl_precise.check(q, n_jobs=1)  # noqa: E731
    coal = fast_exact.FastChecker(bot, "precise", fcl_precise.acm).check  # the same labels, in C++
    simplified = lambda q: fcl_simplified.check(q, n_jobs=1)  # noqa: E731
    # the card's safe threshold
    alone = {m: LearnedChecker.load(onnx[m]) for m in dict.fromkeys((light, best))}
    first = LearnedChecker.load(onnx[light], threshold=first_threshold)
    fronted = {mode: LearnedChecker.load(onnx[light], mode=mode) for mode in ("verified", "cascade")}
    V, Id = motion_planning.Validator, motion_planning.ValidatorId
    return [
        V.per_state(Id("fcl", batched=False), precise),
        V.per_edge(motion_planning.FCL_EDGES, precise, precise),
        V.per_state(Id("fcl_simplified", batched=False), simplified),
        V.per_state(motion_planning.COAL_STATES, coal),
        *[V.per_edge(Id("learned", True, m, "alone"), c.check, c.check) for m, c in alone.items()],
        *[
            _passing(V.per_state(Id("learned", False, light, mode), c.check), c)
            for mode, c in fronted.items()
        ],
        # single states by coal, as the coal validator: the two differ in their edges alone
        V.per_edge(Id("learned", True, light, "first"), coal, first.check, coal),
    ]


def _passing(v: motion_planning.Validator, cascade: LearnedChecker) -> motion_planning.Validator:
    """`v` reporting the share of the states it was asked that `cascade` passed on to coal."""
    v.passed_on = lambda: cascade.asked / max(cascade.answered, 1)
    return v


def path_key(validator: str, query: int) -> str:
    """paths.npz's key of one returned (simplified) path: the validator's key and the query."""
    return f"{validator}|{query}"


def _plan_row(
    v: motion_planning.Validator, query: Query, bot, p: PlanningParams, precise: motion_planning.Check
) -> dict:
    """plans.csv's columns of one planned query (the simplified path under "path" when solved)."""
    start, goal = query
    if v.state(np.stack([start, goal])).any():  # OMPL would fail at once: say why
        return {"solved": False, "reason": motion_planning.ENDPOINTS_REJECTED}
    r = motion_planning.plan(
        v, start, goal, bot.lower, bot.upper, p.resolution, p.time_limit, p.simplify_limit
    )
    row = {
        "solved": r.solved,
        "reason": "" if r.solved else motion_planning.TIME_LIMIT,
        "plan_s": r.plan_seconds,
        "simplify_s": r.simplify_seconds,
        "checker_plan_s": r.checker_plan_seconds,
        "checker_simplify_s": r.checker_simplify_seconds,
        "calls": r.calls,
        "configurations": r.configurations,
    }
    if r.solved:
        rc = motion_planning.recheck(r.simplified, precise, p.recheck_step)
        row |= {
            "path": r.simplified,
            "length_raw": motion_planning.path_length(r.raw),
            "length_simplified": motion_planning.path_length(r.simplified),
            "waypoints": len(r.simplified),
            "collides": rc.collides,
            "colliding_states": rc.colliding_states,
            "penetration": rc.penetration,
        }
    return row


def plan_queries(
    validators: list[motion_planning.Validator],
    queries: list[Query],
    bot,
    p: PlanningParams,
    precise: motion_planning.Check,
) -> tuple[pd.DataFrame, pd.DataFrame, dict[str, np.ndarray]]:
    """(plans: per validator and query; edges: per validator with batched edges or a cascade, its edge
    statistics and share passed to coal; every simplified path by `path_key`, so that its re-check can be
    repeated)."""
    rows, edges, paths = [], [], {}
    for v in tqdm(validators, desc="planning", unit="checker"):
        for i, query in enumerate(queries):
            row = v.id.columns() | {"query": i} | _plan_row(v, query, bot, p, precise)
            if "path" in row:
                paths[path_key(v.id.key, i)] = row.pop("path")
            rows.append(row)
        stats = v.edge_stats()  # batched edges' statistics, a cascade's share passed to coal
        if stats:
            edges.append({"validator": v.id.key, **stats})
    gc.collect()  # OMPL's Python validators hold reference cycles; free them before the interpreter exits
    return pd.DataFrame(rows), pd.DataFrame(edges), paths


def repair(
    models: list[LearnedChecker], precise: motion_planning.Check, q0: np.ndarray, bot, p: PlanningParams
) -> tuple[pd.DataFrame, dict[str, np.ndarray]]:
    """Colliding configurations q0 repaired by descent on each model's logit (FCL confirming) and by
    rejection sampling: (repair.csv: per method and configuration, each method's repaired q0)."""
    r_p = p.repair
    target = repairs.logit_threshold(p.first_threshold)
    results = {}
    for lc in models:
        t = time.perf_counter()
        q, ok, steps = repairs.repair_confirmed(
            lc.logit(),
            precise,
            q0,
            bot.lower,
            bot.upper,
            target,
            r_p.margin,
            r_p.step,
            r_p.max_steps,
            r_p.rounds,
        )
        results[(repairs.DESCENT, lc.card["model"])] = (
            q,
            ok,
            steps,
            (time.perf_counter() - t) / len(q0),
        )
    t = time.perf_counter()
    q, ok = repairs.rejection_repair(
        precise, q0, bot.lower, bot.upper, r_p.radius, 2.0, r_p.max_radius, r_p.samples, p.seed
    )
    results[(repairs.REJECTION, "")] = (q, ok, None, (time.perf_counter() - t) / len(q0))
    rows = [
        {
            "method": method,
            "model": model,
            "config": i,
            "success": bool(ok[i]),
            "displacement": float(np.linalg.norm(q[i] - q0[i])),
            "seconds per config": sec,
            "steps": None if steps is None else int(steps[i]),
        }
        for (method, model), (q, ok, steps, sec) in results.items()
        for i in range(len(q0))
    ]
    return pd.DataFrame(rows), {repairs.key(*m): r[0] for m, r in results.items()}


def _trajopt_row(
    logit_checker: LearnedChecker, i: int, query: Query, bot, p: PlanningParams, precise
) -> dict:
    """trajopt.csv's row of trajectory optimisation on query i, on the checker's logit at its safe
    threshold (the model plans alone) less the margin."""
    o = p.trajopt
    target = repairs.logit_threshold(logit_checker.threshold) - o.margin
    t = time.perf_counter()
    tr = path_optimisation.optimise_path(
        logit_checker.logit(),
        *query,
        bot.lower,
        bot.upper,
        o.waypoints,
        o.subdivisions,
        target,
        o.smoothness,
        o.learning_rate,
        o.iterations,
    )
    sec = time.perf_counter() - t
    rc = motion_planning.recheck(tr.path, precise, p.recheck_step)
    return {
        "query": i,
        "method": TRAJOPT,
        "model": logit_checker.card["model"],
        "success": not rc.collides,
        "model free": tr.model_free,
        "seconds": sec,
        "iterations": tr.iterations,
        "length": motion_planning.path_length(tr.path),
        "penetration": rc.penetration,
    }


def _rrt_row(i: int, r: pd.Series) -> dict:
    """trajopt.csv's row of RRTConnect with FCL's batched edges plus simplification (plans.csv's row r)."""
    return {
        "query": i,
        "method": RRT,
        "model": "",
        "success": bool(r.solved) and not bool(r.get("collides", False)),
        "model free": None,
        "seconds": float(np.nansum([r.get("plan_s", np.nan), r.get("simplify_s", np.nan)])),
        "iterations": None,
        "length": r.get("length_simplified", np.nan),
        "penetration": r.get("penetration", np.nan),
    }


def trajopt(
    logit_checker: LearnedChecker, queries: list[Query], plans: pd.DataFrame, bot, p: PlanningParams, precise
) -> pd.DataFrame:
    """trajopt.csv: per query of the first `trajopt.queries`, trajectory optimisation on the checker's
    logit against RRTConnect with FCL's batched edges (its rows of `plans`)."""
    rrt = plans[plans.validator == motion_planning.FCL_EDGES.key].set_index("query")
    rows = []
    for i, query in enumerate(queries[: p.trajopt.queries]):
        rows += [_trajopt_row(logit_checker, i, query, bot, p, precise), _rrt_row(i, rrt.loc[i])]
    return pd.DataFrame(rows)

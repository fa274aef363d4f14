"""planning (beyond the paper: its "computation efficiency applied in robot motion planning" and
"differentiability enables gradient-based planners"): the checkers inside a real motion planner.

The same queries for every checker (free start and goal by FCL on the precise model, goal near its
start, the straight edge between them colliding), OMPL's RRTConnect and then its path simplification,
each timed apart, with eight validators:
- FCL precise one state at a time (OMPL's default), FCL precise with each edge's states in one batched
  call, FCL simplified one state at a time, and the same precise labels compiled (Pinocchio FK + coal,
  pipeline.labelling.fast_exact) one state at a time;
- learned alone at its safe threshold, edges batched: the lightest exported MLP (fewest weights) and the exported model
  of best validation accuracy;
- the lightest MLP verified per state (FCL confirms every state it calls free), and learned first on
  whole edges (the MLP rejects an edge, or FCL confirms all its states in one batched call; single
  states by FCL).
Every returned path is re-checked by FCL on the precise model every `recheck_step` rad per joint.

Gradients at work: colliding test configurations repaired by descent on the logit of the lightest MLP
and of the exported model of best validation accuracy that has a gradient (FCL confirming), against
rejection sampling in a growing box; and CHOMP-style optimisation, on the lightest MLP's logit at its
safe threshold, of the straight path of each query, against RRTConnect with FCL's batched edges plus
simplification.

Writes queries.npz, plans.csv (per checker and query), paths.npz (each returned path), planning.csv (per checker, with the edge
statistics of the batched validators), repair.csv (per configuration and method), repair.npz (the
colliding configurations and every method's results) and trajopt.csv (per query, both methods).
"""

from __future__ import annotations

import gc
import json
import time
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd
from tqdm.auto import tqdm

from pipeline.deployment import motion_planning
from pipeline.deployment.checker import LearnedChecker, mlp_weights
from pipeline.engine.errors import PipelineError
from pipeline.labelling import dataset, fast_exact
from pipeline.learning import selection, train

if TYPE_CHECKING:  # type-only: keeps the runner and the config out of this module's code key
    from pipeline.engine.runner import Context

NAME = "planning"
PARAMS = ("planning", "robot")
DEPS = ("generate", "train", "export")
PACKAGES = ("numpy", "ompl", "onnxruntime", "torch", "python-fcl", "pin", "coal")
OUTPUTS = {
    "plans": "plans.csv",
    "planning": "planning.csv",
    "repair": "repair.csv",
    "trajopt": "trajopt.csv",
    "repaired": "repair.npz",
    "queries": "queries.npz",
    "paths": "paths.npz",
}  # read back by pipeline.report.planning


def _models(ctx: Context) -> tuple[str, str, str]:
    """(lightest exported MLP: fewest weights at its L, exported model of best validation accuracy at its
    operating L, the same among models with a gradient): chosen on the cards and validation, never test.
    Not the fastest by timing: the MLPs' single-call times lie within one standard deviation of each
    other, so that choice changed from run to run. The MLP also has a gradient: repair and trajectory
    optimisation use it, and repair also the third."""
    exported = pd.read_csv(ctx.input("export", "exports"))
    exported = exported[exported.skipped.isna()]
    cards = {m: json.loads(ctx.input("export", "card", train.slug(m)).read_text()) for m in exported.model}
    mlps = {
        m: mlp_weights(c["config"], c["L"], len(c["joints"]))
        for m, c in cards.items()
        if c["family"] == "mlp"
    }
    if not mlps:
        raise PipelineError(
            "planning: no exported scikit-learn MLP to plan with (train one: search.families.mlp or train.paper_architectures)"
        )
    cmp = selection.read(ctx.input("train", "selection")).loc[exported.model]
    with_gradient = cmp[exported.set_index("model").loc[cmp.index].gradient.astype(bool)]
    if with_gradient.empty:
        raise PipelineError(
            "planning: no exported model has a gradient (an MLP or a PyTorch network) for repair and trajectory optimisation"
        )
    return (
        min(sorted(mlps), key=mlps.get),
        cmp.val_operating.idxmax(),
        with_gradient.val_operating.idxmax(),
    )


def _load(ctx: Context, model: str, **kw) -> LearnedChecker:
    return LearnedChecker.load(ctx.input("export", "checker", train.slug(model)), **kw)


def _validators(
    ctx: Context, bot, light: str, best: str, fcl_p
) -> list[tuple[str, motion_planning.Validator]]:
    """(kind, validator) in the report's order; `fcl_p` is FCL on the labels' precise model."""
    p = ctx.params.planning
    precise = lambda q: fcl_p.check(q, n_jobs=1)  # noqa: E731
    compiled = fast_exact.FastChecker(bot, "precise", fcl_p.acm).check  # the same labels, in C++
    fcl_s = dataset.labels_checker(ctx.input("generate", "manifest"), bot, "simplified")
    simplified = lambda q: fcl_s.check(q, n_jobs=1)  # noqa: E731
    alone = {m: _load(ctx, m) for m in dict.fromkeys((light, best))}  # at the card's safe threshold
    first = _load(ctx, light, threshold=p.first_threshold)
    verified = _load(ctx, light, threshold=p.first_threshold, mode="verified")
    V = motion_planning.Validator
    return [
        ("FCL", V.per_state(motion_planning.FCL_STATES, precise)),
        ("FCL", V.per_edge(motion_planning.FCL_EDGES, precise, precise)),
        ("FCL simplified", V.per_state("FCL simplified, per state", simplified)),
        ("coal", V.per_state(motion_planning.COAL_STATES, compiled)),
        *[
            ("learned alone", V.per_edge(f"{m} alone (safe threshold), batched edges", c.check, c.check))
            for m, c in alone.items()
        ],
        ("learned + FCL", V.per_state(f"{light} verified, per state", verified.check)),
        # single states by FCL, as in FCL's batched validator: the two differ in their edges alone
        (
            "learned + FCL",
            V.per_edge(f"{light} first on batched edges, FCL confirms", precise, first.check, precise),
        ),
    ]


def path_key(checker: str, query: int) -> str:
    """paths.npz's key of one returned (simplified) path."""
    return f"{checker}|{query}"


def _plans(ctx: Context, bot, queries, validators, precise) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(plans: per checker and query; edges: per checker with batched edges, its edge statistics);
    writes paths.npz (every simplified path, so that its re-check can be repeated)."""
    p = ctx.params.planning
    rows, edges, paths = [], [], {}
    for kind, v in tqdm(validators, desc="planning", unit="checker"):
        for i, (start, goal) in enumerate(queries):
            row = {"checker": v.name, "kind": kind, "query": i}
            if v.state(np.stack([start, goal])).any():  # OMPL would fail at once: say why
                rows.append({**row, "solved": False, "reason": motion_planning.ENDPOINTS_REJECTED})
                continue
            r = motion_planning.plan(
                v, start, goal, bot.lower, bot.upper, p.resolution, p.time_limit, p.simplify_limit
            )
            row |= {
                "solved": r.solved,
                "reason": "" if r.solved else "time limit",
                "plan_s": r.plan_seconds,
                "simplify_s": r.simplify_seconds,
                "checker_plan_s": r.checker_plan_seconds,
                "checker_simplify_s": r.checker_simplify_seconds,
                "calls": r.calls,
                "configurations": r.configurations,
            }
            if r.solved:
                paths[path_key(v.name, i)] = r.simplified
                rc = motion_planning.recheck(r.simplified, precise, p.recheck_step)
                row |= {
                    "length_raw": motion_planning.path_length(r.raw),
                    "length_simplified": motion_planning.path_length(r.simplified),
                    "waypoints": len(r.simplified),
                    "collides": rc.collides,
                    "colliding_states": rc.colliding_states,
                    "penetration": rc.penetration,
                }
            rows.append(row)
        if v.edge is not None:
            edges.append({"checker": v.name, **v.edge_stats()})
    np.savez_compressed(ctx.output("paths"), **paths)
    gc.collect()  # OMPL's Python validators hold reference cycles; free them before the interpreter exits
    return pd.DataFrame(rows), pd.DataFrame(edges)


def _repair(ctx: Context, bot, models: list[LearnedChecker], precise) -> pd.DataFrame:
    """Colliding test configurations repaired by descent on each model's logit (FCL confirming) and by
    rejection sampling; writes repair.npz (the configurations and every method's results)."""
    p = ctx.params.planning.repair
    splits = dataset.load_splits(ctx.input("generate", "dataset"))
    q0 = splits.theta["test"][splits.y["test"].astype(bool)][: p.configs].astype(np.float64)
    target = motion_planning.logit_threshold(ctx.params.planning.first_threshold)
    results = {}
    for lc in models:
        t = time.perf_counter()
        q, ok, steps = motion_planning.repair_confirmed(
            lc.logit(), precise, q0, bot.lower, bot.upper, target, p.margin, p.step, p.max_steps, p.rounds
        )
        results[f"gradient descent ({lc.card['model']})"] = (
            q,
            ok,
            steps,
            (time.perf_counter() - t) / len(q0),
        )
    t = time.perf_counter()
    q, ok = motion_planning.rejection_repair(
        precise, q0, bot.lower, bot.upper, p.radius, 2.0, p.max_radius, p.samples, ctx.params.planning.seed
    )
    results["rejection sampling"] = (q, ok, None, (time.perf_counter() - t) / len(q0))
    np.savez_compressed(
        ctx.output("repaired"), colliding=q0, **{method: r[0] for method, r in results.items()}
    )
    rows = []
    for method, (q, ok, steps, sec) in results.items():
        for i in range(len(q0)):
            rows.append(
                {
                    "method": method,
                    "config": i,
                    "success": bool(ok[i]),
                    "displacement": float(np.linalg.norm(q[i] - q0[i])),
                    "seconds per config": sec,
                    "steps": None if steps is None else int(steps[i]),
                }
            )
    return pd.DataFrame(rows)


def _trajopt(
    ctx: Context, bot, logit_checker: LearnedChecker, queries, plans: pd.DataFrame, precise
) -> pd.DataFrame:
    p = ctx.params.planning
    o = p.trajopt
    target = (
        motion_planning.logit_threshold(logit_checker.threshold) - o.margin
    )  # the model plans alone: its safe threshold
    rrt = plans[plans.checker == motion_planning.FCL_EDGES].set_index("query")
    rows = []
    for i, (start, goal) in enumerate(queries[: o.queries]):
        t = time.perf_counter()
        tr = motion_planning.optimise_path(
            logit_checker.logit(),
            start,
            goal,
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
        rows.append(
            {
                "query": i,
                "method": f"trajectory optimisation ({logit_checker.card['model']} logit)",
                "success": not rc.collides,
                "model free": tr.model_free,
                "seconds": sec,
                "iterations": tr.iterations,
                "length": motion_planning.path_length(tr.path),
                "penetration": rc.penetration,
            }
        )
        r = rrt.loc[i]
        ok = bool(r.solved) and not bool(r.get("collides", False))
        rows.append(
            {
                "query": i,
                "method": "RRTConnect + simplification (FCL precise, batched edges)",
                "success": ok,
                "model free": None,
                "seconds": float(np.nansum([r.get("plan_s", np.nan), r.get("simplify_s", np.nan)])),
                "iterations": None,
                "length": r.get("length_simplified", np.nan),
                "penetration": r.get("penetration", np.nan),
            }
        )
    return pd.DataFrame(rows)


def run(ctx: Context) -> dict:
    """Plan the same queries with FCL and with the learned checkers in OMPL, then repair and optimise
    with their gradients; writes the stage's tables and returns its summary for stage.json."""
    import torch

    torch.set_num_threads(1)  # one thread, as the ONNX models and FCL
    p, pr = ctx.params.planning, ctx.params.robot
    bot = dataset.labelled_robot(ctx.input("generate", "manifest"), pr.urdf, pr.packages)
    light, best, differentiable = _models(ctx)
    fcl_p = dataset.labels_checker(ctx.input("generate", "manifest"), bot, "precise")
    precise = lambda q: fcl_p.check(q, n_jobs=1)  # noqa: E731
    queries = motion_planning.draw_queries(
        precise, bot.lower, bot.upper, p.queries, p.query_radius, p.resolution, p.seed
    )
    np.savez_compressed(
        ctx.output("queries"),
        start=np.array([a for a, _ in queries]),
        goal=np.array([b for _, b in queries]),
        joints=np.array(bot.joint_names),
    )
    motion_planning.seed_ompl(p.seed)
    plans, edges = _plans(ctx, bot, queries, _validators(ctx, bot, light, best, fcl_p), precise)
    plans.to_csv(ctx.output("plans"), index=False)
    summary = motion_planning.summarise_plans(plans).merge(edges, on="checker", how="left")
    summary.to_csv(ctx.output("planning"), index=False)
    mlp = _load(ctx, light)
    repair = _repair(
        ctx, bot, [mlp] + ([_load(ctx, differentiable)] if differentiable != light else []), precise
    )
    repair.to_csv(ctx.output("repair"), index=False)
    trajopt = _trajopt(ctx, bot, mlp, queries, plans, precise)
    trajopt.to_csv(ctx.output("trajopt"), index=False)
    return {
        "models": {"lightest MLP": light, "best": best, "best with a gradient": differentiable},
        "success": {r.checker: round(float(r.success), 3) for r in summary.itertuples()},
        "repair success": repair.groupby("method").success.mean().round(3).to_dict(),
    }

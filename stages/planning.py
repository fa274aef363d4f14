"""planning (beyond the paper: its "computation efficiency applied in robot motion planning" and
"differentiability enables gradient-based planners"): the checkers inside a real motion planner.

The same queries for every checker (free start and goal by FCL on the precise model, goal near its
start, the straight edge between them colliding), OMPL's RRTConnect and then its path simplification,
each timed apart, with nine validators:
- FCL precise one state at a time (OMPL's default), FCL precise with each edge's states in one batched
  call, FCL simplified one state at a time, and the same precise labels compiled (Pinocchio FK + coal,
  pipeline.labelling.fast_exact) one state at a time;
- learned alone at its safe threshold, edges batched: the lightest exported MLP (fewest weights) and the exported model
  of best validation accuracy;
- the lightest MLP, compiled, in front of coal: verified per state (coal answers every state short of the
  card's high threshold), as a cascade per state (the card's safe and high thresholds, coal in between),
  and learned first on whole edges (the MLP rejects an edge, or coal confirms all its states; single
  states by coal).
Every returned path is re-checked by FCL on the precise model every `recheck_step` rad per joint.

Gradients at work: colliding test configurations repaired by descent on the logit of the lightest MLP
and of the exported model of best validation accuracy that has a gradient (FCL confirming), against
rejection sampling in a growing box; and CHOMP-style optimisation, on the lightest MLP's logit at its
safe threshold, of the straight path of each query, against RRTConnect with FCL's batched edges plus
simplification.

Writes queries.npz, plans.csv (per validator and query, the validator's id columns first), paths.npz (each
returned path), planning.csv (per validator, with the edge statistics of the batched validators; times
in seconds), repair.csv (per configuration, method and model), repair.npz (the colliding configurations
and every method's results) and trajopt.csv (per query, both methods). Rows carry ids, not labels
(pipeline.report.names labels them).
"""

from __future__ import annotations

import json
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from pipeline.deployment import motion_planning, plan_summaries, planner_bench, repairs
from pipeline.deployment.checker import LearnedChecker
from pipeline.labelling import dataset
from pipeline.learning import selection
from pipeline.learning.names import slug
from pipeline.learning.splits import load_splits

if TYPE_CHECKING:  # type-only: keeps the runner and the config out of this module's code key
    from pipeline.engine.runner import Context

NAME = "planning"
PARAMS = ("planning", "robot")
DEPS = ("generate", "train", "export")
PACKAGES = ("numpy", "ompl", "onnxruntime", "torch", "python-fcl", "pin", "coal")
# read back by pipeline.report.planning
OUTPUTS = {
    "plans": "plans.csv",
    "planning": "planning.csv",
    "repair": "repair.csv",
    "trajopt": "trajopt.csv",
    "repaired": "repair.npz",
    "queries": "queries.npz",
    "paths": "paths.npz",
}


def run(ctx: Context) -> dict:
    """Plan the same queries with FCL and with the learned checkers in OMPL, then repair and optimise
    with their gradients; writes the stage's tables and returns its summary for stage.json."""
    import torch

    torch.set_num_threads(1)  # one thread, as the ONNX models and FCL
    p, pr, manifest = ctx.params.planning, ctx.params.robot, ctx.input("generate", "manifest")
    bot = dataset.labelled_robot(manifest, pr.urdf, pr.packages)
    exported = pd.read_csv(ctx.input("export", "exports"))
    exported = exported[exported.skipped.isna()]
    cards = {m: json.loads(ctx.input("export", "card", slug(m)).read_text()) for m in exported.model}
    onnx = {m: ctx.input("export", "checker", slug(m)) for m in exported.model}
    light, best, differentiable = planner_bench.choose_models(
        exported, cards, selection.read(ctx.input("train", "selection"))
    )
    fcl_p = dataset.labels_checker(manifest, bot, "precise")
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
    fcl_s = dataset.labels_checker(manifest, bot, "simplified")
    validators = planner_bench.validators(bot, fcl_p, fcl_s, onnx, light, best, p.first_threshold)
    plans, edges, paths = planner_bench.plan_queries(validators, queries, bot, p, precise)
    np.savez_compressed(ctx.output("paths"), **paths)
    plans.to_csv(ctx.output("plans"), index=False)
    summary = plan_summaries.summarise_plans(plans).merge(edges, on="validator", how="left")
    summary.to_csv(ctx.output("planning"), index=False)
    splits = load_splits(ctx.input("generate", "dataset"))
    q0 = splits.theta["test"][splits.y["test"].astype(bool)][: p.repair.configs].astype(np.float64)
    mlp = LearnedChecker.load(onnx[light])
    models = [mlp] + ([LearnedChecker.load(onnx[differentiable])] if differentiable != light else [])
    repair, repaired = planner_bench.repair(models, precise, q0, bot, p)
    np.savez_compressed(ctx.output("repaired"), colliding=q0, **repaired)
    repair.to_csv(ctx.output("repair"), index=False)
    planner_bench.trajopt(mlp, queries, plans, bot, p, precise).to_csv(ctx.output("trajopt"), index=False)
    return {
        "models": {"lightest_mlp": light, "best": best, "best_with_gradient": differentiable},
        "success": {r.validator: round(float(r.success), 3) for r in summary.itertuples()},
        "repair success": {
            repairs.key(*m): round(float(v), 3)
            for m, v in repair.groupby(["method", "model"]).success.mean().items()
        },
    }

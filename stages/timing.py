"""timing: the paper's Fig. "times" on this machine, one process, one thread, side by side in one run:
per exported model (ONNX Runtime, one thread) the time per configuration at one configuration per call
and in batches; FCL on the precise and the simplified model at one configuration per call (forward
kinematics included, as a planner asks) and amortised over a large batch on one core.

Beyond the paper: the MLPs and networks also through their compiled forward pass, and each of those in
front of the compiled exact checker (Pinocchio + coal, precise): a cascade (free below the card's safe
threshold, collision above its high one, coal in between) and the verified mode (coal confirms every
configuration the model does not call colliding, so no collision is reported free). verified.csv sets the
verified mode of the compiled model of best validation accuracy against coal alone, one configuration per
call, on the test split and on a planner-like workload: configurations along straight joint-space
segments.

Every checker is also scored on the whole test split at its operating point (a learned checker at its
card's safe threshold; the exact and sphere checkers against the labels, FCL on the precise model), so
that timing.csv is the decision table: one row per checker, its accuracy, FN and FP rates, times, whether
it has a gradient and whether it needs training data. The checkers: each exported model at its deployed L,
the checkers retrained at the paper's scale, FCL on both models as the labels' own Python path, the same
meshes and matrix through Pinocchio's FK and coal, an FCL fork (compiled broad and narrow phase,
early exit: pipeline.labelling.fast_exact), and conservative sphere
covers of the precise model (pipeline.deployment.spheres) at each of decision.SPHERES_PER_LINK spheres per link.

Writes verified.csv (per workload: configurations, collision rate, share sent to coal, microseconds per
configuration verified and coal alone, speed-up, false negatives) and timing.csv: checker (a model's
name, fcl, coal or spheres) with at_scale, geometry and spheres_per_link, kind (model /
model at scale / cascade / verified / exact / spheres), engine (onnx / compiled / compiled + coal / python
/ coal / numpy), L, training rows, test accuracy, FN and FP rates at the operating point, the share of
test configurations sent to coal, mean and std microseconds per single call, microseconds per configuration in
batches of `batch`,
the batch speed-up over single calls, how many single calls were timed (each checker gets at most
`max_seconds` per measurement), gradient and training data.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from pipeline.deployment import decision
from pipeline.deployment.card import POOL_SUFFIX
from pipeline.labelling import dataset
from pipeline.learning import selection
from pipeline.learning.names import slug
from pipeline.learning.splits import load_splits

if TYPE_CHECKING:  # type-only: keeps the runner and the config out of this module's code key
    from pipeline.engine.runner import Context

NAME = "timing"
PARAMS = ("timing", "robot", "generate.seed")
DEPS = ("generate", "train", "export")
PACKAGES = (
    "numpy",
    "onnxruntime",
    "numba",
    "python-fcl",
    "pin",
    "coal",
    "scikit-learn",
    "xgboost-cpu",
    "torch",
)
OUTPUTS = {"timing": "timing.csv", "verified": "verified.csv"}


def run(ctx: Context) -> dict:
    """Time and score every checker (exported models, FCL's two paths on both models, sphere covers) into
    timing.csv, one process and one thread; returns the stage summary (with the machine) for stage.json."""
    p, pr, manifest = ctx.params.timing, ctx.params.robot, ctx.input("generate", "manifest")
    splits = load_splits(ctx.input("generate", "dataset"))
    q_test, y_test = splits.theta["test"].astype(np.float64), splits.y["test"].astype(bool)
    q = q_test[: p.n_configs]
    bot = dataset.labelled_robot(manifest, pr.urdf, pr.packages)
    listed = pd.read_csv(ctx.input("export", "exports"))
    exported = listed.model[listed.skipped.isna()]
    stems = [slug(m) for m in exported]
    pool = ctx.input("export", "pool")
    if pool.exists():
        stems += [slug(m) + POOL_SUFFIX for m in pd.read_csv(pool).model.unique()]
    exact, checkers = decision.exact_rows(manifest, bot, q, q_test, y_test, p.n_fcl)
    fcl, coal = checkers["precise"]
    paths = [ctx.input("export", "checker", s) for s in stems]
    rows = decision.timed(decision.model_rows(paths, q, q_test, y_test, coal) + exact, p)
    verify = None  # verified mode: the compiled model of best validation accuracy (else the best of all)
    if not exported.empty:
        fast = [m for m in exported if ctx.input("export", "program", slug(m)).is_file()]
        best = selection.best_by_validation(selection.read(ctx.input("train", "selection")), fast or exported)
        verify = ctx.input("export", "checker", slug(best))
    q_segments = decision.segments(bot.lower, bot.upper, p.n_fcl, p.segment_step, ctx.params.generate.seed)
    decision.verified(verify, q[: p.n_fcl], q_segments, coal).to_csv(ctx.output("verified"), index=False)
    # the sphere covers last, timed among themselves: after building them, FCL's Python path measured
    # 1.5-1.8x slower in the same process (their large temporaries), which would bias the rows above
    free = splits.theta["validation"][~splits.y["validation"].astype(bool)][: decision.SPHERE_FREE_ROWS]
    covers = decision.sphere_rows(bot, fcl, q, q_test, y_test, free.astype(np.float64))
    rows += decision.timed(covers, p)
    table = decision.timing_table(rows)
    table.to_csv(ctx.output("timing"), index=False)
    models = table[(table.kind == "model") & (table.engine == "onnx")]
    fastest = models.sort_values("single_us_mean").iloc[0] if len(models) else None
    precise = table[(table.checker == "fcl") & (table.geometry == "precise")].iloc[0]
    return {
        "fastest_model": None if fastest is None else fastest.checker,
        "fcl_precise_single_us": round(float(precise.single_us_mean), 1),
        "machine": decision.machine((*PACKAGES, "ompl", "onnx", "skl2onnx", "onnxmltools")),
    }

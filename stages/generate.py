"""generate: uniform joint samples labelled by FCL on the precise model, balanced 1:1, split 70:20:10.

Writes dataset.parquet (joint columns by name, collision, collision_simplified, split) and manifest.json.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from pipeline.engine.atomic import write_json
from pipeline.engine.versions import package_versions
from pipeline.labelling import urdf_files

if TYPE_CHECKING:  # type-only: keeps the runner and the config out of this module's code key
    from pipeline.engine.config import Params
    from pipeline.engine.runner import Context

NAME = "generate"
PARAMS = ("robot", "generate")
DEPS: tuple[str, ...] = ()
# distributions whose versions its results depend on
PACKAGES = (
    "numpy",
    "scipy",
    "python-fcl",
    "trimesh",
    "yourdfpy",
    "airo-models",
)
# what it writes; consumers ask ctx.input("generate", name)
OUTPUTS = {
    "dataset": "dataset.parquet",
    "manifest": "manifest.json",
}


def fingerprint(params: Params) -> dict[str, str]:
    """The bytes the labels depend on besides code and params: the URDF and every mesh it loads."""
    return urdf_files.source_hashes(params.robot.urdf, params.robot.packages)


def run(ctx: Context) -> dict:
    """Label balanced uniform samples by FCL into dataset.parquet and manifest.json (idle joints left
    out unless robot.joints names them); returns the stage summary for stage.json."""
    from pipeline.engine import parallel
    from pipeline.labelling import collision, dataset, idle_joints, robot

    p, g = ctx.params.robot, ctx.params.generate
    acm = dict(n_samples=p.acm_samples, always_fraction=p.acm_always_fraction, seed=p.acm_seed)
    bot, idle = idle_joints.active_robot(p.urdf, p.joints, p.ranges, p.packages, acm, p.idle_samples)
    checkers = {
        geometry: collision.SelfCollisionChecker(bot, geometry, **acm) for geometry in robot.GEOMETRIES
    }

    sizes = dataset.SplitSizes.from_fractions(g.n_train, g.split.train, g.split.test, g.split.validation)
    with parallel.backend(
        ctx.params.execution, ctx.n_jobs
    ) as n_jobs:  # labelling fans out like every other stage
        labelled = dataset.label_until_balanced(
            [checkers[g] for g in robot.GEOMETRIES],
            sizes.per_class,
            g.seed,
            g.chunk_size,
            ctx.work,
            n_jobs,
            g.max_draws,
        )
    df = dataset.balance_and_split(labelled, sizes, bot.joint_names, g.seed)
    df.to_parquet(ctx.output("dataset"), index=False)
    manifest = dataset.manifest(bot, checkers, labelled, df, idle, package_versions(PACKAGES), ctx.n_jobs)
    write_json(ctx.output("manifest"), manifest)
    return {
        "rows": len(df),
        "chunks_resumed": labelled.chunks_reused,
        "raw_collision_rate": manifest["raw_collision_rate"],
        "simplified_accuracy": manifest["simplified_vs_precise"]["dataset"]["accuracy"],
    }

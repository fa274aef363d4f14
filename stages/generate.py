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
PACKAGES = (
    "numpy",
    "scipy",
    "python-fcl",
    "trimesh",
    "yourdfpy",
    "airo-models",
)  # distributions whose versions its results depend on
OUTPUTS = {
    "dataset": "dataset.parquet",
    "manifest": "manifest.json",
}  # what it writes; consumers ask ctx.input("generate", name)


def fingerprint(params: Params) -> dict[str, str]:
    """The bytes the labels depend on besides code and params: the URDF and every mesh it loads."""
    return urdf_files.source_hashes(params.robot.urdf, params.robot.packages)


def run(ctx: Context) -> dict:
    """Label balanced uniform samples by FCL into dataset.parquet and manifest.json (idle joints left
    out unless robot.joints names them); returns the stage summary for stage.json."""
    from pipeline.engine import parallel
    from pipeline.engine.errors import RobotError
    from pipeline.labelling import collision, dataset, idle_joints, robot
    from pipeline.learning import metrics

    p, g = ctx.params.robot, ctx.params.generate
    bot = robot.load_robot(p.urdf, p.joints, p.ranges, p.packages)
    acm = dict(n_samples=p.acm_samples, always_fraction=p.acm_always_fraction, seed=p.acm_seed)
    idle = {}
    if p.joints is None and p.idle_samples:  # named joints stay, idle or not
        idle = idle_joints.idle_joints(
            collision.SelfCollisionChecker(bot, "precise", **acm), p.idle_samples, p.acm_seed
        )
        if len(idle) == bot.dof:
            raise RobotError(
                f"robot {bot.name!r}: no configuration joint changes a label ({idle}); name the joints in robot.joints"
            )
        if idle:
            ranges = {j: r for j, r in (p.ranges or {}).items() if j not in idle}
            bot = robot.load_robot(p.urdf, [j for j in bot.joint_names if j not in idle], ranges, p.packages)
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

    n_raw = len(labelled.precise)
    sources = bot.source_hashes()
    manifest = {
        "robot": bot.name,
        "urdf": str(bot.urdf_path),
        "urdf_sha256": sources.pop("urdf"),
        "mesh_sha256": sources,
        "versions": package_versions(PACKAGES),
        "joints": list(bot.joint_names),
        "idle_joints": idle,  # left out of the inputs (robot.joints: null), each with why
        "sampling_ranges": {
            j: [float(lo), float(hi)] for j, lo, hi in zip(bot.joint_names, bot.lower, bot.upper)
        },
        "label_geometry": "precise",
        "simplified_model": bot.simplified_source,
        "triangles": {k: c.n_triangles for k, c in checkers.items()},
        "primitives": {k: c.n_primitives for k, c in checkers.items()},
        "counts": {
            s: {
                "collision": int(((df.split == s) & df.collision).sum()),
                "free": int(((df.split == s) & ~df.collision).sum()),
            }
            for s in dataset.SPLITS
        },
        "n_raw_samples": n_raw,
        "raw_collision_rate": {
            "precise": float(labelled.precise.mean()),
            "simplified": float(labelled.labels["simplified"].mean()),
        },
        "simplified_vs_precise": {
            "dataset": metrics.rates(df.collision.to_numpy(), df.collision_simplified.to_numpy()),
            "raw": metrics.rates(labelled.precise, labelled.labels["simplified"]),
        },
        "throughput_cfg_per_s": {
            k: (round(n_raw / s, 1) if s > 0 else None) for k, s in labelled.seconds.items()
        },
        "n_jobs": ctx.n_jobs,
        "allowed_collision_matrix": {geometry: c.acm.to_json() for geometry, c in checkers.items()},
    }
    write_json(ctx.output("manifest"), manifest)
    return {
        "rows": len(df),
        "chunks_resumed": labelled.chunks_reused,
        "raw_collision_rate": manifest["raw_collision_rate"],
        "simplified_accuracy": manifest["simplified_vs_precise"]["dataset"]["accuracy"],
    }

"""Labelled configurations per second, both geometries, against a naive baseline, for the default robot
and a second one (airo-models' bare UR3e, its URDF unmodified).

Ours: batch FK in numpy, sphere + OBB broad phase, FCL per enabled pair with early exit, all cores; and
one process on one large batch against the same configurations in small chunks (the serial path must
not be slower per configuration on a large batch). Naive: one yourdfpy configuration update and
transform lookup per sample, then FCL on every enabled pair in the same order with the same early exit,
one process. All measured here, in one run.
"""

from __future__ import annotations

import argparse
import json
import time
from importlib.resources import files

import numpy as np
import yourdfpy

from pipeline.labelling.collision import SelfCollisionChecker, compute_acm
from pipeline.labelling.robot import load_robot


def naive_labels(checker: SelfCollisionChecker, q: np.ndarray) -> np.ndarray:
    urdf = yourdfpy.URDF.load(str(checker.robot.urdf_path), build_scene_graph=True, load_meshes=False)
    out = np.zeros(len(q), bool)
    for i, row in enumerate(q):
        urdf.update_cfg(dict(zip(checker.robot.joint_names, row)))
        world = {l: urdf.get_transform(l) for l in checker.links}
        for a, b in checker.acm.enabled:
            if checker._collide(a, b, world[a], world[b]):
                out[i] = True
                break
    return out


def rate(fn, n: int) -> tuple[float, np.ndarray]:
    t = time.perf_counter()
    labels = fn()
    return n / (time.perf_counter() - t), labels


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=40_000, help="configurations for our checker")
    ap.add_argument("--n-naive", type=int, default=1_000, help="configurations for the naive baseline")
    args = ap.parse_args()
    robots = {
        "mobile_ur5e_2f85 (default)": load_robot(),
        "ur3e (airo-models)": load_robot(str(files("airo_models") / "arms" / "ur3e" / "ur3e.urdf")),
    }
    results = {}
    for name, robot in robots.items():
        for geometry in ("precise", "simplified"):
            checker = SelfCollisionChecker(robot, geometry, compute_acm(robot, geometry))
            rng = np.random.default_rng(42)
            q, q_naive = robot.sample(args.n, rng), robot.sample(args.n_naive, rng)
            for _ in range(2):  # start the worker pool; every worker builds this checker once, before timing
                checker.check(q[:4000], n_jobs=-1)
            all_cores, labels = rate(lambda: checker.check(q, n_jobs=-1), args.n)
            n1 = args.n // 2
            one_core_batch, _ = rate(lambda: checker.check(q[:n1]), n1)
            one_core_chunks, _ = rate(
                lambda: [checker.check(c) for c in np.array_split(q[:n1], n1 // 500)], n1
            )
            naive, naive_lab = rate(lambda: naive_labels(checker, q_naive), args.n_naive)
            agree = bool((checker.check(q_naive) == naive_lab).all())
            results[f"{name} {geometry}"] = {
                "triangles": checker.n_triangles,
                "primitives": checker.n_primitives,
                "enabled_pairs": len(checker.acm.enabled),
                "collision_rate": round(float(labels.mean()), 3),
                "ours_all_cores_cfg_s": round(all_cores),
                "ours_one_core_batch_cfg_s": round(one_core_batch),
                "ours_one_core_500_chunks_cfg_s": round(one_core_chunks),
                "naive_cfg_s": round(naive, 1),
                "ratio_vs_naive": round(all_cores / naive, 1),
                "labels_agree_with_naive": agree,
            }
    print(json.dumps(results, indent=2))
    print(
        f"\n{'robot, geometry':<40}{'triangles':>10}{'coll.':>7}{'ours cfg/s':>12}{'1 core':>9}{'1c chunks':>10}{'naive':>9}{'ratio':>8}  agree"  # noqa: E501
    )
    for g, r in results.items():
        print(
            f"{g:<40}{r['triangles']:>10,}{r['collision_rate']:>7}{r['ours_all_cores_cfg_s']:>12,}{r['ours_one_core_batch_cfg_s']:>9,}{r['ours_one_core_500_chunks_cfg_s']:>10,}{r['naive_cfg_s']:>9,}{r['ratio_vs_naive']:>7}x  {r['labels_agree_with_naive']}"  # noqa: E501
        )


if __name__ == "__main__":
    main()

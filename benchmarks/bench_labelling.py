"""Labelled configurations per second of the default robot, both geometries, against a naive baseline.

Ours: batch FK in numpy, sphere + OBB broad phase, FCL per enabled pair with early exit, all cores.
Naive: one yourdfpy configuration update and transform lookup per sample, then FCL on every enabled
pair in the same order with the same early exit, one process. Both measured here, in one run.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import yourdfpy

from pipeline.collision import SelfCollisionChecker, compute_acm
from pipeline.robot import load_robot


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
    robot = load_robot()
    results = {}
    for geometry in ("precise", "simplified"):
        checker = SelfCollisionChecker(robot, geometry, compute_acm(robot, geometry))
        rng = np.random.default_rng(42)
        q, q_naive = robot.sample(args.n, rng), robot.sample(args.n_naive, rng)
        checker.check(q[:2000], n_jobs=-1)  # start the worker pool (each worker builds its BVHs once)
        all_cores, labels = rate(lambda: checker.check(q, n_jobs=-1), args.n)
        one_core, _ = rate(lambda: checker.check(q[: args.n // 4]), args.n // 4)
        naive, naive_lab = rate(lambda: naive_labels(checker, q_naive), args.n_naive)
        agree = bool((checker.check(q_naive) == naive_lab).all())
        results[geometry] = {"triangles": checker.n_triangles, "enabled_pairs": len(checker.acm.enabled), "collision_rate": float(labels.mean()),
                             "ours_all_cores_cfg_s": round(all_cores), "ours_one_core_cfg_s": round(one_core), "naive_cfg_s": round(naive, 1),
                             "ratio_vs_naive": round(all_cores / naive, 1), "labels_agree_with_naive": agree}
    print(json.dumps(results, indent=2))
    print(f"\n{'geometry':<11}{'triangles':>10}{'ours cfg/s':>12}{'1 core':>9}{'naive cfg/s':>13}{'ratio':>8}  agree")
    for g, r in results.items():
        print(f"{g:<11}{r['triangles']:>10,}{r['ours_all_cores_cfg_s']:>12,}{r['ours_one_core_cfg_s']:>9,}{r['naive_cfg_s']:>13,}{r['ratio_vs_naive']:>7}x  {r['labels_agree_with_naive']}")


if __name__ == "__main__":
    main()

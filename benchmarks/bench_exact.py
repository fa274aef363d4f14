"""The exact checker at its best: SelfCollisionChecker (numpy FK, numpy sphere + OBB broad phase, one
Python fcl.collide per candidate pair) against pipeline.labelling.fast_exact.FastChecker (Pinocchio FK, coal's
broad and narrow phase, one C++ call per configuration) on the default robot's two models, each with
the ACM the pipeline builds (compute_acm's defaults are the default profile's robot.acm_* values).

Per checker: microseconds per single-configuration call (median and mean over --single calls, one
configuration each, as a planner asks) and per configuration in batches of --batch, one process; wall
time as the timing stage measures it, and the thread's CPU time, which a loaded machine inflates less
(preemption is not counted). The two checkers take turns, 50 single calls or one batch at a time, so the
load falls on both alike; the ratios come from this one run. Both label every timed configuration, and
must agree.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
from tabulate import tabulate

from pipeline.labelling.collision import SelfCollisionChecker, compute_acm
from pipeline.labelling.fast_exact import FastChecker
from pipeline.labelling.robot import GEOMETRIES, load_robot

BLOCK = 50  # single calls per turn: long enough that each checker runs from its own warm caches


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--single", type=int, default=500, help="single-configuration calls per checker")
    ap.add_argument("--batch", type=int, default=100, help="configurations per batched call")
    ap.add_argument("--batches", type=int, default=20, help="batched calls per checker")
    args = ap.parse_args()
    robot = load_robot()
    rows = []
    for geometry in GEOMETRIES:
        acm = compute_acm(robot, geometry)
        ref = SelfCollisionChecker(robot, geometry, acm)
        fast = FastChecker(robot, geometry, acm)
        checkers = {"SelfCollisionChecker": lambda x: ref.check(x, n_jobs=1), "FastChecker": fast.check}
        rng = np.random.default_rng(42)
        q1, qb = robot.sample(args.single, rng), robot.sample(args.batch * args.batches, rng)
        for fn in checkers.values():  # warm-up
            fn(q1[:1])
            fn(qb[: args.batch])
        single = {name: [] for name in checkers}  # (wall, CPU) seconds per call
        labels = {name: [] for name in checkers}
        for start in range(0, len(q1), BLOCK):
            for name, fn in checkers.items():
                for i in range(start, min(start + BLOCK, len(q1))):
                    t, c = time.perf_counter(), time.thread_time()
                    labels[name].append(fn(q1[i : i + 1])[0])
                    single[name].append((time.perf_counter() - t, time.thread_time() - c))
        batched = {name: np.zeros(2) for name in checkers}
        for i in range(0, len(qb), args.batch):
            for name, fn in checkers.items():
                t, c = time.perf_counter(), time.thread_time()
                labels[name].extend(fn(qb[i : i + args.batch]))
                batched[name] += (time.perf_counter() - t, time.thread_time() - c)
        truth = np.array(labels["SelfCollisionChecker"])
        agree = int((np.array(labels["FastChecker"]) == truth).sum())
        for name in checkers:
            wall, cpu = 1e6 * np.array(single[name]).T
            rows.append(
                {
                    "geometry": geometry,
                    "checker": name,
                    "single median [us]": np.median(wall),
                    "single mean [us]": wall.mean(),
                    "single mean, CPU [us]": cpu.mean(),
                    f"batch of {args.batch} [µs/config]": 1e6 * batched[name][0] / len(qb),
                    "batch, CPU [µs/config]": 1e6 * batched[name][1] / len(qb),
                }
            )
        old, new = rows[-2], rows[-1]
        new["speed-up (same columns)"] = " / ".join(f"{old[k] / new[k]:.1f}" for k in list(old)[2:])
        print(
            f"{geometry}: {len(truth)} configurations labelled by both, {agree} agree, collision rate "
            f"{truth.mean():.3f}; FastChecker tests {fast.n_pairs} object pairs ({fast.n_rigid_free} free "
            f"rigid ones dropped)"
        )
    print(f"load average over the last minute: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print(tabulate(rows, headers="keys", floatfmt=".1f", tablefmt="github", missingval=""))


if __name__ == "__main__":
    main()

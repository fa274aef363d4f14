"""What the exact checker's correctness costs: FastChecker's broad phase (coal's naive manager, whose only
state is each object's box, recomputed every call) against coal's incremental DynamicAABBTreeArray manager
(fast, but it misses collisions after many calls on Baxter and TIAGo) and against no broad phase at all
(Pinocchio's computeCollisions over every enabled pair), on the default robot's two models and, where
example-robot-data is installed, on Baxter (15 joints, two arms) and TIAGo (47 joints).

Per robot and model: microseconds per single-configuration call (mean over --calls calls, the three
taking turns BLOCK calls at a time, so that load falls on all alike; ratios from this one run) and how
many of those answers differ from no broad phase's (the incremental manager's are wrong ones).
"""

from __future__ import annotations

import argparse
import os
import sysconfig
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
from tabulate import tabulate

from pipeline.labelling.collision import compute_acm
from pipeline.labelling.fast_exact import GJK_TOLERANCE, FastChecker
from pipeline.labelling.robot import load_robot

BLOCK = 200
ERD = Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix" / "share" / "example-robot-data"
ROBOTS = {
    "default robot": None,
    "Baxter": "robots/baxter_description/urdf/baxter.urdf",
    "TIAGo": "robots/tiago_description/robots/tiago.urdf",
}


def callers(fast: FastChecker) -> dict:
    """One single-configuration call per way of checking, each on its own GeometryData."""

    def data():
        d = pin.GeometryData(fast.geometry_model)
        for r in d.collisionRequests:
            r.gjk_tolerance = GJK_TOLERANCE
        return d

    model, gm = fast.model, fast.geometry_model
    incremental = pin.BroadPhaseManager_DynamicAABBTreeArrayCollisionManager(model, gm, data())
    plain = data()
    return {
        "naive broad phase (FastChecker)": lambda x: fast.check(x[None])[0],
        "DynamicAABBTreeArray broad phase": lambda x: pin.computeCollisions(
            model, fast.data, incremental, x, True
        ),
        "no broad phase": lambda x: pin.computeCollisions(model, fast.data, gm, plain, x, True),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--calls", type=int, default=4000, help="single calls per way and model")
    args = ap.parse_args()
    rows = []
    for name, urdf in ROBOTS.items():
        if urdf is not None and not ERD.is_dir():
            print(f"{name}: skipped (example-robot-data is not installed)")
            continue
        robot = load_robot(urdf and ERD / urdf, packages={"example-robot-data": str(ERD)})
        for geometry in ("precise", "simplified"):
            fast = FastChecker(robot, geometry, compute_acm(robot, geometry, n_samples=300))
            q = robot.sample(args.calls, np.random.default_rng(0))
            qp = q if fast._columns is None else q[:, fast._columns]  # Pinocchio's own calls take its order
            ways = callers(fast)
            seconds = {w: 0.0 for w in ways}
            answers = {w: [] for w in ways}
            for start in range(0, len(q), BLOCK):
                for w, fn in ways.items():
                    block = (q if w.endswith("(FastChecker)") else qp)[start : start + BLOCK]
                    t = time.perf_counter()
                    answers[w] += [bool(fn(x)) for x in block]
                    seconds[w] += time.perf_counter() - t
            truth = np.array(answers["no broad phase"])
            for w in ways:
                rows.append(
                    {
                        "robot": name,
                        "model": geometry,
                        "check": w,
                        "single call [µs]": 1e6 * seconds[w] / len(q),
                        "vs no broad phase": seconds["no broad phase"] / seconds[w],
                        f"answers differing (of {len(q)})": int((np.array(answers[w]) != truth).sum()),
                        "collision rate": float(np.mean(answers[w])),
                    }
                )
    print(f"load average over the last minute: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print(tabulate(rows, headers="keys", floatfmt=".2f", tablefmt="github"))


if __name__ == "__main__":
    main()

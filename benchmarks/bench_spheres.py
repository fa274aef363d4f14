"""Conservative sphere models (pipeline.deployment.spheres) against precise FCL on the default robot, one process.

Per sphere count: false-positive rate and false-negative count against FCL on uniform configurations,
the time of one configuration per call (median over calls) and per configuration in batches, and the
same timings for FCL's precise checker, all measured here, in one run. Also the link pairs whose
spheres overlap most often where FCL finds the configuration free: what keeps the FP rate up.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from pipeline.deployment.spheres import SphereChecker
from pipeline.labelling.collision import SelfCollisionChecker
from pipeline.labelling.metrics import rates
from pipeline.labelling.robot import load_robot


def timings(check, q: np.ndarray, n_single: int, batch: int) -> tuple[float, float]:
    """Median microseconds of one configuration per call, and microseconds per configuration in batches."""
    check(q[:batch])  # warm caches before timing
    single = []
    for row in q[:n_single]:
        t = time.perf_counter()
        check(row[None])
        single.append(time.perf_counter() - t)
    t = time.perf_counter()
    for i in range(0, len(q), batch):
        check(q[i : i + batch])
    return 1e6 * float(np.median(single)), 1e6 * (time.perf_counter() - t) / len(q)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--counts", type=int, nargs="+", default=[4, 8, 16], help="spheres per link")
    ap.add_argument("--n", type=int, default=5000, help="uniform configurations for the rates")
    ap.add_argument("--n-single", type=int, default=500, help="one-configuration calls timed")
    ap.add_argument("--batch", type=int, default=100, help="configurations per batched call")
    ap.add_argument(
        "--acm-samples", type=int, default=2000, help="samples of the ACM (params.yaml's default)"
    )
    args = ap.parse_args()
    robot = load_robot()
    precise = SelfCollisionChecker(robot, "precise", n_samples=args.acm_samples)
    q = robot.sample(args.n, np.random.default_rng(42))
    truth = precise.check(q)
    results = {
        "fcl precise": {
            "enabled_pairs": len(precise.acm.enabled),
            "collision_rate": round(float(truth.mean()), 3),
            **dict(zip(("single_us", "batched_us"), timings(precise.check, q, args.n_single, args.batch))),
        }
    }
    # the forward kinematics both checkers start with, alone
    fk = dict(
        zip(
            ("single_us", "batched_us"),
            timings(lambda x: robot.fk(x, precise.links), q, args.n_single, args.batch),
        )
    )
    for k in args.counts:
        t = time.perf_counter()
        spheres = SphereChecker(robot, precise.acm, k, exact=precise)
        fit_s = time.perf_counter() - t
        pred = spheres.check(q)
        r = rates(truth, pred)
        overlap = spheres.pair_overlaps(q[~truth], spheres.pairs).mean(axis=0)
        per_pair = {f"{a} / {b}": round(float(f), 3) for (a, b), f in zip(spheres.pairs, overlap)}
        results[f"spheres k={k}"] = {
            "spheres": spheres.n_spheres,
            "tested_pairs": len(spheres.pairs),
            "left_out_rigid_pairs": len(spheres.left_out),
            "sphere_pairs": spheres.n_sphere_pairs,
            "fit_s": round(fit_s, 1),
            "fp_rate": round(r["false_positive_rate"], 4),
            "fn_count": int((truth & ~pred).sum()),
            **dict(zip(("single_us", "batched_us"), timings(spheres.check, q, args.n_single, args.batch))),
            "overlap_on_free": dict(sorted(per_pair.items(), key=lambda kv: -kv[1])[:5]),
        }
    results["robot.fk alone"] = fk
    print(json.dumps(results, indent=2))
    print(f"\n{args.n} uniform configurations, FCL collision rate {truth.mean():.3f}")
    print(f"{'checker':<16}{'spheres':>8}{'FP rate':>9}{'FN':>5}{'single µs':>11}{'batched µs/cfg':>16}")
    for name, r in results.items():
        fp, fn = (f"{r['fp_rate']:.4f}", r["fn_count"]) if "fp_rate" in r else ("-", "-")
        print(
            f"{name:<16}{r.get('spheres', '-'):>8}{fp:>9}{fn:>5}{r['single_us']:>11.0f}{r['batched_us']:>16.1f}"
        )


if __name__ == "__main__":
    main()

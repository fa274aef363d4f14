"""timing: the paper's Fig. "times" on this machine, one process, one thread, side by side in one run:
per exported model (ONNX Runtime, one thread) the time per configuration at one configuration per call
and in batches; FCL on the precise and the simplified model at one configuration per call (forward
kinematics included, as a planner asks) and amortised over a large batch on one core.

Beyond the paper, the verified mode (pipeline.deployment.checker: FCL confirms every configuration the model calls
free, so no collision is reported free) against FCL alone, one configuration per call, on the test split
and on a planner-like workload: configurations along straight joint-space segments.

Every checker is also scored on the whole test split at its operating point (a learned checker at its
card's safe threshold; the exact and sphere checkers against the labels, FCL on the precise model), so
that timing.csv is the decision table: one row per checker, its accuracy, FN and FP rates, times, whether
it has a gradient and whether it needs training data. The checkers: each exported model at its deployed L,
the checkers retrained at the paper's scale, FCL on both models as the labels' own Python path, the same
meshes and matrix through Pinocchio's FK and coal, an FCL fork (compiled broad and narrow phase,
early exit: pipeline.labelling.fast_exact), and conservative sphere
covers of the precise model (pipeline.deployment.spheres) at each of SPHERES_PER_LINK spheres per link.

Writes verified.csv (per workload: configurations, collision rate, share sent to FCL, microseconds per
configuration verified and FCL alone, speed-up, false negatives) and timing.csv: checker, kind (model /
model at scale / exact / spheres), L, training rows, test accuracy, FN and FP rates at the operating
point, mean and std microseconds per single call, microseconds per configuration in batches of `batch`,
the batch speed-up over single calls, how many single calls were timed (each checker gets at most
`max_seconds` per measurement), gradient and training data.
"""

from __future__ import annotations

import json
import os
import time
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd
from tqdm.auto import tqdm

from pipeline.deployment import spheres
from pipeline.deployment.checker import POOL_SUFFIX, LearnedChecker
from pipeline.engine.versions import package_versions
from pipeline.labelling import dataset, fast_exact, robot
from pipeline.learning import selection, train
from pipeline.learning.metrics import rates

if TYPE_CHECKING:  # type-only: keeps the runner and the config out of this module's code key
    from pipeline.engine.runner import Context

NAME = "timing"
PARAMS = ("timing", "robot", "generate.seed")
DEPS = ("generate", "train", "export")
PACKAGES = ("numpy", "onnxruntime", "python-fcl", "pin", "coal", "scikit-learn", "xgboost-cpu", "torch")
OUTPUTS = {"timing": "timing.csv", "verified": "verified.csv"}
# spheres per link of the sphere covers timed (cuRobo and VAMP fit a handful to tens per link); a module
# constant rather than a params key for now: a new key changes pipeline/engine/config.py, every stage's code
SPHERES_PER_LINK = (4, 8, 16)


def machine() -> dict:
    """The CPU, the threads the timings use and the versions of every library timed (OMPL: planning's)."""
    import platform

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    versions = package_versions((*PACKAGES, "ompl", "onnx", "skl2onnx", "onnxmltools"))
    return {"cpu": cpu, "cores": os.cpu_count(), "threads": 1, "versions": versions}


def _single(fn, q: np.ndarray, max_seconds: float) -> np.ndarray:
    """Seconds per call of fn on each configuration alone (after one warm-up call), until q or
    `max_seconds` runs out (a slow checker, e.g. KNN over every training row, is timed on fewer)."""
    fn(q[:1])
    out, start = [], time.perf_counter()
    for i in range(len(q)):
        t = time.perf_counter()
        fn(q[i : i + 1])
        out.append(time.perf_counter() - t)
        if t - start > max_seconds and len(out) >= 10:
            break
    return np.array(out)


def _batched(fn, q: np.ndarray, batch: int, max_seconds: float) -> float:
    """Seconds per configuration when fn gets `batch` configurations per call (same time cap)."""
    fn(q[:batch])
    done, start = 0, time.perf_counter()
    for i in range(0, len(q) - batch + 1, batch):
        fn(q[i : i + batch])
        done += batch
        if time.perf_counter() - start > max_seconds:
            break
    return (time.perf_counter() - start) / done


def segments(lower: np.ndarray, upper: np.ndarray, n: int, step: float, seed: int) -> np.ndarray:
    """At least n configurations, every `step` rad (largest joint change) along straight segments between
    uniform random endpoints: what a sampling-based planner asks when it checks an edge."""
    rng = np.random.default_rng(seed)
    out, total = [], 0
    while total < n:
        a, b = rng.uniform(lower, upper), rng.uniform(lower, upper)
        k = max(2, int(np.ceil(np.abs(b - a).max() / step)) + 1)
        out.append(a + np.linspace(0, 1, k)[:, None] * (b - a))
        total += k
    return np.concatenate(out)[:n]


def _verified(path, q_test: np.ndarray, q_segments: np.ndarray, fcl) -> list[dict]:
    """Verified mode against FCL alone, one configuration per call, on both workloads."""
    lc = LearnedChecker.load(path, threshold=0.5, mode="verified")
    rows = []
    for name, q in (("test split", q_test), ("joint-space segments", q_segments)):
        truth = fcl.check(q, n_jobs=1)
        verified = lc.check(q)  # row by row the same answers as the single calls timed below
        t_ver = _single(lc.check, q, float("inf")).mean()
        t_fcl = _single(lambda x: fcl.check(x, n_jobs=1), q, float("inf")).mean()
        rows.append(
            {
                "workload": name,
                "model": lc.card["model"],
                "L": lc.card["L"],
                "configurations": len(q),
                "collision rate": truth.mean(),
                "sent to FCL": float(np.mean(lc.predict_proba(q) < lc.threshold)),
                "verified [us/config]": 1e6 * t_ver,
                "FCL alone [us/config]": 1e6 * t_fcl,
                "speed-up": t_fcl / t_ver,
                "false negatives": int((truth & ~verified).sum()),
                "false positives": int((~truth & verified).sum()),
            }
        )
    return rows


def _speed(fn, q: np.ndarray, p, singles: int | None = None) -> dict:
    """One checker's times: per single call (mean, std, calls timed) on the first `singles` of q (all by
    default) and per configuration in batches."""
    single = _single(fn, q[:singles], p.max_seconds)
    return {
        "single_us_mean": 1e6 * single.mean(),
        "single_us_std": 1e6 * single.std(),
        "single_calls": len(single),
        "batch_us_per_config": 1e6 * _batched(fn, q, p.batch, p.max_seconds),
    }


def _scored(check, q: np.ndarray, truth: np.ndarray) -> dict:
    """Test accuracy and FN / FP rates of a checker's decisions against the precise labels."""
    r = rates(truth, check(q))
    return {"test_accuracy": r["accuracy"], "fnr": r["false_negative_rate"], "fpr": r["false_positive_rate"]}


def _model_rows(ctx: Context, q: np.ndarray, q_test: np.ndarray, y_test: np.ndarray) -> list[dict]:
    """Every exported model (ONNX Runtime, one thread, the bare session timed), the tables' and the pool's,
    scored at its card's safe threshold."""
    import onnxruntime as ort

    p = ctx.params.timing
    options = ort.SessionOptions()
    options.intra_op_num_threads = options.inter_op_num_threads = 1
    listed = pd.read_csv(ctx.input("export", "exports"))
    stems = [train.slug(m) for m in listed.model[listed.skipped.isna()]]
    pool = ctx.input("export", "pool")
    if pool.exists():
        stems += [train.slug(m) + POOL_SUFFIX for m in pd.read_csv(pool).model.unique()]
    rows = []
    for stem in tqdm(stems, desc="timing models", unit="model"):
        path = ctx.input("export", "checker", stem)
        card = json.loads(ctx.input("export", "card", stem).read_text())
        session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
        fn = lambda x, s=session: s.run(None, {"q": x})  # noqa: E731
        at_scale = stem.endswith(POOL_SUFFIX)
        rows.append(
            {
                "checker": card["model"] + (" (pool)" if at_scale else ""),
                "kind": "model at scale" if at_scale else "model",
                "family": card["family"],
                "L": card["L"],
                "training_rows": card["training_rows"],
                **_scored(LearnedChecker.load(path).check, q_test, y_test),
                **_speed(fn, q, p),
                "gradient": card["gradient"],
            }
        )
    return rows


def _exact_rows(ctx: Context, bot, q: np.ndarray, q_test: np.ndarray, y_test: np.ndarray) -> list[dict]:
    """FCL on both models (the labels' Python path, and Pinocchio + coal compiled) and the sphere covers,
    scored against the precise labels; writes verified.csv on the way (it needs the precise FCL)."""
    p, manifest = ctx.params.timing, ctx.input("generate", "manifest")
    rows = []
    for geometry in robot.GEOMETRIES:
        fcl = dataset.labels_checker(manifest, bot, geometry)
        fast = fast_exact.FastChecker(bot, geometry, fcl.acm)
        for name, check in (
            (f"FCL {geometry}", lambda x, c=fcl: c.check(x, n_jobs=1)),
            (f"coal {geometry} (compiled)", fast.check),
        ):
            rows.append(
                {"checker": name, "kind": "exact", "family": "fcl", "L": None, "training_rows": 0}
                | _scored(check, q_test, y_test)
                | _speed(check, q, p, p.n_fcl)
                | {"gradient": False}
            )
        if geometry == "precise":
            _write_verified(ctx, bot, q[: p.n_fcl], fcl)
            for k in SPHERES_PER_LINK:
                cover = spheres.SphereChecker(bot, fcl.acm, k, exact=fcl)
                rows.append(
                    {
                        "checker": f"spheres, {k} per link",
                        "kind": "spheres",
                        "family": "spheres",
                        "L": None,
                        "training_rows": 0,
                    }
                    | _scored(cover.check, q_test, y_test)
                    | _speed(cover.check, q, p)
                    | {"gradient": False}
                )
    return rows


def _write_verified(ctx: Context, bot, q: np.ndarray, fcl) -> None:
    """verified.csv: the exported model of best validation accuracy in verified mode against FCL alone."""
    p = ctx.params.timing
    listed = pd.read_csv(ctx.input("export", "exports"))
    exported = listed.model[listed.skipped.isna()]
    if exported.empty:  # the section says so in words
        pd.DataFrame(columns=["workload", "model"]).to_csv(ctx.output("verified"), index=False)
        return
    chosen = selection.read(ctx.input("train", "selection")).loc[exported].val_operating.idxmax()
    q_segments = segments(bot.lower, bot.upper, p.n_fcl, p.segment_step, ctx.params.generate.seed)
    rows = _verified(ctx.input("export", "checker", train.slug(chosen)), q, q_segments, fcl)
    pd.DataFrame(rows).to_csv(ctx.output("verified"), index=False)


def run(ctx: Context) -> dict:
    """Time and score every checker (exported models, FCL's two paths on both models, sphere covers) into
    timing.csv, one process and one thread; returns the stage summary (with the machine) for stage.json."""
    p = ctx.params.timing
    splits = dataset.load_splits(ctx.input("generate", "dataset"))
    q_test, y_test = splits.theta["test"].astype(np.float64), splits.y["test"].astype(bool)
    q = q_test[: p.n_configs]
    pr = ctx.params.robot
    bot = dataset.labelled_robot(ctx.input("generate", "manifest"), pr.urdf, pr.packages)
    rows = _model_rows(ctx, q, q_test, y_test) + _exact_rows(ctx, bot, q, q_test, y_test)
    table = pd.DataFrame(rows)
    table["batch_speedup"] = table.single_us_mean / table.batch_us_per_config
    table["needs training data"] = table.training_rows > 0
    table.to_csv(ctx.output("timing"), index=False)
    models = table[table.kind == "model"]
    fastest = models.sort_values("single_us_mean").iloc[0] if len(models) else None
    precise = table[table.checker == "FCL precise"].iloc[0]
    return {
        "fastest model": None if fastest is None else fastest.checker,
        "FCL precise single [us]": round(float(precise.single_us_mean), 1),
        "machine": machine(),
    }

"""timing: the paper's Fig. "times" on this machine, one process, one thread, side by side in one run:
per exported model (ONNX Runtime, one thread) the time per configuration at one configuration per call
and in batches; FCL on the precise and the simplified model at one configuration per call (forward
kinematics included, as a planner asks) and amortised over a large batch on one core.

Beyond the paper, the verified mode (pipeline.checker: FCL confirms every configuration the model calls
free, so no collision is reported free) against FCL alone, one configuration per call, on the test split
and on a planner-like workload: configurations along straight joint-space segments.

Writes verified.csv (per workload: configurations, collision rate, share sent to FCL, microseconds per
configuration verified and FCL alone, speed-up, false negatives) and timing.csv: checker, kind (model / FCL), L, mean and std microseconds per single call, microseconds
per configuration in batches of `batch`, the batch speed-up over single calls, and how many single calls
were timed (each checker gets at most `max_seconds` per measurement).
"""

from __future__ import annotations

import json
import time

import numpy as np
import pandas as pd
from tqdm.auto import tqdm

from pipeline import dataset, robot, selection, train
from pipeline.checker import LearnedChecker
from pipeline.runner import Context

NAME = "timing"
PARAMS = ("timing", "robot", "generate.seed")
DEPS = ("generate", "train", "export")
PACKAGES = ("numpy", "onnxruntime", "python-fcl")
OUTPUTS = {"timing": "timing.csv", "verified": "verified.csv"}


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


def run(ctx: Context) -> dict:
    """Time every exported model (ONNX Runtime, one thread) and FCL on both geometries, per call and in
    batches, into timing.csv; returns the stage summary for stage.json."""
    import onnxruntime as ort

    p = ctx.params.timing
    splits = dataset.load_splits(ctx.input("generate", "dataset"))
    q = splits.theta["test"][: p.n_configs].astype(np.float64)
    options = ort.SessionOptions()
    options.intra_op_num_threads = options.inter_op_num_threads = 1
    rows, exported = [], []
    listed = pd.read_csv(ctx.input("export", "exports"))
    paths = [
        ctx.input("export", "checker", train.slug(m)) for m in listed.model[listed.skipped.isna()]
    ]  # the tables' checkers, not the -pool ones
    for path in tqdm(paths, desc="timing models", unit="model"):
        card = json.loads(ctx.input("export", "card", path.stem).read_text())
        exported.append(card["model"])
        session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
        fn = lambda x, s=session: s.run(None, {"q": x})  # noqa: E731
        single = _single(fn, q, p.max_seconds)
        rows.append(
            {
                "checker": card["model"],
                "kind": "model",
                "family": card["family"],
                "L": card["L"],
                "single_us_mean": 1e6 * single.mean(),
                "single_us_std": 1e6 * single.std(),
                "single_calls": len(single),
                "batch_us_per_config": 1e6 * _batched(fn, q, p.batch, p.max_seconds),
            }
        )
    p_robot = ctx.params.robot
    bot = dataset.labelled_robot(ctx.input("generate", "manifest"), p_robot.urdf, p_robot.packages)
    for geometry in robot.GEOMETRIES:
        fcl = dataset.labels_checker(ctx.input("generate", "manifest"), bot, geometry)
        fn = lambda x, c=fcl: c.check(x, n_jobs=1)  # noqa: E731
        single = _single(fn, q[: p.n_fcl], p.max_seconds)
        t = time.perf_counter()
        fcl.check(q, n_jobs=1)
        rows.append(
            {
                "checker": f"FCL {geometry}",
                "kind": "FCL",
                "family": "fcl",
                "L": None,
                "single_us_mean": 1e6 * single.mean(),
                "single_us_std": 1e6 * single.std(),
                "single_calls": len(single),
                "batch_us_per_config": 1e6 * (time.perf_counter() - t) / len(q),
            }
        )
        if geometry == "precise":
            best = ctx.input(
                "export",
                "checker",
                train.slug(
                    selection.read(ctx.input("train", "selection")).loc[exported].val_operating.idxmax()
                ),
            )
            q_segments = segments(bot.lower, bot.upper, p.n_fcl, p.segment_step, ctx.params.generate.seed)
            pd.DataFrame(_verified(best, q[: p.n_fcl], q_segments, fcl)).to_csv(
                ctx.output("verified"), index=False
            )
    table = pd.DataFrame(rows)
    table["batch_speedup"] = table.single_us_mean / table.batch_us_per_config
    table.to_csv(ctx.output("timing"), index=False)
    fastest = table[table.kind == "model"].sort_values("single_us_mean").iloc[0]
    precise = table[table.checker == "FCL precise"].iloc[0]
    return {
        "fastest model": fastest.checker,
        "fastest single [us]": round(float(fastest.single_us_mean), 1),
        "FCL precise single [us]": round(float(precise.single_us_mean), 1),
        "speed-up": round(float(precise.single_us_mean / fastest.single_us_mean), 1),
    }

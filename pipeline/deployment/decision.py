"""The timing stage's decision table: every checker (exported models through ONNX Runtime and, for the
MLPs and networks, compiled; each of those in a cascade and in verified mode in front of coal; FCL's two
paths on both models; sphere covers) scored on the test split at its operating point and timed one
configuration per call and in batches, one process, one thread; and the verified mode against coal alone."""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd
from tqdm.auto import tqdm

from pipeline.deployment import compiled, spheres
from pipeline.deployment.checker import CARD_SUFFIX, POOL_SUFFIX, LearnedChecker
from pipeline.engine.versions import package_versions
from pipeline.labelling import dataset, fast_exact, robot
from pipeline.learning.metrics import rates

if TYPE_CHECKING:  # type-only: keeps the config out of this module's code key
    from pipeline.engine.config import TimingParams

# spheres per link of the sphere covers timed (cuRobo and VAMP fit a handful to tens per link); a module
# constant rather than a params key for now: a new key changes pipeline/engine/config.py, every stage's code
SPHERES_PER_LINK = (4, 8, 16)
SPHERE_FREE_ROWS = 2000  # free validation configurations the tight pairs are measured on
SPHERES_TARGET_FPR = 0.10  # share of free validation configurations the spheres left to resolve may flag


def machine(packages: tuple[str, ...]) -> dict:
    """The CPU, the threads the timings use and the versions of `packages` (the libraries timed)."""
    import platform

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "threads": 1, "versions": package_versions(packages)}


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


def verified(path: Path | None, q_test: np.ndarray, q_segments: np.ndarray, exact) -> pd.DataFrame:
    """verified.csv: the exported model at `path` (None: none was exported) in verified mode against the
    compiled exact checker `exact` alone (coal, precise), one configuration per call, on the test
    configurations and along joint-space segments."""
    if path is None:  # the section says so in words
        return pd.DataFrame(columns=["workload", "model"])
    lc = LearnedChecker.load(path, mode="verified")
    rows = []
    for name, q in (("test split", q_test), ("joint-space segments", q_segments)):
        truth = exact.check(q)
        answers = lc.check(q)  # row by row the same answers as the single calls timed below
        t_ver = _single(lc.check, q, float("inf")).mean()
        t_exact = _single(exact.check, q, float("inf")).mean()
        rows.append(
            {
                "workload": name,
                "model": lc.card["model"],
                "L": lc.card["L"],
                "engine": lc.engine,
                "configurations": len(q),
                "collision rate": truth.mean(),
                "sent to coal": float(np.mean(lc.asks_exact(lc.predict_proba(q)))),
                "verified [µs/config]": 1e6 * t_ver,
                "coal alone [µs/config]": 1e6 * t_exact,
                "speed-up": t_exact / t_ver,
                "false negatives": int((truth & ~answers).sum()),
                "false positives": int((~truth & answers).sum()),
            }
        )
    return pd.DataFrame(rows)


def _speed(fn, q: np.ndarray, p: TimingParams, singles: int | None = None) -> dict:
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


def model_rows(
    paths: list[Path], q: np.ndarray, q_test: np.ndarray, y_test: np.ndarray, p: TimingParams
) -> list[dict]:
    """Every exported model at `paths` (its card beside it), the tables' and the pool's, through
    LearnedChecker.check as a planner calls it (one thread): through ONNX Runtime and, where it has a
    compiled program, compiled; then that compiled model in a cascade (its card's safe and high
    thresholds) and in verified mode in front of coal. Each scored on the test split at its operating
    point, with the share of test configurations it sends to coal."""
    rows = []
    for path in tqdm(paths, desc="timing models", unit="model"):
        card = json.loads(path.with_name(path.stem + CARD_SUFFIX).read_text())
        at_scale = path.stem.endswith(POOL_SUFFIX)
        compiled_ = path.with_name(path.stem + compiled.SUFFIX).is_file()
        setups = [("model", "onnx")] + (
            [("model", "compiled"), ("cascade", "compiled"), ("verified", "compiled")] if compiled_ else []
        )
        for mode, engine in setups:
            lc = LearnedChecker.load(path, mode=mode, engine=engine)
            kind = ("model at scale" if at_scale else "model") if mode == "model" else mode
            rows.append(
                {
                    "checker": card["model"] + (" (pool)" if at_scale else ""),
                    "kind": kind,
                    "engine": engine if mode == "model" else "compiled + coal",
                    "family": card["family"],
                    "L": card["L"],
                    "training_rows": card["training_rows"],
                    **_scored(lc.check, q_test, y_test),
                    "sent_to_coal": float(np.mean(lc.asks_exact(lc.predict_proba(q_test)))),
                    **_speed(lc.check, q, p),
                    "gradient": card["gradient"],
                }
            )
    return rows


def _sphere_rows(
    bot, fcl, q: np.ndarray, q_test: np.ndarray, y_test: np.ndarray, q_free: np.ndarray, p: TimingParams
) -> list[dict]:
    """The conservative sphere covers of the precise model, SPHERES_PER_LINK spheres per link: alone, and
    with the link pairs they cannot resolve on the validation free configurations `q_free` left to coal
    (spheres.SpheresWithExact, at most SPHERES_TARGET_FPR of them called colliding by the spheres left)."""
    rows = []
    for k in SPHERES_PER_LINK:
        refined = spheres.SpheresWithExact(bot, fcl.acm, k, q_free, SPHERES_TARGET_FPR, exact=fcl)
        for cover, engine in (
            (spheres.SphereChecker(bot, fcl.acm, k, exact=fcl), "numpy"),
            (refined, "numpy + coal"),
        ):
            rows.append(
                {
                    "checker": f"spheres, {k} per link",
                    "kind": "spheres",
                    "engine": engine,
                    "family": "spheres",
                    "L": None,
                    "training_rows": 0,
                    "pairs_to_coal": len(refined.tight) if cover is refined else 0,
                }
                | _scored(cover.check, q_test, y_test)
                | _speed(cover.check, q, p)
                | {"gradient": False}
            )
    return rows


def exact_rows(
    manifest: Path,
    bot,
    q: np.ndarray,
    q_test: np.ndarray,
    y_test: np.ndarray,
    p: TimingParams,
    verify: Path | None,
    seed: int,
    q_free: np.ndarray,
) -> tuple[list[dict], pd.DataFrame]:
    """FCL on both models (the labels' Python path, and Pinocchio + coal compiled) and the sphere covers
    (their tight pairs found on the validation free configurations `q_free`), scored against the precise
    labels; and on the way, against coal on the precise model, the verified
    mode of the model at `verify` (`verified`, on segments drawn with `seed`): (rows, verified.csv)."""
    rows = []
    for geometry in robot.GEOMETRIES:
        fcl = dataset.labels_checker(manifest, bot, geometry)
        fast = fast_exact.FastChecker(bot, geometry, fcl.acm)
        for name, engine, check in (
            (f"FCL {geometry}", "python", lambda x, c=fcl: c.check(x, n_jobs=1)),
            (f"coal {geometry} (compiled)", "coal", fast.check),
        ):
            rows.append(
                {"checker": name, "kind": "exact", "engine": engine, "family": "fcl", "L": None}
                | {"training_rows": 0}
                | _scored(check, q_test, y_test)
                | _speed(check, q, p, p.n_fcl)
                | {"gradient": False}
            )
        if geometry == "precise":
            q_segments = (
                segments(bot.lower, bot.upper, p.n_fcl, p.segment_step, seed) if verify is not None else None
            )
            table = verified(verify, q[: p.n_fcl], q_segments, fast)
            precise = fcl
    # the covers last: after building them, FCL's Python path measured 1.5-1.8x slower in the same
    # process (their large temporaries), which would bias every row timed after them
    return rows + _sphere_rows(bot, precise, q, q_test, y_test, q_free, p), table


def timing_table(rows: list[dict]) -> pd.DataFrame:
    """timing.csv from the model and exact rows: with each checker's batch speed-up over single calls
    and whether it needs training data."""
    table = pd.DataFrame(rows)
    table["batch_speedup"] = table.single_us_mean / table.batch_us_per_config
    table["needs training data"] = table.training_rows > 0
    return table

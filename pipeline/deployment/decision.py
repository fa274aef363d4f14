"""The timing stage's decision table: every checker (exported models through ONNX Runtime and, for the
MLPs and networks, compiled; each of those in a cascade and in verified mode in front of coal; FCL's two
paths on both models; sphere covers) scored on the test split at its operating point and timed one
configuration per call and in batches, one process, one thread; and the verified mode against coal alone.
timing.csv names a row by ids: `checker` (a model's name, "fcl", "coal" or "spheres") with `at_scale`,
`geometry` and `spheres_per_link`; pipeline.report.names makes the labels."""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Callable

import numpy as np
import pandas as pd
from tqdm.auto import tqdm

from pipeline.deployment import compiled, spheres
from pipeline.deployment.card import CARD_SUFFIX, POOL_SUFFIX
from pipeline.deployment.checker import LearnedChecker
from pipeline.engine import kernels
from pipeline.engine.versions import package_versions
from pipeline.labelling import dataset, fast_exact, robot
from pipeline.labelling.metrics import rates

if TYPE_CHECKING:  # type-only: keeps the config out of this module's code key
    from pipeline.engine.config import TimingParams

# spheres per link of the sphere covers timed (cuRobo and VAMP fit a handful to tens per link); a module
# constant rather than a params key for now: a new key changes pipeline/engine/config.py, every stage's code
SPHERES_PER_LINK = (4, 8, 16)
BLOCK = 50  # single calls a checker makes per turn of the interleaved timing
BATCH_BLOCK = 2  # batches a checker makes per turn
SPHERE_FREE_ROWS = 2000  # free validation configurations the tight pairs are measured on
SPHERES_TARGET_FPR = 0.10  # share of free validation configurations the spheres left to resolve may flag


def machine(packages: tuple[str, ...]) -> dict:
    """The CPU (its name and x86-64 level, and the levels numpy's and PyTorch's loops run at under the pins),
    the threads the timings use and the versions of `packages` (the libraries timed)."""
    import platform

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return {
        "cpu": cpu,
        "level": kernels.cpu_level(),
        "dispatch": kernels.dispatched_levels(),
        "cores": os.cpu_count(),
        "threads": 1,
        "versions": package_versions(packages),
    }


@dataclass(frozen=True)
class Timer:
    """How one checker is timed: `fn` on the first `singles` rows of `q` one per call, then on `q` in
    batches."""

    fn: Callable[[np.ndarray], object]
    q: np.ndarray
    singles: int


def speeds(timers: list[Timer], batch: int, max_seconds: float) -> list[dict]:
    """Each checker's times, all measured in turns (BLOCK single calls, then BATCH_BLOCK batches, each
    checker in turn), so that a change of the machine's load falls on every checker alike and their
    ratios hold: per single call the mean, std, the half-width of its 95 % interval and the calls timed,
    and per configuration in batches of `batch`. A checker stops after `max_seconds` of calls (and at
    least 10), so a slow one (KNN over every training row) is timed on fewer."""
    for t in timers:  # warm-up: first calls compile, allocate, build caches
        t.fn(t.q[:1])
        t.fn(t.q[:batch])
    single = [[] for _ in timers]
    while True:
        active = [
            i
            for i, t in enumerate(timers)
            if len(single[i]) < t.singles and not (sum(single[i]) > max_seconds and len(single[i]) >= 10)
        ]
        if not active:
            break
        for i in active:
            t, out = timers[i], single[i]
            for j in range(len(out), min(len(out) + BLOCK, t.singles)):
                start = time.perf_counter()
                t.fn(t.q[j : j + 1])
                out.append(time.perf_counter() - start)
    batches = [[t.q[j : j + batch] for j in range(0, len(t.q) - batch + 1, batch)] for t in timers]
    spent, done = [0.0] * len(timers), [0] * len(timers)
    while True:
        active = [i for i in range(len(timers)) if done[i] < len(batches[i]) and spent[i] <= max_seconds]
        if not active:
            break
        for i in active:
            for x in batches[i][done[i] : done[i] + BATCH_BLOCK]:
                start = time.perf_counter()
                timers[i].fn(x)
                spent[i] += time.perf_counter() - start
                done[i] += 1
    return [
        {
            "single_us_mean": 1e6 * np.mean(s),
            "single_us_std": 1e6 * np.std(s),
            "single_us_ci": 1e6 * 1.96 * np.std(s, ddof=1) / np.sqrt(len(s)),
            "single_calls": len(s),
            "batch_us_per_config": 1e6 * spent[i] / (done[i] * batch),
        }
        for i, s in enumerate(single)
    ]


def timed(rows: list[tuple[dict, Timer]], p: TimingParams) -> list[dict]:
    """The rows with their times, every checker of `rows` measured in turns (`speeds`)."""
    times = speeds([t for _, t in rows], p.batch, p.max_seconds)
    return [row | t for (row, _), t in zip(rows, times)]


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
    lc = LearnedChecker.load(path, mode="verified", exact=exact)
    rows = []
    for name, q in (("test split", q_test), ("joint-space segments", q_segments)):
        truth = exact.check(q)
        answers = lc.check(q)  # row by row the same answers as the single calls timed below
        times = speeds([Timer(lc.check, q, len(q)), Timer(exact.check, q, len(q))], len(q), float("inf"))
        t_ver, t_exact = (1e-6 * t["single_us_mean"] for t in times)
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


def _scored(check, q: np.ndarray, truth: np.ndarray) -> dict:
    """Test accuracy and FN / FP rates of a checker's decisions against the precise labels."""
    r = rates(truth, check(q))
    return {"test_accuracy": r["accuracy"], "fnr": r["false_negative_rate"], "fpr": r["false_positive_rate"]}


def model_rows(
    paths: list[Path], q: np.ndarray, q_test: np.ndarray, y_test: np.ndarray, exact
) -> list[tuple[dict, Timer]]:
    """Every exported model at `paths` (its card beside it), the tables' and the pool's, through
    LearnedChecker.check as a planner calls it (one thread): through ONNX Runtime and, where it has a
    compiled program, compiled; then that compiled model in a cascade (its card's safe and high
    thresholds) and in verified mode in front of `exact` (coal on the precise model). Each scored on the
    test split at its operating point, with the share of test configurations it sends to coal; (row,
    how to time it on q)."""
    rows = []
    for path in tqdm(paths, desc="scoring models", unit="model"):
        card = json.loads(path.with_name(path.stem + CARD_SUFFIX).read_text())
        at_scale = path.stem.endswith(POOL_SUFFIX)
        compiled_ = path.with_name(path.stem + compiled.SUFFIX).is_file()
        setups = [("model", "onnx")] + (
            [("model", "compiled"), ("cascade", "compiled"), ("verified", "compiled")] if compiled_ else []
        )
        for mode, engine in setups:
            lc = LearnedChecker.load(path, mode=mode, engine=engine, exact=exact)
            kind = ("model at scale" if at_scale else "model") if mode == "model" else mode
            row = {
                "checker": card["model"],
                "at_scale": at_scale,
                "kind": kind,
                "engine": engine if mode == "model" else "compiled + coal",
                "family": card["family"],
                "L": card["L"],
                "training_rows": card["training_rows"],
                **_scored(lc.check, q_test, y_test),
                "sent_to_coal": float(np.mean(lc.asks_exact(lc.predict_proba(q_test)))),
                "gradient": card["gradient"],
            }
            rows.append((row, Timer(lc.check, q, len(q))))
    return rows


def sphere_rows(
    bot, fcl, q: np.ndarray, q_test: np.ndarray, y_test: np.ndarray, q_free: np.ndarray
) -> list[tuple[dict, Timer]]:
    """The conservative sphere covers of the precise model (`fcl`: FCL on it), SPHERES_PER_LINK spheres
    per link: alone, and with the link pairs they cannot resolve on the validation free configurations
    `q_free` left to coal (spheres.SpheresWithExact, at most SPHERES_TARGET_FPR of them called colliding
    by the spheres left); (row, how to time it on q)."""
    rows = []
    for k in SPHERES_PER_LINK:
        refined = spheres.SpheresWithExact(bot, fcl.acm, k, q_free, SPHERES_TARGET_FPR, exact=fcl)
        for cover, engine in (
            (spheres.SphereChecker(bot, fcl.acm, k, exact=fcl), "numpy"),
            (refined, "numpy + coal"),
        ):
            row = {
                "checker": "spheres",
                "spheres_per_link": k,
                "kind": "spheres",
                "engine": engine,
                "family": "spheres",
                "L": None,
                "training_rows": 0,
                "pairs_to_coal": len(refined.tight) if cover is refined else 0,
                **_scored(cover.check, q_test, y_test),
                "gradient": False,
            }
            rows.append((row, Timer(cover.check, q, len(q))))
    return rows


def exact_rows(
    manifest: Path, bot, q: np.ndarray, q_test: np.ndarray, y_test: np.ndarray, singles: int
) -> tuple[list[tuple[dict, Timer]], dict]:
    """FCL on both models (the labels' Python path, and Pinocchio + coal compiled), scored against the
    precise labels, each timed on the first `singles` of q one per call; (rows with their timers, the
    checkers by name: {geometry: (FCL, coal)})."""
    rows, checkers = [], {}
    for geometry in robot.GEOMETRIES:
        fcl = dataset.labels_checker(manifest, bot, geometry)
        fast = fast_exact.FastChecker(bot, geometry, fcl.acm)
        checkers[geometry] = (fcl, fast)
        for name, engine, check in (
            ("fcl", "python", lambda x, c=fcl: c.check(x, n_jobs=1)),
            ("coal", "coal", fast.check),  # compiled: Pinocchio FK + coal
        ):
            row = {"checker": name, "geometry": geometry, "kind": "exact", "engine": engine, "family": "fcl"}
            row |= {"L": None}
            row |= {"training_rows": 0, **_scored(check, q_test, y_test), "gradient": False}
            rows.append((row, Timer(check, q, singles)))
    return rows, checkers


def timing_table(rows: list[dict]) -> pd.DataFrame:
    """timing.csv from the model and exact rows: with each checker's batch speed-up over single calls
    and whether it needs training data."""
    table = pd.DataFrame(rows)
    table["batch_speedup"] = table.single_us_mean / table.batch_us_per_config
    table["needs training data"] = table.training_rows > 0
    return table

"""Labelled, balanced, split datasets of joint configurations, and loading them back encoded."""

from __future__ import annotations

import json
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
import pandas as pd
from tqdm.auto import tqdm

from pipeline.engine.atomic import replacing
from pipeline.engine.errors import RobotError
from pipeline.labelling import metrics
from pipeline.labelling.collision import AllowedCollisionMatrix, SelfCollisionChecker
from pipeline.labelling.robot import Robot, load_robot

SPLITS = ("train", "test", "validation")
LABEL_COLUMNS = ("collision", "collision_simplified", "split")


def joint_columns(df: pd.DataFrame) -> list[str]:
    """The configuration-joint columns of a dataset, in joint order."""
    return [c for c in df.columns if c not in LABEL_COLUMNS]


@dataclass(frozen=True)
class SplitSizes:
    """Per-class row counts of each split (every split is balanced 1:1)."""

    train: int
    test: int
    validation: int

    @classmethod
    def from_fractions(cls, n_train: int, train: float, test: float, validation: float) -> "SplitSizes":
        """Per-class sizes for `n_train` balanced training rows (n_train // 2 per class); test and
        validation scaled from it by their fractions."""
        per_class = n_train // 2
        return cls(per_class, round(per_class * test / train), round(per_class * validation / train))

    @property
    def per_class(self) -> int:
        """Rows per class over the three splits."""
        return self.train + self.test + self.validation


@dataclass(frozen=True)
class Labelled:
    """What `label_until_balanced` drew: every sample, its labels per geometry, labelling time and
    chunks reused."""

    q: np.ndarray  # (n_raw, dof) every sample drawn, in draw order
    labels: dict[str, np.ndarray]  # geometry -> (n_raw,) its labels; "precise" is the ground truth
    seconds: dict[str, float]  # labelling wall time per geometry (this run's chunks only)
    chunks_reused: int  # chunks a killed run had labelled already

    @property
    def precise(self) -> np.ndarray:
        """(n_raw,) bool ground-truth labels (the precise geometry's)."""
        return self.labels["precise"]


def _save_chunk(path: Path, **arrays: np.ndarray) -> None:
    with replacing(path) as tmp:
        np.savez(tmp, **arrays)


def _check_labellers(checkers: Sequence[SelfCollisionChecker]) -> None:
    """The precise checker first, other geometries once each, and at least one pair of links to check."""
    truth = checkers[0]
    if truth.geometry != "precise" or len({c.geometry for c in checkers}) != len(checkers):
        raise ValueError(
            f"checkers must be the precise geometry first, then other geometries once each, "
            f"got {[c.geometry for c in checkers]}"
        )
    if not truth.acm.enabled:
        raise RobotError(
            f"robot {truth.robot.name!r}: the allowed-collision matrix leaves no pair of "
            f"links to check ({len(truth.links)} links with geometry; "
            f"disabled: {dict(Counter(truth.acm.disabled.values()))}), so it cannot self-collide "
            f"and there is nothing to learn"
        )


def _chunk(
    f: Path,
    checkers: Sequence[SelfCollisionChecker],
    size: int,
    rng: np.random.Generator,
    n_jobs: int,
    seconds: dict[str, float],
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """(q, labels per geometry) of one chunk: read back from `f` where a killed run left it, else `size`
    samples drawn with `rng`, labelled by every checker (adding its time to `seconds`) and saved to `f`."""
    if f.exists():
        with np.load(f) as z:
            return z["q"], {c.geometry: z[c.geometry] for c in checkers}
    q, labels = checkers[0].robot.sample(size, rng), {}
    for c in checkers:
        t = time.perf_counter()
        labels[c.geometry] = c.check(q, n_jobs=n_jobs)
        seconds[c.geometry] += time.perf_counter() - t
    _save_chunk(f, q=q, **labels)
    return q, labels


def label_until_balanced(
    checkers: Sequence[SelfCollisionChecker],
    per_class: int,
    seed: int,
    chunk_size: int,
    work: Path,
    n_jobs: int = -1,
    max_draws: int = 10**8,
    progress: bool = True,
) -> Labelled:
    """Draw uniform chunks (chunk i from rng([seed, i]), so results do not depend on timing or workers),
    label each with every checker (one per geometry; the precise one first, whose labels are balanced on)
    and keep it in `work`, until both classes have `per_class` rows. Chunks already in `work` (a killed
    run) are reused. Raises RobotError when no link pair can collide, or when `max_draws` samples leave a
    class short (a robot that almost never, or almost always, collides)."""
    _check_labellers(checkers)
    robot = checkers[0].robot
    qs, chunks = [], []
    seconds = {c.geometry: 0.0 for c in checkers}
    n_free = n_coll = reused = 0
    bar = tqdm(
        total=2 * per_class,
        desc="generate: balanced samples",
        unit="cfg",
        disable=not progress,
        dynamic_ncols=True,
    )
    i = 0
    while min(n_free, n_coll) < per_class:
        if i * chunk_size >= max_draws:
            bar.close()
            rate = n_coll / max(1, n_coll + n_free)
            raise RobotError(
                f"robot {robot.name!r}: {n_coll + n_free:,} draws (generate.max_draws = {max_draws:,}) "
                f"gave {n_coll:,} collisions and {n_free:,} "
                f"free configurations (collision rate {rate:.2e}); balancing needs {per_class:,} "
                f"of each. Raise generate.max_draws, lower generate.n_train, or check robot.ranges"
            )
        f = work / f"chunk_{i:05d}.npz"
        reused += int(f.exists())
        q, labels = _chunk(f, checkers, chunk_size, np.random.default_rng([seed, i]), n_jobs, seconds)
        y = labels["precise"]
        before = min(n_free, per_class) + min(n_coll, per_class)
        n_coll += int(y.sum())
        n_free += int((~y).sum())
        bar.update(min(n_free, per_class) + min(n_coll, per_class) - before)
        bar.set_postfix(drawn=(i + 1) * chunk_size, collision_rate=f"{n_coll / (n_coll + n_free):.3f}")
        qs.append(q), chunks.append(labels)
        i += 1
    bar.close()
    return Labelled(
        np.concatenate(qs),
        {c.geometry: np.concatenate([l[c.geometry] for l in chunks]) for c in checkers},
        seconds,
        reused,
    )


def balance_and_split(
    labelled: Labelled, sizes: SplitSizes, joint_names: tuple[str, ...], seed: int
) -> pd.DataFrame:
    """First `sizes.per_class` samples of each class in draw order, each class split by a seeded shuffle,
    rows shuffled. Columns: joint names, collision, collision_simplified (when labelled), split."""
    rng = np.random.default_rng(seed)
    parts = []
    for label in (True, False):
        idx = np.flatnonzero(labelled.precise == label)[: sizes.per_class]
        idx = rng.permutation(idx)
        names = np.repeat(SPLITS, [sizes.train, sizes.test, sizes.validation])
        parts.append((idx, names))
    idx = np.concatenate([p[0] for p in parts])
    split = np.concatenate([p[1] for p in parts])
    order = rng.permutation(len(idx))
    idx, split = idx[order], split[order]
    df = pd.DataFrame(labelled.q[idx], columns=list(joint_names))
    df["collision"] = labelled.precise[idx]
    if "simplified" in labelled.labels:
        df["collision_simplified"] = labelled.labels["simplified"][idx]
    df["split"] = pd.Categorical(split, categories=SPLITS)
    return df


def manifest(
    bot: Robot,
    checkers: dict[str, SelfCollisionChecker],
    labelled: Labelled,
    df: pd.DataFrame,
    idle: dict[str, str],
    versions: dict[str, str],
    n_jobs: int,
) -> dict:
    """What generate's manifest.json says of a dataset `df` labelled by `checkers` (geometry -> its FCL
    checker) from the draws `labelled`: robot, sources, joints, counts, label rates and throughput."""
    n_raw = len(labelled.precise)
    sources = bot.source_hashes()
    return {
        "robot": bot.name,
        "urdf": str(bot.urdf_path),
        "urdf_sha256": sources.pop("urdf"),
        "mesh_sha256": sources,
        "versions": versions,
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
            for s in SPLITS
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
        "n_jobs": n_jobs,
        "allowed_collision_matrix": {geometry: c.acm.to_json() for geometry, c in checkers.items()},
    }


def labelled_pool(
    manifest: Path,
    robot: Robot,
    rows: int,
    seed: int,
    chunk_size: int,
    work: Path,
    n_jobs: int,
    max_draws: int,
) -> tuple[np.ndarray, np.ndarray, int]:
    """A fresh pool beside a dataset (`manifest`, its generate manifest): `rows` balanced rows labelled by
    FCL on the precise model with the dataset's allowed-collision matrix, drawn with `seed` (chunks kept in
    `work`, so a killed
    run resumes). Returns (q (rows, dof) radians, collision (rows,) bool, draws it took)."""
    per_class = -(-rows // 2)
    work.mkdir(parents=True, exist_ok=True)
    labelled = label_until_balanced(
        [labels_checker(manifest, robot, "precise")], per_class, seed, chunk_size, work, n_jobs, max_draws
    )
    pool = balance_and_split(labelled, SplitSizes(per_class, 0, 0), robot.joint_names, seed)
    return pool[list(robot.joint_names)].to_numpy(), pool.collision.to_numpy(), len(labelled.precise)


def labelled_robot(manifest: Path, urdf: str | None, packages) -> Robot:
    """The robot as generate labelled it: the URDF of the params, with the configuration joints and
    sampling ranges of `manifest` (a generate manifest; idle joints left out)."""
    m = json.loads(manifest.read_text())
    return load_robot(urdf, m["joints"], {j: tuple(r) for j, r in m["sampling_ranges"].items()}, packages)


def labels_checker(manifest: Path, robot: Robot, geometry: str) -> SelfCollisionChecker:
    """FCL on `geometry` with the allowed-collision matrix the labels of `manifest` (a generate manifest)
    were made with, so its answers are comparable with those labels."""
    acm = json.loads(manifest.read_text())["allowed_collision_matrix"][geometry]
    return SelfCollisionChecker(robot, geometry, AllowedCollisionMatrix.from_json(acm))

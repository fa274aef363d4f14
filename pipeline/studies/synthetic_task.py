"""The paper's "Preliminary experiments in 2D space": points (x, y) in [0, 1]^2 labelled by a field of
circles of several sizes (collision inside any circle), and a small MLP trained on the raw point against
the point encoded at L (equation (1) with 2 inputs: 2 (1 + 2L) values).

The paper does not publish its field; ours is seeded and written down (centres, radii) beside the results.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from pipeline.learning.estimators import NetClassifier


@dataclass(frozen=True)
class CircleField:
    """Collision (True) inside any of the circles."""

    centres: np.ndarray  # (k, 2) in [0, 1]^2
    radii: np.ndarray  # (k,)

    def label(self, xy: np.ndarray) -> np.ndarray:
        """(n, 2) points -> (n,) bool."""
        d2 = ((xy[:, None, :] - self.centres[None]) ** 2).sum(-1)  # (n, k)
        return (d2 <= self.radii[None] ** 2).any(axis=1)

    def to_json(self) -> dict:
        """JSON form: the centres as [x, y] lists and the radii."""
        return {"centres": self.centres.tolist(), "radii": self.radii.tolist()}


def circle_field(n_circles: int, radius: tuple[float, float], seed: int) -> CircleField:
    """Centres uniform in the unit square, radii uniform in [radius[0], radius[1]]; the same seed gives
    the same field."""
    rng = np.random.default_rng([seed, 0])
    return CircleField(rng.uniform(0, 1, (n_circles, 2)), rng.uniform(radius[0], radius[1], n_circles))


def sample(field: CircleField, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(n, 2) uniform points and their labels (a stream separate from the field's)."""
    xy = np.random.default_rng([seed, 1]).uniform(0, 1, (n, 2))
    return xy, field.label(xy)


def split(n: int, fractions: tuple[float, float, float]) -> dict[str, slice]:
    """Consecutive train / test / validation slices of n uniform (so already shuffled) points."""
    n_train, n_test = round(n * fractions[0]), round(n * fractions[1])
    return {
        "train": slice(0, n_train),
        "test": slice(n_train, n_train + n_test),
        "validation": slice(n_train + n_test, n),
    }


def grid(resolution: int) -> np.ndarray:
    """(resolution^2, 2) cell centres of the unit square, row-major in y (an image's rows)."""
    c = (np.arange(resolution) + 0.5) / resolution
    x, y = np.meshgrid(c, c)
    return np.stack([x.ravel(), y.ravel()], axis=1)


def network(hidden: list[int], activation: str) -> str:
    """pipeline.learning.bodies name of the MLP: [32, 32], 'relu' -> 'relu32x32'."""
    return activation + "x".join(map(str, hidden))


def train_once(
    xy: np.ndarray, y: np.ndarray, parts: dict[str, slice], map_xy: np.ndarray, task: dict
) -> dict:
    """In a worker: one training run, its accuracies, loss curve and (repeat 0) map."""
    clf = NetClassifier(
        task["net"],
        task["L"],
        frequencies="fixed",
        epochs=task["epochs"],
        batch_size=task["batch_size"],
        learning_rate=task["learning_rate"],
        seed=task["repeat"],
    )
    t = time.perf_counter()
    clf.fit(xy[parts["train"]], y[parts["train"]])
    fit_s = time.perf_counter() - t
    acc = {s: float((clf.predict(xy[sl]) == y[sl]).mean()) for s, sl in parts.items()}
    return {
        **{k: task[k] for k in ("input", "L", "repeat")},
        **{f"{s}_accuracy": a for s, a in acc.items()},
        "fit_seconds": fit_s,
        "loss": [float(v) for v in clf.loss_curve_],
        "map": clf.predict(map_xy).astype(bool) if task["repeat"] == 0 else None,
    }

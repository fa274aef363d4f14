"""A generate dataset as the learning stages read it: the raw joint angles and labels of every split, and
each split encoded at L where it is used (labelling writes the dataset and knows nothing of encodings)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.labelling.dataset import SPLITS, joint_columns
from pipeline.learning.encoding import positional_encoding


@dataclass(frozen=True, eq=False)
class Splits:
    """Raw joint angles and labels of every split: what a worker gets instead of a path, so workers need
    no shared filesystem (joblib memory-maps it for local processes and scatters it once on Dask).
    Encoding happens where the data is used: the raw angles are small at any L."""

    theta: dict[str, np.ndarray]  # split -> (n, dof) radians, rows already shuffled
    y: dict[str, np.ndarray]  # split -> (n,) bool, True = collision

    def encoded(
        self, split: str, L: int, max_rows: int | None = None, dtype: type = np.float32
    ) -> tuple[np.ndarray, np.ndarray]:
        """(X encoded at L, y) of one split; the first `max_rows` rows when given (rows are shuffled, so
        that is a uniform, still balanced-in-expectation subsample). float32 halves memory at the paper's
        size; networks that encode inside take raw float64 angles (L = 0)."""
        theta, y = self.theta[split][:max_rows], self.y[split][:max_rows]
        return positional_encoding(theta, L, dtype=dtype), y


def load_splits(dataset: Path) -> Splits:
    """The train / validation / test joint angles and precise labels of a generate dataset file."""
    df = pd.read_parquet(dataset)
    joints = joint_columns(df)
    parts = {s: df[df["split"] == s] for s in SPLITS}
    return Splits(
        {s: p[joints].to_numpy() for s, p in parts.items()},
        {s: p["collision"].to_numpy() for s, p in parts.items()},
    )

"""Binary collision-classification rates shared by every stage that scores labels."""

from __future__ import annotations

import numpy as np


def rates(y_true: np.ndarray, y_pred: np.ndarray) -> dict[str, float]:
    """accuracy, false-negative rate (a collision predicted free: the dangerous error) and
    false-positive rate (a free configuration predicted colliding); NaN where a class is absent."""
    y_true, y_pred = np.asarray(y_true, bool), np.asarray(y_pred, bool)
    pos, neg = y_true.sum(), (~y_true).sum()
    return {
        "accuracy": float((y_true == y_pred).mean()),
        "false_negative_rate": float((y_true & ~y_pred).sum() / pos) if pos else float("nan"),
        "false_positive_rate": float((~y_true & y_pred).sum() / neg) if neg else float("nan"),
    }

"""The paper's sample-size study: train and test accuracy of one MLP against the number of training rows,
and a saturating power law fitted to the test accuracy to extrapolate beyond the sizes run."""

from __future__ import annotations

import warnings

import numpy as np
from scipy.optimize import curve_fit


def power_law(n: np.ndarray, a: float, b: float, c: float) -> np.ndarray:
    """acc(n) = a - b n^-c: a is the accuracy with unlimited rows, c how fast the remaining error shrinks."""
    return a - b * np.power(n, -c)


def fit_power_law(n: np.ndarray, acc: np.ndarray) -> dict[str, float] | None:
    """Least-squares a, b, c (0 <= a <= 1, b >= 0, 0 < c <= 2) of mean accuracies at sizes n; None when
    the fit does not converge (the report then says so rather than extrapolate)."""
    n, acc = np.asarray(n, float), np.asarray(acc, float)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            (a, b, c), _ = curve_fit(
                power_law,
                n,
                acc,
                p0=(min(1.0, acc.max() + 0.01), 1.0, 0.5),
                bounds=([0, 0, 1e-3], [1, np.inf, 2]),
                maxfev=20000,
            )
    except (RuntimeError, ValueError):
        return None
    return {
        "a": float(a),
        "b": float(b),
        "c": float(c),
        "rmse": float(np.sqrt(np.mean((power_law(n, a, b, c) - acc) ** 2))),
    }

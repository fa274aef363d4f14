"""The one decision rule of every scored and exported model: a configuration collides when its collision
probability is at least THRESHOLD (the checker's default; the safe threshold is chosen per model on
validation, pipeline.deployment.checker)."""

from __future__ import annotations

import numpy as np

THRESHOLD = 0.5


def collides(model, X: np.ndarray) -> np.ndarray:
    """(n,) collision calls of a fitted classifier (collision its second class): collision probability >=
    THRESHOLD where it gives probabilities, as the exported checker answers, so that an even KNN's split
    vote (p = 0.5, which scikit-learn's predict calls free) scores as it is deployed; its own predict
    otherwise (libsvm without probabilities, which is not exported)."""
    if hasattr(model, "predict_proba"):
        return model.predict_proba(X)[:, 1] >= THRESHOLD
    return np.asarray(model.predict(X), bool)

"""Installed package versions: part of every stage's key and of every model card, in a module of its own
so that a stage recording them keeps the runner out of its code key."""

from __future__ import annotations

import importlib.metadata
import sys


def package_versions(distributions: tuple[str, ...]) -> dict[str, str]:
    """Installed version of each distribution (results change when e.g. scikit-learn does), and Python's."""
    out = {"python": ".".join(map(str, sys.version_info[:3]))}
    for dist in distributions:
        try:
            out[dist] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            out[dist] = "not installed"
    return out

"""Model names and run identity, light enough for the report and the studies: a model's display name,
its file-name form, the key of one training run, and the columns that say what a run is."""

from __future__ import annotations

import re

from pipeline.learning.families import family as family_of

PAPER_SUFFIX = " (paper)"
LEARNED_SUFFIX = " (learned freq.)"

# what a run is (search_L: NaN for fixed networks)
IDENTITY = [
    "model",
    "family",
    "architecture",
    "frequencies",
    "search_L",
]


def model_name(
    family: str, search_L: int | None, architecture: str = "searched", frequencies: str = "fixed"
) -> str:
    """'MLP3' is the MLP architecture found at L = 3 (the paper's naming), 'GB3' the GB found there,
    'MLP3 (paper)' the paper's Table 1 architecture for L = 3 (scikit-learn); the PyTorch networks are
    named by family ('NeRF_MLP+BN', 'PT-MLP3' for the paper's MLP3), '... (learned freq.)' with learned
    encoding frequencies."""
    fam = family_of(family)
    name = fam.short + ("" if search_L is None else str(search_L))
    if architecture == "paper" and not fam.encodes:
        name += PAPER_SUFFIX
    return name + (LEARNED_SUFFIX if frequencies == "learned" else "")


def slug(model: str) -> str:
    """File-name form of a model name: 'MLP3 (paper)' -> 'MLP3-paper'."""
    return re.sub(r"[^A-Za-z0-9_+]+", "-", model).strip("-")


def run_key(model: str, L: int, repeat: int) -> str:
    """File-name key of a training run: 'MLP3-paper-L2-r0', 'NeRF_MLP+BN-learned-freq-L1-r0'."""
    return f"{slug(model)}-L{L}-r{repeat}"

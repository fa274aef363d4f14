"""The L each trained model is used at, chosen once on the validation split (never on test): the train
stage writes it as selection.csv, and export, timing, planning, cspace, samplesize and the report read
it, so they all use one rule. No plotting, no statistics beyond means.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterable, Mapping

import pandas as pd

from pipeline.learning.names import IDENTITY


def select(runs: pd.DataFrame) -> pd.DataFrame:
    """Per model (train's runs.csv): `chosen_L`, the L > 0 of best mean validation accuracy (the
    encoded model the tables compare with L = 0; L = 0 when the model was trained at L = 0 only), and
    `operating_L`, the L of best mean validation accuracy over the whole grid (L = 0 included: the
    model a user gets), each with that mean (`val_chosen`, `val_operating`). Ties go to the smaller L."""
    means = runs.groupby([*IDENTITY, "L"], sort=True, dropna=False).validation_accuracy.mean().reset_index()
    rows = []
    for _, s in means.groupby("model", sort=False):
        s = s.sort_values("L")
        enc = s[s.L > 0] if (s.L > 0).any() else s
        chosen, operating = enc.loc[enc.validation_accuracy.idxmax()], s.loc[s.validation_accuracy.idxmax()]
        rows.append(
            {
                **{k: chosen[k] for k in IDENTITY},
                "chosen_L": int(chosen.L),
                "val_chosen": chosen.validation_accuracy,
                "operating_L": int(operating.L),
                "val_operating": operating.validation_accuracy,
            }
        )
    return pd.DataFrame(rows)


def read(path: Path) -> pd.DataFrame:
    """The train stage's selection (its output 'selection', a CSV of `select`'s rows), indexed by model."""
    return pd.read_csv(path).set_index("model")


def best_by_validation(cmp: pd.DataFrame, models: Iterable[str]) -> str:
    """Of `models`, the one of best mean validation accuracy at its operating L (`read`'s frame `cmp`);
    ties go to the first listed."""
    return cmp.loc[list(models)].val_operating.idxmax()


def mlp_weights(config: Mapping[str, Any], L: int, dof: int) -> int:
    """Weights of an MLP configuration (a run's or a card's, keys prefixed 'classifier:') at encoding
    level L for `dof` joints, biases left out: what one query of it costs, without timing noise."""
    depth, width = int(config["classifier:hidden_layer_depth"]), int(config["classifier:num_nodes_per_layer"])
    return dof * (1 + 2 * L) * width + (depth - 1) * width * width + width


def lightest_mlp(mlps: Mapping[str, tuple[Mapping[str, Any], int, int]]) -> str | None:
    """The MLP with the fewest weights (`mlp_weights`) of `mlps`, {model: (config, L, dof)}: the fastest
    to query, chosen without timing noise; ties go to the first name in sorted order, None when empty."""
    weights = {m: mlp_weights(*spec) for m, spec in mlps.items()}
    return min(sorted(weights), key=weights.get) if weights else None

"""The L each trained model is used at, chosen once on the validation split (never on test): the train
stage writes it as selection.csv, and export, timing, planning, cspace, samplesize and the report read
it, so they all use one rule. No plotting, no statistics beyond means.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

IDENTITY = [
    "model",
    "family",
    "architecture",
    "frequencies",
    "search_L",
]  # what a run is (search_L: NaN for fixed networks)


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

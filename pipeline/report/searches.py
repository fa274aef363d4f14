"""The hyperparameter searches: backend, accuracy on the search's own holdout, trials, time, what ended each."""

from __future__ import annotations

import pandas as pd

from pipeline.report.common import Render, Study
from pipeline.report.prose import prose


def search_table(incumbents: list[dict]) -> pd.DataFrame:
    """One row per search: its backend, the accuracy on its own holdout, trials, time, which budget ended it."""
    return pd.DataFrame(
        [
            {
                "search": f"{i['family']} at L = {i['L']}",
                "backend": i["backend"],
                "search holdout accuracy": round(i["holdout_accuracy"], 4),
                "trials": i["n_trials"],
                "seconds": round(i["seconds"], 1),
                "ended by": i["ended_by"],
            }
            for i in incumbents
        ]
    ).set_index("search")


def section(study: Study) -> Render:
    """From the searches' incumbents: table search (backend, holdout accuracy, trials, time, what ended
    each) and its section."""
    md = study.table(search_table(study.incumbents), "search", "Hyperparameter searches")
    return lambda prefix: prose("searches", table=md)

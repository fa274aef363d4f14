"""Training to convergence: the updates the PyTorch engine ran per family, and the share that hit its cap."""

from __future__ import annotations

import pandas as pd

from pipeline.report.common import Render, Study, engine_rule


def convergence_table(runs: pd.DataFrame) -> pd.DataFrame:
    """Per family trained by the PyTorch engine: runs, training rows given (the engine holds its cut
    out of them), median and largest updates run, and the share of runs that stopped at the cap."""
    engine = runs[runs.n_updates.notna()]
    g = engine.groupby("family", sort=True)
    out = g.agg(
        runs=("n_updates", "size"),
        training_rows=("n_train_rows", "median"),
        median_updates=("n_updates", "median"),
        max_updates=("n_updates", "max"),
        capped_share=("capped", "mean"),
    )
    return out.astype({"training_rows": int, "median_updates": int, "max_updates": int}).rename_axis("family")


def section(study: Study) -> Render:
    """From train's runs: table convergence (updates per PyTorch-trained family, share capped) and the
    section stating the engine's stopping rule."""
    md = study.table(
        convergence_table(study.runs).round(3),
        "convergence",
        "Updates the PyTorch engine ran per family, and the share that hit the cap",
    )
    rule = engine_rule(study.ctx.resolved["train"])
    return lambda prefix: [
        "",
        "## Training to convergence",
        "",
        f"Every MLP and network trains in one PyTorch engine until its held-out loss stops improving ({rule}). "
        "Training rows per family are in the table (the engine's held-out cut comes out of them); the classical families' are in the header's scaling list.",
        "",
        md,
    ]

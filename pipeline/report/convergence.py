"""Training to convergence: the epochs the PyTorch engine ran per family, the share that ran to its cap,
and the sensitivity stage's measurement of whether training longer changes the answer."""

from __future__ import annotations

import pandas as pd

from pipeline.report.common import Render, Study, engine_rule
from pipeline.report.prose import prose


def convergence_table(runs: pd.DataFrame) -> pd.DataFrame:
    """Per family trained by the PyTorch engine: runs, training rows given (the engine holds its cut
    out of them), median and largest epochs run, the median epoch whose weights were kept, and the share
    of runs that ran to the epoch cap."""
    engine = runs[runs.n_updates.notna()]
    g = engine.groupby("family", sort=True)
    out = g.agg(
        runs=("n_updates", "size"),
        training_rows=("n_train_rows", "median"),
        median_epochs=("n_iter", "median"),
        max_epochs=("n_iter", "max"),
        median_best_epoch=("best_epoch", "median"),
        capped_share=("capped", "mean"),
    )
    return out.astype({"training_rows": int, "max_epochs": int}).rename_axis("family")


def sensitivity_table(table: pd.DataFrame) -> pd.DataFrame:
    """The sensitivity stage's rows for the report: accuracies, the change with its interval, epochs run
    and kept under both rules, and the verdict per row ('converged' or 'NOT converged')."""
    index = [f"{m} (L = {L})" for m, L in zip(table.model, table.L)]
    out = table.set_index(pd.Index(index, name="model"))[
        [
            "repeats",
            "accuracy_rule",
            "accuracy_longer",
            "change_points",
            "ci_low_points",
            "ci_high_points",
            "epochs_rule",
            "epochs_longer",
            "best_epoch_rule",
            "best_epoch_longer",
        ]
    ].round(
        {
            **dict.fromkeys(["accuracy_rule", "accuracy_longer"], 4),
            **dict.fromkeys(["change_points", "ci_low_points", "ci_high_points"], 2),
            **dict.fromkeys(["best_epoch_rule", "best_epoch_longer"], 1),
        }
    )
    return out.assign(converged=table.converged.map({True: "converged", False: "NOT converged"}).to_numpy())


def unconverged(table: pd.DataFrame) -> list[str]:
    """'model at L = x' for every row of the sensitivity table that did not converge."""
    return [f"{r.model} at L = {r.L}" for r in table.itertuples() if not r.converged]


def headline(table: pd.DataFrame, verdicts: pd.DataFrame, factor: float) -> str:
    """One sentence for the report's head (templates/converged.md): whether every measured row converged,
    and whether a verdict changed under the longer rule."""
    changed = verdicts.model[verdicts.changed].tolist()
    return "\n".join(
        prose("converged", unconverged=unconverged(table), changed=changed, rows=len(table), factor=factor)
    )


def section(study: Study) -> Render:
    """From train's runs and the sensitivity stage: table convergence (epochs per PyTorch-trained family,
    share capped), table sensitivity (the longer rule's change per model and L) and the section stating
    the engine's stopping rule and whether the networks converged (templates/convergence.md)."""
    md = study.table(
        convergence_table(study.runs).round(3),
        "convergence",
        "Epochs the PyTorch engine ran per family, and the share that ran to the cap",
    )
    table = pd.read_csv(study.ctx.input("sensitivity", "sensitivity"))
    verdicts = pd.read_csv(study.ctx.input("sensitivity", "verdicts"))
    sens_md = study.table(
        sensitivity_table(table), "sensitivity", "Test accuracy under the rule and under a longer one"
    )
    values = {
        "rule": engine_rule(study.ctx.resolved["train"]),
        "s": study.ctx.resolved["sensitivity"],
        "table": md,
        "sensitivity_table": sens_md,
        "unconverged": unconverged(table),
        "n_verdicts": len(verdicts),
        "changed": [
            {"model": r.model, "before": r.verdict_rule, "after": r.verdict_longer}
            for r in verdicts[verdicts.changed].itertuples()
        ],
    }
    return lambda prefix: prose("convergence", **values)

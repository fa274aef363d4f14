"""The exported checkers: safe thresholds chosen on validation, their test error rates, and the checkers
retrained at the paper's scale."""

from __future__ import annotations

import pandas as pd

from pipeline.report.common import DEPLOYED_L, Render, Study

POOL_COLUMNS = [
    "model",
    "L",
    "training rows",
    "test accuracy (0.5)",
    "safe threshold",
    "FNR (safe, test)",
    "FPR (safe, test)",
]


def _thresholds(exports: pd.DataFrame, exported: pd.DataFrame, dof: int, p) -> str:
    """The paragraph on the exported models' safe thresholds and what they cost on test."""
    skipped = exports[exports.skipped.notna()]
    within = int((exported["FNR (safe, test)"] <= p.target_fnr).sum())
    unmet = int((~exported["bound met"].astype(bool)).sum())
    return (
        f"Each model is exported to ONNX at its deployed L (chosen on validation over the whole grid, L = 0 included; repeat 0's model, so its accuracy is one model's, not a mean over repeats; `python -m pipeline check --model results/export/<model>.onnx q1 ... q{dof}`). "
        f"Its safe threshold is the largest at which the one-sided {int(100 * p.confidence)}% Clopper-Pearson upper bound of the validation false-negative rate is at most {p.target_fnr:g} "
        f"(a point estimate within the target would exceed it on test about half the time). The table gives the validation misses and bound, then what the threshold costs on the test split, "
        f"with the same bound on the test false-negative rate: {within} of {len(exported)} exported models keep their test FN rate within the target"
        + (
            f"; {unmet} have too few validation collisions to meet the bound even at 0 misses"
            if unmet
            else ""
        )
        + "."
        + (
            f" Not exported: {', '.join(f'{r.model} ({r.skipped})' for r in skipped.itertuples())}."
            if len(skipped)
            else ""
        )
    )


def _at_scale(pool: pd.DataFrame) -> str:
    """The paragraph on the checkers retrained at the paper's scale (pool.csv)."""
    best = pool.loc[pool["test accuracy (0.5)"].idxmax()]
    return (
        f"XGBoost's incumbent and the MLP with the fewest weights, retrained at the same L and seed on a fresh pool of {int(pool['training rows'].max()):,} FCL-labelled rows "
        f"({int(pool.draws.max()):,} draws; `results/export/<model>-pool.onnx`), scored on the same test split. The best reaches test accuracy {best['test accuracy (0.5)']:.4f} "
        f"({best.model}, {int(best['training rows']):,} rows) and, at its safe threshold, a test FN rate of {best['FNR (safe, test)']:.4f} for an FP rate of {best['FPR (safe, test)']:.4f} "
        f"(target: accuracy >= 0.97 and FP <= 0.15 at FN <= 0.005)."
    )


def section(study: Study) -> Render:
    """From the export stage's exports (and pool, when present): table export (safe thresholds, test
    error rates), table pool (checkers at the paper's scale) and their section."""
    ctx = study.ctx
    exports = pd.read_csv(ctx.input("export", "exports"))
    exported = exports[exports.skipped.isna()].drop(columns="skipped").set_index("model")
    md = study.table(
        exported.rename(columns={"L": DEPLOYED_L}).round(4),
        "export",
        "Exported models: safe threshold chosen on validation, its test error rates",
    )
    lines = [
        "",
        "## Exported checkers",
        "",
        _thresholds(exports, exported, len(study.manifest["joints"]), ctx.params.export),
        "",
        md,
    ]
    pool_file = ctx.input("export", "pool")
    if pool_file.exists():
        pool = pd.read_csv(pool_file).astype({"training rows": int})
        shown = pool[POOL_COLUMNS].assign(
            **{"training rows": pool["training rows"].map("{:,}".format)}
        )  # tabulate prints 1e+06 for a float column
        md_pool = study.table(
            shown.set_index("model").round(4),
            "pool",
            "Checkers at the paper's scale against the same models at the tables' row count",
        )
        lines += ["", "### Checkers at the paper's scale", "", _at_scale(pool), "", md_pool]
    return lambda prefix: lines

"""The exported checkers: safe thresholds chosen on validation, their test error rates, and the checkers
retrained at the paper's scale."""

from __future__ import annotations

import re

import pandas as pd

from pipeline.learning.families import FAMILIES
from pipeline.report.common import DEPLOYED_L, Render, Study

# Why an exported model answers otherwise than the model it came from, per family (found by hand: the
# ONNX graph matched a uniform-vote KNN to 3e-8 and the fitted distance-weighted one only to 0.03)
CONVERSION_CAVEATS = {
    "k_nearest_neighbors": "skl2onnx 1.20 converts scikit-learn's distance-weighted vote as a uniform one",
}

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


def _fidelity(exported: pd.DataFrame) -> str:
    """Whether each ONNX graph answers as the model it was exported from: the ones that differ on more
    than 1 % of the test rows are named, with the reason where it is known (CONVERSION_CAVEATS)."""
    differ = exported[exported["rows > 1e-4"] > 0.01]
    family = {f.short: name for name, f in FAMILIES.items()}
    same = exported.drop(differ.index)["max |ONNX - model|"]
    text = (
        f"The other {len(same)} ONNX graphs answer as the models they were exported from to within {same.max():.1g} (the largest |ONNX - model| over the test rows)"
        if len(same)
        else "No ONNX graph answers as the model it was exported from"
    )
    if differ.empty:
        return text.replace("The other ", "All ", 1) + "."
    named = []
    for model, r in differ.iterrows():
        caveat = CONVERSION_CAVEATS.get(family.get(re.match(r"[A-Za-z_]+", model).group(), ""))
        named.append(
            f"{model} differs by up to {r['max |ONNX - model|']:.3f} on {r['rows > 1e-4']:.1%} of the test rows"
            + (f" ({caveat})" if caveat else "")
        )
    return (
        "; ".join(named)
        + ": its row scores the exported graph, not the model the accuracy tables score. "
        + text
        + "."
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
        _thresholds(exports, exported, len(study.manifest["joints"]), ctx.params.export)
        + " "
        + _fidelity(exported),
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

"""The exported checkers: safe thresholds chosen on validation, their test error rates, and the checkers
retrained at the paper's scale."""

from __future__ import annotations

import re

import pandas as pd

from pipeline.learning.families import FAMILIES
from pipeline.report.common import DEPLOYED_L, Render, Study
from pipeline.report.prose import prose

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


def _differ(exported: pd.DataFrame) -> list[dict]:
    """The ONNX graphs that answer otherwise than their models on more than 1 % of the test rows, with the
    reason where it is known (CONVERSION_CAVEATS)."""
    family = {f.short: name for name, f in FAMILIES.items()}
    return [
        {
            "model": model,
            "most": r["max |ONNX - model|"],
            "share": r["rows > 1e-4"],
            "caveat": CONVERSION_CAVEATS.get(family.get(re.match(r"[A-Za-z_]+", model).group(), "")),
        }
        for model, r in exported[exported["rows > 1e-4"] > 0.01].iterrows()
    ]


def fidelity(exported: pd.DataFrame) -> str:
    """Whether each ONNX graph answers as the model it was exported from (templates/fidelity.md): the ones
    that differ on more than 1 % of the test rows named, with the reason where it is known."""
    differ = _differ(exported)
    same = exported.drop([d["model"] for d in differ])["max |ONNX - model|"]
    values = {"differ": differ, "same_count": len(same), "same_max": same.max() if len(same) else None}
    return "\n".join(prose("fidelity", **values)).strip()


def _pool(study: Study, pool: pd.DataFrame) -> dict:
    """Table pool (the checkers retrained at the paper's scale) and the values its paragraph states."""
    # tabulate prints 1e+06 for a float column
    shown = pool[POOL_COLUMNS].assign(**{"training rows": pool["training rows"].map("{:,}".format)})
    best = pool.loc[pool["test accuracy (0.5)"].idxmax()]
    return {
        "table": study.table(
            shown.set_index("model").round(4),
            "pool",
            "Checkers at the paper's scale against the same models at the tables' row count",
        ),
        "rows": int(pool["training rows"].max()),
        "draws": int(pool.draws.max()),
        "accuracy": best["test accuracy (0.5)"],
        "model": best.model,
        "model_rows": int(best["training rows"]),
        "fnr": best["FNR (safe, test)"],
        "fpr": best["FPR (safe, test)"],
    }


def section(study: Study) -> Render:
    """From the export stage's exports (and pool, when present): table export (safe thresholds, test
    error rates), table pool (checkers at the paper's scale) and their section (templates/export.md)."""
    ctx = study.ctx
    p = ctx.params.export
    exports = pd.read_csv(ctx.input("export", "exports"))
    exported = exports[exports.skipped.isna()].drop(columns="skipped").set_index("model")
    md = study.table(
        exported.rename(columns={"L": DEPLOYED_L}).round(4),
        "export",
        "Exported models: safe threshold chosen on validation, its test error rates",
    )
    pool_file = ctx.input("export", "pool")
    values = {
        "dof": len(study.manifest["joints"]),
        "confidence": int(100 * p.confidence),
        "target_fnr": p.target_fnr,
        "within": int((exported["FNR (safe, test)"] <= p.target_fnr).sum()),
        "exported": len(exported),
        "unmet": int((~exported["bound met"].astype(bool)).sum()),
        "skipped": [
            {"model": r.model, "why": r.skipped} for r in exports[exports.skipped.notna()].itertuples()
        ],
        "fidelity": fidelity(exported),
        "table": md,
        "pool": _pool(study, pd.read_csv(pool_file).astype({"training rows": int}))
        if pool_file.exists()
        else None,
    }
    return lambda prefix: prose("export", **values)

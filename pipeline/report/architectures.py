"""The MLP architectures found per search L, beside the paper's Table 1."""

from __future__ import annotations

import pandas as pd

from pipeline.learning import paper_results as paper
from pipeline.learning.families import FAMILIES
from pipeline.report.common import Render, Study
from pipeline.report.prose import prose


def architecture_table(incumbents: list[dict]) -> pd.DataFrame:
    """Paper Table 1 layout: one column per MLP, rows L, N1..N3, f_a; then the paper's rows."""
    cols = {}
    for inc in sorted((i for i in incumbents if FAMILIES[i["family"]].table == "mlp"), key=lambda i: i["L"]):
        c = inc["config"]
        depth, nodes = int(c["classifier:hidden_layer_depth"]), int(c["classifier:num_nodes_per_layer"])
        name = f"MLP{inc['L']}"
        ref = paper.ARCHITECTURES.get(name)
        cols[name] = {
            "L": inc["L"],
            **{f"N{k}": (nodes if k <= depth else "-") for k in (1, 2, 3)},
            "f_a": c["classifier:activation"],
            "search holdout accuracy": round(inc["holdout_accuracy"], 4)
            if inc["holdout_accuracy"] is not None
            else None,
            **{f"N{k} (paper)": (ref["N"] if ref else "") for k in (1, 2, 3)},
            "f_a (paper)": ref["activation"] if ref else "",
        }
    return pd.DataFrame(cols)


def section(study: Study) -> Render:
    """From the searches' incumbents: table architectures (MLP per search L beside paper Table 1) and its
    Markdown section."""
    md = study.table(
        architecture_table(study.incumbents),
        "architectures",
        "MLP found per search L (ours), beside the paper's Table 1",
    )
    return lambda prefix: prose("architectures", table=md)

"""The report, one module per section. Each module's `section(study)` writes the section's tables (CSV
and LaTeX) and figures (PNG) into the report folder and returns its renderer: prefix -> Markdown lines,
the prefix being where the figures are linked from ('' inside report/, 'report/' from the results
folder). The report stage is the ordered list of sections (stages/report.py)."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Callable

import matplotlib

matplotlib.use("Agg")
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.colors import ListedColormap  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

from pipeline.report.prose import prose  # noqa: E402
from pipeline.studies import statistics  # noqa: E402

if TYPE_CHECKING:  # type-only: keeps the runner and the config out of this module's code key
    from pipeline.engine.runner import Context

Render = Callable[[str], list[str]]


# One name per rule for L: the with/without tables compare L = 0 with the best encoded L (L >= 1, on
# validation); every deployed model (safety, export, timing, planning) uses the deployed L (on
# validation over the whole grid, L = 0 included).
BEST_ENCODED_L = "best encoded L (validation)"
DEPLOYED_L = "deployed L (validation)"
# per architecture / frequency mode, in every figure
COLOURS = {
    "searched": "tab:blue",
    "paper": "tab:purple",
    "learned": "tab:green",
}
# The paper's colours for a map's cells: blue TP, green TN, orange FP, red FN (the 2D and configuration-space maps)
OUTCOMES = (("TP", "tab:blue"), ("TN", "tab:green"), ("FP", "tab:orange"), ("FN", "tab:red"))
OUTCOME_CMAP = ListedColormap([c for _, c in OUTCOMES])
TRUTH_CMAP = ListedColormap(["tab:green", "tab:blue"])  # free, collision (as TN / TP)


def outcome(truth: np.ndarray, pred: np.ndarray) -> np.ndarray:
    """Index into OUTCOMES per cell: 0 TP, 1 TN, 2 FP, 3 FN."""
    return np.select([truth & pred, ~truth & ~pred, ~truth & pred], [0, 1, 2], 3)


def show_map(ax, cells: np.ndarray, cmap: ListedColormap, extent: tuple, aspect: str | None = None) -> None:
    """Draw a 2D map of class indices on `ax`, index i in `cmap`'s colour i (TRUTH_CMAP: the labels;
    OUTCOME_CMAP: `outcome`'s cells)."""
    ax.imshow(
        cells,
        origin="lower",
        extent=extent,
        cmap=cmap,
        vmin=0,
        vmax=cmap.N - 1,
        interpolation="nearest",
        aspect=aspect,
    )


def outcome_legend(fig) -> None:
    """Add the TP/TN/FP/FN colour legend below the figure `fig`."""
    fig.legend(
        handles=[Patch(color=c, label=n) for n, c in OUTCOMES], loc="lower center", ncol=4, frameon=False
    )


def write_table(df: pd.DataFrame, folder: Path, name: str, caption: str) -> str:
    """CSV and LaTeX files; returns the Markdown form for report.md (for an empty table, a sentence that
    says so: the CSV keeps the header)."""
    df.to_csv(folder / f"{name}.csv")
    (folder / f"{name}.tex").write_text(df.to_latex(caption=caption, label=f"tab:{name}"))
    return (
        f"*{caption}: no rows (nothing of this kind was built in this run).*"
        if df.empty
        else df.to_markdown()
    )


def engine_rule(train: dict) -> str:
    """The PyTorch engine's stopping rule in words, from the resolved train section
    (templates/engine_rule.md)."""
    return " ".join(line for line in prose("engine_rule", convergence=train["convergence"]) if line)


@dataclass(frozen=True)
class Study:
    """What several sections share, read and derived once by the report stage: the manifest of the
    labels, the searches' incumbents, train's runs and curves, their per-(model, L) summary and the
    per-model comparison (statistics.compare), and every upstream stage's stage.json."""

    ctx: Context
    manifest: dict
    incumbents: list[dict]
    runs: pd.DataFrame
    curves: dict
    summary: pd.DataFrame
    cmp: pd.DataFrame
    stages: dict[str, dict]

    @classmethod
    def load(cls, ctx: Context, deps: tuple[str, ...]) -> "Study":
        """Read generate's manifest, search's incumbents, train's runs and curves and each of `deps`'
        stage.json through the report stage's `ctx`, and derive the summary and comparison."""
        runs = pd.read_csv(ctx.input("train", "runs"))
        return cls(
            ctx,
            json.loads(ctx.input("generate", "manifest").read_text()),
            json.loads(ctx.input("search", "incumbents").read_text()),
            runs,
            json.loads(ctx.input("train", "curves").read_text()),
            statistics.summarise(runs),
            statistics.compare(runs, ctx.params.report.alpha),
            {s: ctx.record(s) for s in deps},
        )

    @property
    def alpha(self) -> float:
        """The report's significance level (report.alpha)."""
        return self.ctx.params.report.alpha

    def table(self, df: pd.DataFrame, name: str, caption: str) -> str:
        """Write one of the report's tables; returns its Markdown."""
        return write_table(df, self.ctx.out, name, caption)

    def figure(self, name: str) -> Path:
        """Where the report's figure `name` goes: <report folder>/<name>.png."""
        return self.ctx.output("figure", name)

    def train_rows(self) -> int:
        """The MLPs' training rows (the tables' row count)."""
        mlp = statistics.in_table(self.runs, "mlp")
        return int(self.runs[mlp].n_train_rows.median()) if mlp.any() else int(self.runs.n_train_rows.max())

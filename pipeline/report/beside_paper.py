"""The paper's own rows beside ours: the models trained with the paper's architectures (its Table 1 MLPs, its
networks) and our gradient-boosted trees against its best classical model, each arm's difference from
the paper's number with a 95 % interval over our repeats. The paper trained on 1,000,000 rows; a profile
with fewer rows measures the gap that its scale leaves, the `scale` profile the paper's rows at its scale."""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy import stats

from pipeline.learning import paper_results as paper
from pipeline.learning.families import FAMILIES
from pipeline.learning.paper_results import PROTOCOL
from pipeline.report.common import Render, Study
from pipeline.report.prose import prose
from pipeline.studies import statistics

TARGET_POINTS = 0.5  # the reproduction target: each arm within this many points of the paper's number


def counterpart(record) -> tuple[float, float, int] | None:
    """The paper's (without, with, best L) for one of compare's rows: its Table 1 MLPs and networks by
    name, our boosted trees by the paper's gradient boosting; None where the paper has no such row."""
    if record.architecture == "paper":
        row = paper.COMPARISON_MLP.get(statistics.base_name(record)) or paper.COMPARISON_NETS.get(
            record.model
        )
    elif FAMILIES[record.family].boosted:
        row = paper.COMPARISON_OTHER["gradient_boosting"]
    else:
        row = None
    return None if row is None or record.frequencies == "learned" else (row[0], row[1], row[3])


def _difference(ours: np.ndarray, theirs: float) -> tuple[float, float, float]:
    """(mean of ours - theirs, 95 % t-interval) in points; NaN bounds without spread or with one repeat."""
    d = 100 * (np.asarray(ours, float) - theirs)
    if len(d) < 2 or np.ptp(d) == 0:
        return float(d.mean()), float("nan"), float("nan")
    half = float(stats.t.ppf(0.975, len(d) - 1)) * float(d.std(ddof=1)) / np.sqrt(len(d))
    return float(d.mean()), float(d.mean()) - half, float(d.mean()) + half


def _within(low: float, high: float) -> str:
    """Whether an interval of a difference lies inside +-TARGET_POINTS."""
    if np.isnan(low):
        return "n/a"
    return "yes" if -TARGET_POINTS < low and high < TARGET_POINTS else "no"


def beside_table(runs: pd.DataFrame, cmp: pd.DataFrame) -> pd.DataFrame:
    """Per model with a paper counterpart: training rows and repeats, and for each arm (L = 0; the encoded
    L chosen on validation against the paper's best L) our mean test accuracy, the paper's, the
    difference in points with its 95 % interval over our repeats, and whether that interval lies within
    the target."""
    rows = {}
    for r in cmp.itertuples():
        ref = counterpart(r)
        if ref is None:
            continue
        of = runs[runs.model == r.model]
        out = {"training rows": int(of.n_train_rows.median()), "repeats": int(r.repeats)}
        for arm, L, theirs in (("without", 0, ref[0]), ("with", r.chosen_L, ref[1])):
            mean, low, high = _difference(of[of.L == L].test_accuracy.to_numpy(), theirs)
            out |= {
                f"{arm} (ours)": round(float(of[of.L == L].test_accuracy.mean()), 4),
                f"{arm} (paper)": theirs,
                f"{arm}: difference [points]": round(mean, 2),
                f"{arm}: 95% CI [points]": "n/a" if np.isnan(low) else f"[{low:+.2f}, {high:+.2f}]",
                f"{arm}: within {TARGET_POINTS} points": _within(low, high),
            }
        out |= {"L (ours, chosen on validation)": int(r.chosen_L), "best L (paper)": ref[2]}
        rows[r.model] = out
    return pd.DataFrame(rows)


def reached(table: pd.DataFrame) -> tuple[list[str], list[str]]:
    """(the models within the target on both arms, the others), from the table's verdict rows."""
    arms = [c for c in table.index if c.endswith(f"within {TARGET_POINTS} points")]
    within = [m for m in table.columns if all(table.loc[a, m] == "yes" for a in arms)]
    return within, [m for m in table.columns if m not in within]


def _values(table: pd.DataFrame, md: str) -> dict:
    """What templates/beside_paper.md states: the target, the row count, who reaches the paper, the table."""
    within, missed = reached(table)
    return {
        "target": TARGET_POINTS,
        "models": list(table.columns),
        "rows": int(table.loc["training rows"].max()) if not table.empty else 0,
        "paper_rows": PROTOCOL["generate.n_train"],
        "reached": within,
        "missed": missed,
        "table": md,
    }


def paragraph(table: pd.DataFrame) -> str:
    """The section's paragraph, its verdict computed from the table."""
    return next(line for line in prose("beside_paper", **_values(table, "")) if line.startswith("The models"))


def section(study: Study) -> Render:
    """Table beside_paper (our rows of the paper's architectures against its published numbers) and its
    text (templates/beside_paper.md)."""
    table = beside_table(study.runs, study.cmp)
    md = study.table(table, "beside_paper", "The paper's rows beside ours, with each difference")
    values = _values(table, md)
    return lambda prefix: prose("beside_paper", **values)

"""The study's numbers from train's runs, without plotting: means per (model, L), Welch's t-test, and per
model the comparison of L = 0 with the L chosen on validation (pipeline.learning.selection). A run's identity is
its record (family, architecture, frequencies, search L), never parsed back from its display name."""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy import stats

from pipeline.learning import selection
from pipeline.learning.families import FAMILIES
from pipeline.learning.names import IDENTITY, model_name

REPEATS_IDENTICAL = "n/a (repeats identical)"  # Welch's p text where no repeat differs


def search_L(value) -> int | None:
    """A record's search L: None for the fixed networks (NaN in a CSV)."""
    return None if pd.isna(value) else int(value)


def base_name(record) -> str:
    """The searched-architecture name a variant belongs to ('MLP3' for 'MLP3 (paper)', 'PT-MLP3' for
    'PT-MLP3 (learned freq.)'), from its record."""
    return model_name(record.family, search_L(record.search_L))


def model_order(record) -> tuple:
    """MLP0, MLP0 (paper), MLP1, ..., then GB3, KNN3, ...: family prefix, search L, ours before the paper's,
    fixed frequencies before learned."""
    fam = FAMILIES[record.family]
    return (
        fam.short,
        search_L(record.search_L) or 0,
        record.architecture == "paper" and not fam.encodes,
        record.frequencies == "learned",
    )


def in_table(df: pd.DataFrame, table: str) -> pd.Series:
    """Rows (of runs or of compare's table) of the families of one report table: 'mlp' (the paper's
    Tables 1-2), 'nets' (its Table 3, PyTorch networks) or 'other' (its Table 4)."""
    return df.family.map(lambda f: FAMILIES[f].table == table).astype(bool)


def summarise(runs: pd.DataFrame) -> pd.DataFrame:
    """Mean and std over repeats per (model, L), on the validation and the test split."""
    g = runs.groupby([*IDENTITY, "L"], sort=True, dropna=False)
    out = g.agg(
        val_accuracy_mean=("validation_accuracy", "mean"),
        accuracy_mean=("test_accuracy", "mean"),
        accuracy_std=("test_accuracy", "std"),
        fnr_mean=("false_negative_rate", "mean"),
        fpr_mean=("false_positive_rate", "mean"),
        train_accuracy_mean=("train_accuracy", "mean"),
        fit_seconds_mean=("fit_seconds", "mean"),
        predict_us_per_sample=("predict_us_per_sample", "mean"),
        repeats=("repeat", "count"),
    )
    return out.reset_index()


def welch(a: np.ndarray, b: np.ndarray) -> tuple[float, str]:
    """Two-sided Welch t-test of a against b: (p, text), p NaN with the reason where it is undefined."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    if len(a) < 2 or len(b) < 2:
        return float("nan"), "n/a (1 repeat)"
    # Equal repeats have no spread. Their float variance is round-off (~1e-33, from the mean of equal
    # values), which would make any difference in means look infinitely significant.
    sa, sb = (0.0 if np.ptp(x) == 0 else float(x.std(ddof=1)) for x in (a, b))
    if sa == 0 and sb == 0:
        return float("nan"), REPEATS_IDENTICAL
    p = float(stats.ttest_ind_from_stats(a.mean(), sa, len(a), b.mean(), sb, len(b), equal_var=False).pvalue)
    return p, f"{p:.2g}"


def compare(runs: pd.DataFrame, alpha: float) -> pd.DataFrame:
    """Per model: mean test accuracy at L = 0; the encoded L (L > 0) chosen on validation (selection.select), with its mean
    test accuracy, improvement % and Welch's t-test of its test repeats against L = 0's; the paper's way
    beside it (the L > 0 of best mean test accuracy); and the operating L over the whole grid (L = 0
    included) chosen on validation, with its test accuracy and error rates."""
    summary = summarise(runs)
    picked = selection.select(runs).set_index("model")
    rows = []
    for model, s in summary.groupby("model", sort=False):
        s = s.sort_values("L")  # ties go to the smaller L
        base = s[s.L == 0].iloc[0]
        enc = s[s.L > 0] if (s.L > 0).any() else s
        chosen = s[s.L == picked.loc[model, "chosen_L"]].iloc[0]
        test_best = enc.loc[enc.accuracy_mean.idxmax()]  # the paper's way, shown beside ours, never used
        operating = s[s.L == picked.loc[model, "operating_L"]].iloc[0]
        of = runs[runs.model == model]
        p, p_text = welch(of[of.L == chosen.L].test_accuracy, of[of.L == 0].test_accuracy)
        if p_text == REPEATS_IDENTICAL and not FAMILIES[base.family].seeded:
            p_text = "n/a (repeats identical: the model ignores the seed)"
        rows.append(
            {
                "model": model,
                "family": base.family,
                "architecture": base.architecture,
                "frequencies": base.frequencies,
                "search_L": search_L(base.search_L),
                "acc_L0": base.accuracy_mean,
                "chosen_L": int(chosen.L),
                "val_chosen": chosen.val_accuracy_mean,
                "acc_chosen": chosen.accuracy_mean,
                "improvement_pct": 100 * (chosen.accuracy_mean - base.accuracy_mean) / base.accuracy_mean,
                "p_value": p,
                "p_text": p_text + (" *" if p < alpha else ""),
                "significant": bool(p < alpha),
                "test_best_L": int(test_best.L),
                "acc_test_best": test_best.accuracy_mean,
                "improvement_test_best_pct": 100
                * (test_best.accuracy_mean - base.accuracy_mean)
                / base.accuracy_mean,
                "fnr_without": base.fnr_mean,
                "fnr_with": chosen.fnr_mean,
                "fpr_with": chosen.fpr_mean,
                "operating_L": int(operating.L),
                "val_operating": operating.val_accuracy_mean,
                "acc_operating": operating.accuracy_mean,
                "fnr_operating": operating.fnr_mean,
                "fpr_operating": operating.fpr_mean,
                "repeats": int(chosen.repeats),
            }
        )
    out = pd.DataFrame(rows)
    order = sorted(range(len(out)), key=lambda i: model_order(out.iloc[i]))
    return out.iloc[order].reset_index(drop=True)

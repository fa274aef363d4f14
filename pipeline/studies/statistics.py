"""The study's numbers from train's runs, without plotting: means per (model, L), the paired t-test over
repeats (repeat i of every L shares its seed and training rows), Welch's for independent samples, Holm's
correction, and per model the comparison of L = 0 with the L chosen on validation
(pipeline.learning.selection). A run's identity is its record (family, architecture, frequencies, search
L), never parsed back from its display name."""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy import stats

from pipeline.learning import selection
from pipeline.learning.families import FAMILIES
from pipeline.learning.names import IDENTITY, model_name

REPEATS_IDENTICAL = "n/a (repeats identical)"  # Welch's p text where no repeat differs
# the paired test's where its differences have no spread
DIFFERENCES_IDENTICAL = "n/a (every paired difference equal)"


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


def paired(a: pd.Series, b: pd.Series, confidence: float = 0.95) -> tuple[float, float, float, str]:
    """Two-sided paired t-test of a against b, matched on their index (the repeat): (p, low, high, text),
    low and high the `confidence` t-interval of the mean difference a - b. NaN with the reason where it is
    undefined: fewer than 2 pairs, or differences without spread (a constant difference, 0 included,
    has no standard error to test it with)."""
    d = (a - b).dropna().to_numpy(float)
    if len(d) < 2:
        return float("nan"), float("nan"), float("nan"), "n/a (1 repeat)"
    if np.ptp(d) < 1e-12:  # accuracies are counts over the test rows: equal differences, up to round-off
        return float("nan"), float("nan"), float("nan"), DIFFERENCES_IDENTICAL
    se = float(d.std(ddof=1)) / np.sqrt(len(d))
    p = float(2 * stats.t.sf(abs(d.mean()) / se, len(d) - 1))
    half = float(stats.t.ppf(0.5 + confidence / 2, len(d) - 1)) * se
    return p, float(d.mean()) - half, float(d.mean()) + half, f"{p:.2g}"


def contrast_interval(
    plus: list[np.ndarray], minus: list[np.ndarray], confidence: float = 0.95
) -> tuple[float, float, float]:
    """(estimate, low, high) of sum(means of `plus`) - sum(means of `minus`), independent samples:
    Welch's standard error and Welch-Satterthwaite degrees of freedom, two-sided `confidence`. NaN
    bounds where no sample has spread or one has a single value."""
    groups = [np.asarray(x, float) for x in (*plus, *minus)]
    estimate = float(sum(x.mean() for x in groups[: len(plus)]) - sum(x.mean() for x in groups[len(plus) :]))
    v = [0.0 if np.ptp(x) == 0 else float(x.var(ddof=1)) / len(x) for x in groups]
    if min(len(x) for x in groups) < 2 or sum(v) == 0:
        return estimate, float("nan"), float("nan")
    df = sum(v) ** 2 / sum(vi**2 / (len(x) - 1) for vi, x in zip(v, groups) if vi > 0)
    half = float(stats.t.ppf(0.5 + confidence / 2, df)) * float(np.sqrt(sum(v)))
    return estimate, estimate - half, estimate + half


def welch_interval(a: np.ndarray, b: np.ndarray, confidence: float = 0.95) -> tuple[float, float]:
    """Two-sided `confidence` interval of mean(a) - mean(b) (Welch's, as welch() tests it)."""
    return contrast_interval([a], [b], confidence)[1:]


def holm(p: pd.Series | np.ndarray) -> np.ndarray:
    """Holm's step-down adjusted p-values of one family of tests (a table's): the k-th smallest of m
    p-values becomes max over j <= k of min(1, (m - j + 1) p_(j)). NaN (no test) stays NaN and is not
    counted in m."""
    p = np.asarray(p, float)
    out = np.full(p.shape, np.nan)
    tested = np.flatnonzero(~np.isnan(p))
    order = tested[np.argsort(p[tested], kind="stable")]
    m = len(order)
    running = 0.0
    for k, i in enumerate(order):
        running = max(running, min(1.0, (m - k) * p[i]))
        out[i] = running
    return out


def corrected(cmp: pd.DataFrame, alpha: float) -> pd.DataFrame:
    """`cmp`'s rows (one table's: Holm's family) with `p_holm` and `significant_holm` (p_holm < alpha)."""
    p_holm = holm(cmp.p_value.to_numpy())
    return cmp.assign(p_holm=p_holm, significant_holm=p_holm < alpha)


def compare(runs: pd.DataFrame, alpha: float) -> pd.DataFrame:
    """Per model: mean test accuracy at L = 0; the encoded L (L > 0) chosen on validation (selection.select),
    with its mean
    test accuracy, its gain in points with the 95 % paired t-interval, and the paired t-test of its test
    repeats against L = 0's, repeat i with repeat i (uncorrected: `corrected` applies Holm within a table);
    the paper's way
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
        with_, without = (of[of.L == L].set_index("repeat").test_accuracy for L in (chosen.L, 0))
        p, low, high, p_text = paired(with_, without)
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
                "gain_points": 100 * (chosen.accuracy_mean - base.accuracy_mean),
                "ci_low_points": 100 * low,
                "ci_high_points": 100 * high,
                "p_value": p,
                "p_text": p_text + (" *" if p < alpha else ""),
                "significant": bool(p < alpha),
                "test_best_L": int(test_best.L),
                "acc_test_best": test_best.accuracy_mean,
                "gain_test_best_points": 100 * (test_best.accuracy_mean - base.accuracy_mean),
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

"""The study's statistics against independent references: the paired and Welch's t-tests against scipy's
own, and the
sample-size study's power-law fit against a least-squares solution computed another way."""

import numpy as np
import pandas as pd
import pytest
from scipy import optimize, stats

from pipeline.studies import sample_size, statistics


@pytest.mark.parametrize(
    "n_a,n_b,spread_a,spread_b,shift",
    [
        (3, 3, 0.01, 0.01, 0.005),
        (4, 7, 0.002, 0.02, 0.01),
        (10, 2, 0.03, 0.001, -0.02),
        (5, 5, 0.01, 0.01, 0),
    ],
)
def test_welch_matches_scipy(n_a, n_b, spread_a, spread_b, shift):
    """p of statistics.welch against scipy.stats.ttest_ind(equal_var=False) on the raw repeats, to 1e-12,
    unequal sizes and spreads included; the text is that p to 2 significant digits."""
    rng = np.random.default_rng(n_a * 100 + n_b)
    a = 0.9 + shift + rng.normal(0, spread_a, n_a)
    b = 0.9 + rng.normal(0, spread_b, n_b)
    p, text = statistics.welch(a, b)
    want = stats.ttest_ind(a, b, equal_var=False).pvalue
    assert p == pytest.approx(want, rel=1e-12, abs=1e-300) and text == f"{want:.2g}"
    assert 0 < p < 1 and statistics.welch(b, a)[0] == pytest.approx(p, rel=1e-12)  # two-sided


def test_welch_na_cases():
    """Fewer than 2 repeats on either side, or no spread on both: NaN with the reason, never a number."""
    for a, b in (([0.9], [0.8, 0.85]), ([0.8, 0.85], [0.9]), ([], [0.8, 0.85]), ([0.9], [0.8])):
        p, text = statistics.welch(a, b)
        assert np.isnan(p) and text == "n/a (1 repeat)", (a, b)
    p, text = statistics.welch([0.91, 0.91], [0.9] * 5)
    assert np.isnan(p) and text == statistics.REPEATS_IDENTICAL


@pytest.mark.parametrize("n,shift,spread", [(3, 0.004, 0.002), (10, 0.001, 0.003), (10, -0.01, 0.001)])
def test_paired_matches_scipy(n, shift, spread):
    """statistics.paired against scipy.stats.ttest_rel and its confidence interval, to 1e-12, with the
    pairs given in another order on one side (they are matched by index, the repeat, not by position)."""
    rng = np.random.default_rng(n)
    common = 0.9 + rng.normal(0, 0.02, n)  # repeat-to-repeat variation both sides share: pairing removes it
    a = pd.Series(common + shift + rng.normal(0, spread, n))
    b = pd.Series(common + rng.normal(0, spread, n))
    p, low, high, text = statistics.paired(a, b.iloc[::-1])
    want = stats.ttest_rel(a, b)
    ci = want.confidence_interval(0.95)
    assert p == pytest.approx(want.pvalue, rel=1e-12) and text == f"{want.pvalue:.2g}"
    assert (low, high) == pytest.approx((ci.low, ci.high), rel=1e-12)
    assert p < stats.ttest_ind(a, b, equal_var=False).pvalue  # the shared variation no longer hides the shift


def test_paired_na_cases():
    """One pair, or differences without spread (0 included): NaN with the reason, never a number."""
    p, *_, text = statistics.paired(pd.Series([0.9]), pd.Series([0.8]))
    assert np.isnan(p) and text == "n/a (1 repeat)"
    a = pd.Series([5421 / 5714, 5400 / 5714, 5433 / 5714])
    counts = pd.Series([281, 285, 290]) / 400, pd.Series([272, 276, 281]) / 400  # 9 of 400 test rows each
    assert np.ptp(counts[0] - counts[1]) > 0  # in floats the equal differences differ in a last bit
    p, *_, text = statistics.paired(*counts)
    assert np.isnan(p) and text == statistics.DIFFERENCES_IDENTICAL
    for b in (a, a - 0.01):  # equal, and a constant shift: float round-off would fake a tiny p
        p, low, high, text = statistics.paired(a, b)
        assert np.isnan([p, low, high]).all() and text == statistics.DIFFERENCES_IDENTICAL


def _power_law_reference(n, acc):
    """Least squares by variable projection: for a fixed exponent c, a and b are a linear least-squares
    solution (np.linalg.lstsq); the residual is then minimised over c on a grid of 0.0005 in [0.001, 2] and
    refined by a bounded scalar search between the grid's neighbours."""

    def solve(c):
        design = np.column_stack([np.ones_like(n), -(n**-c)])
        (a, b), *_ = np.linalg.lstsq(design, acc, rcond=None)
        return a, b, float(np.sum((design @ [a, b] - acc) ** 2))

    grid = np.linspace(1e-3, 2, 4001)
    i = int(np.argmin([solve(c)[2] for c in grid]))
    c = optimize.minimize_scalar(
        lambda c: solve(c)[2],
        bounds=(grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]),
        method="bounded",
        options={"xatol": 1e-12},
    ).x
    a, b, rss = solve(c)
    return {"a": a, "b": b, "c": c, "rmse": np.sqrt(rss / len(n))}


@pytest.mark.parametrize("seed", range(3))
def test_power_law_fit_is_the_least_squares_solution(seed):
    """Noisy accuracies of a saturating curve (the optimum inside the bounds): curve_fit's a, b, c and
    rmse equal the variable-projection solution."""
    n = np.array([1e3, 2e3, 5e3, 1e4, 2e4, 5e4, 1e5])
    acc = sample_size.power_law(n, 0.97, 0.8, 0.45) + np.random.default_rng(seed).normal(0, 0.002, len(n))
    got, want = sample_size.fit_power_law(n, acc), _power_law_reference(n, acc)
    assert 0 < want["a"] < 1 and want["b"] > 0 and 0.001 < want["c"] < 2  # interior: no bound binds
    assert got["rmse"] == pytest.approx(want["rmse"], rel=1e-6)
    assert got["a"] == pytest.approx(want["a"], abs=1e-5) and got["c"] == pytest.approx(want["c"], abs=1e-4)
    assert got["b"] == pytest.approx(want["b"], rel=1e-3)
    assert got["rmse"] == pytest.approx(
        np.sqrt(np.mean((sample_size.power_law(n, got["a"], got["b"], got["c"]) - acc) ** 2)), rel=1e-12
    )


def test_power_law_fit_at_its_bounds_and_failing():
    """Accuracy falling with the rows: b >= 0 binds, and the best curve is the constant mean (the least-
    squares fit among non-decreasing curves of a decreasing sequence), its rmse the population std. A NaN
    accuracy: no fit (None), never an extrapolation."""
    n = np.array([1e3, 2e3, 5e3, 1e4, 2e4, 5e4, 1e5])
    acc = np.linspace(0.95, 0.9, len(n))
    got = sample_size.fit_power_law(n, acc)
    assert got["a"] == pytest.approx(acc.mean(), abs=1e-9) and got["rmse"] == pytest.approx(
        acc.std(), rel=1e-8
    )
    assert np.abs(got["b"] * n ** -got["c"]).max() < 1e-8
    assert sample_size.fit_power_law(n, np.r_[acc[:-1], np.nan]) is None


def test_rates_against_counts_by_hand():
    """metrics.rates against a loop over the rows: FN = collisions called free / collisions, FP = free
    configurations called colliding / free ones; NaN where a class is absent."""
    from pipeline.labelling.metrics import rates

    rng = np.random.default_rng(5)
    truth, pred = rng.random(500) < 0.3, rng.random(500) < 0.6
    fn = sum(t and not p for t, p in zip(truth, pred)) / sum(truth)
    fp = sum(p and not t for t, p in zip(truth, pred)) / sum(not t for t in truth)
    acc = sum(t == p for t, p in zip(truth, pred)) / len(truth)
    r = rates(truth, pred)
    assert r == {
        "accuracy": pytest.approx(acc),
        "false_negative_rate": pytest.approx(fn),
        "false_positive_rate": pytest.approx(fp),
    }
    assert np.isnan(rates(np.zeros(3, bool), np.ones(3, bool))["false_negative_rate"])


def test_holm_against_the_step_down_rule():
    """Holm's adjusted p at most alpha exactly where the step-down procedure rejects at alpha (reject the
    k-th smallest while p_(j) <= alpha / (m - j + 1) for every j <= k), for random families with NaN
    (untested) entries, at many alphas; never below the raw p, never above 1."""
    rng = np.random.default_rng(0)
    for _ in range(200):
        m = int(rng.integers(1, 9))
        p = rng.uniform(0, 0.2, m) ** rng.uniform(0.5, 3)
        p[rng.random(m) < 0.2] = np.nan
        adjusted = statistics.holm(p)
        tested = [i for i in range(m) if not np.isnan(p[i])]
        assert np.isnan(adjusted[[i for i in range(m) if i not in tested]]).all()
        ranked = sorted(tested, key=lambda i: p[i])
        for alpha in (0.001, 0.01, 0.05, 0.1):
            rejected = set()
            for j, i in enumerate(ranked):
                if p[i] > alpha / (len(ranked) - j):
                    break
                rejected.add(i)
            assert {i for i in tested if adjusted[i] < alpha} == {
                i for i in rejected if p[i] * (len(ranked)) != alpha
            }
        assert all(p[i] <= adjusted[i] <= 1 for i in tested)


def test_welch_interval_matches_scipy():
    rng = np.random.default_rng(3)
    for n_a, n_b in ((3, 3), (3, 10), (7, 4)):
        a, b = rng.normal(0.9, 0.01, n_a), rng.normal(0.88, 0.03, n_b)
        ci = stats.ttest_ind(a, b, equal_var=False).confidence_interval(0.95)
        assert statistics.welch_interval(a, b) == pytest.approx((ci.low, ci.high), rel=1e-10)
    assert np.isnan(statistics.welch_interval([0.9] * 3, [0.8] * 3)).all()

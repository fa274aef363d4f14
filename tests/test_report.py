"""The report built from a small fixture of metrics (no training), checked against scipy and by hand."""

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from pipeline import report


@pytest.fixture
def runs():
    rng = np.random.default_rng(0)
    rows = []
    truth = {("MLP3", "mlp", 3): [0.90, 0.95, 0.93], ("GB3", "gradient_boosting", 3): [0.97, 0.96, 0.965]}
    for (model, family, sL), means in truth.items():
        for L, m in zip([0, 1, 2], means):
            for r in range(4):
                acc = m + rng.normal(0, 0.003)
                rows.append({"model": model, "family": family, "search_L": sL, "L": L, "repeat": r, "seed": r, "test_accuracy": acc,
                             "false_negative_rate": 1 - acc, "false_positive_rate": 0.5 * (1 - acc), "train_accuracy": acc + 0.01,
                             "fit_seconds": 1.0, "predict_seconds": 0.01, "predict_us_per_sample": 2.0, "width": 6 * (1 + 2 * L), "n_train_rows": 100})
    return pd.DataFrame(rows)


def test_compare_best_L_improvement_and_welch(runs):
    cmp = report.compare(runs, alpha=0.05).set_index("model")
    mlp = cmp.loc["MLP3"]
    base = runs[(runs.model == "MLP3") & (runs.L == 0)].test_accuracy
    best = runs[(runs.model == "MLP3") & (runs.L == 1)].test_accuracy
    assert mlp.best_L == 1
    assert mlp.acc_L0 == pytest.approx(base.mean()) and mlp.acc_best == pytest.approx(best.mean())
    assert mlp.improvement_pct == pytest.approx(100 * (best.mean() - base.mean()) / base.mean())
    assert mlp.p_value == pytest.approx(stats.ttest_ind(best, base, equal_var=False).pvalue)
    assert mlp.significant
    gb = cmp.loc["GB3"]
    assert gb.best_L == 2 and gb.improvement_pct < 0  # encoding hurts GB in this fixture: reported as negative
    assert list(cmp.index) == ["GB3", "MLP3"]


def test_tables_carry_paper_rows(runs, tmp_path):
    cmp = report.compare(runs, 0.05)
    from pipeline import paper_results

    table = report.comparison_table(cmp, ("mlp",), paper_results.COMPARISON_MLP)
    assert list(table.columns) == ["MLP3"]
    assert table.loc["with (paper)", "MLP3"] == 0.9626 and table.loc["best L (paper)", "MLP3"] == 3
    other = report.comparison_table(cmp, ("gradient_boosting",), paper_results.COMPARISON_OTHER)
    assert other.loc["without (paper)", "GB3"] == 0.9763
    md = report.write_table(table, tmp_path, "comparison-mlp", "caption")
    assert "with (paper)" in md and (tmp_path / "comparison-mlp.csv").exists()
    assert "\\caption{caption}" in (tmp_path / "comparison-mlp.tex").read_text()


def test_architecture_table_and_figures(runs, tmp_path):
    incumbents = [{"family": "mlp", "L": 3, "val_accuracy": 0.9, "config": {"classifier:hidden_layer_depth": 2, "classifier:num_nodes_per_layer": 64, "classifier:activation": "tanh"}}]
    arch = report.architecture_table(incumbents)
    assert arch["MLP3"].tolist()[:5] == [3, 64, 64, "-", "tanh"]
    assert arch.loc["N1 (paper)", "MLP3"] == 51 and arch.loc["f_a (paper)", "MLP3"] == "relu"
    summary = report.summarise(runs)
    report.plot_accuracy(summary, ["MLP3", "GB3"], tmp_path / "acc.png", "t")
    report.plot_safety(report.compare(runs, 0.05), {"accuracy": 0.9, "false_negative_rate": 0.05}, tmp_path / "safety.png")
    assert (tmp_path / "acc.png").stat().st_size > 10_000 and (tmp_path / "safety.png").stat().st_size > 10_000


def test_identical_repeats_have_no_p_value(runs):
    flat = runs.copy()
    flat.loc[flat.model == "GB3", "test_accuracy"] = flat[flat.model == "GB3"].L.map({0: 0.9, 1: 0.91, 2: 0.92})
    gb = report.compare(flat, 0.05).set_index("model").loc["GB3"]
    assert gb.p_text == "n/a (repeats identical)" and not gb.significant and gb.best_L == 2

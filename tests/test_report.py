"""The report built from a small fixture of metrics (no training), checked against scipy and by hand:
choices on the validation split, accuracies from the test split, the p-value guard."""

import subprocess
import sys

import matplotlib.colors
import numpy as np
import pandas as pd
import pytest
from scipy import stats

from pipeline.engine.config import load_params
from pipeline.learning import paper_results
from pipeline.report import (
    architectures,
    common,
    comparison,
    convergence,
    findings,
    frequencies,
    header,
    samplesize,
    summary,
    synthetic,
    two_reports,
)
from pipeline.report import safety as safety_section
from pipeline.report import timing as timing_section
from pipeline.studies import statistics
from tests.conftest import ROOT
from tests.figures import closed_figures, colour_pixels, png_pixels

# per model: (family, architecture, search L) -> validation means and test means at L = 0, 1, 2.
# Validation and test disagree on MLP3's best L on purpose: validation picks 2, test would pick 1.
TRUTH = {
    "MLP3": (("mlp", "searched", 3), [0.90, 0.93, 0.95], [0.90, 0.95, 0.93]),
    "MLP3 (paper)": (("mlp", "paper", 3), [0.91, 0.92, 0.90], [0.91, 0.93, 0.92]),
    "GB3": (("gradient_boosting", "searched", 3), [0.97, 0.96, 0.965], [0.97, 0.96, 0.965]),
}


@pytest.fixture
def runs():
    rng = np.random.default_rng(0)
    rows = []
    for model, ((family, arch, sL), val, test) in TRUTH.items():
        for L, v, t in zip([0, 1, 2], val, test):
            for r in range(4):
                acc = t + rng.normal(0, 0.003)
                rows.append(
                    {
                        "model": model,
                        "family": family,
                        "architecture": arch,
                        "frequencies": "fixed",
                        "search_L": sL,
                        "L": L,
                        "repeat": r,
                        "seed": r,
                        "validation_accuracy": v + rng.normal(0, 0.001),
                        "test_accuracy": acc,
                        "false_negative_rate": 1 - acc,
                        "false_positive_rate": 0.5 * (1 - acc),
                        "train_accuracy": acc + 0.01,
                        "n_iter": 10,
                        "fit_seconds": 1.0,
                        "predict_seconds": 0.01,
                        "predict_us_per_sample": 2.0,
                        "width": 6 * (1 + 2 * L),
                        "n_train_rows": 100,
                    }
                )
    return pd.DataFrame(rows)


def test_L_is_chosen_on_validation_and_reported_on_test(runs):
    cmp = statistics.compare(runs, alpha=0.05).set_index("model")
    mlp = cmp.loc["MLP3"]
    of = runs[runs.model == "MLP3"]
    base, at2, at1 = (of[of.L == L].set_index("repeat").test_accuracy for L in (0, 2, 1))
    assert mlp.chosen_L == 2 and mlp.test_best_L == 1  # validation's choice, and the paper's way beside it
    assert mlp.acc_chosen == pytest.approx(at2.mean()) and mlp.acc_test_best == pytest.approx(at1.mean())
    assert mlp.acc_L0 == pytest.approx(base.mean())
    assert mlp.gain_points == pytest.approx(100 * (at2.mean() - base.mean()))
    paired = stats.ttest_rel(at2, base)  # the chosen L's test repeats, repeat i against repeat i
    assert mlp.p_value == pytest.approx(paired.pvalue, rel=1e-9)
    assert mlp.p_value != pytest.approx(stats.ttest_ind(at2, base, equal_var=False).pvalue, rel=1e-3)
    ci = paired.confidence_interval(0.95)
    assert (mlp.ci_low_points, mlp.ci_high_points) == pytest.approx((100 * ci.low, 100 * ci.high), rel=1e-9)
    assert mlp.significant and mlp.p_text.endswith(" *")
    gb = cmp.loc["GB3"]
    assert gb.chosen_L == 2 and gb.gain_points < 0  # encoding hurts GB in this fixture: reported as negative
    assert gb.operating_L == 0 and gb.acc_operating == pytest.approx(
        runs[(runs.model == "GB3") & (runs.L == 0)].test_accuracy.mean()
    )
    assert list(cmp.index) == ["GB3", "MLP3", "MLP3 (paper)"]


def test_identical_repeats_read_na_not_a_tiny_p_value():
    """5421/5714 three times against 5400/5714 three times: the float std of equal values is ~1e-16,
    which scipy turns into p ~ 1e-28; there is no spread to test."""
    a, b = [5421 / 5714] * 3, [5400 / 5714] * 3
    p, text = statistics.welch(a, b)
    assert np.isnan(p) and text == statistics.REPEATS_IDENTICAL
    p, text = statistics.welch(a, [0.94, 0.95, 0.96])  # one group varies: the test is defined
    assert p == pytest.approx(stats.ttest_ind_from_stats(a[0], 0, 3, 0.95, 0.01, 3, equal_var=False).pvalue)
    assert statistics.welch([0.9], [0.8, 0.85])[1] == "n/a (1 repeat)"


def test_alpha_marks_and_counts(runs):
    strict = statistics.compare(runs, alpha=1e-300)
    assert not strict.significant.any() and not any(t.endswith("*") for t in strict.p_text)
    loose = statistics.corrected(statistics.compare(runs, alpha=0.05), 0.05)
    text = comparison.significance_sentence(loose, 0.05)
    gains = int((loose.significant_holm & (loose.gain_points > 0)).sum())
    raw = int((loose.significant & (loose.gain_points > 0)).sum())
    down = int((loose.significant & (loose.gain_points < 0)).sum())
    assert (
        gains >= 1
        and f"of {len(loose)} models significantly" in text
        and f"raises the test accuracy of {gains} " in text
        and f"before the correction {raw} up, {down} down" in text
    )
    assert (loose.p_holm >= loose.p_value).all()  # a correction never lowers a p-value


def test_tables_carry_paper_rows(runs, tmp_path):
    cmp = statistics.corrected(statistics.compare(runs, 0.05), 0.05)
    table = comparison.comparison_table(cmp[statistics.in_table(cmp, "mlp")], paper_results.COMPARISON_MLP)
    assert list(table.columns) == ["MLP3", "MLP3 (paper)"]
    assert (
        table.loc["best encoded L (validation)", "MLP3"] == 2
        and table.loc["best L (best test mean)", "MLP3"] == 1
    )
    assert table.loc["with (paper)", "MLP3"] == 0.9626 and table.loc["with (paper)", "MLP3 (paper)"] == 0.9626
    assert table.loc["gain [points] (paper)", "MLP3"] == round(100 * (0.9626 - 0.9501), 2)
    other = comparison.comparison_table(
        cmp[cmp.family == "gradient_boosting"], paper_results.COMPARISON_OTHER
    )
    assert other.loc["without (paper)", "GB3"] == 0.9763
    md = common.write_table(table, tmp_path, "comparison-mlp", "caption")
    assert "with (paper)" in md and (tmp_path / "comparison-mlp.csv").exists()
    assert "\\caption{caption}" in (tmp_path / "comparison-mlp.tex").read_text()
    safety = safety_section.safety_table(
        cmp, {"accuracy": 0.93, "false_negative_rate": 0.001, "false_positive_rate": 0.13}
    )
    assert safety.index[0] == "GB3" and safety.loc["GB3", common.DEPLOYED_L] == 0  # ranked on validation


def test_architecture_table():
    incumbents = [
        {
            "family": "mlp",
            "L": 3,
            "holdout_accuracy": 0.9,
            "config": {
                "classifier:hidden_layer_depth": 2,
                "classifier:num_nodes_per_layer": 64,
                "classifier:activation": "tanh",
            },
        }
    ]
    arch = architectures.architecture_table(incumbents)
    assert arch["MLP3"].tolist()[:5] == [3, 64, 64, "-", "tanh"]
    assert arch.loc["N1 (paper)", "MLP3"] == 51 and arch.loc["f_a (paper)", "MLP3"] == "relu"


def _by_hand(runs):
    """Per (model, L) from the runs alone: mean and std (ddof 1) of test accuracy, mean validation accuracy
    and FN rate; per model the L > 0 and the L of the whole grid of best mean validation accuracy."""
    g = runs.groupby(["model", "L"])
    stats_ = pd.DataFrame(
        {
            "acc": g.test_accuracy.mean(),
            "std": g.test_accuracy.std(ddof=1),
            "val": g.validation_accuracy.mean(),
            "fnr": g.false_negative_rate.mean(),
        }
    )
    chosen, operating = {}, {}
    for model, m in stats_.groupby(level="model"):
        val = m.droplevel("model").val
        chosen[model] = int(val[val.index > 0].idxmax())
        operating[model] = int(val.idxmax())
    return stats_, chosen, operating


def test_accuracy_figure_plots_the_runs(runs, tmp_path, monkeypatch):
    """One panel per searched architecture (GB3; MLP3 with the paper's MLP3 beside it): each curve's points
    and error bars are the runs' mean and std of test accuracy per L, its dashed line the L = 0 mean, its
    star the L chosen on validation; the PNG is the figure's size and shows both MLP colours."""
    from pipeline.report.common import COLOURS

    cmp = statistics.compare(runs, 0.05)
    figures = closed_figures(monkeypatch)
    comparison.plot_accuracy(
        statistics.summarise(runs), cmp, ["MLP3", "MLP3 (paper)", "GB3"], tmp_path / "acc.png", "t"
    )
    (fig,) = figures
    stats_, chosen, _ = _by_hand(runs)
    assert chosen == {"GB3": 2, "MLP3": 2, "MLP3 (paper)": 1}  # the fixture's validation truth
    panels = {"GB3": [("GB3", "searched")], "MLP3": [("MLP3", "searched"), ("MLP3 (paper)", "paper")]}
    assert [ax.get_title() for ax in fig.axes] == list(panels) and fig._suptitle.get_text() == "t"
    for ax, curves in zip(fig.axes, panels.values()):
        assert len(ax.containers) == len(curves)
        for container, (model, colour) in zip(ax.containers, curves):
            m = stats_.loc[model]
            line, _, (bars,) = container.lines
            assert line.get_color() == COLOURS[colour]
            np.testing.assert_array_equal(line.get_xdata(), m.index)
            np.testing.assert_allclose(np.asarray(line.get_ydata(), float), m.acc, rtol=0, atol=1e-12)
            ends = np.array(bars.get_segments())[:, :, 1]  # each bar: (mean - std, mean + std)
            np.testing.assert_allclose(ends, np.c_[m.acc - m["std"], m.acc + m["std"]], rtol=0, atol=1e-12)
            drawn = [ln for ln in ax.lines if ln.get_color() == COLOURS[colour] and len(ln.get_xdata())]
            (level,) = [ln for ln in drawn if ln.get_linestyle() == "--"]
            np.testing.assert_allclose(level.get_ydata(), [m.acc[0]] * 2, rtol=0, atol=1e-12)
            (star,) = [ln for ln in drawn if ln.get_marker() == "*"]
            assert list(star.get_xdata()) == [chosen[model]]
            np.testing.assert_allclose(star.get_ydata(), [m.acc[chosen[model]]], rtol=0, atol=1e-12)
    rgb = png_pixels(tmp_path / "acc.png", (8.4, 3.2))  # 2 panels in a row of 4.2 x 3.2 in
    assert colour_pixels(rgb, COLOURS["searched"]) >= 100 and colour_pixels(rgb, COLOURS["paper"]) >= 100


def test_safety_figure_plots_each_model_at_its_operating_L(runs, tmp_path, monkeypatch):
    """One point per model at (mean FN rate, mean test accuracy) of its operating L (the whole grid's best
    validation mean), coloured by table and architecture, named beside it; FCL's simplified model apart."""
    from pipeline.report.common import COLOURS

    cmp = statistics.compare(runs, 0.05)
    figures = closed_figures(monkeypatch)
    safety_section.plot_safety(cmp, {"accuracy": 0.9, "false_negative_rate": 0.05}, tmp_path / "safety.png")
    (fig,) = figures
    (ax,) = fig.axes
    stats_, _, operating = _by_hand(runs)
    assert operating == {"GB3": 0, "MLP3": 2, "MLP3 (paper)": 1}
    colours = {"GB3": "tab:orange", "MLP3": COLOURS["searched"], "MLP3 (paper)": COLOURS["paper"]}
    points = {t.get_text(): t.xy for t in ax.texts}
    assert sorted(points) == sorted([*colours, "FCL simplified"])
    assert len(ax.collections) == len(points)
    for collection in ax.collections:
        (xy,) = collection.get_offsets()
        (name,) = [n for n, at in points.items() if np.allclose(at, xy, rtol=0, atol=1e-12)]
        if name == "FCL simplified":
            assert tuple(xy) == (0.05, 0.9)
            want_colour = "tab:gray"
        else:
            m = stats_.loc[(name, operating[name])]
            np.testing.assert_allclose(xy, [m.fnr, m.acc], rtol=0, atol=1e-12)
            want_colour = colours[name]
        np.testing.assert_allclose(collection.get_facecolor()[0, :3], matplotlib.colors.to_rgb(want_colour))
    rgb = png_pixels(tmp_path / "safety.png", (6, 4))
    for colour in colours.values():
        assert colour_pixels(rgb, colour) >= 20, colour


def test_learned_against_fixed_frequencies():
    """Learned and fixed frequencies compared each at its own validation-chosen L, with Welch's test of
    their test repeats there; a clear gain reads as help, a null one as a negative result."""
    rng = np.random.default_rng(1)

    def rows(model, freq, val, test):
        return [
            {
                "model": model,
                "family": "mlp_torch",
                "architecture": "paper",
                "frequencies": freq,
                "search_L": 3,
                "L": L,
                "repeat": r,
                "seed": r,
                "validation_accuracy": v,
                "test_accuracy": t + rng.normal(0, 0.002),
                "false_negative_rate": 0.1,
                "false_positive_rate": 0.1,
                "train_accuracy": 0.9,
                "n_iter": 5,
                "fit_seconds": 1.0,
                "predict_seconds": 0.01,
                "predict_us_per_sample": 2.0,
                "width": 6 * (1 + 2 * L),
                "n_train_rows": 100,
            }
            for L, v, t in zip([0, 1, 2], val, test)
            for r in range(4)
        ]

    for learned_test, helps in (([0.90, 0.91, 0.96], True), ([0.90, 0.94, 0.92], False)):
        runs = pd.DataFrame(
            rows("PT-MLP3", "fixed", [0.9, 0.95, 0.93], [0.90, 0.94, 0.92])
            + rows("PT-MLP3 (learned freq.)", "learned", [0.9, 0.91, 0.96], learned_test)
        )
        cmp = statistics.compare(runs, 0.05)
        table = frequencies.frequency_table(cmp, runs, 0.05)
        col = table["PT-MLP3"]
        assert (
            col["fixed: best encoded L (validation)"] == 1
            and col["learned: best encoded L (validation)"] == 2
        )
        learned, fixed = (runs[runs.model == m] for m in ("PT-MLP3 (learned freq.)", "PT-MLP3"))
        p = []
        for label, L_learned in (("same L", 1), ("each at its own L", 2)):
            a, b = learned[learned.L == L_learned].test_accuracy, fixed[fixed.L == 1].test_accuracy
            test = stats.ttest_rel(a, b)  # both sorted by repeat: pairs repeat i with repeat i
            ci = test.confidence_interval(0.95)
            assert col[f"{label}: learned - fixed [points]"] == round(100 * (a.mean() - b.mean()), 2)
            assert col[f"{label}: 95% CI [points]"] == f"[{100 * ci.low:+.2f}, {100 * ci.high:+.2f}]"
            assert col[f"{label}: p (paired t)"] == f"{test.pvalue:.2g}"
            p.append(test.pvalue)
        holm = [min(1, 2 * min(p)), max(min(1, 2 * min(p)), max(p))]  # Holm for two tests, by hand
        for label, q in zip(("same L", "each at its own L"), holm if p[0] <= p[1] else holm[::-1]):
            assert col[f"{label}: p (Holm)"].removesuffix(" *") == f"{q:.2g}"
        sentence = frequencies.frequency_sentence(table, 0.05)
        assert sentence.startswith(
            "Learned frequencies help" if helps else "Learned frequencies do not help here"
        )


def test_synthetic_sentence_and_table_match_scipy_and_the_paper():
    rng = np.random.default_rng(1)
    raw, enc = 0.90 + rng.normal(0, 0.004, 5), 0.99 + rng.normal(0, 0.001, 5)
    runs = pd.DataFrame(
        {
            "input": ["raw"] * 5 + ["encoded"] * 5,
            "L": [0] * 5 + [5] * 5,
            "repeat": list(range(5)) * 2,
            "test_accuracy": np.r_[raw, enc],
            "train_accuracy": np.r_[raw, enc] + 0.01,
        }
    )
    p = stats.ttest_ind(enc, raw, equal_var=False).pvalue
    text = synthetic.synthetic_sentence(runs, alpha=0.05)
    assert f"{raw.mean():.4f}" in text and f"{enc.mean():.4f}" in text and f"p = {p:.2g}, significant" in text
    assert f"{100 * (enc.mean() - raw.mean()):+.2f} points" in text and "0.8899 against 0.9919" in text
    table = synthetic.synthetic_table(runs, {"raw": 2, "encoded": 22})
    assert (
        table.loc["encoded", "inputs"] == 22
        and table.loc["raw", "paper"] == paper_results.SYNTHETIC_ACCURACY[0]
    )
    assert table.loc["raw", "std"] == round(raw.std(ddof=1), 4)


@pytest.mark.parametrize("gain_small,gain_large,word", [(0.01, 0.03, "grows"), (0.03, 0.01, "shrinks")])
def test_sample_size_sentences_say_whether_the_gain_grows(gain_small, gain_large, word):
    rows = []
    for L, gains in ((0, (0, 0)), (2, (gain_small, gain_large))):
        for n, g, gap in zip((1000, 10000), gains, (0.05, 0.01)):
            rows.append({"L": L, "n_train": n, "test_mean": 0.9 + g, "gap_mean": gap})
    fit = {
        "best_L": 2,
        "reference_model": "MLP1 (paper)",
        "target": 1_000_000,
        "fits": {"0": None, "2": {"a": 0.95, "b": 1.0, "c": 0.5, "rmse": 0.001, "at_target": 0.949}},
    }
    lines = samplesize.sample_size_sentences(pd.DataFrame(rows), fit)
    assert (
        "5.00 points at L = 0" not in lines[0]
        and "1.00 points at L = 0" in lines[0]
        and "1.41 points at 100,000" in lines[0]
    )
    assert (
        f"{100 * gain_small:+.2f} points at 1,000 rows and {100 * gain_large:+.2f} points at 10,000: it {word}"
        in lines[1]
    )
    assert "did not converge" in lines[2] and "0.9490 at 1,000,000 rows (100x beyond the data" in lines[3]


ENGINES = {"model": "onnx", "exact": "coal", "spheres": "numpy", "cascade": "compiled + coal"}


def _ids(c) -> dict:
    """timing.csv's id columns of a fixture's checker: a model's name, (fcl | coal, geometry) or (spheres,
    spheres per link)."""
    name, x = (c, None) if isinstance(c, str) else c
    spheres = name == "spheres"
    return {
        "checker": name,
        "at_scale": False,
        "geometry": None if spheres else x,
        "spheres_per_link": x if spheres else None,
    }


def _timing(rows, engines=None) -> pd.DataFrame:
    """timing.csv rows: (checker (see _ids), kind, family, single µs, batched µs, FN, FP, training rows); the
    engine by kind (ENGINES) unless `engines` gives one per row."""
    engines = engines or [ENGINES[r[1]] for r in rows]
    return pd.DataFrame(
        [
            {
                **_ids(c),
                "kind": k,
                "engine": e,
                "family": f,
                "L": 1 if k == "model" else None,
                "training_rows": rows,
                "test_accuracy": 1 - (fn + fp) / 2,
                "fnr": fn,
                "fpr": fp,
                "single_us_mean": t,
                "single_us_std": 1.0,
                "single_us_ci": 0.5,
                "single_calls": 10,
                "batch_us_per_config": b,
                "gradient": k == "model",
                "batch_speedup": t / b,
                "needs training data": rows > 0,
                "sent_to_coal": 0.25 if k == "cascade" else (0.0 if k == "model" else np.nan),
                "pairs_to_coal": 3 if e == "numpy + coal" else 0,
            }
            for (c, k, f, t, b, fn, fp, rows), e in zip(rows, engines)
        ]
    )


@pytest.mark.parametrize("simplified_us,word", [(300.0, "25% faster"), (500.0, "25% slower")])
def test_timing_sentences_name_which_fcl(simplified_us, word):
    timing = _timing(
        [
            ("MLP3", "model", "mlp", 10.0, 0.5, 0.004, 0.3, 1000),
            (("fcl", "precise"), "exact", "fcl", 400.0, 100.0, 0.0, 0.0, 0),
            (("fcl", "simplified"), "exact", "fcl", simplified_us, 100.0, 0.0, 0.1, 0),
            (("coal", "precise"), "exact", "fcl", 40.0, 30.0, 0.0, 0.0, 0),
            (("coal", "simplified"), "exact", "fcl", 5.0, 3.0, 0.0, 0.1, 0),
        ]
    )
    lines = timing_section.timing_sentences(timing)
    assert (
        "MLP3 (ONNX Runtime), answers one configuration in 10.0 µs: 40.0x faster than FCL "
        "precise through the labels' Python path" in lines[0]
    )
    assert (
        "and 4.0x faster than the same meshes and matrix through Pinocchio's FK and coal, compiled (40 µs)"
        in lines[0]
    )
    assert (
        f"simplified model is {word} than on the precise one per single call through the Python path"
        in lines[2]
    )
    assert "and 88% faster through Pinocchio and coal" in lines[2]
    table = timing_section.decision_table(timing)
    # sorted by single-call time
    assert list(table.index) == [
        "coal simplified (compiled)",
        "MLP3 (ONNX Runtime)",
        "coal precise (compiled)",
        "FCL simplified" if simplified_us < 400 else "FCL precise",
        "FCL precise" if simplified_us < 400 else "FCL simplified",
    ]
    assert (
        table.loc["MLP3 (ONNX Runtime)", "speed-up over coal precise"] == 4.0
        and table.loc["MLP3 (ONNX Runtime)", "training data"] == "yes"
    )


def test_recommendation_is_the_fastest_within_both_bars():
    rows = [
        ("fast but unsafe", "model", "mlp", 1.0, 0.1, 0.02, 0.05, 1000),
        ("fast but wasteful", "model", "mlp", 2.0, 0.1, 0.001, 0.5, 1000),
        ("slow and good", "exact", "fcl", 50.0, 10.0, 0.0, 0.1, 0),
        ("slower and good", "exact", "fcl", 400.0, 100.0, 0.0, 0.0, 0),
    ]
    text = timing_section.recommendation(_timing(rows))
    assert "is **slow and good** (50.0 µs a call" in text and "next: slower and good, 400.0 µs" in text
    assert "needs no training data" in text and "It is the exact checker" in text
    none = timing_section.recommendation(_timing(rows[:2]))
    assert none == "No checker reaches FN <= 0.5% and FP <= 15% on the test split."
    # a cascade in front of coal that is faster within both bars wins, and the verdict is not printed
    cascade = timing_section.recommendation(
        _timing(rows + [("M", "cascade", "mlp", 20.0, 5.0, 0.004, 0.01, 1000)])
    )
    assert (
        "is **M cascade (compiled + coal)** (20.0 µs a call" in cascade
        and "It is the exact checker" not in cascade
    )


def test_one_selection_chosen_on_validation_never_on_test(runs):
    """selection.select against a plain loop over the fixture; test accuracies play no part (scrambling
    them changes nothing), and the report's table uses the same L."""
    from pipeline.learning import selection

    sel = selection.select(runs).set_index("model")
    for model, g in runs.groupby("model"):
        val = {L: g[g.L == L].validation_accuracy.mean() for L in sorted(g.L.unique())}
        encoded = max((L for L in val if L > 0), key=lambda L: (val[L], -L))
        assert sel.loc[model, "chosen_L"] == encoded and sel.loc[model, "operating_L"] == max(
            val, key=lambda L: (val[L], -L)
        )
        assert sel.loc[model, "val_operating"] == pytest.approx(max(val.values()))
    scrambled = runs.assign(test_accuracy=np.random.default_rng(1).permutation(runs.test_accuracy.to_numpy()))
    pd.testing.assert_frame_equal(selection.select(scrambled), selection.select(runs))
    cmp = statistics.compare(runs, alpha=0.05).set_index("model")
    assert (cmp.chosen_L == sel.chosen_L.loc[cmp.index]).all() and (
        cmp.operating_L == sel.operating_L.loc[cmp.index]
    ).all()
    assert sel.loc["MLP3", "chosen_L"] == 2 and sel.loc["GB3", "operating_L"] == 0


def test_convergence_table_counts_epochs_and_the_capped_share(runs):
    """Median and largest epochs, the median kept epoch per engine family and the share capped, by hand;
    GB (no engine updates) is left out."""
    runs = runs.assign(
        n_updates=np.where(runs.family == "mlp", np.arange(len(runs)) * 10.0, np.nan),
        n_iter=np.arange(len(runs)) % 7 + 3,
        best_epoch=np.where(runs.family == "mlp", (np.arange(len(runs)) % 5) + 0.25, np.nan),
        capped=np.where(runs.family == "mlp", np.arange(len(runs)) % 4 == 0, None),
    )
    table = convergence.convergence_table(runs)
    mlp = runs[runs.family == "mlp"]
    assert list(table.index) == ["mlp"]
    row = table.loc["mlp"]
    assert row.runs == len(mlp) == 24 and row.median_epochs == np.median(mlp.n_iter)
    assert row.max_epochs == mlp.n_iter.max() and row.median_best_epoch == np.median(mlp.best_epoch)
    assert row.capped_share == pytest.approx(np.mean(np.arange(len(runs))[runs.family == "mlp"] % 4 == 0))


def test_one_answer_compares_the_tables_with_the_sample_size_study(runs):
    """MLP3 (paper) gains about +1.2 points at its chosen L (1) in the fixture; a sample-size study that
    loses 0.5 points at the size nearest the tables' rows disagrees, one that gains as much is consistent; the size used
    is the nearest to the tables' training rows."""
    cmp = statistics.compare(runs, alpha=0.05)
    fit = {"reference_model": "MLP3 (paper)", "best_L": 1}
    sizes = [50, 90, 400]

    spread = np.array([-0.001, 0.0, 0.001])

    def study(gain_at_90):
        rows = [{"L": 0, "n_train": n, "test_accuracy": 0.9 + e} for n in sizes for e in spread]
        rows += [
            {"L": 1, "n_train": n, "test_accuracy": 0.9 + (gain_at_90 if n == 90 else -0.05) + e}
            for n in sizes
            for e in spread
        ]
        return pd.DataFrame(rows)

    mine = runs[runs.model == "MLP3 (paper)"]
    a, b = (mine[mine.L == L].test_accuracy.to_numpy() for L in (1, 0))
    table_gain = 100 * (a.mean() - b.mean())
    consistent = "are consistent (the data cannot tell them apart)"
    for study_gain, verdict in ((table_gain / 100, consistent), (-0.05, "disagree")):
        text = samplesize.consistency_sentence(runs, cmp, study(study_gain), fit, train_rows=100)
        assert (
            f"They {verdict}: their difference" in text
            and f"{100 * study_gain:+.2f} points at L = 1 with 90 rows" in text
        )
        # the interval, by hand: the table's paired differences (one sample: runs are in repeat order) and
        # the study's two independent samples, Welch-Satterthwaite degrees of freedom
        c, d = 0.9 + study_gain + spread, 0.9 + spread
        v = [x.var(ddof=1) / len(x) for x in (a - b, d, c)]
        df = sum(v) ** 2 / sum(vi**2 / (len(x) - 1) for vi, x in zip(v, (a - b, d, c)))
        diff = (a - b).mean() + d.mean() - c.mean()
        half = stats.t.ppf(0.975, df) * np.sqrt(sum(v))
        assert f"[{100 * (diff - half):+.2f}, {100 * (diff + half):+.2f}]" in text


def test_the_gain_at_scale_is_the_paired_test_of_the_scale_runs_with_holm_over_the_table(runs):
    """scale_table on scale runs (the fixture's runs at L = 0 and the chosen L, 2000 rows, as the samplesize
    stage writes them): the gain and its p are scipy's paired t-test of repeat i against repeat i, Holm's
    correction by hand over the table's tests, and the tables' own gain beside it."""
    cmp = statistics.compare(runs, alpha=0.05)
    chosen = cmp.set_index("model").chosen_L
    scale_runs = runs[runs.L == 0].assign(test_accuracy=lambda d: d.test_accuracy - 0.01)
    scale_runs = pd.concat([scale_runs, runs[runs.L == runs.model.map(chosen)]]).assign(n_train_rows=2000)
    table = samplesize.scale_table(scale_runs, cmp, 0.05)
    assert list(table.columns) == ["GB3", "MLP3", "MLP3 (paper)"]
    p = {}
    for model in table.columns:
        of = scale_runs[scale_runs.model == model]
        with_, without = (of[of.L == L].set_index("repeat").test_accuracy for L in (chosen[model], 0))
        test = stats.ttest_rel(with_, without.loc[with_.index])
        p[model] = test.pvalue
        col = table[model]
        assert col["training rows"] == 2000 and col[common.BEST_ENCODED_L] == chosen[model]
        assert col["gain [points]"] == round(100 * (with_.mean() - without.mean()), 2)
        assert col["p (paired t)"] == f"{test.pvalue:.2g}"
        assert col[samplesize.TABLES_GAIN] == round(cmp.set_index("model").gain_points[model], 2)
    order = sorted(p, key=p.get)
    holm = np.maximum.accumulate([min(1, (3 - k) * p[m]) for k, m in enumerate(order)])
    for m, q in zip(order, holm):
        assert table[m]["p (Holm, within this table)"].removesuffix(" *") == f"{q:.2g}"
    sentence = samplesize.scale_sentence(table)
    assert sentence.startswith("Measured at 2,000 training rows") and all(
        m in sentence for m in table.columns
    )


def test_map_verdicts_are_mcnemar_tests_with_holm_over_the_models():
    from pipeline.report import cspace

    truth = np.zeros(100, bool)
    raw = truth.copy()
    raw[:10] = True  # raw wrong on cells 0-9
    enc = truth.copy()
    enc[8:10] = True  # encoded wrong on 8, 9 only, and on 10-11 where raw is right
    enc[10:12] = True
    gained, lost, p = cspace.mcnemar(truth, raw, enc)
    # 8 cells only the encoded map gets right, 2 only the raw: exact two-sided p = 2 (1 + 10 + 45) / 2^10
    assert (gained, lost) == (8, 2)
    assert p == pytest.approx(112 / 1024, rel=1e-12)
    assert cspace.mcnemar(truth, raw, raw) == (0, 0, 1.0)
    # Holm over three models: A 0.004 x 3 = 0.012 stays significant ...
    text = cspace.map_verdicts({"A": (40, 10, 0.004), "B": (3, 20, 0.03), "C": (5, 5, 1.0)}, 0.05)
    assert "raises for A" in text and "lowers for B" not in text  # ... B: 0.03 x 2 = 0.06 does not
    assert "does not significantly change for B, C" in text
    text = cspace.map_verdicts({"A": (40, 10, 0.004), "B": (3, 20, 0.01)}, 0.05)
    assert "raises for A; it lowers for B" in text


def test_fidelity_names_the_exports_that_differ_from_their_model_and_why():
    from pipeline.report import export

    table = pd.DataFrame(
        {"max |ONNX - model|": [3e-7, 0.0344, 2e-6], "rows > 1e-4": [0.0, 0.988, 0.004]},
        index=["MLP3", "KNN3", "RF3"],
    )
    text = export.fidelity(table)
    assert text.startswith("KNN3 differs by up to 0.034 on 98.8% of the test rows (skl2onnx")
    assert "The other 2 ONNX graphs answer as the models they were exported from to within 2e-06" in text
    assert export.fidelity(table.drop("KNN3")).startswith("All 2 ONNX graphs")


def test_two_reports_compare_cells_and_corrected_verdicts(runs, tmp_path):
    """Two runs' tables as the report writes them: the same runs give every cell equal; a moved cell is
    counted and measured, not a verdict; a flipped correction is a changed verdict, and `compare` exits 1
    naming the table, model and row."""
    cmp = statistics.corrected(statistics.compare(runs, 0.05), 0.05)
    table = comparison.comparison_table(cmp[statistics.in_table(cmp, "mlp")], paper_results.COMPARISON_MLP)
    a, b = tmp_path / "a", tmp_path / "b"
    for folder in (a, b):
        folder.mkdir()
        common.write_table(table, folder, "comparison-mlp", "caption")
    diffs, found, alone = two_reports.compare(a, b)
    assert [d.equal for d in diffs] == [d.cells for d in diffs] == [table.size] and not alone
    expected = {
        m: ("up" if g > 0 else "down") if s else "n.s."
        for m, g, s in zip(cmp.model, cmp.gain_points, cmp.significant_holm)
        if m in table.columns
    }
    assert {v.column: v.a for v in found} == expected and all(v.a == v.b for v in found)

    moved = table.copy()
    moved.loc["FNR with", "MLP3"] = float(moved.loc["FNR with", "MLP3"]) + 0.25
    common.write_table(moved, b, "comparison-mlp", "caption")
    (diff,), found, _ = two_reports.compare(a, b)
    assert diff.equal == table.size - 1 and diff.largest == pytest.approx(0.25, abs=1e-4)
    assert all(v.a == v.b for v in found)

    holm = next(r for r in table.index if r.startswith("p (Holm"))
    flipped = table.copy()
    target = next(m for m, v in expected.items() if v != "n.s.")
    flipped.loc[holm, target] = str(flipped.loc[holm, target]).replace("*", "").strip()
    common.write_table(flipped, b, "comparison-mlp", "caption")
    done = subprocess.run(
        [sys.executable, "-m", "pipeline", "compare", str(a), str(b)],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert done.returncode == 1, done.stderr
    assert f"comparison-mlp | {target} | {holm}: {expected[target]} -> n.s." in done.stdout
    # cells differ, so both sides' hosts are named: from each folder's report.md, or "not recorded"
    (a / "report.md").write_text("# r\n\n- **timed on**: AMD EPYC, X86_V4 (loops run at: numpy X86_V3)\n")
    text, _ = two_reports.render(a, b)
    assert "A timed on: AMD EPYC, X86_V4 (loops run at: numpy X86_V3)" in text
    assert f"B timed on: not recorded ({b / 'report.md'})" in text
    assert "timed on" not in two_reports.render(a, a)[0]  # equal cells: no host lines


@pytest.mark.parametrize(
    "finest_fp, says", [(1.0, "cannot resolve"), (0.12, "the best is spheres, 64 per link")]
)
def test_the_sphere_conclusion_follows_the_covers_rates(finest_fp, says):
    """The sentence that no cover resolves the kept pairs is printed only when even the finest cover calls
    nearly every free configuration colliding; a cover that does resolve them is named instead."""
    base = [
        ("MLP3", "model", "mlp", 10.0, 0.5, 0.004, 0.3, 1000),
        (("fcl", "precise"), "exact", "fcl", 400.0, 100.0, 0.0, 0.0, 0),
        (("fcl", "simplified"), "exact", "fcl", 300.0, 100.0, 0.0, 0.1, 0),
        (("coal", "precise"), "exact", "fcl", 40.0, 30.0, 0.0, 0.0, 0),
        (("coal", "simplified"), "exact", "fcl", 5.0, 3.0, 0.0, 0.1, 0),
    ]
    covers = [
        (("spheres", 8), "spheres", "spheres", 20.0, 2.0, 0.0, 1.0, 0),
        (("spheres", 64), "spheres", "spheres", 60.0, 6.0, 0.0, finest_fp, 0),
    ]
    sentence = timing_section.timing_sentences(_timing(base + covers))[0]
    rates = "100%" if finest_fp == 1 else f"{finest_fp:.0%} to 100%"  # one value is said once
    assert says in sentence and f"call {rates} of free configurations colliding" in sentence
    if finest_fp < 1:
        assert "cannot resolve" not in sentence


# the exact checkers every timing fixture needs (FCL and coal on both models), and their engines
EXACT = [
    (("fcl", "precise"), "exact", "fcl", 400.0, 100.0, 0.0, 0.0, 0),
    (("fcl", "simplified"), "exact", "fcl", 300.0, 100.0, 0.0, 0.1, 0),
    (("coal", "precise"), "exact", "fcl", 40.0, 30.0, 0.0, 0.0, 0),
    (("coal", "simplified"), "exact", "fcl", 5.0, 3.0, 0.0, 0.1, 0),
]
EXACT_ENGINES = ["python", "python", "coal", "coal"]


@pytest.mark.parametrize("refined_fp, word", [(0.09, "target reached"), (0.2, "target missed")])
def test_the_refined_spheres_sentence_follows_their_rates(refined_fp, word):
    """Covers with their tight pairs left to coal: named with the number of pairs, and the FP target
    reached or missed as the rates say."""
    rows = [
        *EXACT,
        ("MLP3", "model", "mlp", 10.0, 0.5, 0.004, 0.3, 1000),
        (("spheres", 8), "spheres", "spheres", 20.0, 2.0, 0.0, 1.0, 0),
        (("spheres", 8), "spheres", "spheres", 30.0, 4.0, 0.0, refined_fp, 0),
    ]
    engines = [*EXACT_ENGINES, "onnx", "numpy", "numpy + coal"]
    lines = timing_section.timing_sentences(_timing(rows, engines))
    refined = next(line for line in lines if "left to coal" in line)
    assert f"(target at most 15%: {word})" in refined
    assert f"{refined_fp:.1%} to {refined_fp:.1%} of free test configurations colliding" in refined
    assert "spheres, 8 per link + coal on 3 tight pairs" in refined
    table = timing_section.decision_table(_timing(rows, engines))
    assert (
        "spheres, 8 per link + coal on 3 tight pairs" in table.index and "spheres, 8 per link" in table.index
    )


@pytest.mark.parametrize("compiled_us, word", [(2.5, "target reached"), (4.0, "target missed")])
def test_the_compiled_sentence_follows_the_times(compiled_us, word):
    """The compiled MLPs' sentence states the single-call target as the times say, naming those within."""
    rows = [
        *EXACT,
        ("MLP3", "model", "mlp", 20.0, 0.5, 0.004, 0.3, 1000),
        ("MLP3", "model", "mlp", compiled_us, 0.2, 0.004, 0.3, 1000),
    ]
    engines = [*EXACT_ENGINES, "onnx", "compiled"]
    line = next(
        x for x in timing_section.timing_sentences(_timing(rows, engines)) if x.startswith("Compiled")
    )
    assert f"target at most 3 µs: {word}" in line
    assert ("within it: MLP3); in batches" in line) == (compiled_us <= 3)
    assert "target at most 0.3 µs: target reached; within it: MLP3)." in line


def test_the_paper_rows_table_tells_a_model_at_the_paper_from_one_below_it():
    """MLP3 (paper) planted at the paper's numbers (+-0.05 points over its repeats) lies within the
    0.5-point target on both arms; XGB3, planted 1 point under the paper's GB on both arms, does not; a
    searched MLP has no paper row. The interval is scipy's t over the repeats, by hand."""
    from scipy import stats

    from pipeline.learning import paper_results as paper
    from pipeline.report import beside_paper

    jitter = np.array([0.0005, -0.0005, 0.0003, -0.0003])
    planted = {
        ("MLP3 (paper)", "mlp", "paper"): paper.COMPARISON_MLP["MLP3"][:2],
        ("XGB3", "xgboost", "searched"): tuple(
            v - 0.01 for v in paper.COMPARISON_OTHER["gradient_boosting"][:2]
        ),
        ("MLP1", "mlp", "searched"): (0.9, 0.91),
    }
    rows = [
        {
            "model": m,
            "family": f,
            "architecture": a,
            "frequencies": "fixed",
            "search_L": 3,
            "L": L,
            "repeat": r,
            "validation_accuracy": acc + jitter[r],
            "test_accuracy": acc + jitter[r],
            "false_negative_rate": 0.05,
            "false_positive_rate": 0.05,
            "train_accuracy": acc,
            "fit_seconds": 1.0,
            "predict_us_per_sample": 1.0,
            "n_train_rows": 1000,
        }
        for (m, f, a), (without, with_) in planted.items()
        for L, acc in ((0, without), (1, with_))
        for r in range(4)
    ]
    runs = pd.DataFrame(rows)
    table = beside_paper.beside_table(runs, statistics.compare(runs, 0.05))
    assert list(table.columns) == ["MLP3 (paper)", "XGB3"]  # MLP1 (searched) has no paper row
    assert (
        table.loc["without: within 0.5 points", "MLP3 (paper)"]
        == "yes"
        == table.loc["with: within 0.5 points", "MLP3 (paper)"]
    )
    assert (
        table.loc["without: within 0.5 points", "XGB3"]
        == "no"
        == table.loc["with: within 0.5 points", "XGB3"]
    )
    d = 100 * jitter - 1.0
    half = stats.t.ppf(0.975, 3) * d.std(ddof=1) / 2
    assert table.loc["with: difference [points]", "XGB3"] == round(d.mean(), 2)
    assert table.loc["with: 95% CI [points]", "XGB3"] == f"[{d.mean() - half:+.2f}, {d.mean() + half:+.2f}]"
    text = beside_paper.paragraph(table)
    assert "MLP3 (paper) lie within 0.5 points" in text and "XGB3 do not" in text
    assert "docs/scaling.md" not in text  # at 1,000 rows the data size may explain a gap
    runs["n_train_rows"] = paper.PROTOCOL["generate.n_train"]
    at_scale = beside_paper.paragraph(beside_paper.beside_table(runs, statistics.compare(runs, 0.05)))
    assert "the data size does not explain a gap; docs/scaling.md" in at_scale


@pytest.mark.parametrize(
    "profile,pool_rows,present,absent",
    [
        (
            "default",
            None,
            ["`search.families.mlp` = [1, 3]", "random forests grow"],
            ["leaves out random_forest", "export.pool"],
        ),
        ("default", 0, ["`export.pool.rows` = 0"], []),
        (
            "scale",
            None,
            ["`search.families.mlp` = none (", "leaves out lda, libsvm_svc, gaussian_nb"],
            ["export.pool"],
        ),
        (
            "paper",
            None,
            ["random forests grow"],
            ["`search.families`", "= None", "export.pool", "`train.paper_arch"],
        ),
    ],
)
def test_the_scaling_list_names_each_profiles_cuts(profile, pool_rows, present, absent):
    """The header's "Scaled from the paper" list from params.yaml's profiles: the scale profile searches no
    MLP (its key reads "none", and its own 1M rows are no cut), the default grows fewer trees in its forest
    (and, without its pool, retrains no 1M-row checker), and the paper's protocol lists neither its own
    wall-clock budget nor its patience (both None) as cuts."""
    resolved = load_params(ROOT / "params.yaml", profile)[1]
    if pool_rows is not None:
        resolved["export"]["pool"]["rows"] = pool_rows
    items = "\n".join(header._scaled(resolved))
    assert all(p in items for p in present) and not any(a in items for a in absent), items


def _with_without(gains: dict[str, tuple[float, float, float, bool, float]]) -> pd.DataFrame:
    """A with/without table as the report writes it (strings): per model its gain, interval, Holm star
    and the paper's gain."""
    cols = list(gains)
    rows = {
        "gain [points]": [f"{g[0]}" for g in gains.values()],
        "gain 95% CI [points] (paired t)": [f"[{g[1]:+.2f}, {g[2]:+.2f}]" for g in gains.values()],
        "p (Holm, within this table)": ["0.001 *" if g[3] else "0.4" for g in gains.values()],
        "gain [points] (paper)": [f"{g[4]}" for g in gains.values()],
    }
    return pd.DataFrame(rows, index=cols).T


@pytest.mark.parametrize(
    "gains, word",
    [
        ({"A": (1.2, 0.9, 1.5, True, 1.1), "B": (1.0, 0.5, 1.4, True, 1.3)}, "holds"),
        ({"A": (1.2, 0.9, 1.5, True, 1.1), "B": (0.3, 0.1, 0.5, True, 1.3)}, "holds, smaller"),
        ({"A": (1.2, 0.9, 1.5, True, 1.1), "B": (0.1, -0.1, 0.3, False, 1.3)}, "partly (1 of 2)"),
        ({"A": (0.1, -0.2, 0.4, False, 1.1), "B": (0.1, -0.1, 0.3, False, 1.3)}, "not found"),
        ({"A": (-0.5, -0.7, -0.3, True, 1.1), "B": (0.1, -0.1, 0.3, False, 1.3)}, "opposite"),
        # the paper's forest lost with the encoding: ours losing too agrees with it
        ({"RF3": (-0.6, -0.9, -0.3, True, -0.82)}, "holds"),
        ({"RF3": (0.6, 0.3, 0.9, True, -0.82)}, "opposite"),
    ],
)
def test_a_gain_claims_verdict_follows_the_corrected_tests(gains, word):
    """The findings' word for a gain claim, on tables whose stars and intervals are flipped one at a time:
    the word follows VERDICT_RULE (every model agreeing with the paper's sign; an interval wholly short of
    the paper's gain; one going the other way)."""
    theirs, ours, got = findings.gain_claim(_with_without(gains), "comparison-mlp")
    assert got == word
    assert ours.split("; ")[0].startswith(f"{next(iter(gains))} {next(iter(gains.values()))[0]:+.2f}")


def test_no_model_of_a_claim_is_not_measured():
    table = _with_without({"PT-MLP3": (0.5, 0.2, 0.8, True, 1.0)})
    assert findings.gain_claim(table, "comparison-nets", list(paper_results.COMPARISON_NETS))[2] == (
        "not measured in this profile"
    )


def _timing_table(model_us: float, fcl_us: float, simplified_us: float, batched: float) -> pd.DataFrame:
    rows = [
        ("LDA (ONNX Runtime)", "model", 8 * model_us, 0.5, 9.0, 1.0, 0.6, 0.9),  # slower, yet first as text
        ("MLP (compiled)", "model", model_us, 0.2, 3.0, batched, 0.9, 0.1),
        ("FCL precise", "exact", fcl_us, 5.0, 90.0, fcl_us / 5, 1.0, 0.0),
        ("FCL simplified", "exact", simplified_us, 5.0, 50.0, simplified_us / 5, 0.93, 0.13),
    ]
    cols = ["kind", "single call [µs]", "95% interval [µs]", "std [µs]", "batched [µs/config]"]
    cols += ["test accuracy (one model)", "FP rate"]
    df = pd.DataFrame([r[1:] for r in rows], index=[r[0] for r in rows], columns=cols)
    df["95% interval [µs]"] = df["95% interval [µs]"].map(lambda v: f"± {v}")
    return df.astype(str)


def test_the_timing_claims_follow_the_measured_ratios():
    """The speed claims hold where our interval lies past 1 and reaches the paper's figure, are smaller
    where it stops short, and flip to opposite where the learned checker or the simplified model is the
    slower one."""
    words = [c[3] for c in findings.timing_claims(_timing_table(6.5, 625.0, 450.0, 0.1))]
    assert words == ["holds", "holds", "holds", "holds"]
    words = [c[3] for c in findings.timing_claims(_timing_table(150.0, 625.0, 600.0, 40.0))]
    assert words == ["holds, smaller", "holds, smaller", "holds, smaller", "holds"]
    words = [c[3] for c in findings.timing_claims(_timing_table(900.0, 625.0, 700.0, 950.0))]
    assert words == ["opposite", "opposite", "opposite", "holds"]


@pytest.mark.parametrize(
    "raw, encoded, word", [(0.89, 0.99, "holds"), (0.89, 0.92, "holds, smaller"), (0.95, 0.90, "opposite")]
)
def test_the_2d_claim_follows_welchs_interval(raw, encoded, word):
    """The 2D claim's word from its runs (5 repeats each, spread about 0.5 points): an interval past 0 and
    reaching the paper's +10.2 points holds, one short of it is smaller, one below 0 is opposite."""
    spread = np.array([-0.01, -0.005, 0.0, 0.005, 0.01])
    runs = pd.DataFrame(
        {"input": ["raw"] * 5 + ["encoded"] * 5, "test_accuracy": [*(raw + spread), *(encoded + spread / 2)]}
    )
    assert findings.synthetic_claim(runs)[2] == word


def test_the_robots_answer_counts_each_robots_corrected_test(tmp_path):
    """results/README.md's robots cell: MLP3 (paper)'s Holm-significant gains and losses per robot, the
    word by the findings' rule (each robot a model): flipping the losses' significance flips the word."""
    rows = [("a", 0.3, True), ("b", -0.4, True), ("c", -0.2, True), ("d", 0.1, False)]
    gains = pd.DataFrame(
        [{"robot": r, "model": "MLP3 (paper)", "gain [points]": g, "significant": s} for r, g, s in rows]
        + [{"robot": "a", "model": "XGB0", "gain [points]": 1.0, "significant": True}]
    )
    gains.to_csv(tmp_path / "gains.csv", index=False)
    ours, word, robots = summary.robots_answer(tmp_path / "gains.csv")
    assert (ours, word, robots) == (
        "MLP3 (paper): gain on 1 of 4 robots, loss on 2 (b, c)",
        "partly (1 of 4)",
        4,
    )
    gains.loc[gains.robot == "a", "significant"] = False
    gains.to_csv(tmp_path / "gains.csv", index=False)
    assert summary.robots_answer(tmp_path / "gains.csv")[1] == "opposite"

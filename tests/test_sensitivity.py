"""The convergence measurement (pipeline.studies.sensitivity, report.convergence): which rows it calls
converged, which verdicts it calls changed, and what it retrains. Fixtures are planted so that one row
has not converged; the expected intervals come from scipy's t distribution, computed here."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from pipeline.learning import train
from pipeline.learning.families import Engine
from pipeline.report import convergence
from pipeline.studies import sensitivity

REPEATS = 4


def _runs(shifts: dict[tuple[str, int], np.ndarray], base: dict[tuple[str, int], float]) -> pd.DataFrame:
    """Runs of train's columns: test accuracy base[(model, L)] + shifts[(model, L)][repeat]."""
    family = {"MLP3 (paper)": "mlp", "PT-MLP3": "mlp_torch"}
    rows = []
    for (model, L), acc in base.items():
        for r in range(REPEATS):
            a = acc + shifts.get((model, L), np.zeros(REPEATS))[r] + 0.002 * np.sin(r + L)
            rows.append(
                {
                    "model": model,
                    "family": family[model],
                    "architecture": "paper",
                    "frequencies": "fixed",
                    "search_L": 3,
                    "L": L,
                    "repeat": r,
                    "validation_accuracy": a,
                    "test_accuracy": a,
                    "false_negative_rate": 1 - a,
                    "false_positive_rate": 1 - a,
                    "train_accuracy": a,
                    "fit_seconds": 1.0,
                    "predict_us_per_sample": 1.0,
                    "n_iter": 30,
                    "best_epoch": 20.0,
                }
            )
    return pd.DataFrame(rows)


BASE = {("MLP3 (paper)", 0): 0.93, ("MLP3 (paper)", 1): 0.94, ("PT-MLP3", 0): 0.92, ("PT-MLP3", 1): 0.925}


def test_a_row_whose_accuracy_rises_with_longer_training_is_not_converged():
    """MLP3 (paper) at L = 1 gains 0.5 points under the longer rule (not converged); PT-MLP3 at L = 1
    moves by a spread-out +-0.02 points (converged: small, its interval holds 0); the L = 0 rows end on
    the same weights (converged: an exact 0 has no interval). The interval is scipy's t, by hand."""
    rule = _runs({}, BASE)
    noise = np.array([0.0002, -0.0003, 0.0001, -0.0001])
    long = _runs({("MLP3 (paper)", 1): np.full(REPEATS, 0.005) + noise, ("PT-MLP3", 1): noise}, BASE)
    long = long.assign(n_iter=60)
    t = sensitivity.table(rule, long, tolerance=0.001).set_index(["model", "L"])
    assert t.converged.to_dict() == {
        ("MLP3 (paper)", 0): True,
        ("MLP3 (paper)", 1): False,
        ("PT-MLP3", 0): True,
        ("PT-MLP3", 1): True,
    }
    d = 0.005 + noise
    half = stats.t.ppf(0.975, REPEATS - 1) * d.std(ddof=1) / np.sqrt(REPEATS)
    row = t.loc[("MLP3 (paper)", 1)]
    assert row.change_points == pytest.approx(100 * d.mean())
    assert (row.ci_low_points, row.ci_high_points) == pytest.approx(
        (100 * (d.mean() - half), 100 * (d.mean() + half))
    )
    assert row.epochs_rule == 30 and row.epochs_longer == 60 and row.repeats == REPEATS
    assert convergence.unconverged(t.reset_index()) == ["MLP3 (paper) at L = 1"]


def test_a_small_but_systematic_change_is_not_converged():
    """+0.05 points in every repeat, with little spread: under the tolerance, but its interval excludes 0."""
    rule = _runs({}, BASE)
    long = _runs({("PT-MLP3", 1): np.array([0.0005, 0.00051, 0.00049, 0.0005])}, BASE)
    t = sensitivity.table(rule, long, tolerance=0.001).set_index(["model", "L"])
    assert not t.loc[("PT-MLP3", 1)].converged and t.loc[("PT-MLP3", 0)].converged


def test_a_verdict_that_flips_under_the_longer_rule_is_named():
    """Under the rule MLP3 (paper) gains 1 point at L = 1 in every repeat (significant); under the longer
    rule its L = 0 catches up (no verdict): the change is reported, and the headline says not converged."""
    rule = _runs({}, BASE)
    long = _runs({("MLP3 (paper)", 0): np.array([0.01, 0.0, 0.02, -0.005])}, BASE)
    v = sensitivity.verdicts(rule, long, alpha=0.05).set_index("model")
    assert v.loc["MLP3 (paper)"].verdict_rule == "gain" and v.loc["MLP3 (paper)"].verdict_longer == "none"
    assert v.changed.to_dict() == {"MLP3 (paper)": True, "PT-MLP3": False}
    table = sensitivity.table(rule, long, tolerance=0.001)
    text = convergence.headline(table, v.reset_index(), factor=2)
    assert (
        text.startswith("**Not converged.**")
        and "MLP3 (paper) at L = 0" in text
        and "verdict changes for MLP3 (paper)" in text
    )
    same = sensitivity.verdicts(rule, rule, alpha=0.05)
    assert convergence.headline(sensitivity.table(rule, rule, 0.001), same, 2).startswith("**Converged.**")


def test_it_retrains_the_tables_models_at_L0_and_the_chosen_L_with_longer_patience_and_cap():
    """Of train's tasks, only the MLP and network tables' (no LDA), at L = 0 and the chosen L, repeats
    below `repeats`, each with patience and cap times the factor; a model list narrows it further."""
    engine = Engine(
        holdout=0.1, checks_per_epoch=4, patience=10, decays=1, max_epochs=200, mlp_batch_size=None
    )
    base = dict(architecture="paper", search_L=3, config=(), max_samples=None, subsample=0.9, engine=engine)
    tasks = [
        train.Task(model=m, family=f, L=L, repeat=r, seed=r, **base)
        for m, f in (("MLP3 (paper)", "mlp"), ("LDA3", "lda"), ("PT-MLP3", "mlp_torch"))
        for L in (0, 1, 2)
        for r in range(4)
    ]
    chosen = pd.DataFrame({"chosen_L": [2, 1, 1]}, index=["MLP3 (paper)", "LDA3", "PT-MLP3"])
    out = sensitivity.tasks(tasks, chosen, repeats=3, factor=2, models=None)
    assert {(t.model, t.L) for t in out} == {
        ("MLP3 (paper)", 0),
        ("MLP3 (paper)", 2),
        ("PT-MLP3", 0),
        ("PT-MLP3", 1),
    }
    assert sorted({t.repeat for t in out}) == [0, 1, 2] and len(out) == 4 * 3
    assert all(t.engine.patience == 20 and t.engine.max_epochs == 400 for t in out)
    assert {t.key for t in out} <= {t.key for t in tasks}  # the same run keys: paired with train's by name
    only = sensitivity.tasks(tasks, chosen, repeats=3, factor=2, models=["PT-MLP3"])
    assert {t.model for t in only} == {"PT-MLP3"}
    with pytest.raises(ValueError, match=r"sensitivity\.models: \['LDA3', 'MLP9'\]"):
        sensitivity.tasks(tasks, chosen, repeats=3, factor=2, models=["PT-MLP3", "LDA3", "MLP9"])

"""The train stage's repeats and its decision rule: repeat i of every L and model fits on the same rows (so
the tests can pair them), repeats differ in their rows (so models that ignore the seed vary too), and a run
is scored by the rule the exported checker answers with."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from sklearn.neighbors import KNeighborsClassifier
from sklearn.svm import SVC

from pipeline.learning import train
from pipeline.learning.decide import collides
from pipeline.learning.families import Engine
from pipeline.learning.search.spaces import paper_configuration
from pipeline.learning.splits import Splits

ENGINE = Engine(holdout=0.1, checks_per_epoch=4, patience=2, decays=1, max_epochs=3, mlp_batch_size=None)


def task(model="LDA3", family="lda", L=0, repeat=0, max_samples=None, subsample=0.9):
    config = tuple(sorted(paper_configuration("lda", 3).items()))  # auto-sklearn's default LDA
    return train.Task(model, family, "searched", 3, config, L, repeat, repeat, max_samples, subsample, ENGINE)


def test_training_rows_pair_across_L_and_models_and_differ_between_repeats():
    """Repeat i's rows depend on its seed alone: the same at every L and for every model; another repeat
    draws others. round(subsample n) distinct rows, sorted; max_samples keeps the first of the same draw."""
    n = 1000
    rows = train.training_rows(n, task())
    assert len(rows) == 900 and len(np.unique(rows)) == 900 and np.all(np.diff(rows) > 0)
    assert rows.min() >= 0 and rows.max() < n
    for other in (task(L=3), task("MLP1", "mlp", L=5), task("KNN3", "k_nearest_neighbors")):
        np.testing.assert_array_equal(train.training_rows(n, other), rows)
    second = train.training_rows(n, task(repeat=1))
    assert len(second) == 900 and not np.array_equal(second, rows)
    assert 0.75 < len(np.intersect1d(rows, second)) / 900 < 0.95  # two 90 % draws share ~90 % of rows
    capped = train.training_rows(n, task(max_samples=100))
    assert len(capped) == 100 and np.isin(capped, rows).all()
    np.testing.assert_array_equal(train.training_rows(n, task(subsample=1.0)), np.arange(n))


def test_a_model_that_ignores_the_seed_varies_between_repeats_and_not_within_one():
    """LDA ignores its seed: its repeats differ only through their rows, and the same repeat refits the
    same model."""
    rng = np.random.default_rng(0)
    theta = {
        s: rng.uniform(-np.pi, np.pi, (n, 6)) for s, n in (("train", 400), ("validation", 50), ("test", 50))
    }
    splits = Splits(theta, {s: t[:, 0] + 0.3 * t[:, 1] > 0 for s, t in theta.items()})
    coef = [train.fit_task(splits, task(repeat=r))[0][-1].coef_ for r in (0, 0, 1)]
    np.testing.assert_array_equal(coef[0], coef[1])
    assert not np.allclose(coef[0], coef[2])
    assert train.training_split(splits, task())[0].shape == (360, 6)
    assert train.training_split(splits, dataclasses.replace(task(), L=2))[0].shape == (360, 30)


def test_a_split_vote_collides_as_the_checker_says():
    """A 2-neighbour KNN halfway between a free and a colliding row gives p = 0.5: scikit-learn's predict
    calls it free (the first class wins ties), the one rule (p >= 0.5, the checker's) a collision. A model
    without probabilities keeps its own predict."""
    X, y = np.array([[0.0], [1.0]]), np.array([False, True])
    knn = KNeighborsClassifier(n_neighbors=2).fit(X, y)
    query = np.array([[0.5], [0.1], [0.9]])
    assert knn.predict_proba(query)[0, 1] == 0.5 and not knn.predict(query)[0]
    np.testing.assert_array_equal(collides(knn, query), [True, True, True])  # every query: a 1-1 vote
    far = KNeighborsClassifier(n_neighbors=1).fit(X, y)
    np.testing.assert_array_equal(collides(far, query), [False, False, True])
    svc = SVC(kernel="linear").fit(np.array([[0.0], [0.2], [0.8], [1.0]]), [False, False, True, True])
    assert not hasattr(svc, "predict_proba")
    np.testing.assert_array_equal(collides(svc, query), svc.predict(query).astype(bool))


@pytest.mark.parametrize("subsample", [0.5, 1.0])
def test_the_task_list_carries_the_subsample(subsample):
    """train.tasks gives every task the train section's subsample (what training_rows draws)."""
    from pipeline.engine.config import load_params

    params, _ = load_params(Path(__file__).parents[1] / "params.yaml", "smoke")
    p = params.train.model_copy(update={"subsample": subsample})
    incumbents = [{"family": "lda", "L": 1, "config": {}}]
    tasks = train.tasks(p, [0, 1], incumbents)
    assert tasks and all(t.subsample == subsample for t in tasks)


def test_repeats_of_trains_fewer_repeats_of_the_models_it_names_and_rejects_an_unknown_one():
    """train.repeats_of: MLP3 (paper) trains 2 repeats at every L (seeds 0 and 1, the other models'
    first two), every other model train.repeats; a name that is not trained fails naming the key."""
    from pipeline.engine.config import load_params
    from pipeline.engine.errors import ConfigError

    params, _ = load_params(Path(__file__).parents[1] / "params.yaml", "smoke")
    p = params.train.model_copy(update={"repeats": 3, "repeats_of": {"MLP3 (paper)": 2}})
    tasks = train.tasks(p, [0, 1], [{"family": "lda", "L": 1, "config": {}}])
    repeats = {(t.model, t.L): [] for t in tasks}
    for t in tasks:
        repeats[t.model, t.L].append((t.repeat, t.seed))
    assert repeats[("MLP3 (paper)", 0)] == repeats[("MLP3 (paper)", 1)] == [(0, 0), (1, 1)]
    others = {k: v for k, v in repeats.items() if k[0] != "MLP3 (paper)"}
    assert others and all(v == [(0, 0), (1, 1), (2, 2)] for v in others.values())
    bad = p.model_copy(update={"repeats_of": {"MLP12 (paper)": 3}})
    with pytest.raises(ConfigError, match=r"train\.repeats_of: \['MLP12 \(paper\)'\]"):
        train.tasks(bad, [0, 1], [])

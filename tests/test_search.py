"""Search spaces against the reference table of auto-sklearn 0.15, the builder at defaults and extremes,
a real two-trial SMAC search, the paper backend, and the auto-sklearn backend when its env exists."""

import json

import numpy as np
import pytest
from ConfigSpace import CategoricalHyperparameter, EqualsCondition
from ConfigSpace.util import deactivate_inactive_hyperparameters

from pipeline.engine.errors import PipelineError
from pipeline.learning.families import FAMILIES
from pipeline.learning.search import backends
from pipeline.learning.search.builder import build_estimator
from pipeline.learning.search.spaces import configspace, paper_configuration

# (name, kind, range or choices, log, default) per auto-sklearn 0.15 (shared reference table)
REFERENCE = {
    "mlp": [
        ("hidden_layer_depth", "int", (1, 3), False, 1),
        ("num_nodes_per_layer", "int", (16, 264), True, 32),
        ("activation", "cat", ["tanh", "relu"], None, "relu"),
        ("alpha", "float", (1e-7, 1e-1), True, 1e-4),
        ("learning_rate_init", "float", (1e-4, 0.5), True, 1e-3),
        ("early_stopping", "cat", ["valid", "train"], None, "valid"),
    ],
    "lda": [
        ("shrinkage", "cat", ["None", "auto", "manual"], None, "None"),
        ("shrinkage_factor", "float", (0.0, 1.0), False, 0.5),
        ("tol", "float", (1e-5, 1e-1), True, 1e-4),
    ],
    "gaussian_nb": [],
    "random_forest": [
        ("criterion", "cat", ["gini", "entropy"], None, "gini"),
        ("max_features", "float", (0.0, 1.0), False, 0.5),
        ("min_samples_split", "int", (2, 20), False, 2),
        ("min_samples_leaf", "int", (1, 20), False, 1),
        ("bootstrap", "cat", ["True", "False"], None, "True"),
    ],
    "k_nearest_neighbors": [
        ("n_neighbors", "int", (1, 100), True, 1),
        ("weights", "cat", ["uniform", "distance"], None, "uniform"),
        ("p", "cat", [1, 2], None, 2),
    ],
    "libsvm_svc": [
        ("C", "float", (0.03125, 32768), True, 1.0),
        ("kernel", "cat", ["rbf", "poly", "sigmoid"], None, "rbf"),
        ("degree", "int", (2, 5), False, 3),
        ("gamma", "float", (3.0517578125e-05, 8), True, 0.1),
        ("coef0", "float", (-1, 1), False, 0.0),
        ("shrinking", "cat", ["True", "False"], None, "True"),
        ("tol", "float", (1e-5, 1e-1), True, 1e-3),
    ],
    "gradient_boosting": [
        ("learning_rate", "float", (0.01, 1), True, 0.1),
        ("min_samples_leaf", "int", (1, 200), True, 20),
        ("max_leaf_nodes", "int", (3, 2047), True, 31),
        ("l2_regularization", "float", (1e-10, 1), True, 1e-10),
        ("early_stop", "cat", ["off", "valid", "train"], None, "off"),
        ("n_iter_no_change", "int", (1, 20), False, 10),
        ("validation_fraction", "float", (0.01, 0.4), False, 0.1),
    ],
}
CONDITIONS = {
    "lda": {"classifier:shrinkage_factor": ("classifier:shrinkage", ["manual"])},
    "libsvm_svc": {
        "classifier:degree": ("classifier:kernel", ["poly"]),
        "classifier:coef0": ("classifier:kernel", ["poly", "sigmoid"]),
    },
    "gradient_boosting": {
        "classifier:n_iter_no_change": ("classifier:early_stop", ["valid", "train"]),
        "classifier:validation_fraction": ("classifier:early_stop", ["valid"]),
    },
}
PIPELINE = [
    ("balancing:strategy", "cat", ["none", "weighting"], None, "none"),
    ("imputation:strategy", "cat", ["mean", "median", "most_frequent"], None, "mean"),
    (
        "rescaling:__choice__",
        "cat",
        [
            "minmax",
            "none",
            "normalize",
            "power_transformer",
            "quantile_transformer",
            "robust_scaler",
            "standardize",
        ],
        None,
        "standardize",
    ),
    ("rescaling:quantile_transformer:n_quantiles", "int", (10, 2000), False, 1000),
    ("rescaling:quantile_transformer:output_distribution", "cat", ["normal", "uniform"], None, "normal"),
    ("rescaling:robust_scaler:q_min", "float", (0.001, 0.3), False, 0.25),
    ("rescaling:robust_scaler:q_max", "float", (0.7, 0.999), False, 0.75),
]


def _check_hp(hp, kind, rng, log, default):
    if kind == "cat":
        assert isinstance(hp, CategoricalHyperparameter) and list(hp.choices) == rng
    else:
        assert (hp.lower, hp.upper) == pytest.approx(rng, rel=1e-12) and hp.log == log
        assert type(hp.default_value).__name__.startswith("int" if kind == "int" else "float")
    assert hp.default_value == pytest.approx(default) if kind != "cat" else hp.default_value == default


@pytest.mark.parametrize("family", list(REFERENCE))
def test_space_matches_reference(family):
    cs = configspace(family)
    expected = {f"classifier:{n}": rest for n, *rest in REFERENCE[family]} | {
        n: rest for n, *rest in PIPELINE
    }
    assert set(cs.keys()) == set(expected)
    for name, (kind, rng, log, default) in expected.items():
        _check_hp(cs[name], kind, rng, log, default)
    conds = {
        c.child.name: (c.parent.name, [c.value] if isinstance(c, EqualsCondition) else list(c.values))
        for c in cs.conditions
        if c.parent.name.startswith("classifier:")
    }
    assert conds == CONDITIONS.get(family, {})
    rescaling = {c.child.name: c.value for c in cs.conditions if c.parent.name == "rescaling:__choice__"}
    assert rescaling == {
        "rescaling:quantile_transformer:n_quantiles": "quantile_transformer",
        "rescaling:quantile_transformer:output_distribution": "quantile_transformer",
        "rescaling:robust_scaler:q_min": "robust_scaler",
        "rescaling:robust_scaler:q_max": "robust_scaler",
    }


def _extremes(family):
    """Default, every hyperparameter at its lower end, and at its upper end (categoricals: first / last)."""
    cs = configspace(family)
    yield dict(cs.get_default_configuration())
    for end in (0, -1):
        values = {}
        for hp in cs.values():
            if isinstance(hp, CategoricalHyperparameter):
                values[hp.name] = hp.choices[end]
            else:
                values[hp.name] = (hp.lower, hp.upper)[end]
        yield dict(deactivate_inactive_hyperparameters(values, cs))


@pytest.mark.parametrize("family", [f for f in FAMILIES if FAMILIES[f].space is not None])
def test_builder_fits_default_and_extremes(family):
    rng = np.random.default_rng(0)
    X = rng.uniform(-3, 3, (120, 6)).astype(np.float32)
    y = np.sin(X[:, 0]) + X[:, 1] > 0
    for config in _extremes(family):
        model = build_estimator(family, config, X.shape[1], max_epochs=3, seed=0).fit(X, y)
        assert model.predict(X).shape == (120,)


def test_builder_modern_sklearn_mapping():
    svc = build_estimator("libsvm_svc", dict(configspace("libsvm_svc").get_default_configuration()), 6)[
        "classifier"
    ]
    assert svc.max_iter == -1 and isinstance(svc.max_iter, int)
    gb = dict(configspace("gradient_boosting").get_default_configuration())
    hgb = build_estimator("gradient_boosting", gb, 6)["classifier"]
    assert hgb.loss == "log_loss" and hgb.early_stopping is False and hgb.max_iter == 512
    hgb = build_estimator(
        "gradient_boosting", gb | {"classifier:early_stop": "train", "classifier:n_iter_no_change": 5}, 6
    )["classifier"]
    assert hgb.early_stopping is True and hgb.validation_fraction is None
    mlp = dict(configspace("mlp").get_default_configuration()) | {
        "classifier:hidden_layer_depth": 3,
        "classifier:num_nodes_per_layer": 51,
    }
    net = build_estimator("mlp", mlp, 6, max_epochs=200)["classifier"]
    assert (
        net.hidden_layer_sizes == (51, 51, 51)
        and net.max_iter == 200
        and net.n_iter_no_change == 32
        and net.early_stopping
    )
    rf = dict(configspace("random_forest").get_default_configuration())
    assert build_estimator("random_forest", rf, 42)["classifier"].max_features == int(42**0.5)


@pytest.fixture
def tiny_data():
    rng = np.random.default_rng(1)
    X = rng.uniform(-3, 3, (300, 6)).astype(np.float32)
    return X, np.sin(2 * X[:, 0]) + X[:, 1] > 0


MLP = backends.MLPSchedule(5, 2)


def test_two_trial_smac_search_is_deterministic(tmp_path, tiny_data):
    X, y = tiny_data
    res = backends.smac_search("lda", 0, X, y, backends.Budget(None, 2), 0, MLP, tmp_path)
    assert (
        res.n_trials == 2
        and len(res.history) == 2
        and 0.5 < res.holdout_accuracy <= 1
        and res.ended_by == "trials"
    )
    assert res.history.accuracy.max() == pytest.approx(res.holdout_accuracy)
    # default first, as auto-sklearn
    assert json.loads(res.history.config[0]) == dict(configspace("lda").get_default_configuration())
    again = backends.smac_search("lda", 0, X, y, backends.Budget(None, 2), 0, MLP, tmp_path / "other")
    assert again.config == res.config and again.holdout_accuracy == res.holdout_accuracy


def test_search_resumes_without_running_a_trial_twice(tmp_path, tiny_data, monkeypatch):
    """Killed during its 4th of 6 trials, the rerun fits exactly the 3 missing ones and ends where an
    uninterrupted search ends."""
    X, y = tiny_data
    budget = backends.Budget(None, 6)
    full = backends.smac_search("lda", 0, X, y, budget, 0, MLP, tmp_path / "full")
    real, fits = backends.holdout_accuracy, {"n": 0, "die_at": 4}

    def counting(*args, **kwargs):
        fits["n"] += 1
        if fits["n"] == fits["die_at"]:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(backends, "holdout_accuracy", counting)
    with pytest.raises(KeyboardInterrupt):
        backends.smac_search("lda", 0, X, y, budget, 0, MLP, tmp_path / "killed")
    fits.update(n=0, die_at=None)
    resumed = backends.smac_search("lda", 0, X, y, budget, 0, MLP, tmp_path / "killed")
    assert fits["n"] == 3 and resumed.n_trials == 6
    assert resumed.history.config.tolist() == full.history.config.tolist()
    assert resumed.config == full.config and resumed.holdout_accuracy == full.holdout_accuracy
    fits["n"] = 0
    backends.smac_search("lda", 0, X, y, budget, 0, MLP, tmp_path / "killed")
    assert fits["n"] == 0  # a finished search is all replay


def test_paper_backend(tiny_data):
    X, y = tiny_data
    res = backends.paper_search("mlp", 3, X, y, 0, MLP)
    c = res.config
    assert (
        c["classifier:hidden_layer_depth"],
        c["classifier:num_nodes_per_layer"],
        c["classifier:activation"],
    ) == (3, 51, "relu")
    assert paper_configuration("gradient_boosting", 3) == dict(
        configspace("gradient_boosting").get_default_configuration()
    )
    with pytest.raises(PipelineError, match="Table 1 has MLPs for L in"):
        paper_configuration("mlp", 2)


def test_autosklearn_backend(tmp_path, tiny_data):
    try:
        backends.autosklearn_python()
    except PipelineError as exc:
        pytest.skip(f"auto-sklearn environment missing: {exc}")
    X, y = tiny_data
    res = backends.autosklearn_search("lda", 0, X, y, backends.Budget(30, None), 0, tmp_path)
    assert res.backend == "autosklearn" and res.n_trials >= 1 and 0.5 < res.holdout_accuracy <= 1
    build_estimator("lda", dict(configspace("lda").get_default_configuration()) | res.config, 6).fit(X, y)


def test_autosklearn_backend_missing_env_names_the_command(tmp_path):
    with pytest.raises(PipelineError, match="make autosklearn-env"):
        backends.autosklearn_python(tmp_path / "nowhere")


def test_same_seed_same_model_even_when_rescaling_subsamples():
    rng = np.random.default_rng(2)
    X = rng.normal(size=(12_000, 3))  # above QuantileTransformer's 10k-row subsample
    y = X[:, 0] > 0
    cfg = dict(configspace("lda").get_default_configuration()) | {
        "rescaling:__choice__": "quantile_transformer",
        "rescaling:quantile_transformer:n_quantiles": 1000,
        "rescaling:quantile_transformer:output_distribution": "normal",
    }
    a, b = (build_estimator("lda", cfg, 3, seed=7).fit(X, y)["rescaling"].quantiles_ for _ in range(2))
    np.testing.assert_array_equal(a, b)


def test_registry_is_the_one_list_of_families(tmp_path):
    from typing import get_args

    from pipeline.engine.config import FamilyName, Net, Searched
    from pipeline.learning.names import model_name

    assert get_args(FamilyName) == tuple(FAMILIES)  # params accept exactly the registry's families
    assert set(get_args(Searched)) | set(get_args(Net)) == set(FAMILIES) and not set(
        get_args(Searched)
    ) & set(get_args(Net))
    shorts = [f.short for f in FAMILIES.values()]
    assert (
        len(set(shorts)) == len(shorts)
        and model_name("gradient_boosting", 3) == "GB3"
        and model_name("mlp", 3, "paper") == "MLP3 (paper)"
    )
    assert (
        model_name("nerf_mlp_bn", None, "paper", "learned") == "NeRF_MLP+BN (learned freq.)"
        and model_name("mlp_torch", 3, "paper") == "PT-MLP3"
    )
    assert [f.name for f in FAMILIES.values() if f.autosklearn is None and f.space is not None] == ["xgboost"]
    with pytest.raises(ValueError, match="not searched"):
        configspace("nerf")
    with pytest.raises(PipelineError, match="not an auto-sklearn 0.15 classifier"):
        backends.autosklearn_search(
            "xgboost", 0, np.zeros((4, 2)), np.zeros(4, bool), backends.Budget(10, None), 0, tmp_path
        )

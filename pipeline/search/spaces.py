"""auto-sklearn 0.15.0's single-classifier search spaces as ConfigSpace objects.

Read from autosklearn/pipeline/components/classification/*.py at v0.15.0 (feature_preprocessor fixed to
no_preprocessing), together with the pipeline choices auto-sklearn still searches with one classifier:
balancing, imputation and rescaling. Names follow auto-sklearn's with the long data_preprocessor prefix
cut: 'classifier:<hp>', 'balancing:strategy', 'imputation:strategy', 'rescaling:__choice__',
'rescaling:<method>:<hp>'. `xgboost` is not in auto-sklearn 0.15: its space follows auto-sklearn 0.4's
xgradient_boosting component (the last release that had one).
"""

from __future__ import annotations

from ConfigSpace import (
    CategoricalHyperparameter,
    ConfigurationSpace,
    EqualsCondition,
    InCondition,
    UniformFloatHyperparameter,
    UniformIntegerHyperparameter,
)

from pipeline.config import FAMILIES

RESCALERS = ("minmax", "none", "normalize", "power_transformer", "quantile_transformer", "robust_scaler", "standardize")


def _f(name, lo, hi, default, log=False):
    return UniformFloatHyperparameter(f"classifier:{name}", lo, hi, default_value=default, log=log)


def _i(name, lo, hi, default, log=False):
    return UniformIntegerHyperparameter(f"classifier:{name}", lo, hi, default_value=default, log=log)


def _c(name, choices, default):
    return CategoricalHyperparameter(f"classifier:{name}", list(choices), default_value=default)


def _classifier(cs: ConfigurationSpace, family: str) -> None:
    if family == "mlp":
        cs.add([
            _i("hidden_layer_depth", 1, 3, 1),
            _i("num_nodes_per_layer", 16, 264, 32, log=True),
            _c("activation", ["tanh", "relu"], "relu"),
            _f("alpha", 1e-7, 1e-1, 1e-4, log=True),
            _f("learning_rate_init", 1e-4, 0.5, 1e-3, log=True),
            _c("early_stopping", ["valid", "train"], "valid"),
        ])
    elif family == "lda":
        shrinkage, factor = _c("shrinkage", ["None", "auto", "manual"], "None"), _f("shrinkage_factor", 0.0, 1.0, 0.5)
        cs.add([shrinkage, factor, _f("tol", 1e-5, 1e-1, 1e-4, log=True), EqualsCondition(factor, shrinkage, "manual")])
    elif family == "gaussian_nb":
        pass  # auto-sklearn's GaussianNB has no hyperparameters
    elif family == "random_forest":
        cs.add([
            _c("criterion", ["gini", "entropy"], "gini"),
            _f("max_features", 0.0, 1.0, 0.5),
            _i("min_samples_split", 2, 20, 2),
            _i("min_samples_leaf", 1, 20, 1),
            _c("bootstrap", ["True", "False"], "True"),
        ])
    elif family == "k_nearest_neighbors":
        cs.add([_i("n_neighbors", 1, 100, 1, log=True), _c("weights", ["uniform", "distance"], "uniform"), _c("p", [1, 2], 2)])
    elif family == "libsvm_svc":
        kernel, degree, coef0 = _c("kernel", ["rbf", "poly", "sigmoid"], "rbf"), _i("degree", 2, 5, 3), _f("coef0", -1.0, 1.0, 0.0)
        cs.add([
            _f("C", 0.03125, 32768, 1.0, log=True),
            kernel,
            degree,
            _f("gamma", 3.0517578125e-05, 8, 0.1, log=True),
            coef0,
            _c("shrinking", ["True", "False"], "True"),
            _f("tol", 1e-5, 1e-1, 1e-3, log=True),
            EqualsCondition(degree, kernel, "poly"),
            InCondition(coef0, kernel, ["poly", "sigmoid"]),
        ])
    elif family == "gradient_boosting":
        early, n_iter, frac = _c("early_stop", ["off", "valid", "train"], "off"), _i("n_iter_no_change", 1, 20, 10), _f("validation_fraction", 0.01, 0.4, 0.1)
        cs.add([
            _f("learning_rate", 0.01, 1.0, 0.1, log=True),
            _i("min_samples_leaf", 1, 200, 20, log=True),
            _i("max_leaf_nodes", 3, 2047, 31, log=True),
            _f("l2_regularization", 1e-10, 1.0, 1e-10, log=True),
            early,
            n_iter,
            frac,
            InCondition(n_iter, early, ["valid", "train"]),
            EqualsCondition(frac, early, "valid"),
        ])
    elif family == "xgboost":
        cs.add([
            _i("n_estimators", 50, 500, 100),
            _i("max_depth", 1, 10, 3),
            _f("learning_rate", 0.001, 1.0, 0.1, log=True),
            _f("subsample", 0.01, 1.0, 1.0),
            _f("colsample_bytree", 0.1, 1.0, 1.0),
            _i("min_child_weight", 1, 20, 1),
            _f("reg_alpha", 1e-10, 1e-1, 1e-10, log=True),
            _f("reg_lambda", 1e-10, 1e-1, 1e-10, log=True),
        ])
    else:
        raise ValueError(f"unknown family {family!r}; choose one of {list(FAMILIES)}")


def configspace(family: str, seed: int | None = None) -> ConfigurationSpace:
    """The full search space of one family: classifier plus balancing, imputation and rescaling."""
    cs = ConfigurationSpace(name=family, seed=seed)
    _classifier(cs, family)
    rescaling = CategoricalHyperparameter("rescaling:__choice__", list(RESCALERS), default_value="standardize")
    n_quantiles = UniformIntegerHyperparameter("rescaling:quantile_transformer:n_quantiles", 10, 2000, default_value=1000)
    output = CategoricalHyperparameter("rescaling:quantile_transformer:output_distribution", ["normal", "uniform"], default_value="normal")
    q_min = UniformFloatHyperparameter("rescaling:robust_scaler:q_min", 0.001, 0.3, default_value=0.25)
    q_max = UniformFloatHyperparameter("rescaling:robust_scaler:q_max", 0.7, 0.999, default_value=0.75)
    cs.add([
        CategoricalHyperparameter("balancing:strategy", ["none", "weighting"], default_value="none"),
        CategoricalHyperparameter("imputation:strategy", ["mean", "median", "most_frequent"], default_value="mean"),
        rescaling,
        n_quantiles,
        output,
        q_min,
        q_max,
        EqualsCondition(n_quantiles, rescaling, "quantile_transformer"),
        EqualsCondition(output, rescaling, "quantile_transformer"),
        EqualsCondition(q_min, rescaling, "robust_scaler"),
        EqualsCondition(q_max, rescaling, "robust_scaler"),
    ])
    return cs

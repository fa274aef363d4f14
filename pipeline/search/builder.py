"""One builder from a configuration (a dict over `spaces.configspace(family)`'s names) to an unfitted
scikit-learn Pipeline, used by every backend, the train stage and the paper's configurations.

Mapped for scikit-learn >= 1.x as auto-sklearn 0.15 meant it:
- MLP: auto-sklearn grows epochs by warm start (2, 2, 4, 8, ... up to 512); modern scikit-learn resets
  n_iter_ on every warm-started fit, so that loop is one fit of up to `max_epochs` epochs with the same
  early-stopping rule (tol=1e-4; 'valid' holds out 10%, 'train' watches the training loss) and a patience
  of `patience` epochs (auto-sklearn: 32 of 512; scaled with the cap, or early stopping could never fire). Adam uses its published betas (0.9, 0.999); auto-sklearn's wrapper passes them swapped.
- HistGradientBoosting: loss='log_loss' (not 'auto'), early_stop 'off' -> early_stopping=False,
  'train' -> scored on the training data (validation_fraction=None), max_iter=512.
- SVC: max_iter is the int -1 (modern scikit-learn rejects -1.0).
- String booleans/None of the space become Python values; balancing 'weighting' becomes
  class_weight='balanced' where auto-sklearn weights (random_forest, gradient_boosting, libsvm_svc).
"""

from __future__ import annotations

from typing import Any, Mapping

from sklearn.discriminant_analysis import LinearDiscriminantAnalysis
from sklearn.ensemble import HistGradientBoostingClassifier, RandomForestClassifier
from sklearn.feature_selection import VarianceThreshold
from sklearn.impute import SimpleImputer
from sklearn.naive_bayes import GaussianNB
from sklearn.neighbors import KNeighborsClassifier
from sklearn.neural_network import MLPClassifier
from sklearn.pipeline import Pipeline
from sklearn.preprocessing import (
    MinMaxScaler,
    Normalizer,
    PowerTransformer,
    QuantileTransformer,
    RobustScaler,
    StandardScaler,
)
from sklearn.svm import SVC

RF_TREES = 512  # auto-sklearn's final forest size
HGB_MAX_ITER = 512


def _bool(value: Any) -> bool:
    return value in (True, "True")


def _rescaler(cfg: Mapping[str, Any], seed: int):
    choice = cfg["rescaling:__choice__"]
    if choice == "quantile_transformer":
        return QuantileTransformer(
            n_quantiles=int(cfg["rescaling:quantile_transformer:n_quantiles"]),
            output_distribution=cfg["rescaling:quantile_transformer:output_distribution"],
            random_state=seed,  # it subsamples 10k rows to fit: unseeded, repeats would differ by chance
        )
    if choice == "robust_scaler":
        q = (100 * cfg["rescaling:robust_scaler:q_min"], 100 * cfg["rescaling:robust_scaler:q_max"])
        return RobustScaler(quantile_range=q)
    simple = {"minmax": MinMaxScaler, "normalize": Normalizer, "power_transformer": PowerTransformer, "standardize": StandardScaler}
    return "passthrough" if choice == "none" else simple[choice]()


def _classifier(family: str, c: Mapping[str, Any], n_features: int, max_epochs: int, patience: int, seed: int, weighted: bool):
    balanced = "balanced" if weighted else None
    if family == "mlp":
        return MLPClassifier(
            hidden_layer_sizes=(int(c["num_nodes_per_layer"]),) * int(c["hidden_layer_depth"]),
            activation=c["activation"],
            alpha=c["alpha"],
            learning_rate_init=c["learning_rate_init"],
            early_stopping=c["early_stopping"] == "valid",
            validation_fraction=0.1,
            n_iter_no_change=patience,
            tol=1e-4,
            solver="adam",
            batch_size="auto",
            shuffle=True,
            max_iter=max_epochs,
            random_state=seed,
        )
    if family == "lda":
        shrinkage = c["shrinkage"]
        if shrinkage == "None":
            return LinearDiscriminantAnalysis(solver="svd", tol=c["tol"])
        return LinearDiscriminantAnalysis(solver="lsqr", shrinkage="auto" if shrinkage == "auto" else c["shrinkage_factor"], tol=c["tol"])
    if family == "gaussian_nb":
        return GaussianNB()
    if family == "random_forest":
        return RandomForestClassifier(
            n_estimators=RF_TREES,
            criterion=c["criterion"],
            max_features=max(1, int(n_features ** c["max_features"])),
            min_samples_split=int(c["min_samples_split"]),
            min_samples_leaf=int(c["min_samples_leaf"]),
            bootstrap=_bool(c["bootstrap"]),
            max_depth=None,
            class_weight=balanced,
            random_state=seed,
            n_jobs=1,
        )
    if family == "k_nearest_neighbors":
        return KNeighborsClassifier(n_neighbors=int(c["n_neighbors"]), weights=c["weights"], p=int(c["p"]), n_jobs=1)
    if family == "libsvm_svc":
        return SVC(
            C=c["C"],
            kernel=c["kernel"],
            degree=int(c.get("degree", 3)),
            gamma=c["gamma"],
            coef0=c.get("coef0", 0.0),
            shrinking=_bool(c["shrinking"]),
            tol=c["tol"],
            max_iter=-1,
            class_weight=balanced,
            decision_function_shape="ovr",
            random_state=seed,
        )
    if family == "gradient_boosting":
        early = c["early_stop"]
        return HistGradientBoostingClassifier(
            loss="log_loss",
            learning_rate=c["learning_rate"],
            max_iter=HGB_MAX_ITER,
            min_samples_leaf=int(c["min_samples_leaf"]),
            max_depth=None,
            max_leaf_nodes=int(c["max_leaf_nodes"]),
            max_bins=255,
            l2_regularization=c["l2_regularization"],
            tol=1e-7,
            scoring="loss",
            early_stopping=early != "off",
            n_iter_no_change=int(c.get("n_iter_no_change", 10)),
            validation_fraction=c["validation_fraction"] if early == "valid" else None,
            class_weight=balanced,
            random_state=seed,
        )
    if family == "xgboost":
        from xgboost import (
            XGBClassifier,  # imported here: xgboost is slow to import and only this family needs it
        )

        return XGBClassifier(
            n_estimators=int(c["n_estimators"]),
            max_depth=int(c["max_depth"]),
            learning_rate=c["learning_rate"],
            subsample=c["subsample"],
            colsample_bytree=c["colsample_bytree"],
            min_child_weight=c["min_child_weight"],
            reg_alpha=c["reg_alpha"],
            reg_lambda=c["reg_lambda"],
            tree_method="hist",
            n_jobs=1,
            random_state=seed,
        )
    raise ValueError(f"unknown family {family!r}")


def build_estimator(family: str, config: Mapping[str, Any], n_features: int, max_epochs: int = 512, patience: int = 32, seed: int = 0) -> Pipeline:
    """Unfitted Pipeline(imputation, VarianceThreshold, rescaling, classifier) for one configuration."""
    clf_params = {k.split(":", 1)[1]: v for k, v in config.items() if k.startswith("classifier:")}
    weighted = config["balancing:strategy"] == "weighting"
    return Pipeline([
        ("imputation", SimpleImputer(strategy=config["imputation:strategy"])),
        ("variance", VarianceThreshold(0.0)),
        ("rescaling", _rescaler(config, seed)),
        ("classifier", _classifier(family, clf_params, n_features, max_epochs, patience, seed, weighted)),
    ])

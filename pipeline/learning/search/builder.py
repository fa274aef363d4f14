"""One builder from a configuration (a dict over `spaces.configspace(family)`'s names) to an unfitted
scikit-learn Pipeline, used by every backend, the train stage and the paper's configurations: the
pipeline steps auto-sklearn searches, then the family's classifier from the registry (pipeline.learning.families,
which says how each maps onto scikit-learn >= 1.x).
"""

from __future__ import annotations

from typing import Any, Mapping

from sklearn.feature_selection import VarianceThreshold
from sklearn.impute import SimpleImputer
from sklearn.pipeline import Pipeline
from sklearn.preprocessing import (
    MinMaxScaler,
    Normalizer,
    PowerTransformer,
    QuantileTransformer,
    RobustScaler,
    StandardScaler,
)

from pipeline.learning.families import Engine, Fit
from pipeline.learning.families import family as family_of


def _rescaler(cfg: Mapping[str, Any], seed: int):
    choice = cfg["rescaling:__choice__"]
    if choice == "quantile_transformer":
        return QuantileTransformer(
            n_quantiles=int(cfg["rescaling:quantile_transformer:n_quantiles"]),
            output_distribution=cfg["rescaling:quantile_transformer:output_distribution"],
            random_state=seed,  # it subsamples 10k rows to fit: unseeded, repeats would differ by chance
        )
    if choice == "robust_scaler":
        # percentiles, as scikit-learn reads them; auto-sklearn 0.15 passes q_min/q_max (0.25/0.75) as they
        # are, which scikit-learn takes for the 0.25th..0.75th percentiles (a deliberate deviation)
        q = (100 * cfg["rescaling:robust_scaler:q_min"], 100 * cfg["rescaling:robust_scaler:q_max"])
        return RobustScaler(quantile_range=q)
    simple = {
        "minmax": MinMaxScaler,
        "normalize": Normalizer,
        "power_transformer": PowerTransformer,
        "standardize": StandardScaler,
    }
    return "passthrough" if choice == "none" else simple[choice]()


def build_estimator(
    family: str,
    config: Mapping[str, Any],
    n_features: int,
    max_epochs: int = 512,
    patience: int = 32,
    seed: int = 0,
    L: int = 0,
    engine: Engine | None = None,
) -> Pipeline:
    """Unfitted Pipeline(imputation, VarianceThreshold, rescaling, classifier) for one configuration; a
    network that encodes raw angles itself (its config: net, frequencies, batch_size, learning_rate) is the
    classifier alone. With `engine`, MLPs and networks train in PyTorch (the train stage); without, an MLP
    is scikit-learn's with `max_epochs` and `patience` in epochs (the search)."""
    fam = family_of(family)
    if fam.encodes:
        return Pipeline(
            [
                (
                    "classifier",
                    fam.build(
                        config,
                        Fit(n_features, max_epochs, patience, seed, weighted=False, L=L, engine=engine),
                    ),
                )
            ]
        )
    clf_params = {k.split(":", 1)[1]: v for k, v in config.items() if k.startswith("classifier:")}
    fit = Fit(
        n_features,
        max_epochs,
        patience,
        seed,
        weighted=config["balancing:strategy"] == "weighting",
        engine=engine,
    )
    return Pipeline(
        [
            ("imputation", SimpleImputer(strategy=config["imputation:strategy"])),
            ("variance", VarianceThreshold(0.0)),
            ("rescaling", _rescaler(config, seed)),
            ("classifier", fam.build(clf_params, fit)),
        ]
    )

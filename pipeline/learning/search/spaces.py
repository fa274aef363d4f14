"""auto-sklearn 0.15.0's single-classifier search spaces as ConfigSpace objects: the family's classifier
hyperparameters (from the registry, pipeline.learning.families) with feature_preprocessor fixed to
no_preprocessing, together with the pipeline choices auto-sklearn still searches with one classifier:
balancing, imputation and rescaling. Names follow auto-sklearn's with the long data_preprocessor prefix
cut: 'classifier:<hp>', 'balancing:strategy', 'imputation:strategy', 'rescaling:__choice__',
'rescaling:<method>:<hp>'. Also the paper's own configuration as a point of that space.
"""

from __future__ import annotations

from ConfigSpace import (
    CategoricalHyperparameter,
    ConfigurationSpace,
    EqualsCondition,
    UniformFloatHyperparameter,
    UniformIntegerHyperparameter,
)

from pipeline.engine.errors import PipelineError
from pipeline.learning.families import family as family_of
from pipeline.learning.families import space_of

RESCALERS = (
    "minmax",
    "none",
    "normalize",
    "power_transformer",
    "quantile_transformer",
    "robust_scaler",
    "standardize",
)


def configspace(family: str, seed: int | None = None) -> ConfigurationSpace:
    """The full search space of one family: classifier plus balancing, imputation and rescaling."""
    cs = ConfigurationSpace(name=family, seed=seed)
    space_of(family, cs)
    rescaling = CategoricalHyperparameter(
        "rescaling:__choice__", list(RESCALERS), default_value="standardize"
    )
    n_quantiles = UniformIntegerHyperparameter(
        "rescaling:quantile_transformer:n_quantiles", 10, 2000, default_value=1000
    )
    output = CategoricalHyperparameter(
        "rescaling:quantile_transformer:output_distribution", ["normal", "uniform"], default_value="normal"
    )
    q_min = UniformFloatHyperparameter("rescaling:robust_scaler:q_min", 0.001, 0.3, default_value=0.25)
    q_max = UniformFloatHyperparameter("rescaling:robust_scaler:q_max", 0.7, 0.999, default_value=0.75)
    cs.add(
        [
            CategoricalHyperparameter("balancing:strategy", ["none", "weighting"], default_value="none"),
            CategoricalHyperparameter(
                "imputation:strategy", ["mean", "median", "most_frequent"], default_value="mean"
            ),
            rescaling,
            n_quantiles,
            output,
            q_min,
            q_max,
            EqualsCondition(n_quantiles, rescaling, "quantile_transformer"),
            EqualsCondition(output, rescaling, "quantile_transformer"),
            EqualsCondition(q_min, rescaling, "robust_scaler"),
            EqualsCondition(q_max, rescaling, "robust_scaler"),
        ]
    )
    return cs


def plain(config: dict) -> dict:
    """JSON-friendly values (numpy scalars from ConfigSpace become Python numbers)."""
    return {k: (v.item() if hasattr(v, "item") else v) for k, v in config.items()}


def paper_configuration(family: str, L: int) -> dict:
    """The paper's configuration: its values where the family's registry entry has them (Table 1 for the
    MLP), auto-sklearn's default configuration for the rest (the paper lists no other values)."""
    config = dict(configspace(family).get_default_configuration())
    paper = family_of(family).paper
    if paper is not None:
        try:
            config.update({f"classifier:{k}": v for k, v in paper(L).items()})
        except KeyError as exc:
            raise PipelineError(f"search.families.{family}: {exc.args[0]}") from None
    return plain(config)

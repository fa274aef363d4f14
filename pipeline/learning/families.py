"""The one registry of model families: per family its short name, auto-sklearn 0.15 search space, the
builder of its scikit-learn estimator, its auto-sklearn name, the paper's configuration, whether its
repeats depend on the seed, whether it is slow to train and which report table it belongs to; the PyTorch
networks of pipeline.learning.encoding_layer are families too (not searched, encoding inside). Adding a family
is one entry here.

Spaces are read from autosklearn/pipeline/components/classification/*.py at v0.15.0; `xgboost` is not
in auto-sklearn 0.15 and follows auto-sklearn 0.4's xgradient_boosting component (the last with one).
Builders map them for scikit-learn >= 1.x as auto-sklearn 0.15 meant it:
- MLP: auto-sklearn grows epochs by warm start (2, 2, 4, 8, ... up to 512); modern scikit-learn resets
  n_iter_ on every warm-started fit, so that loop is one fit of up to `max_epochs` epochs with the same
  early-stopping rule (tol=1e-4; 'valid' holds out 10%, 'train' watches the training loss) and a patience
  of `patience` epochs (auto-sklearn: 32 of 512; scaled with the cap, or early stopping could never fire).
  Adam uses its published betas (0.9, 0.999); auto-sklearn's wrapper passes them swapped.
- HistGradientBoosting: loss='log_loss' (not 'auto'), early_stop 'off' -> early_stopping=False,
  'train' -> scored on the training data (validation_fraction=None), max_iter=512.
- SVC: max_iter is the int -1 (modern scikit-learn rejects -1.0).
- String booleans/None of the space become Python values; balancing 'weighting' becomes
  class_weight='balanced' where auto-sklearn weights (random_forest, gradient_boosting, libsvm_svc).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Mapping

from pipeline.learning.paper_results import ARCHITECTURES

# ConfigSpace and each estimator are imported where a space or an estimator is built, so that reading the
# registry (the params' validation, `status`) imports no model code.

RF_TREES = 64  # auto-sklearn's final forest has 512; on 56k rows that is ~2 min a fit here, 64 trees ~15 s
HGB_MAX_ITER = 512


@dataclass(frozen=True)
class Engine:
    """How the train stage trains every MLP and network (pipeline.learning.training.train_module, PyTorch): until the
    loss on a held-out cut of its rows stops improving, counted in epochs, and where."""

    holdout: float  # share of the training rows held out to watch the loss on
    checks_per_epoch: int  # held-out evaluations per epoch
    # epochs without improvement before the step is cut or it stops; None: none (it trains max_epochs)
    patience: float | None
    decays: int  # plateaus answered by a tenth of the step before one stops it
    max_epochs: int  # cap
    # the MLP configurations' mini-batch; None = their own (scikit-learn's min(200, rows))
    mlp_batch_size: int | None
    device: str = "cpu"  # auto | cpu | cuda


@dataclass(frozen=True)
class Fit:
    """What a builder needs beyond the configuration."""

    n_features: int
    max_epochs: int  # MLP epoch cap of the search's scikit-learn MLPs
    patience: int  # their early-stopping patience (epochs)
    seed: int
    weighted: bool  # balancing:strategy == 'weighting'
    L: int = 0  # encoding level of families that encode raw angles themselves
    engine: Engine | None = None  # the train stage's PyTorch engine; None: the search's scikit-learn MLP


@dataclass(frozen=True, kw_only=True)
class Family:
    """One registry entry: names, search space, estimator builder, auto-sklearn name, the paper's
    configuration, and how the train stage, the export, the planner and the report treat the family."""

    name: str  # params and file name, e.g. 'gradient_boosting'
    short: str  # model name prefix, e.g. 'GB' (GB3: the GB found at L = 3)
    # the classifier's hyperparameters and conditions ('classifier:<hp>'); None: not searched (the paper fixes it)
    space: Callable[[], list] | None
    build: Callable[[Mapping[str, Any], Fit], Any]  # classifier hyperparameters (without prefix) -> estimator
    autosklearn: str | None  # auto-sklearn 0.15's classifier name; None: not in auto-sklearn 0.15
    seeded: bool  # its fit depends on the seed (False: its repeats differ only in their training rows)
    slow: bool  # trained first so that no straggler starts last
    # the report table of its rows: 'mlp' (the paper's Tables 1-2), 'other' (its Table 4), 'nets' (its Table 3)
    table: str
    unbounded: bool = False  # its fit has no iteration cap, so a search trial needs a time cap
    # a PyTorch network that reads raw joint angles and encodes them itself (fixed or learned frequencies)
    encodes: bool = False
    paper: Callable[[int], dict] | None = None  # the paper's classifier hyperparameters for a search L
    # Roles (each read where it is used, never by family name):
    # configurations of layers x nodes whose weights selection.lightest_mlp counts: the lightest exported one
    # is the planner's MLP and one of the export pool's checkers
    layered: bool = False
    pool: bool = False  # its incumbent is retrained on the export pool as a checker at the paper's scale
    boosted: bool = False  # boosted trees: set beside the paper's best classical model, its gradient boosting
    table_1: bool = False  # a network whose body is the paper's Table 1 MLP of train.net_mlp (PT-MLP3)


def _f(name, lo, hi, default, log=False):
    from ConfigSpace import UniformFloatHyperparameter

    return UniformFloatHyperparameter(f"classifier:{name}", lo, hi, default_value=default, log=log)


def _i(name, lo, hi, default, log=False):
    from ConfigSpace import UniformIntegerHyperparameter

    return UniformIntegerHyperparameter(f"classifier:{name}", lo, hi, default_value=default, log=log)


def _c(name, choices, default):
    from ConfigSpace import CategoricalHyperparameter

    return CategoricalHyperparameter(f"classifier:{name}", list(choices), default_value=default)


def _bool(value: Any) -> bool:
    return value in (True, "True")


def _gnb(c, fit: Fit):
    from sklearn.naive_bayes import GaussianNB

    return GaussianNB()


def _mlp_space():
    return [
        _i("hidden_layer_depth", 1, 3, 1),
        _i("num_nodes_per_layer", 16, 264, 32, log=True),
        _c("activation", ["tanh", "relu"], "relu"),
        _f("alpha", 1e-7, 1e-1, 1e-4, log=True),
        _f("learning_rate_init", 1e-4, 0.5, 1e-3, log=True),
        _c("early_stopping", ["valid", "train"], "valid"),
    ]


def _mlp(c, fit: Fit):
    hidden = (int(c["num_nodes_per_layer"]),) * int(c["hidden_layer_depth"])
    # the train stage: the same configuration in the PyTorch engine (its early_stopping is the engine's rule)
    if fit.engine is not None:
        from pipeline.learning.estimators import TorchMLP

        e = fit.engine
        return TorchMLP(
            hidden_layer_sizes=hidden,
            activation=c["activation"],
            alpha=c["alpha"],
            learning_rate_init=c["learning_rate_init"],
            batch_size=e.mlp_batch_size,
            epochs=e.max_epochs,
            patience=e.patience,
            checks_per_epoch=e.checks_per_epoch,
            decays=e.decays,
            holdout=e.holdout,
            seed=fit.seed,
            device=e.device,
        )
    from sklearn.neural_network import MLPClassifier

    return MLPClassifier(
        hidden_layer_sizes=hidden,
        activation=c["activation"],
        alpha=c["alpha"],
        learning_rate_init=c["learning_rate_init"],
        early_stopping=c["early_stopping"] == "valid",
        validation_fraction=0.1,
        n_iter_no_change=fit.patience,
        tol=1e-4,
        solver="adam",
        batch_size="auto",
        shuffle=True,
        max_iter=fit.max_epochs,
        random_state=fit.seed,
    )


def _mlp_paper(L: int) -> dict:
    """The paper's Table 1: three equal layers of N neurons and an activation, per search L."""
    by_L = {a["L"]: a for a in ARCHITECTURES.values()}
    if L not in by_L:
        raise KeyError(f"the paper's Table 1 has MLPs for L in {sorted(by_L)} only, got {L}")
    return {"hidden_layer_depth": 3, "num_nodes_per_layer": by_L[L]["N"], "activation": by_L[L]["activation"]}


def _lda_space():
    from ConfigSpace import EqualsCondition

    shrinkage, factor = (
        _c("shrinkage", ["None", "auto", "manual"], "None"),
        _f("shrinkage_factor", 0.0, 1.0, 0.5),
    )
    return [
        shrinkage,
        factor,
        _f("tol", 1e-5, 1e-1, 1e-4, log=True),
        EqualsCondition(factor, shrinkage, "manual"),
    ]


def _lda(c, fit: Fit):
    from sklearn.discriminant_analysis import LinearDiscriminantAnalysis

    if c["shrinkage"] == "None":
        return LinearDiscriminantAnalysis(solver="svd", tol=c["tol"])
    return LinearDiscriminantAnalysis(
        solver="lsqr", shrinkage="auto" if c["shrinkage"] == "auto" else c["shrinkage_factor"], tol=c["tol"]
    )


def _rf_space():
    return [
        _c("criterion", ["gini", "entropy"], "gini"),
        _f("max_features", 0.0, 1.0, 0.5),
        _i("min_samples_split", 2, 20, 2),
        _i("min_samples_leaf", 1, 20, 1),
        _c("bootstrap", ["True", "False"], "True"),
    ]


def _rf(c, fit: Fit):
    from sklearn.ensemble import RandomForestClassifier

    return RandomForestClassifier(
        n_estimators=RF_TREES,
        criterion=c["criterion"],
        max_features=max(1, int(fit.n_features ** c["max_features"])),
        min_samples_split=int(c["min_samples_split"]),
        min_samples_leaf=int(c["min_samples_leaf"]),
        bootstrap=_bool(c["bootstrap"]),
        max_depth=None,
        class_weight="balanced" if fit.weighted else None,
        random_state=fit.seed,
        n_jobs=1,
    )


def _knn_space():
    return [
        _i("n_neighbors", 1, 100, 1, log=True),
        _c("weights", ["uniform", "distance"], "uniform"),
        _c("p", [1, 2], 2),
    ]


def _knn(c, fit: Fit):
    from sklearn.neighbors import KNeighborsClassifier

    return KNeighborsClassifier(
        n_neighbors=int(c["n_neighbors"]), weights=c["weights"], p=int(c["p"]), n_jobs=1
    )


def _svc_space():
    from ConfigSpace import EqualsCondition, InCondition

    kernel, degree, coef0 = (
        _c("kernel", ["rbf", "poly", "sigmoid"], "rbf"),
        _i("degree", 2, 5, 3),
        _f("coef0", -1.0, 1.0, 0.0),
    )
    return [
        _f("C", 0.03125, 32768, 1.0, log=True),
        kernel,
        degree,
        _f("gamma", 3.0517578125e-05, 8, 0.1, log=True),
        coef0,
        _c("shrinking", ["True", "False"], "True"),
        _f("tol", 1e-5, 1e-1, 1e-3, log=True),
        EqualsCondition(degree, kernel, "poly"),
        InCondition(coef0, kernel, ["poly", "sigmoid"]),
    ]


def _svc(c, fit: Fit):
    from sklearn.svm import SVC

    return SVC(
        C=c["C"],
        kernel=c["kernel"],
        degree=int(c.get("degree", 3)),
        gamma=c["gamma"],
        coef0=c.get("coef0", 0.0),
        shrinking=_bool(c["shrinking"]),
        tol=c["tol"],
        max_iter=-1,
        class_weight="balanced" if fit.weighted else None,
        decision_function_shape="ovr",
        random_state=fit.seed,
    )


def _gb_space():
    from ConfigSpace import EqualsCondition, InCondition

    early, n_iter, frac = (
        _c("early_stop", ["off", "valid", "train"], "off"),
        _i("n_iter_no_change", 1, 20, 10),
        _f("validation_fraction", 0.01, 0.4, 0.1),
    )
    return [
        _f("learning_rate", 0.01, 1.0, 0.1, log=True),
        _i("min_samples_leaf", 1, 200, 20, log=True),
        _i("max_leaf_nodes", 3, 2047, 31, log=True),
        _f("l2_regularization", 1e-10, 1.0, 1e-10, log=True),
        early,
        n_iter,
        frac,
        InCondition(n_iter, early, ["valid", "train"]),
        EqualsCondition(frac, early, "valid"),
    ]


def _gb(c, fit: Fit):
    from sklearn.ensemble import HistGradientBoostingClassifier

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
        class_weight="balanced" if fit.weighted else None,
        random_state=fit.seed,
    )


def _xgb_space():
    return [
        _i("n_estimators", 50, 500, 100),
        _i("max_depth", 1, 10, 3),
        _f("learning_rate", 0.001, 1.0, 0.1, log=True),
        _f("subsample", 0.01, 1.0, 1.0),
        _f("colsample_bytree", 0.1, 1.0, 1.0),
        _i("min_child_weight", 1, 20, 1),
        _f("reg_alpha", 1e-10, 1e-1, 1e-10, log=True),
        _f("reg_lambda", 1e-10, 1e-1, 1e-10, log=True),
    ]


def _xgb(c, fit: Fit):
    # imported here: xgboost is slow to import and only this family needs it
    from xgboost import XGBClassifier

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
        random_state=fit.seed,
    )


def _net(c, fit: Fit):
    from pipeline.learning.estimators import NetClassifier

    e = fit.engine
    if e is None:
        raise ValueError("the PyTorch networks train only in the engine (Fit.engine)")
    return NetClassifier(
        net=c["net"],
        L=fit.L,
        frequencies=c["frequencies"],
        epochs=e.max_epochs,
        batch_size=int(c["batch_size"]),
        learning_rate=float(c["learning_rate"]),
        seed=fit.seed,
        patience=e.patience,
        checks_per_epoch=e.checks_per_epoch,
        decays=e.decays,
        holdout=e.holdout,
        device=e.device,
    )


FAMILIES: dict[str, Family] = {
    f.name: f
    for f in (
        Family(
            name="mlp",
            short="MLP",
            space=_mlp_space,
            build=_mlp,
            autosklearn="mlp",
            seeded=True,
            slow=True,
            table="mlp",
            paper=_mlp_paper,
            layered=True,
        ),
        Family(
            name="lda",
            short="LDA",
            space=_lda_space,
            build=_lda,
            autosklearn="lda",
            seeded=False,
            slow=False,
            table="other",
        ),
        Family(
            name="gaussian_nb",
            short="GNB",
            space=list,
            build=_gnb,
            autosklearn="gaussian_nb",
            seeded=False,
            slow=False,
            table="other",
        ),
        Family(
            name="random_forest",
            short="RF",
            space=_rf_space,
            build=_rf,
            autosklearn="random_forest",
            seeded=True,
            slow=True,
            table="other",
        ),
        Family(
            name="k_nearest_neighbors",
            short="KNN",
            space=_knn_space,
            build=_knn,
            autosklearn="k_nearest_neighbors",
            seeded=False,
            slow=False,
            table="other",
        ),
        # libsvm's fit has no iteration cap (max_iter=-1)
        Family(
            name="libsvm_svc",
            short="SVM",
            space=_svc_space,
            build=_svc,
            autosklearn="libsvm_svc",
            seeded=False,
            slow=True,
            table="other",
            unbounded=True,
        ),
        # its seed matters only with early stopping
        Family(
            name="gradient_boosting",
            short="GB",
            space=_gb_space,
            build=_gb,
            autosklearn="gradient_boosting",
            seeded=True,
            slow=False,
            table="other",
            boosted=True,
        ),
        Family(
            name="xgboost",
            short="XGB",
            space=_xgb_space,
            build=_xgb,
            autosklearn=None,
            seeded=True,
            slow=False,
            table="other",
            boosted=True,
            pool=True,
        ),
        # PyTorch networks (pipeline.learning.encoding_layer) at the paper's fixed architectures: the original
        # NeRF, its MLP, the MLP with batch normalisation, and a Table 1 MLP in PyTorch (PT-MLP3)
        *(
            Family(
                name=name,
                short=short,
                space=None,
                build=_net,
                autosklearn=None,
                seeded=True,
                slow=slow,
                table="nets",
                encodes=True,
                table_1=table_1,
            )
            for name, short, slow, table_1 in (
                ("nerf", "NeRF", True, False),
                ("nerf_mlp", "NeRF_MLP", True, False),
                ("nerf_mlp_bn", "NeRF_MLP+BN", True, False),
                ("mlp_torch", "PT-MLP", False, True),
            )
        ),
    )
}


def family(name: str) -> Family:
    """The registry entry of family `name`; ValueError naming the choices for an unknown one."""
    try:
        return FAMILIES[name]
    except KeyError:
        raise ValueError(f"unknown family {name!r}; choose one of {list(FAMILIES)}") from None


def space_of(name: str, cs) -> None:
    """Add family `name`'s classifier hyperparameters to `cs`."""
    space = family(name).space
    if space is None:
        raise ValueError(
            f"family {name!r} is not searched (the paper fixes its architecture); train it through train.nets"
        )
    cs.add(space())

"""scikit-learn estimators over the training loop: NetClassifier (a CollisionNet: raw angles in, its
encoding inside) and TorchMLP (a scikit-learn MLPClassifier configuration trained in the loop, its weights
then a plain fitted MLPClassifier)."""

from __future__ import annotations

import math

import numpy as np
import torch
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.utils.multiclass import check_classification_targets, type_of_target
from sklearn.utils.validation import check_is_fitted, validate_data

from pipeline.learning.bodies import Body, Layer
from pipeline.learning.encoding_layer import FREQUENCY_MODES, CollisionNet
from pipeline.learning.training import Threads, Trained, train_module


def _record(estimator, done: Trained) -> None:
    """The engine's account of a training as the estimator's learned attributes."""
    estimator.loss_curve_, estimator.n_iter_, estimator.n_updates_ = (
        done.loss_curve,
        len(done.loss_curve),
        done.n_updates,
    )
    estimator.best_epoch_, estimator.capped_ = done.best_epoch, done.capped


class NetClassifier(ClassifierMixin, BaseEstimator):
    """Train a CollisionNet (raw angles in, its encoding inside) with `train_module`: for `epochs` epochs (the
    paper's protocol: no early stopping), or with `patience` (epochs) until its held-out loss stops
    improving, at most `epochs`; the same seed gives the same weights.

    Learned attributes: module_ (the trained CollisionNet, eval mode, on the CPU), loss_curve_ (mean training
    loss per epoch), n_iter_ (epochs run), n_updates_, best_epoch_ (epochs run when the kept weights were
    reached), capped_ (ran to the epoch cap), frequencies_
    ((L, dof) frequencies after training), classes_."""

    def __init__(
        self,
        net: str = "nerf",
        L: int = 0,
        *,
        frequencies: str = "fixed",
        epochs: int = 30,
        batch_size: int = 256,
        learning_rate: float = 1e-3,
        seed: int = 0,
        threads: int = 1,
        patience: float | None = None,
        checks_per_epoch: int = 4,
        decays: int = 0,
        holdout: float = 0.1,
        device: str = "cpu",
    ):
        self.net = net
        self.L = L
        self.frequencies = frequencies
        self.epochs = epochs
        self.batch_size = batch_size
        self.learning_rate = learning_rate
        self.seed = seed
        self.threads = threads
        self.patience = patience
        self.checks_per_epoch = checks_per_epoch
        self.decays = decays
        self.holdout = holdout
        self.device = device

    def fit(self, X: np.ndarray, y: np.ndarray) -> "NetClassifier":
        """X (n, dof) raw joint angles, y (n,) two classes (collision the second, as np.unique orders them)."""
        if self.frequencies not in FREQUENCY_MODES:
            raise ValueError(f"frequencies must be one of {FREQUENCY_MODES}, got {self.frequencies!r}")
        X, target = self._rows(X, y)
        with Threads(self.threads):
            torch.manual_seed(self.seed)  # weight initialisation
            self.module_ = CollisionNet(self.net, X.shape[1], self.L, self.frequencies == "learned")
            done = train_module(
                self.module_,
                X,
                target,
                batch_size=self.batch_size,
                learning_rate=self.learning_rate,
                seed=self.seed,
                epochs=self.epochs,
                patience=self.patience,
                checks_per_epoch=self.checks_per_epoch,
                decays=self.decays,
                holdout=self.holdout,
                device=self.device,
            )
        _record(self, done)
        self.frequencies_ = self.module_.encoding.frequencies.detach().numpy().copy()
        return self

    def _rows(self, X: np.ndarray, y: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        """Validated rows as tensors: (X (n, dof) float64, target (n,) float32: 1 for the second class);
        sets classes_ and n_features_in_."""
        # finite 2-D dense rows, one label each; sets n_features_in_
        X, y = validate_data(self, X, y, dtype=np.float64)
        check_classification_targets(y)
        kind = type_of_target(y, input_name="y", raise_unknown=True)
        if kind != "binary":
            raise ValueError(
                f"Only binary classification is supported (free / collision). The type of the target is {kind}."
            )
        self.classes_, index = np.unique(y, return_inverse=True)
        if len(self.classes_) < 2:
            raise ValueError(
                f"NetClassifier needs samples of 2 classes (free and collision); y has only "
                f"one class: {self.classes_[0]!r}"
            )
        X = torch.from_numpy(np.array(X, dtype=np.float64))  # a copy: X may be a read-only memory map
        target = torch.as_tensor(index.astype(np.float32))
        return X, target

    def decision_function(self, X: np.ndarray) -> np.ndarray:
        """Logits (n,) of the second class (collision)."""
        check_is_fitted(self)
        X = validate_data(self, X, dtype=np.float64, reset=False)
        with Threads(self.threads), torch.no_grad():
            return self.module_(torch.from_numpy(np.array(X, dtype=np.float64))).numpy().astype(np.float64)

    def predict_proba(self, X: np.ndarray) -> np.ndarray:
        """(n, dof) raw joint angles -> (n, 2) class probabilities; the second (collision) is the
        logit's sigmoid."""
        p = 1.0 / (1.0 + np.exp(-self.decision_function(X)))
        return np.stack([1 - p, p], axis=1)

    def predict(self, X: np.ndarray) -> np.ndarray:
        """(n, dof) raw joint angles -> (n,) labels: the second class (collision) where the logit > 0."""
        collides = self.decision_function(X) > 0
        return self.classes_[collides.astype(int)]

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.classifier_tags.multi_class = False  # binary: free or collision
        return tags


class TorchMLP(ClassifierMixin, BaseEstimator):
    """A scikit-learn MLPClassifier configuration (layers, activation, alpha, learning rate, batch) trained
    by `train_module` until its held-out loss stops improving. It reads the rows the Pipeline's earlier
    steps give it (encoded, rescaled float32), initialises as scikit-learn does (Glorot uniform), and its
    trained weights become `mlp_`, a plain fitted MLPClassifier: prediction, ONNX export and gradients
    are scikit-learn's.

    Learned attributes: mlp_, classes_, loss_curve_, n_iter_ (epochs run), n_updates_, best_epoch_, capped_."""

    def __init__(
        self,
        hidden_layer_sizes: tuple[int, ...] = (100,),
        activation: str = "relu",
        alpha: float = 1e-4,
        learning_rate_init: float = 1e-3,
        *,
        batch_size: int | None = None,
        epochs: int = 200,
        patience: float | None = 10,
        checks_per_epoch: int = 4,
        decays: int = 2,
        holdout: float = 0.1,
        seed: int = 0,
        threads: int = 1,
        device: str = "cpu",
    ):
        self.hidden_layer_sizes = hidden_layer_sizes
        self.activation = activation
        self.alpha = alpha
        self.learning_rate_init = learning_rate_init
        self.batch_size = batch_size
        self.epochs = epochs
        self.patience = patience
        self.checks_per_epoch = checks_per_epoch
        self.decays = decays
        self.holdout = holdout
        self.seed = seed
        self.threads = threads
        self.device = device

    def fit(self, X: np.ndarray, y: np.ndarray) -> "TorchMLP":
        """X (n, n_features) rows as the Pipeline's earlier steps give them, y (n,) 0/1 labels
        (1 = collision); trains the network and stores it as `mlp_`. Returns self."""
        X = np.asarray(X, dtype=np.float32)
        y = np.asarray(y)
        # None: scikit-learn's 'auto'
        batch = min(200, len(X)) if self.batch_size is None else self.batch_size
        with Threads(self.threads):
            torch.manual_seed(self.seed)
            body = self._initialised(X.shape[1])
            done = train_module(
                body,
                torch.from_numpy(X.copy()),
                torch.as_tensor(y.astype(np.float32)),
                batch_size=batch,
                learning_rate=self.learning_rate_init,
                seed=self.seed,
                epochs=self.epochs,
                patience=self.patience,
                checks_per_epoch=self.checks_per_epoch,
                decays=self.decays,
                holdout=self.holdout,
                l2=self.alpha,
                device=self.device,
            )
        self.mlp_ = self._as_sklearn(body, done, batch, y)
        self.classes_ = self.mlp_.classes_
        _record(self, done)
        return self

    def _initialised(self, n_features: int) -> Body:
        """The configuration's network, initialised as scikit-learn does (Glorot uniform)."""
        body = Body([Layer(int(w), self.activation) for w in self.hidden_layer_sizes], n_features, None)
        factor = 2.0 if self.activation == "logistic" else 6.0  # scikit-learn's _init_coef
        with torch.no_grad():
            for lin in [block[0] for block in body.hidden] + [body.output]:
                bound = math.sqrt(factor / (lin.in_features + lin.out_features))
                lin.weight.uniform_(-bound, bound)
                lin.bias.uniform_(-bound, bound)
        return body

    def _as_sklearn(self, body: Body, done: Trained, batch: int, y: np.ndarray):
        """The trained `body` as a fitted scikit-learn MLPClassifier of this configuration."""
        from sklearn.neural_network import MLPClassifier
        from sklearn.preprocessing import LabelBinarizer

        mlp = MLPClassifier(
            hidden_layer_sizes=tuple(self.hidden_layer_sizes),
            activation=self.activation,
            alpha=self.alpha,
            learning_rate_init=self.learning_rate_init,
            batch_size=batch,
            random_state=self.seed,
        )
        linears = [block[0] for block in body.hidden] + [body.output]
        mlp.coefs_ = [lin.weight.detach().double().numpy().T.copy() for lin in linears]
        mlp.intercepts_ = [lin.bias.detach().double().numpy().copy() for lin in linears]
        mlp._label_binarizer = LabelBinarizer().fit(y)
        mlp.classes_ = mlp._label_binarizer.classes_
        mlp.n_features_in_, mlp.n_layers_, mlp.n_outputs_, mlp.out_activation_ = (
            body.in_features,
            len(linears) + 1,
            1,
            "logistic",
        )
        mlp.loss_curve_, mlp.n_iter_, mlp.t_ = done.loss_curve, len(done.loss_curve), done.n_updates * batch
        return mlp

    def predict_proba(self, X: np.ndarray) -> np.ndarray:
        """(n, n_features) rows -> (n, 2) class probabilities, from `mlp_`."""
        return self.mlp_.predict_proba(X)

    def predict(self, X: np.ndarray) -> np.ndarray:
        """(n, n_features) rows -> (n,) class labels, from `mlp_`."""
        return self.mlp_.predict(X)

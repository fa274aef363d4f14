"""PyTorch networks of the paper's Fig. "architectures" (b)-(d) and its Table 1 MLPs, behind a positional
encoding layer whose frequencies are fixed (the paper's 2^k pi) or learned (its future work), and a
scikit-learn-style classifier that trains them with Adam on binary cross-entropy.

Shapes: theta (n, dof) float64 radians -> Encoding -> (n, dof (1 + 2L)) -> body -> (n,) collision logits. The
sigmoid of the paper's output neuron is folded into the loss (BCEWithLogitsLoss, the numerically stable
form of sigmoid + binary cross-entropy) and into `predict_proba`.

Choices where the paper is not explicit (one place, listed in docs/protocol.md's deliberate deviations):
- "skip connection to the 6th layer" is NeRF's own: the network input is concatenated to the input of
  the 6th hidden layer, which so reads 256 + in_features values (NeRF's `skips=[4]`, 0-based).
- NeRF_MLP's 8th hidden layer is linear (no activation) and its 10th (128 wide) has a sigmoid; "BN
  before each ReLU" is Linear -> BatchNorm1d -> ReLU on every ReLU layer, none on the linear or sigmoid one.
- The angles come in as float64 and the encoding is computed in float64 (2^15 pi theta loses its
  fractional digits in float32); its output, and the network, are float32.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np
import torch
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.utils.multiclass import check_classification_targets, type_of_target
from sklearn.utils.validation import check_is_fitted, validate_data
from torch import nn

from pipeline.learning import encoding
from pipeline.learning.encoding import encoded_width
from pipeline.learning.paper_results import ARCHITECTURES

SKIP_LAYER = 6  # 1-based hidden layer whose input is [previous layer's output, network input]
NERF_WIDTH = 256
FREQUENCY_MODES = ("fixed", "learned")


@dataclass(frozen=True)
class Layer:
    """One hidden layer of a Body: width, activation, and whether BatchNorm1d precedes the activation."""

    width: int
    activation: str  # 'relu' | 'tanh' | 'sigmoid' | 'linear'
    batch_norm: bool = False  # BatchNorm1d between the Linear and the activation


def _nerf_mlp(batch_norm: bool) -> list[Layer]:
    layers = [Layer(NERF_WIDTH, "relu", batch_norm) for _ in range(9)] + [Layer(128, "sigmoid")]
    layers[7] = Layer(NERF_WIDTH, "linear")  # the 8th
    return layers


def layers_of(name: str) -> tuple[list[Layer], int | None]:
    """Hidden layers and skip layer (1-based, None: no skip) of a network: 'nerf', 'nerf_mlp',
    'nerf_mlp_bn', 'mlp<L>' for the paper's Table 1 MLP<L> (three equal layers), or an activation and
    widths such as 'relu32x32' (the paper's 2D study: two hidden ReLU layers of 32)."""
    plain = re.fullmatch(r"(relu|tanh)(\d+(?:x\d+)*)", name)
    if plain:
        return [Layer(int(w), plain[1]) for w in plain[2].split("x")], None
    if name == "nerf":
        return [Layer(NERF_WIDTH, "relu") for _ in range(8)], SKIP_LAYER
    if name in ("nerf_mlp", "nerf_mlp_bn"):
        return _nerf_mlp(batch_norm=name == "nerf_mlp_bn"), SKIP_LAYER
    arch = ARCHITECTURES.get(name.upper())
    if arch is None:
        raise ValueError(
            f"unknown network {name!r}; choose nerf, nerf_mlp, nerf_mlp_bn, one of {[k.lower() for k in ARCHITECTURES]} or e.g. relu32x32"
        )
    return [Layer(arch["N"], arch["activation"]) for _ in range(3)], None


_ACTIVATIONS = {"relu": nn.ReLU, "tanh": nn.Tanh, "sigmoid": nn.Sigmoid, "linear": nn.Identity}


class Body(nn.Module):
    """Hidden layers (each Linear [-> BatchNorm1d] -> activation) and one output neuron (a logit)."""

    def __init__(self, layers: list[Layer], in_features: int, skip: int | None):
        super().__init__()
        self.in_features, self.skip = in_features, skip
        blocks, width = [], in_features
        for i, layer in enumerate(layers, start=1):
            fan_in = width + (in_features if i == skip else 0)
            parts = (
                [nn.Linear(fan_in, layer.width)]
                + ([nn.BatchNorm1d(layer.width)] if layer.batch_norm else [])
                + [_ACTIVATIONS[layer.activation]()]
            )
            blocks.append(nn.Sequential(*parts))
            width = layer.width
        self.hidden = nn.ModuleList(blocks)
        self.output = nn.Linear(width, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:  # (n, in_features) -> (n,)
        """Hidden layers (the network input joined to the skip layer's input), then the output neuron."""
        h = x
        for i, block in enumerate(self.hidden, start=1):
            if i == self.skip:
                h = torch.cat([h, x], dim=-1)
            h = block(h)
        return self.output(h).squeeze(-1)


def build(name: str, in_features: int) -> Body:
    """The network `name` reading (n, in_features) float32 and returning (n,) collision logits."""
    layers, skip = layers_of(name)
    return Body(layers, in_features, skip)


class Encoding(nn.Module):
    """gamma(theta) of the paper's equation (1), column order as pipeline.learning.encoding.positional_encoding:
    theta, then per band k the dof sines, then the dof cosines of f[k, j] theta_j. f starts at 2^k pi;
    `learned` makes it a parameter (one per joint and band) trained with the network."""

    def __init__(self, dof: int, L: int, learned: bool):
        super().__init__()
        self.dof, self.L = dof, L
        initial = torch.from_numpy(encoding.frequencies(L, dof))  # (L, dof), float64
        self.register_buffer("initial", initial.clone())
        if learned:
            self.frequencies = nn.Parameter(initial)
        else:
            self.register_buffer("frequencies", initial)
        # the output's dtype follows the module's (float32; .double() for exact gradients)
        self.register_buffer("out_type", torch.zeros(0), persistent=False)

    def get_out_dim(self) -> int:
        """Width of the encoded output: dof (1 + 2L)."""
        return encoded_width(self.dof, self.L)

    def forward(self, theta: torch.Tensor) -> torch.Tensor:  # (n, dof) -> (n, dof (1 + 2L))
        """gamma(theta) computed in float64 at the current frequencies, cast to the module's dtype."""
        t = theta.to(torch.float64)
        angles = t[:, None, :] * self.frequencies  # (n, L, dof)
        pairs = torch.stack([torch.sin(angles), torch.cos(angles)], dim=2)  # (n, L, 2, dof)
        return torch.cat([t, pairs.reshape(t.shape[0], -1)], dim=-1).to(self.out_type.dtype)


class CollisionNet(nn.Module):
    """Raw joint angles (n, dof) in radians -> (n,) collision logits: Encoding, then the network."""

    def __init__(self, net: str, dof: int, L: int, learned: bool):
        super().__init__()
        self.encoding = Encoding(dof, L, learned)
        self.body = build(net, self.encoding.get_out_dim())

    def forward(self, theta: torch.Tensor) -> torch.Tensor:
        """(n, dof) radians -> (n,) collision logits."""
        return self.body(self.encoding(theta))


class _Threads:
    """torch's intra-op threads for a block (each worker trains on its own core), restored after."""

    def __init__(self, n: int):
        self.n = n

    def __enter__(self):
        self.before = torch.get_num_threads()
        torch.set_num_threads(self.n)

    def __exit__(self, *exc):
        torch.set_num_threads(self.before)


def resolve_device(device: str) -> str:
    """'auto' -> 'cuda' where torch sees a GPU, else 'cpu'; 'cuda' without one is an error, not a silent CPU run."""
    if device == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if device == "cuda" and not torch.cuda.is_available():
        raise RuntimeError("execution.device is cuda, but torch sees no CUDA device (use auto or cpu)")
    return device


@dataclass(frozen=True)
class Trained:
    """What one engine training did: mean training loss per epoch (the last one partial when it stopped
    inside it), held-out loss per evaluation, updates run, the update whose weights were kept, and
    whether it stopped at the cap rather than by patience."""

    loss_curve: list[float]
    heldout_curve: list[float]
    n_updates: int
    best_update: int
    capped: bool


class _Training:
    """The state of one `train_module` run: the module, its optimiser and loss, the rows, and the held-out
    bookkeeping (evaluations, best loss, the update and weights it came at)."""

    def __init__(self, module, X, target, held, *, learning_rate, l2, eval_every, patience, max_updates):
        self.module, self.X, self.target, self.held = module, X, target, held
        self.l2, self.eval_every, self.patience, self.max_updates = l2, eval_every, patience, max_updates
        self.weights = [w for name, w in module.named_parameters() if name.endswith("weight") and w.ndim == 2]
        self.optimiser = torch.optim.Adam(
            module.parameters(), lr=learning_rate, fused=True
        )  # one kernel for all tensors: 1.4x a 3 x 51 MLP's updates on one CPU thread
        self.loss_fn = nn.BCEWithLogitsLoss()
        self.heldout, self.updates, self.best, self.best_update, self.best_state = [], 0, math.inf, 0, None

    def epoch(self, batches) -> tuple[float, bool]:
        """One pass over `batches` (row indices): (mean training loss, whether the training is done)."""
        dev = self.X.device
        total, rows = (
            torch.zeros((), device=dev),
            0,
        )  # summed on the device: a float() per update would sync a GPU
        done = False
        for idx in batches:
            if len(idx) < 2:  # batch norm needs two rows; one leftover row is dropped
                continue
            idx = idx.to(dev)
            loss = self._update(idx)
            total, rows = total + loss * len(idx), rows + len(idx)
            if self.held is not None and self.updates % self.eval_every == 0 and self._patience_out():
                done = True
                break
            if self.max_updates is not None and self.updates >= self.max_updates:
                done = True
                break
        return float(total) / max(rows, 1), done

    def _update(self, idx: torch.Tensor) -> torch.Tensor:
        """One Adam step on the rows `idx`; returns its (detached) loss."""
        self.optimiser.zero_grad()
        loss = self.loss_fn(self.module(self.X[idx]), self.target[idx])
        if self.l2:
            loss = loss + 0.5 * self.l2 * sum((w * w).sum() for w in self.weights) / len(idx)
        loss.backward()
        self.optimiser.step()
        self.updates += 1
        return loss.detach()

    def _patience_out(self) -> bool:
        """Evaluate the held-out loss, keep the weights where it improved; whether patience ran out."""
        self.module.eval()
        with torch.no_grad():
            value = float(self.loss_fn(self.module(self.X[self.held]), self.target[self.held]))
        self.module.train()
        self.heldout.append(value)
        if value < self.best * (1 - 1e-4):  # a relative improvement (the loss is >= 0), as scikit-learn's tol
            self.best, self.best_update = value, self.updates
            self.best_state = {k: v.detach().clone() for k, v in self.module.state_dict().items()}
            return False
        return self.updates - self.best_update >= self.patience

    @property
    def capped(self) -> bool:
        """Whether it stopped at max_updates rather than by patience."""
        return (
            self.max_updates is not None
            and self.updates >= self.max_updates
            and not (self.held is not None and self.updates - self.best_update >= self.patience)
        )


def train_module(
    module: nn.Module,
    X: torch.Tensor,
    target: torch.Tensor,
    *,
    batch_size: int,
    learning_rate: float,
    seed: int,
    epochs: int | None = None,
    max_updates: int | None = None,
    patience: int | None = None,
    eval_every: int = 250,
    holdout: float = 0.1,
    l2: float = 0.0,
    device: str = "cpu",
) -> Trained:
    """The one training loop of every MLP and network: Adam on binary cross-entropy over shuffled mini-batches.

    Stops after `epochs` epochs, or `max_updates` updates, or (with `patience`) once the loss on a held-out
    cut of the rows (`holdout`, drawn with the seed) has not improved for `patience` updates, checked every
    `eval_every` updates; then the weights of the best held-out loss are kept. `l2` is scikit-learn's
    alpha: 0.5 alpha ||W||^2 / batch rows on the weight matrices. Deterministic per seed on the CPU."""
    if epochs is None and max_updates is None:
        raise ValueError("give epochs, max_updates or both: the training needs an end")
    dev = torch.device(resolve_device(device))
    order = torch.Generator().manual_seed(seed)  # batch order and the held-out cut
    X, target = X.to(dev), target.to(dev)
    fit_rows = torch.arange(len(X))
    held = None
    if patience is not None:
        perm = torch.randperm(len(X), generator=order)
        n_held = max(1, round(holdout * len(X)))
        held, fit_rows = perm[:n_held].to(dev), perm[n_held:]
    module.to(dev)
    run = _Training(
        module,
        X,
        target,
        held,
        learning_rate=learning_rate,
        l2=l2,
        eval_every=eval_every,
        patience=patience,
        max_updates=max_updates,
    )
    losses, done = [], False
    module.train()
    while not done and (epochs is None or len(losses) < epochs):
        loss, done = run.epoch(fit_rows[torch.randperm(len(fit_rows), generator=order)].split(batch_size))
        losses.append(loss)
    if run.best_state is not None:
        module.load_state_dict(run.best_state)
    module.eval().to("cpu")
    best_update = run.best_update if run.best_state is not None else run.updates
    return Trained(losses, run.heldout, run.updates, best_update, run.capped)


class NetClassifier(ClassifierMixin, BaseEstimator):
    """Train a CollisionNet (raw angles in, its encoding inside) with `train_module`: for `epochs` epochs (the
    paper's protocol: no early stopping), or with `patience` until its held-out loss stops improving,
    up to `max_updates`; the same seed gives the same weights.

    Learned attributes: module_ (the trained CollisionNet, eval mode, on the CPU), loss_curve_ (mean training
    loss per epoch), n_iter_ (epochs run), n_updates_, capped_ (stopped at max_updates), frequencies_
    ((L, dof) frequencies after training), classes_."""

    def __init__(
        self,
        net: str = "nerf",
        L: int = 0,
        frequencies: str = "fixed",
        epochs: int | None = 30,
        batch_size: int = 256,
        learning_rate: float = 1e-3,
        seed: int = 0,
        threads: int = 1,
        max_updates: int | None = None,
        patience: int | None = None,
        eval_every: int = 250,
        holdout: float = 0.1,
        device: str = "cpu",
    ):
        self.net, self.L, self.frequencies, self.epochs = net, L, frequencies, epochs
        self.batch_size, self.learning_rate, self.seed, self.threads = (
            batch_size,
            learning_rate,
            seed,
            threads,
        )
        self.max_updates, self.patience, self.eval_every, self.holdout, self.device = (
            max_updates,
            patience,
            eval_every,
            holdout,
            device,
        )

    def fit(self, X: np.ndarray, y: np.ndarray) -> "NetClassifier":
        """X (n, dof) raw joint angles, y (n,) two classes (collision the second, as np.unique orders them)."""
        if self.frequencies not in FREQUENCY_MODES:
            raise ValueError(f"frequencies must be one of {FREQUENCY_MODES}, got {self.frequencies!r}")
        X, target = self._rows(X, y)
        with _Threads(self.threads):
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
                max_updates=self.max_updates,
                patience=self.patience,
                eval_every=self.eval_every,
                holdout=self.holdout,
                device=self.device,
            )
        self.loss_curve_, self.n_iter_, self.n_updates_, self.capped_ = (
            done.loss_curve,
            len(done.loss_curve),
            done.n_updates,
            done.capped,
        )
        self.frequencies_ = self.module_.encoding.frequencies.detach().numpy().copy()
        return self

    def _rows(self, X: np.ndarray, y: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        """Validated rows as tensors: (X (n, dof) float64, target (n,) float32: 1 for the second class);
        sets classes_ and n_features_in_."""
        X, y = validate_data(
            self, X, y, dtype=np.float64
        )  # finite 2-D dense rows, one label each; sets n_features_in_
        check_classification_targets(y)
        kind = type_of_target(y, input_name="y", raise_unknown=True)
        if kind != "binary":
            raise ValueError(
                f"Only binary classification is supported (free / collision). The type of the target is {kind}."
            )
        self.classes_, index = np.unique(y, return_inverse=True)
        if len(self.classes_) < 2:
            raise ValueError(
                f"NetClassifier needs samples of 2 classes (free and collision); y has only one class: {self.classes_[0]!r}"
            )
        X = torch.from_numpy(np.array(X, dtype=np.float64))  # a copy: X may be a read-only memory map
        target = torch.as_tensor(index.astype(np.float32))
        return X, target

    def decision_function(self, X: np.ndarray) -> np.ndarray:
        """Logits (n,) of the second class (collision)."""
        check_is_fitted(self)
        X = validate_data(self, X, dtype=np.float64, reset=False)
        with _Threads(self.threads), torch.no_grad():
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

    Learned attributes: mlp_, classes_, loss_curve_, n_iter_ (epochs run), n_updates_, capped_."""

    def __init__(
        self,
        hidden_layer_sizes: tuple[int, ...] = (100,),
        activation: str = "relu",
        alpha: float = 1e-4,
        learning_rate_init: float = 1e-3,
        batch_size: int | None = None,
        max_updates: int = 20000,
        patience: int = 2000,
        eval_every: int = 250,
        holdout: float = 0.1,
        seed: int = 0,
        threads: int = 1,
        device: str = "cpu",
    ):
        self.hidden_layer_sizes, self.activation, self.alpha, self.learning_rate_init = (
            hidden_layer_sizes,
            activation,
            alpha,
            learning_rate_init,
        )
        self.batch_size, self.max_updates, self.patience, self.eval_every, self.holdout = (
            batch_size,
            max_updates,
            patience,
            eval_every,
            holdout,
        )
        self.seed, self.threads, self.device = seed, threads, device

    def fit(self, X: np.ndarray, y: np.ndarray) -> "TorchMLP":
        """X (n, n_features) rows as the Pipeline's earlier steps give them, y (n,) 0/1 labels
        (1 = collision); trains the network and stores it as `mlp_`. Returns self."""
        X = np.asarray(X, dtype=np.float32)
        y = np.asarray(y)
        batch = (
            min(200, len(X)) if self.batch_size is None else self.batch_size
        )  # None: scikit-learn's 'auto'
        with _Threads(self.threads):
            torch.manual_seed(self.seed)
            body = self._initialised(X.shape[1])
            done = train_module(
                body,
                torch.from_numpy(X.copy()),
                torch.as_tensor(y.astype(np.float32)),
                batch_size=batch,
                learning_rate=self.learning_rate_init,
                seed=self.seed,
                max_updates=self.max_updates,
                patience=self.patience,
                eval_every=self.eval_every,
                holdout=self.holdout,
                l2=self.alpha,
                device=self.device,
            )
        self.mlp_ = self._as_sklearn(body, done, batch, y)
        self.classes_ = self.mlp_.classes_
        self.loss_curve_, self.n_iter_, self.n_updates_, self.capped_ = (
            done.loss_curve,
            len(done.loss_curve),
            done.n_updates,
            done.capped,
        )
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

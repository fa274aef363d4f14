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
    inside it), held-out loss per evaluation, updates run and updates in one epoch, the update whose
    weights were kept, and whether it ran to the epoch cap rather than stopping by patience."""

    loss_curve: list[float]
    heldout_curve: list[float]
    n_updates: int
    updates_per_epoch: int
    best_update: int
    capped: bool

    @property
    def best_epoch(self) -> float:
        """Epochs (passes over the fitted rows) run when the kept weights were reached."""
        return self.best_update / self.updates_per_epoch


def updates_per_epoch(rows: int, batch_size: int) -> int:
    """Updates in one pass over `rows` in mini-batches of `batch_size` (a one-row leftover batch is dropped:
    batch norm needs two rows)."""
    full, left = divmod(rows, batch_size)
    return max(1, full + (left >= 2))


class _Training:
    """The state of one `train_module` run: the module, its optimiser and loss, the rows, and the held-out
    bookkeeping (evaluations, best loss, the update and weights it came at). `eval_every` and `patience`
    are in updates here; train_module derives them from epochs."""

    def __init__(self, module, X, target, held, *, learning_rate, l2, eval_every, patience, decays):
        self.module, self.X, self.target, self.held = module, X, target, held
        self.l2, self.eval_every, self.patience, self.decays = l2, eval_every, patience, decays
        self.weights = [w for name, w in module.named_parameters() if name.endswith("weight") and w.ndim == 2]
        # fused: one kernel for all tensors, 1.4x a 3 x 51 MLP's updates on one CPU thread
        self.optimiser = torch.optim.Adam(module.parameters(), lr=learning_rate, fused=True)
        self.loss_fn = nn.BCEWithLogitsLoss()
        self.heldout, self.updates, self.best, self.best_update, self.best_state = [], 0, math.inf, 0, None
        self.waiting_since = 0  # the update of the last improvement or step cut: patience counts from it
        self.stopped = False  # by patience

    def epoch(self, batches) -> float:
        """One pass over `batches` (row indices), ended early once patience runs out (then `stopped`);
        returns the mean training loss."""
        dev = self.X.device
        total = torch.zeros((), device=dev)  # summed on the device: a float() per update would sync a GPU
        rows = 0
        for idx in batches:
            if len(idx) < 2:  # batch norm needs two rows; one leftover row is dropped
                continue
            idx = idx.to(dev)
            loss = self._update(idx)
            total, rows = total + loss * len(idx), rows + len(idx)
            if self.held is not None and self.updates % self.eval_every == 0 and self._patience_out():
                self.stopped = True
                break
        return float(total) / max(rows, 1)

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
            self.best, self.best_update, self.waiting_since = value, self.updates, self.updates
            self.best_state = {k: v.detach().clone() for k, v in self.module.state_dict().items()}
            return False
        if self.updates - self.waiting_since < self.patience:
            return False
        if self.decays:  # a plateau: go on from the best weights at a tenth of the step
            self.decays -= 1
            self.module.load_state_dict(self.best_state)
            for group in self.optimiser.param_groups:
                group["lr"] *= 0.1
            self.waiting_since = self.updates
            return False
        return True


def train_module(
    module: nn.Module,
    X: torch.Tensor,
    target: torch.Tensor,
    *,
    batch_size: int,
    learning_rate: float,
    seed: int,
    epochs: int,
    patience: float | None = None,
    checks_per_epoch: int = 4,
    decays: int = 0,
    holdout: float = 0.1,
    l2: float = 0.0,
    device: str = "cpu",
) -> Trained:
    """The one training loop of every MLP and network: Adam on binary cross-entropy over shuffled mini-batches.

    Counts in epochs (passes over the fitted rows), so that how long a run trains does not depend on its
    number of rows: at most `epochs`; with `patience`, a cut of the rows (`holdout`, drawn with the seed)
    is held out and its loss evaluated `checks_per_epoch` times an epoch. When it has not improved for
    `patience` epochs, the first `decays` times the run goes on from the best weights at a tenth of the
    step (a plateau of a constant step is noise around a minimum, not the minimum); the next time it stops,
    keeping the weights of the best held-out loss. Without patience every row is fitted for `epochs`
    epochs (the paper's protocol). `l2` is scikit-learn's alpha:
    0.5 alpha ||W||^2 / batch rows on the weight matrices. Deterministic per seed on the CPU."""
    dev = torch.device(resolve_device(device))
    order = torch.Generator().manual_seed(seed)  # batch order and the held-out cut
    X, target = X.to(dev), target.to(dev)
    fit_rows = torch.arange(len(X))
    held = None
    if patience is not None:
        perm = torch.randperm(len(X), generator=order)
        n_held = max(1, round(holdout * len(X)))
        held, fit_rows = perm[:n_held].to(dev), perm[n_held:]
    per_epoch = updates_per_epoch(len(fit_rows), batch_size)
    module.to(dev)
    run = _Training(
        module,
        X,
        target,
        held,
        learning_rate=learning_rate,
        l2=l2,
        eval_every=max(1, per_epoch // checks_per_epoch),
        patience=None if patience is None else math.ceil(patience * per_epoch),
        decays=decays,
    )
    losses = []
    module.train()
    while not run.stopped and len(losses) < epochs:
        losses.append(run.epoch(fit_rows[torch.randperm(len(fit_rows), generator=order)].split(batch_size)))
    if run.best_state is not None:
        module.load_state_dict(run.best_state)
    module.eval().to("cpu")
    best_update = run.best_update if run.best_state is not None else run.updates
    return Trained(losses, run.heldout, run.updates, per_epoch, best_update, not run.stopped)


def _record(estimator, done: Trained) -> None:
    """The engine's account of a training as the estimator's learned attributes."""
    estimator.loss_curve_, estimator.n_iter_, estimator.n_updates_ = done.loss_curve, len(done.loss_curve), done.n_updates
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
        self.net, self.L, self.frequencies, self.epochs = net, L, frequencies, epochs
        self.batch_size, self.learning_rate, self.seed, self.threads = (
            batch_size,
            learning_rate,
            seed,
            threads,
        )
        self.patience, self.checks_per_epoch, self.decays = patience, checks_per_epoch, decays
        self.holdout, self.device = holdout, device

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

    Learned attributes: mlp_, classes_, loss_curve_, n_iter_ (epochs run), n_updates_, best_epoch_, capped_."""

    def __init__(
        self,
        hidden_layer_sizes: tuple[int, ...] = (100,),
        activation: str = "relu",
        alpha: float = 1e-4,
        learning_rate_init: float = 1e-3,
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
        self.hidden_layer_sizes, self.activation, self.alpha, self.learning_rate_init = (
            hidden_layer_sizes,
            activation,
            alpha,
            learning_rate_init,
        )
        self.batch_size, self.epochs, self.patience = batch_size, epochs, patience
        self.checks_per_epoch, self.decays, self.holdout = checks_per_epoch, decays, holdout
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

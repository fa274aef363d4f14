"""PyTorch networks of the paper's Fig. "architectures" (b)-(d) and its Table 1 MLPs, behind a positional
encoding layer whose frequencies are fixed (the paper's 2^k pi) or learned (its future work), and a
scikit-learn-style classifier that trains them with Adam on binary cross-entropy.

Shapes: theta (n, dof) float64 radians -> Encoding -> (n, dof (1 + 2L)) -> body -> (n,) collision logits. The
sigmoid of the paper's output neuron is folded into the loss (BCEWithLogitsLoss, the numerically stable
form of sigmoid + binary cross-entropy) and into `predict_proba`.

Choices where the paper is not explicit (one place, listed in the README's deviations):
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
from torch import nn

from pipeline.encoding import encoded_width
from pipeline.paper_results import ARCHITECTURES

SKIP_LAYER = 6  # 1-based hidden layer whose input is [previous layer's output, network input]
NERF_WIDTH = 256
FREQUENCY_MODES = ("fixed", "learned")


@dataclass(frozen=True)
class Layer:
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
        raise ValueError(f"unknown network {name!r}; choose nerf, nerf_mlp, nerf_mlp_bn, one of {[k.lower() for k in ARCHITECTURES]} or e.g. relu32x32")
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
            parts = [nn.Linear(fan_in, layer.width)] + ([nn.BatchNorm1d(layer.width)] if layer.batch_norm else []) + [_ACTIVATIONS[layer.activation]()]
            blocks.append(nn.Sequential(*parts))
            width = layer.width
        self.hidden = nn.ModuleList(blocks)
        self.output = nn.Linear(width, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:  # (n, in_features) -> (n,)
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
    """gamma(theta) of the paper's equation (1), column order as pipeline.encoding.positional_encoding:
    theta, then per band k the dof sines, then the dof cosines of f[k, j] theta_j. f starts at 2^k pi;
    `learned` makes it a parameter (one per joint and band) trained with the network."""

    def __init__(self, dof: int, L: int, learned: bool):
        super().__init__()
        self.dof, self.L = dof, L
        initial = (2.0 ** torch.arange(L, dtype=torch.float64) * math.pi)[:, None].repeat(1, dof)  # (L, dof)
        self.register_buffer("initial", initial.clone())
        if learned:
            self.frequencies = nn.Parameter(initial)
        else:
            self.register_buffer("frequencies", initial)
        # the output's dtype follows the module's (float32; .double() for exact gradients)
        self.register_buffer("out_type", torch.zeros(0), persistent=False)

    def get_out_dim(self) -> int:
        return encoded_width(self.dof, self.L)

    def forward(self, theta: torch.Tensor) -> torch.Tensor:  # (n, dof) -> (n, dof (1 + 2L))
        t = theta.to(torch.float64)
        angles = t[:, None, :] * self.frequencies  # (n, L, dof)
        pairs = torch.stack([torch.sin(angles), torch.cos(angles)], dim=2)  # (n, L, 2, dof)
        return torch.cat([t, pairs.reshape(t.shape[0], -1)], dim=-1).to(self.out_type.dtype)


class Checker(nn.Module):
    """Raw joint angles (n, dof) in radians -> (n,) collision logits: Encoding, then the network."""

    def __init__(self, net: str, dof: int, L: int, learned: bool):
        super().__init__()
        self.encoding = Encoding(dof, L, learned)
        self.body = build(net, self.encoding.get_out_dim())

    def forward(self, theta: torch.Tensor) -> torch.Tensor:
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


class NetClassifier(ClassifierMixin, BaseEstimator):
    """Train a Checker with Adam on binary cross-entropy for a fixed number of epochs (the paper's
    protocol: no early stopping), shuffled mini-batches; the same seed gives the same weights.

    Learned attributes: module_ (the trained Checker, eval mode), loss_curve_ (mean training loss per
    epoch), n_iter_ (epochs run), frequencies_ ((L, dof) frequencies after training), classes_."""

    def __init__(self, net: str = "nerf", L: int = 0, frequencies: str = "fixed", epochs: int = 30, batch_size: int = 256,
                 learning_rate: float = 1e-3, seed: int = 0, threads: int = 1):
        self.net, self.L, self.frequencies, self.epochs = net, L, frequencies, epochs
        self.batch_size, self.learning_rate, self.seed, self.threads = batch_size, learning_rate, seed, threads

    def fit(self, X: np.ndarray, y: np.ndarray) -> "NetClassifier":
        if self.frequencies not in FREQUENCY_MODES:
            raise ValueError(f"frequencies must be one of {FREQUENCY_MODES}, got {self.frequencies!r}")
        X = torch.from_numpy(np.array(X, dtype=np.float64))  # a copy: X may be a read-only memory map
        target = torch.as_tensor(np.asarray(y, dtype=np.float32))
        self.classes_ = np.array([0, 1])
        with _Threads(self.threads):
            torch.manual_seed(self.seed)  # weight initialisation
            order = torch.Generator().manual_seed(self.seed)  # batch order
            self.module_ = Checker(self.net, X.shape[1], self.L, self.frequencies == "learned")
            optimiser = torch.optim.Adam(self.module_.parameters(), lr=self.learning_rate)
            loss_fn = nn.BCEWithLogitsLoss()
            self.loss_curve_ = []
            self.module_.train()
            for _ in range(self.epochs):
                total, rows = 0.0, 0
                for idx in torch.randperm(len(X), generator=order).split(self.batch_size):
                    if len(idx) < 2:  # batch norm needs two rows; one leftover row is dropped
                        continue
                    optimiser.zero_grad()
                    loss = loss_fn(self.module_(X[idx]), target[idx])
                    loss.backward()
                    optimiser.step()
                    total, rows = total + float(loss.detach()) * len(idx), rows + len(idx)
                self.loss_curve_.append(total / rows)
            self.module_.eval()
        self.n_iter_ = self.epochs
        self.frequencies_ = self.module_.encoding.frequencies.detach().numpy().copy()
        return self

    def decision_function(self, X: np.ndarray) -> np.ndarray:
        """Collision logits (n,)."""
        with _Threads(self.threads), torch.no_grad():
            return self.module_(torch.from_numpy(np.array(X, dtype=np.float64))).numpy().astype(np.float64)

    def predict_proba(self, X: np.ndarray) -> np.ndarray:
        p = 1.0 / (1.0 + np.exp(-self.decision_function(X)))
        return np.stack([1 - p, p], axis=1)

    def predict(self, X: np.ndarray) -> np.ndarray:
        return (self.decision_function(X) > 0).astype(int)

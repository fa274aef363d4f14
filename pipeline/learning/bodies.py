"""The bodies of the PyTorch networks: the paper's Fig. "architectures" (b)-(d) and its Table 1 MLPs, as
hidden layers (Linear [-> BatchNorm1d] -> activation) and one output logit, reading the encoded angles.

Choices where the paper is not explicit (one place, listed in docs/protocol.md's deliberate deviations):
- "skip connection to the 6th layer" is NeRF's own: the network input is concatenated to the input of
  the 6th hidden layer, which so reads 256 + in_features values (NeRF's `skips=[4]`, 0-based).
- NeRF_MLP's 8th hidden layer is linear (no activation) and its 10th (128 wide) has a sigmoid; "BN
  before each ReLU" is Linear -> BatchNorm1d -> ReLU on every ReLU layer, none on the linear or sigmoid one.
- The angles come in as float64 and the encoding is computed in float64 (2^15 pi theta loses its
  fractional digits in float32); its output, and the network, are float32.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import torch
from torch import nn

from pipeline.learning.paper_results import ARCHITECTURES

SKIP_LAYER = 6  # 1-based hidden layer whose input is [previous layer's output, network input]
NERF_WIDTH = 256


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
            f"unknown network {name!r}; choose nerf, nerf_mlp, nerf_mlp_bn, "
            f"one of {[k.lower() for k in ARCHITECTURES]} or e.g. relu32x32"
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

"""The positional encoding as a network's first layer, with fixed (the paper's 2^k pi) or learned
frequencies (its future work), and CollisionNet: raw angles in, collision logits out.

Shapes: theta (n, dof) float64 radians -> Encoding -> (n, dof (1 + 2L)) -> body -> (n,) collision logits. The
angles come in as float64 and the encoding is computed in float64 (2^15 pi theta loses its fractional
digits in float32); its output, and the body, are float32.
"""

from __future__ import annotations

import torch
from torch import nn

from pipeline.learning import encoding
from pipeline.learning.bodies import build
from pipeline.learning.encoding import encoded_width

FREQUENCY_MODES = ("fixed", "learned")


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

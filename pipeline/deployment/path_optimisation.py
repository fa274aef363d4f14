"""CHOMP-style trajectory optimisation: a straight path bent by a learned checker's logit as collision
cost plus a smoothness term."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.deployment.motion_planning import Logit

SHARPNESS = 4.0  # beta of the trajectory cost's softplus (per logit unit)


@dataclass(frozen=True)
class Trajectory:
    """optimise_path()'s outcome: the path with its endpoints, whether the model calls every densified
    interior state free, and the Adam iterations taken."""

    path: np.ndarray  # (waypoints + 2, dof), start and goal included
    model_free: bool  # every densified state below the target logit
    iterations: int


def optimise_path(
    logit: Logit,
    start: np.ndarray,
    goal: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    waypoints: int,
    subdivisions: int,
    target: float,
    smoothness: float,
    learning_rate: float,
    iterations: int,
) -> Trajectory:
    """CHOMP-style optimisation of the straight path start -> goal: `waypoints` interior points moved by
    Adam on a sharp softplus(logit - target) summed over the path (each segment cut in `subdivisions`) plus
    `smoothness` times the sum of squared segment lengths; stops once the model calls every state of
    the path between the fixed endpoints free (logit below target) or after `iterations`."""
    import torch

    s, g = (torch.as_tensor(np.asarray(v, np.float64)) for v in (start, goal))
    lo, hi = torch.as_tensor(lower, dtype=torch.float64), torch.as_tensor(upper, dtype=torch.float64)
    t = torch.linspace(0, 1, waypoints + 2, dtype=torch.float64)[1:-1, None]
    inner = (s + t * (g - s)).clone().requires_grad_(True)
    opt = torch.optim.Adam([inner], lr=learning_rate)
    frac = torch.arange(subdivisions, dtype=torch.float64)[:, None, None] / subdivisions

    def dense(x):
        pts = torch.cat([s[None], x, g[None]])
        a, b = pts[:-1], pts[1:]
        return torch.cat([(a[None] + frac * (b - a)[None]).transpose(0, 1).reshape(-1, len(s)), g[None]]), pts

    it = 0
    for it in range(1, iterations + 1):  # noqa: B007 (read after the loop: the steps taken)
        d, pts = dense(inner)
        z = logit(d)
        # the fixed start and goal cannot move: judged by FCL alone
        if float(z.detach()[1:-1].max()) < target:
            break
        # a sharp softplus: states well below the target cost (almost) nothing, as CHOMP's obstacle
        # cost vanishes beyond its margin, so only the colliding stretch is pushed
        cost = torch.nn.functional.softplus(z - target, beta=SHARPNESS).sum() + smoothness * (
            pts[1:] - pts[:-1]
        ).pow(2).sum() * (waypoints + 1)
        opt.zero_grad()
        cost.backward()
        opt.step()
        with torch.no_grad():
            inner.copy_(torch.minimum(torch.maximum(inner, lo), hi))
    with torch.no_grad():
        d, pts = dense(inner)
        free = bool(float(logit(d)[1:-1].max()) < target)
    return Trajectory(pts.detach().numpy(), free, it)

"""Colliding configurations moved to free ones: descent on a learned checker's logit (its gradient),
confirmed by the exact checker round by round, against rejection sampling in growing boxes."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pipeline.deployment.motion_planning import Check, Logit

DESCENT = "descent"  # repair.csv's method: gradient descent on its `model`'s logit
REJECTION = "rejection_sampling"  # repair.csv's method: rejection sampling in growing boxes (no model)


def key(method: str, model: str) -> str:
    """repaired.npz's key of one method's repaired configurations."""
    return ":".join(filter(None, (method, model)))


def logit_threshold(p: float) -> float:
    """The logit of a probability threshold (the model calls q free when its logit is below it)."""
    p = min(max(p, 1e-12), 1 - 1e-12)
    return math.log(p) - math.log1p(-p)


@dataclass(frozen=True)
class Repair:
    """repair()'s outcome per configuration: where the descent ended, whether the model calls it free
    (below the target logit) and how many gradient steps it took."""

    q: np.ndarray  # (n, dof) repaired configurations
    model_free: np.ndarray  # (n,) bool: the model calls it free with the margin
    steps: np.ndarray  # (n,) gradient steps taken


def repair(
    logit: Logit,
    q0: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    target: float,
    step: float,
    max_steps: int,
) -> Repair:
    """Gradient descent on the collision logit from each configuration of q0, in steps of `step` rad
    along the normalised gradient, kept inside [lower, upper], until its logit is below `target` or
    `max_steps` steps are spent (then it fails cleanly: model_free False)."""
    import torch

    q = torch.as_tensor(np.array(q0, np.float64))
    lo, hi = torch.as_tensor(lower, dtype=torch.float64), torch.as_tensor(upper, dtype=torch.float64)
    steps = torch.zeros(len(q), dtype=torch.int64)
    for _ in range(max_steps):
        x = q.clone().requires_grad_(True)
        z = logit(x)
        active = z.detach() >= target
        if not active.any():
            break
        (grad,) = torch.autograd.grad(z.sum(), x)
        norm = grad.norm(dim=1, keepdim=True).clamp_min(1e-12)
        move = active[:, None] * step * grad / norm
        q = torch.minimum(torch.maximum(q - move, lo), hi)
        steps += active.long()
    with torch.no_grad():
        free = (logit(q) < target).numpy()
    return Repair(q.numpy(), free, steps.numpy())


def repair_confirmed(
    logit: Logit,
    check: Check,
    q0: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    threshold_logit: float,
    margin: float,
    step: float,
    max_steps: int,
    rounds: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """repair() with `check` (FCL) confirming each result: a configuration the model calls free but FCL
    does not is descended again with the margin doubled, up to `rounds` rounds. Returns (q, confirmed
    free, gradient steps)."""
    q, ok, steps = np.array(q0, np.float64), np.zeros(len(q0), bool), np.zeros(len(q0), np.int64)
    todo = np.arange(len(q0))
    for r in range(rounds):
        res = repair(logit, q[todo], lower, upper, threshold_logit - margin * 2**r, step, max_steps)
        q[todo], steps[todo] = res.q, steps[todo] + res.steps
        done = np.zeros(len(todo), bool)
        if res.model_free.any():
            done[res.model_free] = ~np.asarray(check(res.q[res.model_free]), bool)
        ok[todo[done]] = True
        todo = todo[res.model_free & ~done]  # the model reached free but FCL disagrees: push further
        if not len(todo):
            break
    return q, ok, steps


def rejection_repair(
    check: Check,
    q0: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    radius: float,
    growth: float,
    max_radius: float,
    samples: int,
    seed: int,
) -> tuple[np.ndarray, np.ndarray]:
    """The baseline: per configuration, `samples` uniform draws in the box q0 +- r (within the ranges),
    r = radius, radius * growth, ... up to max_radius; the nearest draw `check` calls free wins.
    Returns (q, found)."""
    rng = np.random.default_rng(seed)
    q, found = np.array(q0, np.float64), np.zeros(len(q0), bool)
    r = radius
    while r <= max_radius and not found.all():
        for i in np.flatnonzero(~found):
            cand = np.clip(q0[i] + rng.uniform(-r, r, size=(samples, q0.shape[1])), lower, upper)
            free = cand[~np.asarray(check(cand), bool)]
            if len(free):
                q[i] = free[np.argmin(np.linalg.norm(free - q0[i], axis=1))]
                found[i] = True
        r *= growth
    return q, found

"""The one training loop of every MLP and network (`train_module`): Adam on binary cross-entropy over
shuffled mini-batches, counted in epochs, with a held-out loss, step cuts on its plateaus and the best
weights kept; and where it runs (`resolve_device`). The sigmoid of the paper's output neuron is folded
into the loss (BCEWithLogitsLoss, the numerically stable form of sigmoid + binary cross-entropy).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import nn


class Threads:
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

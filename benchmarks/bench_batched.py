"""Training K repeats of one architecture together as one batched model against one at a time, in
member row-updates per second (docs/benchmarks.md: where batching the train stage's repeats would pay).

The batched trainer stacks K copies of the network (torch.func.stack_module_state) and runs them
through one vmapped forward and backward pass per step, each member on its own mini-batch, with one
Adam over the stacked parameters (Adam is elementwise, so each member follows its own Adam). The single
trainer is the same network, loss and Adam, one member at a time; both use the engine's fused Adam.
Both run the same number of updates on the same random rows (30 features: the width at L = 2); no
early stopping, so the figure is optimisation speed alone. CPU threads: as torch has them
(`--threads`); with CUDA, the GPU is measured too. All in one run; quote ratios, not absolute times.
"""

from __future__ import annotations

import argparse
import copy
import json
import time

import torch
from torch.func import functional_call, stack_module_state

from pipeline.learning.bodies import build
from pipeline.learning.training import resolve_device

ARCHITECTURES = {"3x51 ReLU (MLP3)": "relu51x51x51", "3x263 tanh": "tanh263x263x263", "NeRF 8x256": "nerf"}


def _train(loss, parameters, updates: int, device: str) -> float:
    """Seconds for `updates` Adam steps on `loss()` (a fresh mini-batch's loss each call)."""
    opt = torch.optim.Adam(parameters, lr=1e-3, fused=True)  # the engine's optimiser (training.py)
    t = time.perf_counter()
    for _ in range(updates):
        value = loss()
        opt.zero_grad(set_to_none=True)
        value.backward()
        opt.step()
    if device == "cuda":
        torch.cuda.synchronize()
    return time.perf_counter() - t


def _nets(make: str, width: int, members: int, device: str) -> list[torch.nn.Module]:
    """`members` networks, member i initialised with seed i (as repeat i of the train stage)."""
    nets = []
    for seed in range(members):
        torch.manual_seed(seed)
        nets.append(build(make, width).to(device))
    return nets


def single_rate(make: str, X, y, members: int, updates: int, batch: int, device: str) -> float:
    """Member row-updates per second, training `members` networks one after the other."""
    bce = torch.nn.functional.binary_cross_entropy_with_logits

    def loss_of(net):
        idx = torch.randint(len(X), (batch,), device=device)
        return bce(net(X[idx]), y[idx])

    seconds = sum(
        _train(lambda: loss_of(net), net.parameters(), updates, device)
        for net in _nets(make, X.shape[1], members, device)
    )
    return members * updates * batch / seconds


def batched_rate(make: str, X, y, members: int, updates: int, batch: int, device: str) -> float:
    """Member row-updates per second, training `members` networks as one vmapped, stacked model."""
    nets = _nets(make, X.shape[1], members, device)
    params, buffers = stack_module_state(nets)
    base = copy.deepcopy(nets[0]).to("meta")

    def member_loss(p, b, xb, yb):
        return torch.nn.functional.binary_cross_entropy_with_logits(functional_call(base, (p, b), (xb,)), yb)

    losses = torch.vmap(member_loss, randomness="different")

    def loss():
        idx = torch.randint(len(X), (members, batch), device=device)
        return losses(params, buffers, X[idx], y[idx]).sum()  # members' losses are independent

    return members * updates * batch / _train(loss, params.values(), updates, device)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=20000)
    ap.add_argument("--members", type=int, default=10, help="repeats trained together (the paper's 10)")
    ap.add_argument("--updates", type=int, default=200)
    ap.add_argument("--batch", type=int, default=512)
    ap.add_argument("--threads", type=int, default=1, help="torch CPU threads (the pipeline: 1 per worker)")
    ap.add_argument("--out", default=None, help="also write the table as JSON here")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    devices = ["cpu"] + (["cuda"] if resolve_device("auto") == "cuda" else [])
    g = torch.Generator().manual_seed(0)
    X0 = torch.rand(args.rows, 30, generator=g) * 2 - 1
    y0 = (X0[:, 0] + 0.3 * X0[:, 1] > 0).float()
    table = []
    for device in devices:  # warm-up: torch's first passes and Adam's first step are not training speed
        for trainer in (single_rate, batched_rate):
            trainer("relu51x51x51", X0.to(device), y0.to(device), 2, 3, args.batch, device)
    for name, make in ARCHITECTURES.items():
        for device in devices:
            X, y = X0.to(device), y0.to(device)
            one = single_rate(make, X, y, args.members, args.updates, args.batch, device)
            many = batched_rate(make, X, y, args.members, args.updates, args.batch, device)
            table.append(
                {
                    "architecture": name,
                    "device": device,
                    "one at a time [row-updates/s]": round(one),
                    f"{args.members} batched [row-updates/s]": round(many),
                    "speed-up": round(many / one, 2),
                }
            )
            print(json.dumps(table[-1]), flush=True)
    if args.out:
        with open(args.out, "w") as f:
            json.dump(table, f, indent=1)


if __name__ == "__main__":
    main()

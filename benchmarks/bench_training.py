"""Training throughput of the PyTorch engine (pipeline.learning.training.train_module) against scikit-learn's
MLPClassifier, in row-epochs per second, one thread, per architecture: the measured cost per fit the
docs/scaling.md's time estimates for the `paper` profile are built from.

Each trainer runs a fixed number of epochs on the same random rows (42 features: the width at L = 3),
without early stopping, so the figure is optimisation speed alone. The engine runs at scikit-learn's
batch (200) and at 512 and 2,048; the NeRF networks at 512 (scikit-learn has none). With CUDA, the
engine's rows are measured on the GPU too. All in one run; quote ratios, not absolute times.
"""

from __future__ import annotations

import argparse
import json
import time
import warnings

import numpy as np
import torch
from sklearn.neural_network import MLPClassifier

from pipeline.learning.bodies import Body, Layer
from pipeline.learning.encoding_layer import CollisionNet
from pipeline.learning.training import resolve_device, train_module

MLPS = {"3x51 ReLU (MLP3)": (51, "relu"), "3x176 ReLU (MLP1)": (176, "relu"), "3x263 tanh": (263, "tanh")}
NETS = ("nerf", "nerf_mlp_bn")


def engine_rate(
    module: torch.nn.Module, X: torch.Tensor, y: torch.Tensor, batch: int, epochs: int, device: str
) -> float:
    t = time.perf_counter()
    train_module(module, X, y, batch_size=batch, learning_rate=1e-3, seed=0, epochs=epochs, device=device)
    if device == "cuda":
        torch.cuda.synchronize()
    return len(X) * epochs / (time.perf_counter() - t)


def sklearn_rate(width: int, activation: str, X: np.ndarray, y: np.ndarray, epochs: int) -> float:
    clf = MLPClassifier(
        (width,) * 3,
        activation=activation,
        batch_size=200,
        max_iter=epochs,
        n_iter_no_change=epochs + 1,
        tol=0.0,
        random_state=0,
    )
    t = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # ConvergenceWarning at the epoch cap is the point
        clf.fit(X, y)
    return len(X) * epochs / (time.perf_counter() - t)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=20000)
    ap.add_argument("--epochs", type=int, default=5)
    ap.add_argument("--out", default=None, help="also write the table as JSON here")
    args = ap.parse_args()
    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    X = rng.normal(size=(args.rows, 42)).astype(np.float32)
    y = (X[:, 0] * X[:, 1] > 0).astype(np.float32)
    Xt, yt = torch.from_numpy(X), torch.from_numpy(y)
    devices = ["cpu"] + (["cuda"] if resolve_device("auto") == "cuda" else [])
    for device in devices:  # warm-up: torch's first calls on a device pay one-off set-up costs
        engine_rate(Body([Layer(8, "relu")], 42, None), Xt[:2000], yt[:2000], 200, 1, device)
    rows = []
    for name, (width, act) in MLPS.items():
        row = {
            "network": name,
            "scikit-learn, batch 200": sklearn_rate(width, act, X, y.astype(int), args.epochs),
        }
        for device in devices:
            for batch in (200, 512, 2048):
                torch.manual_seed(0)
                row[f"engine {device}, batch {batch}"] = engine_rate(
                    Body([Layer(width, act)] * 3, 42, None), Xt, yt, batch, args.epochs, device
                )
        rows.append(row)
    # the networks encode raw angles themselves (L = 3: 42 inputs)
    theta = torch.from_numpy(rng.uniform(-np.pi, np.pi, (args.rows // 4, 6)))
    for net in NETS:
        row = {"network": net}
        for device in devices:
            torch.manual_seed(0)
            row[f"engine {device}, batch 512"] = engine_rate(
                CollisionNet(net, 6, 3, False), theta, yt[: len(theta)], 512, 1, device
            )
        rows.append(row)
    columns = sorted(
        {k for r in rows for k in r if k != "network"}, key=lambda c: (not c.startswith("scikit"), c)
    )
    print(
        f"row-epochs per second, one thread, {args.rows:,} rows x 42 features, {args.epochs} "
        f"epochs (NeRF networks: a quarter of the rows, 1 epoch)"
    )
    print("| network | " + " | ".join(columns) + " |")
    print("|---|" + "---|" * len(columns))
    for r in rows:
        print(
            f"| {r['network']} | "
            + " | ".join(f"{r[c] / 1e3:,.0f}k" if c in r else "-" for c in columns)
            + " |"
        )
    for r in rows:
        if "scikit-learn, batch 200" in r:
            best = max(v for k, v in r.items() if k.startswith("engine cpu"))
            print(
                f"{r['network']}: engine at batch 200 {r['engine cpu, batch 200'] / r['scikit-learn, batch 200']:.2f}x "
                f"scikit-learn; its best CPU batch {best / r['scikit-learn, batch 200']:.2f}x"
            )
    if args.out:
        with open(args.out, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()

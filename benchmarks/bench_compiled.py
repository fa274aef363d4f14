"""The compiled forward pass (pipeline.deployment.compiled) against ONNX Runtime, one thread, on the
architectures the pipeline exports: microseconds per configuration, one configuration per call and in
batches of 100, each bare (the runtime's own call) and through LearnedChecker.check (the input checks and
wrapping a planner pays as well). The networks are built with seeded random weights and the paper's
encoding at L = 1 (timing does not depend on what they learned); each is exported as the export stage
exports it (ONNX graph and compiled program). All in one run, the ways taking turns BLOCK calls at a time
so that load falls on all alike; quote ratios, not absolute times.
"""

from __future__ import annotations

import argparse
import copy
import json
import tempfile
import time
from pathlib import Path

import numpy as np
import onnxruntime as ort
import torch
from tabulate import tabulate

from pipeline.deployment import compiled, onnx_graph
from pipeline.deployment.checker import LearnedChecker
from pipeline.learning.encoding_layer import CollisionNet

DOF, L, BLOCK, BATCH = 6, 1, 200, 100
NETS = {
    "MLP3 (paper): 3 x 51 ReLU": "mlp3",
    "3 x 118 tanh (the searched MLP3)": "tanh118x118x118",
    "MLP12 (paper): 3 x 160 tanh": "tanh160x160x160",
    "NeRF_MLP+BN: 9 x 256 + 128": "nerf_mlp_bn",
}


def _export(net: str, folder: Path) -> Path:
    """A seeded random CollisionNet written as the export stage writes one: ONNX, program and a card."""
    torch.manual_seed(0)
    module = CollisionNet(net, DOF, L, learned=False).eval()
    path = folder / f"{net}.onnx"
    path.write_bytes(onnx_graph.torch_onnx(module, DOF).SerializeToString())
    program = compiled.program(copy.deepcopy(module).double().eval(), DOF)
    path.with_suffix("").with_suffix(compiled.SUFFIX).write_bytes(program.to_bytes())
    joints = [f"j{i}" for i in range(DOF)]
    card = {"model": net, "L": L, "joints": joints, "ranges": {j: [-np.pi, np.pi] for j in joints}}
    card["thresholds"] = {"safe": 0.5}
    path.with_suffix("").with_suffix(".card.json").write_text(json.dumps(card))
    return path


def _ways(path: Path) -> dict:
    """The four ways of asking one exported model, each q (n, dof) -> something."""
    options = ort.SessionOptions()
    options.intra_op_num_threads = options.inter_op_num_threads = 1
    session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
    fast, onnx = LearnedChecker.load(path, engine="compiled"), LearnedChecker.load(path, engine="onnx")
    window = np.stack([fast._lo, fast._hi, fast.wrapped.astype(float)])
    return {
        "ONNX Runtime, bare": lambda q: session.run(None, {"q": q}),
        "compiled, bare": fast._program.caller(window),
        "ONNX Runtime, check": onnx.check,
        "compiled, check": fast.check,
    }


def measure(ways: dict, q: np.ndarray, rows: int, calls: int) -> dict[str, float]:
    """Microseconds per configuration of each way with `rows` configurations a call, `calls` calls each,
    taking turns BLOCK calls at a time."""
    spent = dict.fromkeys(ways, 0.0)
    batches = [np.ascontiguousarray(q[i : i + rows]) for i in range(0, len(q) - rows + 1, rows)]
    for fn in ways.values():
        fn(batches[0])  # warm-up (numba compiles on its first call)
    for start in range(0, calls, BLOCK):
        for name, fn in ways.items():
            t = time.perf_counter()
            for i in range(start, min(start + BLOCK, calls)):
                fn(batches[i % len(batches)])
            spent[name] += time.perf_counter() - t
    return {name: 1e6 * s / (calls * rows) for name, s in spent.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--calls", type=int, default=4000, help="single calls per way (default: %(default)s)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    q = np.random.default_rng(0).uniform(-np.pi, np.pi, (20_000, DOF))
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for label, net in NETS.items():
            ways = _ways(_export(net, Path(tmp)))
            single = measure(ways, q, 1, args.calls)
            batched = measure(ways, q, BATCH, max(40, args.calls // 20))
            for name in ways:
                rows.append([label, name, single[name], batched[name]])
            rows.append(
                [label, "ONNX check / compiled check", single["ONNX Runtime, check"] / single["compiled, check"],
                 batched["ONNX Runtime, check"] / batched["compiled, check"]]
            )  # fmt: skip
    print(
        tabulate(
            rows,
            headers=["network", "way", "single call [µs]", f"batches of {BATCH} [µs/config]"],
            floatfmt=".2f",
        )
    )


if __name__ == "__main__":
    main()

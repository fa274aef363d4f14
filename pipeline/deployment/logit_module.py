"""A trained model as a float64 torch module q (n, dof) -> collision logit (n,), encoding included: the
PyTorch network itself, or a scikit-learn MLP Pipeline rebuilt layer by layer. It gives planners a
gradient, the TorchScript file, and the compiled program (pipeline.deployment.compiled)."""

from __future__ import annotations

import io
from types import SimpleNamespace

import numpy as np

from pipeline.deployment import onnx_converters


def logit_module(model, dof: int, L: int):
    """A float64 torch module q (n, dof) -> collision logit (n,), encoding included, for gradients: the
    PyTorch network itself, or a scikit-learn MLP Pipeline rebuilt layer by layer (selection, rescaling,
    dense layers). Raises ValueError for models without a gradient (trees, KNN, ...)."""
    import copy

    from pipeline.learning.encoding_layer import Encoding

    model = onnx_converters.scikit_learn(model)
    clf = model[-1]
    if hasattr(clf, "module_"):
        return copy.deepcopy(clf.module_).double().eval()
    if type(clf).__name__ != "MLPClassifier":
        raise ValueError(f"{type(clf).__name__} has no gradient; only the PyTorch networks and MLPs do")
    layers = _torch_layers()
    encoding = Encoding(dof, L, learned=False).double()
    return layers.Logit(
        [
            encoding,
            layers.Columns(np.flatnonzero(model["variance"].get_support())),
            *_rescaling(layers, model["rescaling"]),
            *_dense(clf),
        ]
    ).eval()


def _float64(a):
    import torch

    return torch.as_tensor(np.asarray(a, np.float64))


def _torch_layers() -> SimpleNamespace:
    """The layers a scikit-learn MLP Pipeline is rebuilt from (defined here: torch loads only when needed)."""
    import torch
    from torch import nn

    class Affine(nn.Module):
        def __init__(self, shift, scale):
            super().__init__()
            self.register_buffer("shift", _float64(shift))
            self.register_buffer("scale", _float64(scale))

        def forward(self, x):
            return (x - self.shift) * self.scale

    class L2Rows(nn.Module):
        def forward(self, x):
            return x / torch.linalg.vector_norm(x, dim=1, keepdim=True).clamp_min(1e-300)

    class Columns(nn.Module):
        def __init__(self, index):
            super().__init__()
            self.register_buffer("index", torch.as_tensor(index, dtype=torch.long))

        def forward(self, x):
            return x.index_select(1, self.index)

    class Logit(nn.Module):
        def __init__(self, layers):
            super().__init__()
            self.net = nn.Sequential(*layers)

        def forward(self, q):
            return self.net(q).squeeze(-1)

    return SimpleNamespace(Affine=Affine, L2Rows=L2Rows, Columns=Columns, Logit=Logit)


def _rescaling(layers: SimpleNamespace, scaler) -> list:
    """The Pipeline's rescaling step as torch layers (none for 'passthrough')."""
    kind = type(scaler).__name__
    if kind == "StandardScaler":
        return [layers.Affine(scaler.mean_, 1 / scaler.scale_)]
    if kind == "MinMaxScaler":
        return [layers.Affine(-scaler.min_ / scaler.scale_, scaler.scale_)]
    if kind == "RobustScaler":
        return [layers.Affine(scaler.center_, 1 / scaler.scale_)]
    if kind == "Normalizer":
        return [layers.L2Rows()]
    if scaler != "passthrough":
        raise ValueError(f"no gradient through the {kind} rescaling")
    return []


def _dense(clf) -> list:
    """An MLPClassifier's dense layers and activations as float64 torch layers, the last without one."""
    import torch
    from torch import nn

    act = {"relu": nn.ReLU, "tanh": nn.Tanh, "logistic": nn.Sigmoid, "identity": nn.Identity}[clf.activation]
    layers = []
    for i, (W, b) in enumerate(zip(clf.coefs_, clf.intercepts_)):
        lin = nn.Linear(*W.shape).double()
        with torch.no_grad():
            lin.weight.copy_(_float64(W.T))
            lin.bias.copy_(_float64(b))
        layers += [lin] if i == len(clf.coefs_) - 1 else [lin, act()]
    return layers


def torchscript(module, dof: int) -> bytes:
    """`module` traced on a (2, dof) float64 input, as the bytes of its TorchScript file."""
    import torch

    traced = torch.jit.trace(module, torch.zeros(2, dof, dtype=torch.float64))
    buffer = io.BytesIO()
    torch.jit.save(traced, buffer)
    return buffer.getvalue()

"""A compiled forward pass of the exported MLPs and networks: the same arithmetic as their ONNX graph
(encoding, column selection, rescaling, dense layers, sigmoid), as one numba-compiled function, so a single
configuration costs the arithmetic and not a runtime's call.

The program is a flat description written by the export stage beside the ONNX model
(`<name>.layers.npz`), read back by `Program.load`:

- frequencies (L, dof) float64: the encoding's (fixed 2^k pi or learned);
- columns (m,) int64: the encoded columns the model reads (a variance filter's support);
- shift, scale (m,) float32 and l2 (bool): the rescaling, (x - shift) * scale, then rows to unit length;
- weights (w,) float32 and layout (layers, 6) int64: per dense layer fan_in, fan_out, offset of its
  (fan_in, fan_out) weights, offset of its biases, activation (ACTIVATIONS' index) and whether the
  rescaled input joins its input (NeRF's skip connection). The last layer's one output is the logit.

The layers compute in float32 on the encoding cast to float32, as the ONNX graph does.
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import numba
import numpy as np

ACTIVATIONS = ("identity", "relu", "tanh", "sigmoid")
SUFFIX = ".layers.npz"
# how far the compiled probabilities may lie from the ONNX graph's: both compute in float32, in another
# order; the ONNX graph itself lies up to 3.1e-6 from the same model in float64 on the exported models
TOLERANCE = 5e-6


@dataclass(frozen=True, eq=False)
class Program:
    """The arrays of one model's forward pass (see the module docstring)."""

    frequencies: np.ndarray
    columns: np.ndarray
    shift: np.ndarray
    scale: np.ndarray
    l2: bool
    weights: np.ndarray
    layout: np.ndarray

    def to_bytes(self) -> bytes:
        """The program as the bytes of an .npz file."""
        buffer = io.BytesIO()
        np.savez(buffer, **{k: np.asarray(v) for k, v in self.__dict__.items()})
        return buffer.getvalue()

    @classmethod
    def load(cls, path: str | Path) -> "Program":
        """The program in the .npz file at `path`."""
        with np.load(path) as f:
            return cls(**{k: f[k] for k in f.files} | {"l2": bool(f["l2"])})

    def probabilities(self, q: np.ndarray) -> np.ndarray:
        """(n,) collision probabilities of q (n, dof) float64 radians (already wrapped into the ranges)."""
        q = np.ascontiguousarray(q, np.float64)
        return self.caller(np.zeros((3, q.shape[1])))(q)[0][:, -2]  # nothing wrapped, no range

    def caller(self, window: np.ndarray):
        """A function q (n, dof) float64 -> (work, code) in one compiled call, for the joint `window`
        (3, dof): low and high ends per joint, and 1 where the joint wraps. work (n, dof + 2): q with the
        wrapping joints wrapped into [low, low + 2 pi), then each row's probability, then 1 where a row
        lies outside the ranges. code: the flat index of q's first non-finite entry, else -2 where a row
        lies outside the ranges, else -1. The arguments are packed into four arrays: the compiled call's
        cost is mostly its dispatch, per argument."""
        reals, ints = self._packed(np.asarray(window, np.float64))
        weights = self.weights

        def call(q: np.ndarray) -> tuple[np.ndarray, int]:
            work = np.empty((q.shape[0], q.shape[1] + 2))
            return work, _forward(q, reals, ints, weights, work)

        return call

    def _packed(self, window: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(reals: window, frequencies, shift, scale as float64; ints: dof, L, m, l2, layers, then the
        columns and the layout), the layout `_forward` reads."""
        L, dof = self.frequencies.shape
        m = len(self.columns)
        reals = np.concatenate([window.ravel(), self.frequencies.ravel(), self.shift, self.scale])
        head = [dof, L, m, int(self.l2), len(self.layout)]
        ints = np.concatenate([head, self.columns, self.layout.ravel()]).astype(np.int64)
        return reals.astype(np.float64), ints


def program(module, dof: int) -> Program:
    """The Program of a float64 logit module as pipeline.deployment.logit_module.logit_module builds it:
    a scikit-learn MLP rebuilt as Logit(Sequential(Encoding, Columns, [Affine | L2Rows], Linear, act, ...))
    or a pipeline.learning.encoding_layer.CollisionNet (Encoding, then Body; batch norm folded into its Linear)."""
    from torch import nn

    if hasattr(module, "body"):  # CollisionNet
        enc, width = module.encoding, module.encoding.get_out_dim()
        columns, shift, scale, l2 = np.arange(width), np.zeros(width), np.ones(width), False
        blocks = [list(b) for b in module.body.hidden] + [[module.body.output]]
        skip = module.body.skip
    else:  # Logit over a scikit-learn MLP
        parts = list(module.net)
        enc, columns, shift, scale, l2 = parts.pop(0), None, None, None, False
        blocks, skip = [], None
        for part in parts:
            kind = type(part).__name__
            if kind == "Columns":
                columns = part.index.numpy()
            elif kind == "Affine":
                shift, scale = part.shift.numpy(), part.scale.numpy()
            elif kind == "L2Rows":
                l2 = True
            elif isinstance(part, nn.Linear):
                blocks.append([part])
            else:
                blocks[-1].append(part)
        m = len(columns)
        shift = np.zeros(m) if shift is None else shift
        scale = np.ones(m) if scale is None else scale
    weights, layout, offset = [], [], 0
    for i, block in enumerate(blocks, start=1):
        W, b = _folded(block)
        act = next((_activation_index(p) for p in block[1:] if not isinstance(p, nn.BatchNorm1d)), 0)
        layout.append([W.shape[1], W.shape[0], offset, offset + W.size, act, int(i == skip)])
        weights += [W.T.ravel(), b]
        offset += W.size + b.size
    return Program(
        frequencies=enc.frequencies.detach().numpy().astype(np.float64).reshape(-1, dof),
        columns=np.asarray(columns, np.int64),
        shift=np.asarray(shift, np.float32),
        scale=np.asarray(scale, np.float32),
        l2=l2,
        weights=np.concatenate(weights).astype(np.float32),
        layout=np.array(layout, np.int64),
    )


def _folded(block: list) -> tuple[np.ndarray, np.ndarray]:
    """A block's Linear (fan_out, fan_in) weights and biases, with a following BatchNorm1d (eval mode)
    folded in: BN(Wx + b) = s (Wx + b - mean) + beta, s = gamma / sqrt(var + eps)."""
    from torch import nn

    lin = block[0]
    W, b = lin.weight.detach().double().numpy(), lin.bias.detach().double().numpy()
    for bn in (p for p in block[1:] if isinstance(p, nn.BatchNorm1d)):
        s = bn.weight.detach().double().numpy() / np.sqrt(bn.running_var.double().numpy() + bn.eps)
        W, b = W * s[:, None], s * (b - bn.running_mean.double().numpy()) + bn.bias.detach().double().numpy()
    return W, b


def _activation_index(layer) -> int:
    """ACTIVATIONS' index of a torch activation layer."""
    name = {"ReLU": "relu", "Tanh": "tanh", "Sigmoid": "sigmoid", "Identity": "identity"}[
        type(layer).__name__
    ]
    return ACTIVATIONS.index(name)


# reassociation (so sums vectorise) and fused multiply-adds, but no "no NaN / no inf" assumption: the
# input check below must see a NaN
FASTMATH = {"reassoc", "contract", "arcp", "nsz"}


# tanh as the rational function ONNX Runtime's and Eigen's kernels use (odd degree 13 over even degree 6,
# clamped where tanh rounds to +-1 in float32): within 3e-7 of tanh, and plain arithmetic, so it vectorises
TANH_CLAMP = 7.90531110763549805
TANH_NUMERATOR = (-2.76076847742355e-16, 2.00018790482477e-13, -8.60467152213735e-11, 5.12229709037114e-08,
                  1.48572235717979e-05, 6.37261928875436e-04, 4.89352455891786e-03)  # fmt: skip
TANH_DENOMINATOR = (1.19825839466702e-06, 1.18534705686654e-04, 2.26843463243900e-03, 4.89352518554385e-03)


@numba.njit(cache=True, fastmath=FASTMATH, inline="always")
def _tanh(x):  # pragma: no cover
    """tanh(x) of a float32 by the rational function above (Horner in y^2)."""
    c = np.float32(TANH_CLAMP)
    y = min(max(x, -c), c)
    y2 = y * y
    p = np.float32(TANH_NUMERATOR[0])
    for a in TANH_NUMERATOR[1:]:
        p = p * y2 + np.float32(a)
    d = np.float32(TANH_DENOMINATOR[0])
    for b in TANH_DENOMINATOR[1:]:
        d = d * y2 + np.float32(b)
    return p * y / d


@numba.njit(cache=True, fastmath=FASTMATH)
def _forward(q, reals, ints, weights, work):  # pragma: no cover
    """The compiled call of Program.caller (its packed layout): the input checks and wrapping, then the
    rows encoded into one float32 matrix and one BLAS product per layer, the probabilities into work."""
    n = q.shape[0]
    dof, L, m, l2, n_layers = ints[0], ints[1], ints[2], ints[3], ints[4]
    columns, layout = ints[5 : 5 + m], ints[5 + m :].reshape(n_layers, 6)
    low, high, wraps = reals[:dof], reals[dof : 2 * dof], reals[2 * dof : 3 * dof]
    frequencies = reals[3 * dof : 3 * dof + L * dof].reshape(L, dof)
    shift, scale = reals[3 * dof + L * dof : 3 * dof + L * dof + m], reals[3 * dof + L * dof + m :]
    turn, code = 2 * np.pi, -1
    for r in range(n):
        work[r, dof + 1] = 0.0
        for j in range(dof):
            v = q[r, j]
            if not np.isfinite(v):
                return r * dof + j
            if wraps[j] > 0:
                v -= turn * np.floor((v - low[j]) / turn)
            elif v < low[j] or v > high[j]:
                work[r, dof + 1] = 1.0
                code = -2
            work[r, j] = v
    encoded = np.empty(dof * (1 + 2 * L), np.float64)
    x = np.empty((n, m), np.float32)
    for r in range(n):
        for j in range(dof):
            encoded[j] = work[r, j]
        for k in range(L):
            base = dof * (1 + 2 * k)
            for j in range(dof):
                a = work[r, j] * frequencies[k, j]
                encoded[base + j] = np.sin(a)
                encoded[base + dof + j] = np.cos(a)
        for c in range(m):
            x[r, c] = (np.float32(encoded[columns[c]]) - np.float32(shift[c])) * np.float32(scale[c])
        if l2:
            norm = 0.0
            for c in range(m):
                norm += np.float64(x[r, c]) ** 2
            norm = max(np.sqrt(norm), 1e-300)
            for c in range(m):
                x[r, c] = x[r, c] / norm
    _layers(x, layout, weights, work[:, dof])
    return code


@numba.njit(cache=True, fastmath=FASTMATH, inline="always")
def _activation(v, act):  # pragma: no cover
    """ACTIVATIONS[act] of a float32."""
    if act == 1:
        return max(v, np.float32(0.0))
    if act == 2:
        return _tanh(v)
    if act == 3:
        return np.float32(1.0) / (np.float32(1.0) + np.exp(-v))
    return v


@numba.njit(cache=True, fastmath=FASTMATH)
def _layers(x, layout, weights, out):  # pragma: no cover
    """The dense layers: one BLAS product per layer (plain loops, measured, vectorise worse: 3x slower on
    one row of a 51-wide layer); out[r] the sigmoid of row r's logit."""
    h = x
    for i in range(layout.shape[0]):
        fan_in, fan_out, w0, b0, act, joins = layout[i]
        if joins:
            h = np.concatenate((h, x), axis=1)
        z = np.dot(h, weights[w0 : w0 + fan_in * fan_out].reshape(fan_in, fan_out))
        for r in range(h.shape[0]):
            for o in range(fan_out):
                z[r, o] = _activation(z[r, o] + weights[b0 + o], act)
        h = z
    for r in range(h.shape[0]):
        out[r] = 1.0 / (1.0 + np.exp(-np.float64(h[r, 0])))

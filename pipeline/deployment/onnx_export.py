"""ONNX export of a trained model with the positional encoding inside the graph, so the exported model
takes raw joint angles q (n, dof) float64 radians and returns `probabilities` (n, 2) float32
(free, collision).

- scikit-learn (and xgboost) pipelines: skl2onnx's graph of the fitted Pipeline, behind an encoding
  graph (Mul by the frequencies, Sin, Cos, Concat in float64, then Cast to float32) joined with
  onnx.compose.merge_models.
- PyTorch networks (pipeline.learning.encoding_layer.CollisionNet): torch.onnx of the network with a softmax-free two-column
  output; its Encoding layer is already part of it.
"""

from __future__ import annotations

import io
from types import SimpleNamespace

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

from pipeline.learning import encoding

OPSET = 17
IR_VERSION = 8  # the IR of opset 17 (onnx writes its newest by default, which onnxruntime may not read yet)
INPUT, OUTPUT = "q", "probabilities"


def encoding_graph(dof: int, frequencies: np.ndarray) -> onnx.ModelProto:
    """q (n, dof) float64 -> 'encoded' (n, dof (1 + 2L)) float32, the column order of
    pipeline.learning.encoding.positional_encoding; `frequencies` (L, dof), 2^k pi for the paper's encoding."""
    L = frequencies.shape[0]
    nodes, inits = [], []
    if L == 0:
        nodes.append(helper.make_node("Cast", [INPUT], ["encoded"], to=TensorProto.FLOAT))
    else:
        inits += [
            numpy_helper.from_array(np.asarray(frequencies, np.float64).reshape(1, L * dof), "freq"),
            numpy_helper.from_array(np.tile(np.arange(dof), L).astype(np.int64), "cols"),
        ]
        nodes += [
            helper.make_node(
                "Gather", [INPUT, "cols"], ["q_tiled"], axis=1
            ),  # (n, L dof): theta repeated per band
            helper.make_node("Mul", ["q_tiled", "freq"], ["angles"]),
            helper.make_node("Sin", ["angles"], ["sin"]),
            helper.make_node("Cos", ["angles"], ["cos"]),
        ]
        # per band k: the dof sines, then the dof cosines
        shape = numpy_helper.from_array(np.array([0, L, dof], np.int64), "band_shape")
        flat = numpy_helper.from_array(np.array([0, 2 * L * dof], np.int64), "flat_shape")
        inits += [shape, flat]
        nodes += [
            helper.make_node("Reshape", ["sin", "band_shape"], ["sin3"]),
            helper.make_node("Reshape", ["cos", "band_shape"], ["cos3"]),
            helper.make_node("Concat", ["sin3", "cos3"], ["pairs"], axis=2),  # (n, L, 2 dof)
            helper.make_node("Reshape", ["pairs", "flat_shape"], ["pairs_flat"]),
            helper.make_node("Concat", [INPUT, "pairs_flat"], ["encoded64"], axis=1),
            helper.make_node("Cast", ["encoded64"], ["encoded"], to=TensorProto.FLOAT),
        ]
    graph = helper.make_graph(
        nodes,
        "positional_encoding",
        [helper.make_tensor_value_info(INPUT, TensorProto.DOUBLE, [None, dof])],
        [helper.make_tensor_value_info("encoded", TensorProto.FLOAT, [None, dof * (1 + 2 * L)])],
        inits,
    )
    return helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)], ir_version=IR_VERSION)


def _register_xgboost() -> None:
    from onnxmltools.convert.xgboost.operator_converters.XGBoost import convert_xgboost
    from skl2onnx import update_registered_converter
    from skl2onnx.common.shape_calculator import calculate_linear_classifier_output_shapes
    from xgboost import XGBClassifier

    update_registered_converter(
        XGBClassifier,
        "XGBoostXGBClassifier",
        calculate_linear_classifier_output_shapes,
        convert_xgboost,
        options={"nocl": [True, False], "zipmap": [True, False, "columns"]},
    )


def _ints_for_missing_flags() -> None:
    """skl2onnx 1.20 writes a tree leaf's missing-value flag as a Python bool, which onnx >= 1.18 refuses
    in an INTS attribute (HistGradientBoosting fails to convert): cast it to int."""
    from skl2onnx.common import tree_ensemble

    original = tree_ensemble.add_node
    if getattr(original, "casts_missing_flag", False):
        return

    def add_node(*args, nodes_missing_value_tracks_true=0, **kwargs):
        return original(*args, nodes_missing_value_tracks_true=int(nodes_missing_value_tracks_true), **kwargs)

    add_node.casts_missing_flag = True
    tree_ensemble.add_node = add_node


class _Writer:
    """Initializers and nodes added to a skl2onnx `container` under `scope`'s unique names."""

    def __init__(self, scope, container):
        self.name, self.container = scope.get_unique_variable_name, container

    def const(self, values, dtype=TensorProto.DOUBLE) -> str:
        """An initializer holding `values`; returns its name."""
        values = np.asarray(values)
        n = self.name("qt_const")
        self.container.add_initializer(n, dtype, list(values.shape), values.ravel().tolist())
        return n

    def node(self, op, inputs, **attrs) -> str:
        """A node `op` on `inputs`; returns its output's name."""
        out = self.name(f"qt_{op.lower()}")
        self.container.add_node(op, inputs, [out], name=self.name(f"QT{op}"), **attrs)
        return out


def _interp(w: _Writer, x: str, xp: np.ndarray, fp: np.ndarray, steps: int, offsets: str) -> str:
    """np.interp per column: j = the last index with xp[j] <= x (0 below xp[0]), then the line to j + 1."""
    const, node = w.const, w.node
    n_q, n_f = xp.shape
    padded = np.vstack(
        [xp, np.full((2**steps + 1 - n_q, n_f), np.inf)]
    )  # +inf never <= x: the search stays in range
    table = const(padded.T.ravel())
    j = node(
        "Mul", [node("Cast", [x], to=TensorProto.INT64), const(np.int64(0), TensorProto.INT64)]
    )  # zeros (n, n_f)
    for k in reversed(range(steps)):
        candidate = node("Add", [j, const(np.int64(2**k), TensorProto.INT64)])
        ok = node("LessOrEqual", [node("Gather", [table, node("Add", [candidate, offsets])], axis=0), x])
        j = node("Where", [ok, candidate, j])
    upper = node(
        "Min",
        [
            node("Add", [j, const(np.int64(1), TensorProto.INT64)]),
            const(np.int64(n_q - 1), TensorProto.INT64),
        ],
    )
    flat_x, flat_f, rows = (
        const(xp.T.ravel()),
        const(np.tile(fp, n_f)),
        const((np.arange(n_f) * n_q)[None, :], TensorProto.INT64),
    )
    at = {i: node("Add", [i, rows]) for i in (j, upper)}
    x0, x1 = (node("Gather", [flat_x, at[i]], axis=0) for i in (j, upper))
    y0, y1 = (node("Gather", [flat_f, at[i]], axis=0) for i in (j, upper))
    dx = node("Sub", [x1, x0])
    flat = node("LessOrEqual", [dx, const(0.0)])
    slope = node(
        "Where",
        [flat, const(0.0), node("Div", [node("Sub", [y1, y0]), node("Where", [flat, const(1.0), dx])])],
    )
    return node("Add", [y0, node("Mul", [slope, node("Sub", [x, x0])])])


def _quantile_converter(scope, operator, container) -> None:
    """QuantileTransformer (uniform output) as a binary search over each feature's quantiles, written
    node by node: skl2onnx's own converter builds the same search through its algebra API, which re-walks
    the whole expression at every step (486 s for 1,553 quantiles x 30 features here, against
    milliseconds). Computes scikit-learn's transform in float64: the mean of the forward and the reversed
    interpolation (which splits tied quantiles evenly), then 0 / 1 within 1e-7 of the ends."""
    from skl2onnx.common.data_types import guess_proto_type

    qt = operator.raw_operator
    if qt.output_distribution != "uniform":
        raise ValueError(
            f"ONNX export of a QuantileTransformer needs output_distribution='uniform', not {qt.output_distribution!r}"
        )
    q, r = np.asarray(qt.quantiles_, np.float64), np.asarray(qt.references_, np.float64)
    n_q, n_f = q.shape
    steps = max(1, int(n_q - 1).bit_length())  # 2**steps >= n_q: the search lands on any index
    w = _Writer(scope, container)
    const, node = w.const, w.node
    x = node("Cast", [operator.inputs[0].full_name], to=TensorProto.DOUBLE)
    offsets = const((np.arange(n_f) * (2**steps + 1))[None, :], TensorProto.INT64)
    forward = _interp(w, x, q, r, steps, offsets)
    backward = _interp(w, node("Neg", [x]), -q[::-1], -r[::-1], steps, offsets)
    y = node("Mul", [node("Sub", [forward, backward]), const(0.5)])
    y = node(
        "Where", [node("Greater", [node("Add", [x, const(1e-7)]), const(q[-1][None, :])]), const(1.0), y]
    )
    y = node("Where", [node("Less", [node("Sub", [x, const(1e-7)]), const(q[0][None, :])]), const(0.0), y])
    container.add_node(
        "Cast",
        [y],
        [operator.outputs[0].full_name],
        name=w.name("QTCast"),
        to=guess_proto_type(operator.outputs[0].type),
    )


def _register_quantile() -> None:
    from skl2onnx import update_registered_converter
    from skl2onnx.shape_calculators.quantile_transformer import quantile_transformer_shape_calculator
    from sklearn.preprocessing import QuantileTransformer

    update_registered_converter(
        QuantileTransformer,
        "SklearnQuantileTransformer",
        quantile_transformer_shape_calculator,
        _quantile_converter,
    )


def _as_logistic(lda):
    """A binary LDA is expit(decision), which is what a LogisticRegression with its coefficients computes;
    skl2onnx's own LDA converter scores binary LDA differently from scikit-learn 1.9 (up to 0.15 apart)."""
    from sklearn.linear_model import LogisticRegression

    lr = LogisticRegression()
    lr.coef_, lr.intercept_, lr.classes_ = lda.coef_, lda.intercept_, lda.classes_
    return lr


def scikit_learn(pipeline):
    """The fitted Pipeline with scikit-learn's own classifier last: an MLP trained by the PyTorch engine
    (pipeline.learning.estimators.TorchMLP) holds its weights as a plain MLPClassifier, `mlp_`."""
    from sklearn.pipeline import Pipeline

    clf = pipeline.steps[-1][1]
    return (
        Pipeline([*pipeline.steps[:-1], (pipeline.steps[-1][0], clf.mlp_)])
        if hasattr(clf, "mlp_")
        else pipeline
    )


def sklearn_onnx(pipeline, dof: int, L: int) -> onnx.ModelProto:
    """A fitted scikit-learn Pipeline that reads encoded float32 rows, behind the paper's encoding."""
    from skl2onnx import to_onnx
    from skl2onnx.common.data_types import FloatTensorType
    from sklearn.pipeline import Pipeline

    # skl2onnx asks every step whether it is a classifier, which a 'passthrough' string cannot answer
    pipeline = Pipeline(
        [
            step
            for step in scikit_learn(pipeline).steps
            if not (isinstance(step[1], str) and step[1] == "passthrough")
        ]
    )
    _register_quantile()
    kind = type(pipeline[-1]).__name__
    if kind == "XGBClassifier":
        _register_xgboost()
    elif kind == "HistGradientBoostingClassifier":
        _ints_for_missing_flags()
    elif kind == "LinearDiscriminantAnalysis":
        pipeline = Pipeline([*pipeline.steps[:-1], ("classifier", _as_logistic(pipeline[-1]))])
    width = dof * (1 + 2 * L)
    body = to_onnx(
        pipeline,
        initial_types=[("X", FloatTensorType([None, width]))],
        target_opset={"": OPSET, "ai.onnx.ml": 3},
        options={id(pipeline[-1]): {"zipmap": False}},
    )
    body = onnx.compose.add_prefix(body, "m_")
    frequencies = encoding.frequencies(L, dof)
    merged = onnx.compose.merge_models(encoding_graph(dof, frequencies), body, io_map=[("encoded", "m_X")])
    return _rename_output(merged, "m_probabilities")


def torch_onnx(checker, dof: int) -> onnx.ModelProto:
    """A trained pipeline.learning.encoding_layer.CollisionNet (eval mode) as ONNX, q float64 -> probabilities."""
    import torch

    class Probabilities(torch.nn.Module):
        def __init__(self, net):
            super().__init__()
            self.net = net

        def forward(self, q):
            p = torch.sigmoid(self.net(q))
            return torch.stack([1 - p, p], dim=1)

    buffer = io.BytesIO()
    torch.onnx.export(
        Probabilities(checker).eval(),
        (torch.zeros(2, dof, dtype=torch.float64),),
        buffer,
        input_names=[INPUT],
        output_names=[OUTPUT],
        dynamic_axes={INPUT: {0: "n"}, OUTPUT: {0: "n"}},
        opset_version=OPSET,
        dynamo=False,
    )
    return onnx.load_from_string(buffer.getvalue())


def export_model(pipeline, dof: int, L: int) -> onnx.ModelProto:
    """A trained model as one ONNX graph that reads raw joint angles (the encoding inside).

    Parameters
    ----------
    pipeline : sklearn.pipeline.Pipeline
        The fitted model as train builds it: a scikit-learn (or xgboost) Pipeline reading encoded rows,
        or one whose last step holds a PyTorch network (`module_`) reading raw angles.
    dof : int
        Joints of the robot: the width of the input q.
    L : int
        Encoding level the model was trained at (scikit-learn Pipelines only).

    Returns
    -------
    onnx.ModelProto
        Input `q` (n, dof) float64 radians, output `probabilities` (n, 2) float32 (free, collision).
    """
    clf = pipeline[-1]
    return torch_onnx(clf.module_, dof) if hasattr(clf, "module_") else sklearn_onnx(pipeline, dof, L)


def _rename_output(model: onnx.ModelProto, name: str) -> onnx.ModelProto:
    """Keep only output `name`, renamed to OUTPUT."""
    graph = model.graph
    graph.node.append(helper.make_node("Identity", [name], [OUTPUT]))
    keep = [o for o in graph.output if o.name == name]
    del graph.output[:]
    graph.output.append(helper.make_tensor_value_info(OUTPUT, keep[0].type.tensor_type.elem_type, [None, 2]))
    onnx.checker.check_model(model)
    return model


def logit_module(pipeline, dof: int, L: int):
    """A float64 torch module q (n, dof) -> collision logit (n,), encoding included, for gradients: the
    PyTorch network itself, or a scikit-learn MLP Pipeline rebuilt layer by layer (selection, rescaling,
    dense layers). Raises ValueError for models without a gradient (trees, KNN, ...)."""
    import copy

    from pipeline.learning.encoding_layer import Encoding

    pipeline = scikit_learn(pipeline)
    clf = pipeline[-1]
    if hasattr(clf, "module_"):
        return copy.deepcopy(clf.module_).double().eval()
    if type(clf).__name__ != "MLPClassifier":
        raise ValueError(f"{type(clf).__name__} has no gradient; only the PyTorch networks and MLPs do")
    layers = _torch_layers()
    encoding = Encoding(dof, L, learned=False).double()
    return layers.Logit(
        [
            encoding,
            layers.Columns(np.flatnonzero(pipeline["variance"].get_support())),
            *_rescaling(layers, pipeline["rescaling"]),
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

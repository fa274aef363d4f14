"""What skl2onnx needs beyond its own converters to turn the train stage's Pipelines into ONNX: XGBoost's
converter (onnxmltools), a QuantileTransformer converter that interpolates as scikit-learn does, a cast of
the tree-ensemble missing-value flag that onnx >= 1.18 refuses as a bool (a patch of skl2onnx, applied
once), a binary LDA as the LogisticRegression it equals, and the PyTorch-trained MLP unwrapped to its
plain MLPClassifier. `prepared` applies them to one Pipeline."""

from __future__ import annotations

import numpy as np
from onnx import TensorProto


def scikit_learn(model):
    """The fitted Pipeline with scikit-learn's own classifier last: an MLP trained by the PyTorch engine
    (pipeline.learning.estimators.TorchMLP) holds its weights as a plain MLPClassifier, `mlp_`."""
    from sklearn.pipeline import Pipeline

    clf = model.steps[-1][1]
    return Pipeline([*model.steps[:-1], (model.steps[-1][0], clf.mlp_)]) if hasattr(clf, "mlp_") else model


def prepared(model):
    """The fitted Pipeline as skl2onnx converts it, with the converters it needs registered: the
    scikit-learn classifier last (unwrapped), no 'passthrough' step (skl2onnx asks every step whether it is
    a classifier, which a string cannot answer), a binary LDA as its logistic twin; the quantile
    converter, XGBoost's and the tree-ensemble fix where its classifier needs them."""
    from sklearn.pipeline import Pipeline

    model = Pipeline(
        [
            step
            for step in scikit_learn(model).steps
            if not (isinstance(step[1], str) and step[1] == "passthrough")
        ]
    )
    _register_quantile()
    kind = type(model[-1]).__name__
    if kind == "XGBClassifier":
        _register_xgboost()
    elif kind == "HistGradientBoostingClassifier":
        _ints_for_missing_flags()
    elif kind == "LinearDiscriminantAnalysis":
        model = Pipeline([*model.steps[:-1], ("classifier", _as_logistic(model[-1]))])
    return model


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
    # +inf never <= x: the search stays in range
    padded = np.vstack([xp, np.full((2**steps + 1 - n_q, n_f), np.inf)])
    table = const(padded.T.ravel())
    # zeros (n, n_f)
    j = node("Mul", [node("Cast", [x], to=TensorProto.INT64), const(np.int64(0), TensorProto.INT64)])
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

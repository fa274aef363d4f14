"""ONNX export of a trained model with the positional encoding inside the graph, so the exported model
takes raw joint angles q (n, dof) float64 radians and returns `probabilities` (n, 2) float32
(free, collision).

- scikit-learn (and xgboost) pipelines: skl2onnx's graph of the fitted Pipeline (the converters it needs:
  pipeline.deployment.onnx_converters), behind an encoding graph (Mul by the frequencies, Sin, Cos,
  Concat in float64, then Cast to float32) joined with onnx.compose.merge_models.
- PyTorch networks (pipeline.learning.encoding_layer.CollisionNet): torch.onnx of the network with a
  softmax-free two-column output; its Encoding layer is already part of it.
"""

from __future__ import annotations

import io

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

from pipeline.deployment import onnx_converters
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
            # (n, L dof): theta repeated per band
            helper.make_node("Gather", [INPUT, "cols"], ["q_tiled"], axis=1),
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


def sklearn_onnx(model, dof: int, L: int) -> onnx.ModelProto:
    """A fitted scikit-learn Pipeline that reads encoded float32 rows, behind the paper's encoding."""
    from skl2onnx import to_onnx
    from skl2onnx.common.data_types import FloatTensorType

    model = onnx_converters.prepared(model)
    width = dof * (1 + 2 * L)
    body = to_onnx(
        model,
        initial_types=[("X", FloatTensorType([None, width]))],
        target_opset={"": OPSET, "ai.onnx.ml": 3},
        options={id(model[-1]): {"zipmap": False}},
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


def export_model(model, dof: int, L: int) -> onnx.ModelProto:
    """A trained model as one ONNX graph that reads raw joint angles (the encoding inside).

    Parameters
    ----------
    model : sklearn.pipeline.Pipeline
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
    clf = model[-1]
    return torch_onnx(clf.module_, dof) if hasattr(clf, "module_") else sklearn_onnx(model, dof, L)


def _rename_output(model: onnx.ModelProto, name: str) -> onnx.ModelProto:
    """Keep only output `name`, renamed to OUTPUT."""
    graph = model.graph
    graph.node.append(helper.make_node("Identity", [name], [OUTPUT]))
    keep = [o for o in graph.output if o.name == name]
    del graph.output[:]
    graph.output.append(helper.make_tensor_value_info(OUTPUT, keep[0].type.tensor_type.elem_type, [None, 2]))
    onnx.checker.check_model(model)
    return model

"""Small ONNX models built in the tests with the onnx package, so DepthModel meets real onnxruntime
sessions whose outputs the tests can compute by hand."""

from __future__ import annotations

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper


def linear_depth_model(path, *, weights=(0.2, 0.3, 0.5), bias=0.5, layout="nchw", size=(48, 64), pool=2,
                       dynamic=False, extra_output=False, in_channels=3) -> None:
    """depth = AvgPool_pool(Σ_c w_c · x_c + bias): a 1×1 convolution and an average pool."""
    h, w = size
    hs, ws = ("H", "W") if dynamic else (h, w)
    in_shape = [1, in_channels, hs, ws] if layout == "nchw" else [1, hs, ws, in_channels]
    nodes, inits = [], []
    src = "image"
    if layout == "nhwc":
        nodes.append(helper.make_node("Transpose", ["image"], ["x_nchw"], perm=[0, 3, 1, 2]))
        src = "x_nchw"
    wt = np.asarray(weights, np.float32).reshape(1, in_channels, 1, 1)
    inits += [numpy_helper.from_array(wt, "w"), numpy_helper.from_array(np.array([bias], np.float32), "b")]
    nodes.append(helper.make_node("Conv", [src, "w", "b"], ["lin"]))
    nodes.append(helper.make_node("AveragePool", ["lin"], ["depth"], kernel_shape=[pool, pool], strides=[pool, pool]))
    oh, ow = ("h2", "w2") if dynamic else (h // pool, w // pool)
    outputs = [helper.make_tensor_value_info("depth", TensorProto.FLOAT, [1, 1, oh, ow])]
    if extra_output:
        nodes.append(helper.make_node("Identity", ["lin"], ["features"]))
        outputs.append(helper.make_tensor_value_info("features", TensorProto.FLOAT, [1, 1, hs, ws]))
    graph = helper.make_graph(nodes, "linear_depth", [helper.make_tensor_value_info("image", TensorProto.FLOAT, in_shape)],
                              outputs, inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    onnx.checker.check_model(model)
    onnx.save(model, str(path))


def expected_linear_depth(x_chw01: np.ndarray, weights, bias, pool=2) -> np.ndarray:
    """The same network in NumPy, on a 3×H×W float input already preprocessed."""
    lin = np.tensordot(np.asarray(weights, np.float64), x_chw01.astype(np.float64), axes=1) + bias
    h, w = lin.shape
    return lin[: h // pool * pool, : w // pool * pool].reshape(h // pool, pool, w // pool, pool).mean(axis=(1, 3))

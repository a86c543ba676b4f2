"""Small ONNX models built in the tests with the onnx package, whose outputs the tests know: depth
models for DepthModel, constant-output models for the Detector's pre- and post-processing."""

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


def constant_model(output: np.ndarray, *, channels: int = 3, size: tuple[int, int] = (64, 64),
                   dynamic: bool = False, metadata: dict[str, str] | None = None) -> bytes:
    """A model whose output is ``output`` whatever the image (it still reads the image: output + 0·mean)."""
    h, w = size
    shape = ["batch", "c", "h", "w"] if dynamic else [1, channels, h, w]
    inp = helper.make_tensor_value_info("images", TensorProto.FLOAT, shape)
    out = helper.make_tensor_value_info("out", TensorProto.FLOAT, list(output.shape))
    nodes = [
        helper.make_node("ReduceMean", ["images"], ["m"], keepdims=0),
        helper.make_node("Mul", ["m", "zero"], ["z"]),
        helper.make_node("Add", ["const", "z"], ["out"]),
    ]
    inits = [numpy_helper.from_array(np.asarray(output, np.float32), "const"),
             numpy_helper.from_array(np.array(0, np.float32), "zero")]
    model = helper.make_model(helper.make_graph(nodes, "const", [inp], [out], inits),
                              opset_imports=[helper.make_opsetid("", 13)])
    model.ir_version = 8
    if metadata:
        helper.set_model_props(model, metadata)
    onnx.checker.check_model(model)
    return model.SerializeToString()


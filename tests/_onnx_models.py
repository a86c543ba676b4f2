"""Tiny hand-built ONNX models with a known output, for testing the Detector's pre- and post-processing."""

from __future__ import annotations

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper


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


"""The ONNX graph of a Darknet network: every YOLO head decoded, in OpenCV's row order."""

from __future__ import annotations

import json
import logging
from collections.abc import Mapping
from os import PathLike
from pathlib import Path
from typing import Any
import numpy as np
from fastobstacle._extras import require
from fastobstacle._core import InvalidInputError
from fastobstacle._onnx import ModelContract
from fastobstacle.detection.darknet.weights import DARKNET_BN_EPS, DarknetWeights, fuse_batchnorm, read_weights
from fastobstacle.detection.darknet.cfg import StrPath, Layer, META_NAMES, Network, OPSET, parse_network

log = logging.getLogger(__name__)


# ----------------------------------------------------------------------------------------------- ONNX graph


class _Graph:
    """Accumulates ONNX nodes and initialisers with unique names."""

    def __init__(self, onnx: Any) -> None:
        self.onnx, self.h = onnx, onnx.helper
        self.nodes: list[Any] = []
        self.inits: list[Any] = []
        self._n = 0

    def name(self, stem: str) -> str:
        self._n += 1
        return f"{stem}_{self._n}"

    def const(self, stem: str, value: np.ndarray) -> str:
        name = self.name(stem)
        self.inits.append(self.onnx.numpy_helper.from_array(np.asarray(value), name))
        return name

    def op(self, op_type: str, inputs: list[str], stem: str | None = None, **attrs: Any) -> str:
        out = self.name(stem or op_type.lower())
        self.nodes.append(self.h.make_node(op_type, inputs, [out], name=out, **attrs))
        return out

    def activation(self, x: str, act: str, stem: str) -> str:
        if act == "linear":
            return x
        if act == "leaky":
            return self.op("LeakyRelu", [x], f"{stem}_leaky", alpha=0.1)
        if act == "relu":
            return self.op("Relu", [x], f"{stem}_relu")
        if act == "logistic":
            return self.op("Sigmoid", [x], f"{stem}_logistic")
        if act == "tanh":
            return self.op("Tanh", [x], f"{stem}_tanh")
        if act == "mish":  # x · tanh(softplus(x)); ONNX's Mish op needs opset 18
            return self.op("Mul", [x, self.op("Tanh", [self.op("Softplus", [x])])], f"{stem}_mish")
        if act == "swish":
            return self.op("Mul", [x, self.op("Sigmoid", [x])], f"{stem}_swish")
        raise AssertionError(act)  # parse_network has already refused anything else


def _yolo_head(g: _Graph, x: str, lay: Layer, net: Network) -> str:
    """Decodes one head: ``[B, A·(5+nc), H, W]`` → ``[B, H·W·A, 5+nc]`` rows of cx, cy, w, h (input pixels),
    sigmoid(objectness), sigmoid(classes)."""
    p = lay.params
    _, gh, gw = lay.out_shape
    na, nc = len(p["mask"]), p["classes"]
    stem = f"yolo{lay.index}"
    # [B, A, 5+nc, H, W] → [B, H, W, A, 5+nc]: rows by grid row, column, then anchor (OpenCV's order).
    t = g.op("Reshape", [x, g.const(f"{stem}_shape5", np.array([-1, na, 5 + nc, gh, gw], np.int64))], f"{stem}_r5")
    t = g.op("Transpose", [t], f"{stem}_t", perm=[0, 3, 4, 1, 2])

    def cut(start: int, stop: int, tag: str) -> str:
        return g.op("Slice", [t, g.const(f"{stem}_s{tag}", np.array([start], np.int64)),
                              g.const(f"{stem}_e{tag}", np.array([stop], np.int64)),
                              g.const(f"{stem}_a{tag}", np.array([4], np.int64))], f"{stem}_{tag}")

    txy, twh, rest = cut(0, 2, "xy"), cut(2, 4, "wh"), cut(4, 5 + nc, "oc")
    # cx = (sigmoid(tx) · s − (s − 1) / 2 + col) · (net width / grid width), likewise cy; s = scale_x_y.
    cols, rows = np.meshgrid(np.arange(gw, dtype=np.float32), np.arange(gh, dtype=np.float32))
    s = float(p["scale_x_y"])
    offset = np.stack([cols, rows], -1)[:, :, None, :] - np.float32((s - 1) / 2)  # [H, W, 1, 2]
    stride = np.array([net.width / gw, net.height / gh], np.float32)
    xy = g.op("Sigmoid", [txy], f"{stem}_sig_xy")
    if s != 1.0:
        xy = g.op("Mul", [xy, g.const(f"{stem}_sxy", np.array(s, np.float32))])
    xy = g.op("Mul", [g.op("Add", [xy, g.const(f"{stem}_grid", offset.astype(np.float32))]),
                      g.const(f"{stem}_stride", stride)], f"{stem}_xy_px")
    # w = exp(tw) · anchor_w: Darknet's anchors are already in network-input pixels.
    anchors = np.array(p["anchors"], np.float32).reshape(1, 1, na, 2)
    wh = g.op("Mul", [g.op("Exp", [twh]), g.const(f"{stem}_anchors", anchors)], f"{stem}_wh_px")
    rest = g.op("Sigmoid", [rest], f"{stem}_sig_oc")
    t = g.op("Concat", [xy, wh, rest], f"{stem}_cat", axis=4)
    return g.op("Reshape", [t, g.const(f"{stem}_shape3", np.array([0, -1, 5 + nc], np.int64))], f"{stem}_rows")


def darknet_contract(network: Network) -> ModelContract:
    """What a converted Darknet model records about itself (:mod:`fastobstacle._onnx`): its input size and
    channels, RGB / 255 with no mean/std, Darknet's plain resize (no letterbox), the ``darknet`` output layout
    and its box encoding."""
    channels = {3: ("r", "g", "b"), 4: ("r", "g", "b", "depth")}.get(network.channels)
    return ModelContract(task="detect", input_size=(network.height, network.width),
                         input_channels=channels, input_color="rgb", letterbox=False,
                         input_scale=1 / 255, mean=(0.0, 0.0, 0.0), std=(1.0, 1.0, 1.0), output="darknet",
                         boxes="cxcywh_input_pixels")


def build_onnx(network: Network, weights: DarknetWeights, *, fuse_bn: bool = True,
               class_names: list[str] | None = None, doc: str = "",
               contract: ModelContract | Mapping[str, Any] | None = None) -> Any:
    """The ONNX ``ModelProto`` of ``network`` with ``weights`` (see :func:`to_onnx`)."""
    onnx = require("onnx", "fastobstacle.detection.darknet's ONNX export", extra="convert")
    g = _Graph(onnx)
    outs: list[str] = []
    heads: list[str] = []
    for lay in network.layers:
        src = ["images" if j < 0 else outs[j] for j in lay.inputs]
        p = lay.params
        stem = f"l{lay.index}_{lay.type}"
        if lay.type == "convolutional":
            w = weights.layers[lay.index]
            if fuse_bn:
                kernel, bias = fuse_batchnorm(w)
                y = g.op("Conv", [src[0], g.const(f"{stem}_w", kernel), g.const(f"{stem}_b", bias)], stem,
                         kernel_shape=[p["size"]] * 2, strides=list(p["stride"]), pads=[p["pad"]] * 4,
                         group=p["groups"])
            else:
                y = g.op("Conv", [src[0], g.const(f"{stem}_w", w.weights)], stem,
                         kernel_shape=[p["size"]] * 2, strides=list(p["stride"]), pads=[p["pad"]] * 4,
                         group=p["groups"])
                if p["batch_normalize"]:
                    if w.scales is None or w.rolling_mean is None or w.rolling_variance is None:
                        raise InvalidInputError(f"weights: layer {lay.index} [convolutional] is batch-normalised "
                                                "but its weights have no scales, rolling mean and variance")
                    # ONNX divides by sqrt(var' + eps); var' = (sqrt(var) + eps)² − eps makes that Darknet's
                    # sqrt(var) + eps exactly.
                    v = (np.sqrt(w.rolling_variance.astype(np.float64)) + DARKNET_BN_EPS) ** 2 - DARKNET_BN_EPS
                    y = g.op("BatchNormalization", [y, g.const(f"{stem}_scale", w.scales),
                                                    g.const(f"{stem}_bias", w.biases),
                                                    g.const(f"{stem}_mean", w.rolling_mean),
                                                    g.const(f"{stem}_var", v.astype(np.float32))],
                             f"{stem}_bn", epsilon=DARKNET_BN_EPS)
                else:
                    y = g.op("Add", [y, g.const(f"{stem}_b", w.biases.reshape(1, -1, 1, 1))], f"{stem}_bias")
            y = g.activation(y, p["activation"], stem)
        elif lay.type == "maxpool":
            b, e = p["pads"]
            y = g.op("MaxPool", [src[0]], stem, kernel_shape=[p["size"]] * 2, strides=list(p["stride"]),
                     pads=[b, b, e, e])
        elif lay.type == "route":
            parts = src
            if p["groups"] > 1:
                parts = []
                for j, s_ in zip(lay.inputs, src):
                    part = network.layers[j].out_shape[0] // p["groups"]
                    start = p["group_id"] * part
                    parts.append(g.op("Slice", [s_, g.const(f"{stem}_s", np.array([start], np.int64)),
                                                g.const(f"{stem}_e", np.array([start + part], np.int64)),
                                                g.const(f"{stem}_a", np.array([1], np.int64))], f"{stem}_group"))
            y = parts[0] if len(parts) == 1 else g.op("Concat", parts, stem, axis=1)
        elif lay.type == "shortcut":
            y = g.activation(g.op("Add", src, stem), p["activation"], stem)
        elif lay.type == "upsample":
            st = float(p["stride"])
            y = g.op("Resize", [src[0], "", g.const(f"{stem}_scales", np.array([1, 1, st, st], np.float32))], stem,
                     mode="nearest", coordinate_transformation_mode="asymmetric", nearest_mode="floor")
            if p["scale"] != 1.0:
                y = g.op("Mul", [y, g.const(f"{stem}_k", np.array(p["scale"], np.float32))], f"{stem}_scale")
        else:  # yolo: its own output is never a feature map (parse_network guarantees it)
            heads.append(_yolo_head(g, src[0], lay, network))
            y = src[0]
        outs.append(y)
    final = heads[0] if len(heads) == 1 else g.op("Concat", heads, "heads", axis=1)
    g.nodes.append(g.h.make_node("Identity", [final], ["output"], name="output"))
    nc = network.num_classes
    inp = g.h.make_tensor_value_info("images", onnx.TensorProto.FLOAT,
                                     ["batch", network.channels, network.height, network.width])
    out = g.h.make_tensor_value_info("output", onnx.TensorProto.FLOAT, ["batch", network.n_rows, 5 + nc])
    graph = g.h.make_graph(g.nodes, "darknet", [inp], [out], initializer=g.inits)
    model = g.h.make_model(graph, opset_imports=[g.h.make_opsetid("", OPSET)], producer_name="fastobstacle.darknet",
                           doc_string=doc)
    model.ir_version = 8  # the IR of opset 13; readable by every onnxruntime since 1.10
    meta = darknet_contract(network).merged(contract).to_props()
    if class_names is not None:
        meta[META_NAMES] = json.dumps(list(class_names))
    g.h.set_model_props(model, meta)
    onnx.checker.check_model(model)
    return model


def read_names(path: StrPath) -> list[str]:
    """Class names, one a line (Darknet's ``.names``), blank lines skipped."""
    return [s.strip() for s in Path(path).read_text(encoding="utf-8").splitlines() if s.strip()]


def to_onnx(cfg: StrPath, weights: StrPath, out: StrPath, *, names: StrPath | list[str] | None = None,
            fuse_bn: bool = True, contract: ModelContract | Mapping[str, Any] | None = None) -> Network:
    """Converts a Darknet ``cfg`` + ``weights`` into an ONNX model at ``out``; returns the parsed network.

    The model's input ``images`` is ``[batch, channels, height, width]`` float32 (the cfg's ``[net]`` size;
    the values are whatever the network was trained on — Darknet's RGB / 255); its output ``output`` is
    ``[batch, N, 5 + nc]`` as the module docstring describes. Batch norm is folded into the convolutions
    (``fuse_bn=True``, computed in float64) or kept as ``BatchNormalization`` nodes with Darknet's epsilon.
    ``names`` (a ``.names`` file or a list) is stored in the model's metadata, where
    :meth:`fastobstacle.Detector.from_onnx` finds it, beside the contract (:func:`darknet_contract`, with the
    fields of ``contract`` — e.g. ``depth_max_m`` of an RGB-D model, or ``train`` provenance — put over it).
    """
    network = parse_network(cfg)
    params = read_weights(weights, network)
    class_names = read_names(names) if isinstance(names, (str, PathLike)) else names
    if class_names is not None and len(class_names) != network.num_classes:
        raise InvalidInputError(f"names: the cfg has {network.num_classes} classes, got {len(class_names)} names")
    model = build_onnx(network, params, fuse_bn=fuse_bn, class_names=class_names, contract=contract,
                       doc=f"Converted from {Path(cfg).name} + {Path(weights).name} by fastobstacle.darknet")
    out_path = Path(out)
    out_path.write_bytes(model.SerializeToString())
    log.info("wrote %s: input [B, %d, %d, %d], output [B, %d, %d], %d heads", out_path, network.channels,
             network.height, network.width, network.n_rows, 5 + network.num_classes, len(network.heads))
    return network


def to_opencv_layout(rows: np.ndarray, input_size: tuple[int, int], *, threshold: float = 0.2) -> np.ndarray:
    """Our rows ``[..., 5 + nc]`` in OpenCV's Darknet layout: coordinates as fractions of the network input
    (``input_size = (height, width)``) and class scores multiplied by objectness, set to 0 below ``threshold``
    (OpenCV's region layer does both)."""
    h, w = input_size
    out = np.array(rows, dtype=np.float32, copy=True)
    out[..., [0, 2]] /= np.float32(w)
    out[..., [1, 3]] /= np.float32(h)
    scores = out[..., 5:] * out[..., 4:5]
    out[..., 5:] = np.where(scores >= threshold, scores, 0)
    return out


__all__ = ["build_onnx", "darknet_contract", "read_names", "to_onnx", "to_opencv_layout"]

"""Darknet (``.cfg`` + ``.weights``) → ONNX, for the layers YOLOv3 and YOLOv3-tiny use.

:func:`to_onnx` parses the network description, reads the weights file, and writes an ONNX graph whose
single output ``output`` is ``[batch, N, 5 + nc]``: every YOLO head decoded and concatenated in head order
(cfg order), each head's rows ordered by grid row, grid column, then anchor — the order OpenCV's Darknet
reader uses, so row ``i`` here is row ``i`` of OpenCV's output. A row is ``cx, cy, w, h`` in **pixels of the
network input** (SPEC §7, as PyTorch-YOLOv3 exports), then objectness and the class probabilities, both after
the sigmoid and *not* multiplied together. (OpenCV instead gives fractions of the image and multiplies class
probabilities by objectness, zeroing them below 0.2; :func:`to_opencv_layout` turns our rows into that.)

Supported sections: ``[net]``, ``[convolutional]`` (with or without ``batch_normalize``; activations linear,
leaky, relu, logistic, tanh, mish, swish; ``groups``), ``[maxpool]`` (Darknet's padding, stride 1 included),
``[route]`` (one or more layers, ``groups``/``group_id``), ``[shortcut]``, ``[upsample]`` and ``[yolo]``
(``mask``, ``anchors``, ``scale_x_y``). Any number of input channels and of YOLO heads works, e.g. the thesis's
4-channel, 5-head YOLOv3 (SPEC §5). Anything else is refused with the layer's index and type.

Building the graph needs the ``onnx`` package (``pip install 'fastobstacle[convert]'``); reading a cfg and its
weights needs only NumPy.
"""

from __future__ import annotations

from fastobstacle.detection.darknet.cfg import (StrPath, ACTIVATIONS, SUPPORTED_LAYERS, OPSET, META_FORMAT,
                                                META_BOXES, META_NAMES, Section, parse_cfg, Layer, Network,
                                                parse_network)
from fastobstacle.detection.darknet.weights import (ConvWeights, DarknetWeights, header_size, read_weights,
                                                    write_weights, DARKNET_BN_EPS, fuse_batchnorm)
from fastobstacle.detection.darknet.export import build_onnx, darknet_contract, read_names, to_onnx, to_opencv_layout

__all__ = [
    "ACTIVATIONS",
    "ConvWeights",
    "DARKNET_BN_EPS",
    "DarknetWeights",
    "Layer",
    "META_BOXES",
    "META_FORMAT",
    "META_NAMES",
    "Network",
    "OPSET",
    "SUPPORTED_LAYERS",
    "Section",
    "StrPath",
    "build_onnx",
    "darknet_contract",
    "fuse_batchnorm",
    "header_size",
    "parse_cfg",
    "parse_network",
    "read_names",
    "read_weights",
    "to_onnx",
    "to_opencv_layout",
    "write_weights",
]

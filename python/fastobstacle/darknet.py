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

import json
import logging
import re
from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path
from typing import Any, Union

import numpy as np

from ._core import InvalidInputError

log = logging.getLogger(__name__)

StrPath = Union[str, "PathLike[str]"]

#: Activations a convolutional or shortcut layer may use.
ACTIVATIONS = ("linear", "leaky", "relu", "logistic", "tanh", "mish", "swish")
#: Layer sections this converter understands (``[net]`` aside).
SUPPORTED_LAYERS = ("convolutional", "maxpool", "route", "shortcut", "upsample", "yolo")
# Darknet's own short names for some sections.
_ALIASES = {"conv": "convolutional", "max": "maxpool", "network": "net"}

#: ONNX opset of the graphs written (Resize with a ``scales`` input, Slice with inputs: opset ≥ 13).
OPSET = 13
#: Metadata key → meaning, written into every converted model and read back by :class:`~fastobstacle.Detector`.
META_FORMAT = "fastobstacle.output"
META_BOXES = "fastobstacle.boxes"
META_NAMES = "names"


# ---------------------------------------------------------------------------------------------- cfg parsing


@dataclass(frozen=True)
class Section:
    """One ``[type]`` block of a cfg file: its options as strings, and the line it starts on (1-based)."""

    type: str
    options: dict[str, str]
    line: int


def parse_cfg(cfg: StrPath | str, *, text: bool = False) -> list[Section]:
    """Splits a Darknet cfg into sections. ``cfg`` is a path, or the cfg itself with ``text=True``.

    Comments start with ``#`` or ``;``; keys and values are stripped of spaces (Darknet strips them too), and a
    key repeated in one section keeps its last value.
    """
    if text:
        source, content = "cfg", str(cfg)
    else:
        path = Path(cfg)
        source = str(path)
        try:
            content = path.read_text(encoding="utf-8", errors="replace")
        except OSError as exc:
            raise OSError(f"cfg: cannot read {path}: {exc.strerror or exc}") from None
    sections: list[Section] = []
    current: tuple[str, dict[str, str], int] | None = None
    for lineno, raw in enumerate(content.splitlines(), start=1):
        line = raw.split("#", 1)[0].split(";", 1)[0].strip()
        if not line:
            continue
        if line.startswith("["):
            if not line.endswith("]") or len(line) < 3:
                raise InvalidInputError(f"cfg: {source} line {lineno}: malformed section header {raw.strip()!r}")
            if current is not None:
                sections.append(Section(*current))
            kind = line[1:-1].strip().lower()
            current = (_ALIASES.get(kind, kind), {}, lineno)
            continue
        if current is None:
            raise InvalidInputError(f"cfg: {source} line {lineno}: option {raw.strip()!r} before the first [section]")
        if "=" not in line:
            raise InvalidInputError(f"cfg: {source} line {lineno}: expected key=value, got {raw.strip()!r}")
        key, value = line.split("=", 1)
        current[1][key.strip().replace(" ", "")] = value.strip().replace(" ", "")
    if current is not None:
        sections.append(Section(*current))
    if not sections:
        raise InvalidInputError(f"cfg: {source} has no sections")
    if sections[0].type != "net":
        raise InvalidInputError(f"cfg: {source}: the first section must be [net], got [{sections[0].type}] "
                                f"on line {sections[0].line}")
    return sections


class _Options:
    """Typed access to one section's options, with errors naming the layer and the key."""

    def __init__(self, section: Section, where: str) -> None:
        self._s, self._where, self._used = section, where, set()

    def _raw(self, key: str) -> str | None:
        self._used.add(key)
        return self._s.options.get(key)

    def int(self, key: str, default: int | None = None) -> int:
        raw = self._raw(key)
        if raw is None:
            if default is None:
                raise InvalidInputError(f"cfg: {self._where}: missing option {key!r}")
            return default
        try:
            # Darknet reads integers with atoi, which also accepts "1.0"-style values by truncation.
            return int(float(raw)) if re.fullmatch(r"[+-]?\d+(\.0*)?", raw) else int(raw)
        except ValueError:
            raise InvalidInputError(f"cfg: {self._where}: option {key}={raw!r} is not an integer") from None

    def float(self, key: str, default: float) -> float:
        raw = self._raw(key)
        if raw is None:
            return default
        try:
            return float(raw)
        except ValueError:
            raise InvalidInputError(f"cfg: {self._where}: option {key}={raw!r} is not a number") from None

    def str(self, key: str, default: str) -> str:
        raw = self._raw(key)
        return default if raw is None else raw

    def ints(self, key: str, default: list[int] | None = None) -> list[int]:
        raw = self._raw(key)
        if raw is None or raw == "":
            if default is None:
                raise InvalidInputError(f"cfg: {self._where}: missing option {key!r}")
            return list(default)
        try:
            return [int(v) for v in raw.split(",") if v != ""]
        except ValueError:
            raise InvalidInputError(f"cfg: {self._where}: option {key}={raw!r} is not a list of integers") from None

    def floats(self, key: str) -> list[float]:
        raw = self._raw(key)
        if raw is None or raw == "":
            raise InvalidInputError(f"cfg: {self._where}: missing option {key!r}")
        try:
            return [float(v) for v in raw.split(",") if v != ""]
        except ValueError:
            raise InvalidInputError(f"cfg: {self._where}: option {key}={raw!r} is not a list of numbers") from None


# ------------------------------------------------------------------------------------------- the network


@dataclass(frozen=True)
class Layer:
    """One layer of a parsed network: its type, its index in Darknet's numbering (``[net]`` excluded, first
    layer 0), its inputs (layer indices; -1 is the network input), its output shape ``(c, h, w)`` and the
    parameters the converter needs."""

    index: int
    type: str
    inputs: tuple[int, ...]
    out_shape: tuple[int, int, int]
    params: dict[str, Any] = field(default_factory=dict)
    line: int = 0

    @property
    def n_weights(self) -> int:
        """float32 values this layer reads from the weights file."""
        if self.type != "convolutional":
            return 0
        p = self.params
        n, c, k, g = p["filters"], p["in_channels"], p["size"], p["groups"]
        return n * (4 if p["batch_normalize"] else 1) + n * (c // g) * k * k


@dataclass(frozen=True)
class Network:
    """A parsed cfg: the ``[net]`` input size and channels, and the layers in order."""

    width: int
    height: int
    channels: int
    layers: tuple[Layer, ...]

    @property
    def heads(self) -> tuple[Layer, ...]:
        return tuple(lay for lay in self.layers if lay.type == "yolo")

    @property
    def num_classes(self) -> int:
        classes = {h.params["classes"] for h in self.heads}
        return classes.pop() if len(classes) == 1 else -1

    @property
    def n_weights(self) -> int:
        """float32 parameters the weights file must hold after its header."""
        return sum(lay.n_weights for lay in self.layers)

    @property
    def n_rows(self) -> int:
        """Rows of the decoded output: Σ over heads of grid cells × anchors."""
        return sum(h.out_shape[1] * h.out_shape[2] * len(h.params["mask"]) for h in self.heads)


def _conv_out(size: int, k: int, stride: int, pad: int) -> int:
    return (size + 2 * pad - k) // stride + 1


def parse_network(cfg: StrPath | str, *, text: bool = False) -> Network:
    """Parses a cfg into a :class:`Network`, checking every layer and computing every shape.

    Raises :class:`~fastobstacle.InvalidInputError` naming the layer index and type for an unsupported section
    or option, and for inputs that do not fit (a route of different sizes, a shortcut of different shapes).
    """
    sections = parse_cfg(cfg, text=text)
    net = _Options(sections[0], "[net]")
    width, height, channels = net.int("width", 0), net.int("height", 0), net.int("channels", 0)
    for key, value in (("width", width), ("height", height), ("channels", channels)):
        if value < 1:
            raise InvalidInputError(f"cfg: [net] needs {key} ≥ 1, got {value}")
    layers: list[Layer] = []
    shapes: list[tuple[int, int, int]] = []

    def resolve(i: int, ref: int, where: str) -> int:
        j = i + ref if ref < 0 else ref
        if not 0 <= j < i:
            raise InvalidInputError(f"cfg: {where}: refers to layer {ref} (= {j}), which is not an earlier layer")
        if layers[j].type == "yolo":
            raise InvalidInputError(f"cfg: {where}: takes the output of layer {j} [yolo], which is a detection "
                                    "head, not a feature map")
        return j

    for i, sec in enumerate(sections[1:]):
        where = f"layer {i} [{sec.type}] (line {sec.line})"
        opt = _Options(sec, where)
        prev = shapes[i - 1] if i else (channels, height, width)
        prev_in = i - 1
        if sec.type not in SUPPORTED_LAYERS:
            raise InvalidInputError(f"cfg: {where} is not supported; supported layers: "
                                    f"{', '.join(SUPPORTED_LAYERS)}")
        if i and sec.type not in ("route",) and layers[i - 1].type == "yolo":
            raise InvalidInputError(f"cfg: {where}: takes the output of layer {i - 1} [yolo], which is a "
                                    "detection head, not a feature map")
        c, h, w = prev
        if sec.type == "convolutional":
            filters, size = opt.int("filters", 1), opt.int("size", 1)
            stride = opt.int("stride", 1)
            sx, sy = opt.int("stride_x", stride), opt.int("stride_y", stride)
            # pad=1 means "same" padding of size/2 (Darknet ignores `padding` then); else `padding` pixels.
            pad = size // 2 if opt.int("pad", 0) else opt.int("padding", 0)
            groups = opt.int("groups", 1)
            act = opt.str("activation", "logistic").lower()
            bn = bool(opt.int("batch_normalize", 0))
            if opt.int("dilation", 1) != 1 or opt.int("binary", 0) or opt.int("xnor", 0) or opt.int("deform", 0):
                raise InvalidInputError(f"cfg: {where}: dilation, binary, xnor and deform convolutions are not supported")
            if act not in ACTIVATIONS:
                raise InvalidInputError(f"cfg: {where}: activation {act!r} is not supported; "
                                        f"supported: {', '.join(ACTIVATIONS)}")
            if filters < 1 or size < 1 or sx < 1 or sy < 1 or groups < 1 or pad < 0:
                raise InvalidInputError(f"cfg: {where}: filters, size, stride, groups must be ≥ 1 and padding ≥ 0")
            if c % groups or filters % groups:
                raise InvalidInputError(f"cfg: {where}: groups={groups} must divide the {c} input channels and "
                                        f"the {filters} filters")
            oh, ow = _conv_out(h, size, sy, pad), _conv_out(w, size, sx, pad)
            params = dict(filters=filters, size=size, stride=(sy, sx), pad=pad, groups=groups, activation=act,
                          batch_normalize=bn, in_channels=c)
            shape, inputs = (filters, oh, ow), (prev_in,)
        elif sec.type == "maxpool":
            stride = opt.int("stride", 1)
            size = opt.int("size", stride)  # Darknet's default size is the stride
            sx, sy = opt.int("stride_x", stride), opt.int("stride_y", stride)
            # Darknet pads `padding` (default size - 1) in total: padding // 2 before, the rest after, with
            # padded cells ignored (they never win the max). Size 2, stride 1 thus pads one cell right/bottom.
            padding = opt.int("padding", size - 1)
            if opt.int("maxpool_depth", 0) or opt.int("antialiasing", 0):
                raise InvalidInputError(f"cfg: {where}: maxpool_depth and antialiasing are not supported")
            if size < 1 or sx < 1 or sy < 1 or padding < 0:
                raise InvalidInputError(f"cfg: {where}: size and stride must be ≥ 1 and padding ≥ 0")
            if padding - padding // 2 >= size:
                raise InvalidInputError(f"cfg: {where}: padding {padding} is too large for size {size}")
            oh, ow = (h + padding - size) // sy + 1, (w + padding - size) // sx + 1
            params = dict(size=size, stride=(sy, sx), pads=(padding // 2, padding - padding // 2))
            shape, inputs = (c, oh, ow), (prev_in,)
        elif sec.type == "route":
            refs = opt.ints("layers")
            if not refs:
                raise InvalidInputError(f"cfg: {where}: option 'layers' is empty")
            groups, group_id = opt.int("groups", 1), opt.int("group_id", 0)
            if groups < 1 or not 0 <= group_id < groups:
                raise InvalidInputError(f"cfg: {where}: needs groups ≥ 1 and 0 ≤ group_id < groups, got "
                                        f"groups={groups}, group_id={group_id}")
            inputs = tuple(resolve(i, r, where) for r in refs)
            hw = {shapes[j][1:] for j in inputs}
            if len(hw) != 1:
                raise InvalidInputError(f"cfg: {where}: routed layers {list(inputs)} have different sizes "
                                        f"{[shapes[j][1:] for j in inputs]}")
            for j in inputs:
                if shapes[j][0] % groups:
                    raise InvalidInputError(f"cfg: {where}: layer {j} has {shapes[j][0]} channels, not divisible "
                                            f"by groups={groups}")
            oc = sum(shapes[j][0] // groups for j in inputs)
            params = dict(groups=groups, group_id=group_id)
            shape = (oc, *hw.pop())
        elif sec.type == "shortcut":
            refs = opt.ints("from")
            act = opt.str("activation", "linear").lower()
            if len(refs) != 1:
                raise InvalidInputError(f"cfg: {where}: only a shortcut from one layer is supported, got from={refs}")
            if opt.str("weights_type", "none") != "none":
                raise InvalidInputError(f"cfg: {where}: weighted shortcuts (weights_type) are not supported")
            if act not in ACTIVATIONS:
                raise InvalidInputError(f"cfg: {where}: activation {act!r} is not supported; "
                                        f"supported: {', '.join(ACTIVATIONS)}")
            j = resolve(i, refs[0], where)
            if shapes[j] != prev:
                # Darknet then adds with strides and truncation; no YOLOv3 uses that, so refuse rather than guess.
                raise InvalidInputError(f"cfg: {where}: adds layer {j} of shape {shapes[j]} to layer {i - 1} of "
                                        f"shape {prev}; only equal shapes (c, h, w) are supported")
            params = dict(activation=act)
            shape, inputs = prev, (prev_in, j)
        elif sec.type == "upsample":
            stride = opt.int("stride", 2)
            scale = opt.float("scale", 1.0)
            if stride < 1:
                raise InvalidInputError(f"cfg: {where}: stride must be ≥ 1 (negative strides, Darknet's "
                                        f"downsampling, are not supported), got {stride}")
            params = dict(stride=stride, scale=scale)
            shape, inputs = (c, h * stride, w * stride), (prev_in,)
        else:  # yolo
            classes, num = opt.int("classes", 20), opt.int("num", 1)
            mask = opt.ints("mask", list(range(num)))
            anchors = opt.floats("anchors") if "anchors" in sec.options else [0.5] * (2 * num)
            scale_xy = opt.float("scale_x_y", 1.0)
            if opt.int("new_coords", 0):
                raise InvalidInputError(f"cfg: {where}: new_coords=1 (Scaled-YOLOv4 decoding) is not supported")
            if len(anchors) != 2 * num:
                raise InvalidInputError(f"cfg: {where}: num={num} needs {2 * num} anchor values, got {len(anchors)}")
            if not mask or any(not 0 <= m < num for m in mask):
                raise InvalidInputError(f"cfg: {where}: mask {mask} must index the {num} anchors")
            if classes < 1:
                raise InvalidInputError(f"cfg: {where}: classes must be ≥ 1, got {classes}")
            if c != len(mask) * (5 + classes):
                raise InvalidInputError(f"cfg: {where}: expects {len(mask)} × (5 + {classes}) = "
                                        f"{len(mask) * (5 + classes)} input channels, the previous layer gives {c}")
            params = dict(classes=classes, mask=tuple(mask),
                          anchors=tuple((anchors[2 * m], anchors[2 * m + 1]) for m in mask), scale_x_y=scale_xy)
            shape, inputs = prev, (prev_in,)
        if min(shape) < 1:
            raise InvalidInputError(f"cfg: {where}: output shape {shape} is empty (input {prev})")
        layers.append(Layer(index=i, type=sec.type, inputs=inputs, out_shape=shape, params=params, line=sec.line))
        shapes.append(shape)
    network = Network(width=width, height=height, channels=channels, layers=tuple(layers))
    if not network.heads:
        raise InvalidInputError("cfg: has no [yolo] layer, so there is nothing to detect with")
    if network.num_classes < 0:
        raise InvalidInputError(f"cfg: the [yolo] layers disagree on classes: "
                                f"{[h.params['classes'] for h in network.heads]}")
    return network


# ------------------------------------------------------------------------------------------------ weights


@dataclass(frozen=True)
class ConvWeights:
    """One convolutional layer's parameters as read from the weights file (float32)."""

    biases: np.ndarray
    weights: np.ndarray  # (filters, in_channels / groups, size, size)
    scales: np.ndarray | None = None
    rolling_mean: np.ndarray | None = None
    rolling_variance: np.ndarray | None = None


@dataclass(frozen=True)
class DarknetWeights:
    """A weights file: its header and the parameters of each convolutional layer, by layer index."""

    version: tuple[int, int, int]
    seen: int
    layers: dict[int, ConvWeights]


def header_size(major: int, minor: int) -> int:
    """Bytes of the header: three int32, then ``seen`` as uint64 from format 0.2 on, int32 before."""
    return 12 + (8 if (major * 10 + minor) >= 2 and major < 1000 and minor < 1000 else 4)


def read_weights(weights: StrPath, network: Network) -> DarknetWeights:
    """Reads a Darknet weights file for ``network``.

    Raises :class:`~fastobstacle.InvalidInputError` when the file does not hold exactly the parameters the cfg
    needs, saying how many float32 values were expected and how many were found.
    """
    path = Path(weights)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise OSError(f"weights: cannot read {path}: {exc.strerror or exc}") from None
    if len(data) < 12:
        raise InvalidInputError(f"weights: {path} is {len(data)} bytes, too short for a Darknet header (≥ 16 bytes)")
    major, minor, revision = (int(v) for v in np.frombuffer(data, "<i4", 3))
    hsize = header_size(major, minor)
    if len(data) < hsize:
        raise InvalidInputError(f"weights: {path} is {len(data)} bytes, too short for its {hsize}-byte header")
    seen = int(np.frombuffer(data, "<u8" if hsize == 20 else "<i4", 1, 12)[0])
    body = len(data) - hsize
    expected = network.n_weights
    if body % 4 or body // 4 != expected:
        found = f"{body // 4} float32 values" + (f" and {body % 4} stray bytes" if body % 4 else "")
        raise InvalidInputError(
            f"weights: {path} does not fit the cfg: expected {expected} float32 parameters after the {hsize}-byte "
            f"header (version {major}.{minor}.{revision}), found {found} ({len(data)} bytes in all)")
    floats = np.frombuffer(data, "<f4", expected, hsize)
    out: dict[int, ConvWeights] = {}
    pos = 0

    def take(n: int) -> np.ndarray:
        nonlocal pos
        chunk = floats[pos:pos + n]
        pos += n
        return chunk

    for lay in network.layers:
        if lay.type != "convolutional":
            continue
        p = lay.params
        n = p["filters"]
        biases = take(n)
        scales = mean = var = None
        if p["batch_normalize"]:
            scales, mean, var = take(n), take(n), take(n)
        kernel = take(n * (p["in_channels"] // p["groups"]) * p["size"] ** 2)
        out[lay.index] = ConvWeights(
            biases=biases, weights=kernel.reshape(n, p["in_channels"] // p["groups"], p["size"], p["size"]),
            scales=scales, rolling_mean=mean, rolling_variance=var)
    log.debug("read %d parameters of %d conv layers from %s (version %d.%d.%d, seen %d)",
              expected, len(out), path, major, minor, revision, seen)
    return DarknetWeights(version=(major, minor, revision), seen=seen, layers=out)


def write_weights(path: StrPath, params: list[np.ndarray], *, version: tuple[int, int, int] = (0, 2, 0),
                  seen: int = 0) -> None:
    """Writes a Darknet weights file: the header for ``version``, then ``params`` as float32 in order (each
    conv layer's biases, [scales, rolling mean, rolling variance,] weights). For tests and tooling."""
    major, minor, revision = version
    head = np.array([major, minor, revision], "<i4").tobytes()
    head += np.array([seen], "<u8" if header_size(major, minor) == 20 else "<i4").tobytes()
    body = b"".join(np.ascontiguousarray(p, "<f4").tobytes() for p in params)
    Path(path).write_bytes(head + body)


#: Darknet normalises with ``(x − mean) / (sqrt(var) + 1e-6)`` (the epsilon outside the square root).
DARKNET_BN_EPS = 1e-6


def fuse_batchnorm(w: ConvWeights) -> tuple[np.ndarray, np.ndarray]:
    """The kernel and bias of a conv layer with its batch norm folded in, computed in float64 and returned as
    float32: ``scale · (conv(x) − mean) / (sqrt(var) + 1e-6) + bias``, Darknet's formula."""
    if w.scales is None:
        return w.weights.astype(np.float32), w.biases.astype(np.float32)
    factor = w.scales.astype(np.float64) / (np.sqrt(w.rolling_variance.astype(np.float64)) + DARKNET_BN_EPS)
    kernel = w.weights.astype(np.float64) * factor[:, None, None, None]
    bias = w.biases.astype(np.float64) - w.rolling_mean.astype(np.float64) * factor
    return kernel.astype(np.float32), bias.astype(np.float32)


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


def build_onnx(network: Network, weights: DarknetWeights, *, fuse_bn: bool = True,
               class_names: list[str] | None = None, doc: str = "") -> Any:
    """The ONNX ``ModelProto`` of ``network`` with ``weights`` (see :func:`to_onnx`)."""
    try:
        import onnx
    except ImportError:  # pragma: no cover - depends on the environment
        raise ImportError("fastobstacle.darknet needs the 'onnx' package to build graphs: "
                          "pip install 'fastobstacle[convert]'") from None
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
    meta = {META_FORMAT: "darknet", META_BOXES: "cxcywh_input_pixels"}
    if class_names is not None:
        meta[META_NAMES] = json.dumps(list(class_names))
    g.h.set_model_props(model, meta)
    onnx.checker.check_model(model)
    return model


def read_names(path: StrPath) -> list[str]:
    """Class names, one a line (Darknet's ``.names``), blank lines skipped."""
    return [s.strip() for s in Path(path).read_text(encoding="utf-8").splitlines() if s.strip()]


def to_onnx(cfg: StrPath, weights: StrPath, out: StrPath, *, names: StrPath | list[str] | None = None,
            fuse_bn: bool = True) -> Network:
    """Converts a Darknet ``cfg`` + ``weights`` into an ONNX model at ``out``; returns the parsed network.

    The model's input ``images`` is ``[batch, channels, height, width]`` float32 (the cfg's ``[net]`` size;
    the values are whatever the network was trained on — Darknet's RGB / 255); its output ``output`` is
    ``[batch, N, 5 + nc]`` as the module docstring describes. Batch norm is folded into the convolutions
    (``fuse_bn=True``, computed in float64) or kept as ``BatchNormalization`` nodes with Darknet's epsilon.
    ``names`` (a ``.names`` file or a list) is stored in the model's metadata, where
    :meth:`fastobstacle.Detector.from_onnx` finds it.
    """
    network = parse_network(cfg)
    params = read_weights(weights, network)
    class_names = read_names(names) if isinstance(names, (str, PathLike)) else names
    if class_names is not None and len(class_names) != network.num_classes:
        raise InvalidInputError(f"names: the cfg has {network.num_classes} classes, got {len(class_names)} names")
    model = build_onnx(network, params, fuse_bn=fuse_bn, class_names=class_names,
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


__all__ = [
    "ACTIVATIONS", "SUPPORTED_LAYERS", "ConvWeights", "DarknetWeights", "Layer", "Network", "Section",
    "build_onnx", "fuse_batchnorm", "parse_cfg", "parse_network", "read_names", "read_weights", "to_onnx",
    "to_opencv_layout", "write_weights",
]

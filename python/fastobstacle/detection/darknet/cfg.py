"""Darknet ``.cfg`` files: the parser and the network's shapes."""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path
from typing import Any, Union
from fastobstacle._core import InvalidInputError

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
        self._s, self._where = section, where
        self._used: set[str] = set()

    def _raw(self, key: str) -> str | None:
        self._used.add(key)
        return self._s.options.get(key)

    def get_int(self, key: str, default: int | None = None) -> int:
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

    def get_float(self, key: str, default: float) -> float:
        raw = self._raw(key)
        if raw is None:
            return default
        try:
            return float(raw)
        except ValueError:
            raise InvalidInputError(f"cfg: {self._where}: option {key}={raw!r} is not a number") from None

    def get_str(self, key: str, default: str) -> str:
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
    width, height, channels = net.get_int("width", 0), net.get_int("height", 0), net.get_int("channels", 0)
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
        inputs: tuple[int, ...]  # the layers this one reads: one, or a route's or a shortcut's several
        if sec.type not in SUPPORTED_LAYERS:
            raise InvalidInputError(f"cfg: {where} is not supported; supported layers: "
                                    f"{', '.join(SUPPORTED_LAYERS)}")
        if i and sec.type not in ("route",) and layers[i - 1].type == "yolo":
            raise InvalidInputError(f"cfg: {where}: takes the output of layer {i - 1} [yolo], which is a "
                                    "detection head, not a feature map")
        c, h, w = prev
        if sec.type == "convolutional":
            filters, size = opt.get_int("filters", 1), opt.get_int("size", 1)
            stride = opt.get_int("stride", 1)
            sx, sy = opt.get_int("stride_x", stride), opt.get_int("stride_y", stride)
            # pad=1 means "same" padding of size/2 (Darknet ignores `padding` then); else `padding` pixels.
            pad = size // 2 if opt.get_int("pad", 0) else opt.get_int("padding", 0)
            groups = opt.get_int("groups", 1)
            act = opt.get_str("activation", "logistic").lower()
            bn = bool(opt.get_int("batch_normalize", 0))
            if opt.get_int("dilation", 1) != 1 or opt.get_int("binary", 0) or opt.get_int("xnor", 0) or opt.get_int("deform", 0):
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
            stride = opt.get_int("stride", 1)
            size = opt.get_int("size", stride)  # Darknet's default size is the stride
            sx, sy = opt.get_int("stride_x", stride), opt.get_int("stride_y", stride)
            # Darknet pads `padding` (default size - 1) in total: padding // 2 before, the rest after, with
            # padded cells ignored (they never win the max). Size 2, stride 1 thus pads one cell right/bottom.
            padding = opt.get_int("padding", size - 1)
            if opt.get_int("maxpool_depth", 0) or opt.get_int("antialiasing", 0):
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
            groups, group_id = opt.get_int("groups", 1), opt.get_int("group_id", 0)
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
            act = opt.get_str("activation", "linear").lower()
            if len(refs) != 1:
                raise InvalidInputError(f"cfg: {where}: only a shortcut from one layer is supported, got from={refs}")
            if opt.get_str("weights_type", "none") != "none":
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
            stride = opt.get_int("stride", 2)
            scale = opt.get_float("scale", 1.0)
            if stride < 1:
                raise InvalidInputError(f"cfg: {where}: stride must be ≥ 1 (negative strides, Darknet's "
                                        f"downsampling, are not supported), got {stride}")
            params = dict(stride=stride, scale=scale)
            shape, inputs = (c, h * stride, w * stride), (prev_in,)
        else:  # yolo
            classes, num = opt.get_int("classes", 20), opt.get_int("num", 1)
            mask = opt.ints("mask", list(range(num)))
            anchors = opt.floats("anchors") if "anchors" in sec.options else [0.5] * (2 * num)
            scale_xy = opt.get_float("scale_x_y", 1.0)
            if opt.get_int("new_coords", 0):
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

"""Object detection with an ONNX YOLO model on onnxruntime: RGB (3 channels) or RGB + depth (4 channels).

Three output layouts are understood (SPEC §7):

``"darknet"``
    ``[1, N, 5 + nc]``: ``cx, cy, w, h`` in pixels of the network input, objectness, class probabilities
    (both after the sigmoid); score = objectness × class probability. This is what
    :func:`fastobstacle.darknet.to_onnx` writes and what PyTorch-YOLOv3 exports.
``"ultralytics"``
    ``[1, 4 + nc, N]``: ``cx, cy, w, h`` in input pixels, then class scores (no objectness), as YOLOv8/11
    export to ONNX.
``"end2end"``
    ``[1, N, 6]``: ``x1, y1, x2, y2`` in input pixels, score, class id — NMS already done inside the model.

Preprocessing is OpenCV's bilinear resize of the whole image to the input size (``letterbox=False``, what
Darknet and OpenCV's ``blobFromImage(..., crop=False)`` do) or a letterbox: resize keeping the aspect ratio,
centred on a canvas of grey 114 (``letterbox=True``, what Ultralytics and SPEC §7 use). Then channels in the
model's order (R, G, B[, depth]), ``/ 255`` for uint8 images, NCHW float32.
"""

from __future__ import annotations

import ast
import json
import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from os import PathLike
from typing import Any, Literal, cast

import cv2
import numpy as np

from fastobstacle import _onnx
from fastobstacle._validate import as_int, as_number
from fastobstacle._core import InvalidInputError
from fastobstacle.geometry.boxes import nms

log = logging.getLogger(__name__)

OutputKind = Literal["darknet", "ultralytics", "end2end"]
OUTPUT_KINDS: tuple[str, ...] = ("darknet", "ultralytics", "end2end")
COLOR_ORDERS: tuple[str, ...] = ("rgb", "bgr")
_IMAGE_DTYPES = (np.dtype(np.uint8), np.dtype(np.float32), np.dtype(np.float64))


@dataclass(frozen=True)
class DetectorConfig:
    """How a :class:`Detector` feeds its model and reads the result."""

    #: Input channels of the model: 3 (RGB) or 4 (RGB + depth).
    channels: int
    #: ``(height, width)`` of the model input, in pixels.
    input_size: tuple[int, int]
    #: Layout of the model output (see the module docstring).
    output: OutputKind
    #: Keep detections whose score is at least this.
    conf: float = 0.25
    #: Per-class NMS: drop a box whose IoU with a better box of its class is greater than this.
    iou: float = 0.45
    #: ``True``: letterbox (aspect kept, padding ``pad_value``); ``False``: plain resize to ``input_size``.
    letterbox: bool = True
    #: Letterbox padding, in uint8 units (float images get ``pad_value / 255``); all channels alike.
    pad_value: float = 114.0
    #: Names of the classes, index = class id; ``None``: the model's metadata, else ``"0"``, ``"1"``, ….
    class_names: tuple[str, ...] | None = None
    #: Darknet outputs only: ``True`` makes every class of a row whose score reaches ``conf`` a candidate
    #: (Darknet's own rule); ``False`` keeps only each row's best class (OpenCV's samples' rule).
    multi_label: bool = False
    #: At most this many detections per image, best first (``None``: no limit).
    max_det: int | None = 300
    #: Clip boxes to the image. OpenCV's and Darknet's own outputs are not clipped (a box may start at x < 0).
    clip: bool = True
    #: Order of the colour channels the *model* takes (``"rgb"``: Darknet, Ultralytics); images are converted.
    input_color: str = "rgb"

    def __post_init__(self) -> None:
        if as_int(self.channels, "channels") not in (3, 4):
            raise InvalidInputError(f"channels: expected 3 (RGB) or 4 (RGB + depth), got {self.channels}")
        size = self.input_size
        if isinstance(size, (int, np.integer)) and not isinstance(size, bool):
            size = (int(size), int(size))
        try:
            h, w = (as_int(v, "input_size") for v in size)  # type: ignore[union-attr]
        except (TypeError, ValueError):
            raise TypeError(f"input_size: expected an int or (height, width), got {self.input_size!r}") from None
        if h < 1 or w < 1:
            raise InvalidInputError(f"input_size: must be positive, got {(h, w)}")
        object.__setattr__(self, "input_size", (h, w))
        if self.output not in OUTPUT_KINDS:
            raise InvalidInputError(f"output: expected one of {', '.join(OUTPUT_KINDS)}, got {self.output!r}")
        for name in ("conf", "iou"):
            v = as_number(getattr(self, name), name)
            if not 0.0 <= v <= 1.0:
                raise InvalidInputError(f"{name}: must be in [0, 1], got {v}")
        if not isinstance(self.letterbox, bool):
            raise TypeError(f"letterbox: expected True or False, got {self.letterbox!r}")
        pad = as_number(self.pad_value, "pad_value")
        if not 0.0 <= pad <= 255.0:
            raise InvalidInputError(f"pad_value: must be in [0, 255], got {pad}")
        if self.class_names is not None:
            if isinstance(self.class_names, str) or not all(isinstance(n, str) for n in self.class_names):
                raise TypeError("class_names: expected a sequence of strings")
            object.__setattr__(self, "class_names", tuple(self.class_names))
        if not isinstance(self.clip, bool):
            raise TypeError(f"clip: expected True or False, got {self.clip!r}")
        if self.max_det is not None and as_int(self.max_det, "max_det") < 1:
            raise InvalidInputError(f"max_det: must be ≥ 1 or None, got {self.max_det}")
        if self.input_color not in COLOR_ORDERS:
            raise InvalidInputError(f"input_color: expected 'rgb' or 'bgr', got {self.input_color!r}")


@dataclass(frozen=True)
class Detections:
    """Detections in one image, as parallel arrays (``len(d)`` rows), best score first.

    ``xyxy`` are ``x1, y1, x2, y2`` in pixels of the *original* image (clipped to it unless the detector was
    made with ``clip=False``).
    """

    xyxy: np.ndarray  # (N, 4) float32
    scores: np.ndarray  # (N,) float32
    class_ids: np.ndarray  # (N,) int64
    class_names: np.ndarray  # (N,) str
    #: ``(height, width)`` of the image the boxes refer to.
    image_shape: tuple[int, int]
    #: Milliseconds per stage: preprocess, inference, postprocess, total.
    timings_ms: dict[str, float] = field(default_factory=dict)
    #: Colour order of ``image``: ``"rgb"`` or ``"bgr"``.
    color: str = "bgr"
    #: The image given to :meth:`Detector.detect` (a reference, not a copy), for :meth:`plot`.
    image: np.ndarray | None = field(default=None, repr=False, compare=False)

    def __len__(self) -> int:
        return int(self.scores.shape[0])

    def __getitem__(self, index: Any) -> Detections:
        """The detections selected by an integer, slice, index array or boolean mask."""
        if isinstance(index, (int, np.integer)):
            index = [int(index)]
        return replace(self, xyxy=self.xyxy[index], scores=self.scores[index], class_ids=self.class_ids[index],
                       class_names=self.class_names[index])

    def to_list(self) -> list[dict[str, Any]]:
        """One JSON-ready dict per detection: class, class_id, score, box_xyxy."""
        return [{"class": str(n), "class_id": int(c), "score": float(s), "box_xyxy": [float(v) for v in b]}
                for b, s, c, n in zip(self.xyxy, self.scores, self.class_ids, self.class_names)]

    def plot(self, image: np.ndarray | None = None, *, color: str | None = None, thickness: int = 2) -> np.ndarray:
        """A uint8 3-channel copy of the image with each box and its ``name score`` label drawn.

        ``image`` defaults to the one detected on; its colour order is ``color`` (default: the order given to
        :meth:`Detector.detect`) and the picture comes back in that order. Of a 4-channel image the first three
        channels (the colour) are drawn on.
        """
        from fastobstacle.detection.plot import draw_detections

        img = self.image if image is None else image
        if img is None:
            raise InvalidInputError("image: these detections carry no image; pass the image to plot()")
        return draw_detections(img, self, color=self.color if color is None else color, thickness=thickness)


@dataclass(frozen=True)
class _Placement:
    """Where the resized image lies in the model input: input = original · scale + offset, per axis."""

    scale_x: float
    scale_y: float
    left: int
    top: int


def _parse_names(raw: str) -> tuple[str, ...] | None:
    """Class names from model metadata: a JSON list (ours) or a Python dict literal (Ultralytics)."""
    try:
        value: Any = json.loads(raw)
    except ValueError:
        try:
            value = ast.literal_eval(raw)  # literals only: no code runs
        except (ValueError, SyntaxError):
            return None
    if isinstance(value, dict):
        try:
            return tuple(str(value[k]) for k in sorted(value, key=int))
        except (TypeError, ValueError):
            return None
    if isinstance(value, list) and all(isinstance(v, str) for v in value):
        return tuple(value)
    return None


class Detector:
    """A YOLO model on onnxruntime. Build it with :meth:`from_onnx` (or :meth:`from_darknet`); safe to share
    between threads (onnxruntime sessions are)."""

    def __init__(self, session: Any, config: DetectorConfig, *, contract: _onnx.ModelContract | None = None) -> None:
        if not isinstance(config, DetectorConfig):
            raise TypeError(f"config: expected a DetectorConfig, got {type(config).__name__}")
        self.session = session
        self.config = config
        #: What the model file records about itself (``fastobstacle.*`` metadata), e.g. ``depth_max_m``.
        self.contract = contract if contract is not None else _onnx.ModelContract()
        self._input = session.get_inputs()[0].name
        self._names = config.class_names

    def __repr__(self) -> str:
        return f"Detector({self.config!r})"

    @classmethod
    def from_onnx(cls, path: str | PathLike | bytes, *, channels: int | None = None,
                  input_size: int | tuple[int, int] | None = None, output: OutputKind | None = None,
                  conf: float = 0.25, iou: float = 0.45, letterbox: bool | None = None,
                  class_names: Sequence[str] | None = None, multi_label: bool = False,
                  max_det: int | None = 300, pad_value: float | None = None, clip: bool = True,
                  input_color: str | None = None, providers: Sequence[str] | None = None,
                  threads: int | None = None, spinning: bool = True) -> Detector:
        """Loads an ONNX model (a path, or the serialised model as bytes).

        The model's contract (its ``fastobstacle.*`` metadata, :mod:`fastobstacle._onnx`) fills every input
        argument left at ``None``: ``letterbox``, ``pad_value``, ``input_color``, ``output``, ``input_size``
        (for a model with a free input size), ``class_names`` (``names``). Without a record the defaults are
        letterbox ``True``, pad 114, RGB. An explicit argument wins; one that contradicts the model's record is
        used with a logged warning. ``channels`` and ``input_size`` (an int or ``(height, width)``) default to
        the model's input shape and must agree with it where it is fixed; ``output`` is required when the model
        does not record it. ``providers`` are onnxruntime execution providers (default CPU); ``threads`` sets
        onnxruntime's intra-op threads (default: its own choice); ``spinning`` see
        :func:`fastobstacle._onnx.session`.
        """
        session = _onnx.session(path, threads=threads, providers=providers, spinning=spinning)
        source = "the model bytes" if isinstance(path, (bytes, bytearray)) else str(path)
        c = _onnx.contract_of(session)
        _onnx.check_task(c, "detect", source)
        if c.input_scale is not None and abs(c.input_scale - 1 / 255) > 1e-9:
            raise InvalidInputError(f"model: {source} records input_scale {c.input_scale}; Detector feeds uint8 / 255")
        if (c.mean is not None and any(m != 0 for m in c.mean)) or (c.std is not None and any(v != 1 for v in c.std)):
            raise InvalidInputError(f"model: {source} records mean {c.mean} / std {c.std}; Detector does not "
                                    "normalise beyond / 255")
        inputs = session.get_inputs()
        if len(inputs) != 1:
            raise InvalidInputError(f"path: expected a model with one input, found {len(inputs)}: "
                                    f"{[i.name for i in inputs]}")
        shape = list(inputs[0].shape)
        if len(shape) != 4:
            raise InvalidInputError(f"path: expected an NCHW image input, the model's input "
                                    f"{inputs[0].name!r} has shape {shape}")
        fixed = [d if isinstance(d, int) and d > 0 else None for d in shape]
        if channels is None:
            if fixed[1] is None:
                raise InvalidInputError("channels: the model's channel count is not fixed; pass channels=3 or 4")
            channels = fixed[1]
        elif fixed[1] is not None and fixed[1] != channels:
            raise InvalidInputError(f"channels: the model takes {fixed[1]} input channels, got channels={channels}")
        if input_size is None:
            if fixed[2] is not None and fixed[3] is not None:
                input_size = (fixed[2], fixed[3])
            elif c.input_size is not None:
                input_size = c.input_size
            else:
                raise InvalidInputError(f"input_size: the model's input size is not fixed ({shape}); pass "
                                        "input_size=(height, width)")
        else:
            # DetectorConfig checks input_size and makes an int a square: the cast is what it returns.
            want = DetectorConfig(channels=3, input_size=cast("tuple[int, int]", input_size), output="darknet").input_size
            for axis, have, exp in (("height", fixed[2], want[0]), ("width", fixed[3], want[1])):
                if have is not None and have != exp:
                    raise InvalidInputError(f"input_size: the model's input {axis} is {have}, got {exp} "
                                            f"(input_size is (height, width))")
            if c.input_size is not None:
                _onnx.resolve("input_size", want, c.input_size, None, source=source)
            input_size = want
        output = _onnx.resolve("output", output, c.output, None, source=source)
        if output is None:
            raise InvalidInputError(f"output: the model does not record its output layout; pass one of "
                                    f"{', '.join(OUTPUT_KINDS)}")
        letterbox = _onnx.resolve("letterbox", letterbox, c.letterbox, True, source=source)
        pad_value = _onnx.resolve("pad_value", pad_value, c.pad_value, 114.0, source=source)
        input_color = _onnx.resolve("input_color", input_color, c.input_color, "rgb", source=source)
        meta = _onnx.metadata(session)
        if class_names is None and _onnx.NAMES_KEY in meta:
            class_names = _parse_names(meta[_onnx.NAMES_KEY])
        config = DetectorConfig(channels=channels, input_size=input_size, output=output, conf=conf, iou=iou,
                                letterbox=letterbox, pad_value=pad_value,
                                # checked (strings, not one string) and made a tuple by DetectorConfig
                                class_names=cast("tuple[str, ...] | None", class_names),
                                multi_label=multi_label, max_det=max_det, clip=clip, input_color=input_color)
        return cls(session, config, contract=c)

    @classmethod
    def from_darknet(cls, cfg: str | PathLike, weights: str | PathLike, *,
                     names: str | PathLike | Sequence[str] | None = None, **kwargs: Any) -> Detector:
        """Converts a Darknet model in memory (:func:`fastobstacle.darknet.to_onnx` without the file) and loads
        it; ``kwargs`` go to :meth:`from_onnx` (``letterbox=False`` reproduces Darknet's own resize)."""
        from fastobstacle.detection import darknet

        network = darknet.parse_network(cfg)
        params = darknet.read_weights(weights, network)
        class_names = darknet.read_names(names) if isinstance(names, (str, PathLike)) else names
        model = darknet.build_onnx(network, params, class_names=None if class_names is None else list(class_names))
        return cls.from_onnx(model.SerializeToString(), **kwargs)

    # ------------------------------------------------------------------------------------------ pipeline

    def _check_image(self, image: object, color: object) -> np.ndarray:
        c = self.config.channels
        if not isinstance(color, str) or color.lower() not in COLOR_ORDERS:
            raise InvalidInputError(f"color: expected 'rgb' or 'bgr' (the order of the first three channels), "
                                    f"got {color!r}")
        if not isinstance(image, np.ndarray):
            raise TypeError(f"image: expected a NumPy array (H, W, {c}), got {type(image).__name__}")
        if image.dtype.newbyteorder("=") in _IMAGE_DTYPES and not image.dtype.isnative:
            image = image.astype(image.dtype.newbyteorder("="))
        if image.dtype not in _IMAGE_DTYPES:
            raise TypeError(f"image: dtype {image.dtype} is not supported; expected uint8 (0..255) or "
                            f"float32/float64 (already scaled as the model expects)")
        what = "RGB + depth" if c == 4 else "colour"
        if image.ndim != 3 or image.shape[2] != c:
            got = f"{image.shape[2]} channels" if image.ndim == 3 else f"a {image.ndim}-D array"
            raise InvalidInputError(f"image: the model takes {c} channels ({what}), so expected shape "
                                    f"(H, W, {c}); got {got} (shape {image.shape})")
        if image.shape[0] < 1 or image.shape[1] < 1:
            raise InvalidInputError(f"image: is empty (shape {image.shape})")
        if image.dtype != np.uint8 and not np.isfinite(image).all():
            raise InvalidInputError("image: contains NaN or infinite values")
        return image

    def preprocess(self, image: np.ndarray, *, color: str) -> tuple[np.ndarray, _Placement]:
        """The model input ``[1, C, H, W]`` float32 for ``image`` and where the image lies in it."""
        img = self._check_image(image, color)
        cfg = self.config
        ih, iw = cfg.input_size
        h, w = img.shape[:2]
        if img.dtype == np.float64:
            img = img.astype(np.float32)  # cv2.resize works in float32; the model takes float32 anyway
        img = np.ascontiguousarray(img)  # views (flips, crops) are copied once for OpenCV
        if cfg.letterbox:
            r = min(ih / h, iw / w)
            nw, nh = max(1, min(iw, round(w * r))), max(1, min(ih, round(h * r)))
            left, top = (iw - nw) // 2, (ih - nh) // 2
            pad = cfg.pad_value if img.dtype == np.uint8 else cfg.pad_value / 255.0
            canvas = np.full((ih, iw, img.shape[2]), pad, dtype=img.dtype)
            canvas[top:top + nh, left:left + nw] = (
                img if (nh, nw) == (h, w) else cv2.resize(img, (nw, nh), interpolation=cv2.INTER_LINEAR))
            img, geo = canvas, _Placement(nw / w, nh / h, left, top)
        else:
            if (h, w) != (ih, iw):
                img = cv2.resize(img, (iw, ih), interpolation=cv2.INTER_LINEAR)
            geo = _Placement(iw / w, ih / h, 0, 0)
        order = [2, 1, 0] if color.lower() != cfg.input_color else [0, 1, 2]
        order += list(range(3, img.shape[2]))
        x = img[:, :, order].transpose(2, 0, 1)[None]
        x = x.astype(np.float32) * np.float32(1 / 255) if x.dtype == np.uint8 else x.astype(np.float32)
        return np.ascontiguousarray(x), geo

    def _candidates(self, out: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
        """Boxes (xyxy, input pixels), scores and class ids above ``conf``; and whether NMS is still needed."""
        cfg = self.config
        kind = cfg.output
        shape = out.shape
        if out.ndim == 3 and shape[0] == 1:
            out = out[0]
        if kind == "darknet":
            if out.ndim != 2 or out.shape[1] < 6:
                raise InvalidInputError(f"output: a 'darknet' model must give [1, N, 5 + nc], this one gives {shape}")
            rows = out
            scores = rows[:, 4:5] * rows[:, 5:]
        elif kind == "ultralytics":
            if out.ndim != 2 or out.shape[0] < 5:
                raise InvalidInputError(f"output: an 'ultralytics' model must give [1, 4 + nc, N], this one gives {shape}")
            rows = out.T
            scores = rows[:, 4:]
        else:
            if out.ndim != 2 or out.shape[1] != 6:
                raise InvalidInputError(f"output: an 'end2end' model must give [1, N, 6], this one gives {shape}")
            keep = out[:, 4] >= cfg.conf
            return (out[keep, :4].astype(np.float64), out[keep, 4].astype(np.float32),
                    out[keep, 5].astype(np.int64), False)
        if cfg.class_names is not None and scores.shape[1] != len(cfg.class_names):
            raise InvalidInputError(f"class_names: the model scores {scores.shape[1]} classes, "
                                    f"{len(cfg.class_names)} names were given")
        if not np.isfinite(scores).all():
            # NaN never passes `>= conf`, so such rows vanish; say so rather than return nothing silently.
            log.warning("the model gave %d non-finite scores; those rows are dropped",
                        int((~np.isfinite(scores)).sum()))
        if kind == "darknet" and cfg.multi_label:
            r, cls_ids = np.nonzero(scores >= cfg.conf)
            s = scores[r, cls_ids]
        else:
            cls_ids = scores.argmax(axis=1)
            s = scores[np.arange(len(scores)), cls_ids]
            r = np.flatnonzero(s >= cfg.conf)
            cls_ids, s = cls_ids[r], s[r]
        cxcywh = rows[r, :4].astype(np.float64)
        half = cxcywh[:, 2:] / 2
        xyxy = np.concatenate([cxcywh[:, :2] - half, cxcywh[:, :2] + half], axis=1)
        return xyxy, s.astype(np.float32), cls_ids.astype(np.int64), True

    def postprocess(self, out: np.ndarray, geo: _Placement, image_shape: tuple[int, int]
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Boxes in original-image pixels, scores and class ids after NMS, best first."""
        cfg = self.config
        xyxy, scores, cls_ids, need_nms = self._candidates(out)
        if need_nms and len(scores):
            keep = nms(xyxy, scores, cfg.iou, cls_ids)
        else:
            keep = np.argsort(-scores, kind="stable")
        if cfg.max_det is not None:
            keep = keep[:cfg.max_det]
        xyxy, scores, cls_ids = xyxy[keep], scores[keep], cls_ids[keep]
        h, w = image_shape
        xyxy[:, [0, 2]] = (xyxy[:, [0, 2]] - geo.left) / geo.scale_x
        xyxy[:, [1, 3]] = (xyxy[:, [1, 3]] - geo.top) / geo.scale_y
        if cfg.clip:
            xyxy[:, [0, 2]] = np.clip(xyxy[:, [0, 2]], 0, w)
            xyxy[:, [1, 3]] = np.clip(xyxy[:, [1, 3]], 0, h)
        return xyxy.astype(np.float32), scores, cls_ids

    def class_name(self, class_id: int) -> str:
        names = self._names
        return names[class_id] if names is not None and 0 <= class_id < len(names) else str(class_id)

    def detect(self, image: np.ndarray, *, color: str) -> Detections:
        """Detects objects in one image: ``(H, W, channels)`` uint8 (0..255, divided by 255 here) or
        float32/float64 (already scaled as the model expects, usually 0..1). ``color`` says the order of the
        first three channels, ``"rgb"`` or ``"bgr"`` (OpenCV's ``imread``); a 4th channel is depth, as is."""
        t0 = time.perf_counter()
        x, geo = self.preprocess(image, color=color)
        t1 = time.perf_counter()
        out = self.session.run(None, {self._input: x})[0]
        t2 = time.perf_counter()
        xyxy, scores, cls_ids = self.postprocess(np.asarray(out), geo, image.shape[:2])
        names = np.array([self.class_name(int(c)) for c in cls_ids], dtype=str) if len(cls_ids) else np.array([], str)
        t3 = time.perf_counter()
        timings = {"preprocess": (t1 - t0) * 1e3, "inference": (t2 - t1) * 1e3, "postprocess": (t3 - t2) * 1e3,
                   "total": (t3 - t0) * 1e3}
        return Detections(xyxy=xyxy, scores=scores, class_ids=cls_ids, class_names=names,
                          image_shape=(int(image.shape[0]), int(image.shape[1])), timings_ms=timings,
                          color=color.lower(), image=image)

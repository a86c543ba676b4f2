"""Finding the other drone (SPEC §5, source 001): the thesis's five detector inputs and the whole path from a
LiDAR scan and an RGB frame to drone boxes.

The five inputs, each one call::

    x = fo.drones.make_input("rgb", rgb)                          # (H, W, 3) uint8
    x = fo.drones.make_input("raw", rgb, sparse)                  # (H, W, 4): RGB + the sparse depth itself
    x = fo.drones.make_input("inpaint", rgb, sparse)              # RGB + Telea-inpainted depth (radius 1)
    x = fo.drones.make_input("s2d", rgb, sparse)                  # RGB + Sparse-to-Dense CNN depth
    x = fo.drones.make_input("s2d_filtered", rgb, sparse)         # RGB + S2D kept within 3 px of a sample

and the whole path, with the shipped detectors::

    finder = fo.DroneFinder.default("inpaint")
    dets = finder.detect(rgb, points=scan, T_cam_from_lidar=T, camera=pinhole)   # or sparse=...
    dets.timings_ms  # projection, densify, preprocess, inference, postprocess, total

Colour is **RGB order** throughout (the simulator writes RGB PNGs; OpenCV's ``imread`` gives BGR — convert).
The depth channel is :func:`fastobstacle.rgbd`'s linear uint8 code over [0, :data:`MAX_DEPTH`] m, 0 = no depth.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from fastobstacle import _onnx
from fastobstacle._validate import as_int, as_number
from fastobstacle._core import InvalidInputError
from fastobstacle.images import as_rgb_u8
from fastobstacle.depth.densify import densify, rgbd
from fastobstacle.detection.detector import Detections, Detector
from fastobstacle.geometry.projection import ROUNDINGS, Rounding

log = logging.getLogger(__name__)

#: The thesis's five detector inputs, in the order of its Tables 3.1 / 3.2.
INPUTS: tuple[str, ...] = ("rgb", "inpaint", "s2d", "s2d_filtered", "raw")
#: How the tables name them.
LABELS = {"rgb": "RGB", "inpaint": "Inpaint", "s2d": "S2D", "s2d_filtered": "S2D filtered", "raw": "Raw"}
#: :func:`fastobstacle.densify` arguments per depth input (thesis: Telea radius 1, filter radius 3).
DENSIFY: dict[str, dict[str, Any]] = {
    "raw": {"method": "none"},
    "inpaint": {"method": "telea", "radius": 1},
    "s2d": {"method": "s2d"},
    "s2d_filtered": {"method": "s2d_filtered", "filter_radius": 3},
}
#: Far end of the depth channel's scale, metres: the simulated rooms are indoor (targets at 1.5–12 m). The
#: shipped RGB-D detector records it (``fastobstacle.depth_max_m``), and it is :func:`fastobstacle.rgbd`'s default.
MAX_DEPTH = 20.0
#: The shipped detectors, by channel count: names in the packaged-model registry (:func:`fastobstacle._onnx.packaged`).
MODELS = {3: "drone-rgb", 4: "drone-rgbd"}


def _kind(value: object) -> str:
    if value not in INPUTS:
        raise InvalidInputError(f"input: expected one of {', '.join(map(repr, INPUTS))}, got {value!r}")
    return str(value)


def channels_of(kind: str) -> int:
    """3 for ``"rgb"``, 4 for the depth inputs."""
    return 3 if _kind(kind) == "rgb" else 4


def densify_input(kind: str, rgb: np.ndarray, sparse: np.ndarray, *, s2d_model: Any = None,
                  telea_mode: str = "opencv") -> np.ndarray:
    """The float32 (H, W) depth of one of the four depth inputs (``kind`` ≠ ``"rgb"``)."""
    k = _kind(kind)
    if k == "rgb":
        raise InvalidInputError("input: 'rgb' has no depth channel")
    args = dict(DENSIFY[k])
    if k == "inpaint":
        args["mode"] = telea_mode
    if k.startswith("s2d"):
        args.update(rgb=rgb, model=s2d_model)
    return densify(sparse, **args)


def make_input(kind: str, rgb: np.ndarray, sparse: np.ndarray | None = None, *, max_depth: float = MAX_DEPTH,
               s2d_model: Any = None, telea_mode: str = "opencv") -> np.ndarray:
    """One of the thesis's five detector inputs from an RGB frame and its sparse depth (metres, 0 = none).

    ``"rgb"`` returns ``rgb`` itself ((H, W, 3) uint8); the others ``fastobstacle.rgbd(rgb, depth)`` with the
    depth from :func:`densify_input` — (H, W, 4) uint8.
    """
    k = _kind(kind)
    img = as_rgb_u8(rgb, "rgb")
    if k == "rgb":
        return img
    if sparse is None:
        raise InvalidInputError(f"sparse: input {k!r} needs the sparse depth (H, W) in metres")
    depth = densify_input(k, img, sparse, s2d_model=s2d_model, telea_mode=telea_mode)
    return rgbd(img, depth, max_depth=max_depth)


@dataclass(frozen=True)
class DroneConfig:
    """How a :class:`DroneFinder` builds its input and thresholds its detections."""

    #: One of :data:`INPUTS`.
    input: str = "inpaint"
    #: Score threshold (the thesis's evaluation used 0.2).
    conf: float = 0.2
    #: NMS IoU.
    iou: float = 0.45
    #: Depth channel scale, metres (must match what the detector was trained with). ``None``: the detector's
    #: recorded ``fastobstacle.depth_max_m``, else :data:`MAX_DEPTH`.
    max_depth: float | None = None
    #: ``fastobstacle.inpaint_telea`` mode for ``"inpaint"``: ``"opencv"`` (bit-exact) or ``"fast"``.
    telea_mode: str = "opencv"
    #: onnxruntime intra-op threads of the detector (and of the default S2D model, loaded with 2).
    threads: int | None = 2
    #: How LiDAR points given as ``points=`` become pixels (:func:`fastobstacle.project_points`):
    #: ``"floor"`` is the simulator's convention (its sample sets and the shipped detectors' training),
    #: ``"nearest"`` the usual one for KITTI-style or real LiDAR.
    rounding: Rounding = "floor"

    def __post_init__(self) -> None:
        _kind(self.input)
        for name in ("conf", "iou"):
            v = as_number(getattr(self, name), name)
            if not 0.0 <= v <= 1.0:
                raise InvalidInputError(f"{name}: must be in [0, 1], got {v}")
        if self.max_depth is not None:
            md = as_number(self.max_depth, "max_depth")
            if not (np.isfinite(md) and md > 0):
                raise InvalidInputError(f"max_depth: must be finite and > 0, got {md}")
        if self.rounding not in ROUNDINGS:
            raise InvalidInputError(f"rounding: expected one of {', '.join(map(repr, ROUNDINGS))}, "
                                    f"got {self.rounding!r}")
        if self.telea_mode not in ("opencv", "fast"):
            raise InvalidInputError(f"telea_mode: expected 'opencv' or 'fast', got {self.telea_mode!r}")
        if self.threads is not None and as_int(self.threads, "threads") < 1:
            raise InvalidInputError(f"threads: must be ≥ 1 or None, got {self.threads}")


class DroneFinder:
    """LiDAR scan (or sparse depth) + RGB frame → drone boxes, through one of the thesis's five inputs."""

    def __init__(self, detector: Detector, config: DroneConfig, *, s2d_model: Any = None) -> None:
        if not isinstance(detector, Detector):
            raise TypeError(f"detector: expected a fastobstacle.Detector, got {type(detector).__name__}")
        if not isinstance(config, DroneConfig):
            raise TypeError(f"config: expected a DroneConfig, got {type(config).__name__}")
        want = channels_of(config.input)
        if detector.config.channels != want:
            raise InvalidInputError(f"detector: input {config.input!r} needs a {want}-channel model, the detector "
                                    f"takes {detector.config.channels}")
        self.detector = detector
        self.config = config
        self.s2d_model = s2d_model
        recorded = detector.contract.depth_max_m if want == 4 else None
        #: The depth channel's far end in use, metres: ``config.max_depth``, else the model's record, else 20 m.
        self.max_depth = float(_onnx.resolve("max_depth", config.max_depth, recorded, MAX_DEPTH,
                                             source="the detector's model", key=_onnx.KEYS["depth_max_m"][0]))
        if want == 4 and detector.contract.depth_min_m not in (None, 0.0):
            raise InvalidInputError(f"detector: its model records depth_min_m {detector.contract.depth_min_m}; "
                                    "the drone inputs code depth from 0 m")

    def __repr__(self) -> str:
        return f"DroneFinder({self.config!r})"

    @classmethod
    def default(cls, input: str = "inpaint", **kwargs: Any) -> DroneFinder:
        """The shipped RGB or RGB + depth detector for ``input``; ``kwargs`` are :class:`DroneConfig` fields."""
        config = DroneConfig(input=input, **kwargs)
        det = Detector.from_onnx(_onnx.packaged(MODELS[channels_of(config.input)]), conf=config.conf,
                                 iou=config.iou, threads=config.threads)
        return cls(det, config)

    def with_input(self, input: str) -> DroneFinder:
        """The same detector thresholds with another input of the same channel count."""
        return DroneFinder(self.detector, replace(self.config, input=input), s2d_model=self.s2d_model)

    def sparse_from_points(self, points: np.ndarray, T_cam_from_lidar: np.ndarray, camera: Any) -> np.ndarray:
        """The LiDAR scan projected to a sparse depth image (``fastobstacle.project_points`` with the pixel
        rule ``config.rounding``, by default the simulator's ``"floor"``)."""
        from fastobstacle.geometry.projection import project_points

        return project_points(points, T_cam_from_lidar, camera, rounding=self.config.rounding)

    def detect(self, rgb: np.ndarray, *, sparse: np.ndarray | None = None, points: np.ndarray | None = None,
               T_cam_from_lidar: np.ndarray | None = None, camera: Any = None) -> Detections:
        """Drones in one frame. ``rgb``: (H, W, 3) uint8, RGB order. Depth inputs need either ``sparse``
        ((H, W) metres, 0 = none) or ``points`` + ``T_cam_from_lidar`` + ``camera`` (a
        :class:`fastobstacle.Pinhole` of the image's size). ``timings_ms`` gains ``projection`` and
        ``densify``, and ``total`` covers the whole path."""
        cfg = self.config
        t0 = time.perf_counter()
        if cfg.input != "rgb" and sparse is None:
            if points is None or T_cam_from_lidar is None or camera is None:
                raise InvalidInputError(f"sparse: input {cfg.input!r} needs sparse=, or points=, "
                                        "T_cam_from_lidar= and camera=")
            sparse = self.sparse_from_points(points, T_cam_from_lidar, camera)
        t1 = time.perf_counter()
        x = make_input(cfg.input, rgb, sparse, max_depth=self.max_depth, s2d_model=self.s2d_model,
                       telea_mode=cfg.telea_mode)
        t2 = time.perf_counter()
        dets = self.detector.detect(x, color="rgb")
        timings = {"projection": (t1 - t0) * 1e3, "densify": (t2 - t1) * 1e3, **dets.timings_ms}
        timings["total"] = (time.perf_counter() - t0) * 1e3
        return replace(dets, timings_ms=timings)


def build_finders(inputs: Sequence[str], *, models: Mapping[str, str | Path] | None = None, conf: float = 0.2,
                  threads: int | None = 2) -> dict[str, DroneFinder]:
    """One :class:`DroneFinder` per input name, sharing one :class:`Detector` per channel count.

    ``models``: ``{"rgb": path, "rgbd": path}`` overrides of the shipped 3- and 4-channel detectors (either
    key may be left out). ``conf`` is the detectors' score threshold (for AP, build them low, e.g. 0.001)."""
    paths = {3: _onnx.packaged(MODELS[3]), 4: _onnx.packaged(MODELS[4])}
    for key, value in (models or {}).items():
        if key not in ("rgb", "rgbd"):
            raise InvalidInputError(f"models: keys are 'rgb' and 'rgbd', got {key!r}")
        paths[3 if key == "rgb" else 4] = Path(value)
    kinds = [_kind(k) for k in inputs]
    config = {k: DroneConfig(input=k, conf=conf, threads=threads) for k in kinds}   # validates conf, threads
    detectors = {c: Detector.from_onnx(paths[c], channels=c, conf=conf, threads=threads)
                 for c in {channels_of(k) for k in kinds}}
    return {k: DroneFinder(detectors[channels_of(k)], config[k]) for k in kinds}

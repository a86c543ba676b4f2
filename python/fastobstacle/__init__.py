"""fastobstacle: see what a small drone could hit, in real time, on a companion computer.

The hot kernels live in Rust (``fastobstacle._core``); this package is the thin, typed Python API over them.

Quick tour::

    import fastobstacle as fo
    det = fo.ObstacleDetector(fo.ObstacleConfig.reference())
    result = det.detect(depth)          # depth: (240, 320) float map, larger = farther
    result.obstacle, result.roi_fraction, result.timings_ms
    image = result.plot(depth)          # BGR picture: depth in JET | obstacle map with the ROI

    labels = fo.dbscan_grid(grid, eps=5, min_samples=10, coord_scale=(2, 2))  # == sklearn's DBSCAN

    fo.darknet.to_onnx("yolov3-tiny.cfg", "yolov3-tiny.weights", "yolov3-tiny.onnx", names="coco.names")
    yolo = fo.Detector.from_onnx("yolov3-tiny.onnx", letterbox=False)
    dets = yolo.detect(cv2.imread("kite.jpg"), color="bgr")   # boxes in image pixels, scores, names
"""

from __future__ import annotations

import logging

from . import _core
from ._core import FastObstacleError, InternalError, InvalidInputError
from .dbscan import dbscan_grid
from .detector import Detections, Detector, DetectorConfig
from .obstacle import ClusterStats, ObstacleConfig, ObstacleDetector, ObstacleResult
from .depth_model import DepthModel, DepthResult
from .roi import Roi, roi_fraction

__version__: str = _core.__version__

# A library never configures logging for its user; it only makes sure there is somewhere to send records.
logging.getLogger(__name__).addHandler(logging.NullHandler())

__all__ = [
    "ClusterStats",
    "DepthModel",
    "DepthResult",
    "Detections",
    "Detector",
    "DetectorConfig",
    "FastObstacleError",
    "InternalError",
    "InvalidInputError",
    "ObstacleConfig",
    "ObstacleDetector",
    "ObstacleResult",
    "Roi",
    "__version__",
    "dbscan_grid",
    "roi_fraction",
]


def __getattr__(name: str):
    # `fastobstacle.darknet` and `fastobstacle.detection_metrics` load on first use: the converter is only
    # needed by those who convert, and neither should slow down `import fastobstacle`.
    if name in ("darknet", "detection_metrics"):
        import importlib

        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

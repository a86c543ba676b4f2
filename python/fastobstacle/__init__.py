"""fastobstacle: see what a small drone could hit, in real time, on a companion computer.

The hot kernels live in Rust (``fastobstacle._core``); this package is the thin, typed Python API over them.

Quick tour::

    import fastobstacle as fo
    det = fo.ObstacleDetector(fo.ObstacleConfig.reference())
    result = det.detect(depth)          # depth: (240, 320) float map, larger = farther
    result.obstacle, result.roi_fraction, result.timings_ms
    image = result.plot(depth)          # BGR picture: depth in JET | obstacle map with the ROI

    cue = fo.MotionParallax()           # what the drone's own forward motion shows near in its path
    cue.update(rgb, speed_mps=0.6).obstacle   # per video frame, with the forward speed (Tello state vgx)

    labels = fo.dbscan_grid(grid, eps=5, min_samples=10, coord_scale=(2, 2))  # == sklearn's DBSCAN

    fo.darknet.to_onnx("yolov3-tiny.cfg", "yolov3-tiny.weights", "yolov3-tiny.onnx", names="coco.names")
    yolo = fo.Detector.from_onnx("yolov3-tiny.onnx", letterbox=False)
    dets = yolo.detect(cv2.imread("kite.jpg"), color="bgr")   # boxes in image pixels, scores, names

    cam = fo.Pinhole.from_fov(90, 640, 480)
    sparse = fo.project_points(points, T_cam_from_points, cam)     # LiDAR → sparse depth, z-buffered
    dense = fo.densify(sparse, "telea", radius=1)                   # or "nearest", "telea_filtered", "none"
    x = fo.rgbd(rgb, dense, max_depth=80.0)                         # (H, W, 4) uint8 for a 4-channel detector
    dense = fo.inpaint_telea(sparse, sparse == 0, 1)          # == cv2.inpaint(..., INPAINT_TELEA)
    dense = fo.densify(sparse, "s2d", rgb=rgb)                # the shipped Sparse-to-Dense CNN
    x = fo.drones.make_input("inpaint", rgb, sparse)          # one of the thesis's five detector inputs
    drone = fo.DroneFinder.default("inpaint").detect(rgb, points=scan, T_cam_from_lidar=T, camera=cam)
"""

from __future__ import annotations

import logging

from . import _core, formats
from ._core import FastObstacleError, InternalError, InvalidInputError
from .camera import Pinhole, compose, homogeneous, invert, kitti_P_offset
from .dbscan import dbscan_grid
from .densify import densify, keep_near_samples, near_samples_mask, nearest_fill, rgbd
from .depth_model import DepthModel, DepthResult
from .detector import Detections, Detector, DetectorConfig
from . import drones
from .drones import DroneConfig, DroneFinder
from .inpaint import inpaint_telea
from .obstacle import ClusterStats, ObstacleConfig, ObstacleDetector, ObstacleResult
from .parallax import MotionParallax, ParallaxConfig, ParallaxResult, parallax_points
from .projection import Projection, project_points, project_points_numpy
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
    "DroneConfig",
    "DroneFinder",
    "FastObstacleError",
    "InternalError",
    "InvalidInputError",
    "MotionParallax",
    "ObstacleConfig",
    "ObstacleDetector",
    "ObstacleResult",
    "ParallaxConfig",
    "ParallaxResult",
    "Pinhole",
    "Projection",
    "Roi",
    "__version__",
    "compose",
    "dbscan_grid",
    "densify",
    "drones",
    "formats",
    "homogeneous",
    "invert",
    "keep_near_samples",
    "kitti_P_offset",
    "near_samples_mask",
    "nearest_fill",
    "parallax_points",
    "project_points",
    "project_points_numpy",
    "rgbd",
    "inpaint_telea",
    "roi_fraction",
]


def __getattr__(name: str):
    # `fastobstacle.darknet` and `fastobstacle.detection_metrics` load on first use: the converter is only
    # needed by those who convert, and neither should slow down `import fastobstacle`.
    if name in ("darknet", "detection_metrics", "s2d"):
        import importlib

        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

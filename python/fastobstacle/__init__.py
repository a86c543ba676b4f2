"""fastobstacle: see what a small drone could hit, in real time, on a companion computer.

The hot kernels live in Rust (``fastobstacle._core``); this package is the thin, typed Python API over them.

Quick tour::

    import fastobstacle as fo
    det = fo.ObstacleDetector(fo.ObstacleConfig.reference())
    result = det.detect(depth)          # depth: (240, 320) float map, larger = farther
    result.obstacle, result.roi_fraction, result.timings_ms
    image = result.plot(depth)          # BGR picture: depth in JET | obstacle map with the ROI

    labels = fo.dbscan_grid(grid, eps=5, min_samples=10, coord_scale=(2, 2))  # == sklearn's DBSCAN

    cam = fo.Pinhole.from_fov(90, 640, 480)
    sparse = fo.project_points(points, T_cam_from_points, cam)     # LiDAR → sparse depth, z-buffered
    dense = fo.densify(sparse, "telea", radius=1)                   # or "nearest", "telea_filtered", "none"
    x = fo.rgbd(rgb, dense, max_depth=80.0)                         # (H, W, 4) uint8 for a 4-channel detector
"""

from __future__ import annotations

import logging

from . import _core
from ._core import FastObstacleError, InternalError, InvalidInputError
from . import formats
from .camera import Pinhole, compose, homogeneous, invert, kitti_P_offset
from .dbscan import dbscan_grid
from .densify import densify, keep_near_samples, near_samples_mask, nearest_fill, rgbd
from .obstacle import ClusterStats, ObstacleConfig, ObstacleDetector, ObstacleResult
from .projection import Projection, project_points, project_points_numpy
from .roi import Roi, roi_fraction

__version__: str = _core.__version__

# A library never configures logging for its user; it only makes sure there is somewhere to send records.
logging.getLogger(__name__).addHandler(logging.NullHandler())

__all__ = [
    "ClusterStats",
    "FastObstacleError",
    "InternalError",
    "InvalidInputError",
    "ObstacleConfig",
    "ObstacleDetector",
    "ObstacleResult",
    "Pinhole",
    "Projection",
    "Roi",
    "__version__",
    "compose",
    "dbscan_grid",
    "densify",
    "formats",
    "homogeneous",
    "invert",
    "keep_near_samples",
    "kitti_P_offset",
    "near_samples_mask",
    "nearest_fill",
    "project_points",
    "project_points_numpy",
    "rgbd",
    "roi_fraction",
]

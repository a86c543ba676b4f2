"""fastobstacle: see what a small drone could hit, in real time, on a companion computer.

The hot kernels live in Rust (``fastobstacle._core``); this package is the thin, typed Python API over them.

Quick tour::

    import fastobstacle as fo
    det = fo.ObstacleDetector(fo.ObstacleConfig.reference())
    result = det.detect(depth)          # depth: (240, 320) float map, larger = farther
    result.obstacle, result.roi_fraction, result.timings_ms
    image = result.plot(depth)          # BGR picture: depth in JET | obstacle map with the ROI

    labels = fo.dbscan_grid(grid, eps=5, min_samples=10, coord_scale=(2, 2))  # == sklearn's DBSCAN
    dense = fo.inpaint_telea(sparse, sparse == 0, 1)          # == cv2.inpaint(..., INPAINT_TELEA)
"""

from __future__ import annotations

import logging

from . import _core
from ._core import FastObstacleError, InternalError, InvalidInputError
from .dbscan import dbscan_grid
from .inpaint import inpaint_telea
from .obstacle import ClusterStats, ObstacleConfig, ObstacleDetector, ObstacleResult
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
    "Roi",
    "__version__",
    "dbscan_grid",
    "inpaint_telea",
    "roi_fraction",
]

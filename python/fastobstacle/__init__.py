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
    yolo = fo.Detector.from_onnx("yolov3-tiny.onnx")   # input size, letterbox, colours from the file
    dets = yolo.detect(cv2.imread("kite.jpg"), color="bgr")   # boxes in image pixels, scores, names

    cam = fo.Pinhole.from_fov(90, 640, 480)
    sparse = fo.project_points(points, T_cam_from_points, cam)     # LiDAR → sparse depth, z-buffered
    dense = fo.densify(sparse, "telea", radius=1)                   # or "nearest", "telea_filtered", "none"
    x = fo.rgbd(rgb, dense)                                         # (H, W, 4) uint8, depth coded over 0–20 m
    dense = fo.inpaint_telea(sparse, sparse == 0, 1)          # == cv2.inpaint(..., INPAINT_TELEA)
    dense = fo.densify(sparse, "s2d", rgb=rgb)                # the shipped Sparse-to-Dense CNN
    x = fo.drones.make_input("inpaint", rgb, sparse)          # one of the thesis's five detector inputs
    drone = fo.DroneFinder.default("inpaint").detect(rgb, points=scan, T_cam_from_lidar=T, camera=cam)

The package is a house of subpackages, each named for what you look for::

    fastobstacle.geometry     cameras, transforms, LiDAR → image projection, boxes
    fastobstacle.obstacles    Algorithm 1 and its presets, the monocular detector, the motion cue, fusion
    fastobstacle.depth        the depth network, densification (Telea, nearest, S2D), depth metrics
    fastobstacle.detection    the YOLO detector, the drone finder's five inputs, detection metrics, Darknet
    fastobstacle.io           depth files, KITTI / AirSim, Middlebury, the drone data set, shipped samples
    fastobstacle.runtime      the real-time loop, the Tello link, FakeTello, closed loop, soak  [tello]
    fastobstacle.eval         benchmark runners           fastobstacle.viz    pictures
    fastobstacle.sim          the MuJoCo world  [sim]     fastobstacle.train  training  [train]
    fastobstacle.cli          the ``fastobstacle`` command

Every name below is also importable from here; each loads its module on first use, so ``import fastobstacle``
imports neither OpenCV nor onnxruntime.
"""

from __future__ import annotations

import logging

from fastobstacle import _core
from fastobstacle._lazy import attach

__version__: str = _core.__version__

# A library never configures logging for its user; it only makes sure there is somewhere to send records.
logging.getLogger(__name__).addHandler(logging.NullHandler())

_EXPORTS = {
    # errors
    "FastObstacleError": "fastobstacle.errors",
    "InternalError": "fastobstacle.errors",
    "InvalidInputError": "fastobstacle.errors",
    "ModelNotFoundError": "fastobstacle.errors",
    "ModelDownloadError": "fastobstacle.errors",
    "ChecksumError": "fastobstacle.errors",
    "TelloLinkError": "fastobstacle.errors",
    # geometry
    "Pinhole": "fastobstacle.geometry.camera",
    "compose": "fastobstacle.geometry.transforms",
    "homogeneous": "fastobstacle.geometry.transforms",
    "invert": "fastobstacle.geometry.transforms",
    "invert_rigid": "fastobstacle.geometry.transforms",
    "transform_points": "fastobstacle.geometry.transforms",
    "kitti_P_offset": "fastobstacle.geometry.camera",
    "Projection": "fastobstacle.geometry.projection",
    "project_points": "fastobstacle.geometry.projection",
    "project_points_full": "fastobstacle.geometry.projection",
    "project_points_numpy": "fastobstacle.geometry.projection",
    # obstacles
    "ObstacleConfig": "fastobstacle.obstacles.config",
    "Decision": "fastobstacle.obstacles.decision",
    "Perception": "fastobstacle.obstacles.decision",
    "Stamped": "fastobstacle.obstacles.decision",
    "ClusterStats": "fastobstacle.obstacles.algorithm1",
    "ObstacleDetector": "fastobstacle.obstacles.algorithm1",
    "ObstacleResult": "fastobstacle.obstacles.algorithm1",
    "dbscan_grid": "fastobstacle.obstacles.dbscan",
    "Roi": "fastobstacle.obstacles.roi",
    "roi_fraction": "fastobstacle.obstacles.roi",
    "MotionParallax": "fastobstacle.obstacles.parallax",
    "ParallaxConfig": "fastobstacle.obstacles.parallax",
    "ParallaxResult": "fastobstacle.obstacles.parallax",
    "parallax_points": "fastobstacle.obstacles.parallax",
    # depth
    "DepthModel": "fastobstacle.depth.model",
    "DepthResult": "fastobstacle.depth.model",
    "densify": "fastobstacle.depth.densify",
    "keep_near_samples": "fastobstacle.depth.densify",
    "near_samples_mask": "fastobstacle.depth.densify",
    "nearest_fill": "fastobstacle.depth.densify",
    "rgbd": "fastobstacle.depth.densify",
    "inpaint_telea": "fastobstacle.depth.inpaint",
    # detection
    "Detections": "fastobstacle.detection.detector",
    "Detector": "fastobstacle.detection.detector",
    "DetectorConfig": "fastobstacle.detection.detector",
    "DroneConfig": "fastobstacle.detection.drones",
    "DroneFinder": "fastobstacle.detection.drones",
    # where work runs
    "Runner": "fastobstacle.parallel",
    "run_items": "fastobstacle.parallel",
    # subpackages and modules
    "errors": "fastobstacle.errors",
    "parallel": "fastobstacle.parallel",
    "geometry": "fastobstacle.geometry",
    "obstacles": "fastobstacle.obstacles",
    "depth": "fastobstacle.depth",
    "detection": "fastobstacle.detection",
    "io": "fastobstacle.io",
    "runtime": "fastobstacle.runtime",
    "eval": "fastobstacle.eval",
    "viz": "fastobstacle.viz",
    "sim": "fastobstacle.sim",
    "train": "fastobstacle.train",
    "cli": "fastobstacle.cli",
    "darknet": "fastobstacle.detection.darknet",
    "drones": "fastobstacle.detection.drones",
    "formats": "fastobstacle.io.formats",
}

__getattr__, __dir__, _names = attach(__name__, _EXPORTS)
__all__ = [*_names, "__version__"]

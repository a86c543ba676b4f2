"""Pictures: depth in JET, the paper's panels, detections, the LiDAR view, recall against distance.

The panels of one result live beside it in its domain (``obstacles.plot``, ``detection.plot``) and are
re-exported here; what spans domains (the LiDAR view, the recall plot) lives here. Nothing below ``viz``
imports it.
"""

from fastobstacle._lazy import attach

_EXPORTS = {
    "lidar_view": ".lidar_view",
    "overlay_samples": ".lidar_view",
    "recall": ".recall",
    "recall_plot": ".recall",
    "panels": ".panels",
    "WHITE": "fastobstacle._drawing",
    "RED": "fastobstacle._drawing",
    "GREEN": "fastobstacle._drawing",
    "CAPTION_HEIGHT": "fastobstacle._drawing",
    "caption": "fastobstacle._drawing",
    "depth_to_jet": "fastobstacle._drawing",
    "obstacle_panel": "fastobstacle.obstacles.plot",
    "monocular_panel": "fastobstacle.obstacles.plot",
    "parallax_overlay": "fastobstacle.obstacles.plot",
    "class_colour": "fastobstacle.detection.plot",
    "draw_detections": "fastobstacle.detection.plot",
}

__getattr__, __dir__, __all__ = attach(__name__, _EXPORTS)

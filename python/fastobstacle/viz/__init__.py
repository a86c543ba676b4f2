"""Pictures: depth in JET, the paper's panels, detections, the LiDAR view.
"""

from fastobstacle._lazy import attach

_EXPORTS = {
    "lidar_view": ".lidar_view",
    "WHITE": ".lidar_view",
    "depth_jet": ".lidar_view",
    "overlay_samples": ".lidar_view",
    "panels": ".panels",
    "RED": ".panels",
    "GREEN": ".panels",
    "CAPTION_HEIGHT": ".panels",
    "depth_to_jet": ".panels",
    "obstacle_panel": ".panels",
    "monocular_panel": ".panels",
    "class_colour": ".panels",
    "draw_detections": ".panels",
}

__getattr__, __dir__, __all__ = attach(__name__, _EXPORTS)

"""Pictures: depth in JET, the paper's panels, detections, the LiDAR view.
"""

from fastobstacle._lazy import attach

_EXPORTS = {
    "lidar_view": ".lidar_view",
    "WHITE": ".lidar_view",
    "overlay_samples": ".lidar_view",
    "panels": ".panels",
    "CAPTION_HEIGHT": ".panels",
    "GREEN": ".panels",
    "RED": ".panels",
    "caption": ".panels",
    "class_colour": ".panels",
    "depth_to_jet": ".panels",
    "draw_detections": ".panels",
    "monocular_panel": ".panels",
    "obstacle_panel": ".panels",
    "parallax_overlay": ".panels",
    "recall": ".recall",
    "recall_plot": ".recall",
}

__getattr__, __dir__, __all__ = attach(__name__, _EXPORTS)

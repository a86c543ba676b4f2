"""Finding drones: the YOLO detector on ONNX, the thesis's five RGB / RGB-D inputs (:mod:`.drones`), detection
metrics and the Darknet → ONNX converter (:mod:`.darknet`).
"""

from fastobstacle._lazy import attach

_EXPORTS = {
    "batch": ".batch",
    "detect_drone_frames": ".batch",
    "darknet": ".darknet",
    "detector": ".detector",
    "DetectorConfig": ".detector",
    "Detections": ".detector",
    "Detector": ".detector",
    "drones": ".drones",
    "LABELS": ".drones",
    "MAX_DEPTH": ".drones",
    "MODELS": ".drones",
    "channels_of": ".drones",
    "densify_input": ".drones",
    "make_input": ".drones",
    "DroneConfig": ".drones",
    "DroneFinder": ".drones",
    "build_finders": ".drones",
    "metrics": ".metrics",
    "DetectionMetrics": ".metrics",
    "ImageMatches": ".metrics",
    "average_precision": ".metrics",
    "evaluate": ".metrics",
    "match_image": ".metrics",
    "precision_recall_curve": ".metrics",
    "plot": ".plot",
    "class_colour": ".plot",
    "draw_detections": ".plot",
}

__getattr__, __dir__, __all__ = attach(__name__, _EXPORTS)

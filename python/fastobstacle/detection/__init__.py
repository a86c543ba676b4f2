"""Finding drones: the YOLO detector on ONNX, the thesis's five RGB / RGB-D inputs (:mod:`.drones`), detection
metrics and the Darknet → ONNX converter (:mod:`.darknet`).
"""

from fastobstacle._lazy import attach

_EXPORTS = {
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
    "batch": ".batch",
    "detect_drone_frames": ".batch",
    "metrics": ".metrics",
    "DetectionMetrics": ".metrics",
    "ImageMatches": ".metrics",
    "average_precision": ".metrics",
    "evaluate": ".metrics",
    "match_image": ".metrics",
    "precision_recall_curve": ".metrics",
}

__getattr__, __dir__, __all__ = attach(__name__, _EXPORTS)

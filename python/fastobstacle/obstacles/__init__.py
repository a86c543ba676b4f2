"""Is something in my path? Algorithm 1 (normalise, downscale, DBSCAN, nearest clusters, ROI) with its
presets, the monocular detector (RGB → depth → Algorithm 1), the motion-parallax cue and their fusion, and the
paper's 0.5 s temporal rule (:mod:`.debounce`).
"""

from fastobstacle._lazy import attach

_EXPORTS = {
    "algorithm1": ".algorithm1",
    "ClusterStats": ".algorithm1",
    "ObstacleResult": ".algorithm1",
    "ObstacleDetector": ".algorithm1",
    "config": ".config",
    "REFERENCE_ROI": ".config",
    "ObstacleConfig": ".config",
    "PRESETS": ".config",
    "PERCEPTIONS": ".config",
    "CENTER_ROI": ".config",
    "CENTER_ROI_THRESHOLD": ".config",
    "PATH_ROI_THRESHOLD": ".config",
    "obstacle_config": ".config",
    "batch": ".batch",
    "detect_depth_frames": ".batch",
    "dbscan": ".dbscan",
    "decision": ".decision",
    "Decision": ".decision",
    "Perception": ".decision",
    "Perceive": ".decision",
    "debounce": ".debounce",
    "DebounceConfig": ".debounce",
    "Debouncer": ".debounce",
    "debounce_events": ".debounce",
    "dbscan_grid": ".dbscan",
    "fusion": ".fusion",
    "monocular_perception": ".fusion",
    "FusedDetail": ".fusion",
    "forward_speed": ".fusion",
    "MonocularDetector": ".fusion",
    "StateLink": ".fusion",
    "fused_perception": ".fusion",
    "link_perception": ".fusion",
    "monocular": ".monocular",
    "REFERENCE_DEPTH_SIZE": ".monocular",
    "MonocularResult": ".monocular",
    "MonocularObstacleDetector": ".monocular",
    "parallax": ".parallax",
    "ParallaxConfig": ".parallax",
    "ParallaxResult": ".parallax",
    "parallax_points": ".parallax",
    "MotionParallax": ".parallax",
    "roi": ".roi",
    "Roi": ".roi",
    "roi_fraction": ".roi",
}

__getattr__, __dir__, __all__ = attach(__name__, _EXPORTS)

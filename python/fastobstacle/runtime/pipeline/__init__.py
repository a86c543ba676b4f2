"""The real-time loop: capture → perception → control, each in its own thread, the newest frame always wins.
"""

from fastobstacle._lazy import attach

_EXPORTS = {
    "DebounceConfig": "fastobstacle.obstacles.debounce",
    "Debouncer": "fastobstacle.obstacles.debounce",
    "loop": ".loop",
    "Controller": ".loop",
    "FrameRecord": ".loop",
    "DEFAULT_HISTORY": ".loop",
    "PipelineStats": ".loop",
    "Pipeline": ".loop",
    "Perceive": "fastobstacle.obstacles.decision",
    "mailbox": ".mailbox",
    "Stamped": ".mailbox",
    "Perception": "fastobstacle.obstacles.decision",
    "LatestFrame": ".mailbox",
    "safety": ".safety",
    "ACTIONS": ".safety",
    "SafetyConfig": ".safety",
    "RC": ".safety",
    "SafetyPolicy": ".safety",
    "sources": ".sources",
    "paced": ".sources",
    "video_file_source": ".sources",
    "camera_source": ".sources",
    "image_folder_source": ".sources",
    "array_source": ".sources",
    "TelloSource": ".sources",
}

__getattr__, __dir__, __all__ = attach(__name__, _EXPORTS)

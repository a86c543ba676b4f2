"""The real-time loop: capture → perception → control, each in its own thread, the newest frame always wins.
"""

from fastobstacle._lazy import attach

_EXPORTS = {
    "loop": ".loop",
    "AgeController": ".loop",
    "AliveController": ".loop",
    "FrameRecord": ".loop",
    "DEFAULT_HISTORY": ".loop",
    "PipelineStats": ".loop",
    "PipelineHealth": ".loop",
    "ThreadHealth": ".loop",
    "THREADS": ".loop",
    "LANDING_STATES": ".safety",
    "Pipeline": ".loop",
    "mailbox": ".mailbox",
    "LatestFrame": ".mailbox",
    "safety": ".safety",
    "ACTIONS": ".safety",
    "SafetyConfig": ".safety",
    "RC": ".safety",
    "SafetyPolicy": ".safety",
    "sources": ".sources",
    "T": ".sources",
    "paced": ".sources",
    "FrameLink": ".sources",
    "video_file_source": ".sources",
    "camera_source": ".sources",
    "image_folder_source": ".sources",
    "array_source": ".sources",
    "TelloSource": ".sources",
}

__getattr__, __dir__, __all__ = attach(__name__, _EXPORTS)

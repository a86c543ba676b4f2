"""Pictures of results, gathered for the user: depth in the JET colour map beside the obstacle map (BGR,
OpenCV's order), and detection boxes drawn on an image in whichever colour order it comes in.

Each picture lives beside its result, in its own domain (:mod:`fastobstacle.obstacles.plot`,
:mod:`fastobstacle.detection.plot`), on the shared primitives of :mod:`fastobstacle._drawing`; this module only
re-exports them, so the domains never import :mod:`fastobstacle.viz`.
"""

from __future__ import annotations

from fastobstacle._drawing import CAPTION_HEIGHT, GREEN, RED, caption, depth_to_jet
from fastobstacle.detection.plot import class_colour, draw_detections
from fastobstacle.obstacles.plot import monocular_panel, obstacle_panel, parallax_overlay

__all__ = ["CAPTION_HEIGHT", "GREEN", "RED", "caption", "class_colour", "depth_to_jet", "draw_detections",
           "monocular_panel", "obstacle_panel", "parallax_overlay"]

"""Pictures of the obstacle results (BGR, OpenCV's order): Algorithm 1's panel, the monocular detector's
display, the motion cue's points. Built on :mod:`fastobstacle._drawing`; :mod:`fastobstacle.viz` re-exports
them."""

from __future__ import annotations

from typing import TYPE_CHECKING

import cv2
import numpy as np

from fastobstacle._drawing import CAPTION_HEIGHT, GREEN, RED, SEPARATOR, WHITE, caption, caption_strip, depth_to_jet, rectangle_on_grid

if TYPE_CHECKING:
    from fastobstacle.obstacles.algorithm1 import ObstacleResult
    from fastobstacle.obstacles.monocular import MonocularResult
    from fastobstacle.obstacles.parallax import ParallaxResult

__all__ = ["CAPTION_HEIGHT", "obstacle_panel", "monocular_panel", "parallax_overlay"]


def _separator(height: int) -> np.ndarray:
    return np.full((height, 4, 3), SEPARATOR, np.uint8)


def obstacle_panel(result: ObstacleResult, depth: np.ndarray | None = None, *, height: int = 240) -> np.ndarray:
    """``depth (JET) | obstacle map`` at ``height`` pixels, ROI in red (obstacle) or green, and a caption
    strip of :data:`CAPTION_HEIGHT` pixels below."""
    src = depth if depth is not None else result.grid
    src_h, src_w = np.asarray(src).shape[:2]
    width = max(1, round(height * src_w / src_h))
    left = cv2.resize(depth_to_jet(src), (width, height), interpolation=cv2.INTER_NEAREST)

    # Obstacle map: grid grey levels dimmed, foreground white; shown at the depth map's aspect.
    grid = (result.grid.astype(np.float32) * 0.35).astype(np.uint8)
    grid[result.foreground] = 255
    right = cv2.resize(cv2.cvtColor(grid, cv2.COLOR_GRAY2BGR), (width, height), interpolation=cv2.INTER_NEAREST)
    colour = RED if result.obstacle else GREEN
    for img in (left, right):
        rectangle_on_grid(img, result.roi, result.grid.shape, colour)
    panels = np.hstack([left, _separator(height), right])
    text = (f"{'OBSTACLE' if result.obstacle else 'clear'}   ROI covered {result.roi_fraction:.2f} "
            f"(threshold {result.roi_threshold:.2f})   {result.n_clusters} clusters")
    return np.vstack([panels, caption_strip(panels.shape[1], text, colour=colour)])


def monocular_panel(result: MonocularResult, image: np.ndarray, *, color: str = "rgb",
                    height: int = 240) -> np.ndarray:
    """The paper's display: the frame | depth in JET | obstacle map, ROI red on obstacle, green otherwise.

    Reads ``result.algorithm1`` (the :class:`ObstacleResult`) and ``result.depth_map`` (the ``DepthResult``)."""
    img = np.asarray(image)
    if img.dtype != np.uint8:
        img = (np.clip(img, 0, 1) * 255).astype(np.uint8)
    bgr = img[..., ::-1] if color == "rgb" else img
    h, w = img.shape[:2]
    width = max(1, round(height * w / h))
    frame = cv2.resize(np.ascontiguousarray(bgr), (width, height), interpolation=cv2.INTER_AREA)
    a1 = result.algorithm1
    rectangle_on_grid(frame, a1.roi, a1.grid.shape, RED if a1.obstacle else GREEN)
    right = obstacle_panel(a1, result.depth_map.depth, height=height)
    bar = np.zeros((right.shape[0] - height, width + 4, 3), np.uint8)
    left = np.vstack([np.hstack([frame, _separator(height)]), bar])
    return np.hstack([left, right])


def parallax_overlay(result: ParallaxResult, image: np.ndarray, *, max_depth: float = 5.0) -> np.ndarray:
    """BGR copy of ``image`` (RGB or grey) with the measured points in JET on ``0 .. max_depth`` metres
    (blue = near, red = far), ringed white where they are in the path, and the verdict along the bottom."""
    out = np.ascontiguousarray(image[..., ::-1]) if image.ndim == 3 else cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    if len(result.points):
        # A point at depth 0 would be "no depth" to the fixed-range JET; the cue never measures one (Z > 0).
        colours = depth_to_jet(result.points[:, 2].reshape(-1, 1), range=(0.0, max_depth)).reshape(-1, 3)
        for (u, v), c, hit in zip(result.pixels, colours, result.in_path):
            cv2.circle(out, (int(round(u)), int(round(v))), 2, tuple(int(x) for x in c), -1, cv2.LINE_AA)
            if hit:
                cv2.circle(out, (int(round(u)), int(round(v))), 4, WHITE, 1, cv2.LINE_AA)
    text = (f"parallax {'OBSTACLE' if result.obstacle else 'clear'}  {result.count} in path  "
            f"d={result.baseline_m:.2f} m" + (" (held)" if result.held else ""))
    return caption(out, text, (6, out.shape[0] - 8), scale=0.4)

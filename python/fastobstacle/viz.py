"""Pictures of results, in OpenCV's BGR order: depth in the JET colour map beside the obstacle map."""

from __future__ import annotations

from typing import TYPE_CHECKING

import cv2
import numpy as np

if TYPE_CHECKING:
    from .obstacle import ObstacleResult

RED = (0, 0, 255)
GREEN = (0, 200, 0)
#: Height in pixels of the caption strip under the panels.
CAPTION_HEIGHT = 22


def depth_to_jet(depth: np.ndarray) -> np.ndarray:
    """A BGR JET rendering of a depth map (blue = near, red = far). Floats are min–max scaled per image;
    non-finite values are drawn black."""
    d = np.asarray(depth)
    if d.dtype == np.uint8:
        u8 = d
        bad = np.zeros(d.shape, bool)
    else:
        d = d.astype(np.float64)
        bad = ~np.isfinite(d)
        finite = d[~bad]
        lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
        scale = 255.0 / (hi - lo) if hi > lo else 0.0
        u8 = np.clip((np.where(bad, lo, d) - lo) * scale, 0, 255).astype(np.uint8)
    out = cv2.applyColorMap(u8, cv2.COLORMAP_JET)
    out[bad] = 0
    return out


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
    gr, gc = result.grid.shape
    r0, r1, c0, c1 = result.roi
    sy, sx = height / gr, width / gc
    colour = RED if result.obstacle else GREEN
    for img in (left, right):
        cv2.rectangle(img, (round(c0 * sx), round(r0 * sy)), (round(c1 * sx) - 1, round(r1 * sy) - 1), colour, 2)
    panels = np.hstack([left, np.full((height, 4, 3), 40, np.uint8), right])
    # Caption on its own strip below the panels, where the obstacle map cannot hide it.
    bar = np.zeros((CAPTION_HEIGHT, panels.shape[1], 3), np.uint8)
    caption = (f"{'OBSTACLE' if result.obstacle else 'clear'}   ROI covered {result.roi_fraction:.2f} "
               f"(threshold {result.roi_threshold:.2f})   {result.n_clusters} clusters")
    cv2.putText(bar, caption, (6, CAPTION_HEIGHT - 7), cv2.FONT_HERSHEY_SIMPLEX, 0.45, colour, 1, cv2.LINE_AA)
    return np.vstack([panels, bar])


def monocular_panel(result, image: np.ndarray, *, color: str = "rgb", height: int = 240) -> np.ndarray:
    """The paper's display: the frame | depth in JET | obstacle map, ROI red on obstacle, green otherwise."""
    img = np.asarray(image)
    if img.dtype != np.uint8:
        img = (np.clip(img, 0, 1) * 255).astype(np.uint8)
    bgr = img[..., ::-1] if color == "rgb" else img
    h, w = img.shape[:2]
    width = max(1, round(height * w / h))
    frame = cv2.resize(np.ascontiguousarray(bgr), (width, height), interpolation=cv2.INTER_AREA)
    o = result.obstacle
    r0, r1, c0, c1 = o.roi
    gr, gc = o.grid.shape
    colour = RED if o.obstacle else GREEN
    cv2.rectangle(frame, (round(c0 * width / gc), round(r0 * height / gr)),
                  (round(c1 * width / gc) - 1, round(r1 * height / gr) - 1), colour, 2)
    right = obstacle_panel(o, result.depth.depth, height=height)
    bar = np.zeros((right.shape[0] - height, width + 4, 3), np.uint8)
    left = np.vstack([np.hstack([frame, np.full((height, 4, 3), 40, np.uint8)]), bar])
    return np.hstack([left, right])

"""Pictures of results: depth in the JET colour map beside the obstacle map (BGR, OpenCV's order), and
detection boxes drawn on an image in whichever colour order it comes in."""

from __future__ import annotations

from typing import TYPE_CHECKING
import cv2
import numpy as np
from fastobstacle._core import InvalidInputError
if TYPE_CHECKING:
    from fastobstacle.detection.detector import Detections
    from fastobstacle.obstacles.algorithm1 import ObstacleResult


if TYPE_CHECKING:
    from fastobstacle.detection.detector import Detections
    from fastobstacle.obstacles.algorithm1 import ObstacleResult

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


def class_colour(class_id: int) -> tuple[int, int, int]:
    """A stable, well-separated RGB colour per class id (golden-angle hues)."""
    hue = (int(class_id) * 137.508) % 360.0
    hsv = np.array([[[hue / 2, 220, 255]]], np.uint8)  # OpenCV's 8-bit hue is degrees / 2
    r, g, b = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)[0, 0]
    return int(r), int(g), int(b)


def draw_detections(image: np.ndarray, detections: Detections, *, color: str = "bgr",
                    thickness: int = 2) -> np.ndarray:
    """A uint8 3-channel copy of ``image`` (its first three channels, in colour order ``color``) with every
    box and a ``name score`` label drawn; the result keeps the image's colour order."""
    img = np.asarray(image)
    if img.ndim != 3 or img.shape[2] < 3:
        raise InvalidInputError(f"image: expected (H, W, 3) or (H, W, 4), got shape {img.shape}")
    if tuple(img.shape[:2]) != tuple(detections.image_shape):
        raise InvalidInputError(f"image: the detections are for a {detections.image_shape} image, "
                                f"got {img.shape[:2]}")
    rgb = img[:, :, :3]
    if rgb.dtype != np.uint8:
        # Float images are in 0..1 (what the detector takes); show them on 0..255.
        rgb = np.clip(np.nan_to_num(rgb.astype(np.float32)) * 255.0 + 0.5, 0, 255).astype(np.uint8)
    out = np.ascontiguousarray(rgb).copy()
    bgr_order = color.lower() == "bgr"
    scale = max(0.4, min(out.shape[:2]) / 900)
    for (x1, y1, x2, y2), score, cid, name in zip(detections.xyxy, detections.scores, detections.class_ids,
                                                  detections.class_names):
        r, g, b = class_colour(int(cid))
        col = (b, g, r) if bgr_order else (r, g, b)
        p1, p2 = (int(round(x1)), int(round(y1))), (int(round(x2)), int(round(y2)))
        cv2.rectangle(out, p1, p2, col, thickness, cv2.LINE_8)  # axis-aligned: exact colour, no blending
        label = f"{name} {score:.2f}"
        (tw, th), base = cv2.getTextSize(label, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
        # The label sits above the box, or inside it where the box touches the top edge.
        ty = p1[1] - 4 if p1[1] - th - base - 4 >= 0 else p1[1] + th + 4
        cv2.rectangle(out, (p1[0], ty - th - 2), (p1[0] + tw + 4, ty + base - 1), col, cv2.FILLED)
        text_col = (0, 0, 0) if (0.299 * r + 0.587 * g + 0.114 * b) > 140 else (255, 255, 255)
        cv2.putText(out, label, (p1[0] + 2, ty - 1), cv2.FONT_HERSHEY_SIMPLEX, scale, text_col, 1, cv2.LINE_AA)
    return out

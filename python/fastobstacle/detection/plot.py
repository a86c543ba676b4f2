"""Pictures of detections: each box and its ``name score`` label drawn on the image, in whichever colour
order the image comes in. :mod:`fastobstacle.viz` re-exports them."""

from __future__ import annotations

from typing import TYPE_CHECKING

import cv2
import numpy as np

from fastobstacle._core import InvalidInputError

if TYPE_CHECKING:
    from fastobstacle.detection.detector import Detections

__all__ = ["class_colour", "draw_detections"]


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

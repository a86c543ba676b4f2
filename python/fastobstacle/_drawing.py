"""Drawing primitives below every domain: the one JET colouring, the one caption, the shared colours.

Private and domain-agnostic: it knows arrays and OpenCV, no result type. Each domain draws its own results
with it (``obstacles/plot.py``, ``detection/plot.py``, ``DepthResult.plot``); :mod:`fastobstacle.viz` is the
public home that re-exports those pictures and holds what spans domains. All colours are BGR (OpenCV's order).
"""

from __future__ import annotations

import cv2
import numpy as np

from fastobstacle._core import InvalidInputError

RED = (0, 0, 255)
GREEN = (0, 200, 0)
WHITE = (255, 255, 255)
BLACK = (0, 0, 0)
#: The grey of the thin separators between side-by-side panels.
SEPARATOR = (40, 40, 40)
#: Height in pixels of the caption strip under the panels.
CAPTION_HEIGHT = 22
FONT = cv2.FONT_HERSHEY_SIMPLEX


def depth_to_jet(depth: np.ndarray, *, range: tuple[float, float] | None = None) -> np.ndarray:  # noqa: A002
    """A BGR JET rendering of a depth map (blue = near / low, red = far / high).

    - ``range=None``: float depth is min–max scaled over its finite values, per image (a constant image is all
      blue); a uint8 image is taken as already scaled and coloured as it is. Non-finite values are black.
    - ``range=(lo, hi)``: one fixed scale for every image, so pictures compare: ``lo`` → blue, ``hi`` → red,
      values outside clipped. Pixels without depth are black: non-finite, or ``≤ 0`` (the "no sample" of a
      sparse map, and the −1 of the near-sample filter).

    Either way a value ``d`` becomes the level ``rint(clip((d − lo) / (hi − lo), 0, 1) · 255)`` coloured by
    ``cv2.applyColorMap(…, cv2.COLORMAP_JET)``.
    """
    d = np.asarray(depth)
    if d.ndim != 2:
        raise InvalidInputError(f"depth: expected a 2-D (H, W) map, got shape {d.shape}")
    if range is None and d.dtype == np.uint8:
        return cv2.applyColorMap(np.ascontiguousarray(d), cv2.COLORMAP_JET)
    if not (np.issubdtype(d.dtype, np.floating) or np.issubdtype(d.dtype, np.integer) or d.dtype == bool):
        raise TypeError(f"depth: expected a numeric array, got dtype {d.dtype}")
    d = d.astype(np.float64)
    with np.errstate(invalid="ignore"):
        bad = ~np.isfinite(d)
        if range is None:
            finite = d[~bad]
            lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
        else:
            try:
                lo, hi = (float(v) for v in range)
            except (TypeError, ValueError):
                raise TypeError(f"range: expected (lo, hi), got {range!r}") from None
            if not (np.isfinite(lo) and np.isfinite(hi) and hi > lo):
                raise InvalidInputError(f"range: expected finite lo < hi, got ({lo}, {hi})")
            bad |= d <= 0
        span = hi - lo
        level = np.clip((np.where(bad, lo, d) - lo) / span, 0.0, 1.0) if span > 0 else np.zeros_like(d)
    out = cv2.applyColorMap(np.rint(level * 255.0).astype(np.uint8), cv2.COLORMAP_JET)
    out[bad] = 0
    return out


def caption(img: np.ndarray, text: str, org: tuple[int, int] | None = None, *, scale: float = 0.45,
            colour: tuple[int, int, int] = WHITE, thickness: int = 1, box: bool = False) -> np.ndarray:
    """Draws ``text`` on ``img`` (in place, returned) so that it reads on any background.

    ``org`` is OpenCV's: the left end of the text's baseline; ``None`` puts the text's top-left corner 8 pixels
    into the image. The text gets a one-pixel black outline, or with ``box=True`` sits on a black box 4 pixels
    larger than it. The outline is the text itself drawn black at the eight one-pixel offsets (not a thicker
    stroke: Hershey glyphs advance further at a larger thickness, so a thick outline drifts off the text).
    """
    (tw, th), base = cv2.getTextSize(text, FONT, scale, thickness)
    x, y = (8, 8 + th) if org is None else (int(org[0]), int(org[1]))
    if box:
        cv2.rectangle(img, (x - 4, y - th - 4), (x + tw + 4, y + base + 4), BLACK, -1)
    else:
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                if dx or dy:
                    cv2.putText(img, text, (x + dx, y + dy), FONT, scale, BLACK, thickness, cv2.LINE_AA)
    cv2.putText(img, text, (x, y), FONT, scale, colour, thickness, cv2.LINE_AA)
    return img


def caption_strip(width: int, text: str, *, colour: tuple[int, int, int] = WHITE) -> np.ndarray:
    """A black ``CAPTION_HEIGHT × width`` strip with ``text`` on it, to stack under panels (where the panels
    cannot hide it)."""
    bar = np.zeros((CAPTION_HEIGHT, int(width), 3), np.uint8)
    return caption(bar, text, (6, CAPTION_HEIGHT - 7), colour=colour)


def rectangle_on_grid(img: np.ndarray, roi: tuple[int, int, int, int], grid_shape: tuple[int, int],
                      colour: tuple[int, int, int], thickness: int = 2) -> np.ndarray:
    """Draws ``roi = (r0, r1, c0, c1)``, given in cells of a ``grid_shape`` grid, scaled onto ``img``."""
    h, w = img.shape[:2]
    gr, gc = grid_shape
    r0, r1, c0, c1 = roi
    sy, sx = h / gr, w / gc
    cv2.rectangle(img, (round(c0 * sx), round(r0 * sy)), (round(c1 * sx) - 1, round(r1 * sy) - 1), colour,
                  thickness)
    return img

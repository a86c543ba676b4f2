"""The recall-vs-distance plot of ``fastobstacle eval detect``: recall against the target's distance, one line
per detector input (drawn with OpenCV, BGR). Its input is :func:`fastobstacle.eval.detect.evaluate_inputs`'s
result: per input a ``label`` and ``recall_by_distance`` bins (``min_m``, ``max_m``, ``recall``, ``n_gt``)."""

from __future__ import annotations

import math
from typing import Any

import cv2
import numpy as np

__all__ = ["recall_plot"]


_COLOURS = [(0, 0, 220), (0, 160, 0), (220, 0, 0), (0, 160, 220), (200, 0, 200), (90, 90, 90)]  # BGR


def recall_plot(results: dict[str, dict[str, Any]], *, size: tuple[int, int] = (720, 460)) -> np.ndarray:
    """Recall against target distance, one line per input, as a BGR uint8 image (axes, ticks, labels, legend)."""
    W, H = size
    img = np.full((H, W, 3), 255, np.uint8)
    left, right, top, bottom = 70, 170, 40, 60
    pw, ph = W - left - right, H - top - bottom
    font = cv2.FONT_HERSHEY_SIMPLEX
    bins = next(iter(results.values()))["recall_by_distance"] if results else []
    x_lo = bins[0]["min_m"] if bins else 0.0
    x_hi = bins[-1]["max_m"] if bins else 1.0

    def px(x: float, y: float) -> tuple[int, int]:
        return (int(round(left + (x - x_lo) / (x_hi - x_lo) * pw)), int(round(top + (1 - y) * ph)))

    for k in range(6):  # y grid and ticks: 0, 0.2, ..., 1
        y = k / 5
        p0, p1 = px(x_lo, y), px(x_hi, y)
        cv2.line(img, p0, p1, (225, 225, 225), 1)
        cv2.putText(img, f"{y:.1f}", (p0[0] - 40, p0[1] + 5), font, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    edges = [b["min_m"] for b in bins] + ([bins[-1]["max_m"]] if bins else [])
    for e in edges:
        p = px(e, 0)
        cv2.line(img, p, (p[0], p[1] + 5), (0, 0, 0), 1)
        cv2.putText(img, f"{e:g}", (p[0] - 10, p[1] + 20), font, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.rectangle(img, px(x_lo, 1), px(x_hi, 0), (0, 0, 0), 1)
    for b in bins:  # how many targets each point rests on: far bins are thin
        p = px((b["min_m"] + b["max_m"]) / 2, 0)
        cv2.putText(img, f"n={b['n_gt']}", (p[0] - 16, p[1] - 24), font, 0.38, (120, 120, 120), 1, cv2.LINE_AA)
    cv2.putText(img, "target distance (m)", (left + pw // 2 - 80, H - 15), font, 0.55, (0, 0, 0), 1, cv2.LINE_AA)
    label = np.full((24, 120, 3), 255, np.uint8)
    cv2.putText(label, "recall", (30, 17), font, 0.55, (0, 0, 0), 1, cv2.LINE_AA)
    rot = cv2.rotate(label, cv2.ROTATE_90_COUNTERCLOCKWISE)
    y0 = top + ph // 2 - rot.shape[0] // 2
    img[y0:y0 + rot.shape[0], 5:5 + rot.shape[1]] = rot
    cv2.putText(img, "Recall vs distance (conf 0.2, IoU 0.5)", (left, 25), font, 0.6, (0, 0, 0), 1, cv2.LINE_AA)
    for i, r in enumerate(results.values()):
        colour = _COLOURS[i % len(_COLOURS)]
        pts = [px((b["min_m"] + b["max_m"]) / 2, b["recall"]) for b in r["recall_by_distance"]
               if not math.isnan(b["recall"])]
        for a, b in zip(pts[:-1], pts[1:]):
            cv2.line(img, a, b, colour, 2, cv2.LINE_AA)
        for p in pts:
            cv2.circle(img, p, 4, colour, -1, cv2.LINE_AA)
        ly = top + 15 + 22 * i
        cv2.line(img, (W - right + 15, ly), (W - right + 40, ly), colour, 2, cv2.LINE_AA)
        cv2.putText(img, r["label"], (W - right + 46, ly + 5), font, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    return img

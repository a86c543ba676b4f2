"""Axis-aligned boxes ``x1, y1, x2, y2``: IoU matrices and per-class non-maximum suppression (NumPy).

Areas are ``(x2 − x1) · (y2 − y1)`` with no "+1" (continuous coordinates, as OpenCV's ``Rect2d`` and
torchvision compute them). A box with ``x2 < x1`` or ``y2 < y1`` has zero area.
"""

from __future__ import annotations

import numpy as np

from fastobstacle._core import InvalidInputError


def as_boxes(value: object, name: str) -> np.ndarray:
    """``value`` as an ``(N, 4)`` float64 array of finite ``x1, y1, x2, y2`` rows (``N`` may be 0)."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"{name}: expected an (N, 4) array of numbers, got {type(value).__name__}") from None
    if arr.size == 0:
        return arr.reshape(0, 4)
    if arr.ndim != 2 or arr.shape[1] != 4:
        raise InvalidInputError(f"{name}: expected shape (N, 4) of x1, y1, x2, y2, got {arr.shape}")
    if not np.isfinite(arr).all():
        bad = int(np.flatnonzero(~np.isfinite(arr).all(axis=1))[0])
        raise InvalidInputError(f"{name}: row {bad} is not finite: {arr[bad].tolist()}")
    return arr


def area(boxes: np.ndarray) -> np.ndarray:
    b = np.asarray(boxes, dtype=np.float64)
    return np.clip(b[:, 2] - b[:, 0], 0, None) * np.clip(b[:, 3] - b[:, 1], 0, None)


def box_iou(a: object, b: object) -> np.ndarray:
    """The ``(N, M)`` IoU matrix of boxes ``a`` ``(N, 4)`` and ``b`` ``(M, 4)``; 0 where the union is empty."""
    a, b = as_boxes(a, "a"), as_boxes(b, "b")
    lt = np.maximum(a[:, None, :2], b[None, :, :2])
    rb = np.minimum(a[:, None, 2:], b[None, :, 2:])
    wh = np.clip(rb - lt, 0, None)
    inter = wh[..., 0] * wh[..., 1]
    union = area(a)[:, None] + area(b)[None, :] - inter
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(union > 0, inter / np.where(union > 0, union, 1), 0.0)


def _iou_one(box: np.ndarray, others: np.ndarray, areas_o: np.ndarray, area_b: float) -> np.ndarray:
    w = np.clip(np.minimum(box[2], others[:, 2]) - np.maximum(box[0], others[:, 0]), 0, None)
    h = np.clip(np.minimum(box[3], others[:, 3]) - np.maximum(box[1], others[:, 1]), 0, None)
    inter = w * h
    union = area_b + areas_o - inter
    return np.where(union > 0, inter / np.where(union > 0, union, 1), 0.0)


def nms(boxes: object, scores: object, iou_threshold: float, class_ids: object | None = None) -> np.ndarray:
    """Greedy non-maximum suppression, per class when ``class_ids`` is given.

    Boxes are visited by score, highest first (ties in input order); a box is dropped when its IoU with an
    already kept box of the same class is strictly greater than ``iou_threshold`` (OpenCV's ``NMSBoxes``
    rule). Returns the indices of the kept boxes, highest score first. One vectorised step per kept box.
    """
    b = as_boxes(boxes, "boxes")
    s = np.asarray(scores, dtype=np.float64).reshape(-1)
    if s.shape[0] != b.shape[0]:
        raise InvalidInputError(f"scores: expected {b.shape[0]} scores, one per box, got {s.shape[0]}")
    c = np.zeros(len(b), np.int64) if class_ids is None else np.asarray(class_ids).reshape(-1)
    if c.shape[0] != b.shape[0]:
        raise InvalidInputError(f"class_ids: expected {b.shape[0]} class ids, one per box, got {c.shape[0]}")
    areas = area(b)
    order = np.argsort(-s, kind="stable")
    keep: list[int] = []
    while order.size:
        i = int(order[0])
        keep.append(i)
        rest = order[1:]
        iou = _iou_one(b[i], b[rest], areas[rest], float(areas[i]))
        order = rest[(iou <= iou_threshold) | (c[rest] != c[i])]
    return np.asarray(keep, dtype=np.int64)

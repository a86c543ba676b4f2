"""Reference implementations the kernels are checked against, written plainly with NumPy, OpenCV and
scikit-learn, step by step as SPEC §1 and §2 describe. Nothing here is fast; everything here is obvious."""

from __future__ import annotations

import cv2
import numpy as np
from sklearn.cluster import DBSCAN


def grid_features(grid: np.ndarray, coord_scale=(1.0, 1.0), value_scale=1.0) -> np.ndarray:
    """One point per cell, row-major: (row·sr, col·sc, value·sv) in float64."""
    h, w = grid.shape
    rows = np.repeat(np.arange(h, dtype=np.float64), w)
    cols = np.tile(np.arange(w, dtype=np.float64), h)
    return np.column_stack([rows * coord_scale[0], cols * coord_scale[1], grid.astype(np.float64).ravel() * value_scale])


def sklearn_dbscan_grid(grid, eps, min_samples, coord_scale=(1.0, 1.0), value_scale=1.0) -> np.ndarray:
    feats = grid_features(grid, coord_scale, value_scale)
    return DBSCAN(eps=eps, min_samples=min_samples).fit(feats).labels_.reshape(grid.shape).astype(np.int32)


def normalize_reference(depth: np.ndarray) -> np.ndarray:
    """SPEC §1 step 1 in the input's float type: ((d - min) / (max - min) * 255) truncated to uint8."""
    lo, hi = depth.min(), depth.max()
    if hi == lo:
        return np.zeros(depth.shape, np.uint8)
    return ((depth - lo) / (hi - lo) * 255).astype(np.uint8)


def algorithm1_reference(depth: np.ndarray, *, grid_shape=(80, 60), eps=5.0, min_samples=10, coord_scale=(2.0, 2.0),
                         cluster_fraction=0.5, max_mean_depth=96.0, pixel_max_depth=256.0, roi=(10, 30, 20, 40),
                         roi_threshold=0.3, grid=None) -> dict:
    """Algorithm 1 as SPEC §1 writes it. Pass ``grid`` to start from a given downscaled map."""
    if grid is None:
        norm = normalize_reference(depth)
        grid = cv2.resize(norm, (grid_shape[1], grid_shape[0]), interpolation=cv2.INTER_LINEAR)
    labels = sklearn_dbscan_grid(grid, eps, min_samples, coord_scale).ravel()
    flat = grid.ravel()
    present = np.unique(labels)
    means = np.array([flat[labels == lab].mean() for lab in present])
    order = np.argsort(means, kind="stable")  # ties by label: np.unique returns labels sorted
    k = int(len(present) * cluster_fraction)
    fg_labels = [present[i] for i in order[:k] if means[i] < max_mean_depth]
    fg = np.isin(labels, fg_labels) & (flat < pixel_max_depth)
    fg = fg.reshape(grid.shape)
    r0, r1, c0, c1 = roi
    frac = fg[r0:r1, c0:c1].sum() / ((r1 - r0) * (c1 - c0))
    return {"grid": grid, "labels": labels.reshape(grid.shape), "foreground": fg, "roi_fraction": float(frac),
            "obstacle": bool(frac > roi_threshold), "labels_present": present, "means": means, "order": order}

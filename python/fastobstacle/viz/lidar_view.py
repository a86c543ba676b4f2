"""The ``lidar-view`` picture: a camera image with its projected LiDAR depth, and each densified variant.

Layout (BGR, each panel the image's size): ``grid`` = 2×2 — image + sparse samples | nearest / Telea |
Telea + near-sample filter; ``row`` = the four side by side. Depth is drawn in JET on one fixed scale
(``0 .. max_depth`` metres, blue = near, red = far) so the panels compare; pixels without depth
(0, or the filter's −1) are black.
"""

from __future__ import annotations

import numpy as np

from fastobstacle._drawing import WHITE, caption, depth_to_jet
from fastobstacle.depth.densify import Shape, densify, keep_near_samples, nearest_fill, sample_mask_of

__all__ = ["WHITE", "lidar_view", "overlay_samples"]


def _caption(img: np.ndarray, text: str) -> np.ndarray:
    # Top-left, on a dark box (the overlay behind is busy), sized to the panel.
    scale = max(0.4, img.shape[0] / 600)
    return caption(img, text, scale=scale, thickness=max(1, round(scale * 2)), box=True)


def overlay_samples(image: np.ndarray, sparse: np.ndarray, max_depth: float, *, dot: int = 1) -> np.ndarray:
    """The image, dimmed, with each sample drawn as a ``(2·dot+1)²`` square in JET."""
    mask = sample_mask_of(sparse)
    # Grow every sample to a small square: nearest-sample fill cut back to `dot` pixels, so where squares
    # overlap the sample closest in the image colours the pixel and real samples keep their own colour.
    grown = keep_near_samples(nearest_fill(sparse, mask), mask, dot, shape="square", fill=0.0) if dot else sparse
    colours = depth_to_jet(grown, range=(0.0, max_depth))
    out = (image.astype(np.float32) * 0.55).astype(np.uint8)
    on = grown > 0
    out[on] = colours[on]
    return out


def lidar_view(image: np.ndarray, sparse: np.ndarray, *, max_depth: float = 80.0, telea_radius: int = 1,
               filter_radius: int = 3, filter_shape: Shape = "square", layout: str = "grid", dot: int = 1) -> np.ndarray:
    """The four-panel picture (see the module doc) of a BGR ``image`` and its sparse depth."""
    if image.shape[:2] != sparse.shape:
        raise ValueError(f"image {image.shape[:2]} and sparse depth {sparse.shape} differ in size")
    if layout not in ("grid", "row"):
        raise ValueError(f"layout: expected 'grid' or 'row', got {layout!r}")
    n = int(sample_mask_of(sparse).sum())
    panels = [_caption(overlay_samples(image, sparse, max_depth, dot=dot), f"LiDAR: {n} samples")]
    variants = [
        ("nearest", densify(sparse, "nearest")),
        (f"Telea r={telea_radius}", densify(sparse, "telea", telea_radius)),
        (f"Telea r={telea_radius} + filter {filter_shape} {filter_radius}",
         densify(sparse, "telea_filtered", telea_radius, filter_radius=filter_radius, filter_shape=filter_shape)),
    ]
    for name, d in variants:
        panels.append(_caption(depth_to_jet(d, range=(0.0, max_depth)), f"{name}  (0-{max_depth:g} m)"))
    if layout == "row":
        return np.hstack(panels)
    return np.vstack([np.hstack(panels[:2]), np.hstack(panels[2:])])

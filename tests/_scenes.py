"""Synthetic depth fields shared by the Telea tests and benches/bench_telea.py."""

from __future__ import annotations

import numpy as np


def depth_scene(h: int, w: int) -> np.ndarray:
    """A smooth depth field in metres (2–40 m): a receding ground plane, a slanted wall and a bump."""
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    ground = 2.0 + 38.0 * (1.0 - yy / h) ** 2
    wall = 12.0 + 6.0 * xx / w
    d = np.minimum(ground, wall)
    d += 1.5 * np.exp(-(((yy - 0.6 * h) / (0.15 * h)) ** 2 + ((xx - 0.3 * w) / (0.2 * w)) ** 2))
    return d.astype(np.float32)

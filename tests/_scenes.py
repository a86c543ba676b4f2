"""Synthetic depth fields shared by tests and benches: a smooth field for Telea, a room with a box for flying."""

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


def room_with_box(distance: float | None, *, camera_height: float = 0.6, end_wall: float = 6.0, focal: float = 182.0,
                  size: tuple[int, int] = (240, 320)) -> np.ndarray:
    """Exact z-depth (metres) of a level pinhole camera ``camera_height`` above the floor of a 3 m wide, 2.5 m
    high corridor ending ``end_wall`` ahead, with a 60 × 75 cm box standing on the floor ``distance`` ahead
    (none when ``None``): the closed loop's static scenario in closed form."""
    h, w = size
    v, u = np.mgrid[0:h, 0:w].astype(np.float64) + 0.5
    x, y = (u - w / 2) / focal, (v - h / 2) / focal       # ray direction per metre of depth: right, down
    with np.errstate(divide="ignore"):
        floor = np.where(y > 0, camera_height / y, np.inf)
        ceiling = np.where(y < 0, (2.5 - camera_height) / -y, np.inf)
        sides = np.where(x != 0, 1.5 / np.abs(x), np.inf)
    depth = np.minimum.reduce([np.full(size, end_wall), floor, ceiling, sides])
    if distance is not None:
        X, Y = x * distance, y * distance
        box = (np.abs(X) <= 0.3) & (Y >= camera_height - 0.75) & (Y <= camera_height) & (distance < depth)
        depth = np.where(box, distance, depth)
    return depth.astype(np.float32)

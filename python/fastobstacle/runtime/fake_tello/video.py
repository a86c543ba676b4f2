"""FakeTello's fallback camera: a horizon that moves with the drone."""

from __future__ import annotations

import math
import numpy as np
from fastobstacle.runtime.fake_tello.physics import Pose
from fastobstacle._core import InvalidInputError
from fastobstacle._validate import check_positive


class HorizonRenderer:
    """A cheap frame generator that makes the video depend on the pose, without a 3-D engine: a sky with
    a dark mark every 30° of bearing (so yaw shows) above a 0.5 m checkered floor projected from the
    camera's height and position (so height and motion show), through a pinhole camera with the Tello's
    82.6° diagonal field of view. Pitch moves the horizon; roll is ignored."""

    def __init__(self, width: int = 960, height: int = 720, *, fov_diagonal_deg: float = 82.6,
                 tile_m: float = 0.5) -> None:
        self.width, self.height = int(width), int(height)
        if self.width < 16 or self.height < 16:
            raise InvalidInputError(f"width, height: need at least 16×16 pixels, got {width}×{height}")
        diag = math.hypot(self.width, self.height)
        self.focal = (diag / 2) / math.tan(math.radians(fov_diagonal_deg) / 2)
        self.tile_m = check_positive(tile_m, "tile_m")
        cx, cy = (self.width - 1) / 2, (self.height - 1) / 2
        self._cy = cy
        self._tan_col = ((np.arange(self.width) - cx) / self.focal).astype(np.float32)   # right, per column
        self._rows = np.arange(self.height, dtype=np.float32)

    def __call__(self, pose: Pose) -> np.ndarray:
        w, f = self.width, self.focal
        yaw = math.radians(pose.yaw)
        horizon = self._cy - f * math.tan(math.radians(pose.pitch))   # nose down: horizon moves up
        down = (self._rows - horizon) / f                                # tan of the angle below the horizon
        img = np.empty((self.height, w, 3), np.uint8)
        # Rows within ~1° of the horizon are drawn as sky: the floor there would only be aliasing.
        n_sky = int(np.count_nonzero(down <= 0.02))
        # Sky: a vertical gradient, with marks where the bearing is a multiple of 30°.
        t = np.clip(-down[:n_sky], 0.0, 1.0)
        img[:n_sky] = np.stack([110 + 60 * t, 160 + 50 * t, np.full_like(t, 230)], axis=-1).astype(np.uint8)[:, None, :]
        bearing = np.degrees(yaw + np.arctan(self._tan_col)) % 30.0
        img[:n_sky, bearing < 1.5] = (40, 40, 70)
        if n_sky < self.height:
            # Floor: a pixel below the horizon sees the floor at forward distance z / down.
            z = max(pose.z, 0.05)
            dist = (np.float32(z) / down[n_sky:])[:, None]              # forward distance, m
            hx, hy = math.cos(yaw), -math.sin(yaw)                        # heading (yaw clockwise)
            rx, ry = -math.sin(yaw), -math.cos(yaw)                       # right of the heading
            inv = np.float32(1.0 / self.tile_m)
            gx = (pose.x * inv) + dist * ((hx + self._tan_col * rx) * inv)[None, :]
            gy = (pose.y * inv) + dist * ((hy + self._tan_col * ry) * inv)[None, :]
            check = (np.floor(gx) + np.floor(gy)) % 2 - 0.5                # ±0.5
            fade = np.clip(1.0 - (dist - 3.0) / 5.0, 0.0, 1.0)            # far tiles fade to a mean grey
            level = 0.5 + check * fade
            floor = img[n_sky:]
            for ch, (base, span) in enumerate(((60, 120), (70, 110), (50, 90))):
                floor[..., ch] = base + span * level
        return img

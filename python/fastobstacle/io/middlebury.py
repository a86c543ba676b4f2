"""Real data that packages ship, for evaluation: the Middlebury 2014 Motorcycle pair of scikit-image."""

from __future__ import annotations

import numpy as np

from fastobstacle._extras import require

#: Calibration of Middlebury 2014 "Motorcycle" (perfect rectification): focal length, baseline, x-offset of
#: the principal points.
MOTORCYCLE_F_PX = 994.978
MOTORCYCLE_BASELINE_MM = 193.001
MOTORCYCLE_DOFFS_PX = 31.086


def middlebury_motorcycle() -> tuple[np.ndarray, np.ndarray]:
    """``(rgb, depth)``: the left image (uint8 RGB, 500×741 as scikit-image ships it) and metric z-depth in
    metres from the ground-truth disparity, ``f · B / (d + doffs)`` with the calibration above (f = 994.978 px,
    B = 193.001 mm, doffs = 31.086 px; ../shared/data/README.md), 2.1–5.0 m; pixels without disparity are
    NaN."""
    data = require("skimage.data", "middlebury_motorcycle", extra="eval")
    left, _right, disp = data.stereo_motorcycle()
    f = MOTORCYCLE_F_PX
    disp = np.asarray(disp, np.float64)
    valid = np.isfinite(disp) & (disp > 0)
    depth = np.full(disp.shape, np.nan, np.float32)
    depth[valid] = (f * MOTORCYCLE_BASELINE_MM / (disp[valid] + MOTORCYCLE_DOFFS_PX) / 1000.0).astype(np.float32)
    return np.ascontiguousarray(left), depth

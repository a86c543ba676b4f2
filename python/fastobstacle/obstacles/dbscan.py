"""DBSCAN over image grids, label-for-label equal to ``sklearn.cluster.DBSCAN``."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from fastobstacle import _core
from fastobstacle._validate import as_2d, as_int, as_number, as_pair

_KERNELS: dict[np.dtype, Callable[..., np.ndarray]] = {
    np.dtype(np.uint8): _core.dbscan_grid_u8,
    np.dtype(np.uint16): _core.dbscan_grid_u16,
    np.dtype(np.float32): _core.dbscan_grid_f32,
    np.dtype(np.float64): _core.dbscan_grid_f64,
}


def dbscan_grid(
    grid: np.ndarray,
    eps: float,
    min_samples: int,
    *,
    coord_scale: tuple[float, float] = (1.0, 1.0),
    value_scale: float = 1.0,
) -> np.ndarray:
    """Clusters the cells of a 2-D grid with DBSCAN.

    Each cell ``(row, col)`` is the point ``(row * coord_scale[0], col * coord_scale[1], value * value_scale)``,
    points taken in row-major order. The result equals
    ``sklearn.cluster.DBSCAN(eps=eps, min_samples=min_samples).fit(points).labels_`` exactly, numbering
    included, reshaped to the grid: clusters ``0, 1, ...`` in order of their first core cell, ``-1`` for noise.

    Neighbours are found in a fixed window of lattice offsets (no tree), so the cost is
    ``cells × window``, where the window holds the offsets within ``eps`` in the row/column plane.

    Args:
        grid: 2-D array of uint8, uint16, float32 or float64. Any strides; values must be finite. An empty
            grid gives an empty label array.
        eps: neighbourhood radius, inclusive (distance ≤ eps), > 0.
        min_samples: neighbours that make a core cell, the cell itself included, ≥ 1.
        coord_scale: multipliers of the row and column index, both > 0.
        value_scale: multiplier of the value, ≥ 0.

    Returns:
        int32 array of the grid's shape.
    """
    arr = as_2d(grid, "grid", tuple(_KERNELS), allow_empty=True)
    eps = as_number(eps, "eps")
    min_samples = as_int(min_samples, "min_samples")
    coord_scale = as_pair(coord_scale, "coord_scale")
    value_scale = as_number(value_scale, "value_scale")
    return _KERNELS[arr.dtype](arr, eps, min_samples, coord_scale, value_scale)

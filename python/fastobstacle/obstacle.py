"""Algorithm 1 of Hachaj (2022): is something on the drone's forward path in this depth map?

Steps (SPEC §1): normalise the depth map to uint8 (0 = near), downscale it to a grid with bilinear
interpolation, cluster the grid cells with DBSCAN on ``(row, col, depth)``, rank clusters (noise counts as
one) by mean depth, keep the nearest ``cluster_fraction`` of them whose mean is below ``max_mean_depth`` as
foreground, and flag an obstacle when the foreground covers more than ``roi_threshold`` of the ROI.
The whole frame runs in one Rust call with the GIL released.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field, replace
from typing import Any, Literal

import numpy as np

from . import _core
from ._arrays import as_2d, as_int, as_number, as_pair
from ._core import InvalidInputError
from .roi import Roi

#: The reference ROI, rows 10..29 and columns 20..39 of the 80 × 60 grid.
REFERENCE_ROI = Roi.cells(10, 30, 20, 40)


@dataclass(frozen=True)
class ObstacleConfig:
    """Parameters of Algorithm 1. :meth:`reference` gives the published values (SPEC §1)."""

    #: (rows, cols) of the grid the depth map is downscaled to. The reference passes (H/4, W/4) to
    #: ``cv2.resize``, which reads it as (width, height), so a 240×320 map becomes 80 rows × 60 columns.
    grid_shape: tuple[int, int] = (80, 60)
    #: DBSCAN radius in feature units (inclusive).
    eps: float = 5.0
    #: DBSCAN core threshold, the cell itself counted.
    min_samples: int = 10
    #: Multipliers of the row and column index in the DBSCAN features (reference: scale / 2 = 2).
    coord_scale: tuple[float, float] = (2.0, 2.0)
    #: Share of labels, nearest first, that may be foreground; ``int(n_labels * cluster_fraction)`` are kept.
    cluster_fraction: float = 0.5
    #: A cluster is foreground only if its mean normalised depth (0..255) is strictly below this.
    max_mean_depth: float = 96.0
    #: Per-cell filter ``depth < pixel_max_depth``; 256 makes it a no-op on uint8, as in the reference.
    pixel_max_depth: float = 256.0
    #: The forward path, in grid cells or fractions of the grid.
    roi: Roi = REFERENCE_ROI
    #: Obstacle when the foreground share of the ROI is strictly greater than this.
    roi_threshold: float = 0.3
    #: ``"minmax"``: per-frame min–max (the reference). ``"fixed"``: the fixed ``depth_range`` maps to 0..255,
    #: so absolute distance survives (a near wall is no longer the same as a far one).
    normalization: Literal["minmax", "fixed"] = "minmax"
    #: (near, far) in the depth map's units, for ``normalization="fixed"``.
    depth_range: tuple[float, float] | None = None

    @classmethod
    def reference(cls, input_shape: tuple[int, int] = (240, 320)) -> ObstacleConfig:
        """The reference's values. For a 240×320 depth map this is exactly SPEC §1 (80×60 grid, ROI rows
        10..29, cols 20..39). For other input sizes the grid follows the reference's swapped resize,
        ``(W // 4, H // 4)``, and the ROI keeps its place as fractions of the grid."""
        h, w = as_pair(input_shape, "input_shape", kind=int)
        if (h, w) == (240, 320):
            return cls()
        if h < 4 or w < 4:
            raise InvalidInputError(f"input_shape: must be at least 4×4, got {h}×{w}")
        return cls(grid_shape=(w // 4, h // 4), roi=Roi.fractions(10 / 80, 30 / 80, 20 / 60, 40 / 60))

    @classmethod
    def metric(cls, near: float = 0.2, far: float = 10.0, stop_distance: float = 1.5,
               input_shape: tuple[int, int] = (240, 320)) -> ObstacleConfig:
        """A metric variant of the reference, for depth maps in real units (metres by default).

        Depth is mapped with the fixed range ``near → 0``, ``far → 255`` instead of per-frame min–max, and
        every cluster whose mean depth is nearer than ``stop_distance`` is foreground
        (``cluster_fraction = 1``): a wall that fills the view is then an obstacle when it is near and not
        when it is far, which min–max normalisation cannot tell apart (SPEC §1, known weaknesses)."""
        near, far, stop = float(near), float(far), float(stop_distance)
        if not (np.isfinite(near) and np.isfinite(far) and far > near):
            raise InvalidInputError(f"depth_range: needs finite near < far, got ({near}, {far})")
        if not near < stop <= far:
            raise InvalidInputError(f"stop_distance: must lie in ({near}, {far}], got {stop}")
        return replace(cls.reference(input_shape), normalization="fixed", depth_range=(near, far),
                       cluster_fraction=1.0, max_mean_depth=(stop - near) / (far - near) * 255.0)

    def __post_init__(self) -> None:
        rows, cols = as_pair(self.grid_shape, "grid_shape", kind=float)
        if rows != int(rows) or cols != int(cols) or rows < 1 or cols < 1:
            raise InvalidInputError(f"grid_shape: expected two integers ≥ 1, got {self.grid_shape!r}")
        object.__setattr__(self, "grid_shape", (int(rows), int(cols)))
        eps = as_number(self.eps, "eps")
        if not np.isfinite(eps) or eps <= 0:
            raise InvalidInputError(f"eps: must be a finite number > 0, got {self.eps}")
        if as_int(self.min_samples, "min_samples") < 1:
            raise InvalidInputError(f"min_samples: must be ≥ 1, got {self.min_samples}")
        cs = as_pair(self.coord_scale, "coord_scale")
        if not all(np.isfinite(c) and c > 0 for c in cs):
            raise InvalidInputError(f"coord_scale: both entries must be finite and > 0, got {self.coord_scale!r}")
        cf = as_number(self.cluster_fraction, "cluster_fraction")
        if not 0.0 <= cf <= 1.0:
            raise InvalidInputError(f"cluster_fraction: must be in [0, 1], got {self.cluster_fraction}")
        for name in ("max_mean_depth", "pixel_max_depth", "roi_threshold"):
            if np.isnan(as_number(getattr(self, name), name)):
                raise InvalidInputError(f"{name}: must not be NaN")
        if not isinstance(self.roi, Roi):
            raise TypeError(f"roi: expected a fastobstacle.Roi, got {type(self.roi).__name__}")
        self.roi.resolve(self.grid_shape)
        if self.normalization not in ("minmax", "fixed"):
            raise InvalidInputError(f"normalization: expected 'minmax' or 'fixed', got {self.normalization!r}")
        if self.normalization == "fixed":
            if self.depth_range is None:
                raise InvalidInputError("depth_range: normalization='fixed' needs depth_range=(near, far)")
            near, far = as_pair(self.depth_range, "depth_range")
            if not (np.isfinite(near) and np.isfinite(far) and far > near):
                raise InvalidInputError(f"depth_range: needs finite near < far, got {self.depth_range!r}")

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["roi"] = asdict(self.roi)
        return d


@dataclass(frozen=True)
class ClusterStats:
    """Per-label statistics as parallel arrays, ordered by mean depth (nearest first, ties by label)."""

    labels: np.ndarray
    sizes: np.ndarray
    mean_depths: np.ndarray
    foreground: np.ndarray

    def __len__(self) -> int:
        return len(self.labels)


@dataclass(frozen=True)
class ObstacleResult:
    """The outcome of Algorithm 1 on one depth map."""

    #: Whether the foreground share of the ROI exceeds the threshold.
    obstacle: bool
    #: Foreground share of the ROI, in [0, 1].
    roi_fraction: float
    #: The normalised, downscaled depth map (uint8, 0 = nearest), ``grid_shape``.
    grid: np.ndarray
    #: DBSCAN labels per grid cell (int32, -1 = noise).
    labels: np.ndarray
    #: Foreground (potential obstacle) cells (bool).
    foreground: np.ndarray
    #: Statistics of every label present, noise included.
    clusters: ClusterStats
    #: Number of DBSCAN clusters (noise not counted).
    n_clusters: int
    #: The ROI in cells, ``(row_start, row_stop, col_start, col_stop)``.
    roi: tuple[int, int, int, int]
    roi_threshold: float
    #: The depth map had no contrast (max = min) under min–max normalisation: the grid is all zeros and no
    #: obstacle is reported, by definition.
    constant_input: bool
    depth_min: float
    depth_max: float
    #: Milliseconds per stage: normalize, resize, dbscan, select (Rust), and total (the whole call).
    timings_ms: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """The scalar part, JSON-ready."""
        return {
            "obstacle": bool(self.obstacle),
            "roi_fraction": float(self.roi_fraction),
            "n_clusters": int(self.n_clusters),
            "foreground_cells": int(self.foreground.sum()),
            "constant_input": bool(self.constant_input),
            "depth_min": float(self.depth_min),
            "depth_max": float(self.depth_max),
            "timings_ms": {k: round(float(v), 4) for k, v in self.timings_ms.items()},
        }

    def plot(self, depth: np.ndarray | None = None, *, height: int = 240) -> np.ndarray:
        """A BGR picture in the paper's layout: depth in JET (the input map if given, else the grid) beside
        the obstacle map, with the ROI drawn red on an obstacle and green otherwise."""
        from .viz import obstacle_panel

        return obstacle_panel(self, depth, height=height)


class ObstacleDetector:
    """Runs Algorithm 1 frame by frame. Reuses its scratch memory between frames; safe to share between
    threads (calls on one detector are serialised, and the GIL is released while the Rust core runs)."""

    def __init__(self, config: ObstacleConfig | None = None) -> None:
        self.config = config if config is not None else ObstacleConfig.reference()
        if not isinstance(self.config, ObstacleConfig):
            raise TypeError(f"config: expected an ObstacleConfig, got {type(self.config).__name__}")
        c = self.config
        self._roi = c.roi.resolve(c.grid_shape)
        self._impl = _core.Algorithm1(
            grid_shape=c.grid_shape,
            eps=float(c.eps),
            min_samples=int(c.min_samples),
            coord_scale=tuple(float(x) for x in c.coord_scale),
            cluster_fraction=float(c.cluster_fraction),
            max_mean_depth=float(c.max_mean_depth),
            pixel_max_depth=float(c.pixel_max_depth),
            roi=self._roi,
            roi_threshold=float(c.roi_threshold),
            normalization=c.normalization,
            depth_range=None if c.depth_range is None else tuple(float(x) for x in c.depth_range),
        )

    def __repr__(self) -> str:
        return f"ObstacleDetector({self.config!r})"

    def detect(self, depth: np.ndarray) -> ObstacleResult:
        """Runs Algorithm 1 on one depth map (2-D float32, float64 or uint16; larger = farther; finite).

        The map must be at least as large as ``config.grid_shape`` in both directions.
        """
        t0 = time.perf_counter()
        arr = as_2d(depth, "depth", (np.float32, np.float64, np.uint16))
        if arr.dtype == np.uint16:
            arr = arr.astype(np.float32)  # exact: every uint16 is a float32
        grid, labels, fg, s = self._impl.detect(arr)
        timings = dict(s["timings_ms"])
        timings["total"] = (time.perf_counter() - t0) * 1e3
        clusters = ClusterStats(
            labels=np.asarray(s["cluster_labels"], dtype=np.int32),
            sizes=np.asarray(s["cluster_sizes"], dtype=np.int64),
            mean_depths=np.asarray(s["cluster_means"], dtype=np.float64),
            foreground=np.asarray(s["cluster_foreground"], dtype=bool),
        )
        return ObstacleResult(
            obstacle=bool(s["obstacle"]),
            roi_fraction=float(s["roi_fraction"]),
            grid=grid,
            labels=labels,
            foreground=fg.view(bool),
            clusters=clusters,
            n_clusters=int(s["n_clusters"]),
            roi=self._roi,
            roi_threshold=float(self.config.roi_threshold),
            constant_input=bool(s["constant_input"]),
            depth_min=float(s["depth_min"]),
            depth_max=float(s["depth_max"]),
            timings_ms=timings,
        )

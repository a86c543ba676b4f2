"""Algorithm 1 of Hachaj (2022): is something on the drone's forward path in this depth map?

Steps (SPEC §1): normalise the depth map to uint8 (0 = near), downscale it to a grid with bilinear
interpolation, cluster the grid cells with DBSCAN on ``(row, col, depth)``, rank clusters (noise counts as
one) by mean depth, keep the nearest ``cluster_fraction`` of them whose mean is below ``max_mean_depth`` as
foreground, and flag an obstacle when the foreground covers more than ``roi_threshold`` of the ROI.
The whole frame runs in one Rust call with the GIL released.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any
import numpy as np
from fastobstacle import _core
from fastobstacle._validate import as_2d
from fastobstacle.obstacles.config import ObstacleConfig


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

    @property
    def score(self) -> float:
        """The :class:`~fastobstacle.obstacles.decision.Decision` score: :attr:`roi_fraction`."""
        return self.roi_fraction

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
        from fastobstacle.obstacles.plot import obstacle_panel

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
            coord_scale=(float(c.coord_scale[0]), float(c.coord_scale[1])),
            cluster_fraction=float(c.cluster_fraction),
            max_mean_depth=float(c.max_mean_depth),
            pixel_max_depth=float(c.pixel_max_depth),
            roi=self._roi,
            roi_threshold=float(c.roi_threshold),
            normalization=c.normalization,
            depth_range=None if c.depth_range is None else (float(c.depth_range[0]), float(c.depth_range[1])),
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

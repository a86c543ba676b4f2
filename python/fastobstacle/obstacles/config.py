"""Configuration of Algorithm 1 (:class:`ObstacleConfig`) and its named presets."""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from typing import Any, Literal
import numpy as np
from fastobstacle._validate import as_int, as_number, as_pair
from fastobstacle._core import InvalidInputError
from fastobstacle.obstacles.roi import Roi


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


#: Algorithm 1 presets for flying. ``reference`` and ``metric`` are :class:`ObstacleConfig`'s;
#: ``center`` is ``metric`` with the ROI on the drone's path — the image centre and a little below, for a
#: level camera at the drone's own height and a body that reaches below it — instead of the reference's
#: upper-middle band, and a lower ROI share (0.2): a 60 cm box 1 m ahead fills only part of any ROI.
#: ``path`` keeps that ROI but judges cells, not cluster means: a cell is foreground when it is nearer than
#: the stop distance (``pixel_max_depth``) and its DBSCAN label's mean lies within twice that distance. A box
#: on the floor shares one DBSCAN cluster with the floor and the walls behind it (their depths chain in
#: ``eps`` steps), so that cluster's mean stays metres away until the box is under the nose; ``center``
#: therefore flags such boxes only 0.2–0.4 m ahead even with true depth, ``path`` at the stop distance.
PRESETS = ("reference", "metric", "center", "path")
PERCEPTIONS = ("model", "oracle")
#: The central ROI of the ``center`` and ``path`` presets, as fractions of the grid (rows, then columns).
CENTER_ROI = Roi.fractions(0.35, 0.75, 0.3, 0.7)
#: The ``center`` preset flags an obstacle when more than this share of its ROI is near.
CENTER_ROI_THRESHOLD = 0.2
#: The ``path`` preset flags an obstacle when more than this share of its ROI is nearer than the stop
#: distance (a 60 × 75 cm box at 1.5 m covers about a third of the ROI).
PATH_ROI_THRESHOLD = 0.1


def obstacle_config(preset: str, *, input_shape: tuple[int, int] = (240, 320), stop_distance: float = 1.5,
                    depth_range: tuple[float, float] | None = None) -> ObstacleConfig:
    """The Algorithm 1 parameters of a preset (:data:`PRESETS`) for depth maps of ``input_shape`` (rows,
    columns). ``depth_range``: (near, far) of the metric presets, in the depth maps' units (default 0.2, 10 m);
    ``reference`` normalises per frame and takes none."""
    if preset not in PRESETS:
        raise InvalidInputError(f"preset: expected one of {PRESETS}, got {preset!r}")
    if preset == "reference":
        if depth_range is not None:
            raise InvalidInputError("depth_range: the reference preset normalises each frame (min–max); "
                                    "a fixed depth range needs a metric preset (metric, center, path)")
        return ObstacleConfig.reference(input_shape)
    near, far = (0.2, 10.0) if depth_range is None else as_pair(depth_range, "depth_range")
    metric = ObstacleConfig.metric(near, far, stop_distance=stop_distance, input_shape=input_shape)
    if preset == "metric":
        return metric
    if preset == "center":
        return replace(metric, roi=CENTER_ROI, roi_threshold=CENTER_ROI_THRESHOLD)
    level = lambda d: (d - near) / (far - near) * 255.0  # noqa: E731  (depth units → the grid's 0..255)
    return replace(metric, roi=CENTER_ROI, roi_threshold=PATH_ROI_THRESHOLD, pixel_max_depth=level(stop_distance),
                   max_mean_depth=min(level(2.0 * stop_distance), 255.0))

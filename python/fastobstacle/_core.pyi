"""Type stubs of the Rust extension ``fastobstacle._core`` (hand-written; keep in step with rust/fastobstacle-py)."""

from typing import Any

import numpy as np
import numpy.typing as npt

__version__: str

class FastObstacleError(Exception):
    """Base class of every error fastobstacle raises."""

class InvalidInputError(FastObstacleError, ValueError):
    """An argument has the wrong value, shape, dtype or contents."""

class InternalError(FastObstacleError, RuntimeError):
    """A bug in fastobstacle (a Rust panic caught at the boundary)."""

def dbscan_grid_u8(
    grid: npt.NDArray[np.uint8], eps: float, min_samples: int, coord_scale: tuple[float, float] = ..., value_scale: float = ...
) -> npt.NDArray[np.int32]: ...
def dbscan_grid_u16(
    grid: npt.NDArray[np.uint16], eps: float, min_samples: int, coord_scale: tuple[float, float] = ..., value_scale: float = ...
) -> npt.NDArray[np.int32]: ...
def dbscan_grid_f32(
    grid: npt.NDArray[np.float32], eps: float, min_samples: int, coord_scale: tuple[float, float] = ..., value_scale: float = ...
) -> npt.NDArray[np.int32]: ...
def dbscan_grid_f64(
    grid: npt.NDArray[np.float64], eps: float, min_samples: int, coord_scale: tuple[float, float] = ..., value_scale: float = ...
) -> npt.NDArray[np.int32]: ...
def roi_fraction(mask: npt.NDArray[np.uint8], roi: tuple[int, int, int, int]) -> float: ...
def normalize_depth(
    depth: npt.NDArray[np.float32] | npt.NDArray[np.float64],
    normalization: str = "minmax",
    depth_range: tuple[float, float] | None = None,
) -> npt.NDArray[np.uint8]: ...
def inpaint_telea_u8(image: npt.NDArray[np.uint8], mask: npt.NDArray[np.uint8], radius: float, mode: str) -> npt.NDArray[np.uint8]: ...
def inpaint_telea_u16(image: npt.NDArray[np.uint16], mask: npt.NDArray[np.uint8], radius: float, mode: str) -> npt.NDArray[np.uint16]: ...
def inpaint_telea_f32(image: npt.NDArray[np.float32], mask: npt.NDArray[np.uint8], radius: float, mode: str) -> npt.NDArray[np.float32]: ...
def inpaint_telea_u8c3(image: npt.NDArray[np.uint8], mask: npt.NDArray[np.uint8], radius: float, mode: str) -> npt.NDArray[np.uint8]: ...
def resize_bilinear_u8(src: npt.NDArray[np.uint8], out_rows: int, out_cols: int) -> npt.NDArray[np.uint8]: ...
def project_points(
    points: npt.NDArray[np.float32] | npt.NDArray[np.float64],
    transform: npt.NDArray[np.float64],
    camera: tuple[float, float, float, float, int, int],
    rounding: str = "nearest",
    min_depth: float = 0.0,
    out: npt.NDArray[np.float32] | None = None,
    return_index: bool = False,
) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.int64] | None, dict[str, int]]: ...
def near_samples_mask(sample_mask: npt.NDArray[np.uint8], radius: int, shape: str = "square") -> npt.NDArray[np.uint8]: ...
def keep_near_samples(
    dense: npt.NDArray[np.float32] | npt.NDArray[np.float64],
    sample_mask: npt.NDArray[np.uint8],
    radius: int,
    shape: str = "square",
    fill: float = -1.0,
) -> npt.NDArray[np.float32] | npt.NDArray[np.float64]: ...
def nearest_fill(
    sparse: npt.NDArray[np.float32] | npt.NDArray[np.float64], sample_mask: npt.NDArray[np.uint8], empty: float = 0.0
) -> npt.NDArray[np.float32] | npt.NDArray[np.float64]: ...

def _panic_for_tests() -> None: ...

class Algorithm1:
    def __init__(
        self,
        *,
        grid_shape: tuple[int, int],
        eps: float,
        min_samples: int,
        coord_scale: tuple[float, float],
        cluster_fraction: float,
        max_mean_depth: float,
        pixel_max_depth: float,
        roi: tuple[int, int, int, int],
        roi_threshold: float,
        normalization: str = "minmax",
        depth_range: tuple[float, float] | None = None,
    ) -> None: ...
    def detect(
        self, depth: npt.NDArray[np.float32] | npt.NDArray[np.float64]
    ) -> tuple[npt.NDArray[np.uint8], npt.NDArray[np.int32], npt.NDArray[np.uint8], dict[str, Any]]: ...

"""Type stubs of the Rust extension ``fastobstacle._core`` (hand-written; keep in step with rust/fastobstacle-py).

Checked against the built module by ``python -m mypy.stubtest fastobstacle._core``.
"""

from typing import Any, final

import numpy as np
import numpy.typing as npt
from typing_extensions import Self

# pyo3 keeps the module's __all__ as names are added; stubtest checks this list against it.
__all__ = [
    "Algorithm1",
    "FastObstacleError",
    "InternalError",
    "InvalidInputError",
    "SCRATCH_KEEP_BYTES",
    "__version__",
    "_overflow_for_tests",
    "_panic_for_tests",
    "_scratch_bytes_for_tests",
    "dbscan_grid_f32",
    "dbscan_grid_f64",
    "dbscan_grid_u16",
    "dbscan_grid_u8",
    "inpaint_telea_f32",
    "inpaint_telea_u16",
    "inpaint_telea_u8",
    "inpaint_telea_u8c3",
    "keep_near_samples",
    "near_samples_mask",
    "nearest_fill",
    "normalize_depth",
    "project_points",
    "resize_bilinear_u8",
    "roi_fraction",
]
__version__: str
SCRATCH_KEEP_BYTES: int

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
def _overflow_for_tests(a: int, b: int) -> int: ...
def _scratch_bytes_for_tests() -> tuple[int, int]: ...

@final
class Algorithm1:
    def __new__(
        cls,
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
    ) -> Self: ...
    def detect(
        self, depth: npt.NDArray[np.float32] | npt.NDArray[np.float64]
    ) -> tuple[npt.NDArray[np.uint8], npt.NDArray[np.int32], npt.NDArray[np.uint8], dict[str, Any]]: ...

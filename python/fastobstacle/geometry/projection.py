"""LiDAR points → sparse depth image (SPEC §5): a z-buffered pinhole projection in Rust.

``project_points`` is the fast path and returns the depth image; ``project_points_full`` is the same call that
also returns which point won each pixel and the counts (a :class:`Projection`). ``project_points_numpy`` is the
plain-NumPy reference both equal bit for bit (same float64 arithmetic, ``np.minimum.at`` as the z-buffer), kept
public for checks and benchmarks.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from fastobstacle import _core
from fastobstacle._validate import as_number
from fastobstacle._core import InvalidInputError
from fastobstacle.geometry.camera import Pinhole
from fastobstacle.geometry.transforms import as_transform

Rounding = Literal["nearest", "floor", "kitti"]
ROUNDINGS: tuple[str, ...] = ("nearest", "floor", "kitti")


@dataclass(frozen=True)
class Projection:
    """The full result of a projection, from :func:`project_points_full`.

    Attributes:
        depth: float32 (H, W), camera-frame Z of the nearest point per pixel, 0 where no point landed.
        index: int64 (H, W), row of ``points`` that won each pixel, -1 where none.
        n_points: rows of ``points``.
        n_nonfinite: points dropped because a coordinate was NaN/inf (or overflowed in the transform).
        n_behind: finite points dropped for ``Z ≤ min_depth``.
        n_outside: finite points in front of the camera that fell outside the image.
        n_in_image: points that landed on a pixel (winners and the points they hid).
        n_pixels: pixels that received a sample (``(depth > 0).sum()`` unless a depth underflowed float32).
    """

    depth: np.ndarray
    index: np.ndarray
    n_points: int
    n_nonfinite: int
    n_behind: int
    n_outside: int
    n_in_image: int
    n_pixels: int

    @property
    def sample_mask(self) -> np.ndarray:
        """bool (H, W): pixels that hold a sample."""
        return self.index >= 0


def _points(points: object) -> np.ndarray:
    if not isinstance(points, np.ndarray):
        try:
            points = np.asarray(points)
        except (TypeError, ValueError) as exc:
            raise TypeError(f"points: expected a NumPy array ({exc})") from None
    assert isinstance(points, np.ndarray)
    if points.dtype.newbyteorder("=") not in (np.dtype(np.float32), np.dtype(np.float64)):
        raise TypeError(f"points: dtype {points.dtype} is not supported; expected float32 or float64")
    if points.ndim == 1 and points.size == 0:
        points = points.reshape(0, 3)
    if points.ndim != 2 or points.shape[1] not in (3, 4):
        raise InvalidInputError(f"points: expected shape (N, 3) or (N, 4), got {points.shape}")
    if not points.dtype.isnative:
        points = points.astype(points.dtype.newbyteorder("="))
    return np.ascontiguousarray(points)


def _camera(camera: object) -> Pinhole:
    if not isinstance(camera, Pinhole):
        raise TypeError(f"camera: expected a fastobstacle.Pinhole, got {type(camera).__name__}")
    return camera


def _rounding(rounding: object) -> str:
    if rounding not in ROUNDINGS:
        raise InvalidInputError(f"rounding: expected one of {', '.join(map(repr, ROUNDINGS))}, got {rounding!r}")
    return str(rounding)


def _min_depth(min_depth: object) -> float:
    md = as_number(min_depth, "min_depth")
    if not (np.isfinite(md) and md >= 0):
        raise InvalidInputError(f"min_depth: must be finite and ≥ 0, got {md}")
    return md


def _check_transform(T: np.ndarray) -> None:
    if not np.array_equal(T[3], [0.0, 0.0, 0.0, 1.0]):
        raise InvalidInputError(f"T_cam_from_points: last row must be [0, 0, 0, 1] (an affine transform), got {T[3].tolist()}")
    # The exact singularity test lives in the core; repeating a cheap one here gives the same message early.


def project_points(
    points: np.ndarray,
    T_cam_from_points: np.ndarray,
    camera: Pinhole,
    *,
    rounding: Rounding = "nearest",
    min_depth: float = 0.0,
    out: np.ndarray | None = None,
) -> np.ndarray:
    """Projects a point cloud into a sparse depth image; the nearest point wins each pixel.

    Each point ``x`` becomes ``(X, Y, Z) = T_cam_from_points · [x, 1]`` in the camera's optical frame and lands
    at column ``round(fx·X/Z + cx)``, row ``round(fy·Y/Z + cy)``. Dropped: points with a NaN/inf coordinate
    (counted, not an error), with ``Z ≤ min_depth``, or whose pixel is outside the image.

    All arithmetic is float64, in this order: ``X = ((T00·x + T01·y) + T02·z) + T03`` (likewise Y, Z), then
    ``u = (fx·X)/Z + cx``, ``v = (fy·Y)/Z + cy``. The z-buffer compares those float64 Z values; among points at
    exactly equal Z the lowest index wins. The stored depth is that Z rounded to float32.
    :func:`project_points_numpy` is the reference this equals bit for bit.

    Args:
        points: (N, 3) or (N, 4) float32/float64 (x, y, z[, reflectance]); the 4th column is ignored. N may be 0.
        T_cam_from_points: 4×4 affine transform, finite, invertible, last row ``[0, 0, 0, 1]``; build chains
            with :func:`fastobstacle.compose`.
        camera: a :class:`fastobstacle.Pinhole`.
        rounding: how ``u``/``v`` become pixel indices:

            - ``"nearest"`` (default, Open3D): ``floor(u + 0.5)`` with the sum taken in float64 — halves go
              up; pixel ``c`` covers ``u ∈ [c − 0.5, c + 0.5)``.
            - ``"floor"``: ``floor(u)``; pixel ``c`` covers ``u ∈ [c, c + 1)``.
            - ``"kitti"``: ``np.round(u) − 1`` (round half to even, then minus one): the KITTI devkit's
              MATLAB-derived convention as its Python ports (e.g. depth-map generation for KITTI) write it.
        min_depth: points with ``Z ≤ min_depth`` (metres, ≥ 0) are dropped.
        out: optional float32 C-contiguous (H, W) array to write the depth into (reused, returned).

    Returns:
        float32 (H, W) depth, 0 = no sample. For the winning point of each pixel and the counts of dropped
        points, call :func:`project_points_full` (same arguments).

    The GIL is released while the kernel runs. Each calling thread keeps a scratch buffer (about 16 bytes per
    point and 8 per pixel of the largest cloud and camera it has seen), so a stream of frames allocates
    nothing after the first; pass ``out=`` to reuse the output too.
    """
    depth, _, _ = _project(points, T_cam_from_points, camera, rounding, min_depth, out, False)
    return depth


def project_points_full(
    points: np.ndarray,
    T_cam_from_points: np.ndarray,
    camera: Pinhole,
    *,
    rounding: Rounding = "nearest",
    min_depth: float = 0.0,
    out: np.ndarray | None = None,
) -> Projection:
    """:func:`project_points` that also returns, per pixel, the row of ``points`` that won it (``-1`` where
    none) and the counts of points dropped and kept, as a :class:`Projection`. Same arguments, same depth
    (written into ``out`` when given)."""
    depth, index, stats = _project(points, T_cam_from_points, camera, rounding, min_depth, out, True)
    assert index is not None  # the core returns the index whenever it is asked for one (with_index=True)
    return Projection(depth=depth, index=index, **stats)


def _project(points: object, T_cam_from_points: object, camera: object, rounding: object, min_depth: object,
             out: np.ndarray | None, with_index: bool) -> tuple[np.ndarray, np.ndarray | None, dict[str, int]]:
    pts = _points(points)
    T = as_transform(T_cam_from_points, "T_cam_from_points")
    _check_transform(T)
    cam = _camera(camera)
    r = _rounding(rounding)
    md = _min_depth(min_depth)
    if out is not None:
        if not isinstance(out, np.ndarray):
            raise TypeError(f"out: expected a NumPy array, got {type(out).__name__}")
        if out.dtype != np.float32:
            raise TypeError(f"out: dtype must be float32, got {out.dtype}")
        if out.shape != cam.shape:
            raise InvalidInputError(f"out: expected shape {cam.shape}, got {out.shape}")
        if not out.flags.c_contiguous or not out.flags.writeable:
            raise InvalidInputError("out: must be C-contiguous and writeable")
    return _core.project_points(pts, T, cam.as_tuple(), r, md, out, with_index)


def project_points_numpy(
    points: np.ndarray,
    T_cam_from_points: np.ndarray,
    camera: Pinhole,
    *,
    rounding: Rounding = "nearest",
    min_depth: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """The plain-NumPy reference of :func:`project_points` and :func:`project_points_full`: ``(depth float32,
    index int64)``.

    Same float64 expressions, written elementwise so that no matrix product reorders the sums, and the
    z-buffer as ``np.minimum.at``. Slow (unbuffered scatter), exact.
    """
    pts = _points(points)
    T = as_transform(T_cam_from_points, "T_cam_from_points")
    cam = _camera(camera)
    r = _rounding(rounding)
    md = _min_depth(min_depth)
    x = pts[:, 0].astype(np.float64)
    y = pts[:, 1].astype(np.float64)
    z = pts[:, 2].astype(np.float64)
    with np.errstate(all="ignore"):
        X = T[0, 0] * x + T[0, 1] * y + T[0, 2] * z + T[0, 3]
        Y = T[1, 0] * x + T[1, 1] * y + T[1, 2] * z + T[1, 3]
        Z = T[2, 0] * x + T[2, 1] * y + T[2, 2] * z + T[2, 3]
        ok = np.isfinite(X) & np.isfinite(Y) & np.isfinite(Z) & (Z > md)
        u = cam.fx * X / Z + cam.cx
        v = cam.fy * Y / Z + cam.cy
        if r == "nearest":
            col, row = np.floor(u + 0.5), np.floor(v + 0.5)
        elif r == "floor":
            col, row = np.floor(u), np.floor(v)
        else:
            col, row = np.round(u) - 1, np.round(v) - 1
        ok &= (col >= 0) & (col < cam.width) & (row >= 0) & (row < cam.height)
    i = np.nonzero(ok)[0]
    pix = row[i].astype(np.int64) * cam.width + col[i].astype(np.int64)
    zi = Z[i]
    zbuf = np.full(cam.width * cam.height, np.inf)
    np.minimum.at(zbuf, pix, zi)
    win = zi == zbuf[pix]
    n = len(pts)
    index = np.full(cam.width * cam.height, n, np.int64)
    np.minimum.at(index, pix[win], i[win])
    index[index == n] = -1
    depth = np.where(np.isinf(zbuf), 0.0, zbuf).astype(np.float32)
    return depth.reshape(cam.shape), index.reshape(cam.shape)

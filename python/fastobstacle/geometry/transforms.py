"""4×4 homogeneous transforms (SPEC §5): the one set of helpers every part of fastobstacle uses.

A transform ``T_a_from_b`` (a 4×4 float64 matrix, last row ``[0, 0, 0, 1]``) maps a point given in frame ``b``
to frame ``a``: ``v_a = T_a_from_b @ v_b`` with ``v`` homogeneous. Chains read right to left,
``T_cam_from_target = compose(T_cam_from_body, T_body_from_start, T_start_from_target)``.

- :func:`invert` inverts any invertible affine transform (a general 3×3 inverse, checked for singularity);
- :func:`invert_rigid` is the exact fast inverse ``[Rᵀ, −Rᵀt]`` of a rigid one, and checks that it is rigid;
- :func:`transform_points` applies a transform to ``(…, 3)`` points.
"""

from __future__ import annotations

import numpy as np

from fastobstacle._core import InvalidInputError

__all__ = ["RIGID_TOLERANCE", "as_transform", "compose", "homogeneous", "invert", "invert_rigid", "is_rigid",
           "transform_points"]

#: Largest ``|RᵀR − I|`` entry that :func:`invert_rigid` accepts as orthonormal (float64 rotations built from
#: angles or unit quaternions are within 1e-15; a scale of 1 + 1e-6 is not).
RIGID_TOLERANCE = 1e-9

_LAST_ROW = np.array([0.0, 0.0, 0.0, 1.0])


def as_transform(value: object, name: str, *, shape: tuple[int, int] = (4, 4)) -> np.ndarray:
    """``value`` as a finite float64 matrix of ``shape``, or a clear error."""
    try:
        M = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name}: expected a {shape[0]}×{shape[1]} matrix ({exc})") from None
    if M.dtype == object or not (np.issubdtype(M.dtype, np.floating) or np.issubdtype(M.dtype, np.integer)):
        raise TypeError(f"{name}: expected a numeric {shape[0]}×{shape[1]} matrix, got dtype {M.dtype}")
    if M.shape != shape:
        raise InvalidInputError(f"{name}: expected shape {shape}, got {M.shape}")
    M = np.ascontiguousarray(M, dtype=np.float64)
    if not np.isfinite(M).all():
        raise InvalidInputError(f"{name}: contains NaN or inf")
    return M


def _affine(T: object, name: str) -> np.ndarray:
    M = as_transform(T, name)
    if not np.array_equal(M[3], _LAST_ROW):
        raise InvalidInputError(f"{name}: last row must be [0, 0, 0, 1], got {M[3].tolist()}")
    return M


def homogeneous(R: object, t: object) -> np.ndarray:
    """The 4×4 transform ``[[R, t], [0, 1]]`` from a 3×3 matrix and a 3-vector."""
    Rm = as_transform(R, "R", shape=(3, 3))
    tv = np.asarray(t, dtype=np.float64).reshape(-1)
    if tv.shape != (3,):
        raise InvalidInputError(f"t: expected 3 values, got {tv.size}")
    if not np.isfinite(tv).all():
        raise InvalidInputError("t: contains NaN or inf")
    T = np.eye(4)
    T[:3, :3] = Rm
    T[:3, 3] = tv
    return T


def compose(*transforms: object) -> np.ndarray:
    """The product ``T₁ · T₂ · … · Tₙ`` of 4×4 transforms (float64), the rightmost applied first:
    ``compose(T_cam_from_body, T_body_from_start, T_start_from_target)`` is SPEC §5's chain. With no
    argument, the identity."""
    out = np.eye(4)
    for i, T in enumerate(transforms):
        out = out @ as_transform(T, f"transforms[{i}]")
    return out


def invert(T: object) -> np.ndarray:
    """The inverse of a rigid or affine 4×4 transform (last row ``[0, 0, 0, 1]``); singular ones are refused.
    For a transform known to be rigid, :func:`invert_rigid` is exact and checks that it is."""
    M = _affine(T, "T")
    R = M[:3, :3]
    if abs(np.linalg.det(R)) <= 1e-12 * float(np.abs(R).max()) ** 3:
        raise InvalidInputError("T: is singular")
    Ri = np.linalg.inv(R)
    out = np.eye(4)
    out[:3, :3] = Ri
    out[:3, 3] = -Ri @ M[:3, 3]
    return out


def is_rigid(T: object, *, tol: float = RIGID_TOLERANCE) -> bool:
    """Whether ``T`` is a finite 4×4 rigid transform: last row ``[0, 0, 0, 1]`` and ``R`` orthonormal
    (``|RᵀR − I| ≤ tol`` entry by entry)."""
    try:
        M = _affine(T, "T")
    except (TypeError, InvalidInputError):
        return False
    R = M[:3, :3]
    return bool(np.abs(R.T @ R - np.eye(3)).max() <= tol)


def invert_rigid(T: object, *, tol: float = RIGID_TOLERANCE) -> np.ndarray:
    """The inverse ``[[Rᵀ, −Rᵀt], [0, 1]]`` of a rigid transform (a rotation and a translation).

    Raises :class:`~fastobstacle.InvalidInputError` unless ``T`` is rigid: finite, last row ``[0, 0, 0, 1]``
    and ``R`` orthonormal within ``tol`` (``|RᵀR − I|`` entry by entry). A scaled or sheared matrix is refused
    rather than inverted wrongly; use :func:`invert` for those. (An orthonormal ``R`` with determinant −1, a
    reflection, is accepted: ``Rᵀ`` is its inverse too.)
    """
    M = _affine(T, "T")
    R = M[:3, :3]
    err = float(np.abs(R.T @ R - np.eye(3)).max())
    if not err <= tol:
        raise InvalidInputError(f"T: is not rigid (|RᵀR − I| = {err:.3g} > {tol:g}); use invert() for an affine transform")
    out = np.eye(4)
    out[:3, :3] = R.T
    out[:3, 3] = -R.T @ M[:3, 3]
    return out


def transform_points(T: object, points: object) -> np.ndarray:
    """``T`` (4×4 affine) applied to points of shape ``(…, 3)``: ``R · p + t`` for each, float64."""
    M = _affine(T, "T")
    p = np.asarray(points, dtype=np.float64)
    if p.ndim == 0 or p.shape[-1] != 3:
        raise InvalidInputError(f"points: expected shape (..., 3), got {p.shape}")
    return p @ M[:3, :3].T + M[:3, 3]

"""Pinhole cameras (SPEC §5); the 4×4 transforms they are used with are in :mod:`.transforms`.

Conventions used throughout fastobstacle:

- A transform ``T_a_from_b`` (a 4×4 float64 matrix, last row ``[0, 0, 0, 1]``) maps a point given in frame
  ``b`` to frame ``a``: ``v_a = T_a_from_b @ v_b`` with ``v`` homogeneous. Chains read right to left,
  ``T_cam_from_target = compose(T_cam_from_body, T_body_from_start, T_start_from_target)``.
- Camera frame = the optical frame: x right, y down, z forward (along the optical axis).
- Image coordinates: ``u = fx·X/Z + cx`` (column), ``v = fy·Y/Z + cy`` (row). Which pixel a coordinate
  falls in depends on the rounding convention of :func:`fastobstacle.project_points`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fastobstacle._validate import as_int, as_number
from fastobstacle._core import InvalidInputError
# The transform helpers live in .transforms; imported here too, where they were first defined.
from fastobstacle.geometry.transforms import as_transform, compose, homogeneous, invert  # noqa: F401


#: The Tello camera's horizontal field of view, degrees (SPEC §1 / §4): the default of every Tello camera here.
TELLO_HFOV_DEG = 82.6


@dataclass(frozen=True)
class Pinhole:
    """An ideal pinhole camera of ``width × height`` pixels (no distortion)."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    def __post_init__(self) -> None:
        for name in ("fx", "fy", "cx", "cy"):
            v = as_number(getattr(self, name), f"camera.{name}")
            if not math.isfinite(v):
                raise InvalidInputError(f"camera.{name}: must be finite, got {v}")
            object.__setattr__(self, name, v)
        for name in ("fx", "fy"):
            if getattr(self, name) <= 0:
                raise InvalidInputError(f"camera.{name}: must be > 0, got {getattr(self, name)}")
        for name in ("width", "height"):
            v = as_int(getattr(self, name), f"camera.{name}")
            if v < 1:
                raise InvalidInputError(f"camera.{name}: must be ≥ 1 (a zero-size camera sees nothing), got {v}")
            object.__setattr__(self, name, v)

    @classmethod
    def from_fov(cls, hfov_deg: float, width: int, height: int, *, cx: float | None = None,
                 cy: float | None = None) -> Pinhole:
        """The AirSim / thesis camera: square pixels, ``f = (W/2) / tan(hfov/2)``, ``cx = W/2``, ``cy = H/2``.

        ``cx = W/2`` puts the optical axis on the exact image centre under ``rounding="floor"`` (pixel ``c``
        covers ``u ∈ [c, c+1)``); under ``"nearest"`` (pixel centres at integers) the axis sits half a pixel
        right of and below the centre, as in AirSim's own projection. Pass ``cx``/``cy`` to override.
        """
        fov = as_number(hfov_deg, "hfov_deg")
        if not (0.0 < fov < 180.0):
            raise InvalidInputError(f"hfov_deg: must be in (0, 180) degrees, got {fov}")
        w = as_int(width, "width")
        h = as_int(height, "height")
        f = (w / 2.0) / math.tan(math.radians(fov) / 2.0)
        return cls(f, f, w / 2.0 if cx is None else cx, h / 2.0 if cy is None else cy, w, h)

    @classmethod
    def from_kitti_P(cls, P: object, width: int, height: int) -> Pinhole:
        """The intrinsics of a KITTI 3×4 projection matrix ``P = K·[I | t]`` (``fx = P[0,0]``, ``fy = P[1,1]``,
        ``cx = P[0,2]``, ``cy = P[1,2]``). The offset ``t`` (the stereo baseline of cameras 1–3) is not a
        camera property: :func:`kitti_P_offset` gives it as a 4×4 transform to put in the chain."""
        K, _ = _split_P(P)
        return cls(float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]), as_int(width, "width"),
                   as_int(height, "height"))

    @property
    def K(self) -> np.ndarray:
        """The 3×3 intrinsic matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def shape(self) -> tuple[int, int]:
        """``(height, width)``, the shape of the depth images it produces."""
        return (self.height, self.width)

    def as_tuple(self) -> tuple[float, float, float, float, int, int]:
        return (self.fx, self.fy, self.cx, self.cy, self.width, self.height)


def _split_P(P: object) -> tuple[np.ndarray, np.ndarray]:
    """``P = K·[I | t]`` → (K, t). Checks the zeros a KITTI rectified projection has."""
    M = as_transform(P, "P", shape=(3, 4))
    if M[0, 1] != 0 or M[1, 0] != 0 or M[2, 0] != 0 or M[2, 1] != 0 or M[2, 2] != 1:
        raise InvalidInputError(f"P: expected a rectified projection [[fx, 0, cx, a], [0, fy, cy, b], [0, 0, 1, c]], got {M.tolist()}")
    if M[0, 0] <= 0 or M[1, 1] <= 0:
        raise InvalidInputError(f"P: focal lengths must be > 0, got fx={M[0, 0]}, fy={M[1, 1]}")
    K = M[:, :3].copy()
    t = np.linalg.solve(K, M[:, 3])
    return K, t


def kitti_P_offset(P: object) -> np.ndarray:
    """The 4×4 translation ``[I | t]`` with ``P = K·[I | t]``, so that projecting ``offset @ X`` through
    ``Pinhole.from_kitti_P(P, …)`` is projecting ``X`` through ``P``."""
    _, t = _split_P(P)
    T = np.eye(4)
    T[:3, 3] = t
    return T

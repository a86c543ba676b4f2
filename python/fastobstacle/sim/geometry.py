"""The sim's frames, rotations and camera model (its 4×4 transforms are :mod:`fastobstacle.geometry.transforms`).

Conventions (the same as the rest of fastobstacle, SPEC §5):

- ``T_a_from_b`` is a 4×4 float64 homogeneous matrix mapping a point in frame ``b`` to frame ``a``:
  ``v_a = T_a_from_b @ v_b``.
- World: MuJoCo's, z up. A room spans x ∈ [0, length] (the long axis), y ∈ [−width/2, width/2], z ∈ [0, height].
- Body (the ego drone, the target drone, the LiDAR): x forward, y left, z up.
- Camera = the optical frame: x right, y down, z forward. MuJoCo's own camera frame (x right, y up, looking
  down −z) is ``T_mjcam_from_optical = diag(1, −1, −1)`` away from it.
- Image coordinates: ``u = fx·X/Z + cx`` (column), ``v = fy·Y/Z + cy`` (row), with pixel ``(row, col)``
  covering ``u ∈ [col, col + 1)``, ``v ∈ [row, row + 1)``: its centre is at ``(col + 0.5, row + 0.5)``.
  A centred camera therefore has ``cx = W/2``, ``cy = H/2`` — what OpenGL renders, what
  ``Pinhole.from_fov`` gives, and what ``rounding="floor"`` of ``fastobstacle.project_points`` matches.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from fastobstacle._validate import as_int, as_number
from fastobstacle._core import InvalidInputError
from fastobstacle.geometry.camera import TELLO_HFOV_DEG, Pinhole

#: MuJoCo camera frame from the optical frame (flip y and z).
T_MJCAM_FROM_OPTICAL = np.diag([1.0, -1.0, -1.0, 1.0])
#: Body frame (x forward, y left, z up) from the optical frame of a forward-looking camera.
R_BODY_FROM_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def rot_z(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_y(pitch: float) -> np.ndarray:
    c, s = math.cos(pitch), math.sin(pitch)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_x(roll: float) -> np.ndarray:
    c, s = math.cos(roll), math.sin(roll)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rpy_matrix(roll: float = 0.0, pitch: float = 0.0, yaw: float = 0.0) -> np.ndarray:
    """Rotation of a body with the given roll, pitch and yaw (z-y-x order, radians; positive pitch tilts
    the nose down, as in aviation, because the body's y axis points left)."""
    return rot_z(yaw) @ rot_y(pitch) @ rot_x(roll)


def quat_from_matrix(R: np.ndarray) -> np.ndarray:
    """MuJoCo's (w, x, y, z) unit quaternion of a rotation matrix."""
    import mujoco

    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=np.float64).ravel())
    return q


@dataclass(frozen=True)
class CameraConfig:
    """A pinhole camera (no distortion), by default the Tello's: 82.6° horizontal field of view, square pixels,
    principal point at the image centre. Give ``fx``, ``fy``, ``cx``, ``cy`` (pixels, the module's
    convention) for any other intrinsics; unset ones follow from ``hfov_deg``.

    MuJoCo renders the frustum these define exactly: a centred square-pixel camera becomes a ``fovy``, any other
    one a ``sensorsize``/``focal``/``principal`` camera (checked against ``mj_ray`` in the tests).
    """

    width: int = 320
    height: int = 240
    hfov_deg: float = TELLO_HFOV_DEG
    fx: float | None = None
    fy: float | None = None
    cx: float | None = None
    cy: float | None = None
    #: Near and far clip planes in metres: nearer surfaces are cut away, farther ones are not drawn.
    znear: float = 0.02
    zfar: float = 60.0

    def __post_init__(self) -> None:
        for name in ("width", "height"):
            v = as_int(getattr(self, name), f"camera.{name}")
            if not 1 <= v <= 4096:
                raise InvalidInputError(f"camera.{name}: must be in 1..4096 pixels, got {v}")
            object.__setattr__(self, name, v)
        fov = as_number(self.hfov_deg, "camera.hfov_deg")
        if not 0.0 < fov < 180.0:
            raise InvalidInputError(f"camera.hfov_deg: must be in (0, 180) degrees, got {fov}")
        for name in ("fx", "fy", "cx", "cy"):
            v = getattr(self, name)
            if v is not None:
                object.__setattr__(self, name, as_number(v, f"camera.{name}"))
        zn, zf = as_number(self.znear, "camera.znear"), as_number(self.zfar, "camera.zfar")
        if not (0.0 < zn < zf and math.isfinite(zf)):
            raise InvalidInputError(f"camera.znear/zfar: need 0 < znear < zfar < inf, got {zn}, {zf}")
        self._pinhole  # noqa: B018  (builds and so checks the intrinsics now)

    @cached_property
    def _pinhole(self) -> Pinhole:
        # The intrinsics are a geometry.Pinhole's (which checks them): from_fov's, with any given value instead.
        base = Pinhole.from_fov(self.hfov_deg, self.width, self.height)
        fx = base.fx if self.fx is None else self.fx
        fy = fx if self.fy is None else self.fy
        cx = base.cx if self.cx is None else self.cx
        cy = base.cy if self.cy is None else self.cy
        return Pinhole(fx, fy, cx, cy, self.width, self.height)

    @classmethod
    def from_intrinsics(cls, fx: float, fy: float, cx: float, cy: float, width: int, height: int,
                        **kw: float) -> CameraConfig:
        return cls(width=width, height=height, fx=fx, fy=fy, cx=cx, cy=cy, **kw)

    @property
    def intrinsics(self) -> tuple[float, float, float, float]:
        """``(fx, fy, cx, cy)`` in pixels."""
        p = self._pinhole
        return p.fx, p.fy, p.cx, p.cy

    @property
    def K(self) -> np.ndarray:
        return self._pinhole.K

    @property
    def shape(self) -> tuple[int, int]:
        return self.height, self.width

    @property
    def is_centred_square(self) -> bool:
        fx, fy, cx, cy = self.intrinsics
        return fx == fy and cx == self.width / 2.0 and cy == self.height / 2.0

    @property
    def fovy_deg(self) -> float:
        """MuJoCo's vertical field of view of the centred square-pixel camera."""
        _, fy, _, _ = self.intrinsics
        return math.degrees(2.0 * math.atan((self.height / 2.0) / fy))

    def mjcf_attributes(self) -> str:
        """The ``<camera>`` attributes that make MuJoCo render exactly these intrinsics."""
        if self.is_centred_square:
            return f'fovy="{self.fovy_deg!r}"'
        fx, fy, cx, cy = self.intrinsics
        # Any pixel pitch works: MuJoCo only uses ratios. Its principal offset is measured from the sensor
        # centre with the opposite sign of the optical-frame offset (found against mj_ray, see the tests).
        p = 1e-3
        return (f'resolution="{self.width} {self.height}" sensorsize="{self.width * p!r} {self.height * p!r}" '
                f'focal="{fx * p!r} {fy * p!r}" principal="{(self.width / 2 - cx) * p!r} {(self.height / 2 - cy) * p!r}"')

    def pixel_rays(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """Optical-frame directions with unit z through the centres of the given pixels, (N, 3)."""
        fx, fy, cx, cy = self.intrinsics
        r = np.asarray(rows, dtype=np.float64)
        c = np.asarray(cols, dtype=np.float64)
        return np.stack([(c + 0.5 - cx) / fx, (r + 0.5 - cy) / fy, np.ones_like(c)], axis=-1)

    def project(self, points_optical: np.ndarray) -> np.ndarray:
        """(N, 2) image coordinates ``(u, v)`` of optical-frame points (no check of Z > 0)."""
        fx, fy, cx, cy = self.intrinsics
        p = np.asarray(points_optical, dtype=np.float64)
        return np.stack([fx * p[:, 0] / p[:, 2] + cx, fy * p[:, 1] / p[:, 2] + cy], axis=-1)

    def pinhole(self) -> Pinhole:
        """The same camera as a :class:`fastobstacle.Pinhole` (for :func:`fastobstacle.project_points`, with
        ``rounding="floor"``: this module's pixel convention)."""
        return self._pinhole

    @classmethod
    def from_pinhole(cls, camera: Pinhole, **kw: float) -> CameraConfig:
        """A sim camera with the intrinsics of a :class:`fastobstacle.Pinhole` (same pixel convention)."""
        if not isinstance(camera, Pinhole):
            raise TypeError(f"camera: expected a fastobstacle.Pinhole, got {type(camera).__name__}")
        return cls.from_intrinsics(camera.fx, camera.fy, camera.cx, camera.cy, camera.width, camera.height, **kw)

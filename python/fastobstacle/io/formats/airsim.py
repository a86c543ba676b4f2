"""AirSim LiDAR: ``client.getLidarData()`` responses (SPEC §5).

A response holds ``point_cloud`` — a flat list ``[x0, y0, z0, x1, y1, z1, …]`` in metres, NED (x north /
forward, y east / right, z down) — and ``pose``, the LiDAR's pose in the vehicle-inertial (world NED) frame:
``position`` (x, y, z) and ``orientation`` as a quaternion (w, x, y, z). With AirSim's default
``"DataFrame": "VehicleInertialFrame"`` the points are in that world frame; with ``"SensorLocalFrame"`` they
are in the sensor's own frame, and the pose maps them to the world.

AirSim's bodies and cameras use the same axes as NED (x forward, y right, z down). The optical frame that
``project_points`` wants has x right, y down, z forward: ``x_cv = y``, ``y_cv = z``, ``z_cv = x``
(:data:`T_OPTICAL_FROM_NED`). The whole chain, camera pose ``C`` (from ``simGetCameraInfo(...).pose``)::

    T_cam_from_points = T_OPTICAL_FROM_NED · C⁻¹ · L      (L = lidar pose if SensorLocalFrame, else I)

which is SPEC §5's ``T_cam←body · T_body←start · T_start←target`` with the frames named for AirSim.
There is no AirSim file format; :func:`read_airsim_lidar` reads a JSON dump of the response's fields.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import SupportsInt, cast

import numpy as np

from fastobstacle._core import InvalidInputError
from fastobstacle.geometry.transforms import compose, homogeneous, invert_rigid

T_OPTICAL_FROM_NED = np.array(
    [[0.0, 1.0, 0.0, 0.0],   # x_cv = y (right)
     [0.0, 0.0, 1.0, 0.0],   # y_cv = z (down)
     [1.0, 0.0, 0.0, 0.0],   # z_cv = x (forward)
     [0.0, 0.0, 0.0, 1.0]]
)
T_OPTICAL_FROM_NED.setflags(write=False)

DATA_FRAMES = ("VehicleInertialFrame", "SensorLocalFrame")


def _field(obj: object, name: str) -> object:
    """``obj.name`` or ``obj[name]`` (msgpack responses are objects; JSON dumps are dicts)."""
    if isinstance(obj, Mapping):
        if name not in obj:
            raise InvalidInputError(f"AirSim response: missing field {name!r}")
        return obj[name]
    if not hasattr(obj, name):
        raise InvalidInputError(f"AirSim response: missing field {name!r}")
    return getattr(obj, name)


def _num(obj: object, name: str) -> float:
    v = _field(obj, name)
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
        raise TypeError(f"AirSim response: {name} must be a number, got {v!r}")
    if not math.isfinite(float(v)):
        raise InvalidInputError(f"AirSim response: {name} is not finite ({v})")
    return float(v)


def quaternion_matrix(w: float, x: float, y: float, z: float) -> np.ndarray:
    """Rotation matrix of the quaternion ``(w, x, y, z)`` (normalised first): ``v_world = R · v_body``."""
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if not (math.isfinite(n) and n > 1e-12):
        raise InvalidInputError(f"orientation: quaternion ({w}, {x}, {y}, {z}) has no direction")
    w, x, y, z = w / n, x / n, y / n, z / n
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


@dataclass(frozen=True)
class Pose:
    """An AirSim pose: position (x, y, z) in NED metres and orientation quaternion (w, x, y, z)."""

    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    orientation: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)

    @classmethod
    def from_airsim(cls, pose: object) -> Pose:
        """From an ``airsim.Pose`` (``position.x_val`` …, ``orientation.w_val`` …) or its dict form."""
        p, q = _field(pose, "position"), _field(pose, "orientation")
        return cls((_num(p, "x_val"), _num(p, "y_val"), _num(p, "z_val")),
                   (_num(q, "w_val"), _num(q, "x_val"), _num(q, "y_val"), _num(q, "z_val")))

    def matrix(self) -> np.ndarray:
        """4×4 ``T_world_from_body``: body (or sensor, or camera) coordinates → world NED."""
        return homogeneous(quaternion_matrix(*self.orientation), self.position)


def lidar_points(point_cloud: Sequence[float] | np.ndarray) -> np.ndarray:
    """``point_cloud`` (flat x, y, z list) → (N, 3) float32. AirSim sends ``[0.0]`` when it has no points;
    that, and an empty list, give (0, 3)."""
    flat = np.asarray(point_cloud, dtype=np.float64).reshape(-1)
    if flat.size in (0, 1):
        return np.zeros((0, 3), np.float32)
    if flat.size % 3:
        raise InvalidInputError(f"point_cloud: {flat.size} values is not a multiple of 3 (x, y, z per point)")
    return flat.reshape(-1, 3).astype(np.float32)


@dataclass(frozen=True)
class AirSimLidar:
    """One ``getLidarData`` response: points (N, 3) float32 NED, the LiDAR pose, time stamp, data frame."""

    points: np.ndarray
    pose: Pose
    time_stamp: int = 0
    data_frame: str = "VehicleInertialFrame"

    def __post_init__(self) -> None:
        if self.data_frame not in DATA_FRAMES:
            raise InvalidInputError(f"data_frame: expected one of {DATA_FRAMES}, got {self.data_frame!r}")

    @classmethod
    def from_response(cls, data: object, *, data_frame: str = "VehicleInertialFrame") -> AirSimLidar:
        """From an ``airsim.LidarData`` or a dict with its fields (``point_cloud``, ``pose``, ``time_stamp``)."""
        ts = _field(data, "time_stamp") if (isinstance(data, Mapping) and "time_stamp" in data) or hasattr(data, "time_stamp") else 0
        # lidar_points (np.asarray to float64) and int() refuse what is not a list of numbers or an integer.
        points = lidar_points(cast("Sequence[float] | np.ndarray", _field(data, "point_cloud")))
        return cls(points, Pose.from_airsim(_field(data, "pose")), int(cast("SupportsInt | str", ts)), data_frame)

    def T_world_from_points(self) -> np.ndarray:
        return self.pose.matrix() if self.data_frame == "SensorLocalFrame" else np.eye(4)

    def T_cam_from_points(self, camera_pose: Pose) -> np.ndarray:
        """4×4 chain into the optical frame of the camera at ``camera_pose`` (world NED):
        ``T_OPTICAL_FROM_NED · camera_pose⁻¹ · T_world_from_points``."""
        if not isinstance(camera_pose, Pose):
            raise TypeError(f"camera_pose: expected a fastobstacle.io.formats.Pose, got {type(camera_pose).__name__}")
        return compose(T_OPTICAL_FROM_NED, invert_rigid(camera_pose.matrix()), self.T_world_from_points())


def read_airsim_lidar(path: str | os.PathLike, *, data_frame: str | None = None) -> AirSimLidar:
    """Reads a JSON dump of a ``getLidarData`` response::

        {"point_cloud": [x, y, z, ...], "time_stamp": 0,
         "pose": {"position": {"x_val": .., "y_val": .., "z_val": ..},
                  "orientation": {"w_val": .., "x_val": .., "y_val": .., "z_val": ..}},
         "data_frame": "VehicleInertialFrame"}          # optional; the keyword overrides it
    """
    with open(path, encoding="utf-8") as fh:
        try:
            data = json.load(fh)
        except json.JSONDecodeError as exc:
            raise InvalidInputError(f"{path}: not a JSON AirSim LiDAR dump ({exc})") from None
    if not isinstance(data, dict):
        raise InvalidInputError(f"{path}: expected a JSON object")
    frame = data_frame or data.get("data_frame", "VehicleInertialFrame")
    return AirSimLidar.from_response(data, data_frame=frame)

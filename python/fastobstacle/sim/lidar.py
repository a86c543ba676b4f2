"""A spinning multi-beam LiDAR, ray-cast with ``mujoco.mj_multiRay``.

The sensor frame is x forward, y left, z up (as Velodyne and Ouster drivers give points). Beam ``(ring,
column)`` has elevation ``vfov[0] + ring·(vfov[1] − vfov[0])/(channels − 1)`` (ring 0 lowest) and azimuth
``hfov/2 − column·hfov/horizontal`` (column 0 at the left end, sweeping clockwise seen from above like a
spinning head; for a full 360° turn column 0 looks straight back). All rays of one scan leave the same point
at the same instant (no motion distortion).

Noise and dropout: the measured range is ``true range + N(0, range_noise_std)``; each return is dropped with
probability ``dropout``; returns beyond ``max_range`` or nearer than ``min_range`` are absent. The random
draws come from the ``rng`` given to :meth:`Lidar.scan`, so a seeded generator gives the same scan twice.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fastobstacle.sim import _gl  # noqa: F401

import mujoco  # noqa: E402

from fastobstacle._validate import as_int, as_number  # noqa: E402
from fastobstacle._core import InvalidInputError  # noqa: E402
from fastobstacle.sim.world import GLASS_GROUP, Poses, World  # noqa: E402

_PRESETS = {
    # (channels, columns): vertical field of view of a common sensor with that beam count
    "16x900": (16, 900, (-15.0, 15.0)),      # Velodyne VLP-16 at 10 Hz
    "32x1024": (32, 1024, (-22.5, 22.5)),    # Ouster OS1-32 (45°)
    "64x2048": (64, 2048, (-16.6, 16.6)),    # Ouster OS1-64 gen 1 (33.2°)
}


@dataclass(frozen=True)
class LidarConfig:
    """Beam pattern and error model. :meth:`preset` gives the patterns ``"16x900"``, ``"32x1024"``,
    ``"64x2048"``."""

    channels: int = 16
    horizontal: int = 900
    #: (lowest, highest) beam elevation in degrees.
    vfov: tuple[float, float] = (-15.0, 15.0)
    #: Horizontal field of view in degrees, centred on the sensor's x axis (360 = a full turn).
    hfov: float = 360.0
    min_range: float = 0.1
    max_range: float = 100.0
    #: Standard deviation of the range noise, metres.
    range_noise_std: float = 0.0
    #: Probability that a return is lost.
    dropout: float = 0.0
    #: Whether window panes (glass) reflect the beams. Off by default: clear glass passes most LiDAR light.
    see_glass: bool = False

    def __post_init__(self) -> None:
        for name in ("channels", "horizontal"):
            v = as_int(getattr(self, name), f"lidar.{name}")
            if not 1 <= v <= 8192:
                raise InvalidInputError(f"lidar.{name}: must be in 1..8192, got {v}")
            object.__setattr__(self, name, v)
        try:
            lo, hi = (float(x) for x in self.vfov)
        except (TypeError, ValueError):
            raise TypeError(f"lidar.vfov: expected (lowest, highest) degrees, got {self.vfov!r}") from None
        if not (-90.0 <= lo <= hi <= 90.0) or (self.channels > 1 and lo == hi):
            raise InvalidInputError(f"lidar.vfov: need −90 ≤ lowest < highest ≤ 90 degrees, got {self.vfov!r}")
        object.__setattr__(self, "vfov", (lo, hi))
        hf = as_number(self.hfov, "lidar.hfov")
        if not 0.0 < hf <= 360.0:
            raise InvalidInputError(f"lidar.hfov: must be in (0, 360] degrees, got {hf}")
        mn, mx = as_number(self.min_range, "lidar.min_range"), as_number(self.max_range, "lidar.max_range")
        if not (0.0 <= mn < mx and math.isfinite(mx)):
            raise InvalidInputError(f"lidar.min_range/max_range: need 0 ≤ min < max < inf, got {mn}, {mx}")
        if not (math.isfinite(as_number(self.range_noise_std, "lidar.range_noise_std")) and self.range_noise_std >= 0):
            raise InvalidInputError(f"lidar.range_noise_std: must be finite and ≥ 0, got {self.range_noise_std}")
        if not 0.0 <= as_number(self.dropout, "lidar.dropout") < 1.0:
            raise InvalidInputError(f"lidar.dropout: must be in [0, 1), got {self.dropout}")

    @classmethod
    def preset(cls, pattern: str, **kw: object) -> LidarConfig:
        if pattern not in _PRESETS:
            raise InvalidInputError(f"pattern: expected one of {sorted(_PRESETS)}, got {pattern!r}")
        ch, hz, vfov = _PRESETS[pattern]
        return cls(channels=ch, horizontal=hz, vfov=vfov, **kw)  # type: ignore[arg-type]

    @property
    def n_rays(self) -> int:
        return self.channels * self.horizontal

    def angles(self) -> tuple[np.ndarray, np.ndarray]:
        """(elevation per ring, azimuth per column) in radians."""
        lo, hi = self.vfov
        elev = np.radians(np.linspace(lo, hi, self.channels)) if self.channels > 1 else np.radians([lo])
        step = self.hfov / self.horizontal
        # A full turn must not repeat its first column at the end; a partial fan spans its whole width.
        if self.hfov < 360.0 and self.horizontal > 1:
            step = self.hfov / (self.horizontal - 1)
        az = np.radians(self.hfov / 2.0 - step * np.arange(self.horizontal))
        return elev, az

    def directions(self) -> np.ndarray:
        """(channels, horizontal, 3) unit beam directions in the sensor frame."""
        elev, az = self.angles()
        ce, se = np.cos(elev)[:, None], np.sin(elev)[:, None]
        return np.stack([ce * np.cos(az)[None, :], ce * np.sin(az)[None, :], np.broadcast_to(se, (len(elev), len(az)))], axis=-1)


@dataclass(frozen=True, eq=False)
class LidarScan:
    """One scan. ``points``: (N, 3) float32, the returns in the sensor frame (metres). ``ring``/``column``:
    (N,) the beam of each point; ``geom``: (N,) MuJoCo geom id hit. ``ranges``: (channels, horizontal)
    float32 measured range per beam, 0 where there was no return. ``poses``: the frame's poses
    (``T_world_from_lidar``, ``T_camera_from_lidar``, …)."""

    points: np.ndarray
    ring: np.ndarray
    column: np.ndarray
    geom: np.ndarray
    ranges: np.ndarray
    poses: Poses
    time: float

    def points_in(self, T_frame_from_lidar: np.ndarray) -> np.ndarray:
        """The points moved into another frame, float64 (N, 3)."""
        T = np.asarray(T_frame_from_lidar, dtype=np.float64)
        return self.points.astype(np.float64) @ T[:3, :3].T + T[:3, 3]


class Lidar:
    """A LiDAR mounted on a :class:`World`'s ego drone (at the world's ``lidar_offset``)."""

    def __init__(self, world: World, config: LidarConfig | None = None) -> None:
        if not isinstance(world, World):
            raise TypeError(f"world: expected a fastobstacle.sim.World, got {type(world).__name__}")
        config = LidarConfig() if config is None else config
        if not isinstance(config, LidarConfig):
            raise TypeError(f"config: expected a LidarConfig, got {type(config).__name__}")
        self.world, self.config = world, config
        self._dirs = config.directions().reshape(-1, 3)
        self._geomid = np.empty(config.n_rays, np.int32)
        self._dist = np.empty(config.n_rays, np.float64)
        self._groups = np.ones(6, np.uint8)
        if not config.see_glass:
            self._groups[GLASS_GROUP] = 0

    def scan(self, rng: np.random.Generator | None = None) -> LidarScan:
        """Casts every beam from the sensor's current pose. ``rng`` draws noise and dropout (needed when
        either is non-zero)."""
        cfg, w = self.config, self.world
        poses = w.poses()
        T = poses.T_world_from_lidar
        vec_world = np.ascontiguousarray(self._dirs @ T[:3, :3].T).ravel()
        mujoco.mj_multiRay(w.model, w.data, np.ascontiguousarray(T[:3, 3]), vec_world, self._groups, 1,
                           w.ego_body, self._geomid, self._dist, None, cfg.n_rays, cfg.max_range)
        dist = self._dist.copy()
        hit = (dist >= 0) & (self._geomid >= 0)
        if cfg.range_noise_std > 0 or cfg.dropout > 0:
            if rng is None:
                raise InvalidInputError("rng: a LiDAR with noise or dropout needs a numpy Generator to scan")
            if cfg.range_noise_std > 0:
                dist = dist + rng.normal(0.0, cfg.range_noise_std, size=dist.shape)
            if cfg.dropout > 0:
                hit &= rng.random(dist.shape) >= cfg.dropout
        hit &= (dist >= cfg.min_range) & (dist <= cfg.max_range)
        idx = np.flatnonzero(hit)
        points = (self._dirs[idx] * dist[idx, None]).astype(np.float32)
        ranges = np.where(hit, dist, 0.0).astype(np.float32).reshape(cfg.channels, cfg.horizontal)
        ring, column = np.divmod(idx, cfg.horizontal)
        return LidarScan(points, ring.astype(np.int32), column.astype(np.int32), self._geomid[idx].copy(),
                         ranges, poses, w.time)

"""Ground truth from the simulator's geometry.

- :func:`target_box`: the target drone's 2-D box, by projecting the 8 corners of its 0.6 × 1.0 × 0.3 m box
  into the image (the thesis's method, SPEC §5), with its visibility counted in the segmentation render.
- :func:`corridor`: whether an obstacle lies in the drone's forward corridor within a given distance, by
  exact intersection tests of the corridor box with every obstacle geom (boxes: separating-axis test;
  upright cylinders: circle against rectangle plus height overlap).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from fastobstacle.sim import _gl  # noqa: F401

import mujoco  # noqa: E402

from fastobstacle._core import InvalidInputError  # noqa: E402
from fastobstacle.geometry.transforms import transform_points  # noqa: E402
from fastobstacle.sim.geometry import rot_z  # noqa: E402
from fastobstacle.sim.scene import TARGET_BOX  # noqa: E402
from fastobstacle.sim.world import Frame, World  # noqa: E402


@dataclass(frozen=True)
class TargetLabel:
    """The target in one frame. ``box`` = (x0, y0, x1, y1) pixel edges clipped to the image (``None`` when
    the projected box misses the image or a corner lies behind the camera); ``box_full`` unclipped.
    ``visible_pixels``: target pixels in the segmentation. ``visible``: ``box`` exists and at least
    ``min_pixels`` target pixels are seen. ``distance``: camera centre to target centre, metres."""

    name: str
    box: tuple[float, float, float, float] | None
    box_full: tuple[float, float, float, float] | None
    visible_pixels: int
    visible: bool
    truncated: bool
    distance: float

    def yolo(self, width: int, height: int, class_id: int = 0) -> str | None:
        """The YOLO text line ``class cx cy w h`` (normalised to the image), or ``None`` if not visible."""
        if not self.visible or self.box is None:
            return None
        x0, y0, x1, y1 = self.box
        return (f"{class_id} {(x0 + x1) / 2 / width:.6f} {(y0 + y1) / 2 / height:.6f} "
                f"{(x1 - x0) / width:.6f} {(y1 - y0) / height:.6f}")

    def to_dict(self) -> dict:
        return asdict(self)


def box_corners(size: tuple[float, float, float] = TARGET_BOX) -> np.ndarray:
    """(8, 3) corners of a box of full extents ``size`` centred at the origin."""
    h = np.asarray(size, dtype=np.float64) / 2
    return np.array([[sx * h[0], sy * h[1], sz * h[2]] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])


def target_box(world: World, frame: Frame, name: str = "target", *, size: tuple[float, float, float] = TARGET_BOX,
               min_pixels: int = 10) -> TargetLabel:
    """The 2-D box of obstacle ``name`` in ``frame`` (render it with ``segmentation=True`` for visibility).

    The target's pose is read from ``world`` as it is now: call this before moving anything after the render."""
    if name not in world.obstacle_geoms:
        raise InvalidInputError(f"name: no obstacle {name!r} in this world")
    cam = world.camera
    T_cam_from_target = frame.poses.T_camera_from_world @ world.body_pose(name)
    corners = transform_points(T_cam_from_target, box_corners(size))
    distance = float(np.linalg.norm(T_cam_from_target[:3, 3]))
    pixels = 0
    if frame.geom is not None:
        pixels = int(np.isin(frame.geom, world.obstacle_geoms[name]).sum())
    if np.any(corners[:, 2] <= cam.znear):
        # A corner behind (or at) the camera: a pinhole projection of the box has no meaning.
        return TargetLabel(name, None, None, pixels, False, True, distance)
    uv = cam.project(corners)
    full = (float(uv[:, 0].min()), float(uv[:, 1].min()), float(uv[:, 0].max()), float(uv[:, 1].max()))
    x0, y0 = max(full[0], 0.0), max(full[1], 0.0)
    x1, y1 = min(full[2], float(cam.width)), min(full[3], float(cam.height))
    if x1 <= x0 or y1 <= y0:
        return TargetLabel(name, None, full, pixels, False, True, distance)
    truncated = (x0, y0, x1, y1) != full
    return TargetLabel(name, (x0, y0, x1, y1), full, pixels, pixels >= min_pixels, truncated, distance)


# ------------------------------------------------------------------------------------------------ corridor

@dataclass(frozen=True)
class CorridorLabel:
    """Is anything in the corridor ahead? ``nearest``: how far ahead (metres along the heading) the first
    obstacle enters the corridor, ``None`` if none does within ``distance``. ``obstacles``/``categories``:
    the obstacles (by name) and categories of geometry inside it."""

    obstacle: bool
    nearest: float | None
    obstacles: tuple[str, ...]
    categories: tuple[str, ...]
    distance: float

    def to_dict(self) -> dict:
        return asdict(self)


def _obb_overlap(c1: np.ndarray, R1: np.ndarray, h1: np.ndarray, c2: np.ndarray, R2: np.ndarray, h2: np.ndarray) -> bool:
    """Separating-axis test of two oriented boxes (centres, rotation columns = box axes, half extents).
    Boxes that only touch count as overlapping."""
    R = R1.T @ R2
    t = R1.T @ (c2 - c1)
    # The small constant keeps near-parallel edge axes from creating false separations (the standard fix).
    A = np.abs(R) + 1e-9
    for i in range(3):
        if abs(t[i]) > h1[i] + h2 @ A[i]:
            return False
    for j in range(3):
        if abs(t @ R[:, j]) > h1 @ A[:, j] + h2[j]:
            return False
    for i in range(3):
        for j in range(3):
            i1, i2 = (i + 1) % 3, (i + 2) % 3
            j1, j2 = (j + 1) % 3, (j + 2) % 3
            ra = h1[i1] * A[i2, j] + h1[i2] * A[i1, j]
            rb = h2[j1] * A[i, j2] + h2[j2] * A[i, j1]
            if abs(t[i2] * R[i1, j] - t[i1] * R[i2, j]) > ra + rb:
                return False
    return True


def _cylinder_overlap(c_box: np.ndarray, R_box: np.ndarray, h_box: np.ndarray, c: np.ndarray, R: np.ndarray,
                      radius: float, half_height: float) -> bool:
    """An upright corridor box (its z axis vertical) against a cylinder. Exact when the cylinder is upright
    too; otherwise the cylinder's bounding box is tested (conservative)."""
    if abs(R[2, 2]) < 1 - 1e-9:
        return _obb_overlap(c_box, R_box, h_box, c, R, np.array([radius, radius, half_height]))
    local = R_box.T @ (c - c_box)
    if abs(local[2]) > h_box[2] + half_height:
        return False
    dx = max(abs(local[0]) - h_box[0], 0.0)
    dy = max(abs(local[1]) - h_box[1], 0.0)
    return dx * dx + dy * dy <= radius * radius


def corridor(world: World, distance: float = 1.5, *, width: float = 0.6, height: float = 0.4,
             start: float = 0.0) -> CorridorLabel:
    """Tests the ego drone's forward corridor: the box ``x ∈ [start, distance]`` ahead, ``width`` wide and
    ``height`` high, centred on the drone, along its heading (yaw only: the corridor is the path, not the
    tilted body). Every obstacle geom counts (walls, doors, window panes, boxes, furniture, movers, the
    target); floor and ceiling do not."""
    for name, v in (("distance", distance), ("width", width), ("height", height)):
        if not (math.isfinite(v) and v > 0):
            raise InvalidInputError(f"{name}: must be finite and > 0, got {v}")
    if not 0 <= start < distance:
        raise InvalidInputError(f"start: must be in [0, distance), got {start}")
    T_body = world.body_pose("ego")
    heading = math.atan2(T_body[1, 0], T_body[0, 0])
    Rc = rot_z(heading)
    origin = T_body[:3, 3]
    m, d = world.model, world.data

    geoms = [g for g in range(m.ngeom) if world.is_obstacle_geom(g)]

    def hits(g: int, far: float) -> bool:
        half = np.array([(far - start) / 2, width / 2, height / 2])
        centre = origin + Rc[:, 0] * (start + far) / 2
        R = d.geom_xmat[g].reshape(3, 3)
        c = d.geom_xpos[g]
        size = m.geom_size[g]
        if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:
            return _obb_overlap(centre, Rc, half, c, R, size.copy())
        if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_CYLINDER:
            return _cylinder_overlap(centre, Rc, half, c, R, float(size[0]), float(size[1]))
        # Other shapes do not occur in built scenes; use MuJoCo's bounding sphere, conservatively.
        r = float(m.geom_rbound[g])
        return _obb_overlap(centre, Rc, half, c, np.eye(3), np.array([r, r, r]))

    inside = [g for g in geoms if hits(g, distance)]
    nearest = None
    for g in inside:
        # Shrink the corridor until the geom just leaves it: the entry distance, to 1 mm.
        lo, hi = start, distance
        if hits(g, start + 1e-6):
            hi = start
        else:
            while hi - lo > 1e-3:
                mid = (lo + hi) / 2
                lo, hi = (lo, mid) if hits(g, mid) else (mid, hi)
        nearest = hi if nearest is None else min(nearest, hi)
    names = tuple(sorted({world.geom_records[g].obstacle for g in inside}))  # type: ignore[union-attr]
    cats = tuple(sorted({world.geom_records[g].category for g in inside}))  # type: ignore[union-attr]
    return CorridorLabel(bool(inside), nearest, names, cats, float(distance))

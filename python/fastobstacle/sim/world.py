"""A compiled scene you can move things in and look at: :class:`World`.

One MuJoCo model per scene; the ego drone and every moving obstacle are mocap bodies, so nothing is
integrated: a frame is "put everything where it is at time t, then look". Rendering is one OpenGL pass for
RGB and depth together (colour and depth buffers read back from the same draw), plus a second pass for
segmentation when asked for.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from fastobstacle.sim import _gl  # noqa: F401  (chooses MUJOCO_GL before mujoco is imported)

import mujoco  # noqa: E402

from fastobstacle._core import InvalidInputError  # noqa: E402
from fastobstacle.geometry.transforms import homogeneous, invert_rigid
from fastobstacle.sim.geometry import R_BODY_FROM_OPTICAL, T_MJCAM_FROM_OPTICAL, CameraConfig, quat_from_matrix, rpy_matrix
from fastobstacle.sim.scene import NON_OBSTACLES, GeomRecord, Scene, build_mjcf  # noqa: E402

log = logging.getLogger("fastobstacle.sim")

#: Geom group of window panes: drawn in RGB and depth, left out of segmentation (so a target behind glass
#: still counts as seen) and, unless asked for, out of LiDAR returns (clear glass passes most LiDAR light).
GLASS_GROUP = 1


@dataclass(frozen=True, eq=False)
class Poses:
    """Every pose of one frame as 4×4 float64 transforms ``T_a_from_b`` (see :mod:`.geometry`).

    ``camera`` is the optical frame (x right, y down, z forward); ``body`` and ``lidar`` are x forward,
    y left, z up."""

    T_world_from_body: np.ndarray
    T_body_from_camera: np.ndarray
    T_body_from_lidar: np.ndarray

    @property
    def T_world_from_camera(self) -> np.ndarray:
        return self.T_world_from_body @ self.T_body_from_camera

    @property
    def T_world_from_lidar(self) -> np.ndarray:
        return self.T_world_from_body @ self.T_body_from_lidar

    @property
    def T_camera_from_world(self) -> np.ndarray:
        return invert_rigid(self.T_world_from_camera)

    @property
    def T_camera_from_lidar(self) -> np.ndarray:
        return invert_rigid(self.T_body_from_camera) @ self.T_body_from_lidar

    def to_dict(self) -> dict[str, list]:
        names = ("T_world_from_body", "T_body_from_camera", "T_body_from_lidar", "T_world_from_camera",
                 "T_world_from_lidar", "T_camera_from_lidar")
        return {n: np.round(getattr(self, n), 9).tolist() for n in names}


@dataclass(frozen=True, eq=False)
class Frame:
    """One camera frame. ``rgb``: (H, W, 3) uint8 in RGB order. ``depth``: (H, W) float32 z-depth in metres
    (distance along the optical axis, not along the ray), ``inf`` where nothing lies nearer than the far
    clip plane. ``geom``: (H, W) int32 MuJoCo geom id per pixel (−1 = nothing), when segmentation was
    rendered."""

    rgb: np.ndarray
    depth: np.ndarray | None
    geom: np.ndarray | None
    time: float
    poses: Poses


class _Renderer:
    """Offscreen MuJoCo rendering with one draw for colour + depth."""

    def __init__(self, model: mujoco.MjModel, width: int, height: int) -> None:
        self.width, self.height = width, height
        self.gl = _gl.context_class()(width, height)
        self.gl.make_current()
        self.con = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_50)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self.con)
        # ZEROFAR: the reversed-z buffer as stored, 1 at the near plane, 0 at the far one (see _linearise).
        self.con.readDepthMap = mujoco.mjtDepthMap.mjDEPTH_ZEROFAR
        self.scn = mujoco.MjvScene(model, maxgeom=max(100, 2 * model.ngeom + 50))
        self.opt = mujoco.MjvOption()
        self.opt.sitegroup[:] = 0  # sites are mounting points, not things to see
        self.seg_opt = mujoco.MjvOption()
        self.seg_opt.sitegroup[:] = 0
        self.seg_opt.geomgroup[GLASS_GROUP] = 0
        self.cam = mujoco.MjvCamera()
        self.cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self.cam.fixedcamid = 0
        self.rect = mujoco.MjrRect(0, 0, width, height)
        self._rgb = np.empty((height, width, 3), np.uint8)
        self._zbuf = np.empty((height, width), np.float32)
        extent = float(model.stat.extent)
        self.near = np.float32(model.vis.map.znear * extent)
        self.far = np.float32(model.vis.map.zfar * extent)

    def _linearise(self, zbuf: np.ndarray) -> np.ndarray:
        # MuJoCo draws with a reversed-z perspective (depth 1 at znear, 0 at zfar). Inverting that
        # projection gives z = f·n / (b·(f − n) + n): b = 1 → n, b = 0 → f. Nothing drawn leaves b = 0.
        n, f = self.near, self.far
        z = (f * n) / (zbuf * (f - n) + n)
        z[zbuf <= 0] = np.inf
        return z

    def render(self, model, data, *, depth: bool, segmentation: bool) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        self.gl.make_current()
        mujoco.mjv_updateScene(model, data, self.opt, None, self.cam, mujoco.mjtCatBit.mjCAT_ALL, self.scn)
        mujoco.mjr_render(self.rect, self.scn, self.con)
        mujoco.mjr_readPixels(self._rgb, self._zbuf if depth else None, self.rect, self.con)
        # OpenGL's rows run bottom-up.
        rgb = self._rgb[::-1].copy()
        z = self._linearise(self._zbuf[::-1].copy()) if depth else None
        geom = self._segment(model, data) if segmentation else None
        return rgb, z, geom

    def _segment(self, model, data) -> np.ndarray:
        mujoco.mjv_updateScene(model, data, self.seg_opt, None, self.cam, mujoco.mjtCatBit.mjCAT_ALL, self.scn)
        self.scn.flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = True
        self.scn.flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = True
        try:
            mujoco.mjr_render(self.rect, self.scn, self.con)
            seg = np.empty((self.height, self.width, 3), np.uint8)
            mujoco.mjr_readPixels(seg, None, self.rect, self.con)
        finally:
            self.scn.flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = False
            self.scn.flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = False
        seg = seg[::-1].astype(np.int32)
        # In ID-colour mode each drawn geom's colour encodes its scene index + 1; 0 is the background.
        segid = seg[..., 0] + (seg[..., 1] << 8) + (seg[..., 2] << 16)
        lut = np.full(self.scn.ngeom + 1, -1, np.int32)
        for g in self.scn.geoms[: self.scn.ngeom]:
            if g.segid >= 0 and g.objtype == mujoco.mjtObj.mjOBJ_GEOM:
                lut[g.segid + 1] = g.objid
        return lut[np.clip(segid, 0, self.scn.ngeom)]

    def close(self) -> None:
        if self.gl is not None:
            self.gl.make_current()
            self.con.free()
            self.gl.free()
            self.gl = None


class World:
    """A scene compiled for MuJoCo with a camera on an ego drone (and a LiDAR mount on it).

    >>> w = World(scene, CameraConfig(320, 240))
    >>> w.set_ego((1.0, 0.0, 1.0), yaw=0.0)
    >>> frame = w.render()                # RGB + metric z-depth
    >>> w.set_time(2.5)                   # moving obstacles to where their paths put them at t = 2.5 s
    """

    def __init__(self, scene: Scene, camera: CameraConfig | None = None, *,
                 camera_offset: tuple[float, float, float] = (0.05, 0.0, 0.0),
                 lidar_offset: tuple[float, float, float] = (0.0, 0.0, 0.08), shadow_size: int = 1024) -> None:
        if not isinstance(scene, Scene):
            raise TypeError(f"scene: expected a fastobstacle.sim.Scene, got {type(scene).__name__}")
        camera = CameraConfig() if camera is None else camera
        if not isinstance(camera, CameraConfig):
            raise TypeError(f"camera: expected a fastobstacle.sim.CameraConfig, got {type(camera).__name__}")
        self.scene, self.camera = scene, camera
        self.xml, self.assets, records = build_mjcf(scene, camera, ego_camera_offset=camera_offset,
                                                    lidar_offset=lidar_offset, shadow_size=shadow_size)
        self.model = mujoco.MjModel.from_xml_string(self.xml, self.assets)
        self.data = mujoco.MjData(self.model)
        self.time = 0.0
        m = self.model
        self.ego_body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "ego")
        self.lidar_site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "lidar")
        # Per geom: which obstacle and category it belongs to (indexable by geom id).
        self.geom_records: list[GeomRecord | None] = [None] * m.ngeom
        for r in records:
            self.geom_records[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, r.name)] = r
        for gid, rec in enumerate(self.geom_records):
            if rec is not None and rec.category == "window":
                m.geom_group[gid] = GLASS_GROUP
        geoms: dict[str, list[int]] = {}
        for gid, rec in enumerate(self.geom_records):
            if rec is not None:
                geoms.setdefault(rec.obstacle, []).append(gid)
        self.obstacle_geoms: dict[str, np.ndarray] = {k: np.asarray(v, np.int32) for k, v in geoms.items()}
        self._mocap: dict[str, tuple[int, object]] = {}
        for ob in scene.obstacles:
            if ob.mocap:
                bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, ob.name)
                self._mocap[ob.name] = (int(m.body_mocapid[bid]), ob.path)
        self._ego_mocap = int(m.body_mocapid[self.ego_body])
        self.T_body_from_camera = homogeneous(R_BODY_FROM_OPTICAL, camera_offset)
        self.T_body_from_lidar = homogeneous(np.eye(3), lidar_offset)
        self._renderer: _Renderer | None = None
        mujoco.mj_forward(m, self.data)

    # ---------------------------------------------------------------- state

    def set_time(self, t: float) -> None:
        """Moves every scripted obstacle to its place at time ``t`` (seconds)."""
        self.time = float(t)
        for mid, path in self._mocap.values():
            if path is not None:
                self.data.mocap_pos[mid] = path.position(self.time)  # type: ignore[attr-defined]
        self._update()

    def place(self, name: str, position: object, yaw: float = 0.0) -> None:
        """Moves a movable obstacle (one with a path or ``movable=True``) to ``position`` with ``yaw``."""
        if name not in self._mocap:
            raise InvalidInputError(f"name: {name!r} is not a movable obstacle of this world")
        mid = self._mocap[name][0]
        self.data.mocap_pos[mid] = np.asarray(position, dtype=np.float64)
        self.data.mocap_quat[mid] = quat_from_matrix(rpy_matrix(0.0, 0.0, yaw))
        self._update()

    def set_ego(self, position: object, yaw: float = 0.0, pitch: float = 0.0, roll: float = 0.0) -> None:
        """Places the ego drone (radians; body x forward, y left, z up)."""
        self.set_ego_pose(homogeneous(rpy_matrix(roll, pitch, yaw), np.asarray(position, dtype=np.float64)))

    def set_ego_pose(self, T_world_from_body: np.ndarray) -> None:
        T = np.asarray(T_world_from_body, dtype=np.float64)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise InvalidInputError(f"T_world_from_body: expected a finite 4×4 matrix, got shape {T.shape}")
        self.data.mocap_pos[self._ego_mocap] = T[:3, 3]
        self.data.mocap_quat[self._ego_mocap] = quat_from_matrix(T[:3, :3])
        self._update()

    def _update(self) -> None:
        # Kinematics places bodies and geoms; camlight places cameras and lights (the renderer reads those).
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)

    def body_pose(self, name: str) -> np.ndarray:
        """``T_world_from_<name>`` of a body (an obstacle or ``"ego"``) as it is now."""
        bid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, name)
        if bid < 0:
            raise KeyError(name)
        return homogeneous(self.data.xmat[bid].reshape(3, 3), self.data.xpos[bid])

    def poses(self) -> Poses:
        return Poses(self.body_pose("ego"), self.T_body_from_camera.copy(), self.T_body_from_lidar.copy())

    def camera_pose_from_mujoco(self) -> np.ndarray:
        """``T_world_from_camera`` (optical frame) as MuJoCo computed it, to check :meth:`poses` against."""
        T = homogeneous(self.data.cam_xmat[0].reshape(3, 3), self.data.cam_xpos[0])
        return T @ T_MJCAM_FROM_OPTICAL

    def is_obstacle_geom(self, gid: int) -> bool:
        r = self.geom_records[gid]
        return r is not None and r.category not in NON_OBSTACLES

    # ---------------------------------------------------------------- sensors

    def render(self, *, depth: bool = True, segmentation: bool = False) -> Frame:
        """RGB (and depth, and segmentation) from the ego camera."""
        if self._renderer is None:
            self._renderer = _Renderer(self.model, self.camera.width, self.camera.height)
        rgb, z, geom = self._renderer.render(self.model, self.data, depth=depth, segmentation=segmentation)
        return Frame(rgb, z, geom, self.time, self.poses())

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __enter__(self) -> World:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # interpreter shutdown: GL may be gone already, nothing left to free
            pass

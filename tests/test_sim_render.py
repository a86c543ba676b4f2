"""The simulated camera: determinism, RGB order, metric z-depth against mj_ray, intrinsics, poses, textures,
and the headless back-end choice."""

from __future__ import annotations

import math
import os
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("mujoco")

from fastobstacle import InvalidInputError, invert_rigid, sim  # noqa: E402
from fastobstacle.sim import textures  # noqa: E402
from fastobstacle.sim.world import GLASS_GROUP  # noqa: E402

import mujoco  # noqa: E402  (after fastobstacle.sim, which picks the GL back end)


def _render(scene, camera, pose):
    with sim.World(scene, camera) as w:
        w.set_ego(pose[0], yaw=pose[1])
        f = w.render()
        return f.rgb, f.depth


def test_same_seed_same_bytes_and_different_seed_differs():
    cam = sim.CameraConfig(96, 72)
    a, b, c = sim.random_scene(11, target=True), sim.random_scene(11, target=True), sim.random_scene(12, target=True)
    assert a == b and a != c
    xa, assets_a, _ = sim.build_mjcf(a, cam)
    xb, assets_b, _ = sim.build_mjcf(b, cam)
    assert xa == xb and assets_a == assets_b
    pose = sim.random_free_pose(np.random.default_rng(5), a)
    rgb1, d1 = _render(a, cam, pose)
    rgb2, d2 = _render(b, cam, pose)
    assert rgb1.tobytes() == rgb2.tobytes() and d1.tobytes() == d2.tobytes()
    rgb3, _ = _render(c, cam, pose)
    assert rgb3.tobytes() != rgb1.tobytes()


def test_rgb_is_rgb_order_uint8_and_segmentation_names_the_geom():
    red = sim.box("red", (2.0, 0.0), (0.4, 1.0, 2.0), texture=None, rgba=(0.9, 0.05, 0.05, 1.0))
    scene = sim.Scene(room=sim.Room.lab(floor_texture=None, wall_texture=None), obstacles=(red,),
                      lights=(sim.Light((1.0, 0.0, 1.9)),))
    with sim.World(scene, sim.CameraConfig(64, 48)) as w:
        w.set_ego((0.8, 0.0, 1.0))
        f = w.render(segmentation=True)
        assert f.rgb.dtype == np.uint8 and f.rgb.shape == (48, 64, 3)
        assert f.depth.dtype == np.float32 and f.depth.shape == (48, 64)
        r, g, b = (int(v) for v in f.rgb[24, 32])
        assert r > 2 * g and r > 2 * b, f.rgb[24, 32]  # red stays in channel 0: RGB, not BGR
        gid = int(f.geom[24, 32])
        assert w.geom_records[gid].obstacle == "red"
        # The box's front face is 2.0 − 0.2 m away along x; the camera sits 5 cm ahead of the body.
        assert f.depth[24, 32] == pytest.approx(1.8 - 0.85, abs=1e-4)


def _check_depth_against_mj_ray(camera: sim.CameraConfig, seed: int, n: int = 300) -> None:
    scene = sim.random_scene(seed, target=True)
    rng = np.random.default_rng(seed)
    with sim.World(scene, camera) as w:
        pos, yaw = sim.random_free_pose(rng, scene)
        w.set_ego(pos, yaw=yaw, pitch=0.2)
        f = w.render()
        rows = rng.integers(0, camera.height, n)
        cols = rng.integers(0, camera.width, n)
        rays = camera.pixel_rays(rows, cols)  # optical frame, unit z
        T = f.poses.T_world_from_camera
        groups = np.ones(6, np.uint8)
        groups[GLASS_GROUP] = 0  # the rendered depth sees through window panes (transparent geoms write no depth)
        gid = np.zeros(1, np.int32)
        errors, cylinder = [], []
        for r, c, ray in zip(rows, cols, rays):
            d_world = T[:3, :3] @ ray
            norm = np.linalg.norm(d_world)
            dist = mujoco.mj_ray(w.model, w.data, T[:3, 3], d_world / norm, groups, 1, w.ego_body, gid)
            assert dist > 0
            # The ray has unit z in the optical frame, so distance / |ray| = distance · cos(angle to the axis) = z.
            errors.append(abs(float(f.depth[r, c]) - dist / norm) / (dist / norm))
            cylinder.append(w.model.geom_type[gid[0]] == mujoco.mjtGeom.mjGEOM_CYLINDER)
        errors, cylinder = np.asarray(errors), np.asarray(cylinder)
        flat = errors[~cylinder]
        assert len(flat) > n // 2
        # Pixels on an edge between two surfaces may differ (rasterised coverage vs one exact ray); the rest agree
        # to float32 depth precision.
        assert np.median(flat) < 1e-5
        assert np.mean(flat < 1e-4) > 0.97
        # Cylinders are drawn as 28-sided prisms but ray-cast exactly: a few millimetres apart at most.
        assert np.all(errors[cylinder] < 5e-3)


def test_depth_is_metric_z_depth_against_mj_ray_tello_camera():
    _check_depth_against_mj_ray(sim.CameraConfig(160, 120), seed=3)


def test_depth_against_mj_ray_with_arbitrary_intrinsics():
    # fx ≠ fy and an off-centre principal point: MuJoCo's sensorsize/focal/principal camera.
    cam = sim.CameraConfig.from_intrinsics(fx=95.0, fy=120.0, cx=70.0, cy=52.0, width=160, height=120)
    assert not cam.is_centred_square
    _check_depth_against_mj_ray(cam, seed=4)


def test_tello_fov_and_intrinsics_convention():
    cam = sim.CameraConfig(320, 240)
    fx, fy, cx, cy = cam.intrinsics
    assert fx == fy == pytest.approx(160 / math.tan(math.radians(82.6 / 2)))
    assert (cx, cy) == (160.0, 120.0)
    assert cam.fovy_deg == pytest.approx(math.degrees(2 * math.atan(120 / fx)))
    # The projection of a pixel centre's ray lands on that pixel centre.
    uv = cam.project(cam.pixel_rays(np.array([0, 239]), np.array([0, 319])))
    np.testing.assert_allclose(uv, [[0.5, 0.5], [319.5, 239.5]])


def test_poses_agree_with_mujoco_and_chain():
    scene = sim.random_scene(2)
    with sim.World(scene, sim.CameraConfig(32, 24)) as w:
        w.set_ego((1.5, 0.3, 1.1), yaw=0.7, pitch=-0.1, roll=0.05)
        p = w.poses()
        np.testing.assert_allclose(p.T_world_from_camera, w.camera_pose_from_mujoco(), atol=1e-9)
        np.testing.assert_allclose(p.T_camera_from_world @ p.T_world_from_camera, np.eye(4), atol=1e-12)
        np.testing.assert_allclose(p.T_camera_from_lidar, invert_rigid(p.T_world_from_camera) @ p.T_world_from_lidar, atol=1e-12)
        # The optical axis (camera z) is the body's forward axis (x).
        np.testing.assert_allclose(p.T_world_from_camera[:3, 2], p.T_world_from_body[:3, 0], atol=1e-12)


def test_moving_obstacle_follows_its_path():
    path = sim.Path(((2.0, -1.0, 1.0), (2.0, 1.0, 1.0)), speed=0.5, mode="pingpong")
    scene = sim.Scene(obstacles=(sim.mover("m", (2.0, -1.0, 1.0), (2.0, 1.0, 1.0), speed=0.5),))
    with sim.World(scene, sim.CameraConfig(32, 24)) as w:
        for t, y in ((0.0, -1.0), (2.0, 0.0), (4.0, 1.0), (6.0, 0.0), (9.0, -0.5)):
            w.set_time(t)
            np.testing.assert_allclose(w.body_pose("m")[:3, 3], [2.0, y, 1.0], atol=1e-12)
            np.testing.assert_allclose(path.position(t), [2.0, y, 1.0], atol=1e-12)


def test_textures_are_seeded_and_photos_ship_with_scikit_image():
    for kind in textures.PROCEDURAL:
        a, b = textures.procedural(kind, 1, 32), textures.procedural(kind, 1, 32)
        assert a.dtype == np.uint8 and a.shape == (32, 32, 3) and np.array_equal(a, b)
        assert not np.array_equal(a, textures.procedural(kind, 2, 32))
    for name in textures.PHOTOS:
        img = textures.photo(name, 0, 32)
        assert img.shape == (32, 32, 3) and img.std() > 5  # a photograph, not a flat colour
    with pytest.raises(InvalidInputError, match="name"):
        textures.photo("not_a_photo", 0)


def test_bad_configuration_is_a_clear_error():
    with pytest.raises(InvalidInputError, match="camera.width"):
        sim.CameraConfig(width=0)
    with pytest.raises(InvalidInputError, match="hfov_deg"):
        sim.CameraConfig(hfov_deg=180)
    with pytest.raises(TypeError, match="camera.fx"):
        sim.CameraConfig(fx="100")
    with pytest.raises(TypeError, match="scene"):
        sim.World("lab")
    with pytest.raises(InvalidInputError, match="waypoints"):
        sim.Path(((0, 0, 0),))
    with pytest.raises(TypeError, match="obstacles"):
        sim.Scene(obstacles=("box",))
    with pytest.raises(InvalidInputError, match="names must be unique"):
        sim.Scene(obstacles=(sim.pillar("p", (1, 0)), sim.pillar("p", (2, 0))))
    with pytest.raises(InvalidInputError, match="size"):
        sim.Part("box", (0, 0, 0), (1, 0, 1))
    with pytest.raises(InvalidInputError, match="openings"):
        sim.wall("w", (0, 0), (1, 0), height=2, openings=(sim.Opening("door", 0.9, 1.0, 0, 1.9),))


def _env_without_gl() -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    return env


def test_mujoco_gl_is_set_before_mujoco_loads_and_a_user_choice_is_kept():
    code = "import os, fastobstacle.sim, mujoco; print(os.environ.get('MUJOCO_GL'))"
    out = subprocess.run([sys.executable, "-c", code], env=_env_without_gl(), capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() in ("egl", "osmesa")
    env = _env_without_gl() | {"MUJOCO_GL": "glfw"}
    code = "import os, fastobstacle.sim; print(os.environ['MUJOCO_GL'])"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "glfw"


def test_without_egl_the_osmesa_fallback_is_chosen():
    # Make every EGL library unloadable before fastobstacle.sim looks for one.
    code = (
        "import ctypes, os\n"
        "real = ctypes.CDLL\n"
        "def fake(name, *a, **k):\n"
        "    if 'EGL' in str(name): raise OSError(name)\n"
        "    return real(name, *a, **k)\n"
        "ctypes.CDLL = fake\n"
        "from fastobstacle.sim import _gl\n"
        "print(os.environ.get('MUJOCO_GL'), _gl._osmesa_available())\n"
    )
    out = subprocess.run([sys.executable, "-c", code], env=_env_without_gl(), capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    chosen, osmesa = out.stdout.split()
    assert chosen == ("osmesa" if osmesa == "True" else "None")


def test_osmesa_renders_the_same_bytes_as_egl(tmp_path):
    from fastobstacle.sim import _gl

    if not _gl._osmesa_available():
        pytest.skip("libOSMesa is not installed (Debian: libosmesa6); the fallback cannot be rendered here")
    code = (
        "import sys, numpy as np\n"
        "from fastobstacle import sim\n"
        "scene = sim.random_scene(3, target=True)\n"
        "with sim.World(scene, sim.CameraConfig(64, 48)) as w:\n"
        "    w.set_ego((1.0, 0.0, 1.0)); f = w.render()\n"
        "np.save(sys.argv[1], np.concatenate([f.rgb.ravel().astype(np.float32), f.depth.ravel()]))\n"
    )
    for backend in ("egl", "osmesa"):
        env = _env_without_gl() | {"MUJOCO_GL": backend}
        out = subprocess.run([sys.executable, "-c", code, str(tmp_path / f"{backend}.npy")], env=env,
                             capture_output=True, text=True, timeout=120)
        assert out.returncode == 0, out.stderr
    a, b = np.load(tmp_path / "egl.npy"), np.load(tmp_path / "osmesa.npy")
    n = 64 * 48 * 3
    # Both are Mesa's llvmpipe here (bit-identical); a GPU's EGL may differ at edges, so compare with tolerances.
    assert np.mean(np.abs(a[:n] - b[:n])) < 2.0
    assert np.median(np.abs(a[n:] - b[n:]) / b[n:]) < 1e-5


def test_two_worlds_render_interleaved_as_they_do_alone():
    # Each world owns its GL context and makes it current per draw.
    cam_a, cam_b = sim.CameraConfig(64, 48), sim.CameraConfig(80, 60)
    alone = _render(sim.random_scene(1), cam_a, ((1.0, 0.0, 1.0), 0.0))[0]
    with sim.World(sim.random_scene(1), cam_a) as a, sim.World(sim.random_scene(2), cam_b) as b:
        a.set_ego((1.0, 0.0, 1.0))
        b.set_ego((1.0, 0.0, 1.0))
        first_b = b.render().rgb
        assert np.array_equal(a.render().rgb, alone)
        assert np.array_equal(b.render().rgb, first_b) and first_b.shape == (60, 80, 3)

"""The simulated LiDAR: beam geometry, known distances to walls, poses, noise, dropout, glass, and the
sparse depth it projects into the camera."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("mujoco")

import fastobstacle as fo  # noqa: E402
from fastobstacle import InvalidInputError, sim  # noqa: E402

EMPTY_LAB = sim.Scene(room=sim.Room.lab(floor_texture=None, wall_texture=None))


def _forward_fan() -> sim.LidarConfig:
    # 3 rings at −10°, 0°, +10°; 360 columns one degree apart, column 180 straight ahead, 90 to the left.
    return sim.LidarConfig(channels=3, horizontal=360, vfov=(-10.0, 10.0))


def test_beam_pattern_presets():
    for pattern, (ch, hz) in {"16x900": (16, 900), "32x1024": (32, 1024), "64x2048": (64, 2048)}.items():
        cfg = sim.LidarConfig.preset(pattern)
        d = cfg.directions()
        assert d.shape == (ch, hz, 3)
        np.testing.assert_allclose(np.linalg.norm(d, axis=-1), 1.0, atol=1e-12)
        elev = np.degrees(np.arcsin(d[:, 0, 2]))
        np.testing.assert_allclose(elev[[0, -1]], cfg.vfov, atol=1e-9)
    cfg = _forward_fan()
    d = cfg.directions()
    np.testing.assert_allclose(d[1, 180], [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(d[1, 90], [0, 1, 0], atol=1e-12)


def test_points_on_walls_at_known_distances():
    with sim.World(EMPTY_LAB, sim.CameraConfig(16, 12), lidar_offset=(0.0, 0.0, 0.08)) as w:
        w.set_ego((2.0, 0.0, 1.0))
        scan = sim.Lidar(w, _forward_fan()).scan()
        # Straight ahead: the front wall is at x = 7.2, the sensor at x = 2.0.
        ahead = scan.ranges[1, 180]
        assert ahead == pytest.approx(5.2, abs=1e-5)
        k = np.flatnonzero((scan.ring == 1) & (scan.column == 180))[0]
        np.testing.assert_allclose(scan.points[k], [5.2, 0.0, 0.0], atol=1e-5)
        # Ten degrees up, the same wall is 5.2 / cos(10°) away.
        assert scan.ranges[2, 180] == pytest.approx(5.2 / math.cos(math.radians(10)), abs=1e-5)
        # To the left (+y) the wall is at y = 2.0; behind, the back wall is at x = 0.
        assert scan.ranges[1, 90] == pytest.approx(2.0, abs=1e-5)
        assert scan.ranges[1, 0] == pytest.approx(2.0, abs=1e-5)  # column 0 looks straight back
        # In the world frame every point lies on a wall, floor or ceiling of the 7.2 × 4 × 2 m room.
        pw = scan.points_in(scan.poses.T_world_from_lidar)
        on_surface = (np.isclose(pw[:, 0], 0, atol=1e-4) | np.isclose(pw[:, 0], 7.2, atol=1e-4)
                      | np.isclose(np.abs(pw[:, 1]), 2.0, atol=1e-4) | np.isclose(pw[:, 2], 0, atol=1e-4)
                      | np.isclose(pw[:, 2], 2.0, atol=1e-4))
        assert on_surface.all() and len(pw) == 3 * 360  # a closed room returns every beam


def test_the_sensor_pose_turns_with_the_drone():
    with sim.World(EMPTY_LAB, sim.CameraConfig(16, 12)) as w:
        w.set_ego((2.0, 0.0, 1.0), yaw=math.pi / 2)  # facing +y
        scan = sim.Lidar(w, _forward_fan()).scan()
        assert scan.ranges[1, 180] == pytest.approx(2.0, abs=1e-5)
        assert scan.ranges[1, 270] == pytest.approx(5.2, abs=1e-5)  # its right is the world's +x
        np.testing.assert_allclose(scan.poses.T_world_from_lidar[:3, 3], [2.0, 0.0, 1.08], atol=1e-12)


def test_obstacles_and_movers_are_seen_the_ego_is_not():
    scene = sim.Scene(obstacles=(sim.mover("m", (3.0, -1.0, 1.08), (3.0, 1.0, 1.08), speed=1.0, size=(0.4, 0.4, 0.4)),))
    with sim.World(scene, sim.CameraConfig(16, 12)) as w:
        lidar = sim.Lidar(w, _forward_fan())
        w.set_ego((2.0, 0.0, 1.0))
        w.set_time(1.0)  # the mover's centre crosses y = 0: its face is at x = 2.8
        scan = lidar.scan()
        assert scan.ranges[1, 180] == pytest.approx(0.8, abs=1e-5)
        assert w.geom_records[scan.geom[np.flatnonzero((scan.ring == 1) & (scan.column == 180))[0]]].obstacle == "m"
        w.set_time(0.0)
        assert lidar.scan().ranges[1, 180] == pytest.approx(5.2, abs=1e-5)


def test_glass_is_optional():
    scene = sim.Scene(obstacles=(sim.wall("w", (4.0, 2.0), (4.0, -2.0), height=2.0,
                                          openings=(sim.Opening("window", 2.0, 1.2, 0.6, 1.6),)),))
    with sim.World(scene, sim.CameraConfig(16, 12)) as w:
        w.set_ego((2.0, 0.0, 1.0))
        through = sim.Lidar(w, _forward_fan()).scan()
        seen = sim.Lidar(w, sim.LidarConfig(channels=3, horizontal=360, vfov=(-10.0, 10.0), see_glass=True)).scan()
        assert through.ranges[1, 180] == pytest.approx(5.2, abs=1e-5)
        assert seen.ranges[1, 180] == pytest.approx(2.0, abs=0.01)  # the pane, 1 cm thick, in the wall at x = 4


def test_noise_and_dropout_are_seeded_and_of_the_asked_size():
    cfg = sim.LidarConfig.preset("16x900", range_noise_std=0.02, dropout=0.25)
    with sim.World(EMPTY_LAB, sim.CameraConfig(16, 12)) as w:
        w.set_ego((3.0, 0.5, 1.0), yaw=0.3)
        exact = sim.Lidar(w, sim.LidarConfig.preset("16x900")).scan()
        noisy = sim.Lidar(w, cfg)
        a = noisy.scan(np.random.default_rng(1))
        b = noisy.scan(np.random.default_rng(1))
        assert a.points.tobytes() == b.points.tobytes()
        kept = len(a.points) / len(exact.points)
        assert 0.72 < kept < 0.78
        both = (a.ranges > 0) & (exact.ranges > 0)
        err = (a.ranges - exact.ranges)[both]
        assert abs(err.mean()) < 0.002 and 0.018 < err.std() < 0.022
        with pytest.raises(InvalidInputError, match="rng"):
            noisy.scan()


def test_bad_lidar_configuration():
    with pytest.raises(InvalidInputError, match="dropout"):
        sim.LidarConfig(dropout=1.0)
    with pytest.raises(InvalidInputError, match="vfov"):
        sim.LidarConfig(vfov=(10, -10))
    with pytest.raises(InvalidInputError, match="pattern"):
        sim.LidarConfig.preset("8x100")
    with pytest.raises(TypeError, match="lidar.channels"):
        sim.LidarConfig(channels=1.5)


def test_sparse_depth_matches_the_rendered_depth():
    # The whole chain: LiDAR frame → camera frame (T_camera_from_lidar) → pixels, against the camera's own depth.
    scene = sim.random_scene(21)
    cam = sim.CameraConfig(160, 120)
    with sim.World(scene, cam) as w:
        pos, yaw = sim.random_free_pose(np.random.default_rng(0), scene)
        w.set_ego(pos, yaw=yaw)
        frame = w.render()
        scan = sim.Lidar(w, sim.LidarConfig.preset("64x2048")).scan()
    sparse = sim.sparse_depth(scan.points, scan.poses.T_camera_from_lidar, cam)
    assert sparse.shape == (120, 160) and sparse.dtype == np.float32
    have = sparse > 0
    assert have.sum() > 1000
    rel = np.abs(sparse[have] - frame.depth[have]) / frame.depth[have]
    # A LiDAR point lies somewhere inside its pixel, the rendered depth is at the pixel's centre, and the
    # camera sits 8 cm from the LiDAR (so edges differ in what they occlude).
    # Measured here: median 0.0022 with rounding="floor" (the sim's convention), 0.0057 with "nearest".
    assert np.median(rel) < 0.004
    assert np.mean(rel < 0.03) > 0.95


def test_lidar_points_land_on_the_pixels_that_show_what_they_hit():
    # Pixel convention check of the chain: a point projected with project_points(rounding="floor") lands in the
    # pixel whose segmentation shows the geom the beam hit (edges aside, where camera and LiDAR see past a
    # border from 8 cm apart).
    scene = sim.random_scene(8, target=True)
    cam = sim.CameraConfig(160, 120)
    with sim.World(scene, cam) as w:
        pos, yaw = sim.random_free_pose(np.random.default_rng(3), scene)
        w.set_ego(pos, yaw=yaw)
        frame = w.render(depth=False, segmentation=True)
        scan = sim.Lidar(w, sim.LidarConfig.preset("32x1024")).scan()
    proj = fo.project_points_full(scan.points, scan.poses.T_camera_from_lidar, cam.pinhole(), rounding="floor")
    rows, cols = np.nonzero(proj.index >= 0)
    assert len(rows) > 500
    same = frame.geom[rows, cols] == scan.geom[proj.index[rows, cols]]
    assert same.mean() > 0.95


def test_camera_config_and_pinhole_round_trip():
    p = fo.Pinhole.from_fov(82.6, 320, 240)
    cam = sim.CameraConfig.from_pinhole(p)
    assert cam.intrinsics == pytest.approx(sim.CameraConfig(320, 240).intrinsics)
    assert cam.pinhole() == p
    with pytest.raises(TypeError, match="camera"):
        sim.CameraConfig.from_pinhole((1, 2, 3, 4))

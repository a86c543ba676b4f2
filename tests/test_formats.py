"""KITTI and AirSim readers: files written here in the real formats, read back through the public API."""

from __future__ import annotations

import json
import math
from types import SimpleNamespace

import cv2
import numpy as np
import pytest

import fastobstacle as fo
from fastobstacle.io.formats import (T_OPTICAL_FROM_NED, AirSimLidar, Pose, lidar_points, load_kitti_frame, read_airsim_lidar,
                                     read_calib, read_velodyne)

# Calibration values as the KITTI object benchmark's calib files carry them (drive 2011_09_26).
P2 = np.array([[7.215377e02, 0.0, 6.095593e02, 4.485728e01],
               [0.0, 7.215377e02, 1.728540e02, 2.163791e-01],
               [0.0, 0.0, 1.0, 2.745884e-03]])
P0 = np.array([[7.215377e02, 0.0, 6.095593e02, 0.0], [0.0, 7.215377e02, 1.728540e02, 0.0], [0.0, 0.0, 1.0, 0.0]])
R0 = np.array([[9.999239e-01, 9.837760e-03, -7.445048e-03],
               [-9.869795e-03, 9.999421e-01, -4.278459e-03],
               [7.402527e-03, 4.351614e-03, 9.999631e-01]])
TR = np.array([[7.533745e-03, -9.999714e-01, -6.166020e-04, -4.069766e-03],
               [1.480249e-02, 7.280733e-04, -9.998902e-01, -7.631618e-02],
               [9.998621e-01, 7.523790e-03, 1.480755e-02, -2.717806e-01]])
IMU = np.array([[9.999976e-01, 7.553071e-04, -2.035826e-03, -8.086759e-01],
                [-7.854027e-04, 9.998898e-01, -1.482298e-02, 3.195559e-01],
                [2.024406e-03, 1.482454e-02, 9.998881e-01, -7.997231e-01]])
W, H = 1242, 375


def _line(key, M):
    return f"{key}: " + " ".join(f"{v:.12e}" for v in np.asarray(M).ravel())


def _write_calib(path):
    lines = [_line("P0", P0), _line("P1", P0), _line("P2", P2), _line("P3", P2), _line("R0_rect", R0),
             _line("Tr_velo_to_cam", TR), _line("Tr_imu_to_velo", IMU)]
    path.write_text("\n".join(lines) + "\n\n", encoding="utf-8")


def _scan(n=20_000, seed=0):
    rng = np.random.default_rng(seed)
    az = rng.uniform(-np.pi, np.pi, n)
    r = rng.uniform(2, 60, n)
    pts = np.c_[r * np.cos(az), r * np.sin(az), rng.uniform(-1.7, 1.0, n), rng.uniform(0, 1, n)]
    return pts.astype(np.float32)


def _write_frame(folder, stem="000007", seed=0):
    folder.mkdir(parents=True, exist_ok=True)
    pts = _scan(seed=seed)
    pts.astype("<f4").tofile(folder / f"{stem}.bin")
    _write_calib(folder / f"{stem}.txt")
    img = np.zeros((H, W, 3), np.uint8)
    img[:, :, 2] = 200  # red in BGR
    cv2.imwrite(str(folder / f"{stem}.png"), img)
    return pts


def test_kitti_frame_from_files_folder_and_split_layout(tmp_path):
    pts = _write_frame(tmp_path / "flat")
    a = load_kitti_frame(tmp_path / "flat")
    b = load_kitti_frame(tmp_path / "flat" / "000007.bin", tmp_path / "flat" / "000007.txt", tmp_path / "flat" / "000007.png")
    split = tmp_path / "training"
    for sub, ext in (("velodyne", "bin"), ("calib", "txt"), ("image_2", "png")):
        (split / sub).mkdir(parents=True)
        for stem in ("000007", "000008"):
            (split / sub / f"{stem}.{ext}").write_bytes((tmp_path / "flat" / f"000007.{ext}").read_bytes())
    c = load_kitti_frame(split, frame=7)
    for f in (a, b, c):
        assert f.name == "000007"
        np.testing.assert_array_equal(f.points, pts)
        assert f.image.shape == (H, W, 3) and f.image[0, 0].tolist() == [0, 0, 200]
        assert f.image_rgb[0, 0].tolist() == [200, 0, 0]
        np.testing.assert_array_equal(f.calib.P2, P2)
        np.testing.assert_array_equal(f.calib.R0_rect, R0)
        np.testing.assert_array_equal(f.calib.Tr_velo_to_cam, TR)
        np.testing.assert_array_equal(f.calib.Tr_imu_to_velo, IMU)
        np.testing.assert_array_equal(f.calib.P0, P0)
        assert f.camera == fo.Pinhole(P2[0, 0], P2[1, 1], P2[0, 2], P2[1, 2], W, H)
    with pytest.raises(ValueError, match="frame"):
        load_kitti_frame(split)  # two frames, none chosen


def test_kitti_chain_is_P2_R0_Tr(tmp_path):
    _write_frame(tmp_path)
    f = load_kitti_frame(tmp_path)
    X = np.c_[f.points[:, :3].astype(np.float64), np.ones(len(f.points))].T
    R0_4, Tr_4 = np.eye(4), np.eye(4)
    R0_4[:3, :3], Tr_4[:3, :] = R0, TR
    uvw = P2 @ R0_4 @ Tr_4 @ X                       # SPEC §5, as the devkit writes it
    cam = f.T_cam_from_velo @ X
    front = uvw[2] > 0
    np.testing.assert_allclose(cam[2], uvw[2], rtol=0, atol=1e-12)   # depth = third row of P2·R0·Tr·X
    u_ours = f.camera.fx * cam[0, front] / cam[2, front] + f.camera.cx
    v_ours = f.camera.fy * cam[1, front] / cam[2, front] + f.camera.cy
    np.testing.assert_allclose(u_ours, uvw[0, front] / uvw[2, front], rtol=0, atol=1e-8)
    np.testing.assert_allclose(v_ours, uvw[1, front] / uvw[2, front], rtol=0, atol=1e-8)
    for rounding in ("nearest", "kitti"):
        res = fo.project_points_full(f.points, f.T_cam_from_velo, f.camera, rounding=rounding)
        ref_d, ref_i = fo.project_points_numpy(f.points, f.T_cam_from_velo, f.camera, rounding=rounding)
        np.testing.assert_array_equal(res.depth, ref_d)
        np.testing.assert_array_equal(res.index, ref_i)
        np.testing.assert_array_equal(f.sparse_depth(rounding=rounding), ref_d)
        assert res.n_pixels > 1000
        # Every winner really lies at its pixel under the devkit's own product.
        rows, cols = np.nonzero(res.index >= 0)
        i = res.index[rows, cols]
        uu, vv = uvw[0, i] / uvw[2, i], uvw[1, i] / uvw[2, i]
        if rounding == "nearest":
            assert (np.abs(uu - cols) <= 0.5 + 1e-6).all() and (np.abs(vv - rows) <= 0.5 + 1e-6).all()
        else:
            assert (np.abs(uu - 1 - cols) <= 0.5 + 1e-6).all() and (np.abs(vv - 1 - rows) <= 0.5 + 1e-6).all()


def test_kitti_raw_split_calibration(tmp_path):
    cam2cam = tmp_path / "calib_cam_to_cam.txt"
    cam2cam.write_text("calib_time: 09-Jan-2012 13:57:47\ncorner_dist: 9.950000e-02\n" + _line("R_rect_00", R0) + "\n"
                       + _line("P_rect_00", P0) + "\n" + _line("P_rect_02", P2) + "\n", encoding="utf-8")
    velo2cam = tmp_path / "calib_velo_to_cam.txt"
    velo2cam.write_text("calib_time: 15-Mar-2012 11:37:16\n" + _line("R", TR[:, :3]) + "\n" + _line("T", TR[:, 3]) + "\n",
                        encoding="utf-8")
    c = read_calib(cam2cam, velo2cam)
    np.testing.assert_array_equal(c.P2, P2)
    np.testing.assert_array_equal(c.R0_rect, R0)
    np.testing.assert_array_equal(c.Tr_velo_to_cam, TR)
    assert c.P3 is None and "corner_dist" in c.extra
    with pytest.raises(ValueError, match="P3"):
        c.T_cam_from_velo(3)


def test_kitti_bad_files(tmp_path):
    (tmp_path / "x.bin").write_bytes(b"\0" * 10)
    with pytest.raises(ValueError, match="16-byte"):
        read_velodyne(tmp_path / "x.bin")
    (tmp_path / "c.txt").write_text("P2: 1 2 3\n", encoding="utf-8")
    with pytest.raises(ValueError, match="P2 needs 12"):
        read_calib(tmp_path / "c.txt")
    with pytest.raises(FileNotFoundError):
        load_kitti_frame(tmp_path / "nope")
    (tmp_path / "c.txt").unlink()
    np.zeros((0, 4), np.float32).tofile(tmp_path / "x.bin")
    assert read_velodyne(tmp_path / "x.bin").shape == (0, 4)
    with pytest.raises(ValueError, match="calib"):
        load_kitti_frame(tmp_path)  # no calib file
    _write_calib(tmp_path / "c.txt")
    with pytest.raises(ValueError, match="image_size"):
        load_kitti_frame(tmp_path)
    f = load_kitti_frame(tmp_path, image_size=(64, 32))
    assert f.image is None and f.camera.shape == (32, 64)
    assert not f.sparse_depth().any()  # empty cloud → all-zero depth


def _airsim_dump(path, cloud, position=(0.0, 0.0, 0.0), orientation=(1.0, 0.0, 0.0, 0.0), frame=None):
    w, x, y, z = orientation
    data = {"point_cloud": list(map(float, cloud)), "time_stamp": 1234567890,
            "pose": {"position": dict(zip(("x_val", "y_val", "z_val"), position)),
                     "orientation": {"w_val": w, "x_val": x, "y_val": y, "z_val": z}},
            "segmentation": [0] * (len(cloud) // 3)}
    if frame:
        data["data_frame"] = frame
    path.write_text(json.dumps(data), encoding="utf-8")


def test_airsim_ned_to_optical(tmp_path):
    # 10 m ahead (north), 2 m right (east), 1 m up (z = -1): optical (2, -1, 10).
    _airsim_dump(tmp_path / "l.json", [10.0, 2.0, -1.0, 5.0, 0.0, 0.0])
    lidar = read_airsim_lidar(tmp_path / "l.json")
    assert lidar.points.shape == (2, 3) and lidar.points.dtype == np.float32 and lidar.time_stamp == 1234567890
    T = lidar.T_cam_from_points(Pose())
    np.testing.assert_array_equal(T, T_OPTICAL_FROM_NED)
    np.testing.assert_allclose(T @ [10, 2, -1, 1], [2, -1, 10, 1])
    cam = fo.Pinhole.from_fov(90.0, 64, 48)       # f = 32
    res = fo.project_points_full(lidar.points, T, cam)
    # u = 32·2/10 + 32 = 38.4 → 38; v = 32·(−1)/10 + 24 = 20.8 → 21; the 5 m point sits on the axis (32, 24).
    assert res.index[21, 38] == 0 and res.depth[21, 38] == 10.0
    assert res.index[24, 32] == 1 and res.depth[24, 32] == 5.0
    assert res.n_pixels == 2


def test_airsim_camera_pose_and_sensor_frame(tmp_path):
    yaw90 = (math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4))   # facing east
    cam_pose = Pose((1.0, 2.0, -3.0), yaw90)
    # A point 10 m east of the camera is straight ahead.
    _airsim_dump(tmp_path / "a.json", [1.0, 12.0, -3.0])
    T = read_airsim_lidar(tmp_path / "a.json").T_cam_from_points(cam_pose)
    np.testing.assert_allclose(T @ [1, 12, -3, 1], [0, 0, 10, 1], atol=1e-12)
    # Same point given in the sensor's own frame: sensor at (1, 2, -3) also facing east, point 10 m ahead.
    _airsim_dump(tmp_path / "b.json", [10.0, 0.0, 0.0], position=(1.0, 2.0, -3.0), orientation=yaw90,
                 frame="SensorLocalFrame")
    lb = read_airsim_lidar(tmp_path / "b.json")
    assert lb.data_frame == "SensorLocalFrame"
    np.testing.assert_allclose(lb.T_cam_from_points(cam_pose) @ [10, 0, 0, 1], [0, 0, 10, 1], atol=1e-12)
    # The chain is compose(T_OPTICAL_FROM_NED, cam⁻¹, lidar) exactly.
    np.testing.assert_array_equal(
        lb.T_cam_from_points(cam_pose),
        fo.compose(T_OPTICAL_FROM_NED, fo.invert_rigid(cam_pose.matrix()), lb.pose.matrix()))
    # The response object itself (msgpack-decoded attributes) works the same.
    obj = SimpleNamespace(point_cloud=[10.0, 0.0, 0.0], time_stamp=5,
                          pose=SimpleNamespace(position=SimpleNamespace(x_val=1.0, y_val=2.0, z_val=-3.0),
                                               orientation=SimpleNamespace(w_val=yaw90[0], x_val=0.0, y_val=0.0, z_val=yaw90[3])))
    lo = AirSimLidar.from_response(obj, data_frame="SensorLocalFrame")
    np.testing.assert_array_equal(lo.T_cam_from_points(cam_pose), lb.T_cam_from_points(cam_pose))


def test_airsim_bad_input(tmp_path):
    assert lidar_points([0.0]).shape == (0, 3)   # AirSim's "no points"
    assert lidar_points([]).shape == (0, 3)
    with pytest.raises(ValueError, match="multiple of 3"):
        lidar_points([1.0, 2.0, 3.0, 4.0])
    with pytest.raises(ValueError, match="quaternion"):
        Pose(orientation=(0.0, 0.0, 0.0, 0.0)).matrix()
    with pytest.raises(ValueError, match="data_frame"):
        AirSimLidar(np.zeros((0, 3), np.float32), Pose(), data_frame="World")
    (tmp_path / "x.json").write_text("{not json", encoding="utf-8")
    with pytest.raises(ValueError, match="JSON"):
        read_airsim_lidar(tmp_path / "x.json")
    (tmp_path / "y.json").write_text(json.dumps({"point_cloud": [1, 2, 3]}), encoding="utf-8")
    with pytest.raises(ValueError, match="pose"):
        read_airsim_lidar(tmp_path / "y.json")
    with pytest.raises(TypeError, match="camera_pose"):
        AirSimLidar(np.zeros((0, 3), np.float32), Pose()).T_cam_from_points(np.eye(4))
    _airsim_dump(tmp_path / "z.json", [0.0])
    lz = read_airsim_lidar(tmp_path / "z.json")
    assert not fo.project_points(lz.points, lz.T_cam_from_points(Pose()), fo.Pinhole.from_fov(90, 8, 6)).any()

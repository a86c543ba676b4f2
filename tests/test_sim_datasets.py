"""The data-set writers through the command line: `fastobstacle sim depth | approach | flights | drones`."""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

pytest.importorskip("mujoco")

from fastobstacle import sim  # noqa: E402


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "fastobstacle", "sim", *args], capture_output=True, text=True, timeout=300)


def _digest(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_depth_set_same_seed_same_bytes_and_independent_splits(tmp_path):
    args = ("depth", "--size", "64x48", "--val", "2", "--test", "2", "--views-per-scene", "2")
    a = run(*args, "--train", "3", "--seed", "5", "--out", str(tmp_path / "a"))
    assert a.returncode == 0, a.stderr
    assert "sim depth" in a.stderr  # the progress bar
    b = run(*args, "--train", "3", "--seed", "5", "--out", str(tmp_path / "b"))
    c = run(*args, "--train", "5", "--seed", "5", "--out", str(tmp_path / "c"))
    d = run(*args, "--train", "3", "--seed", "6", "--out", str(tmp_path / "d"))
    assert b.returncode == c.returncode == d.returncode == 0
    da, db, dc, dd = (_digest(tmp_path / k) for k in "abcd")
    assert da == db
    assert len([k for k in da if k.startswith("train/rgb/")]) == 3
    # More training views leave the validation and test splits exactly as they were.
    assert {k: v for k, v in dc.items() if k.startswith(("val/", "test/"))} == {k: v for k, v in da.items() if k.startswith(("val/", "test/"))}
    assert da["val/rgb/000000.png"] != dd["val/rgb/000000.png"]
    # The depth PNG is uint16 millimetres of the rendered z-depth.
    depth = cv2.imread(str(tmp_path / "a" / "train" / "depth" / "000000.png"), cv2.IMREAD_UNCHANGED)
    rgb = cv2.imread(str(tmp_path / "a" / "train" / "rgb" / "000000.png"))
    assert depth.dtype == np.uint16 and depth.shape == (48, 64) and rgb.shape == (48, 64, 3)
    assert depth.min() > 0 and depth.max() < 20000  # closed rooms: every pixel hits something
    meta = json.loads((tmp_path / "a" / "meta.json").read_text())
    frame = json.loads((tmp_path / "a" / "train" / "frames.jsonl").read_text().splitlines()[0])
    scene = sim.random_scene(frame["scene_seed"])
    with sim.World(scene, sim.CameraConfig(meta["camera"]["width"], meta["camera"]["height"])) as w:
        w.set_ego_pose(np.array(frame["poses"]["T_world_from_body"]))
        np.testing.assert_allclose(depth / 1000.0, w.render().depth, atol=0.0006)


def test_approach_set_looks_down_the_flight_path_and_is_seeded(tmp_path):
    args = ("approach", "--size", "64x48", "--count", "12", "--views-per-flight", "4")
    a = run(*args, "--seed", "3", "--out", str(tmp_path / "a"))
    assert a.returncode == 0, a.stderr
    assert "sim approach" in a.stderr  # the progress bar
    b = run(*args, "--seed", "3", "--out", str(tmp_path / "b"))
    c = run(*args, "--seed", "4", "--out", str(tmp_path / "c"))
    assert b.returncode == 0 and c.returncode == 0, b.stderr + c.stderr
    da, db, dc = (_digest(tmp_path / k) for k in "abc")
    assert da == db and da["rgb/000000.png"] != dc["rgb/000000.png"]
    from fastobstacle.io.depth_files import find_rgbd_pairs

    pairs = find_rgbd_pairs(tmp_path / "a")
    assert len(pairs) == 12
    frames = [json.loads(x) for x in (tmp_path / "a" / "frames.jsonl").read_text().splitlines()]
    assert {f["category"] for f in frames} <= set(sim.CATEGORIES)
    for (_rgb_path, depth_path), f in zip(pairs, frames):
        depth = cv2.imread(str(depth_path), cv2.IMREAD_UNCHANGED)
        assert depth.dtype == np.uint16 and depth.shape == (48, 64)
        assert depth.min() >= 200   # never closer than min_clearance (0.2 m) to anything
        T = np.array(f["poses"]["T_world_from_body"])
        heading = np.degrees(np.arctan2(T[1, 0], T[0, 0]))
        assert abs(heading) <= np.degrees(0.3) + 1e-6   # down the flight path (+x), yaw jitter at most 0.3 rad
    with pytest.raises(Exception, match="views_per_flight"):
        sim.write_approach_set(tmp_path / "x", count=1, views_per_flight=0)
    with pytest.raises(Exception, match="min_clearance"):
        sim.write_approach_set(tmp_path / "x", count=1, min_clearance=float("nan"))


def test_flights_have_per_frame_labels_in_every_category(tmp_path):
    out = run("flights", "--size", "32x24", "--fps", "2", "--per-category", "1", "--seed", "1", "--out", str(tmp_path / "f"))
    assert out.returncode == 0, out.stderr
    index = [json.loads(line) for line in (tmp_path / "f" / "index.jsonl").read_text().splitlines()]
    assert [m["category"] for m in index] == list(sim.CATEGORIES)
    for m in index:
        seq = tmp_path / "f" / m["sequence"]
        labels = [json.loads(line) for line in (seq / "labels.jsonl").read_text().splitlines()]
        assert len(labels) == m["frames"] == len(list((seq / "rgb").glob("*.png"))) == len(list((seq / "depth").glob("*.png")))
        assert m["frames_with_obstacle"] == sum(lab["obstacle"] for lab in labels)
        assert m["potential_collision"] == m["intended_collision"]
        for lab in labels:
            assert (lab["nearest"] is not None) == lab["obstacle"] and lab["category"] == m["category"]
        scene = json.loads((seq / "scene.json").read_text())
        assert scene["category"] == m["category"] and "trajectory" in scene
        assert "POTENTIAL COLLISION" in out.stdout or "clear" in out.stdout


def test_drone_set_yolo_labels_lidar_and_sparse_depth(tmp_path):
    out = run("drones", "--size", "96x72", "--count", "6", "--views-per-scene", "3", "--lidar", "16x900",
              "--seed", "2", "--out", str(tmp_path / "r"))
    assert out.returncode == 0, out.stderr
    root = tmp_path / "r"
    calib = json.loads((root / "calib.json").read_text())
    T_cl = np.array(calib["T_camera_from_lidar"])
    cam = sim.CameraConfig.from_intrinsics(calib["camera"]["fx"], calib["camera"]["fy"], calib["camera"]["cx"],
                                           calib["camera"]["cy"], 96, 72)
    metas = [json.loads(line) for line in (root / "meta.jsonl").read_text().splitlines()]
    assert len(metas) == 6 and sum(m["visible"] for m in metas) >= 3
    for m in metas:
        name = m["frame"]
        lines = (root / "labels" / f"{name}.txt").read_text().split("\n")
        yolo = [ln for ln in lines if ln]
        assert len(yolo) == (1 if m["visible"] else 0)
        if yolo:
            c, *vals = yolo[0].split()
            cx, cy, w, h = (float(v) for v in vals)
            assert c == "0" and all(0 <= v <= 1 for v in (cx, cy, w, h))
            x0, y0, x1, y1 = m["box"]
            assert cx == pytest.approx((x0 + x1) / 2 / 96, abs=1e-5) and h == pytest.approx((y1 - y0) / 72, abs=1e-5)
            assert 1.5 - 0.05 <= m["distance"] <= 12.0 + 0.05
        points = np.load(root / "lidar" / f"{name}.npy")
        assert points.dtype == np.float32 and points.ndim == 2 and points.shape[1] == 3
        assert 0.7 * 16 * 900 < len(points) <= 16 * 900  # 5 % dropout by default
        sparse = cv2.imread(str(root / "sparse" / f"{name}.png"), cv2.IMREAD_UNCHANGED)
        assert sparse.dtype == np.uint16 and sparse.shape == (72, 96)
        # The sparse image is the z-buffer of these points in this camera.
        expect = sim.datasets.depth_to_png(sim.sparse_depth(points, T_cl, cam))
        assert np.array_equal(sparse, expect) and (sparse > 0).sum() > 100


def test_sim_without_a_subcommand_is_a_usage_error():
    out = run()
    assert out.returncode == 2 and "depth" in out.stderr

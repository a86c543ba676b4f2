"""The motion-parallax cue (``fastobstacle.parallax``) against closed-form image motion and the simulator's true
depth.

A fronto-parallel plane at depth ``Z0`` seen by a camera that moves ``d`` forward scales by ``Z0 / (Z0 − d)``
about the principal point, exactly; a rotation ``R`` maps the image by the homography ``K R K⁻¹``. Both are
drawn here with OpenCV's warps of a random texture, so the depth each track must give is known."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from fastobstacle.errors import InvalidInputError
from fastobstacle.geometry.camera import Pinhole
from fastobstacle.obstacles.parallax import MotionParallax, ParallaxConfig, parallax_points

CAM = Pinhole.from_fov(82.6, 320, 240)


def texture(seed: int = 0, shape: tuple[int, int] = (240, 320)) -> np.ndarray:
    """Blobs at several scales: corners everywhere, as on a photo-textured box."""
    rng = np.random.default_rng(seed)
    img = np.zeros(shape, np.float32)
    for k in (3, 7, 15):
        img += cv2.GaussianBlur(rng.random(shape, dtype=np.float32), (0, 0), k) * k
    img = (img - img.min()) / (img.max() - img.min()) * 255
    return np.ascontiguousarray(np.repeat(img.astype(np.uint8)[..., None], 3, axis=2))


def forward(img: np.ndarray, z0: float, d: float) -> np.ndarray:
    """``img`` of a plane at ``z0`` after the camera moved ``d`` forward (negative: backward)."""
    s = z0 / (z0 - d)
    M = np.array([[s, 0, (1 - s) * CAM.cx], [0, s, (1 - s) * CAM.cy]])
    return cv2.warpAffine(img, M, (img.shape[1], img.shape[0]), flags=cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT)


def rotate(img: np.ndarray, pitch_deg: float = 0.0, yaw_deg: float = 0.0) -> np.ndarray:
    p, y = math.radians(pitch_deg), math.radians(yaw_deg)
    Rx = np.array([[1, 0, 0], [0, math.cos(p), -math.sin(p)], [0, math.sin(p), math.cos(p)]])
    Ry = np.array([[math.cos(y), 0, math.sin(y)], [0, 1, 0], [-math.sin(y), 0, math.cos(y)]])
    H = CAM.K @ Rx @ Ry @ np.linalg.inv(CAM.K)
    return cv2.warpPerspective(img, H, (img.shape[1], img.shape[0]), flags=cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT)


@pytest.mark.parametrize("z0, d", [(1.2, 0.12), (1.0, 0.2), (4.0, 0.15), (2.5, -0.12)])
def test_plane_depth_is_recovered_from_the_expansion(z0, d):
    img = texture()
    r = parallax_points(img, forward(img, z0, d), d, CAM)
    z1 = z0 - d
    assert len(r.points) > 100 and not r.held
    # Depth of every track ≈ the plane's (tracking to ~0.1 px; the expansion is 1-20 px).
    assert abs(np.median(r.points[:, 2]) / z1 - 1) < 0.03
    assert np.mean(np.abs(r.points[:, 2] / z1 - 1) < 0.15) > 0.9
    # Lateral offsets follow from the pixel and the depth.
    u = r.pixels[:, 0]
    np.testing.assert_allclose(r.points[:, 0], (u - CAM.cx) * r.points[:, 2] / CAM.fx, rtol=1e-9, atol=1e-12)
    assert r.obstacle == (z1 < ParallaxConfig().stop_distance)
    assert (r.count > 0) == r.obstacle


def test_stop_distance_and_corridor_decide():
    img = texture(1)
    nxt = forward(img, 1.2, 0.12)
    assert parallax_points(img, nxt, 0.12, CAM, ParallaxConfig(stop_distance=1.5)).obstacle
    assert not parallax_points(img, nxt, 0.12, CAM, ParallaxConfig(stop_distance=0.9)).obstacle
    # A corridor too narrow to hold any measurable point (the FOE's surroundings are excluded).
    narrow = ParallaxConfig(corridor_half_width=0.005, corridor_half_height=0.005)
    assert not parallax_points(img, nxt, 0.12, CAM, narrow).obstacle


@pytest.mark.parametrize("pitch, yaw", [(2.0, 0.0), (-1.5, 0.0), (0.0, 1.5), (1.0, -1.0)])
def test_a_rotation_alone_is_not_an_obstacle(pitch, yaw):
    """A drone pitching as it speeds up shifts the whole image; without derotation the side of it that moves
    away from the FOE looks like a fast expansion, i.e. something near."""
    img = texture(2)
    turned = rotate(img, pitch, yaw)
    r = parallax_points(img, turned, 0.12, CAM)
    assert not r.obstacle and r.count == 0
    assert not (r.points[:, 2] < 1.5).any()
    raw = parallax_points(img, turned, 0.12, CAM, ParallaxConfig(derotate=False))
    assert (raw.points[:, 2] < 1.5).sum() >= 5


def test_a_large_rotation_is_not_measured():
    """Beyond ``max_rotation_rad`` (0.03 rad = 1.7°) the first-order derotation leaves too much behind."""
    img = texture(3)
    r = parallax_points(img, rotate(forward(img, 1.3, 0.12), pitch_deg=3.0), 0.12, CAM)
    assert r.held and not r.obstacle and len(r.points) == 0
    assert r.rotation_rad == pytest.approx(math.radians(3.0), rel=0.1)


@pytest.mark.parametrize("pitch", [1.0, 1.5])
def test_depth_is_recovered_through_a_rotation(pitch):
    img = texture(3)
    z0, d = 1.3, 0.12
    moved = rotate(forward(img, z0, d), pitch_deg=pitch)
    r = parallax_points(img, moved, d, CAM)
    assert r.obstacle and len(r.points) > 150
    assert abs(np.median(r.points[:, 2]) / (z0 - d) - 1) < 0.05
    assert r.rotation_rad == pytest.approx(math.radians(pitch), rel=0.1)
    assert np.mean(np.abs(r.points[:, 2] / (z0 - d) - 1) < 0.15) > 0.95          # measured: 99 %
    raw = parallax_points(img, moved, d, CAM, ParallaxConfig(derotate=False))
    assert np.mean(np.abs(raw.points[:, 2] / (z0 - d) - 1) < 0.15) < 0.5         # measured: 24 % and 9 %


def test_an_object_crossing_the_view_is_not_an_obstacle():
    """A textured square right of the FOE sliding sideways (outward, 10 px) in front of a far wall (8 m) while
    the camera moves forward: its horizontal motion reads as a fast expansion in a thin wedge along the
    horizontal axis, i.e. points under a metre away, all along one ray — which ``max_coherence`` rejects."""
    wall = texture(10)
    patch = texture(8)[:40, :40]
    a, b = wall.copy(), forward(wall, 8.0, 0.12)
    a[100:140, 200:240] = patch
    b[100:140, 210:250] = patch
    r = parallax_points(a, b, 0.12, CAM)
    assert r.count >= 3 and r.coherence > 0.97 and not r.obstacle
    loose = parallax_points(a, b, 0.12, CAM, ParallaxConfig(max_coherence=1.0))
    assert loose.obstacle and loose.nearest_m < 1.0
    # A real near plane around the FOE spreads its points: low coherence, an obstacle.
    img = texture(9)
    near = parallax_points(img, forward(img, 1.0, 0.12), 0.12, CAM)
    assert near.obstacle and near.coherence < 0.5


def test_no_texture_no_points_and_no_baseline_is_held():
    flat = np.full((240, 320, 3), 128, np.uint8)
    r = parallax_points(flat, flat, 0.12, CAM)
    assert not r.obstacle and len(r.points) == 0 and not r.held
    img = texture(4)
    r = parallax_points(img, forward(img, 1.0, 0.01), 0.01, CAM)
    assert r.held and not r.obstacle and len(r.points) == 0


def test_stream_compares_frames_a_baseline_apart_and_holds_while_hovering():
    """30 fps at 0.6 m/s toward a plane that starts 2.5 m away, to 1.32 m; then the drone hovers there."""
    img = texture(5)
    mp = MotionParallax()
    z_start, v, fps, n = 2.5, 0.6, 30.0, 60
    depth_at = [z_start - v * i / fps for i in range(n)]
    verdicts = [mp.update(forward(img, z_start, z_start - z), speed_mps=v, t=i / fps) for i, z in enumerate(depth_at)]
    assert all(r.held and not r.obstacle for r in verdicts[:6])   # less than 0.12 m of travel in the history
    assert all(not r.held and abs(r.baseline_m - 0.12) <= 0.021 for r in verdicts[7:])
    # Flagged once the plane is nearer than the stop distance, 1.5 m: give or take 15 % (3 points of ~600
    # make an obstacle, and single tracks err by that much).
    for r, z in zip(verdicts[6:], depth_at[6:]):
        if z > 1.75:
            assert not r.obstacle, z
        elif z < 1.35:
            assert r.obstacle, z
    # Hovering: frames from before the stop are compared while the history (1 s) holds them, then nothing is
    # measured and the last verdict (obstacle) is held.
    last = forward(img, z_start, z_start - depth_at[-1])
    hover = [mp.update(last, speed_mps=0.0, t=(n - 1 + k) / fps) for k in range(1, 40)]
    assert all(r.obstacle for r in hover)
    assert all(r.held and len(r.points) == 0 for r in hover[30:])
    mp.reset()
    assert not mp.update(last, speed_mps=0.0, t=100.0).obstacle


def test_an_obstacle_is_released_only_after_clear_travel():
    """Up to a plane (1.3 m: an obstacle), then backing off at 0.3 m/s: the cue keeps the obstacle until it has
    measured clear over ``release_travel_m`` (0.15 m here) of travel, i.e. until about 1.5 + 0.15 m."""
    img = texture(7)
    mp = MotionParallax(ParallaxConfig(release_travel_m=0.15))
    z_start, fps = 2.3, 30.0
    z, k = z_start, 0
    seen = False
    while z > 1.3:
        z -= 0.6 / fps
        seen = mp.update(forward(img, z_start, z_start - z), speed_mps=0.6, t=k / fps).obstacle
        k += 1
    assert seen
    log = []
    while z < 2.3:
        z += 0.3 / fps
        r = mp.update(forward(img, z_start, z_start - z), speed_mps=-0.3, t=k / fps)
        log.append((z, r.obstacle, r.measured_obstacle, r.held))
        k += 1
    assert all(obs for z, obs, _, _ in log if z < 1.45)
    assert not any(obs for z, obs, _, _ in log if z > 2.0)
    # Released by travel: the first clear verdict comes ≥ 0.15 m after the first clear measurement.
    first_clear_measured = next(z for z, _, m, h in log if not m and not h and z > 1.4)
    first_released = next(z for z, obs, _, _ in log if not obs and z > 1.4)
    assert first_released - first_clear_measured >= 0.15 - 0.011


def test_the_simulator_true_depth_agrees():
    """Two MuJoCo frames of a closed-loop scenario 0.15 m apart: the cue's depth at its tracks against the
    renderer's depth at the same pixels."""
    pytest.importorskip("mujoco")
    from fastobstacle.runtime.closed_loop import SimHooks, scenarios
    from fastobstacle import sim
    from fastobstacle.runtime.fake_tello.physics import Pose

    sc = next(s for s in scenarios(20, seed=0) if s.name == "static-38")   # the photo-textured box
    hooks = SimHooks(sim.CameraConfig(320, 240))
    try:
        hooks.set_scene(sc.scene)
        x, y, z = sc.start
        x += 1.0   # about 1.9 m from the box
        a = hooks.render(Pose(x, y, z, 0.0))
        b = hooks.render(Pose(x + 0.15, y, z, 0.0))
        depth = hooks.oracle_depth()
    finally:
        hooks.close()
    r = parallax_points(a, b, 0.15, hooks.camera.pinhole())
    assert len(r.points) > 100
    # Corners sit on depth edges and are located to about a pixel: each is compared with the best of the
    # true depths in its 3 × 3 neighbourhood.
    uv = np.clip(np.round(r.pixels).astype(int), 1, [318, 238])
    patches = np.stack([depth[uv[:, 1] + dy, uv[:, 0] + dx] for dy in (-1, 0, 1) for dx in (-1, 0, 1)], axis=1)
    rel = np.abs(r.points[:, 2][:, None] / patches - 1).min(axis=1)
    near = patches.min(axis=1) < 2.5          # the box and what is around it (measured: median 7 %)
    assert near.sum() > 40 and np.median(rel[near]) < 0.12 and np.mean(rel[near] < 0.2) > 0.85
    assert np.median(rel) < 0.15              # all, the far walls included (measured: 10 %)
    assert r.obstacle and r.nearest_m < 1.5


def test_bad_input_is_named():
    img = texture()
    with pytest.raises(TypeError, match="previous"):
        parallax_points(img.astype(np.float32), img, 0.1, CAM)
    with pytest.raises(TypeError, match="current"):
        parallax_points(img, [[0]], 0.1, CAM)
    with pytest.raises(ValueError, match="current: shape"):
        parallax_points(img, img[:200], 0.1, CAM)
    with pytest.raises(ValueError, match="camera"):
        parallax_points(img, img, 0.1, Pinhole.from_fov(82.6, 640, 480))
    with pytest.raises(ValueError, match="baseline_m"):
        parallax_points(img, img, float("nan"), CAM)
    with pytest.raises(ValueError, match="previous"):
        parallax_points(img[..., :2], img, 0.1, CAM)
    mp = MotionParallax()
    with pytest.raises(ValueError, match="speed_mps"):
        mp.update(img, speed_mps=float("inf"))
    mp.update(img, speed_mps=0.5, t=1.0)
    with pytest.raises(ValueError, match="t: must increase"):
        mp.update(img, speed_mps=0.5, t=1.0)
    with pytest.raises(ValueError, match="stop_distance"):
        ParallaxConfig(stop_distance=0)
    with pytest.raises(ValueError, match="min_points"):
        ParallaxConfig(min_points=0)
    with pytest.raises(ValueError, match="max_coherence"):
        ParallaxConfig(max_coherence=1.5)
    with pytest.raises(ValueError, match="corner_quality"):
        ParallaxConfig(corner_quality=1.5)
    with pytest.raises(ValueError, match="history_s"):
        MotionParallax(history_s=0)
    with pytest.raises(ValueError, match="baseline_m"):
        ParallaxConfig(baseline_m=0.01)
    with pytest.raises(TypeError, match="config"):
        MotionParallax(config={"stop_distance": 1.0})


def test_plot_marks_points_in_the_path():
    img = texture(6)
    r = parallax_points(img, forward(img, 1.0, 0.12), 0.12, CAM)
    pic = r.plot(img)
    assert pic.shape == (240, 320, 3) and pic.dtype == np.uint8
    assert r.count > 0
    # Every point is drawn (a coloured dot on the grey texture); above the caption nothing else changed.
    changed = (pic != img[..., ::-1]).any(axis=2)
    uv = np.round(r.pixels).astype(int)
    assert changed[uv[:, 1], uv[:, 0]].mean() > 0.95
    coloured = (pic.max(axis=2).astype(int) - pic.min(axis=2)) > 40
    assert coloured[uv[:, 1], uv[:, 0]].mean() > 0.9
    far = np.ones_like(changed)
    for u, v in uv:
        far[max(v - 5, 0):v + 6, max(u - 5, 0):u + 6] = False
    assert not changed[:220][far[:220]].any()


def test_the_tello_resolution_gives_the_verdicts_of_the_working_one():
    """The same flights rendered at 320 × 240 and at the Tello's 960 × 720: the cue shrinks the big frames to its
    working width (320) with the pinhole, so its verdicts agree frame by frame. Measured on the five
    collision-course static/wall flights of plan seed 11 (10 fps): 91–100 % of frames agree, first detections
    within 4 frames (0.4 s); stated: ≥ 85 % per flight and ≥ 95 % over all."""
    pytest.importorskip("mujoco")
    from fastobstacle import sim
    from fastobstacle.eval.flights import _forward_speed, flight_plan

    plan = [p for p in flight_plan(seed=11) if p[0] in ("static", "walls_windows")
            and sim.make_flight(p[0], p[2]).intended_collision][1:4]
    agree = total = 0
    fired = 0
    for category, _, fseed in plan:
        flight = sim.make_flight(category, fseed)
        verdicts = {}
        for w, h in ((320, 240), (960, 720)):
            cue = MotionParallax(ParallaxConfig())
            out = []
            for t, frame, _ in sim.fly(flight, sim.CameraConfig(w, h), fps=10):
                r = cue.update(frame.rgb, speed_mps=_forward_speed(flight.trajectory, t), t=t)
                if w == 960 and len(r.pixels):
                    assert r.pixels[:, 0].max() > 320 or r.pixels[:, 1].max() > 240   # pixels of the input frame
                out.append(r.obstacle)
            verdicts[w] = np.array(out)
        same = verdicts[320] == verdicts[960]
        assert same.mean() >= 0.85, (category, same.mean())
        agree += int(same.sum())
        total += same.size
        fired += int(verdicts[960].any())
    assert agree / total >= 0.95 and fired >= 2


def test_working_width_zero_tracks_at_full_size_and_is_checked():
    with pytest.raises(InvalidInputError, match="working_width"):
        ParallaxConfig(working_width=-1)
    cue = MotionParallax(ParallaxConfig(working_width=0))
    img = texture()
    big = cv2.resize(img, (img.shape[1] * 2, img.shape[0] * 2))
    cue.update(big, speed_mps=0.5, t=0.0)
    r = cue.update(big, speed_mps=0.5, t=0.5)
    assert r.baseline_m > 0

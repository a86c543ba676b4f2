"""Ground truth: the projected target box against the target's segmentation, and the forward-corridor
label on small hand-built scenes whose answers are known."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("mujoco")

from fastobstacle import InvalidInputError, sim  # noqa: E402
from fastobstacle.sim.datasets import make_flight  # noqa: E402

PLAIN_LAB = sim.Room.lab(floor_texture=None, wall_texture=None)


def _lab(*obstacles: sim.Obstacle) -> sim.Scene:
    return sim.Scene(room=PLAIN_LAB, obstacles=obstacles)


# ------------------------------------------------------------------------------------------- target box

def test_projected_box_contains_the_target_segmentation():
    cam = sim.CameraConfig(160, 120)
    checked = 0
    for seed in range(4):
        rng = np.random.default_rng(seed)
        scene = _lab(sim.quadrotor("target", (3.0, 0.0, 1.0), movable=True))
        with sim.World(scene, cam) as w:
            for _ in range(4):
                w.set_ego((0.5, float(rng.uniform(-1, 1)), float(rng.uniform(0.6, 1.4))), yaw=float(rng.uniform(-0.3, 0.3)))
                w.place("target", (float(rng.uniform(1.5, 6.5)), float(rng.uniform(-1.2, 1.2)), float(rng.uniform(0.5, 1.5))),
                        yaw=float(rng.uniform(-math.pi, math.pi)))
                f = w.render(depth=False, segmentation=True)
                lab = sim.target_box(w, f)
                rows, cols = np.nonzero(np.isin(f.geom, w.obstacle_geoms["target"]))
                if len(rows) == 0:
                    continue
                assert lab.box is not None and lab.visible and lab.visible_pixels == len(rows)
                x0, y0, x1, y1 = lab.box
                # Every target pixel's centre lies inside the projected 3-D box: the drone is inside that box.
                assert np.all((cols + 0.5 >= x0) & (cols + 0.5 <= x1) & (rows + 0.5 >= y0) & (rows + 0.5 <= y1))
                if not lab.truncated:
                    # ...and the box is not much larger than the drone: the geoms fill the box's extent.
                    assert (cols.max() + 1 - cols.min()) > 0.5 * (x1 - x0)
                    assert (rows.max() + 1 - rows.min()) > 0.3 * (y1 - y0)
                checked += 1
    assert checked >= 10


def test_box_distance_yolo_and_hidden_targets():
    cam = sim.CameraConfig(160, 120)
    wall = sim.wall("w", (2.5, 2.0), (2.5, -2.0), height=2.0)
    scene = _lab(sim.quadrotor("target", (4.0, 0.0, 1.0), movable=True), wall)
    with sim.World(scene, cam) as w:
        w.set_ego((1.0, 0.0, 1.0))
        w.place("target", (1.8, 0.0, 1.0))
        f = w.render(depth=False, segmentation=True)
        lab = sim.target_box(w, f)
        # Straight ahead, the camera 5 cm in front of the body: 0.75 m from camera to target centre.
        assert lab.distance == pytest.approx(0.75, abs=1e-9)
        fx, fy, cx, cy = cam.intrinsics
        # The box's near face (0.75 − 0.3 m from the camera) spans the projection: ±0.5 m wide, ±0.15 m high.
        assert lab.box_full[0] == pytest.approx(cx - fx * 0.5 / 0.45) and lab.truncated
        assert lab.box == (0.0, pytest.approx(cy - fy * 0.15 / 0.45), 160.0, pytest.approx(cy + fy * 0.15 / 0.45))
        c, xc, yc, bw, bh = lab.yolo(160, 120).split()
        assert c == "0" and float(xc) == pytest.approx(0.5, abs=1e-6) and float(bw) == pytest.approx(1.0)
        assert float(bh) == pytest.approx((lab.box[3] - lab.box[1]) / 120, abs=1e-6)
        # Behind the wall: projected, but not visible, so no YOLO line.
        w.place("target", (4.0, 0.0, 1.0))
        hidden = sim.target_box(w, w.render(depth=False, segmentation=True))
        assert hidden.box is not None and hidden.visible_pixels == 0 and not hidden.visible and hidden.yolo(160, 120) is None
        # Behind the camera: no box at all.
        w.place("target", (0.3, 0.0, 1.0))
        behind = sim.target_box(w, w.render(depth=False, segmentation=True))
        assert behind.box is None and not behind.visible
    with pytest.raises(InvalidInputError, match="name"):
        sim.target_box(w, f, "nobody")


# ------------------------------------------------------------------------------------------- corridor

def _corridor(scene: sim.Scene, ego=(1.0, 0.0, 1.0), yaw=0.0, t=0.0, **kw) -> sim.CorridorLabel:
    with sim.World(scene, sim.CameraConfig(8, 6)) as w:
        w.set_time(t)
        w.set_ego(ego, yaw=yaw)
        return sim.corridor(w, **kw)


def test_corridor_box_ahead_beside_and_below():
    # Corridor: 1.5 m ahead of x = 1.0, |y| ≤ 0.3, z in [0.8, 1.2].
    ahead = _corridor(_lab(sim.box("b", (2.0, 0.0), (0.5, 0.6, 2.0))))
    assert ahead.obstacle and ahead.obstacles == ("b",) and ahead.categories == ("box",)
    assert ahead.nearest == pytest.approx(0.75, abs=2e-3)  # its face at x = 1.75
    assert _corridor(_lab(sim.box("b", (2.0, 0.55), (0.5, 0.6, 2.0)))).obstacle  # overlaps 5 cm
    assert not _corridor(_lab(sim.box("b", (2.0, 0.65), (0.5, 0.6, 2.0)))).obstacle  # 5 cm clear
    assert _corridor(_lab(sim.box("b", (2.7, 0.0), (0.5, 0.6, 2.0)))).nearest == pytest.approx(1.45, abs=2e-3)
    assert not _corridor(_lab(sim.box("b", (2.8, 0.0), (0.5, 0.6, 2.0)))).obstacle  # its face at 2.55: beyond reach
    # A 75 cm box (SPEC §8) is under a corridor flown at 1.0 m but in one flown at 0.9 m.
    low = _lab(sim.field_test_box("b", (2.0, 0.0), "60x50x75"))
    assert not _corridor(low).obstacle
    assert _corridor(low, ego=(1.0, 0.0, 0.9)).obstacle


def test_corridor_exact_for_turned_boxes_and_cylinders():
    # A 0.4 m square turned 45°: its corner reaches 0.2·√2 = 0.283 m from its centre.
    turned = lambda y: _lab(sim.box("b", (2.0, y), (0.4, 0.4, 2.0), yaw=math.pi / 4))  # noqa: E731
    assert _corridor(turned(0.57)).obstacle and not _corridor(turned(0.60)).obstacle
    assert _corridor(turned(0.0)).nearest == pytest.approx(1.0 - 0.2 * math.sqrt(2), abs=2e-3)
    # A pillar of radius 0.2: touching the side at 0.45, clear at 0.55.
    assert _corridor(_lab(sim.pillar("p", (2.0, 0.45), radius=0.2))).obstacle
    assert not _corridor(_lab(sim.pillar("p", (2.0, 0.55), radius=0.2))).obstacle
    # Beyond the far corner (2.5, 0.3) diagonally, 0.212 m from it: a bounding box would say yes, the circle no.
    assert not _corridor(_lab(sim.pillar("p", (2.65, 0.45), radius=0.2))).obstacle
    assert _corridor(_lab(sim.pillar("p", (2.6, 0.4), radius=0.2))).obstacle  # 0.141 m from the corner


def test_corridor_walls_doors_and_windows():
    def partition(*ops):
        return _lab(sim.wall("w", (2.0, 2.0), (2.0, -2.0), height=2.0, openings=ops))

    win = lambda fill: sim.Opening("window", 2.0, 1.2, 0.5, 1.5, fill=fill)  # noqa: E731
    door = lambda fill: sim.Opening("door", 2.0, 1.0, 0.0, 1.9, fill=fill)  # noqa: E731
    solid = _corridor(partition())
    assert solid.obstacle and solid.categories == ("wall",) and solid.nearest == pytest.approx(0.94, abs=2e-3)
    pane = _corridor(partition(win(True)))
    assert pane.obstacle and pane.categories == ("window",)
    assert not _corridor(partition(win(False))).obstacle  # an open window: the corridor fits through
    assert _corridor(partition(door(True))).categories == ("door",)
    assert not _corridor(partition(door(False))).obstacle
    # The room's own end wall counts too, once it is within reach.
    assert _corridor(_lab(), ego=(5.8, 0.0, 1.0)).categories == ("room_wall",)
    assert not _corridor(_lab(), ego=(5.6, 0.0, 1.0)).obstacle


def test_corridor_follows_heading_and_moving_obstacles():
    side = _lab(sim.box("b", (1.0, 1.5), (0.4, 0.4, 2.0)))
    assert not _corridor(side).obstacle
    assert _corridor(side, yaw=math.pi / 2).obstacle  # facing +y now
    crossing = _lab(sim.mover("m", (2.0, -1.5, 1.0), (2.0, 1.5, 1.0), speed=1.0))
    assert not _corridor(crossing, t=0.0).obstacle
    mid = _corridor(crossing, t=1.5)
    assert mid.obstacle and mid.categories == ("mover",) and mid.nearest == pytest.approx(0.8, abs=2e-3)
    assert not _corridor(crossing, t=3.0).obstacle
    with pytest.raises(InvalidInputError, match="distance"):
        _corridor(crossing, distance=0.0)


@pytest.mark.parametrize("category", ["static", "moving_hover", "moving_flying", "walls_windows"])
def test_flight_scripts_agree_with_the_geometric_labels(category):
    # Each scripted flight either was built to put something in the corridor or to keep it clear; the
    # per-frame labels computed from the geometry must say the same.
    for seed in range(4):
        flight = make_flight(category, seed)
        with sim.World(flight.scene, sim.CameraConfig(8, 6)) as w:
            seen = False
            for k in range(int(flight.duration * 5) + 1):
                t = k / 5
                pos, yaw = flight.trajectory.pose(t)
                w.set_time(t)
                w.set_ego(pos, yaw=yaw)
                seen |= sim.corridor(w, 1.5).obstacle
        assert seen == flight.intended_collision, (category, seed)

"""Algorithm 1 end to end against the NumPy + cv2.resize + sklearn reference (SPEC §1)."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest
from _reference import algorithm1_reference, normalize_reference

import fastobstacle as fo
from fastobstacle.viz.panels import CAPTION_HEIGHT
from fastobstacle import _core
from fastobstacle.io.samples import Box, Room, render_depth


def random_scene(rng: np.random.Generator, shape=(240, 320)) -> np.ndarray:
    room = Room(width=float(rng.uniform(2.5, 6)), height=float(rng.uniform(2, 4)), length=float(rng.uniform(4, 12)),
                floor=float(rng.uniform(0.5, 1.5)))
    boxes = []
    for _ in range(int(rng.integers(0, 5))):
        size = (float(rng.uniform(0.2, 1.5)), float(rng.uniform(0.3, 1.5)), float(rng.uniform(0.2, 1.0)))
        centre = (float(rng.uniform(-room.width / 2, room.width / 2)), room.floor - size[1] / 2 - float(rng.uniform(0, 0.8)),
                  float(rng.uniform(0.5, room.length - 0.5)))
        boxes.append(Box(centre, size))
    cam = (float(rng.uniform(-0.5, 0.5)), float(rng.uniform(-0.2, 0.3)), float(rng.uniform(0.0, 1.0)))
    return render_depth(cam, boxes, room=room, shape=shape)


def depth_maps(n: int, seed: int):
    """Rendered rooms (most), smooth random fields, noise, a few other sizes, float32 and float64."""
    rng = np.random.default_rng(seed)
    for i in range(n):
        kind = i % 5
        shape = (240, 320) if i % 7 else tuple(int(x) for x in rng.choice([(120, 160), (480, 640), (200, 260)]))
        if kind < 3:
            d = random_scene(rng, shape)
        elif kind == 3:
            small = rng.uniform(0.1, 1.0, (6, 8))
            d = cv2.resize(small, (shape[1], shape[0]), interpolation=cv2.INTER_CUBIC).astype(np.float32)
        else:
            d = rng.uniform(0.01, 1.0, shape).astype(np.float32)
        if i % 4 == 3:
            d = d.astype(np.float64)
        yield i, d


def reference_kwargs(cfg: fo.ObstacleConfig) -> dict:
    return dict(grid_shape=cfg.grid_shape, eps=cfg.eps, min_samples=cfg.min_samples, coord_scale=cfg.coord_scale,
                cluster_fraction=cfg.cluster_fraction, max_mean_depth=cfg.max_mean_depth,
                pixel_max_depth=cfg.pixel_max_depth, roi=cfg.roi.resolve(cfg.grid_shape), roi_threshold=cfg.roi_threshold)


@pytest.mark.parametrize("chunk", range(5))
def test_parity_with_reference_on_500_depth_maps(chunk):
    detectors: dict = {}
    obstacles = 0
    for i, depth in depth_maps(500, seed=99):
        if i // 100 != chunk:
            continue
        cfg = fo.ObstacleConfig.reference(depth.shape)
        det = detectors.setdefault(depth.shape, fo.ObstacleDetector(cfg))
        ours = det.detect(depth)
        ref = algorithm1_reference(depth, **reference_kwargs(cfg))
        msg = f"map {i} {depth.dtype} {depth.shape}"
        # The resize is bit-exact with cv2.resize, so the grids, and everything after them, are identical.
        np.testing.assert_array_equal(ours.grid, ref["grid"], err_msg=msg)
        np.testing.assert_array_equal(ours.labels, ref["labels"], err_msg=msg)
        np.testing.assert_array_equal(ours.foreground, ref["foreground"], err_msg=msg)
        assert ours.roi_fraction == ref["roi_fraction"], msg
        assert ours.obstacle == ref["obstacle"], msg
        np.testing.assert_array_equal(ours.clusters.labels, ref["labels_present"][ref["order"]], err_msg=msg)
        np.testing.assert_array_equal(ours.clusters.mean_depths, ref["means"][ref["order"]], err_msg=msg)
        obstacles += ours.obstacle
    assert 0 < obstacles < 100  # both decisions occur


def test_given_the_same_grid_labels_foreground_and_decision_are_identical():
    rng = np.random.default_rng(5)
    for _ in range(20):
        depth = random_scene(rng)
        res = fo.ObstacleDetector().detect(depth)
        ref = algorithm1_reference(depth, grid=res.grid)
        np.testing.assert_array_equal(res.labels, ref["labels"])
        np.testing.assert_array_equal(res.foreground, ref["foreground"])
        assert res.obstacle == ref["obstacle"]


def test_normalisation_is_bytewise_the_reference():
    rng = np.random.default_rng(11)
    for dtype in (np.float32, np.float64):
        for _ in range(30):
            d = (rng.uniform(0, 1, (37, 53)) ** 3 * rng.uniform(0.1, 100)).astype(dtype)
            np.testing.assert_array_equal(_core.normalize_depth(d), normalize_reference(d))


def test_resize_is_bit_exact_with_cv2_inter_linear():
    rng = np.random.default_rng(21)
    for _ in range(300):
        h, w = int(rng.integers(1, 300)), int(rng.integers(1, 300))
        oh, ow = int(rng.integers(1, h + 1)), int(rng.integers(1, w + 1))
        img = rng.integers(0, 256, (h, w), dtype=np.uint8)
        if rng.random() < 0.5:  # smooth content too, where rounding of the weights matters more
            img = cv2.GaussianBlur(img, (0, 0), 3)
        np.testing.assert_array_equal(_core.resize_bilinear_u8(img, oh, ow), cv2.resize(img, (ow, oh), interpolation=cv2.INTER_LINEAR),
                                      err_msg=f"{h}x{w} -> {oh}x{ow}")


def test_reference_preset_holds_spec_values():
    c = fo.ObstacleConfig.reference()
    assert c.grid_shape == (80, 60)
    assert (c.eps, c.min_samples, c.coord_scale) == (5.0, 10, (2.0, 2.0))
    assert (c.cluster_fraction, c.max_mean_depth, c.pixel_max_depth, c.roi_threshold) == (0.5, 96.0, 256.0, 0.3)
    assert c.roi.resolve(c.grid_shape) == (10, 30, 20, 40)
    assert c.normalization == "minmax"
    with pytest.raises(dataclasses.FrozenInstanceError):
        c.eps = 3.0  # type: ignore[misc]


def test_reference_for_other_sizes_keeps_the_swapped_grid_and_roi_place():
    c = fo.ObstacleConfig.reference((480, 640))
    assert c.grid_shape == (160, 120)
    assert c.roi.resolve(c.grid_shape) == (20, 60, 40, 80)


def test_near_box_is_an_obstacle_and_clear_room_is_not():
    room = Room()
    box = Box((0.0, 0.3, 1.6), (0.8, 1.4, 0.5))
    det = fo.ObstacleDetector()
    near = det.detect(render_depth((0, 0.4, 0.3), [box], room=room))
    clear = det.detect(render_depth((0, 0.4, 0.3), [], room=room))
    assert near.obstacle and near.roi_fraction > 0.3
    assert not clear.obstacle


def test_constant_map_is_defined_as_no_obstacle():
    res = fo.ObstacleDetector().detect(np.full((240, 320), 0.5, np.float32))
    assert res.constant_input and not res.obstacle
    assert not res.foreground.any() and (res.grid == 0).all()


def test_metric_mode_tells_near_wall_from_far_wall():
    # A wall filling the view: min–max normalisation cannot tell 0.5 m from 8 m, a fixed range can.
    rng = np.random.default_rng(0)
    ref, metric = fo.ObstacleDetector(), fo.ObstacleDetector(fo.ObstacleConfig.metric(0.2, 10.0))
    ramp = np.linspace(0, 0.05, 320, dtype=np.float32)[None, :] + rng.normal(0, 0.002, (240, 320)).astype(np.float32)
    near, far = 0.5 + ramp, 8.0 + ramp
    assert ref.detect(near).obstacle == ref.detect(far).obstacle
    assert metric.detect(near).obstacle and not metric.detect(far).obstacle


def test_result_carries_stage_timings_and_stats():
    res = fo.ObstacleDetector().detect(random_scene(np.random.default_rng(1)))
    assert set(res.timings_ms) == {"normalize", "resize", "dbscan", "select", "total"}
    assert all(v >= 0 for v in res.timings_ms.values())
    assert res.timings_ms["total"] >= res.timings_ms["dbscan"]
    assert len(res.clusters) == len(np.unique(res.labels))
    assert res.clusters.sizes.sum() == res.labels.size
    assert np.all(np.diff(res.clusters.mean_depths) >= 0)


def test_plot_draws_roi_in_red_on_obstacle_and_green_otherwise():
    det = fo.ObstacleDetector()
    near = render_depth((0, 0.4, 0.3), [Box((0.0, 0.3, 1.6), (0.8, 1.4, 0.5))])
    res = det.detect(near)
    img = res.plot(near)
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[0] == 240 + CAPTION_HEIGHT
    # The ROI's top-left corner on the depth panel: rows 10/80 and cols 20/60 of 240 × 320.
    y, x = round(10 * 3), round(20 * 320 / 60)
    assert tuple(img[y, x + 5]) == (0, 0, 255)
    clear = det.detect(render_depth((0, 0.4, 0.3), []))
    assert tuple(clear.plot()[y, x + 5]) == (0, 200, 0)

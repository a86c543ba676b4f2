"""Relative depth made metric by the motion cue: the fit against closed-form maps, its guards, and in the
simulator a 'relative model' made from true depth by an unknown map coming back metric while flying."""

from __future__ import annotations

import numpy as np
import pytest

from fastobstacle.depth.model import decode
from fastobstacle.errors import InvalidInputError
from fastobstacle.obstacles.metric_scale import MotionScaledDepth, ScaleConfig, fit_inverse_affine


def test_fit_recovers_an_affine_map_in_inverse_depth_despite_outliers():
    rng = np.random.default_rng(0)
    z = rng.uniform(0.5, 6.0, 200)
    inv_rel = (1 / z - 0.1) / 0.4                 # 1/z = 0.4·inv_rel + 0.1
    inv_z = 1 / z
    inv_z[:15] = rng.uniform(0, 3, 15)            # bad tracks
    a, b, used, rms = fit_inverse_affine(inv_rel, inv_z)
    assert a == pytest.approx(0.4, rel=1e-6) and b == pytest.approx(0.1, abs=1e-6)
    assert used <= 190 and rms < 1e-6


def test_fit_refuses_what_cannot_fix_a_positive_slope():
    assert fit_inverse_affine(np.ones(10), np.linspace(0.1, 1, 10)) is None        # no spread
    assert fit_inverse_affine(np.linspace(1, 2, 10), np.linspace(1, 0.1, 10)) is None   # reversed order
    assert fit_inverse_affine(np.array([1.0, 2.0]), np.array([1.0, 2.0])) is None  # too few


def _plane_points(z_of, n=60, shape=(240, 320), seed=0):
    rng = np.random.default_rng(seed)
    px = np.c_[rng.uniform(0, shape[1], n), rng.uniform(0, shape[0], n)]
    z = z_of(px)
    return px, z


def test_update_makes_a_relative_map_metric_and_holds_then_expires():
    yy, xx = np.mgrid[0:240, 0:320]
    true = (1.0 + 3.0 * xx / 320).astype(np.float32)
    rel = decode((2.0 / true + 0.3).astype(np.float32), "relative_inverse")    # an unknown affine disparity
    s = MotionScaledDepth(ScaleConfig(smoothing_s=0.0, hold_s=1.0))
    px, z = _plane_points(lambda p: 1.0 + 3.0 * np.floor(p[:, 0]) / 320)
    assert s.update(rel, px[:5], z[:5], image_shape=(240, 320), t=0.0) is None   # too few points: no guess
    m = s.update(rel, px, z, image_shape=(240, 320), t=0.1)
    assert m is not None and np.abs(m / true - 1).max() < 0.02
    held = s.update(rel, np.zeros((0, 2)), np.zeros(0), image_shape=(240, 320), t=0.9)   # hovering: the fit is kept
    assert held is not None and np.allclose(held, m)
    assert s.update(rel, np.zeros((0, 2)), np.zeros(0), image_shape=(240, 320), t=1.2) is None   # older than hold_s
    # pixel coordinates of another image size are scaled to the depth map's
    s.reset()
    m2 = s.update(rel, px * 3, z, image_shape=(720, 960), t=2.0)
    assert m2 is not None and np.abs(m2 / true - 1).max() < 0.02


@pytest.mark.parametrize("kwargs, match", [({"min_points": 2}, "min_points"), ({"hold_s": 0}, "hold_s"),
                                           ({"far_m": 0.05}, "far_m"), ({"outlier_mad": -1}, "outlier_mad")])
def test_bad_config_is_named(kwargs, match):
    with pytest.raises(InvalidInputError, match=match):
        ScaleConfig(**kwargs)


def test_bad_update_input_is_named():
    s = MotionScaledDepth()
    with pytest.raises(InvalidInputError, match="relative"):
        s.update(np.ones(5), np.zeros((0, 2)), np.zeros(0), image_shape=(240, 320), t=0.0)
    with pytest.raises(InvalidInputError, match="pixels/z"):
        s.update(np.ones((4, 4)), np.zeros((3, 2)), np.zeros(2), image_shape=(240, 320), t=0.0)


MAPS = {"affine disparity": lambda z: 3.0 / z + 0.7, "power law": lambda z: (1.0 / z) ** 0.7}


@pytest.mark.parametrize("map_name", list(MAPS))
def test_in_flight_a_relative_model_comes_back_metric(map_name):
    """Every flight of four categories' first flights at two plan seeds: the cue's points fix the scale of true
    depth seen through an unknown monotone map. Measured (seeds 1, 2): per-frame median error 1–10 %, 90th
    percentile ≤ 18 %; stated: the median over frames < 10 % and its 90th percentile < 25 % on every flight,
    with no metric depth only in the first frames (no baseline yet)."""
    pytest.importorskip("mujoco")
    from fastobstacle import sim
    from fastobstacle.eval.flights import _forward_speed, flight_plan
    from fastobstacle.obstacles.parallax import MotionParallax, ParallaxConfig

    cam = sim.CameraConfig(320, 240)
    fn = MAPS[map_name]
    for seed in (1, 2):
        plan = [p for p in flight_plan(seed=seed) if p[0] in ("static", "walls_windows", "moving_flying")][:3]
        for category, _, fseed in plan:
            flight = sim.make_flight(category, fseed)
            cue = MotionParallax(ParallaxConfig(), camera=cam.pinhole())
            scaler = MotionScaledDepth()
            errors, unscaled = [], 0
            for t, frame, _ in sim.fly(flight, cam, fps=5):
                z = np.where(np.isfinite(frame.depth), frame.depth, 60.0)
                rel = decode(fn(z).astype(np.float32), "relative_inverse")
                r = cue.update(frame.rgb, speed_mps=_forward_speed(flight.trajectory, t), t=t)
                m = scaler.update(rel, r.pixels, r.points[:, 2], image_shape=(240, 320), t=t)
                if m is None:
                    unscaled += 1
                    continue
                ok = (z > 0.3) & (z < 8)
                errors.append(float(np.median(np.abs(m[ok] / z[ok] - 1))))
            assert unscaled <= 4, (seed, category)
            assert np.median(errors) < 0.10 and np.quantile(errors, 0.9) < 0.25, (seed, category, np.median(errors))


def test_motion_scaled_perception_runs_algorithm1_on_metric_depth():
    """A relative 'model' that sees a wall 1 m ahead through an unknown map: once the cue's points (here
    given directly) fix the scale, the path preset stops for it; before, only the cue decides."""
    from dataclasses import dataclass

    from fastobstacle.obstacles.config import obstacle_config
    from fastobstacle.obstacles.decision import Stamped
    from fastobstacle.obstacles.fusion import motion_scaled_perception

    @dataclass
    class _D:
        depth: np.ndarray

    class Wall:
        def predict(self, rgb, color="rgb"):
            yy, xx = np.mgrid[0:240, 0:320]
            z = (1.0 + 0.2 * xx / 320).astype(np.float32)
            return _D(decode((0.5 / z + 2.0).astype(np.float32), "relative_inverse"))

    class Cue:
        camera = None

        def __init__(self):
            self.n = 0

        def update(self, frame, *, speed_mps, t):
            from types import SimpleNamespace

            self.n += 1
            if self.n == 1:   # first frame: nothing measured yet
                return SimpleNamespace(obstacle=False, pixels=np.zeros((0, 2)), points=np.zeros((0, 3)))
            rng = np.random.default_rng(self.n)
            px = np.c_[rng.uniform(0, 320, 40), rng.uniform(0, 240, 40)]
            z = 1.0 + 0.2 * np.floor(px[:, 0]) / 320
            return SimpleNamespace(obstacle=False, pixels=px, points=np.c_[np.zeros((40, 2)), z])

    perceive = motion_scaled_perception(Wall(), obstacle_config("path", stop_distance=1.5), Cue(), lambda: 0.5)
    img = np.zeros((240, 320, 3), np.uint8)
    first = perceive(Stamped(img, 0.0, 0))
    assert not first.obstacle and first.detail.metric_depth is None
    second = perceive(Stamped(img, 0.1, 1))
    assert second.obstacle and second.detail.metric_depth is not None
    assert abs(float(np.median(second.detail.metric_depth)) - 1.1) < 0.05

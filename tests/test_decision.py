"""The Decision protocol shared by every per-frame result, and the pipeline's Perception contract."""

from __future__ import annotations

import numpy as np
import pytest
from _onnx_models import linear_depth_model

import fastobstacle as fo
from fastobstacle.obstacles.decision import Decision, Perception
from fastobstacle.obstacles.fusion import FusedDetail
from fastobstacle.obstacles.monocular import MonocularObstacleDetector, MonocularResult
from fastobstacle.obstacles.parallax import MotionParallax, ParallaxResult


def _check(d: object) -> None:
    assert isinstance(d, Decision)
    assert type(d.obstacle) is bool
    assert isinstance(d.score, float) and 0.0 <= d.score <= 1.0
    assert isinstance(d.timings_ms, dict) and all(isinstance(v, float) for v in d.timings_ms.values())


@pytest.fixture(scope="module")
def monocular(tmp_path_factory):
    p = tmp_path_factory.mktemp("m") / "m.onnx"
    linear_depth_model(p, weights=(1.0, 1.0, 1.0), bias=0.2, size=(96, 128))
    img = np.full((240, 320, 3), 220, np.uint8)
    img[20:120, 100:220] = 10
    return MonocularObstacleDetector(fo.DepthModel.from_onnx(p)).detect(img, color="rgb"), img


def test_every_result_is_a_decision(monocular):
    res, img = monocular
    depth = np.full((240, 320), 5.0, np.float32)
    depth[60:160, 120:200] = 0.5
    o = fo.ObstacleDetector().detect(depth)
    _check(o)
    assert o.score == o.roi_fraction

    assert isinstance(res, MonocularResult)
    _check(res)
    assert res.obstacle is bool(res.algorithm1.obstacle) and res.score == res.algorithm1.roi_fraction

    mp = MotionParallax()
    first = mp.update(img, speed_mps=0.5, t=0.0)
    assert isinstance(first, ParallaxResult)
    _check(first)
    assert first.score == 0.0                     # nothing measured yet
    second = mp.update(img, speed_mps=0.5, t=0.5)  # 0.25 m of travel, a static image: measured, clear
    _check(second)

    fused = FusedDetail(res, second)
    _check(fused)
    assert fused.obstacle == (res.obstacle or second.obstacle) and fused.score == res.score
    assert fused.timings_ms["total"] == pytest.approx(res.timings_ms["total"] + second.timings_ms.get("total", 0.0))
    assert not isinstance(object(), Decision)


def test_perception_validates_and_wraps_a_decision(monocular):
    res, _ = monocular
    p = Perception.of(res)
    assert p.obstacle is res.obstacle and p.score == res.score and p.detail is res
    assert Perception(np.bool_(True), np.float32(0.25)).obstacle is True
    with pytest.raises(TypeError, match="Perception.obstacle"):
        Perception(1, 0.5)            # an int is not a decision
    with pytest.raises(TypeError, match="Perception.score"):
        Perception(True, None)
    with pytest.raises(ValueError, match="Perception.score"):
        Perception(True, float("nan"))
    with pytest.raises(AttributeError):
        p.obstacle = False            # frozen

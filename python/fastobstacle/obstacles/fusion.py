"""Perception adapters for the real-time loop: Algorithm 1 on a depth model, fused with the motion cue."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any
import numpy as np


def monocular_perception(detector: Any):
    """``perceive(frame)`` for the pipeline from a :class:`~fastobstacle.monocular.MonocularObstacleDetector`:
    RGB frame → ``(obstacle, roi_fraction, MonocularResult)``."""
    def perceive(frame: np.ndarray):
        r = detector.detect(frame, color="rgb")
        return r.is_obstacle, r.obstacle.roi_fraction, r
    return perceive


@dataclass(frozen=True)
class FusedDetail:
    """What :func:`fused_perception` saw in one frame: the depth model's verdict and the motion cue's."""

    monocular: Any
    parallax: Any

    @property
    def obstacle(self) -> bool:
        return bool(self.monocular.is_obstacle or self.parallax.obstacle)


def forward_speed(link: Any) -> float:
    """The drone's forward speed (m/s) from its last state packet: ``vgx`` is in dm/s."""
    try:
        return float(link.state().get("vgx", 0)) / 10.0
    except (TypeError, ValueError):
        return 0.0


def fused_perception(detector: Any, parallax: Any, speed: Any):
    """``perceive(frame)``: the depth model → Algorithm 1, *or* the motion-parallax cue
    (:class:`fastobstacle.parallax.MotionParallax`, fed ``speed()`` in m/s) — an obstacle when either sees one.
    The depth model misses thin and oddly textured obstacles; the motion cue is blind while hovering and on
    textureless walls: each covers the other's gap (README, "Flying"). RGB frame →
    ``(obstacle, roi_fraction, FusedDetail)``; ``roi_fraction`` stays the depth model's."""
    def perceive(frame: np.ndarray):
        r = detector.detect(frame, color="rgb")
        p = parallax.update(frame, speed_mps=speed())
        d = FusedDetail(r, p)
        return d.obstacle, r.obstacle.roi_fraction, d
    return perceive


def link_perception(detector: Any, link: Any, *, motion_cue: bool = True, stop_distance: float = 1.5,
                    camera: Any = None):
    """The flying perception on a :class:`~fastobstacle.tello.TelloLink`: :func:`fused_perception` with a fresh
    motion cue fed the link's forward speed, or the depth model alone (``motion_cue=False``). One per flight:
    the cue's frame history must not span two scenes."""
    if not motion_cue:
        return monocular_perception(detector)
    from fastobstacle.obstacles.parallax import MotionParallax, ParallaxConfig

    parallax = MotionParallax(ParallaxConfig(stop_distance=stop_distance), camera=camera)
    return fused_perception(detector, parallax, lambda: forward_speed(link))

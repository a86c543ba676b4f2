"""Perception adapters for the real-time loop: Algorithm 1 on a depth model, fused with the motion cue.

Each returns a pipeline ``perceive(frame: Stamped) -> Perception`` function
(:class:`~fastobstacle.obstacles.decision.Perception`): the frame comes with its capture time, which the
motion cue integrates the forward speed over.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np

from fastobstacle.obstacles.decision import Perceive, Perception

if TYPE_CHECKING:
    from fastobstacle.geometry.camera import Pinhole
    from fastobstacle.obstacles.monocular import MonocularResult
    from fastobstacle.obstacles.parallax import MotionParallax, ParallaxResult
    from fastobstacle.obstacles.decision import Stamped

class MonocularDetector(Protocol):
    """What the adapters need of a :class:`~fastobstacle.obstacles.monocular.MonocularObstacleDetector`."""

    def detect(self, image: np.ndarray, *, color: str | None = None) -> MonocularResult: ...


class StateLink(Protocol):
    """What :func:`forward_speed` needs of a :class:`~fastobstacle.runtime.tello.link.TelloLink`: its last
    state packet as a mapping (``vgx`` in dm/s)."""

    def state(self) -> Mapping[str, object]: ...


def monocular_perception(detector: MonocularDetector) -> Perceive:
    """``perceive(frame)`` for the pipeline from a :class:`~fastobstacle.obstacles.monocular.MonocularObstacleDetector`:
    RGB frame → ``Perception(obstacle, roi_fraction, MonocularResult)``."""
    def perceive(frame: Stamped) -> Perception:
        return Perception.of(detector.detect(frame.frame, color="rgb"))
    return perceive


@dataclass(frozen=True)
class FusedDetail:
    """What :func:`fused_perception` saw in one frame: the depth model's verdict and the motion cue's (a
    :class:`~fastobstacle.obstacles.decision.Decision`: an obstacle when either sees one, scored by the depth
    model's ROI share)."""

    monocular: MonocularResult
    parallax: ParallaxResult

    @property
    def obstacle(self) -> bool:
        return bool(self.monocular.obstacle or self.parallax.obstacle)

    @property
    def score(self) -> float:
        return float(self.monocular.score)

    @property
    def timings_ms(self) -> dict[str, float]:
        m = float(self.monocular.timings_ms.get("total", 0.0))
        p = float(self.parallax.timings_ms.get("total", 0.0))
        return {"monocular": m, "parallax": p, "total": m + p}


def forward_speed(link: StateLink) -> float:
    """The drone's forward speed (m/s) from its last state packet: ``vgx`` is in dm/s."""
    try:
        return float(link.state().get("vgx", 0)) / 10.0   # type: ignore[arg-type]
    except (TypeError, ValueError):
        return 0.0


def fused_perception(detector: MonocularDetector, parallax: MotionParallax, speed: Callable[[], float]) -> Perceive:
    """``perceive(frame)``: the depth model → Algorithm 1, *or* the motion-parallax cue
    (:class:`fastobstacle.obstacles.parallax.MotionParallax`, fed ``speed()`` in m/s) — an obstacle when either
    sees one. The depth model misses thin and oddly textured obstacles; the motion cue is blind while hovering
    and on textureless walls: each covers the other's gap (README, "Flying"). The cue gets each frame's
    *capture* time, so model latency and dropped frames do not enter its travel integral (``speed()`` is read
    when the frame is judged: the newest state). ``Perception.score`` stays the depth model's ROI share."""
    def perceive(frame: Stamped) -> Perception:
        r = detector.detect(frame.frame, color="rgb")
        p = parallax.update(frame.frame, speed_mps=speed(), t=frame.t_capture)
        return Perception.of(FusedDetail(r, p))
    return perceive


def link_perception(detector: MonocularDetector, link: StateLink, *, motion_cue: bool = True, stop_distance: float = 1.5,
                    camera: Pinhole | None = None) -> Perceive:
    """The flying perception on a :class:`~fastobstacle.runtime.tello.link.TelloLink`: :func:`fused_perception`
    with a fresh motion cue fed the link's forward speed, or the depth model alone (``motion_cue=False``). One
    per flight: the cue's frame history must not span two scenes."""
    if not motion_cue:
        return monocular_perception(detector)
    from fastobstacle.obstacles.parallax import MotionParallax, ParallaxConfig

    parallax = MotionParallax(ParallaxConfig(stop_distance=stop_distance), camera=camera)
    return fused_perception(detector, parallax, lambda: forward_speed(link))

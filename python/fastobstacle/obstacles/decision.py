"""What every obstacle decision has in common, and what the real-time loop's perception returns.

- :class:`Decision` — the shape shared by every per-frame result: ``obstacle`` (a ``bool``), ``score`` (the
  evidence behind it, in [0, 1]) and ``timings_ms``. :class:`~fastobstacle.obstacles.algorithm1.ObstacleResult`,
  :class:`~fastobstacle.obstacles.monocular.MonocularResult`, :class:`~fastobstacle.obstacles.parallax.ParallaxResult`
  and :class:`~fastobstacle.obstacles.fusion.FusedDetail` all satisfy it.
- :class:`Stamped` — what ``perceive`` gets: a frame with its capture time and sequence number.
- :class:`Perception` — what a pipeline ``perceive(frame: Stamped)`` function returns: the raw decision, its
  score (the ROI share the recorder writes as ``roi_fraction``) and the detail object it came from.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from typing import Protocol, runtime_checkable

from fastobstacle._validate import check_bool, check_number

@dataclass(frozen=True)
class Stamped:
    """A frame and when it was captured (``time.monotonic()``), with its sequence number: what the pipeline's
    ``perceive`` gets."""

    frame: np.ndarray
    t_capture: float
    seq: int


@runtime_checkable
class Decision(Protocol):
    """A per-frame obstacle decision."""

    @property
    def obstacle(self) -> bool: ...

    @property
    def score(self) -> float: ...

    @property
    def timings_ms(self) -> dict[str, float]: ...


@dataclass(frozen=True)
class Perception:
    """One frame's raw decision, as the pipeline's ``perceive`` returns it.

    ``obstacle`` must be a ``bool`` (NumPy's too) and ``score`` a finite number: a ``TypeError`` /
    ``ValueError`` here names the field, rather than a wrong record later."""

    #: The raw (not yet debounced) decision for this frame.
    obstacle: bool
    #: The evidence behind it: the ROI share of Algorithm 1 (the record's ``roi_fraction``).
    score: float = 0.0
    #: What the decision came from (a :class:`Decision`, e.g. a MonocularResult or FusedDetail), for
    #: ``on_frame`` callbacks (the recorder draws it); None when there is nothing to show.
    detail: object | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "obstacle", check_bool(self.obstacle, "Perception.obstacle"))
        object.__setattr__(self, "score", check_number(self.score, "Perception.score"))

    @classmethod
    def of(cls, decision: Decision) -> Perception:
        """The perception of one :class:`Decision`, which it keeps as ``detail``."""
        return cls(bool(decision.obstacle), float(decision.score), decision)


#: A pipeline perception function: the newest frame with its capture time → the raw decision.
Perceive = Callable[["Stamped"], Perception]

"""What the drone does on a confirmed obstacle, lost video or a lost link."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal
from fastobstacle._core import InvalidInputError
from fastobstacle._validate import check_bool, check_int, check_number


Action = Literal["hover", "back_off", "land"]
ACTIONS = ("hover", "back_off", "land")

@dataclass(frozen=True)
class SafetyConfig:
    """What to do, and when."""

    #: Response to a confirmed obstacle.
    on_obstacle: Action = "hover"
    #: Response to no new video frame for ``video_timeout_s``.
    on_video_loss: Action = "hover"
    #: Response to no sign of the link (state packets) for ``link_timeout_s``.
    on_link_loss: Action = "land"
    video_timeout_s: float = 1.0
    link_timeout_s: float = 1.5
    #: rc speed (0..100) and duration of a back-off.
    back_off_speed: int = 30
    back_off_s: float = 1.0
    #: With the policy disabled the pilot's commands pass unchanged (for the with/without comparison).
    enabled: bool = True

    def __post_init__(self) -> None:
        for name in ("on_obstacle", "on_video_loss", "on_link_loss"):
            if getattr(self, name) not in ACTIONS:
                raise InvalidInputError(f"{name}: expected one of {ACTIONS}, got {getattr(self, name)!r}")
        for name in ("video_timeout_s", "link_timeout_s", "back_off_s"):
            check_number(getattr(self, name), name, min=0, min_open=True)
        check_int(self.back_off_speed, "back_off_speed", min=1, max=100)
        check_bool(self.enabled, "enabled")


RC = tuple[int, int, int, int]  # left/right, forward/back, up/down, yaw, each −100..100


class SafetyPolicy:
    """Filters the pilot's rc command given the confirmed obstacle state and the health of video and link.
    Returns the command to send and, when it changes, the reason (for the record)."""

    def __init__(self, config: SafetyConfig = SafetyConfig()) -> None:
        self.config = config
        self.state = "ok"  # ok | obstacle | video_lost | link_lost | landed
        self._back_off_until = 0.0
        self._land_sent = False

    def filter(self, pilot: RC, *, obstacle: bool, video_age_s: float, link_alive: bool, now: float) -> tuple[RC | None, str]:
        """``(rc, state)``; rc None means "send land instead" (once)."""
        c = self.config
        if not c.enabled:
            return pilot, "disabled"
        if self.state == "landed":
            return (0, 0, 0, 0), "landed"
        if not link_alive:
            return self._act(c.on_link_loss, "link_lost", now)
        if video_age_s > c.video_timeout_s:
            return self._act(c.on_video_loss, "video_lost", now)
        if obstacle:
            return self._act(c.on_obstacle, "obstacle", now, pilot)
        self.state = "ok"
        return pilot, "ok"

    def _act(self, action: str, state: str, now: float, pilot: RC = (0, 0, 0, 0)) -> tuple[RC | None, str]:
        entering = self.state != state
        self.state = state
        if action == "land":
            if not self._land_sent:
                self._land_sent = True
                self.state = "landed"
                return None, state
            return (0, 0, 0, 0), state
        if action == "back_off":
            if entering:
                self._back_off_until = now + self.config.back_off_s
            if now < self._back_off_until:
                return (0, -self.config.back_off_speed, 0, 0), state
            return (0, 0, 0, 0), state
        # hover: no forward motion; sideways, vertical and yaw commands of the pilot are cancelled too, so
        # the drone holds where it is until the pilot (or the obstacle) changes.
        lr, fb, ud, yaw = pilot
        return (0, min(fb, 0), 0, 0), state

"""What the drone does on a confirmed obstacle, lost video, a lost link or a fault of the loop itself.

States (:attr:`SafetyPolicy.state`, the pipeline's ``state``): ``ok``, ``obstacle``, ``video_lost``,
``link_lost``, ``fault`` (an exception in the loop, or a dead or stalled thread), ``landing`` (``land`` sent,
not confirmed yet), ``landed`` (confirmed), ``land_unconfirmed`` (not confirmed within the controller's
landing time) and ``disabled``. Once ``land`` was sent the policy only follows the landing: it never sends an
``rc`` again, so a lost link still gets the drone's own auto-land (15 s without a command)."""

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
    #: Response to a fault of the loop: an exception in the pilot, the debouncer, a callback (the recorder),
    #: the controller, or the frame source; or a dead or stalled thread (see the pipeline's watchdog).
    on_fault: Action = "hover"
    video_timeout_s: float = 1.0
    link_timeout_s: float = 1.5
    #: An exception keeps the state at ``fault`` this long after it (then the inputs decide again).
    fault_hold_s: float = 1.0
    #: A lasting fault (a dead or stalled thread) lands after this long in ``fault``; None: hover until stopped.
    fault_land_after_s: float | None = 5.0
    #: The watchdog's limits: no pass of the perception thread for ``stall_s``, or of the control thread for
    #: ``control_stall_s``, is a stalled thread.
    stall_s: float = 2.0
    control_stall_s: float = 0.5
    #: rc speed (0..100) and duration of a back-off.
    back_off_speed: int = 30
    back_off_s: float = 1.0
    #: With the policy disabled the pilot's commands pass unchanged (for the with/without comparison).
    enabled: bool = True

    def __post_init__(self) -> None:
        for name in ("on_obstacle", "on_video_loss", "on_link_loss", "on_fault"):
            if getattr(self, name) not in ACTIONS:
                raise InvalidInputError(f"{name}: expected one of {ACTIONS}, got {getattr(self, name)!r}")
        for name in ("video_timeout_s", "link_timeout_s", "back_off_s", "fault_hold_s", "stall_s", "control_stall_s"):
            check_number(getattr(self, name), name, min=0, min_open=True)
        if self.fault_land_after_s is not None:
            check_number(self.fault_land_after_s, "fault_land_after_s", min=0)
        check_int(self.back_off_speed, "back_off_speed", min=1, max=100)
        check_bool(self.enabled, "enabled")


RC = tuple[int, int, int, int]  # left/right, forward/back, up/down, yaw, each −100..100

#: The states after ``land`` was sent: the policy sends no rc in them.
LANDING_STATES = ("landing", "landed", "land_unconfirmed")


class SafetyPolicy:
    """Filters the pilot's rc command given the confirmed obstacle state, the health of video and link and the
    loop's own faults. Returns the command to send and the state (for the record)."""

    def __init__(self, config: SafetyConfig = SafetyConfig()) -> None:
        self.config = config
        self.state = "ok"  # see the module docstring
        self._back_off_until = 0.0
        self._land_sent = False

    def filter(self, pilot: RC, *, obstacle: bool, video_age_s: float, link_alive: bool, now: float,
               fault: bool = False, fault_age_s: float = 0.0) -> tuple[RC | None, str]:
        """``(rc, state)``; rc None means "land": the pipeline sends ``land`` once, then nothing while the
        state is one of :data:`LANDING_STATES`. ``fault``: the loop has a fault, for ``fault_age_s`` s."""
        c = self.config
        if not c.enabled:
            return pilot, "disabled"
        if self.state in LANDING_STATES:
            return None, self.state
        if not link_alive:
            return self._act(c.on_link_loss, "link_lost", now)
        if fault:
            if c.fault_land_after_s is not None and fault_age_s >= c.fault_land_after_s:
                return self._act("land", "fault", now)
            return self._act(c.on_fault, "fault", now)
        if video_age_s > c.video_timeout_s:
            return self._act(c.on_video_loss, "video_lost", now)
        if obstacle:
            return self._act(c.on_obstacle, "obstacle", now, pilot)
        self.state = "ok"
        return pilot, "ok"

    def landing(self, status: str) -> None:
        """The controller's landing status once ``land`` was sent: ``landing``, ``landed`` or ``land_unconfirmed``."""
        if self._land_sent and status in LANDING_STATES:
            self.state = status

    def _act(self, action: str, state: str, now: float, pilot: RC = (0, 0, 0, 0)) -> tuple[RC | None, str]:
        entering = self.state != state
        self.state = state
        if action == "land":
            self._land_sent = True
            self.state = "landing"
            return None, state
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

"""The Tello link as the pipeline's controller, with landing as a small state machine.

Landing is confirmed, not assumed (:class:`LandingConfig` has the numbers):

- ``land()`` starts the machine in ``"landing"``: it sends ``land`` (one try, waiting up to
  ``attempt_timeout_s`` for the reply) and watches the state stream's ``h`` meanwhile;
- it is ``"landed"`` once the drone answered ``ok``, or once a state packet no older than ``fresh_state_s``
  says ``h ≤ confirm_height_cm`` (a lost reply is then no problem);
- an ``error …`` reply or a time-out is retried after a back-off (``backoff_s``, doubled after each try, at most
  ``max_backoff_s``), until ``timeout_s`` after the first ``land``;
- no confirmation by then: ``"land_unconfirmed"``, logged at ERROR. The machine then sends nothing more,
  and neither does the pipeline: with the keep-alive paused too, a drone that still hears us but did not land
  is not kept awake by us, and a drone that no longer hears us lands by itself after its own 15 s without a
  command. The status keeps watching the height: a drone seen on the ground later is ``"landed"``.
- While ``"landing"`` or ``"land_unconfirmed"`` the controller sends no ``rc`` (:meth:`TelloController.send_rc`
  refuses, counted in ``rc_refused``), and the link's keep-alive is paused.

So a landing ends, confirmed or not, within ``timeout_s`` (10 s by default) + ``poll_s`` (0.05 s).
"""

from __future__ import annotations

import logging
import math
import threading
import time
from dataclasses import dataclass
from typing import Protocol

from fastobstacle._validate import check_int, check_number, check_seconds
from fastobstacle.errors import TelloTimeout

log = logging.getLogger(__name__)

#: The landing machine's states (``TelloController.landing_status()``).
LANDING_IDLE = "idle"
LANDING = "landing"
LANDED = "landed"
LAND_UNCONFIRMED = "land_unconfirmed"


class RcLink(Protocol):
    """What the controller needs of a :class:`~fastobstacle.runtime.tello.link.TelloLink`. It also uses
    ``land_once(timeout)``, ``height_cm()`` and ``pause_keepalive(paused)`` when the link has them."""

    def send_rc(self, left_right: float, forward_back: float, up_down: float, yaw: float) -> object: ...
    def land(self) -> object: ...
    def state_age(self) -> float: ...


@dataclass(frozen=True)
class LandingConfig:
    """How a landing is confirmed (see the module docstring)."""

    #: From the first ``land`` to ``land_unconfirmed`` (s).
    timeout_s: float = 10.0
    #: Each ``land`` waits this long for its reply (whole seconds: djitellopy's type check). The drone
    #: answers once it is down, a few seconds from 1–2 m.
    attempt_timeout_s: int = 5
    #: Wait before the first retry after an ``error`` or a time-out; doubled after each, at most ``max_backoff_s``.
    backoff_s: float = 0.5
    max_backoff_s: float = 2.0
    #: A state packet with ``h`` (cm above the take-off point) at most this confirms the landing …
    confirm_height_cm: int = 10
    #: … when it is no older than this (s): a stale packet says nothing about now.
    fresh_state_s: float = 0.5
    #: How often the machine looks at the height and the reply.
    poll_s: float = 0.05

    def __post_init__(self) -> None:
        for name in ("timeout_s", "backoff_s", "max_backoff_s", "fresh_state_s", "poll_s"):
            check_number(getattr(self, name), name, min=0, min_open=True)
        check_seconds(self.attempt_timeout_s, "attempt_timeout_s", integer=True)
        check_int(self.confirm_height_cm, "confirm_height_cm", min=0)


@dataclass(frozen=True)
class LandingReport:
    """The landing machine, now."""

    status: str
    #: ``land`` commands sent, and their outcomes (``"ok"``, ``"error …"``, ``"timeout"``).
    attempts: int
    replies: tuple[str, ...]
    #: ``"reply"`` or ``"height"`` once landed.
    confirmed_by: str | None
    #: Seconds since the first ``land`` (0 before).
    elapsed_s: float


class TelloController:
    """A :class:`fastobstacle.tello.TelloLink` as the pipeline's controller. ``land()`` starts the landing
    machine in its own thread (the drone answers only once it is down, seconds later), so the control loop
    keeps its rate; :meth:`landing_status` says how it stands; ``link_age_s()`` is the age of the newest
    state packet."""

    def __init__(self, link: RcLink, landing: LandingConfig = LandingConfig()) -> None:
        for name in ("send_rc", "land", "state_age"):
            if not callable(getattr(link, name, None)):
                raise TypeError(f"link: expected a TelloLink (with {name}()), got {type(link).__name__}")
        if not isinstance(landing, LandingConfig):
            raise TypeError(f"landing: expected a LandingConfig, got {type(landing).__name__}")
        self.link = link
        self.landing = landing
        self._lock = threading.Lock()
        self._machine: threading.Thread | None = None
        self._stop = threading.Event()
        self._status = LANDING_IDLE
        self._attempts = 0
        self._replies: list[str] = []
        self._confirmed_by: str | None = None
        self._t_land: float | None = None
        self._t_end: float | None = None
        #: ``land()`` calls that started a landing, and rc commands refused while landing.
        self.lands = 0
        self.rc_refused = 0

    # ------------------------------------------------------------------ commands
    def send_rc(self, lr: int, fb: int, ud: int, yaw: int) -> None:
        """``rc`` to the drone, except while landing (refused and counted: an rc would reset the drone's
        own auto-land)."""
        if self._status in (LANDING, LAND_UNCONFIRMED):
            self.rc_refused += 1
            return
        self.link.send_rc(lr, fb, ud, yaw)

    def hover(self) -> None:
        """``rc 0 0 0 0`` unless landing."""
        self.send_rc(0, 0, 0, 0)

    def takeoff(self) -> None:
        """The link's ``takeoff``; a landing that ended (landed or unconfirmed) is forgotten, so the next
        :meth:`land` starts the machine again. Refused while landing."""
        if self._status == LANDING:
            raise RuntimeError("takeoff: a landing is in progress")
        takeoff = getattr(self.link, "takeoff", None)
        if not callable(takeoff):
            raise TypeError(f"link: {type(self.link).__name__} has no takeoff()")
        takeoff()
        with self._lock:
            self._status = LANDING_IDLE

    def land(self) -> None:
        """Starts the landing machine (once: a landing in progress or done is not started again until
        :meth:`takeoff`)."""
        with self._lock:
            if self._status in (LANDING, LANDED, LAND_UNCONFIRMED):
                return
            self.lands += 1
            self._status = LANDING
            self._attempts, self._replies, self._confirmed_by = 0, [], None
            self._t_land, self._t_end = time.monotonic(), None
        pause = getattr(self.link, "pause_keepalive", None)
        if callable(pause):
            pause(True)
        log.warning("landing: land sent; confirming by reply or by height (h ≤ %d cm) within %.1f s",
                    self.landing.confirm_height_cm, self.landing.timeout_s)
        self._machine = threading.Thread(target=self._run, name="fastobstacle-land", daemon=True)
        self._machine.start()

    def link_age_s(self) -> float:
        return float(self.link.state_age())

    # ------------------------------------------------------------------ the landing machine
    def landing_status(self) -> str:
        """``"idle"``, ``"landing"``, ``"landed"`` or ``"land_unconfirmed"`` (which becomes ``"landed"`` when a
        fresh state packet later shows the drone on the ground)."""
        if self._status == LAND_UNCONFIRMED and self._height_confirms():
            with self._lock:
                if self._status == LAND_UNCONFIRMED:
                    self._status, self._confirmed_by = LANDED, "height"
                    log.warning("landing: confirmed by height after it was declared unconfirmed")
        return self._status

    def landing_report(self) -> LandingReport:
        status = self.landing_status()
        with self._lock:
            t0, t1 = self._t_land, self._t_end
            elapsed = 0.0 if t0 is None else (t1 if t1 is not None else time.monotonic()) - t0
            return LandingReport(status, self._attempts, tuple(self._replies), self._confirmed_by, round(elapsed, 3))

    def _height_confirms(self) -> bool:
        fn = getattr(self.link, "height_cm", None)
        if not callable(fn):
            return False
        try:
            h, age = fn()
        except Exception:   # not connected any more: nothing to confirm with
            return False
        return h is not None and age <= self.landing.fresh_state_s and h <= self.landing.confirm_height_cm

    def _attempt(self, timeout: int, out: list[str]) -> None:
        once = getattr(self.link, "land_once", None)
        try:
            if callable(once):
                out.append(str(once(timeout)).strip())
            else:   # a link without land_once: its land() returns once landed, raises otherwise
                self.link.land()
                out.append("ok")
        except Exception as exc:   # a time-out, or the link went away
            out.append(f"timeout: {exc}" if isinstance(exc, TelloTimeout) else f"failed: {type(exc).__name__}: {exc}")

    def _finish(self, status: str, by: str | None = None) -> None:
        with self._lock:
            self._status, self._confirmed_by, self._t_end = status, by, time.monotonic()
            elapsed = self._t_end - (self._t_land or self._t_end)
            attempts, replies = self._attempts, list(self._replies)
        if status == LANDED:
            mark = getattr(self.link, "mark_landed", None)
            if callable(mark):
                mark()
            log.info("landing: confirmed by %s after %.2f s (%d land sent)", by, elapsed, attempts)
        else:
            log.error("landing: NOT confirmed within %.1f s (%d land sent, replies %s); sending nothing more, so "
                      "the drone's own auto-land takes over if it still flies", self.landing.timeout_s, attempts, replies)

    def _run(self) -> None:
        cfg = self.landing
        t0 = time.monotonic()
        deadline = t0 + cfg.timeout_s
        backoff = cfg.backoff_s
        next_send = t0
        sender: threading.Thread | None = None
        result: list[str] = []
        try:
            while not self._stop.is_set():
                now = time.monotonic()
                if self._height_confirms():
                    self._finish(LANDED, "height")
                    return
                if sender is not None and not sender.is_alive():
                    reply = result[0] if result else "failed: no result"
                    with self._lock:
                        self._replies.append(reply)
                    if reply.lower() == "ok":
                        self._finish(LANDED, "reply")
                        return
                    log.warning("landing: land answered %r; retrying in %.1f s", reply, backoff)
                    sender, result = None, []
                    next_send = now + backoff
                    backoff = min(backoff * 2, cfg.max_backoff_s)
                if now >= deadline:
                    self._finish(LAND_UNCONFIRMED)
                    return
                if sender is None and now >= next_send:
                    timeout = int(max(1, min(cfg.attempt_timeout_s, math.ceil(deadline - now))))
                    with self._lock:
                        self._attempts += 1
                    sender = threading.Thread(target=self._attempt, args=(timeout, result),
                                              name="fastobstacle-land-send", daemon=True)
                    sender.start()
                self._stop.wait(cfg.poll_s)
        except Exception:   # the machine must end in a stated state, never silently
            log.exception("landing machine failed")
            self._finish(LAND_UNCONFIRMED)

    def join(self, timeout: float = 5.0) -> None:
        """Waits up to ``timeout`` s for the landing machine to reach landed or land_unconfirmed."""
        if self._machine is not None:
            self._machine.join(timeout)

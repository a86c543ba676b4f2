"""The Tello link as the pipeline's controller."""

from __future__ import annotations

import logging
import threading
from typing import Protocol

log = logging.getLogger(__name__)


class RcLink(Protocol):
    """What the controller needs of a :class:`~fastobstacle.runtime.tello.link.TelloLink`."""

    def send_rc(self, left_right: float, forward_back: float, up_down: float, yaw: float) -> object: ...
    def land(self) -> object: ...
    def state_age(self) -> float: ...


class TelloController:
    """A :class:`fastobstacle.tello.TelloLink` as the pipeline's controller. ``land()`` runs in its own thread
    (the drone answers only once it is down, seconds later), so the control loop keeps its rate;
    ``link_age_s()`` is the age of the newest state packet."""

    def __init__(self, link: RcLink) -> None:
        for name in ("send_rc", "land", "state_age"):
            if not callable(getattr(link, name, None)):
                raise TypeError(f"link: expected a TelloLink (with {name}()), got {type(link).__name__}")
        self.link = link
        self._landing: threading.Thread | None = None
        self.lands = 0

    def send_rc(self, lr: int, fb: int, ud: int, yaw: int) -> None:
        self.link.send_rc(lr, fb, ud, yaw)

    def land(self) -> None:
        if self._landing is not None and self._landing.is_alive():
            return
        self.lands += 1

        def go() -> None:
            try:
                self.link.land()
            except Exception as exc:   # lost link: the drone lands by itself after 15 s without commands
                log.warning("land failed: %s", exc)

        self._landing = threading.Thread(target=go, name="fastobstacle-land", daemon=True)
        self._landing.start()

    def link_age_s(self) -> float:
        return float(self.link.state_age())

    def join(self, timeout: float = 5.0) -> None:
        if self._landing is not None:
            self._landing.join(timeout)

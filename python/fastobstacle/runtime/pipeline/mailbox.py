"""The one-slot frame mailbox: the newest frame always wins."""

from __future__ import annotations

import threading
import time

import numpy as np

from fastobstacle.obstacles.decision import Stamped


class LatestFrame:
    """One-slot, thread-safe mailbox: ``put`` overwrites, ``take`` waits for something newer than what the
    caller saw last. Overwritten, never-taken frames are counted in :attr:`dropped`."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._item: Stamped | None = None
        self._taken_seq = -1
        self._seq = 0
        self.dropped = 0
        self.closed = False

    def put(self, frame: np.ndarray, t_capture: float | None = None) -> None:
        with self._cond:
            if self._item is not None and self._item.seq > self._taken_seq:
                self.dropped += 1
            self._item = Stamped(frame, time.monotonic() if t_capture is None else t_capture, self._seq)
            self._seq += 1
            self._cond.notify_all()

    def take(self, timeout: float | None = None) -> Stamped | None:
        """The newest frame not taken yet, waiting up to ``timeout`` s; None on timeout or when closed."""
        deadline = None if timeout is None else time.monotonic() + timeout
        with self._cond:
            while not self.closed and (self._item is None or self._item.seq <= self._taken_seq):
                left = None if deadline is None else deadline - time.monotonic()
                if left is not None and left <= 0:
                    return None
                self._cond.wait(left)
            if self._item is None or self._item.seq <= self._taken_seq:
                return None
            self._taken_seq = self._item.seq
            return self._item

    @property
    def last_put_time(self) -> float | None:
        with self._cond:
            return None if self._item is None else self._item.t_capture

    def close(self) -> None:
        with self._cond:
            self.closed = True
            self._cond.notify_all()

"""Shared helpers of the Tello tests: FakeTello configurations, a bare UDP client, bounded waits."""

from __future__ import annotations

import socket
import time
from collections.abc import Callable
from dataclasses import replace

from fastobstacle.runtime.fake_tello.config import FakeTelloConfig

#: Small video keeps the encoder and the decoder cheap in tests.
TEST_VIDEO_SIZE = (320, 240)


def fake_config(**changes) -> FakeTelloConfig:
    """FakeTello on an ephemeral command port. No port is picked by binding, closing and binding again (a race
    under parallel tests): state and video ports are 0, "not known yet", until the client names its own,
    already bound ones — TelloLink with the SDK's ``port`` command, a :class:`UdpClient` by being made first
    and passed in (``fake_config(state_port=client.state_port, …)``)."""
    base = FakeTelloConfig(command_port=0, state_port=0, video_port=0,
                           video_size=TEST_VIDEO_SIZE, takeoff_speed_mps=2.0, land_speed_mps=2.0)
    return replace(base, **changes)


def wait_until(predicate: Callable[[], bool], timeout: float, period: float = 0.02) -> bool:
    """Polls ``predicate`` until it holds or ``timeout`` seconds passed (a liveness bound, not a speed test)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(period)
    return predicate()


class UdpClient:
    """A bare SDK client on 127.0.0.1: what the drone sees, without djitellopy in between."""

    def __init__(self, drone: tuple[str, int] | None = None, *, state: bool = False, video: bool = False):
        """Every socket is bound to a port of the system's choosing and held: make the client first and pass
        :attr:`state_port` / :attr:`video_port` to FakeTello (or set :attr:`drone` later)."""
        self.drone = drone
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.state = self._bound() if state else None
        self.video = self._bound() if video else None

    @staticmethod
    def _bound():
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        return s

    @property
    def state_port(self) -> int:
        assert self.state is not None
        return self.state.getsockname()[1]

    @property
    def video_port(self) -> int:
        assert self.video is not None
        return self.video.getsockname()[1]

    def send(self, text: str) -> None:
        self.sock.sendto(text.encode(), self.drone)

    def recv(self, timeout: float = 1.0, sock: socket.socket | None = None):
        s = sock or self.sock
        s.settimeout(timeout)
        try:
            data, addr = s.recvfrom(65536)
        except TimeoutError:
            return None, None
        return data, addr

    def ask(self, text: str, timeout: float = 1.0) -> str | None:
        self.send(text)
        data, _ = self.recv(timeout)
        return None if data is None else data.decode()

    def close(self) -> None:
        for s in (self.sock, self.state, self.video):
            if s is not None:
                s.close()


def require_djitellopy():
    """djitellopy, or a skip when it is not installed (``pip install --no-deps djitellopy==2.5.0``) —
    but never a skip in CI, whose .ci/run installs it: a missing install step must fail there."""
    import os

    import pytest

    try:
        import djitellopy
    except ImportError:
        if os.environ.get("CI"):
            pytest.fail("djitellopy is not installed; .ci/run should have run pip install --no-deps djitellopy")
        pytest.skip("djitellopy is not installed: pip install --no-deps djitellopy==2.5.0")
    return djitellopy


def our_threads() -> list:
    """Live threads of FakeTello, TelloLink and djitellopy's frame reader."""
    import threading

    return [t for t in threading.enumerate()
            if t.name.startswith(("FakeTello-", "TelloLink-")) or "update_frame" in t.name]


def assert_no_thread_left(timeout: float = 3.0) -> None:
    """Every thread a test started has ended (each is given ``timeout`` to see its stop flag)."""
    assert wait_until(lambda: not our_threads(), timeout), f"threads left running: {our_threads()}"

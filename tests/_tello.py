"""Shared helpers of the Tello tests: free loopback ports, FakeTello configurations, bounded waits."""

from __future__ import annotations

import socket
import time
from collections.abc import Callable
from dataclasses import replace

from fastobstacle.runtime.fake_tello.config import FakeTelloConfig

#: Small video keeps the encoder and the decoder cheap in tests.
TEST_VIDEO_SIZE = (320, 240)


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that nothing holds right now (the system picks it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def fake_config(**changes) -> FakeTelloConfig:
    """FakeTello on an ephemeral command port, sending state and video to free ports."""
    base = FakeTelloConfig(command_port=0, state_port=free_udp_port(), video_port=free_udp_port(),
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

    def __init__(self, drone: tuple[str, int], state_port: int | None = None, video_port: int | None = None):
        self.drone = drone
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.state = self._bound(state_port)
        self.video = self._bound(video_port)

    @staticmethod
    def _bound(port):
        if port is None:
            return None
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", port))
        return s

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

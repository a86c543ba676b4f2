"""The real client: an unmodified djitellopy 2.5 ``Tello`` flies FakeTello over real UDP on 127.0.0.1 once
:class:`fastobstacle.tello.DjiSockets` has replaced its port-8889 socket."""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np
import pytest
from _tello import assert_no_thread_left, fake_config, require_djitellopy, wait_until

from fastobstacle.runtime.tello._djitellopy import DjiSockets
from fastobstacle.runtime.fake_tello.server import FakeTello

require_djitellopy()
from djitellopy import Tello  # noqa: E402
import djitellopy.tello as djt  # noqa: E402


@pytest.fixture(autouse=True)
def _threads_end():
    yield
    assert_no_thread_left()


@pytest.fixture
def flight():
    with FakeTello(fake_config()) as fake:
        # The state port is bound (port 0) and held before FakeTello is told it: no bind-close-rebind race.
        sockets = DjiSockets("127.0.0.1", fake.command_port, 0, "127.0.0.1")
        fake.config = replace(fake.config, state_port=sockets.state_port, video_port=_port_for_pyav())
        cfg = fake.config
        tello = Tello(host="127.0.0.1", retry_count=1, vs_udp=cfg.video_port)
        tello.address = ("127.0.0.1", fake.command_port)   # djitellopy's fixed 8889 → FakeTello's port
        tello.VS_UDP_IP = "127.0.0.1"                        # its video URL binds loopback, not 0.0.0.0
        try:
            yield fake, tello, sockets
        finally:
            reader = tello.background_frame_read
            if reader is not None:
                reader.stop()
                reader.worker.join(timeout=2)
            tello.is_flying = tello.stream_on = False       # nothing left for end()/__del__ to wait for
            tello.end()
            sockets.close()


def _port_for_pyav() -> int:
    """The one port still picked by binding and closing: djitellopy's own video path hands PyAV a
    ``udp://@host:port`` URL, and PyAV binds it itself. (TelloLink with ``video_port=0`` reads a socket it
    holds instead; only this test of plain djitellopy needs the number.)"""
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_the_shared_socket_is_rebound_to_an_ephemeral_loopback_port(flight):
    fake, tello, sockets = flight
    assert djt.client_socket is sockets.command_socket
    host, port = djt.client_socket.getsockname()
    assert host == "127.0.0.1" and port not in (0, 8889)
    assert djt.threads_initialized   # so Tello() did not bind 8889 itself
    tello.connect()
    # FakeTello saw djitellopy's command come from that socket, and answered it there.
    assert fake._client == "127.0.0.1"
    assert sockets.replies_received == 1


def test_connect_and_read_state(flight):
    fake, tello, _ = flight
    tello.connect()   # 'command' → 'ok', then a state packet within djitellopy's 1 s
    assert tello.get_battery() == 87
    assert tello.get_height() == 0 and tello.get_distance_tof() == 10
    assert (tello.get_pitch(), tello.get_roll(), tello.get_yaw()) == (0, 0, 0)
    assert isinstance(tello.get_acceleration_z(), float) and tello.get_acceleration_z() == -1000.0
    assert tello.query_battery() == 87
    assert tello.query_sdk_version() == "20"
    assert tello.query_distance_tof() == 10.0
    assert tello.query_attitude() == {"pitch": 0, "roll": 0, "yaw": 0}


def test_take_off_fly_with_rc_and_land(flight):
    fake, tello, _ = flight
    tello.connect()
    tello.takeoff()
    assert wait_until(lambda: tello.get_height() >= 80, 2.0)
    assert fake.kinematics().mode == "flying"
    x0 = fake.kinematics().pose.x
    deadline = time.monotonic() + 0.6
    while time.monotonic() < deadline:
        tello.send_rc_control(0, 60, 0, 40)    # forward and clockwise
        time.sleep(0.05)
    k = fake.kinematics()
    assert k.rc == (0, 60, 0, 40)
    assert k.pose.x > x0 + 0.2 and k.pose.yaw > 5
    assert wait_until(lambda: tello.get_speed_x() > 5, 1.0)   # dm/s forward, in djitellopy's state
    assert wait_until(lambda: tello.get_yaw() > 5, 1.0)
    tello.send_rc_control(0, 0, 0, 0)
    tello.land()
    assert fake.kinematics().mode == "landed"
    assert fake.kinematics().motor_time > 0.5


def test_video_through_get_frame_read(flight):
    fake, tello, _ = flight
    tello.connect()
    tello.streamon()
    reader = tello.get_frame_read()   # PyAV on udp://@127.0.0.1:<video_port>; blocks until the stream is there
    assert tello.get_udp_video_address() == f"udp://@127.0.0.1:{fake.config.video_port}"
    assert wait_until(lambda: reader.frame.shape == (240, 320, 3), 5.0)
    frame = reader.frame
    assert frame.dtype == np.uint8
    # Roughly what FakeTello rendered at its (still) pose: RGB, through H.264 and back.
    expected = fake.render(fake.kinematics().pose)
    assert np.abs(frame.astype(int) - expected.astype(int)).mean() < 8
    # … and not just any picture: a turned camera looks different.
    turned = fake.render(type(fake.kinematics().pose)(0.5, 0.0, 0.0, 45.0))
    assert np.abs(frame.astype(int) - turned.astype(int)).mean() > 2 * np.abs(frame.astype(int) - expected.astype(int)).mean()
    assert fake.counters.video_frames > 0
    # The reader checks its stop flag after each frame, so stop it while frames still come, then streamoff.
    reader.stop()
    reader.worker.join(timeout=2.0)
    assert not reader.worker.is_alive()
    tello.streamoff()
    assert not fake.streaming

"""TelloLink on the real djitellopy against FakeTello: ports, rc coercion, keep-alive, fault detection,
reconnect and shutdown. Everything on 127.0.0.1; the real drone's 192.168.10.1 is never contacted."""

from __future__ import annotations

import logging
import subprocess
import sys
import textwrap
import threading
import time
from dataclasses import replace

import numpy as np
import pytest
from _tello import assert_no_thread_left, fake_config, require_djitellopy, wait_until

from fastobstacle.runtime.tello.link import TELLO_ADDRESS, TelloCommandError, TelloLink, TelloLinkConfig, TelloLinkError, TelloTimeout, clamp_rc
from fastobstacle.runtime.tello._djitellopy import DjiSockets
from fastobstacle.runtime.fake_tello.server import FakeTello

require_djitellopy()
import djitellopy.tello as djt  # noqa: E402


@pytest.fixture(autouse=True)
def _threads_end():
    yield
    assert_no_thread_left()


def link_config(fake: FakeTello, **changes) -> TelloLinkConfig:
    return TelloLinkConfig(host="127.0.0.1", command_port=fake.command_port, state_port=fake.config.state_port,
                           video_port=fake.config.video_port, **changes)


@pytest.fixture
def fake():
    with FakeTello(fake_config()) as f:
        yield f


@pytest.fixture
def link(fake):
    with TelloLink(link_config(fake)) as lk:
        yield lk


def test_default_host_is_the_real_drone_and_binding_follows_the_host():
    cfg = TelloLinkConfig()
    assert cfg.host == TELLO_ADDRESS == "192.168.10.1"
    assert (cfg.command_port, cfg.state_port, cfg.video_port) == (8889, 8890, 11111)
    assert cfg.local_address == "0.0.0.0"                       # the drone's Wi-Fi, as djitellopy does
    assert TelloLinkConfig(host="127.0.0.1").local_address == "127.0.0.1"


def test_connect_reads_state_and_answers_queries(fake, link):
    host, port = link.sockets.local_command_address
    assert djt.client_socket is link.sockets.command_socket
    assert host == "127.0.0.1" and port not in (8889, fake.command_port)
    assert wait_until(lambda: link.state().get("bat") == 87, 1.0)
    st = link.state()
    assert (st["h"], st["pitch"], st["roll"], st["yaw"]) == (0, 0, 0, 0)
    assert link.query("battery?") == "87" and link.query("sdk?") == "20"
    h = link.health()
    assert h.connected and h.state_ok and h.state_packets >= 1 and not h.streaming
    with pytest.raises(ValueError, match="command"):
        link.query("takeoff")


def test_ports_0_are_bound_by_the_link_and_named_to_the_drone(fake, link):
    # No free port is picked by binding, closing and binding again: the link binds port 0 and holds the
    # socket, then names it with the SDK's port command.
    assert fake.config.state_port == link.state_port == link.sockets.state_socket.getsockname()[1] != 0
    assert fake.config.video_port == link.video_port == link.sockets.video_socket.getsockname()[1] != 0
    assert fake.counters.by_command.get("port") == 1 and link.health().state_packets > 0


def test_rc_is_coerced_to_ints_and_clamped(fake, link):
    # djitellopy alone refuses anything but a plain int …
    with pytest.raises(TypeError):
        link.tello.send_rc_control(10.5, 0, 0, 0)
    # … the link rounds, converts NumPy numbers and clamps to ±100.
    sent = link.send_rc(10.6, np.float32(-250.0), np.int64(30), -0.4)
    assert sent == (11, -100, 30, 0) and all(type(v) is int for v in sent)
    assert wait_until(lambda: any(line == "rc 11 -100 30 0" for _, line in fake.received), 1.0)
    assert fake.counters.rc_rejected == 0
    with pytest.raises(ValueError, match="forward_back"):
        link.send_rc(0, float("nan"), 0, 0)
    with pytest.raises(TypeError, match="yaw"):
        link.send_rc(0, 0, 0, "left")
    with pytest.raises(TypeError, match="left_right"):
        clamp_rc(True, "left_right")


def test_every_rc_goes_out_even_back_to_back(fake, link):
    # djitellopy silently drops an rc within 1 ms of the previous one; the newest command must not be lost.
    for v in range(1, 21):
        link.send_rc(0, v, 0, 0)
    assert wait_until(lambda: fake.counters.rc_accepted == 20, 1.0)
    assert fake.kinematics().rc == (0, 20, 0, 0)


def test_take_off_fly_and_land(fake, link):
    link.takeoff()
    assert link.tello.is_flying and fake.kinematics().mode == "flying"
    with pytest.raises(TelloCommandError, match="takeoff"):
        link.takeoff()                                           # the drone answers "error"
    for _ in range(10):
        link.send_rc(0, 50, 0, 0)
        time.sleep(0.05)
    assert fake.kinematics().pose.x > 0.6
    link.hover()
    link.land()
    assert fake.kinematics().mode == "landed" and not link.tello.is_flying


def test_emergency_needs_no_reply(fake, link):
    link.takeoff()
    link.emergency()
    assert wait_until(lambda: not fake.kinematics().flying, 1.0)


def test_keepalive_prevents_auto_land(fake):
    fake.config = replace(fake.config, auto_land_s=1.0)
    with TelloLink(link_config(fake, keepalive_s=0.4)) as link:
        link.takeoff()
        time.sleep(2.5)                                          # 2.5 auto-land periods without a command of ours
        assert fake.kinematics().mode == "flying"
        assert fake.counters.auto_landings == 0
        assert link.health().keepalives >= 3


def test_without_keepalive_the_drone_lands_by_itself(fake):
    fake.config = replace(fake.config, auto_land_s=1.0)
    with TelloLink(link_config(fake, keepalive_s=None)) as link:
        link.takeoff()
        assert wait_until(lambda: fake.kinematics().mode == "landed", 5.0)
        assert fake.counters.auto_landings == 1 and link.health().keepalives == 0


#: Scheduling slack on top of a stated detection time (a loaded CI machine); the stated bounds are
#: timeout + one monitor period (state) and timeout + two monitor periods (video).
SLACK_S = 0.5


def _event(link, kind):
    return next((e for e in link.events() if e.kind == kind), None)


def test_state_loss_is_detected_and_recovery_reported(fake, caplog):
    caplog.set_level(logging.INFO, logger="fastobstacle.runtime.tello.link")
    seen = []
    link = TelloLink(link_config(fake), on_event=seen.append).connect()
    try:
        _check_state_loss(fake, link, caplog)
        assert [e.kind for e in seen] == ["state_lost", "state_back"]
    finally:
        link.close()


def _check_state_loss(fake, link, caplog):
    assert wait_until(lambda: link.health().state_ok, 1.0)
    fake.set_faults(state_loss=1.0)
    assert wait_until(lambda: not link.health().state_ok, 3.0)
    h = link.health()
    assert h.state_age_s > link.config.state_timeout_s          # not before the stated time-out
    assert wait_until(lambda: _event(link, "state_lost") is not None, 1.0)
    lost = _event(link, "state_lost")
    cfg = link.config
    assert cfg.state_timeout_s < lost.age_s <= cfg.state_timeout_s + cfg.monitor_period_s + SLACK_S
    assert any("link lost" in r.message for r in caplog.records)
    fake.set_faults(state_loss=0.0)
    assert wait_until(lambda: link.health().state_ok, 3.0)
    assert wait_until(lambda: any("state packets are back" in r.message for r in caplog.records), 1.0)
    assert _event(link, "state_back") is not None


def test_delayed_reply_times_out_and_is_not_taken_for_the_next_command(fake):
    cfg = link_config(fake, command_timeout_s=1, late_reply_window_s=1.5, keepalive_s=None)
    with TelloLink(cfg) as link:
        fake.set_faults(reply_delay_s=1.6)
        with pytest.raises(TelloTimeout, match="battery"):
            link.query("battery?")
        fake.set_faults(reply_delay_s=0.0)
        # djitellopy alone would hand the late "87" to this query; the link discards it.
        assert link.query("sdk?") == "20"
        h = link.health()
        assert h.command_timeouts == 1 and h.late_replies == 1
        assert "no reply" in h.last_error
        assert [(e.kind, e.detail) for e in link.events()] == [("command_timeout", "battery?")]
        # rc has no reply and is not held back behind a command that waits.
        fake.set_faults(reply_delay_s=1.6)
        outcome = []

        def query():
            try:
                outcome.append(link.query("battery?"))
            except TelloTimeout as exc:
                outcome.append(exc)

        waiting = threading.Thread(target=query)
        waiting.start()
        time.sleep(0.2)
        link.send_rc(0, 0, 5, 0)
        assert wait_until(lambda: any(line == "rc 0 0 5 0" for _, line in fake.received), 0.5)
        assert waiting.is_alive()                                # the query was still waiting meanwhile
        waiting.join(timeout=5.0)
        assert len(outcome) == 1 and isinstance(outcome[0], TelloTimeout)
        fake.set_faults(reply_delay_s=0.0)


def test_lost_replies_fail_connect_with_a_clear_error(fake):
    fake.set_faults(reply_loss=1.0)
    link = TelloLink(link_config(fake, connect_attempts=1))
    with pytest.raises(TelloLinkError, match="no answer"):
        link.connect()
    assert not link.connected and DjiSockets._active is None


def test_video_freeze_is_reported_as_stale_and_recovers(fake, link, caplog):
    caplog.set_level(logging.INFO, logger="fastobstacle.runtime.tello.link")
    link.streamon()
    frame = link.frame()
    assert frame.shape == (240, 320, 3)
    expected = fake.render(fake.kinematics().pose)
    assert np.abs(frame.astype(int) - expected.astype(int)).mean() < 8
    assert wait_until(lambda: link.health().video_ok, 2.0)
    fake.set_faults(video_frozen=True)
    assert wait_until(lambda: not link.health().video_ok, 3.0)
    h = link.health()
    assert h.video_age_s > link.config.video_timeout_s and h.streaming
    assert wait_until(lambda: any("video stale" in r.message for r in caplog.records), 1.0)
    stale = _event(link, "video_stale")
    cfg = link.config
    assert cfg.video_timeout_s < stale.age_s <= cfg.video_timeout_s + 2 * cfg.monitor_period_s + SLACK_S
    frames = h.frames
    fake.set_faults(video_frozen=False)
    assert wait_until(lambda: link.health().video_ok, 5.0)
    assert link.health().frames > frames
    assert wait_until(lambda: any("video is back" in r.message for r in caplog.records), 1.0)


def test_reconnect_uses_a_fresh_socket(fake, link):
    first = link.sockets.local_command_address
    link.reconnect()
    assert link.connected and link.sockets.local_command_address != first
    assert link.query("sdk?") == "20"
    assert fake.counters.by_command["command"] == 2


def test_close_is_clean_and_idempotent(fake):
    link = TelloLink(link_config(fake)).connect()
    link.takeoff()
    receiver = link.sockets._thread
    monitor = link._monitor
    link.close()
    link.close()
    assert fake.kinematics().mode == "landed"                  # landed on close
    assert not receiver.is_alive() and not monitor.is_alive()
    assert not djt.threads_initialized and DjiSockets._active is None
    with pytest.raises(TelloLinkError, match="not connected"):
        link.send_rc(0, 0, 0, 0)
    with TelloLink(link_config(fake)) as again:                 # the process can link again
        assert again.query("sdk?") == "20"


def test_close_does_not_hang_when_the_drone_is_gone():
    fake = FakeTello(fake_config()).start()
    link = TelloLink(link_config(fake)).connect()
    link.takeoff()
    link.streamon()
    fake.stop()                                                  # the drone vanishes mid-flight
    closing = threading.Thread(target=link.close)
    closing.start()
    closing.join(timeout=6.0)                                    # land and streamoff: one 1 s try each
    assert not closing.is_alive(), "close() hung"
    assert not link.connected and DjiSockets._active is None
    assert ("command_timeout", "land") in [(e.kind, e.detail) for e in link.events()]   # it tried, once


def test_close_is_bounded_behind_a_command_whose_reply_never_comes(fake):
    # A landing whose reply never comes holds the command lock for takeoff_timeout_s (here 4 s); close() waits
    # at most shutdown_timeout_s (1 s) for it, sends nothing more and tears down.
    link = TelloLink(link_config(fake, takeoff_timeout_s=4)).connect()
    link.takeoff()
    fake.set_faults(drop_replies_to=("land",))
    outcome: list[BaseException] = []

    def land():
        try:
            link.land()
        except BaseException as exc:   # the time-out, after close()
            outcome.append(exc)

    inflight = threading.Thread(target=land, name="test-land-in-flight")
    inflight.start()
    assert wait_until(lambda: fake.counters.by_command.get("land") == 1, 2.0)
    t0 = time.monotonic()
    link.close()
    took = time.monotonic() - t0
    assert took <= link.config.shutdown_timeout_s + 1.0, f"close() took {took:.2f} s"
    assert inflight.is_alive()                                   # the land was still waiting: close did not
    assert not link.connected and DjiSockets._active is None
    assert fake.counters.by_command.get("land") == 1             # close() did not send land again behind it
    inflight.join(6.0)
    assert not inflight.is_alive() and isinstance(outcome[0], TelloTimeout)


def test_one_link_per_process(fake, link):
    with pytest.raises(TelloLinkError, match="another link"):
        TelloLink(link_config(fake)).connect()


def test_djitellopy_initialised_elsewhere_is_refused(fake):
    djt.threads_initialized = True     # as after a Tello() made outside fastobstacle
    try:
        with pytest.raises(TelloLinkError, match="already initialised"):
            TelloLink(link_config(fake)).connect()
    finally:
        djt.threads_initialized = False


def test_exit_without_close_lands_and_does_not_hang(fake):
    # A script that takes off, streams and just ends: djitellopy's own __del__ would wait 7 s per try for
    # replies at interpreter exit; the link's atexit handler lands once, bounded, and exits.
    script = textwrap.dedent(f"""
        from fastobstacle.runtime.tello.link import TelloLink, TelloLinkConfig
        link = TelloLink(TelloLinkConfig(host="127.0.0.1", command_port={fake.command_port},
                                         state_port={fake.config.state_port}, video_port={fake.config.video_port}))
        link.connect()
        link.takeoff()
        link.streamon()
        print("flying", flush=True)
    """)
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=20)
    assert done.returncode == 0, done.stderr
    assert "flying" in done.stdout
    assert "Exception ignored" not in done.stderr and "Traceback" not in done.stderr, done.stderr
    lines = [line for _, line in fake.received]
    assert lines.index("land") > lines.index("takeoff")
    assert fake.kinematics().mode == "landed"
    assert "streamoff" in lines


def test_config_errors_name_the_argument():
    with pytest.raises(ValueError, match="host"):
        TelloLinkConfig(host="localhost")
    with pytest.raises(TypeError, match="command_timeout_s"):
        TelloLinkConfig(command_timeout_s=0.5)
    with pytest.raises(ValueError, match="state_port"):
        TelloLinkConfig(state_port=70000)
    with pytest.raises(ValueError, match="keepalive_command"):
        TelloLinkConfig(keepalive_command=" ")
    with pytest.raises(ValueError, match="state_timeout_s"):
        TelloLinkConfig(state_timeout_s=0)
    with pytest.raises(TypeError, match="config"):
        TelloLink("192.168.10.1")


def test_one_exception_hierarchy():
    import fastobstacle as fo
    from fastobstacle import errors
    from fastobstacle.runtime.tello import link as link_module

    assert link_module.TelloLinkError is errors.TelloLinkError is fo.TelloLinkError
    assert link_module.TelloCommandError is errors.TelloCommandError and link_module.TelloTimeout is errors.TelloTimeout
    for cls in (errors.TelloLinkError, errors.TelloCommandError, errors.TelloTimeout):
        assert issubclass(cls, errors.FastObstacleError) and issubclass(cls, RuntimeError)
    # Wrong types are TypeErrors, bad values InvalidInputErrors (ValueErrors), naming the argument.
    with pytest.raises(TypeError, match="retry_count"):
        TelloLinkConfig(retry_count=True)
    with pytest.raises(fo.InvalidInputError, match="retry_count"):
        TelloLinkConfig(retry_count=0)
    with pytest.raises(TypeError, match="keepalive_command"):
        TelloLinkConfig(keepalive_command=None)
    with pytest.raises(fo.InvalidInputError, match="forward_back"):
        clamp_rc(float("inf"), "forward_back")

"""FakeTello on its own: the SDK as the drone speaks it, over real UDP on 127.0.0.1, with real H.264."""

from __future__ import annotations

import re
import socket
import threading
import time

import av
import numpy as np
import pytest
from _tello import UdpClient, assert_no_thread_left, fake_config, wait_until

from fastobstacle.runtime.fake_tello.config import LOOPBACK, MAX_VIDEO_DATAGRAM, FakeTelloConfig, Faults
from fastobstacle.runtime.fake_tello.physics import BoxRoom, Pose
from fastobstacle.runtime.fake_tello.server import FakeTello
from fastobstacle.runtime.fake_tello.video import HorizonRenderer

# SPEC §4's state line, integers as integers and the four floats with two decimals.
STATE_RE = re.compile(
    r"mid:-1;x:0;y:0;z:0;mpry:0,0,0;pitch:-?\d+;roll:-?\d+;yaw:-?\d+;vgx:-?\d+;vgy:-?\d+;vgz:-?\d+;"
    r"templ:\d+;temph:\d+;tof:\d+;h:-?\d+;bat:\d+;baro:-?\d+\.\d\d;time:\d+;agx:-?\d+\.\d\d;"
    r"agy:-?\d+\.\d\d;agz:-?\d+\.\d\d;\r\n")


@pytest.fixture(autouse=True)
def _threads_end():
    yield
    assert_no_thread_left()


@pytest.fixture
def drone():
    client = UdpClient(state=True, video=True)               # bound first, passed in: no port race
    cfg = fake_config(keyframe_interval=10, state_port=client.state_port, video_port=client.video_port)
    with FakeTello(cfg) as fake:
        client.drone = fake.address
        yield fake, client
        client.close()


def test_binds_loopback_only_on_an_ephemeral_port(drone):
    fake, _ = drone
    host, port = fake._sock.getsockname()
    assert host == LOOPBACK == "127.0.0.1"
    assert port == fake.command_port and port not in (0, 8889)
    assert FakeTelloConfig().command_port not in (8889, 8890, 11111)


def test_nothing_is_answered_before_command_and_then_one_reply_each(drone):
    fake, c = drone
    assert c.ask("battery?", timeout=0.3) is None        # not in SDK mode yet
    assert c.ask("command") == "ok"
    assert c.ask("battery?") == "87"
    for query, pattern in [("speed?", r"\d+"), ("time?", r"\d+"), ("height?", r"\d+"), ("tof?", r"\d+mm"),
                           ("wifi?", r"\d+"), ("sdk?", r"20"), ("sn?", r"\w+"), ("temp?", r"\d+"),
                           ("attitude?", r"pitch:-?\d+;roll:-?\d+;yaw:-?\d+;"), ("baro?", r"\d+")]:
        reply = c.ask(query)
        assert reply is not None and re.fullmatch(pattern, reply), (query, reply)
    assert c.ask("flip x").startswith("unknown command")
    assert c.ask("land") == "error"                      # not flying
    c.send("rc 0 10 0 0")                                # rc: no reply at all
    assert c.recv(timeout=0.3) == (None, None)
    assert wait_until(lambda: fake.counters.rc_accepted == 1, 1.0)
    k = fake.kinematics()
    assert k.mode == "landed" and k.pose.position == (0.5, 0.0, 0.0)   # on the ground rc moves nothing


def test_replies_go_back_to_the_sender(drone):
    fake, c = drone
    other = UdpClient(fake.address)
    try:
        assert c.ask("command") == "ok"
        assert other.ask("sdk?") == "20"                # the second socket gets its own reply
        assert c.recv(timeout=0.2) == (None, None)       # and the first none of it
    finally:
        other.close()


def test_state_only_after_command_in_the_exact_format(drone):
    fake, c = drone
    assert c.recv(timeout=0.35, sock=c.state) == (None, None)
    assert c.ask("command") == "ok"
    lines = []
    for _ in range(5):
        data, addr = c.recv(timeout=1.0, sock=c.state)
        assert data is not None
        assert addr[0] == "127.0.0.1"
        lines.append(data.decode("ascii"))
    for line in lines:
        assert STATE_RE.fullmatch(line), line
    fields = dict(f.split(":") for f in lines[-1].strip().rstrip(";").split(";"))
    assert fields["bat"] == "87" and fields["h"] == "0" and fields["tof"] == "10"


def test_malformed_rc_is_ignored(drone):
    fake, c = drone
    assert c.ask("command") == "ok"
    fake.reset(position=(1.0, 0.0, 1.0))                 # airborne, so rc would count
    for bad in ("rc 0 10.0 0 0", "rc 0 10 0", "rc 0 101 0 0", "rc a b c d"):
        c.send(bad)
    c.send("rc 1 2 3 4")
    assert wait_until(lambda: fake.counters.rc_accepted == 1, 1.0)
    assert fake.counters.rc_rejected == 4
    assert fake.kinematics().rc == (1, 2, 3, 4)


def test_takeoff_answers_when_airborne_and_land_when_down(drone):
    fake, c = drone
    assert c.ask("command") == "ok"
    assert c.ask("takeoff", timeout=5.0) == "ok"
    k = fake.kinematics()
    assert k.mode == "flying" and k.pose.z == pytest.approx(fake.config.takeoff_height_m)
    assert c.ask("takeoff") == "error"                   # already flying
    assert c.ask("land", timeout=5.0) == "ok"
    assert fake.kinematics().mode == "landed" and fake.kinematics().pose.z == 0.0


def test_emergency_stops_the_motors(drone):
    fake, c = drone
    assert c.ask("command") == "ok"
    assert c.ask("takeoff", timeout=5.0) == "ok"
    assert c.ask("emergency") == "ok"
    k = fake.kinematics()
    assert k.mode == "landed" and not k.flying and k.pose.z == 0.0


def test_auto_land_after_silence():
    cfg = fake_config(auto_land_s=0.6)
    with FakeTello(cfg) as fake:
        c = UdpClient(fake.address)
        try:
            assert c.ask("command") == "ok"
            assert c.ask("takeoff", timeout=5.0) == "ok"
            assert wait_until(lambda: fake.kinematics().mode == "landed", 5.0)
            assert fake.counters.auto_landings == 1
        finally:
            c.close()


def test_stop_releases_the_port_and_the_threads():
    fake = FakeTello(fake_config()).start()
    port = fake.command_port
    threads = list(fake._threads)
    fake.stop()
    assert not any(t.is_alive() for t in threads)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", port))                      # would raise EADDRINUSE if still held
    with pytest.raises(RuntimeError, match="command_port"):
        _ = fake.command_port


# ------------------------------------------------------------------ kinematics, in lock-step
def _flying(world=None, **changes) -> FakeTello:
    fake = FakeTello(fake_config(realtime=False, **changes), world=world)
    fake.reset(position=(1.0, 0.0, 1.0), yaw=0.0)
    fake._rc = (0, 0, 0, 0)
    return fake


def _run(fake: FakeTello, seconds: float, rc: tuple[int, int, int, int], dt: float = 0.01) -> None:
    for _ in range(int(round(seconds / dt))):
        with fake._lock:
            fake._rc = rc
            fake._last_command = time.monotonic()
        fake.step(dt)


def test_rc_response_is_a_first_order_lag():
    fake = _flying(world=BoxRoom(length=100.0))
    cfg = fake.config
    _run(fake, cfg.tau_horizontal_s, (0, 100, 0, 0))
    vx = fake.kinematics().velocity[0]
    # One time constant: 1 − 1/e of the rc-100 speed.
    assert vx == pytest.approx(cfg.max_speed_mps * (1 - np.exp(-1)), rel=0.02)
    _run(fake, 5 * cfg.tau_horizontal_s, (0, 100, 0, 0))
    assert fake.kinematics().velocity[0] == pytest.approx(cfg.max_speed_mps, rel=0.01)
    assert fake.kinematics().pose.pitch == pytest.approx(0.0, abs=0.5)   # steady speed: no tilt
    _run(fake, 0.1, (0, -100, 0, 0))
    assert fake.kinematics().pose.pitch > 5                              # braking: nose up


def test_rc_channels_map_to_body_axes_and_yaw():
    fake = _flying()
    _run(fake, 1.0, (0, 0, 0, 100))                                      # clockwise
    yaw1 = fake.kinematics().pose.yaw
    assert 40 < yaw1 < 90
    fake = _flying()
    fake.reset(position=(2.0, 0.0, 1.0), yaw=90.0)                       # facing −y
    _run(fake, 0.5, (0, 100, 0, 0))
    k = fake.kinematics()
    assert k.pose.y < -0.2 and abs(k.pose.x - 2.0) < 0.01
    fake = _flying()
    _run(fake, 0.5, (100, 0, 0, 0))                                      # right at yaw 0 is −y
    assert fake.kinematics().pose.y < -0.2
    _run(fake, 1.0, (0, 0, 100, 0))
    assert fake.kinematics().pose.z > 1.5


def test_collision_with_the_wall_cuts_the_motors():
    fake = _flying()
    _run(fake, 4.0, (0, 100, 0, 0))
    k = fake.kinematics()
    assert fake.collisions, "flying 4 s at 3 m/s from x=1 in a 7.2 m room must hit the wall"
    assert fake.collisions[0].position[0] > BoxRoom().length - 0.2
    assert k.mode == "crashed" and k.pose.z == 0.0


def test_world_hook_decides_collisions():
    class Pillar:
        def collides(self, p):
            return abs(p[0] - 2.0) < 0.2

    fake = FakeTello(fake_config(realtime=False), world=Pillar())
    fake.reset(position=(1.0, 0.0, 1.0))
    _run(fake, 2.0, (0, 50, 0, 0))
    assert len(fake.collisions) == 1 and 1.7 < fake.collisions[0].position[0] < 2.0


def test_battery_drains_faster_in_flight():
    fake = _flying()
    b0 = fake.kinematics().battery
    _run(fake, 10.0, (0, 0, 0, 0), dt=0.05)
    flying_drop = b0 - fake.kinematics().battery
    assert flying_drop == pytest.approx(10 * fake.config.drain_flying_pct_s, rel=0.01)
    ground = FakeTello(fake_config(realtime=False))
    _run(ground, 10.0, (0, 0, 0, 0), dt=0.05)
    assert fake.config.battery_start - ground.kinematics().battery < flying_drop / 10


# ------------------------------------------------------------------ faults
def test_reply_loss_and_delay(drone):
    fake, c = drone
    assert c.ask("command") == "ok"
    fake.set_faults(reply_loss=1.0)
    assert c.ask("sdk?", timeout=0.3) is None
    assert fake.counters.replies_dropped == 1
    fake.set_faults(reply_loss=0.0, reply_delay_s=0.6)
    c.send("sdk?")
    assert c.recv(timeout=0.3) == (None, None)           # held back …
    data, _ = c.recv(timeout=2.0)
    assert data == b"20"                                 # … and then delivered
    fake.set_faults(Faults())
    assert c.ask("sdk?") == "20"


def test_state_loss(drone):
    fake, c = drone
    assert c.ask("command") == "ok"
    assert c.recv(timeout=1.0, sock=c.state)[0] is not None
    fake.set_faults(state_loss=1.0)
    c.recv(timeout=0.15, sock=c.state)                   # one may have been on its way
    assert c.recv(timeout=0.5, sock=c.state) == (None, None)
    assert fake.counters.state_dropped >= 3
    fake.set_faults(state_loss=0.0)
    assert c.recv(timeout=1.0, sock=c.state)[0] is not None


def test_faults_are_validated():
    with pytest.raises(ValueError, match="reply_loss"):
        Faults(reply_loss=1.5)
    with pytest.raises(ValueError, match="reply_delay_s"):
        Faults(reply_delay_s=-1)
    with pytest.raises(TypeError, match="video_frozen"):
        Faults(video_frozen=1)


# ------------------------------------------------------------------ video
def _collect_video(c: UdpClient, n: int) -> list[bytes]:
    chunks = []
    while len(chunks) < n:
        data, addr = c.recv(timeout=2.0, sock=c.video)
        assert data is not None, "no video datagram"
        assert addr[0] == "127.0.0.1"
        chunks.append(data)
    return chunks


def test_video_is_h264_annexb_in_small_datagrams_with_repeated_headers(drone):
    fake, c = drone
    assert c.ask("command") == "ok"
    assert c.recv(timeout=0.3, sock=c.video) == (None, None)   # nothing before streamon
    assert c.ask("streamon") == "ok"
    chunks = _collect_video(c, 60)
    assert max(len(d) for d in chunks) <= MAX_VIDEO_DATAGRAM
    stream = b"".join(chunks)
    nal_types = [stream[m.end()] & 0x1F for m in re.finditer(b"\x00\x00\x01", stream)]
    assert nal_types.count(7) >= 2 and nal_types.count(8) >= 2     # SPS and PPS, more than once
    assert nal_types.count(5) >= 2                                 # IDR key frames, more than once
    # Decode with PyAV starting in the middle: a late decoder must find a key frame with its headers.
    parser = av.codec.CodecContext.create("h264", "r")
    frames = []
    for packet in parser.parse(stream[len(stream) // 3:]):
        try:
            frames.extend(parser.decode(packet))
        except av.error.InvalidDataError:
            pass   # the cut-off NAL unit in front of the next key frame
    assert len(frames) >= 5
    img = frames[-1].to_ndarray(format="rgb24")
    assert img.shape == (240, 320, 3)
    expected = fake.render(fake.kinematics().pose)
    assert np.abs(img.astype(int) - expected.astype(int)).mean() < 8


def test_video_freeze_stops_datagrams_and_resumes(drone):
    fake, c = drone
    assert c.ask("command") == "ok"
    assert c.ask("streamon") == "ok"
    _collect_video(c, 5)
    fake.set_faults(video_frozen=True)
    c.recv(timeout=0.1, sock=c.video)
    while c.recv(timeout=0.05, sock=c.video)[0] is not None:   # drain what was in flight
        pass
    assert c.recv(timeout=0.4, sock=c.video) == (None, None)
    fake.set_faults(video_frozen=False)
    first = _collect_video(c, 1)[0]
    assert first.startswith(b"\x00\x00\x00\x01") and first[4] & 0x1F == 7   # resumes with SPS: a key frame


def test_renderer_depends_on_the_pose():
    r = HorizonRenderer(320, 240)
    base = r(Pose(1.0, 0.0, 1.0, 0.0))
    assert base.shape == (240, 320, 3) and base.dtype == np.uint8
    for other in (Pose(1.0, 0.0, 1.0, 10.0), Pose(1.3, 0.0, 1.0, 0.0), Pose(1.0, 0.0, 1.5, 0.0),
                  Pose(1.0, 0.0, 1.0, 0.0, pitch=-10.0)):
        assert np.abs(r(other).astype(int) - base).mean() > 5, other
    assert np.array_equal(r(Pose(1.0, 0.0, 1.0, 0.0)), base)


def test_a_pluggable_renderer_feeds_the_stream():
    seen = []
    lock = threading.Lock()

    def red(pose):
        with lock:
            seen.append(pose)
        img = np.zeros((240, 320, 3), np.uint8)
        img[..., 0] = 200
        return img

    c = UdpClient(video=True)
    with FakeTello(fake_config(video_port=c.video_port), render=red) as fake:
        c.drone = fake.address
        try:
            assert c.ask("command") == "ok" and c.ask("streamon") == "ok"
            stream = b"".join(_collect_video(c, 20))
        finally:
            c.close()
    parser = av.codec.CodecContext.create("h264", "r")
    frames = [f for p in parser.parse(stream) for f in parser.decode(p)]
    assert frames and np.abs(frames[0].to_ndarray(format="rgb24").mean(axis=(0, 1)) - (200, 0, 0)).max() < 6
    assert seen and isinstance(seen[0], Pose)


def test_config_errors_name_the_argument():
    with pytest.raises(ValueError, match="video_size"):
        FakeTelloConfig(video_size=(321, 240))
    with pytest.raises(ValueError, match="state_port"):
        FakeTelloConfig(state_port=-1)              # 0 is allowed: "not known until the client's port command"
    with pytest.raises(TypeError, match="command_port"):
        FakeTelloConfig(command_port="8889")
    with pytest.raises(ValueError, match="fps"):
        FakeTelloConfig(fps=0)
    with pytest.raises(TypeError, match="render"):
        FakeTello(fake_config(), render=42)
    with pytest.raises(TypeError, match="world"):
        FakeTello(fake_config(), world=object())
